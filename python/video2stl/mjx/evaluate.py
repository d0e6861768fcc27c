"""The paper's locomotion evaluation (Sec. 5.1, "Evaluation Metrics").

For each commanded forward velocity in :data:`EVAL_VELOCITIES` (zero lateral and yaw command),
``num_rollouts`` (20) rollouts of ``steps`` (500) control steps from the ``home`` pose, the
first ``warmup`` (50) steps excluded from the statistics:

* survival — the rollout reaches the horizon without a termination;
* success — it survives and its mean post-warm-up forward velocity in the torso frame is within
  15 % of the command, ``|mean v_x - v_cmd| <= 0.15 |v_cmd|``;
* cost of transport ``CoT = E / (m g d)`` over the post-warm-up steps, with ``E`` the
  mechanical energy ``sum_t sum_j |tau_j qdot_j| dt`` (actuator torque times joint speed,
  sampled every control step), ``m`` the robot's total mass, ``g`` gravity and ``d`` the
  planar path length of the torso; reported over the surviving rollouts.

:func:`rollout_metrics` computes these from recorded arrays (numpy, no simulator), so it is
checked on scripted rollouts; :func:`evaluate_policy` runs the rollouts in one jitted,
vmapped ``lax.scan`` (compiled once for all velocities). :func:`write_table`,
:func:`write_plot` and :func:`write_video` produce a Markdown table, a PNG and an MP4.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import numpy.typing as npt

from video2stl.mjx.joystick_env import JoystickEnv
from video2stl.mjx.signals import mechanical_power, rotate_inverse
from video2stl.spec.atomic_io import write_png_atomic, write_text_atomic

EVAL_VELOCITIES = (0.3, 0.5, 0.7, 1.0, 1.3, 1.6, 1.9, 2.0, 2.1)
"""Commanded forward velocities (m/s) of the paper's Table "locomotion_main_results"."""
SUCCESS_TOLERANCE = 0.15
FloatArray = npt.NDArray[np.float64]
Policy = Callable[[jax.Array, jax.Array], Any]


@dataclass(frozen=True)
class Rollouts:
    """Recorded rollouts at one command: arrays ``[R, T]`` (``qpos`` ``[R, T, nq]``)."""

    command: float
    forward_velocity: FloatArray
    power: FloatArray
    position_xy: FloatArray
    done: FloatArray
    qpos: FloatArray


@dataclass(frozen=True)
class VelocityResult:
    """Metrics at one commanded velocity (rates in [0, 1]; CoT over surviving rollouts)."""

    command: float
    episodes: int
    survival: float
    success: float
    success_std: float
    survival_std: float
    cot_mean: float
    cot_std: float
    forward_velocity_mean: float
    forward_velocity_std: float


def rollout_metrics(
    forward_velocity: npt.ArrayLike, power: npt.ArrayLike, position_xy: npt.ArrayLike,
    done: npt.ArrayLike, command: float, dt: float, mass: float, gravity: float,
    warmup: int = 50,
) -> dict[str, FloatArray]:
    """Per-rollout ``survived``, ``success``, ``mean_vx`` and ``cot`` (see the module doc).

    ``forward_velocity``, ``power``, ``done`` are ``[R, T]`` (after each control step),
    ``position_xy`` is ``[R, T, 2]``; steps ``warmup .. T-1`` count. The CoT of a rollout that
    moved no distance is ``inf``.
    """
    vx = np.asarray(forward_velocity, dtype=np.float64)
    p = np.asarray(power, dtype=np.float64)
    xy = np.asarray(position_xy, dtype=np.float64)
    d = np.asarray(done, dtype=np.float64)
    if vx.ndim != 2 or p.shape != vx.shape or d.shape != vx.shape:
        raise ValueError(f"forward_velocity, power and done must share one [R, T] shape, got "
                         f"{vx.shape}, {p.shape}, {d.shape}")
    if xy.shape != (*vx.shape, 2):
        raise ValueError(f"position_xy must have shape {[*vx.shape, 2]}, got {list(xy.shape)}")
    if not 0 < warmup < vx.shape[1]:
        raise ValueError(f"warmup must lie in 1..T-1 (T = {vx.shape[1]}), got {warmup}")
    survived = ~np.any(d > 0.5, axis=1)
    mean_vx = vx[:, warmup:].mean(axis=1)
    success = survived & (np.abs(mean_vx - command) <= SUCCESS_TOLERANCE * abs(command))
    energy = p[:, warmup:].sum(axis=1) * dt
    distance = np.linalg.norm(np.diff(xy[:, warmup - 1:], axis=1), axis=-1).sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        cot = np.where(distance > 0, energy / (mass * gravity * distance), np.inf)
    return {"survived": survived.astype(np.float64), "success": success.astype(np.float64),
            "mean_vx": mean_vx, "cot": cot, "energy": energy, "distance": distance}


