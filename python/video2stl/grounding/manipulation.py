"""Manipulation predicate library (paper Sec. 4.1 vocabulary; Appendix "Example Grounding -
PushCube").

Signals follow ``docs/DATASETS.md``: ``<role>_pos`` ``[T,3]`` for each entity role (effector,
object, goal, receptacle, handle, ...), ``object_quat`` ``[T,4]`` (w, x, y, z), ``grasped``
``[T]`` (0/1), ``support_z`` ``[T]`` (the object-centre height when resting on the support),
``<role>_qpos`` ``[T]`` for an articulated part. The PushCube quantities are exactly the
appendix's::

    d_eo(t)   = ||p_e(t) - p_o(t)||_2             d_g(t) = ||p_o,xy(t) - p_g,xy||_2
    d_disp(t) = ||p_o,xy(t) - p_o,xy(0)||_2        P(t)   = d_g(0) - d_g(t)
    m(t)      = ||p_o,xy(t) - p_o,xy(t-1)||_2      (m(0) = 0: no previous sample)

    Near = delta_near - d_eo            Toward_goal = P - delta_progress
    Displaced = d_disp - delta_displaced  At_goal = delta_goal - d_g
    On_support = delta_z - |z_o - z_support|   Static = delta_static - m
    Engaged = min(Near, m - delta_engaged)

The remaining predicates follow the same principle (Sec. 4.3): Grasped = delta_grasp while
g = 1 and min(-delta_grasp, delta_grasp - d_eo) otherwise, Released = min((1 - 2g) delta_release,
d_eo - delta_release) (the 0/1 flag g in metres, see :class:`Grasped`), Upright = delta_upright -
theta (tilt of the object's body axis from world z, from the quaternion), In_receptacle =
delta_in - ||p_o - p_r||, Open = q - delta_open.

Where each quantile is taken from (the sample rules): the manipulated entity's *interaction
phase* — from the first step its planar displacement from its start reaches
``interaction_start`` (5 %) of its final displacement to the first step it reaches
``interaction_end`` (95 %), the part of the trajectory where the effector moves it — and the
*terminal phase* after that to the last step. ``docs/GROUNDING.md`` has the table per predicate.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from video2stl.datasets import Trajectory
from video2stl.grounding.config import GroundingConfig
from video2stl.grounding.frames import SignalFrame
from video2stl.grounding.locomotion import otsu_split
from video2stl.grounding.predicates import (
    Atom,
    Domain,
    Feature,
    SampleRule,
    Term,
    TermPredicate,
    check_roles,
)
from video2stl.grounding.quantiles import FloatArray, GroundingError

ROLES = ("effector", "object", "receptacle", "handle", "articulated_part", "goal", "support")
"""Entity roles of the manipulation ontology (Sec. 4.1)."""

_NON_EFFECTOR = tuple(r for r in ROLES if r != "effector")


def _position(frame_view: Mapping[str, FloatArray], role: str) -> FloatArray:
    name = f"{role}_pos"
    if name not in frame_view:
        raise GroundingError(
            f"signal {name!r} (position of the {role}) is needed but missing; "
            f"available signals: {sorted(frame_view)}"
        )
    return frame_view[name]


def _planar_norm(delta: FloatArray) -> FloatArray:
    return np.asarray(np.linalg.norm(delta[..., :2], axis=-1), dtype=np.float64)


def distance(frame: SignalFrame, atom: Atom) -> FloatArray:
    """``||p_a(t) - p_b(t)||_2`` for ``Name(a, b)``."""
    a, b = atom.args[0], atom.args[1]
    delta = _position(frame.current, a) - _position(frame.current, b)
    return np.asarray(np.linalg.norm(delta, axis=-1), dtype=np.float64)


def effector_distance(frame: SignalFrame, atom: Atom) -> FloatArray:
    """``d_eo(t)`` between the effector and the atom's (first) entity argument."""
    delta = _position(frame.current, "effector") - _position(frame.current, atom.args[-1])
    return np.asarray(np.linalg.norm(delta, axis=-1), dtype=np.float64)


