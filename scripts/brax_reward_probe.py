"""What the locomotion STL reward pays a standing and a walking Barkour, per term (issue 8).

A check a person can run before spending GPU time: does the grounded bank's reward pay the
trained gait more than standing still at the same command? Rolls out, at a fixed forward
command, (a) zero actions (the PD controller holds the ``home`` pose) and (b) a trained policy,
in the joystick env with the STL reward (``video2stl.mjx.stl_reward``, JAX backend), and prints
the per-step means of the reward and of each term after a warm-up.

Usage::

    python scripts/brax_reward_probe.py --bank runs/gpu_brax/locomotion_gpt.json \\
        --checkpoint runs/gpu_brax/heuristic/checkpoint.pkl --vx 0.7
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from video2stl.grounding.artifact import GroundedBank
from video2stl.mjx.joystick_env import JoystickConfig, JoystickEnv
from video2stl.mjx.quadruped_model import barkour_model_path
from video2stl.mjx.stl_reward import LocomotionSTLReward
from video2stl.mjx.train import load_params, make_inference


def rollouts(env: JoystickEnv, policy: Any, vx: float, num: int, steps: int,
             seed: int) -> dict[str, np.ndarray]:
    """``[num, steps]`` reward, done and ``stl/*`` metrics; ``policy`` None holds zero actions."""

    def one(key: jax.Array) -> dict[str, jax.Array]:
        state = env.reset_with_command(key, jnp.array([vx, 0.0, 0.0]))

        def body(carry: tuple[Any, jax.Array], _: None) -> tuple[Any, dict[str, jax.Array]]:
            current, k = carry
            k, k_act = jax.random.split(k)
            action = jnp.zeros(env.sys.nu) if policy is None else policy(current.obs, k_act)[0]
            after = env.step(current, action)
            record = {"reward": after.reward, "done": after.done,
                      **{n: v for n, v in after.metrics.items() if n.startswith("stl/")}}
            return (after, k), record

        return jax.lax.scan(body, (state, key), None, length=steps)[1]

    keys = jax.random.split(jax.random.PRNGKey(seed), num)
    return {k: np.asarray(v) for k, v in jax.jit(jax.vmap(one))(keys).items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bank", type=Path, required=True, help="grounded, filtered bank JSON")
    parser.add_argument("--checkpoint", type=Path, required=True, help="a trained policy")
    parser.add_argument("--menagerie", help="menagerie root (default: $MENAGERIE_ROOT)")
    parser.add_argument("--vx", type=float, default=0.7, help="forward command, m/s (0.7)")
    parser.add_argument("--rollouts", type=int, default=8)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--warmup", type=int, default=60, help="steps left out of the means")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    params, meta = load_params(args.checkpoint)
    config = replace(JoystickConfig(obs_history=meta.get("obs_history") or 15),
                     command_resample_steps=0)
    reward = LocomotionSTLReward(GroundedBank.load(args.bank), backend="jax")
    env = JoystickEnv(barkour_model_path(args.menagerie), config, "stl", reward)
    for name, policy in (("standing (zero action)", None),
                         (f"policy {args.checkpoint}", make_inference(env, params, meta))):
        recorded = rollouts(env, policy, args.vx, args.rollouts, args.steps, args.seed)
        means = {k: float(v[:, args.warmup:].mean()) for k, v in recorded.items() if v.ndim == 2}
        terms = "  ".join(f"{k.removeprefix('stl/')} {v:.3f}" for k, v in sorted(means.items())
                          if k not in ("reward", "done", "stl/reward"))
        print(f"{name} at v_x {args.vx}: reward {means['reward']:.3f}/step, fell "
              f"{means['done']:.3f}/step | {terms}")


if __name__ == "__main__":
    main()
