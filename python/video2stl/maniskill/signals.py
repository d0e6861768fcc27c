"""ManiSkill3 state -> the manipulation signals the grounded predicates read (paper Sec. 4.3).

One function per task turns the state of a ManiSkill env (``env.unwrapped``: actor poses, the
Panda TCP, the goal, ``agent.is_grasping``) into the signal dict of :mod:`video2stl.datasets`,
every array batched over the env's own ``num_envs`` axis (ManiSkill's state tensors are batched
even for one CPU env). Expert collection and training both call :func:`signals_from_env`, so the
bank is grounded on and rewarded by the very same signals. Standard signals (quaternions w, x, y,
z; the ``Appendix "Example Grounding - PushCube"`` quantities are computed from them by the
predicates, per-step motion from consecutive samples):

=================  ==============================================================================
``object_pos``     the manipulated object's centre: PushCube's cube, StackCube's red cube A,
                   LiftPegUpright's peg, PlaceSphere's sphere
``object_quat``    its orientation (``Upright`` reads the tilt of a body axis from it)
``effector_*``     the Panda TCP link's position, orientation and linear velocity
``goal_pos``       PushCube: the goal region's centre; StackCube: where cube A's centre is when
                   stacked (cube B's centre raised by one cube size); LiftPegUpright: where the
                   peg's centre is when it stands upright on its lower end (that end's xy, the
                   peg's half length as z), so the planar goal distance is the peg's horizontal
                   half extent ``0.12 sin(tilt)``; PlaceSphere: the sphere's resting centre in the
                   bin (= ``receptacle_pos``)
``grasped``        ``agent.is_grasping(object)`` (ManiSkill's own test), 0/1
``support_z``      the object-centre height at which the object rests on its support: the table
                   (top at z = 0) for PushCube (cube half size, as the embedded PushCube data),
                   PlaceSphere (sphere radius) and LiftPegUpright (the peg box's lowest point
                   touches the table: ``sum_i h_i |R_zi|`` over its half sizes ``h``, so it holds
                   lying, tilted and upright); cube B's top for StackCube
``task_success``   ManiSkill's ``evaluate()["success"]`` of the same state, 0/1
=================  ==============================================================================

Task-specific extras: ``support_pos`` (StackCube: cube B's centre) and ``receptacle_pos``
(PlaceSphere: the sphere's resting centre in the bin, where ManiSkill's success test and dense
reward put it).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from video2stl.grounding.artifact import GroundedBank
from video2stl.grounding.manipulation import AXES, up_component
from video2stl.maniskill.tasks import TaskSpec, task_spec

FloatArray = npt.NDArray[np.float64]
SignalDict = dict[str, FloatArray]
Info = Mapping[str, Any] | None

GRASP_PREDICATES = frozenset({"Grasped", "Released"})
"""The manipulation predicates whose margins read the ``grasped`` signal."""

STANDARD_NAMES = ("object_pos", "object_quat", "effector_pos", "effector_quat", "effector_vel",
                  "goal_pos", "grasped", "support_z", "task_success")
"""The standard signals every task provides, in this order (the embedded PushCube data's)."""


def _numpy(value: Any) -> FloatArray:
    """A batched torch tensor (any device) or array as float64 numpy, env axis first."""
    if hasattr(value, "detach"):
        value = value.detach().cpu().numpy()
    return np.array(value, dtype=np.float64)


def _rows(value: float, n: int) -> FloatArray:
    return np.full(n, float(value), dtype=np.float64)


def _success(base: Any, info: Info) -> FloatArray:
    """ManiSkill's success flag of the current state: from the step's ``info`` when given."""
    flag = info["success"] if info is not None and "success" in info else base.evaluate()["success"]
    return _numpy(flag)


def _grasped(base: Any, actor: Any, info: Info, key: str | None, grasp: bool) -> FloatArray | None:
    """``agent.is_grasping(actor)``, reusing the value ManiSkill's ``evaluate`` put in ``info``;
    None when it is not there and ``grasp`` is false (the CPU contact query is skipped)."""
    if info is not None and key is not None and key in info:
        return _numpy(info[key])
    return _numpy(base.agent.is_grasping(actor)) if grasp else None


def _common(base: Any, actor: Any, goal_pos: FloatArray, grasped: FloatArray | None,
            support_z: FloatArray, success: FloatArray) -> SignalDict:
    pose, tcp = actor.pose, base.agent.tcp
    tcp_pose = tcp.pose
    signals = {
        "object_pos": _numpy(pose.p),
        "object_quat": _numpy(pose.q),
        "effector_pos": _numpy(tcp_pose.p),
        "effector_quat": _numpy(tcp_pose.q),
        "effector_vel": _numpy(tcp.linear_velocity),
        "goal_pos": goal_pos,
        "grasped": grasped,
        "support_z": support_z,
        "task_success": success,
    }
    return {name: value for name, value in signals.items() if value is not None}


def pushcube_signals(base: Any, info: Info = None, grasp: bool = True) -> SignalDict:
    """PushCube-v1: cube ``obj``, goal ``goal_region``; the cube rests on the table top (z = 0)."""
    n = int(base.num_envs)
    return _common(base, base.obj, _numpy(base.goal_region.pose.p),
                   _grasped(base, base.obj, info, None, grasp), _rows(base.cube_half_size, n),
                   _success(base, info))


def stackcube_signals(base: Any, info: Info = None, grasp: bool = True) -> SignalDict:
    """StackCube-v1: cube A onto cube B; goal and support height are cube B's top."""
    cube_b = _numpy(base.cubeB.pose.p)
    height = 2.0 * float(base.cube_half_size[2])
    stacked = cube_b + np.array([0.0, 0.0, height])
    grasped = _grasped(base, base.cubeA, info, "is_cubeA_grasped", grasp)
    signals = _common(base, base.cubeA, stacked, grasped, stacked[:, 2].copy(),
                      _success(base, info))
    signals["support_pos"] = cube_b
    return signals


def box_rest_height(quat: FloatArray, half_sizes: tuple[float, float, float]) -> FloatArray:
    """Height of a box's centre above the plane it touches with its lowest point: ``sum_i h_i
    |z-component of body axis i|`` for unit quaternions ``[n, 4]`` (w, x, y, z)."""
    heights = [h * np.abs(up_component(quat, axis)) for h, axis in zip(half_sizes, AXES, strict=True)]
    return np.asarray(sum(heights), dtype=np.float64)


def _body_x(quat: FloatArray) -> FloatArray:
    """World direction ``[n, 3]`` of the body x axis of unit quaternions ``[n, 4]`` (w, x, y, z)."""
    w, x, y, z = (quat[:, i] for i in range(4))
    return np.stack([1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)],
                    axis=1)