def summarise(rollouts: Rollouts, dt: float, mass: float, gravity: float,
              warmup: int = 50) -> VelocityResult:
    """:class:`VelocityResult` of recorded rollouts."""
    m = rollout_metrics(rollouts.forward_velocity, rollouts.power, rollouts.position_xy,
                        rollouts.done, rollouts.command, dt, mass, gravity, warmup)
    alive = m["survived"] > 0.5
    cot = m["cot"][alive]
    return VelocityResult(
        command=float(rollouts.command), episodes=int(alive.size),
        survival=float(m["survived"].mean()), survival_std=float(m["survived"].std()),
        success=float(m["success"].mean()), success_std=float(m["success"].std()),
        cot_mean=float(cot.mean()) if cot.size else float("nan"),
        cot_std=float(cot.std()) if cot.size else float("nan"),
        forward_velocity_mean=float(m["mean_vx"].mean()),
        forward_velocity_std=float(m["mean_vx"].std()),
    )


def make_rollout_fn(env: JoystickEnv, policy: Policy, num_rollouts: int,
                    steps: int) -> Callable[[jax.Array, jax.Array], dict[str, jax.Array]]:
    """A jitted ``(key, command[3]) -> recorded arrays`` running ``num_rollouts`` in parallel."""
    layout = env.layout

    def one(key: jax.Array, command: jax.Array) -> dict[str, jax.Array]:
        key_reset, key_act = jax.random.split(key)
        state = env.reset_with_command(key_reset, command)

        def body(carry: tuple[Any, jax.Array], _: None) -> tuple[Any, dict[str, jax.Array]]:
            current, k = carry
            k, k_act = jax.random.split(k)
            action = policy(current.obs, k_act)[0]
            after = env.step(current, action)
            data = after.pipeline_state
            record = {
                "forward_velocity": rotate_inverse(data.qpos[3:7], data.qvel[0:3])[0],
                "power": mechanical_power(layout, data),
                "position_xy": data.qpos[0:2],
                "done": after.done,
                "qpos": data.qpos,
            }
            return (after, k), record

        return jax.lax.scan(body, (state, key_act), None, length=steps)[1]

    def batch(key: jax.Array, command: jax.Array) -> dict[str, jax.Array]:
        keys = jax.random.split(key, num_rollouts)
        return jax.vmap(one, in_axes=(0, None))(keys, command)

    compiled: Callable[[jax.Array, jax.Array], dict[str, jax.Array]] = jax.jit(batch)
    return compiled


def evaluate_policy(
    env: JoystickEnv, policy: Policy, velocities: Sequence[float] = EVAL_VELOCITIES,
    num_rollouts: int = 20, steps: int = 500, warmup: int = 50, seed: int = 0,
    log: Callable[[str], None] = print,
) -> tuple[list[VelocityResult], dict[float, Rollouts]]:
    """Run and summarise the protocol; ``env`` should not resample its command."""
    if env.config.command_resample_steps != 0:
        raise ValueError("evaluate_policy needs an env with command_resample_steps = 0 "
                         f"(got {env.config.command_resample_steps})")
    rollout = make_rollout_fn(env, policy, num_rollouts, steps)
    dt = float(env.dt)
    results, recorded = [], {}
    for index, vx in enumerate(velocities):
        key = jax.random.fold_in(jax.random.PRNGKey(seed), index)
        arrays = jax.device_get(rollout(key, jnp.asarray([vx, 0.0, 0.0], dtype=jnp.float32)))
        rollouts = Rollouts(command=float(vx), **{k: np.asarray(v, dtype=np.float64)
                                                 for k, v in arrays.items()})
        result = summarise(rollouts, dt, env.layout.total_mass, env.layout.gravity, warmup)
        log(f"v_cmd {vx:.1f}: survival {result.survival:.0%}  success {result.success:.0%}  "
            f"CoT {result.cot_mean:.2f} ± {result.cot_std:.2f}  "
            f"v_x {result.forward_velocity_mean:.2f} ± {result.forward_velocity_std:.2f}")
        results.append(result)
        recorded[float(vx)] = rollouts
    return results, recorded


