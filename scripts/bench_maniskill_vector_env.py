"""Env-steps/s of :class:`video2stl.maniskill.vector_env.CpuVectorEnv`, optionally with STL reward.

Steps ``--num-envs`` CPU ManiSkill envs with uniform random actions for ``--seconds`` (after
``--warmup-steps`` vector steps) once per ``--workers`` value and prints one JSON line per run;
with ``--bank`` (a filtered grounded bank with its reward) the envs are wrapped in
:class:`~video2stl.maniskill.reward_wrapper.STLRewardWrapper` and the STL reward's share of the
step time is reported too. ``--out`` writes all runs as one JSON file (atomically).

Usage::

    python scripts/bench_maniskill_vector_env.py --task PushCube-v1 --num-envs 16 \
        --workers 2 4 --seconds 20
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from video2stl.grounding.artifact import GroundedBank
from video2stl.maniskill.reward_wrapper import STLRewardWrapper
from video2stl.maniskill.vector_env import CpuVectorEnv
from video2stl.spec.atomic_io import write_json_atomic


def measure(args: argparse.Namespace, workers: int) -> dict[str, Any]:
    started = time.perf_counter()
    env: Any = CpuVectorEnv(args.task, args.num_envs, workers, seed=0,
                            control_mode=args.control_mode, grasp_flag=args.grasp_flag)
    startup = time.perf_counter() - started
    if args.bank is not None:
        env = STLRewardWrapper(env, GroundedBank.load(args.bank), "stl")
    try:
        env.reset(seed=0)
        generator = torch.Generator().manual_seed(0)
        shape = (args.num_envs, *env.single_action_space.shape)

        def random_step() -> None:
            env.step(torch.rand(shape, generator=generator) * 2.0 - 1.0)

        for _ in range(args.warmup_steps):
            random_step()
        stl_before = getattr(env, "stl_seconds", 0.0)
        steps, begin = 0, time.perf_counter()
        while time.perf_counter() - begin < args.seconds:
            random_step()
            steps += 1
        elapsed = time.perf_counter() - begin
        stl = getattr(env, "stl_seconds", 0.0) - stl_before
    finally:
        env.close()
    return {
        "task": args.task, "num_envs": args.num_envs, "num_workers": workers,
        "control_mode": args.control_mode, "grasp_flag": args.grasp_flag,
        "stl_reward": args.bank is not None,
        "vector_steps": steps, "seconds": round(elapsed, 3),
        "env_steps_per_s": round(steps * args.num_envs / elapsed, 1),
        "stl_share_of_step_time": round(stl / elapsed, 4) if args.bank is not None else None,
        "startup_s": round(startup, 2),
        "machine": f"{platform.node()} {platform.machine()}, {os.cpu_count()} CPUs, "
                   f"load average {os.getloadavg()[0]:.1f} at the end",
    }  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", default="PushCube-v1")
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--workers", type=int, nargs="+", default=[2, 4])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--warmup-steps", type=int, default=10)
    parser.add_argument("--control-mode", default="pd_joint_delta_pos")
    parser.add_argument("--grasp-flag", action=argparse.BooleanOptionalAction, default=True,
                        help="compute the grasped signal where evaluate() does not")
    parser.add_argument("--bank", type=Path, default=None, help="grounded bank JSON (STL reward)")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    runs = []
    for workers in args.workers:
        run = measure(args, workers)
        print(json.dumps(run), flush=True)
        runs.append(run)
    if args.out is not None:
        command = " ".join(["python", "scripts/bench_maniskill_vector_env.py",
                            *(sys.argv[1:] if argv is None else argv)])
        write_json_atomic(args.out, {"command": command, "runs": runs})
    return 0


if __name__ == "__main__":
    sys.exit(main())