def goal_distance(frame: SignalFrame, atom: Atom) -> FloatArray:
    """Planar ``d_g(t) = ||p_o,xy(t) - p_g,xy(t)||_2``."""
    return _planar_norm(_position(frame.current, atom.args[0]) - _position(frame.current, "goal"))


def displacement(frame: SignalFrame, atom: Atom) -> FloatArray:
    """Planar ``d_disp(t) = ||p_o,xy(t) - p_o,xy(0)||_2``."""
    role = atom.args[0]
    return _planar_norm(_position(frame.current, role) - _position(frame.first, role))


def progress(frame: SignalFrame, atom: Atom) -> FloatArray:
    """Cumulative goal progress ``P(t) = d_g(0) - d_g(t)``."""
    role = atom.args[0]
    start = _planar_norm(_position(frame.first, role) - _position(frame.first, "goal"))
    return start - goal_distance(frame, atom)


def motion(frame: SignalFrame, atom: Atom) -> FloatArray:
    """Instantaneous planar motion ``m(t) = ||p_xy(t) - p_xy(t-1)||_2`` of the last argument."""
    role = atom.args[-1]
    return _planar_norm(_position(frame.current, role) - _position(frame.previous, role))


def support_offset(frame: SignalFrame, atom: Atom) -> FloatArray:
    """``|z_o(t) - z_support(t)|``."""
    z = _position(frame.current, atom.args[0])[..., 2]
    return np.abs(z - frame.now("support_z"))


def grasp_flag(frame: SignalFrame, atom: Atom) -> FloatArray:
    """The 0/1 grasp flag ``g(t)``."""
    return frame.now("grasped")


AXES = ("x", "y", "z")


def up_component(quaternion: FloatArray, axis: str) -> FloatArray:
    """World-z component of the body ``axis`` rotated by unit quaternions ``[..., 4]`` (wxyz)."""
    w, x, y, z = (quaternion[..., i] for i in range(4))
    if axis == "x":
        return 2.0 * (x * z - w * y)
    if axis == "y":
        return 2.0 * (y * z + w * x)
    return 1.0 - 2.0 * (x * x + y * y)


def axis_tilt(quaternion: FloatArray, axis: str, either_end: bool = False) -> FloatArray:
    """Angle (rad) of the body ``axis`` of unit quaternions ``[..., 4]`` (wxyz) from world z: of
    the axis's positive direction from +z (0 to pi), or with ``either_end`` of the axis line from
    the vertical (0 to pi/2, either end up)."""
    up = up_component(quaternion, axis)
    if either_end:
        up = np.abs(up)
    return np.asarray(np.arccos(np.clip(up, -1.0, 1.0)), dtype=np.float64)


def tilt(axis: str, either_end: bool = False) -> Feature:
    """:func:`axis_tilt` of the object's ``object_quat`` signal."""

    def feature(frame: SignalFrame, atom: Atom) -> FloatArray:
        return axis_tilt(frame.now(f"{atom.args[0]}_quat"), axis, either_end)

    return feature


def joint_position(frame: SignalFrame, atom: Atom) -> FloatArray:
    """The articulated part's joint position ``q(t)`` (signal ``<role>_qpos``)."""
    return frame.now(f"{atom.args[0]}_qpos")


def entity_track(trajectory: Trajectory, role: str) -> FloatArray:
    """Displacement of ``role`` from its start over the trajectory: planar for ``<role>_pos``,
    absolute for a joint ``<role>_qpos``."""
    signals = trajectory.signals
    if f"{role}_pos" in signals:
        return _planar_norm(signals[f"{role}_pos"] - signals[f"{role}_pos"][:1])
    if f"{role}_qpos" in signals:
        q = signals[f"{role}_qpos"].reshape(trajectory.length, -1)
        return np.asarray(np.linalg.norm(q - q[:1], axis=-1), dtype=np.float64)
    raise GroundingError(
        f"the phases of the {role} need signal '{role}_pos' or '{role}_qpos'; "
        f"available signals: {sorted(signals)}"
    )