def results_table(results: Sequence[VelocityResult], title: str) -> str:
    """Markdown table in the layout of the paper's locomotion table."""
    lines = [f"**{title}**", "", "| v_x (m/s) | Surv. | Succ. | CoT | mean v_x (m/s) |",
             "|---|---|---|---|---|"]
    for r in results:
        lines.append(f"| {r.command:.1f} | {r.survival:.0%} | {r.success:.0%} | "
                     f"{r.cot_mean:.2f} ± {r.cot_std:.2f} | "
                     f"{r.forward_velocity_mean:.2f} ± {r.forward_velocity_std:.2f} |")
    return "\n".join(lines) + "\n"


def write_table(path: str | os.PathLike[str], results: Sequence[VelocityResult],
                title: str) -> Path:
    return write_text_atomic(path, results_table(results, title))


def write_plot(path: str | os.PathLike[str],
               runs: Mapping[str, Sequence[VelocityResult]]) -> Path:
    """Success rate, CoT and tracked velocity against the command, one line per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for name, results in runs.items():
        v = [r.command for r in results]
        axes[0].plot(v, [100 * r.success for r in results], marker="o", label=name)
        axes[1].errorbar(v, [r.cot_mean for r in results], yerr=[r.cot_std for r in results],
                         marker="o", capsize=3, label=name)
        axes[2].errorbar(v, [r.forward_velocity_mean for r in results],
                         yerr=[r.forward_velocity_std for r in results], marker="o", capsize=3,
                         label=name)
    top = max(EVAL_VELOCITIES)
    axes[2].plot([0, top], [0, top], color="grey", linestyle="--", linewidth=1, label="command")
    for axis, label in zip(axes, ("success (%)", "cost of transport", "mean v_x (m/s)"), strict=True):
        axis.set_xlabel("commanded v_x (m/s)")
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
    axes[0].set_ylim(-5, 105)
    axes[2].legend(fontsize=8)
    figure.tight_layout()
    target = write_png_atomic(path, figure)
    plt.close(figure)
    return target


def write_video(path: str | os.PathLike[str], env: JoystickEnv, qpos: npt.ArrayLike,
                fps: float | None = None, width: int = 480, height: int = 360) -> Path:
    """Render a ``[T, nq]`` joint trajectory with MuJoCo's renderer (camera ``track`` when the
    model has one) to an MP4. Needs an OpenGL backend: ``MUJOCO_GL=egl`` (or ``osmesa``)."""
    import imageio.v2 as imageio
    import mujoco

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    model = env.mj_model
    data = mujoco.MjData(model)
    camera = "track" if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "track") >= 0 else -1
    renderer = mujoco.Renderer(model, height, width)
    temporary = target.with_name(f".{target.name}.tmp.mp4")
    try:
        with imageio.get_writer(temporary, fps=fps or 1.0 / float(env.dt),
                                macro_block_size=1) as writer:
            for row in np.asarray(qpos):
                data.qpos[:] = row
                mujoco.mj_forward(model, data)
                renderer.update_scene(data, camera=camera)
                writer.append_data(renderer.render())
    finally:
        renderer.close()
    os.replace(temporary, target)
    return target


def result_records(results: Sequence[VelocityResult]) -> list[dict[str, Any]]:
    return [asdict(r) for r in results]
