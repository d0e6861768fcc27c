"""Time the two backends of the JAX locomotion STL reward (issue 8) for a batch of envs.

For each paper bank (GPT-5.6, Qwen, Gemini; Appendix tables ``tab:gpt_specs``,
``tab:qwen_specs``, ``tab:gemini_specs``) the candidates the paper retained are grounded with the
bank's preset (all constants fixed by the tables; the synthetic trot data below only fill the
artifact's split) and :class:`video2stl.mjx.stl_reward.LocomotionSTLReward` is run with
``backend="jax"`` and ``backend="callback"``: ``--envs`` envs under ``jax.vmap``, ``--unroll``
steps inside one jitted ``lax.scan`` (as in a Brax PPO unroll), resets of a random 2 % of the
envs every step, timed once every window is full (steady state). Printed per bank and backend: compile time, the median over ``--repeats`` runs
of the time per step, and env-steps/s; ``--out`` also writes them as JSON (atomically).

    python benches/bench_mjx_reward.py                       # 4096 envs, every bank, both backends
    python benches/bench_mjx_reward.py --envs 256 --repeats 2 --banks gpt   # a smoke run
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from video2stl.datasets import LOCOMOTION_SIGNALS, Trajectory, TrajectorySet
from video2stl.filtering import filter_bank
from video2stl.grounding import GroundedBank, ground_bank, preset
from video2stl.mjx.stl_reward import BACKENDS, LocomotionSTLReward
from video2stl.reward import build_reward
from video2stl.spec.atomic_io import write_text_atomic
from video2stl.spec.banks import load_embedded

RETAINED = {
    "gpt": ("phi5", "phi6", "phi9", "phi10"),
    "qwen": ("phi5", "phi6", "phi9", "phi12", "phi13", "phi14", "phi15"),
    "gemini": ("phi1", "phi2", "phi3", "phi4", "phi5", "phi6", "phi7", "phi8"),
}
"""The candidates each paper bank kept (the tables' non-gray rows)."""

PERIOD, LENGTH, RESET_RATE = 20, 120, 0.02


def _trot(rng: np.random.Generator, count: int) -> TrajectorySet:
    """Diagonal-pair trot signals at 1 m/s (stance clearance below 1 mm, swing 3-8 cm)."""
    episodes = []
    for _ in range(count):
        t = np.arange(LENGTH) + int(rng.integers(0, PERIOD))
        first = (t % PERIOD) < PERIOD // 2
        pattern = np.stack([first, ~first, ~first, first], axis=1)
        command = np.tile([1.0, 0.0, 0.0], (LENGTH, 1))
        episodes.append(Trajectory(signals={
            "foot_height": np.where(pattern, rng.uniform(0.03, 0.08, (LENGTH, 4)),
                                    rng.uniform(0.0, 0.001, (LENGTH, 4))),
            "trunk_height": 0.28 + rng.normal(0.0, 0.005, LENGTH),
            "trunk_pitch": rng.normal(0.0, 0.03, LENGTH),
            "trunk_roll": rng.normal(0.0, 0.03, LENGTH),
            "joint_torque": rng.uniform(-12.0, 12.0, (LENGTH, 12)),
            "base_lin_vel": command + rng.normal(0.0, 0.05, (LENGTH, 3)),
            "base_ang_vel": rng.normal(0.0, 0.02, (LENGTH, 3)),
            "command": command,
        }, success=True, dt=0.02))
    return TrajectorySet(trajectories=episodes, meta={"task": "bench-trot"})


def paper_reward(name: str, rng: np.random.Generator) -> GroundedBank:
    """The reward-ready bank ``name`` with the paper's retained candidates kept."""
    data = _trot(rng, 6)
    candidates = {c: str(f) for c, f in load_embedded(f"locomotion_{name}").formulas().items()}
    grounded = ground_bank(candidates, data, bank_name=name, dataset_path="bench",
                           locomotion_preset=preset(name))
    filtered = filter_bank(grounded, data)
    formulas = [f.model_copy(update={"filter": f.filter.model_copy(
                    update={"kept": f.candidate_id in RETAINED[name]})})
                if f.filter is not None else f for f in filtered.formulas]
    return build_reward(filtered.model_copy(update={"formulas": formulas}), data)


def _unroll(reward: LocomotionSTLReward, steps: int) -> Callable[..., Any]:
    def run(state: Any, signals: Any, actions: jax.Array, resets: jax.Array) -> Any:
        def body(carry: Any, inputs: Any) -> Any:
            sample, action, done = inputs
            carry = reward.reset_where(done, carry)
            carry, r, _ = jax.vmap(reward.step)(carry, sample, action, action)
            return carry, r

        return jax.lax.scan(body, state, (signals, actions, resets), length=steps)

    return jax.jit(run)


def bench(name: str, backend: str, envs: int, steps: int, repeats: int) -> dict[str, Any]:
    rng = np.random.default_rng(0)
    reward = LocomotionSTLReward(paper_reward(name, rng), backend=backend)  # type: ignore[arg-type]
    state = jax.device_put(jax.vmap(lambda _: reward.init())(jnp.arange(envs)))
    signals = jax.device_put({
        k: jnp.asarray(rng.normal(0.0, 0.05, (steps, envs) + shape), jnp.float32)
        + (0.28 if k == "trunk_height" else 0.0)
        for k, shape in LOCOMOTION_SIGNALS.items()})
    actions = jax.device_put(jnp.asarray(rng.normal(size=(steps, envs, 12)), jnp.float32))
    resets = jax.device_put(jnp.asarray(rng.random((steps, envs)) < RESET_RATE))
    run = _unroll(reward, steps)
    start = time.perf_counter()
    state, r = run(state, signals, actions, resets)
    r.block_until_ready()
    compile_s = time.perf_counter() - start
    for _ in range(-(-max(reward.windows) // steps)):
        state, r = run(state, signals, actions, resets)
    r.block_until_ready()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        state, r = run(state, signals, actions, resets)
        r.block_until_ready()
        times.append((time.perf_counter() - start) / steps)
    per_step = statistics.median(times)
    return {"bank": name, "backend": backend, "envs": envs, "unroll": steps,
            "windows": reward.windows, "formulas": reward.num_formulas,
            "first_call_s": compile_s, "step_ms": 1e3 * per_step,
            "env_steps_per_s": envs / per_step, "repeats": repeats}


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=4096)
    parser.add_argument("--unroll", type=int, default=30)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--banks", nargs="+", choices=sorted(RETAINED), default=list(RETAINED))
    parser.add_argument("--backends", nargs="+", choices=BACKENDS, default=list(BACKENDS))
    parser.add_argument("--out", help="write the results as JSON here")
    args = parser.parse_args(argv)
    device = jax.devices()[0]
    print(f"# jax {jax.__version__} on {device.platform} ({device.device_kind}), "
          f"{platform.processor() or platform.machine()}, {args.envs} envs, unroll {args.unroll}")
    print("| bank | backend | first call (s) | ms / step | env-steps/s |")
    print("|---|---|---:|---:|---:|")
    rows = []
    for name in args.banks:
        for backend in args.backends:
            row = bench(name, backend, args.envs, args.unroll, args.repeats)
            rows.append(row)
            print(f"| {name} | {backend} | {row['first_call_s']:.1f} | {row['step_ms']:.2f} | "
                  f"{row['env_steps_per_s']:.3g} |", flush=True)
    if args.out:
        meta = {"jax": jax.__version__, "device": f"{device.platform} {device.device_kind}",
                "machine": platform.node()}
        write_text_atomic(args.out, json.dumps({"meta": meta, "results": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