def phase_bounds(
    trajectory: Trajectory, role: str, config: GroundingConfig
) -> tuple[int, int] | None:
    """``(t_start, t_end)`` of ``role``'s interaction phase, or None if it never moves."""
    track = entity_track(trajectory, role)
    final = float(track[-1])
    if not final > 0.0:
        return None
    start = int(np.argmax(track >= config.interaction_start * final))
    end = int(np.argmax(track >= config.interaction_end * final))
    return start, max(start, end)


@dataclass(frozen=True)
class InteractionPhase(SampleRule):
    """Samples of the interaction phase of the entity named by argument ``index``."""

    index: int

    def describe(self) -> str:
        return f"interaction phase of argument {self.index + 1}"

    def select(
        self, trajectory: Trajectory, atom: Atom, values: FloatArray, config: GroundingConfig
    ) -> FloatArray:
        bounds = phase_bounds(trajectory, atom.args[self.index], config)
        return values[:0] if bounds is None else values[bounds[0] : bounds[1] + 1]


@dataclass(frozen=True)
class TerminalPhase(SampleRule):
    """Samples from the end of argument ``index``'s interaction phase to the last step."""

    index: int

    def describe(self) -> str:
        return f"terminal phase of argument {self.index + 1}"

    def select(
        self, trajectory: Trajectory, atom: Atom, values: FloatArray, config: GroundingConfig
    ) -> FloatArray:
        bounds = phase_bounds(trajectory, atom.args[self.index], config)
        return values[:0] if bounds is None else values[bounds[1] :]


@dataclass(frozen=True)
class TrajectoryMaximum(SampleRule):
    """One value per trajectory: its largest value (a persistent property's worst case)."""

    def describe(self) -> str:
        return "per-trajectory maximum over all samples (persistent property)"

    def select(
        self, trajectory: Trajectory, atom: Atom, values: FloatArray, config: GroundingConfig
    ) -> FloatArray:
        return np.asarray(values.max(keepdims=True), dtype=np.float64)


@dataclass(frozen=True)
class SettledSamples(SampleRule):
    """The samples after the last step of the faster of the two classes of the trajectory's
    values (Otsu's split, as the locomotion stance/swing rule): for the object's per-step motion,
    the steps after it was last moved at handling speed — settling and at rest. For an object
    that was carried, also only after the last grasped step: the slow final approach of a fast
    carry falls below the split but is handling, not settling. ``m(0) = 0`` (no previous sample)
    is left out; a constant signal contributes all its samples."""

    def describe(self) -> str:
        return ("samples after the last one above the per-trajectory Otsu split of the signal "
                "and after the last grasped step (settled)")

    def select(
        self, trajectory: Trajectory, atom: Atom, values: FloatArray, config: GroundingConfig
    ) -> FloatArray:
        moving = values[1:]
        split = otsu_split(moving)
        start = 0 if split is None else int(np.flatnonzero(moving >= split)[-1]) + 1
        flag = trajectory.signals.get("grasped")
        if flag is not None and np.any(flag == 1.0):
            # moving[i] is the motion into step i + 1: the last grasped step k ends at moving[k].
            start = max(start, int(np.flatnonzero(flag == 1.0)[-1]))
        return moving[start:]


@dataclass(frozen=True)
class RestingMaximum(SampleRule):
    """One value per trajectory: its largest value while the object rests on its support —
    after the last grasped step for an object that was carried (no longer held up by the
    gripper), over the whole trajectory for one that was never grasped (pushed along it)."""

    def describe(self) -> str:
        return ("per-trajectory maximum after the last grasped = 1 step (all samples if never "
                "grasped)")

    def select(
        self, trajectory: Trajectory, atom: Atom, values: FloatArray, config: GroundingConfig
    ) -> FloatArray:
        flag = trajectory.signals.get("grasped")
        start = 0
        if flag is not None and np.any(flag == 1.0):
            start = int(np.flatnonzero(flag == 1.0)[-1]) + 1
        tail = values[start:]
        return values[:0] if tail.size == 0 else np.asarray(tail.max(keepdims=True),
                                                            dtype=np.float64)


