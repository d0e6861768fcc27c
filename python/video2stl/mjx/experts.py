"""Trot-expert rollouts for grounding and filtering the locomotion banks (Appendix
"Reward Construction": 50 trajectories of 500 steps, v_x in [0.5, 1.6] m/s, first 50 steps
ignored).

:func:`collect_experts` rolls out a policy trained on the heuristic reward with commands
``(v_x ~ U(0.5, 1.6), 0, 0)`` and records the :data:`video2stl.datasets.LOCOMOTION_SIGNALS` of
every step (sample 0 is the reset state, so ``trunk_height[0]`` is the reset height the trunk
predicates refer to). All 500 samples are stored; the first 50 are the warm-up that grounding and
filtering discard (``GroundingConfig.warmup_steps = 50``). A trajectory is marked successful when
the robot did not fall; its metadata carries the command, the mean post-warm-up forward velocity
and whether it tracked the command within 15 %. The set's metadata records the policy checkpoint,
model, seed, versions and command line.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from video2stl.datasets import LOCOMOTION_SIGNALS, Trajectory, TrajectorySet
from video2stl.mjx.evaluate import SUCCESS_TOLERANCE, Policy
from video2stl.mjx.joystick_env import JoystickEnv
from video2stl.mjx.signals import locomotion_signals

EXPERT_VX_RANGE = (0.5, 1.6)
WARMUP_STEPS = 50


def collect_experts(
    env: JoystickEnv, policy: Policy, num_trajectories: int = 50, steps: int = 500,
    vx_range: tuple[float, float] = EXPERT_VX_RANGE, seed: int = 0,
    provenance: Mapping[str, Any] | None = None,
) -> TrajectorySet:
    """``num_trajectories`` rollouts of ``steps`` samples each, as a :class:`TrajectorySet`."""
    if env.config.command_resample_steps != 0:
        raise ValueError("collect_experts needs an env with command_resample_steps = 0")
    if steps <= WARMUP_STEPS:
        raise ValueError(f"steps must exceed the {WARMUP_STEPS}-step warm-up, got {steps}")
    key = jax.random.PRNGKey(seed)
    key_cmd, key_roll = jax.random.split(key)
    vx = jax.random.uniform(key_cmd, (num_trajectories,), minval=vx_range[0],
                            maxval=vx_range[1])
    commands = jnp.stack([vx, jnp.zeros_like(vx), jnp.zeros_like(vx)], axis=-1)
    layout = env.layout

    def one(k: jax.Array, command: jax.Array) -> dict[str, jax.Array]:
        k_reset, k_act = jax.random.split(k)
        state = env.reset_with_command(k_reset, command)
        first = locomotion_signals(layout, state.pipeline_state, command)

        def body(carry: tuple[Any, jax.Array], _: None) -> tuple[Any, dict[str, jax.Array]]:
            current, kk = carry
            kk, k_step = jax.random.split(kk)
            after = env.step(current, policy(current.obs, k_step)[0])
            record = locomotion_signals(layout, after.pipeline_state, command)
            record["done"] = after.done
            return (after, kk), record

        rest = jax.lax.scan(body, (state, k_act), None, length=steps - 1)[1]
        signals = {name: jnp.concatenate([first[name][None], rest[name]], axis=0)
                   for name in LOCOMOTION_SIGNALS}
        signals["done"] = jnp.concatenate([jnp.zeros((1,)), rest["done"]])
        return signals

    started = time.monotonic()
    run = jax.jit(jax.vmap(one))
    arrays = jax.device_get(run(jax.random.split(key_roll, num_trajectories), commands))
    seconds = time.monotonic() - started
    trajectories = []
    for index in range(num_trajectories):
        fell = bool(np.any(arrays["done"][index] > 0.5))
        command = [float(c) for c in np.asarray(commands[index])]
        mean_vx = float(np.mean(arrays["base_lin_vel"][index, WARMUP_STEPS:, 0]))
        tracked = abs(mean_vx - command[0]) <= SUCCESS_TOLERANCE * abs(command[0])
        trajectories.append(Trajectory(
            signals={name: np.asarray(arrays[name][index]) for name in LOCOMOTION_SIGNALS},
            success=not fell, dt=float(env.dt),
            meta={"index": index, "command": command, "fell": fell,
                  "mean_forward_velocity": mean_vx, "tracked": tracked},
        ))
    meta = {
        "task": "barkour_joystick", "generator": "video2stl.mjx.experts.collect_experts",
        "command_line": " ".join(sys.argv), "seed": seed, "steps": steps,
        "vx_range": list(vx_range), "warmup_steps": WARMUP_STEPS,
        "rollout_seconds": seconds, "created_unix": time.time(),
        "versions": _versions(), "feet_order": ["FL", "FR", "HL", "HR"],
        **dict(provenance or {}),
    }
    return TrajectorySet(trajectories=trajectories, meta=meta)


def _versions() -> dict[str, str]:
    import brax
    import mujoco

    return {"jax": jax.__version__, "brax": getattr(brax, "__version__", "unknown"),
            "mujoco": mujoco.__version__}
