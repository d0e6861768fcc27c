"""Joystick-conditioned quadruped locomotion on MJX as a Brax ``PipelineEnv`` (paper Sec. 5.1).

The policy sees the command (v_x, v_y, yaw rate), proprioception and its previous action, and
outputs 12 normalised joint-position targets in [-1, 1], turned into actuator targets around the
``home`` pose and tracked by the robot's PD actuators; the control step is 0.02 s (5 physics steps
of 0.004 s). An episode terminates when the robot falls (trunk below ``fall_height`` or tilted
past ``fall_up_z``).

Rewards (``reward_mode``):

* ``"heuristic"`` — the dense terms of the standard Barkour joystick setup (velocity tracking,
  vertical-velocity, roll/pitch-rate, orientation, torque, action-rate, stand-still, feet
  air-time, foot-slip and termination terms), summed, scaled by the control step and clipped
  at 0: the paper's heuristic baseline.
* ``"stl"`` — the Video2STL reward of a grounded locomotion bank (Sec. 4.6, Appendix
  "Reward Construction"), any object with the interface of
  ``video2stl.mjx.stl_reward.LocomotionSTLReward`` (:class:`LocomotionReward`), fed the
  :mod:`video2stl.mjx.signals` of every step.

Domain randomisation (Appendix "Hyperparameters and Domain Randomization"):
:func:`domain_randomize` draws the friction coefficient from (0.6, 1.4) and one actuator gain
offset from (-5, 5) per env (the position actuator's bias follows the gain).

Every ``state.info`` key is created in ``reset`` with a fixed shape. Per-episode buffers are
cleared with ``jnp.where`` when the env terminates, and again on the first step after any reset
Brax's wrappers make (truncation included: ``info["steps"] == 0``), because Brax's AutoReset
restores only the physics state and the observation.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal, Protocol

import jax
import jax.numpy as jnp
import mujoco
from brax import base
from brax.envs.base import PipelineEnv, State
from brax.io import mjcf

from video2stl.mjx.quadruped_model import QUADRUPED_XML
from video2stl.mjx.signals import (
    SignalLayout,
    Signals,
    locomotion_signals,
    roll_pitch,
    rotate_inverse,
)

RewardMode = Literal["heuristic", "stl"]
REWARD_MODES: tuple[RewardMode, ...] = ("heuristic", "stl")

CONTROL_DT = 0.02
"""Control step (s), paper Sec. 5.1."""
PHYSICS_DT = 0.004
FRAME_SIZE = 45
"""One observation frame: command 3, torso angular velocity 3, gravity in the torso frame 3,
joint angles minus home 12, joint velocities 12, previous action 12."""


class LocomotionReward(Protocol):
    """What the env needs of an STL reward (``video2stl.mjx.stl_reward.LocomotionSTLReward``).

    One env, no batch axis; the state is a pytree of fixed-shape arrays.
    """

    def init(self) -> Any: ...

    def step(
        self, state: Any, signals: Signals, action: jax.Array, prev_action: jax.Array
    ) -> tuple[Any, jax.Array, dict[str, jax.Array]]: ...

    def reset_where(self, done: jax.Array, state: Any) -> Any: ...


@dataclass(frozen=True)
class HeuristicScales:
    """Weights of the heuristic reward terms (standard Barkour joystick values)."""

    tracking_lin_vel: float = 1.5
    tracking_ang_vel: float = 0.8
    lin_vel_z: float = -2.0
    ang_vel_xy: float = -0.05
    orientation: float = -5.0
    torques: float = -0.0002
    action_rate: float = -0.01
    stand_still: float = -0.5
    feet_air_time: float = 0.2
    foot_slip: float = -0.1
    termination: float = -1.0
    tracking_sigma: float = 0.25


@dataclass(frozen=True)
class JoystickConfig:
    """Commands, action mapping, termination and randomisation of :class:`JoystickEnv`."""

    lin_vel_x: tuple[float, float] = (-0.6, 2.2)
    lin_vel_y: tuple[float, float] = (-0.8, 0.8)
    yaw_rate: tuple[float, float] = (-0.7, 0.7)
    command_resample_steps: int = 500
    """Steps between command draws within an episode; 0 keeps the reset command."""
    action_scale: float = 0.3
    obs_history: int = 15
    fall_height: float = 0.18
    fall_up_z: float = 0.0
    contact_clearance: float = 0.0015
    """Foot clearance (m) below which the heuristic terms count a foot as in contact."""
    scales: HeuristicScales = field(default_factory=HeuristicScales)

    def __post_init__(self) -> None:
        for name in ("lin_vel_x", "lin_vel_y", "yaw_rate"):
            low, high = getattr(self, name)
            if not low <= high:
                raise ValueError(f"JoystickConfig.{name}: low {low} exceeds high {high}")
        if self.command_resample_steps < 0:
            raise ValueError("JoystickConfig.command_resample_steps must be >= 0, "
                             f"got {self.command_resample_steps}")
        if self.obs_history < 1:
            raise ValueError(f"JoystickConfig.obs_history must be >= 1, got {self.obs_history}")


def load_mj_model(model: str | Path | mujoco.MjModel | None = None) -> mujoco.MjModel:
    """A ``mujoco.MjModel``: the project's quadruped for ``None``, else the given XML path."""
    if model is None:
        return mujoco.MjModel.from_xml_string(QUADRUPED_XML)
    if isinstance(model, mujoco.MjModel):
        return model
    path = Path(model)
    if not path.is_file():
        raise FileNotFoundError(f"MJCF model {str(path)!r} does not exist")
    return mujoco.MjModel.from_xml_path(str(path))