@dataclass(frozen=True)
class WhileGrasped(SampleRule):
    """Samples where the grasp flag is set."""

    def describe(self) -> str:
        return "samples with grasped = 1"

    def select(
        self, trajectory: Trajectory, atom: Atom, values: FloatArray, config: GroundingConfig
    ) -> FloatArray:
        flag = trajectory.signals.get("grasped")
        return values[:0] if flag is None else values[flag == 1.0]


@dataclass(frozen=True)
class AfterRelease(SampleRule):
    """Samples after the last step with the grasp flag set (trajectories that grasp at all)."""

    def describe(self) -> str:
        return "samples after the last grasped = 1 step"

    def select(
        self, trajectory: Trajectory, atom: Atom, values: FloatArray, config: GroundingConfig
    ) -> FloatArray:
        flag = trajectory.signals.get("grasped")
        if flag is None or not np.any(flag == 1.0):
            return values[:0]
        return values[int(np.flatnonzero(flag == 1.0)[-1]) + 1 :]


class _Manipulation(TermPredicate):
    domain: Domain = "manipulation"
    roles: tuple[tuple[str, ...], ...]
    formula: str

    def check(self, atom: Atom) -> None:
        check_roles(atom, self.roles)
        if len(atom.args) == 2 and atom.args[0] == atom.args[1]:
            raise GroundingError(f"{atom.text}: the two arguments must name different roles")

    def describe(self, atom: Atom) -> str:
        text = self.formula
        for index, role in enumerate(atom.args):
            text = text.replace(f"<{index}>", role)
        return text


class Near(_Manipulation):
    name, meaning = "Near", "a is close to b"
    roles = (ROLES, ROLES)
    formula = "delta_near - ||<0>_pos - <1>_pos||_2"

    def terms(self, atom: Atom) -> Sequence[Term]:
        if "effector" in atom.args:
            other = 1 if atom.args[0] == "effector" else 0
            rule: SampleRule = InteractionPhase(other)
        else:
            rule = TerminalPhase(0)
        return (Term("delta_near", distance, f"||{atom.args[0]}_pos - {atom.args[1]}_pos||_2",
                     "upper", rule),)


class Engaged(_Manipulation):
    name, meaning = "Engaged", "the effector is near x and x moves"
    roles = (("effector",), _NON_EFFECTOR)
    formula = "min(delta_near - ||effector_pos - <1>_pos||_2, m_<1> - delta_engaged)"

    def terms(self, atom: Atom) -> Sequence[Term]:
        x = atom.args[1]
        return (
            Term("delta_near", effector_distance, f"||effector_pos - {x}_pos||_2", "upper",
                 InteractionPhase(1)),
            Term("delta_engaged", motion, f"m(t) = ||{x}_pos,xy(t) - {x}_pos,xy(t-1)||_2",
                 "lower", InteractionPhase(1)),
        )


def flag_in_metres(flag_margin: FloatArray, distance_margin: FloatArray,
                   delta: float) -> FloatArray:
    """``min(2 (g - 1/2) delta, distance margin)``: the flag term ``g - 1/2`` (or ``1/2 - g``)
    scaled to ``±delta`` metres, so the distance term, not the flag, sets the margin while the
    effector is more than ``2 delta`` from where the flag can flip. With the flag left at
    ``±1/2`` a Grasped margin is −0.5 wherever the gripper is until a grasp happens, and every
    formula that reads it is flat over the whole approach (PlaceSphere's reaching formula φ1
    ``Near(e,o) AND F Grasped(o)`` among them); in metres it rises as the gripper closes in, and
    its sign is unchanged."""
    return np.minimum(2.0 * delta * flag_margin, distance_margin)


