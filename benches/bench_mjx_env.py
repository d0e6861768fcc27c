"""Env-steps/s of the MJX joystick env and the STL term's share of the step time.

    python3 benches/bench_mjx_env.py [--model barkour|quadruped] [--envs 64] [--steps 100]

Times ``steps`` vmapped env steps inside one jitted ``lax.scan`` (after compiling it) with the
heuristic reward and with the GPT-5.6 STL reward (the paper's bank grounded with its preset on
synthetic trot data from the test suite's generator), via ``video2stl.mjx.train.stl_step_share``.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "python"))

from test_grounding_synthetic import trot_like

from video2stl.filtering import filter_bank
from video2stl.grounding import ground_bank, preset
from video2stl.mjx.joystick_env import JoystickEnv
from video2stl.mjx.quadruped_model import barkour_model_path
from video2stl.mjx.stl_reward import LocomotionSTLReward
from video2stl.mjx.train import stl_step_share
from video2stl.reward import build_reward
from video2stl.spec.banks import load_embedded


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--model", choices=("barkour", "quadruped"), default="barkour")
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--backend", choices=("jax", "callback"), default="jax")
    args = parser.parse_args()
    model = barkour_model_path() if args.model == "barkour" else None
    data = trot_like(count=6, length=120, seed=5)
    formulas = {c: str(f) for c, f in load_embedded("locomotion_gpt").formulas().items()}
    grounded = ground_bank(formulas, data, bank_name="gpt", dataset_path="synthetic",
                           locomotion_preset=preset("gpt"))
    reward = LocomotionSTLReward(build_reward(filter_bank(grounded, data, alpha=0.0), data),
                                 backend=args.backend)
    started = time.monotonic()
    result = stl_step_share(JoystickEnv(model, reward_mode="stl", stl_reward=reward),
                            JoystickEnv(model), num_envs=args.envs, steps=args.steps)
    result.update({"model": args.model, "backend": args.backend, "steps": args.steps,
                   "wall_seconds_with_compiles": time.monotonic() - started,
                   "machine": platform.node(), "processor": platform.processor()})
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
