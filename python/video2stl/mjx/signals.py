"""The locomotion signals of ``video2stl.datasets`` from an MJX state, in JAX.

One env, no batch axis (Brax vmaps it). :class:`SignalLayout` holds the model indices the
signals need, found by name in a ``mujoco.MjModel`` of the Barkour vb naming
(:mod:`video2stl.mjx.quadruped_model`); :func:`locomotion_signals` evaluates
:data:`video2stl.datasets.LOCOMOTION_SIGNALS` on an ``mjx.Data``:

* ``foot_height`` [4] — clearance of each foot sphere above the ground (centre height minus
  radius), FL, FR, HL, HR;
* ``trunk_height`` — torso height; ``trunk_pitch``, ``trunk_roll`` — torso Euler angles
  (rad, z-y-x convention);
* ``joint_torque`` [12] — actuator forces in the model's actuator order;
* ``base_lin_vel``, ``base_ang_vel`` [3] — torso velocities in the torso frame;
* ``command`` [3] — the commanded (v_x, v_y, yaw rate).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from video2stl.mjx.quadruped_model import FOOT_SITES

Signals = dict[str, jax.Array]


class LayoutError(ValueError):
    """The model lacks a body, site, joint or geom the signals need; the message names it."""


@dataclass(frozen=True)
class SignalLayout:
    """Model indices behind the signals; built once per model by :meth:`from_model`."""

    foot_geoms: tuple[int, ...]
    foot_radius: tuple[float, ...]
    actuator_dofs: tuple[int, ...]
    actuator_qpos: tuple[int, ...]
    torso_body: int
    total_mass: float
    gravity: float

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> SignalLayout:
        torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso")
        if torso < 0:
            raise LayoutError("the model has no body named 'torso'")
        if model.body_jntnum[torso] < 1 or model.jnt_type[model.body_jntadr[torso]] != 0:
            raise LayoutError("body 'torso' must carry a free joint (qpos[0:7], qvel[0:6])")
        geoms, radii = [], []
        for site_name in FOOT_SITES:
            site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site_name)
            if site < 0:
                raise LayoutError(f"the model has no site named {site_name!r}")
            body = int(model.site_bodyid[site])
            spheres = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body
                       and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
                       and model.geom_conaffinity[g] | model.geom_contype[g]]
            if len(spheres) != 1:
                raise LayoutError(
                    f"site {site_name!r}: expected one colliding sphere geom in its body, "
                    f"found {len(spheres)}"
                )
            geoms.append(spheres[0])
            radii.append(float(model.geom_size[spheres[0], 0]))
        if model.nu != 12:
            raise LayoutError(f"the model must have 12 actuators, has {model.nu}")
        joints = [int(model.actuator_trnid[a, 0]) for a in range(model.nu)]
        return cls(
            foot_geoms=tuple(geoms),
            foot_radius=tuple(radii),
            actuator_dofs=tuple(int(model.jnt_dofadr[j]) for j in joints),
            actuator_qpos=tuple(int(model.jnt_qposadr[j]) for j in joints),
            torso_body=int(torso),
            total_mass=float(np.sum(model.body_mass)),
            gravity=float(np.linalg.norm(model.opt.gravity)),
        )


def rotate_inverse(quat: jax.Array, vector: jax.Array) -> jax.Array:
    """``vector`` (world frame) in the frame of the unit quaternion ``quat`` (w, x, y, z)."""
    w, axis = quat[0], -quat[1:]
    t = 2.0 * jnp.cross(axis, vector)
    return vector + w * t + jnp.cross(axis, t)


def roll_pitch(quat: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Roll and pitch (rad) of the z-y-x Euler decomposition of ``quat`` (w, x, y, z)."""
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    roll = jnp.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = jnp.arcsin(jnp.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    return roll, pitch


def locomotion_signals(layout: SignalLayout, data: Any, command: jax.Array) -> Signals:
    """The :data:`video2stl.datasets.LOCOMOTION_SIGNALS` of one env at the current step."""
    quat = data.qpos[3:7]
    roll, pitch = roll_pitch(quat)
    centre = data.geom_xpos[jnp.asarray(layout.foot_geoms), 2]
    return {
        "foot_height": centre - jnp.asarray(layout.foot_radius, dtype=centre.dtype),
        "trunk_height": data.qpos[2],
        "trunk_pitch": pitch,
        "trunk_roll": roll,
        "joint_torque": data.actuator_force,
        "base_lin_vel": rotate_inverse(quat, data.qvel[0:3]),
        "base_ang_vel": data.qvel[3:6],
        "command": command,
    }


def mechanical_power(layout: SignalLayout, data: Any) -> jax.Array:
    """``sum_j |tau_j * qdot_j|`` over the actuated joints (W): the CoT's energy rate."""
    velocity = data.qvel[jnp.asarray(layout.actuator_dofs)]
    return jnp.sum(jnp.abs(data.actuator_force * velocity))