class Grasped(_Manipulation):
    """The object is held (ontology: "securely held by the effector"): the simulator's grasp
    flag, which ManiSkill sets from both fingers' contact forces on the object. While it is set
    the margin is ``+delta_grasp``; while it is clear, ``min(-delta_grasp, delta_grasp - d_eo)``,
    which rises as the effector approaches until it is within ``2 delta_grasp`` of the object.

    ``delta_grasp`` is the Q0.95 of ``d_eo`` on grasped samples: the offset of a successful grasp.
    It sets the margin's scale and the approach term, not the sign. An earlier rule also required
    ``d_eo <= delta_grasp`` while grasped. ``d_eo`` is nearly constant over one grasp (StackCube:
    1.5–4.1 mm, a different offset in each trajectory), so that rule made the predicate false for
    the whole grasp of about 5 % of the successful trajectories. On StackCube that put the
    held-out Q0.10 of both grasping formulas at −1.2e−6, and the filter removed them."""

    name, meaning = "Grasped", "the grasp flag is set (approach shaped by the effector distance)"
    roles = (("object",),)
    formula = ("delta_grasp if grasped = 1, else min(-delta_grasp, delta_grasp - "
               "||effector_pos - <0>_pos||_2)")

    def terms(self, atom: Atom) -> Sequence[Term]:
        return (
            Term("flag_grasped", grasp_flag, "grasped", "lower", WhileGrasped(), fixed=0.5),
            Term("delta_grasp", effector_distance, f"||effector_pos - {atom.args[0]}_pos||_2",
                 "upper", WhileGrasped()),
        )

    def margin(self, atom: Atom, frame: SignalFrame, values: Mapping[str, float]) -> FloatArray:
        flag, near = (term.margin(frame, atom, values) for term in self.terms(atom))
        delta = values["delta_grasp"]
        return np.where(flag > 0.0, delta, flag_in_metres(flag, near, delta))


class Released(_Manipulation):
    name, meaning = "Released", "the grasp flag is clear and the effector has moved off"
    roles = (("object",),)
    formula = "min((1 - 2 grasped) delta_release, ||effector_pos - <0>_pos||_2 - delta_release)"

    def terms(self, atom: Atom) -> Sequence[Term]:
        return (
            Term("flag_released", grasp_flag, "grasped", "upper", AfterRelease(), fixed=0.5),
            Term("delta_release", effector_distance, f"||effector_pos - {atom.args[0]}_pos||_2",
                 "lower", AfterRelease()),
        )

    def margin(self, atom: Atom, frame: SignalFrame, values: Mapping[str, float]) -> FloatArray:
        flag, off = (term.margin(frame, atom, values) for term in self.terms(atom))
        return flag_in_metres(flag, off, values["delta_release"])


class Displaced(_Manipulation):
    name, meaning = "Displaced", "the object has moved away from its start"
    roles = (("object",),)
    formula = "||<0>_pos,xy(t) - <0>_pos,xy(0)||_2 - delta_displaced"

    def terms(self, atom: Atom) -> Sequence[Term]:
        o = atom.args[0]
        return (Term("delta_displaced", displacement, f"d_disp(t) = ||{o}_pos,xy(t) - "
                     f"{o}_pos,xy(0)||_2", "lower", TerminalPhase(0)),)


class TowardGoal(_Manipulation):
    name, meaning = "Toward_goal", "the object has come closer to the goal"
    roles = (("object",),)
    formula = "(d_g(0) - d_g(t)) - delta_progress, d_g = ||<0>_pos,xy - goal_pos,xy||_2"

    def terms(self, atom: Atom) -> Sequence[Term]:
        return (Term("delta_progress", progress, "P(t) = d_g(0) - d_g(t)", "lower",
                     InteractionPhase(0)),)


class AtGoal(_Manipulation):
    name, meaning = "At_goal", "the object is in the goal region"
    roles = (("object",),)
    formula = "delta_goal - ||<0>_pos,xy - goal_pos,xy||_2"

    def terms(self, atom: Atom) -> Sequence[Term]:
        return (Term("delta_goal", goal_distance,
                     f"d_g(t) = ||{atom.args[0]}_pos,xy - goal_pos,xy||_2", "upper",
                     TerminalPhase(0)),)