class JoystickEnv(PipelineEnv):  # type: ignore[misc]
    """Brax env of the module docstring; ``model`` is an MJCF path or None (own quadruped)."""

    def __init__(
        self,
        model: str | Path | mujoco.MjModel | None = None,
        config: JoystickConfig | None = None,
        reward_mode: RewardMode = "heuristic",
        stl_reward: LocomotionReward | None = None,
    ) -> None:
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode must be one of {REWARD_MODES}, got {reward_mode!r}")
        if (reward_mode == "stl") != (stl_reward is not None):
            raise ValueError("reward_mode 'stl' needs stl_reward, and only it takes one")
        mj_model = load_mj_model(model)
        mj_model.opt.timestep = PHYSICS_DT
        home = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_KEY, "home")
        if home < 0:
            raise ValueError("the model has no keyframe named 'home'")
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Brax System, piplines", category=UserWarning)
            sys = mjcf.load_model(mj_model)
        super().__init__(sys, backend="mjx", n_frames=round(CONTROL_DT / PHYSICS_DT))
        self.config = config or JoystickConfig()
        self.reward_mode = reward_mode
        self.stl_reward = stl_reward
        self.layout = SignalLayout.from_model(mj_model)
        self.mj_model = mj_model
        self._home_qpos = jnp.asarray(mj_model.key_qpos[home])
        self._home_ctrl = jnp.asarray(mj_model.key_ctrl[home])
        self._ctrl_low = jnp.asarray(mj_model.actuator_ctrlrange[:, 0])
        self._ctrl_high = jnp.asarray(mj_model.actuator_ctrlrange[:, 1])
        self._qpos_index = jnp.asarray(self.layout.actuator_qpos)
        self._dof_index = jnp.asarray(self.layout.actuator_dofs)

    # -- commands and observations -------------------------------------------------------------

    def sample_command(self, rng: jax.Array) -> jax.Array:
        """(v_x, v_y, yaw rate) uniform in the configured ranges."""
        ranges = (self.config.lin_vel_x, self.config.lin_vel_y, self.config.yaw_rate)
        low = jnp.asarray([r[0] for r in ranges])
        high = jnp.asarray([r[1] for r in ranges])
        return jax.random.uniform(rng, (3,), minval=low, maxval=high)

    def _frame(self, data: Any, command: jax.Array, last_action: jax.Array) -> jax.Array:
        quat = data.qpos[3:7]
        gravity = rotate_inverse(quat, jnp.asarray([0.0, 0.0, -1.0]))
        return jnp.concatenate([
            command,
            data.qvel[3:6] * 0.25,
            gravity,
            data.qpos[self._qpos_index] - self._home_qpos[self._qpos_index],
            data.qvel[self._dof_index] * 0.05,
            last_action,
        ])

    def _observe(self, frame: jax.Array, previous: jax.Array | None) -> jax.Array:
        if previous is None:
            return jnp.tile(frame, self.config.obs_history)
        return jnp.concatenate([frame, previous[:-FRAME_SIZE]])

    # -- reset and step ------------------------------------------------------------------------

    def reset(self, rng: jax.Array) -> State:
        rng, key = jax.random.split(rng)
        return self.reset_with_command(rng, self.sample_command(key))

    def reset_with_command(self, rng: jax.Array, command: jax.Array) -> State:
        """Reset to the ``home`` pose with a given command (evaluation, expert rollouts)."""
        data = self.pipeline_init(self._home_qpos, jnp.zeros(self.sys.nv), ctrl=self._home_ctrl)
        zeros12 = jnp.zeros(self.sys.nu)
        info: dict[str, Any] = {
            "rng": rng,
            "command": jnp.asarray(command, dtype=jnp.float32),
            "last_action": zeros12,
            "feet_air_time": jnp.zeros(4),
            "last_contact": jnp.zeros(4, dtype=bool),
            "last_foot_xy": data.geom_xpos[jnp.asarray(self.layout.foot_geoms), :2],
            "step_count": jnp.zeros((), dtype=jnp.int32),
        }
        metrics = {f"reward/{f.name}": jnp.zeros(()) for f in fields(HeuristicScales)
                   if f.name != "tracking_sigma"}
        if self.stl_reward is not None:
            info["stl"] = self.stl_reward.init()
            signals = locomotion_signals(self.layout, data, info["command"])
            terms = jax.eval_shape(self.stl_reward.step, info["stl"], signals, zeros12, zeros12)[2]
            metrics.update({f"stl/{k}": jnp.zeros(v.shape, v.dtype) for k, v in terms.items()})
            metrics["stl/reward"] = jnp.zeros(())
        obs = self._observe(self._frame(data, info["command"], zeros12), None)
        return State(data, obs, jnp.zeros(()), jnp.zeros(()), metrics, info)

    def _fresh_buffers(self, info: dict[str, Any], data: Any) -> dict[str, jax.Array]:
        """The per-episode buffers of ``info`` as ``reset`` makes them."""
        return {
            "last_action": jnp.zeros_like(info["last_action"]),
            "feet_air_time": jnp.zeros_like(info["feet_air_time"]),
            "last_contact": jnp.zeros_like(info["last_contact"]),
            "last_foot_xy": data.geom_xpos[jnp.asarray(self.layout.foot_geoms), :2],
            "step_count": jnp.zeros_like(info["step_count"]),
        }

    def _clear_where(self, flag: jax.Array, info: dict[str, Any], data: Any) -> dict[str, Any]:
        """``info`` with the per-episode buffers (and the STL state) reset where ``flag``."""
        cleared = dict(info)
        for key, fresh in self._fresh_buffers(info, data).items():
            cleared[key] = jnp.where(flag, fresh, info[key])
        if self.stl_reward is not None:
            cleared["stl"] = self.stl_reward.reset_where(flag, info["stl"])
        return cleared

    def step(self, state: State, action: jax.Array) -> State:
        info = dict(state.info)
        data0 = state.pipeline_state
        if "steps" in info:  # Brax's EpisodeWrapper: 0 on the first step after any reset.
            restarted = info["steps"] == 0
            info = self._clear_where(restarted, info, data0)
        else:
            restarted = jnp.zeros((), dtype=bool)
        rng, key = jax.random.split(info["rng"])
        period = self.config.command_resample_steps
        due = restarted
        if period > 0:
            due = due | ((info["step_count"] > 0) & (info["step_count"] % period == 0))
        info["command"] = jnp.where(due, self.sample_command(key), info["command"])
        info["rng"] = rng

        action = jnp.clip(action, -1.0, 1.0)
        target = self._home_ctrl + action * self.config.action_scale
        data = self.pipeline_step(data0, jnp.clip(target, self._ctrl_low, self._ctrl_high))

        signals = locomotion_signals(self.layout, data, info["command"])
        done = self._fallen(data)
        metrics = dict(state.metrics)
        if self.stl_reward is None:
            reward, terms = self._heuristic(data, info, signals, action, done)
            metrics.update({f"reward/{k}": v for k, v in terms.items()})
        else:
            heuristic_terms = self._heuristic(data, info, signals, action, done)[1]
            metrics.update({f"reward/{k}": v for k, v in heuristic_terms.items()})
            stl_state, reward, stl_terms = self.stl_reward.step(
                info["stl"], signals, action, info["last_action"])
            info["stl"] = stl_state
            metrics.update({f"stl/{k}": v for k, v in stl_terms.items()})
            metrics["stl/reward"] = reward

        contact = signals["foot_height"] < self.config.contact_clearance
        info["feet_air_time"] = jnp.where(contact, 0.0, info["feet_air_time"] + self.dt)
        info["last_contact"] = contact
        info["last_foot_xy"] = data.geom_xpos[jnp.asarray(self.layout.foot_geoms), :2]
        info["last_action"] = action
        info["step_count"] = info["step_count"] + 1
        info = self._clear_where(done, info, data)

        frame = self._frame(data, info["command"], info["last_action"])
        obs = self._observe(frame, state.obs)
        return state.replace(pipeline_state=data, obs=obs, reward=jnp.asarray(reward),
                             done=done.astype(jnp.float32), metrics=metrics, info=info)

    def _fallen(self, data: Any) -> jax.Array:
        up = rotate_inverse(data.qpos[3:7], jnp.asarray([0.0, 0.0, 1.0]))
        world_up_z = jnp.dot(up, jnp.asarray([0.0, 0.0, 1.0]))
        fallen: jax.Array = ((data.qpos[2] < self.config.fall_height)
                             | (world_up_z < self.config.fall_up_z))
        return fallen

    def _heuristic(
        self, data: Any, info: dict[str, Any], signals: Signals, action: jax.Array,
        done: jax.Array,
    ) -> tuple[jax.Array, dict[str, jax.Array]]:
        """The standard Barkour joystick terms; returns (clipped total * dt, weighted terms)."""
        s = self.config.scales
        command = info["command"]
        lin, ang = signals["base_lin_vel"], signals["base_ang_vel"]
        roll, pitch = roll_pitch(data.qpos[3:7])
        torque = signals["joint_torque"]
        contact = signals["foot_height"] < self.config.contact_clearance
        first_contact = contact & ~info["last_contact"]
        moving = jnp.linalg.norm(command[:2]) > 0.05
        foot_xy = data.geom_xpos[jnp.asarray(self.layout.foot_geoms), :2]
        foot_speed_sq = jnp.sum(((foot_xy - info["last_foot_xy"]) / self.dt) ** 2, axis=-1)
        joint_offset = data.qpos[self._qpos_index] - self._home_qpos[self._qpos_index]
        raw = {
            "tracking_lin_vel": jnp.exp(-jnp.sum((command[:2] - lin[:2]) ** 2)
                                        / s.tracking_sigma),
            "tracking_ang_vel": jnp.exp(-((command[2] - ang[2]) ** 2) / s.tracking_sigma),
            "lin_vel_z": lin[2] ** 2,
            "ang_vel_xy": jnp.sum(ang[:2] ** 2),
            "orientation": jnp.sin(roll) ** 2 + jnp.sin(pitch) ** 2,
            "torques": jnp.sqrt(jnp.sum(torque**2)) + jnp.sum(jnp.abs(torque)),
            "action_rate": jnp.sum((action - info["last_action"]) ** 2),
            "stand_still": jnp.sum(jnp.abs(joint_offset))
            * (jnp.linalg.norm(command[:2]) < 0.1),
            "feet_air_time": jnp.sum((info["feet_air_time"] + self.dt - 0.1) * first_contact)
            * moving,
            "foot_slip": jnp.sum(foot_speed_sq * contact),
            "termination": done & (info["step_count"] < 500),
        }
        terms = {k: getattr(s, k) * jnp.asarray(v, dtype=jnp.float32) for k, v in raw.items()}
        total = jnp.clip(sum(terms.values()) * self.dt, 0.0, 1e4)
        return total, terms