def liftpegupright_signals(base: Any, info: Info = None, grasp: bool = True) -> SignalDict:
    """LiftPegUpright-v1: the peg (box, long axis body x) should stand upright on the table."""
    peg = base.peg.pose
    centre, quat = _numpy(peg.p), _numpy(peg.q)
    half_length, half_width = float(base.peg_half_length), float(base.peg_half_width)
    axis = _body_x(quat) * half_length
    ends = np.stack([centre + axis, centre - axis], axis=1)
    lower = ends[np.arange(len(centre)), np.argmin(ends[:, :, 2], axis=1)]
    goal = np.concatenate([lower[:, :2], _rows(half_length, len(centre))[:, None]], axis=1)
    rest = box_rest_height(quat, (half_length, half_width, half_width))
    return _common(base, base.peg, goal, _grasped(base, base.peg, info, None, grasp), rest,
                   _success(base, info))


def placesphere_signals(base: Any, info: Info = None, grasp: bool = True) -> SignalDict:
    """PlaceSphere-v1: the sphere into the bin; its resting centre in the bin is goal and
    receptacle (bin centre raised by the bottom block's half thickness and the radius, as
    ManiSkill's ``evaluate`` and dense reward)."""
    n = int(base.num_envs)
    radius = float(base.radius)
    rest = _numpy(base.bin.pose.p) + np.array([0.0, 0.0, float(base.block_half_size[0]) + radius])
    signals = _common(base, base.obj, rest, _grasped(base, base.obj, info, "is_obj_grasped", grasp),
                      _rows(radius, n), _success(base, info))
    signals["receptacle_pos"] = rest.copy()
    return signals


SIGNAL_FUNCTIONS: dict[str, Callable[[Any, Info, bool], SignalDict]] = {
    "PushCube-v1": pushcube_signals,
    "StackCube-v1": stackcube_signals,
    "LiftPegUpright-v1": liftpegupright_signals,
    "PlaceSphere-v1": placesphere_signals,
}


def signals_from_env(
    task: str | TaskSpec, env: Any, info: Info = None, *, grasp: bool = True
) -> SignalDict:
    """The signal dict (``name -> [num_envs, ...]`` float64) of ``env``'s current state.

    ``env`` is a ManiSkill env or any wrapper of one; ``info`` is the ``info`` that ``reset`` or
    ``step`` returned for this very state (its ``success`` and grasp flags are reused instead of
    evaluating them again); without it ManiSkill's ``evaluate()`` is called. ``grasp=False``
    leaves ``grasped`` out where ManiSkill's ``evaluate`` does not compute it (PushCube,
    LiftPegUpright): on the CPU backend ``agent.is_grasping`` costs about as much as a PushCube
    physics step, and banks without ``Grasped`` / ``Released`` never read it.
    """
    spec = task_spec(task)
    base = getattr(env, "unwrapped", env)
    registered = getattr(getattr(base, "spec", None), "id", None)
    if registered is not None and registered != spec.env_id:
        raise ValueError(f"signals for {spec.env_id} asked of a {registered} env")
    return SIGNAL_FUNCTIONS[spec.env_id](base, info, grasp)


def reads_grasp_flag(grounded: GroundedBank) -> bool:
    """Whether the margins of ``grounded`` read ``grasped`` (else ``grasp=False`` is safe)."""
    return any(record.name in GRASP_PREDICATES for record in grounded.predicates)