class OnSupport(_Manipulation):
    name, meaning = "On_support", "the object rests on the support"
    roles = (("object",), ("support",))
    formula = "delta_z - |<0>_pos,z - support_z|"

    def __init__(self, samples: str = "resting", floor: float | None = None) -> None:
        if samples not in ("resting", "trajectory"):
            raise GroundingError(f"support samples must be 'resting' or 'trajectory', got "
                                 f"{samples!r}")
        self.samples = samples
        self.floor = floor

    def terms(self, atom: Atom) -> Sequence[Term]:
        rule: SampleRule = RestingMaximum() if self.samples == "resting" \
            else TrajectoryMaximum()
        return (Term("delta_z", support_offset, f"|{atom.args[0]}_pos,z - support_z|", "upper",
                     rule, floor=self.floor),)


class InReceptacle(_Manipulation):
    name, meaning = "In_receptacle", "the object is inside the receptacle"
    roles = (("object",), ("receptacle",))
    formula = "delta_in - ||<0>_pos - <1>_pos||_2"

    def terms(self, atom: Atom) -> Sequence[Term]:
        return (Term("delta_in", distance, f"||{atom.args[0]}_pos - {atom.args[1]}_pos||_2",
                     "upper", TerminalPhase(0)),)


class Static(_Manipulation):
    name, meaning = "Static", "x is at rest"
    roles = (ROLES,)
    formula = "delta_static - ||<0>_pos,xy(t) - <0>_pos,xy(t-1)||_2"

    def __init__(self, samples: str = "settled") -> None:
        if samples not in ("settled", "terminal"):
            raise GroundingError(f"static samples must be 'settled' or 'terminal', got "
                                 f"{samples!r}")
        self.samples = samples

    def terms(self, atom: Atom) -> Sequence[Term]:
        x = atom.args[0]
        rule: SampleRule = SettledSamples() if self.samples == "settled" else TerminalPhase(0)
        return (Term("delta_static", motion, f"m(t) = ||{x}_pos,xy(t) - {x}_pos,xy(t-1)||_2",
                     "upper", rule),)


class Upright(_Manipulation):
    name, meaning = "Upright", "the object's axis is close to vertical"
    roles = (("object",),)
    formula = "delta_upright - theta(t), theta = tilt of the body axis from world z"

    def __init__(self, axis: str = "z", quantile: float | None = None,
                 cap: float | None = None, ends: str = "one") -> None:
        if axis not in AXES:
            raise GroundingError(f"upright axis must be one of x, y, z, got {axis!r}")
        if ends not in ("one", "either"):
            raise GroundingError(f"upright ends must be one or either, got {ends!r}")
        self.axis = axis
        self.quantile = quantile
        self.cap = cap
        self.ends = ends

    def terms(self, atom: Atom) -> Sequence[Term]:
        signal = (f"theta(t) = angle({self.axis}-axis of {atom.args[0]}_quat, world z)"
                  if self.ends == "one" else
                  f"theta(t) = angle({self.axis}-axis line of {atom.args[0]}_quat, vertical; "
                  "either end up)")
        return (Term("delta_upright", tilt(self.axis, either_end=self.ends == "either"), signal,
                     "upper", TerminalPhase(0), quantile=self.quantile, cap=self.cap),)


class Open(_Manipulation):
    name, meaning = "Open", "the articulated part is open"
    roles = (("articulated_part",),)
    formula = "<0>_qpos - delta_open"

    def terms(self, atom: Atom) -> Sequence[Term]:
        return (Term("delta_open", joint_position, f"{atom.args[0]}_qpos", "lower",
                     TerminalPhase(0)),)


def manipulation_library(config: GroundingConfig) -> dict[str, TermPredicate]:
    """Every manipulation predicate definition, by name."""
    definitions: list[TermPredicate] = [
        Near(), Engaged(), Grasped(), Released(), Displaced(), TowardGoal(), AtGoal(),
        OnSupport(config.support_samples, config.support_min), InReceptacle(),
        Static(config.static_samples),
        Upright(config.upright_axis, config.upright_quantile, config.upright_max,
                config.upright_ends), Open(),
    ]
    return {d.name: d for d in definitions}