def domain_randomize(
    sys: base.System,
    rng: jax.Array,
    friction_range: tuple[float, float] = (0.6, 1.4),
    gain_range: tuple[float, float] = (-5.0, 5.0),
) -> tuple[base.System, base.System]:
    """Batched systems for ``rng`` [n, 2]: friction ~ U(friction_range) on every geom, actuator
    gain += U(gain_range) with the position bias ``-gain`` (Appendix "Hyperparameters and Domain
    Randomization"). Returns ``(systems, in_axes)`` as Brax's ``randomization_fn`` expects."""

    def one(key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        key_friction, key_gain = jax.random.split(key)
        friction = jax.random.uniform(key_friction, (), minval=friction_range[0],
                                      maxval=friction_range[1])
        offset = jax.random.uniform(key_gain, (), minval=gain_range[0], maxval=gain_range[1])
        gain = sys.actuator_gainprm[:, 0] + offset
        return (
            sys.geom_friction.at[:, 0].set(friction),
            sys.actuator_gainprm.at[:, 0].set(gain),
            sys.actuator_biasprm.at[:, 1].set(-gain),
        )

    friction, gainprm, biasprm = jax.vmap(one)(rng)
    batched = sys.tree_replace({
        "geom_friction": friction, "actuator_gainprm": gainprm, "actuator_biasprm": biasprm,
    })
    in_axes = jax.tree_util.tree_map(lambda _: None, sys)
    in_axes = in_axes.tree_replace({
        "geom_friction": 0, "actuator_gainprm": 0, "actuator_biasprm": 0,
    })
    return batched, in_axes


RandomizationFn = Callable[[base.System, jax.Array], tuple[base.System, base.System]]
