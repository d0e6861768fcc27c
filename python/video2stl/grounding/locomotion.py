"""Quadruped locomotion predicate library (paper Sec. 4.1 vocabulary; Appendix tables
``tab:gpt_parameters``, ``tab:qwen_parameters`` and ``tab:gemini_parameters``).

Signals follow ``docs/DATASETS.md``: ``foot_height`` ``[T,4]`` (front_left, front_right,
hind_left, hind_right), ``trunk_height``, ``trunk_pitch``, ``trunk_roll`` ``[T]``,
``joint_torque`` ``[T,12]``, ``base_lin_vel`` / ``base_ang_vel`` ``[T,3]``, ``command``
``[T,3]`` (v_x, v_y, yaw rate). Margins, with ``h_l`` the clearance of leg ``l``::

    Contact(l)   = (delta_contact - h_l) / s_contact
    Swing(l)     = (h_l - delta_swing) / s_swing       (or -Contact(l) in the Gemini preset)
    Touchdown(l) = min(Contact_l(t), -Contact_l(t-1))
    Liftoff(l)   = min(-Contact_l(t), Contact_l(t-1))
                   (both -8 at an episode's first step: no predecessor sample, the tables'
                   invalid-event robustness)
    Support_count_at_least(k) = k-th largest of the four Contact margins
    Trunk_height_stable = (delta_height - |z(t) - z(0)|) / s_height    (z(0): height at reset)
    Trunk_pitch_stable  = (delta_pitch - |pitch|) / s_pitch      Trunk_roll_stable likewise
    Torque_within_limit(j) = (tau_max - |tau_j|) / s_torque
    Forward_velocity_tracked = (eps_x - |v_x - v_x^cmd|) / s_x;  Lateral_ and Yaw_rate_ likewise

Fitted from data (Sec. 4.3), every quantile uses the samples after the warm-up
(``GroundingConfig.warmup_steps``); contact and swing thresholds use each leg's stance and swing
samples, separated per trajectory by Otsu's two-class split of that leg's clearance; a margin
scale is the median ``|f - delta|``. :data:`PRESETS` holds the papers' fixed constants instead.
``Periodic_leg_motion`` has no margin (the paper does not ground it either), so a candidate using
it is rejected as ungrounded.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from video2stl.datasets import Trajectory
from video2stl.grounding.config import GroundingConfig
from video2stl.grounding.frames import SignalFrame
from video2stl.grounding.predicates import (
    Atom,
    Domain,
    Feature,
    PredicateDefinition,
    SampleRule,
    Term,
    TermPredicate,
    check_roles,
)
from video2stl.grounding.quantiles import FloatArray, GroundingError

LEGS = ("front_left", "front_right", "hind_left", "hind_right")
"""Leg roles in the column order of ``foot_height``."""

PresetName = Literal["gpt", "qwen", "gemini"]
GaitMode = Literal["walk", "trot", "bound"]

INVALID_EVENT = -8.0
"""Robustness of a transition event without a predecessor sample (tables' "invalid-event")."""


def _column(signal: str, index: int, view: str = "now") -> Feature:
    def feature(frame: SignalFrame, atom: Atom) -> FloatArray:
        values = frame.now(signal) if view == "now" else frame.before(signal)
        return np.asarray(values[..., index], dtype=np.float64)

    return feature


def foot_height(leg: str, view: str = "now") -> Feature:
    return _column("foot_height", LEGS.index(leg), view)


def height_deviation(frame: SignalFrame, atom: Atom) -> FloatArray:
    """``|z(t) - z(0)|`` of the trunk, the reset height as reference."""
    return np.abs(frame.now("trunk_height") - frame.start("trunk_height"))


def _absolute(signal: str) -> Feature:
    def feature(frame: SignalFrame, atom: Atom) -> FloatArray:
        return np.abs(frame.now(signal))

    return feature


def torque_magnitude(frame: SignalFrame, atom: Atom) -> FloatArray:
    """``|tau_j|`` for ``Torque_within_limit(j)``, joints numbered 1..12."""
    return np.abs(frame.now("joint_torque")[..., atom.integer_arg(0) - 1])


def _tracking_error(velocity: str, component: int) -> Feature:
    def feature(frame: SignalFrame, atom: Atom) -> FloatArray:
        return np.abs(frame.now(velocity)[..., component] - frame.now("command")[..., component])

    return feature


def otsu_split(values: FloatArray) -> float | None:
    """The two-class split of ``values`` maximising between-class variance (None if constant)."""
    ordered = np.sort(values)
    if ordered.size < 2 or ordered[-1] <= ordered[0]:
        return None
    count = np.arange(1, ordered.size, dtype=np.float64)
    low_sum = np.cumsum(ordered)[:-1]
    low_mean = low_sum / count
    high_mean = (ordered.sum() - low_sum) / (ordered.size - count)
    between = count * (ordered.size - count) * (low_mean - high_mean) ** 2
    between[ordered[1:] == ordered[:-1]] = -1.0
    best = int(np.argmax(between))
    return float(0.5 * (ordered[best] + ordered[best + 1]))


@dataclass(frozen=True)
class AfterWarmup(SampleRule):
    """All samples after the warm-up."""

    def describe(self) -> str:
        return "all samples after the warm-up"

    def select(
        self, trajectory: Trajectory, atom: Atom, values: FloatArray, config: GroundingConfig
    ) -> FloatArray:
        return values[config.warmup_steps :]


@dataclass(frozen=True)
class GaitPhase(SampleRule):
    """Post-warm-up samples of ``leg`` on one side of its per-trajectory Otsu clearance split."""

    leg: str
    stance: bool

    def describe(self) -> str:
        side = "stance (below" if self.stance else "swing (above"
        return f"{side} the Otsu split of {self.leg}'s clearance, after the warm-up)"

    def select(
        self, trajectory: Trajectory, atom: Atom, values: FloatArray, config: GroundingConfig
    ) -> FloatArray:
        heights = trajectory.signals["foot_height"][config.warmup_steps :, LEGS.index(self.leg)]
        chosen = values[config.warmup_steps :]
        split = otsu_split(heights)
        if split is None:
            return chosen if self.stance else chosen[:0]
        return chosen[heights <= split] if self.stance else chosen[heights > split]


def contact_term(leg: str, suffix: str = "", view: str = "now") -> Term:
    """``(delta_contact - h_leg) / s_contact``; ``suffix`` keeps per-leg parameters apart."""
    return Term(f"delta_contact{suffix}", foot_height(leg, view), f"foot_height[{leg}]", "upper",
                GaitPhase(leg, stance=True), scale=f"s_contact{suffix}")


def swing_term(leg: str) -> Term:
    return Term("delta_swing", foot_height(leg), f"foot_height[{leg}]", "lower",
                GaitPhase(leg, stance=False), scale="s_swing")


class _Locomotion(PredicateDefinition):
    domain: Domain = "locomotion"


class _LegPredicate(_Locomotion):
    def check(self, atom: Atom) -> None:
        check_roles(atom, (LEGS,))


class Contact(_LegPredicate, TermPredicate):
    name, meaning = "Contact", "the foot is on the ground"

    def terms(self, atom: Atom) -> Sequence[Term]:
        return (contact_term(atom.args[0]),)

    def describe(self, atom: Atom) -> str:
        return f"(delta_contact - foot_height[{atom.args[0]}]) / s_contact"


class Swing(_LegPredicate, TermPredicate):
    name, meaning = "Swing", "the foot is in the air"

    def __init__(self, mirrors_contact: bool) -> None:
        self.mirrors_contact = mirrors_contact

    def terms(self, atom: Atom) -> Sequence[Term]:
        leg = atom.args[0]
        return (contact_term(leg),) if self.mirrors_contact else (swing_term(leg),)

    def margin(self, atom: Atom, frame: SignalFrame, values: Mapping[str, float]) -> FloatArray:
        if self.mirrors_contact:
            return -contact_term(atom.args[0]).margin(frame, atom, values)
        return swing_term(atom.args[0]).margin(frame, atom, values)

    def describe(self, atom: Atom) -> str:
        leg = atom.args[0]
        if self.mirrors_contact:
            return f"-(delta_contact - foot_height[{leg}]) / s_contact"
        return f"(foot_height[{leg}] - delta_swing) / s_swing"


class _Transition(_LegPredicate):
    """A contact transition between adjacent samples; ``INVALID_EVENT`` without a predecessor."""

    touchdown: bool

    def terms(self, atom: Atom) -> Sequence[Term]:
        return (contact_term(atom.args[0]),)

    def margin(self, atom: Atom, frame: SignalFrame, values: Mapping[str, float]) -> FloatArray:
        leg = atom.args[0]
        now = contact_term(leg).margin(frame, atom, values)
        before = contact_term(leg, view="before").margin(frame, atom, values)
        event = np.minimum(now, -before) if self.touchdown else np.minimum(-now, before)
        return np.where(frame.has_previous, event, INVALID_EVENT)

    def describe(self, atom: Atom) -> str:
        c = f"Contact({atom.args[0]})"
        body = f"min({c}(t), -{c}(t-1))" if self.touchdown else f"min(-{c}(t), {c}(t-1))"
        return f"{body}; {INVALID_EVENT:g} at t = 0"


class Touchdown(_Transition):
    name, meaning, touchdown = "Touchdown", "the foot goes from swing to contact", True


class Liftoff(_Transition):
    name, meaning, touchdown = "Liftoff", "the foot goes from contact to swing", False


class SupportCount(_Locomotion):
    name, meaning = "Support_count_at_least", "at least k feet are on the ground"

    def check(self, atom: Atom) -> None:
        if len(atom.args) != 1:
            raise GroundingError(f"{atom.text}: {self.name} takes 1 argument (k), "
                                 f"got {len(atom.args)}")
        k = atom.integer_arg(0)
        if not 1 <= k <= len(LEGS):
            raise GroundingError(f"{atom.text}: k must lie in 1..{len(LEGS)}, got {k}")

    def terms(self, atom: Atom) -> Sequence[Term]:
        return tuple(contact_term(leg, f"_{leg}") for leg in LEGS)

    def margin(self, atom: Atom, frame: SignalFrame, values: Mapping[str, float]) -> FloatArray:
        k = atom.integer_arg(0)
        contacts = np.stack([t.margin(frame, atom, values) for t in self.terms(atom)], axis=-1)
        return np.asarray(np.sort(contacts, axis=-1)[..., len(LEGS) - k], dtype=np.float64)

    def describe(self, atom: Atom) -> str:
        return f"{atom.args[0]}-th largest of the four Contact margins"


class _Bounded(_Locomotion, TermPredicate):
    """``(tolerance - f) / scale`` for a trunk-level error ``f``."""

    def __init__(
        self, name: str, meaning: str, parameter: str, scale: str, feature: Feature, signal: str
    ) -> None:
        self.name, self.meaning = name, meaning
        self.parameter, self.scale, self.feature, self.signal = parameter, scale, feature, signal

    def check(self, atom: Atom) -> None:
        check_roles(atom, (("trunk",),))

    def terms(self, atom: Atom) -> Sequence[Term]:
        return (Term(self.parameter, self.feature, self.signal, "upper", AfterWarmup(),
                     scale=self.scale),)

    def describe(self, atom: Atom) -> str:
        return f"({self.parameter} - {self.signal}) / {self.scale}"


class TorqueWithinLimit(_Bounded):
    def __init__(self) -> None:
        super().__init__("Torque_within_limit", "joint j's torque stays within the limit",
                         "tau_max", "s_torque", torque_magnitude, "|joint_torque[j]|")

    def check(self, atom: Atom) -> None:
        if len(atom.args) != 1:
            raise GroundingError(f"{atom.text}: {self.name} takes 1 argument (the joint), "
                                 f"got {len(atom.args)}")
        joint = atom.integer_arg(0)
        if not 1 <= joint <= 12:
            raise GroundingError(f"{atom.text}: the joint must lie in 1..12, got {joint}")


@dataclass(frozen=True)
class GaitModeSwitch:
    """Gait-mode selection by forward speed with hysteresis (the tables' "Mode hysteresis").

    ``modes`` are ordered by speed; ``modes[k]`` is entered from below when the speed reaches
    ``entry[k-1]`` and left downwards when it drops below ``exit[k-1]`` (``exit < entry``), so
    a speed between the two keeps the current mode. GPT-5.6 / Qwen: walk/trot 0.72 / 0.65 m/s,
    trot/bound 1.55 / 1.45 m/s; Gemini: trot entry 0.72, walk return 0.65 m/s. An episode starts
    from the slowest mode, so its first step takes the mode whose entry speed it has reached.
    The speed is ``|v_x|`` of the trunk (``base_lin_vel[0]``; the tables give the thresholds in
    m/s, not the signal) or, with ``speed_source="command"``, the commanded ``|v_x^cmd|``.
    """

    modes: tuple[GaitMode, ...]
    entry: tuple[float, ...]
    exit: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.entry) != len(self.modes) - 1 or len(self.exit) != len(self.modes) - 1:
            raise GroundingError(f"{len(self.modes)} gait modes need {len(self.modes) - 1} entry "
                                 f"and exit speeds, got {self.entry} / {self.exit}")
        for k, (up, down) in enumerate(zip(self.entry, self.exit, strict=True)):
            if not down < up:
                raise GroundingError(f"exit speed {down} of {self.modes[k + 1]} must lie below its "
                                     f"entry speed {up}")

    def next_mode(self, previous: npt.NDArray[np.int64],
                  speed: FloatArray) -> npt.NDArray[np.int64]:
        """The mode index of every env given its previous mode index and current speed."""
        mode = np.zeros_like(previous)
        for k in range(1, len(self.modes)):
            held = (speed >= self.entry[k - 1]) | ((previous >= k) & (speed >= self.exit[k - 1]))
            mode = np.where(held, k, mode)
        return mode


@dataclass(frozen=True)
class GroupAggregation:
    """Gemini's group aggregation (``tab:gemini_parameters``): ``rho_g`` is the sign-preserving
    Boltzmann soft-min (sharpness ``beta``) of the group's active specifications, and the STL
    reward is ``sum_g w_g tanh(rho_g / alpha_g)`` with w_safe = w_track = 1, w_pattern 1.1
    (walk) / 1.2 (trot), alpha_g = 1, beta_group = 0.5."""

    beta: float
    alpha: Mapping[str, float]
    weights: Mapping[str, float]


@dataclass(frozen=True)
class AuxiliaryTerms:
    """GPT-5.6 / Qwen reward terms around the specification aggregate (``tab:gpt_parameters``,
    ``tab:qwen_parameters``, "Aggregation, reward, and filtering")::

        r_stl = w_spec * g_t * sum_i w_i tanh(rho_i/s_i) / sum_i w_i
                + w_safe * tanh(rho_safe / alpha_safe) - gamma_tau * sum_j tau_j^2
        r     = lambda_stl * r_stl + lambda_lin * exp(-|v_xy - v_xy^cmd|^2 / sigma)
                + lambda_ang * exp(-(omega_z - omega_z^cmd)^2 / sigma)
                + c_rate * |a_t - a_{t-1}|^2

    with ``rho_safe = min_j (tau_max - |tau_j|) / tau_max`` (the torque limit's margin as a
    fraction of the limit, so that the tanh scale 0.25 is dimensionless) and the warm-up gate
    ``g_t = 1`` from the episode's ``warmup``-th step on (0 before; the paper's 50-step warm-up).
    w_spec = 1, w_safe = alpha_safe = 0.25, tau_max = 18 N m, gamma_tau = 1e-6, lambda_stl /
    lambda_lin / lambda_ang = 1 / 1 / 0.5, c_rate = -0.01, sigma = ``tracking_sigma`` = 0.25;
    ``lambda_stl`` is the reward record's ``lambda_local``. The tracking and action-rate terms
    follow the Barkour joystick reward whose names the tables use (``tracking_sigma``).
    """

    spec_weight: float = 1.0
    safety_weight: float = 0.25
    safety_scale: float = 0.25
    tau_max: float = 18.0
    torque_effort: float = 1e-6
    linear_tracking: float = 1.0
    angular_tracking: float = 0.5
    action_rate: float = -0.01
    tracking_sigma: float = 0.25


@dataclass(frozen=True)
class LocomotionPreset:
    """The fixed constants of one of the paper's locomotion tables (one gait mode)."""

    name: PresetName
    table: str
    mode: GaitMode
    parameters: Mapping[str, float]
    bounds: Mapping[str, int]
    swing_mirrors_contact: bool
    beta_bool: float
    beta_temporal: float
    weights: Mapping[str, float] = field(default_factory=dict)
    switch: GaitModeSwitch | None = None
    groups: GroupAggregation | None = None
    auxiliary: AuxiliaryTerms | None = None

    @property
    def label(self) -> str:
        return f"{self.name} ({self.table}, {self.mode})"


_MODES: tuple[GaitMode, ...] = ("walk", "trot", "bound")

GPT_SWITCH = GaitModeSwitch(modes=_MODES, entry=(0.72, 1.55), exit=(0.65, 1.45))
"""Walk/trot/bound hysteresis of ``tab:gpt_parameters`` and ``tab:qwen_parameters``."""

GEMINI_SWITCH = GaitModeSwitch(modes=("walk", "trot"), entry=(0.72,), exit=(0.65,))
"""Trot entry / walk return of ``tab:gemini_parameters``."""

GEMINI_GROUPS = ("safety", "tracking", "pattern")


def _gpt_like(name: PresetName, table: str, mode: GaitMode, roll: bool,
              weights: Mapping[str, float]) -> LocomotionPreset:
    i = _MODES.index(mode)
    parameters = {
        "delta_contact": 0.001, "s_contact": 0.020, "delta_swing": 0.025, "s_swing": 0.025,
        "delta_height": 0.080, "s_height": 1.0, "delta_pitch": 0.30, "s_pitch": 1.0,
        "tau_max": 18.0, "s_torque": 1.0,
    }
    parameters.update({f"delta_contact_{leg}": 0.001 for leg in LEGS})
    parameters.update({f"s_contact_{leg}": 0.020 for leg in LEGS})
    if roll:
        parameters.update({"delta_roll": 0.30, "s_roll": 1.0})
    return LocomotionPreset(
        name=name, table=table, mode=mode, parameters=parameters,
        bounds={"H": 30, "h_c": (29, 20, 15)[i], "h_s": (14, 10, 7)[i]},
        swing_mirrors_contact=False, beta_bool=1.0 / 0.10, beta_temporal=1.0 / 0.12,
        weights=weights, switch=GPT_SWITCH, auxiliary=AuxiliaryTerms(),
    )


def _gemini(mode: GaitMode) -> LocomotionPreset:
    if mode == "bound":
        raise GroundingError(f"the Gemini table has walk and trot modes only, got {mode!r}")
    i = ("walk", "trot").index(mode)
    eps_x = (0.55, 0.60)[i]
    parameters = {
        "delta_contact": 0.003, "s_contact": 0.002, "delta_height": 0.06, "s_height": 0.02,
        "delta_pitch": math.radians((8.0, 7.0)[i]), "s_pitch": math.radians(5.0),
        "tau_max": 18.0, "s_torque": 5.0, "eps_x": eps_x, "s_x": eps_x,
        "eps_y": 0.05, "s_y": 0.05, "eps_yaw": 0.05, "s_yaw": 0.05,
    }
    parameters.update({f"delta_contact_{leg}": 0.003 for leg in LEGS})
    parameters.update({f"s_contact_{leg}": 0.002 for leg in LEGS})
    window = (30, 24)[i]
    return LocomotionPreset(
        name="gemini", table="tab:gemini_parameters", mode=mode, parameters=parameters,
        bounds={"H": window, "h_c": 25, "h_p": 13, "W": window},
        swing_mirrors_contact=True, beta_bool=20.0, beta_temporal=20.0, switch=GEMINI_SWITCH,
        groups=GroupAggregation(
            beta=0.5, alpha={g: 1.0 for g in GEMINI_GROUPS},
            weights={"safety": 1.0, "tracking": 1.0, "pattern": (1.1, 1.2)[i]}),
    )


def preset(name: str, mode: str = "trot") -> LocomotionPreset:
    """The constants of the GPT-5.6, Qwen or Gemini locomotion table for one gait mode.

    GPT/Qwen (``tab:gpt_parameters``, ``tab:qwen_parameters``): contact/swing thresholds 0.001 /
    0.025 m with scales 0.020 / 0.025 m, trunk height 0.080 m from the reset height, pitch (and
    Qwen roll) 0.30 rad, torque limit 18 N m, H = 30, h_c = (29, 20, 15), h_s = (14, 10, 7) for
    walk/trot/bound; smoothing temperatures 0.10 (formula) and 0.12 (temporal) become the
    kernel's ``beta_bool = 1/0.10`` and ``beta_temporal = 1/0.12`` (atoms are computed exactly, so
    the atomic temperature has no role). Qwen weights phi6 by 0.70 (``tab:qwen_specs``).
    Gemini (``tab:gemini_parameters``): contact 0.003 m / scale 0.002 m, Swing = -Contact,
    height 0.06 / 0.02 m, pitch (8, 7) deg / 5 deg, torque 18 / 5 N m, forward tracking
    (0.55, 0.60) m/s with margin rho_x / eps_x, lateral and yaw 0.05, H = W = (30, 24),
    h_c = 25, h_p = 13, beta 20. Scales the tables do not give are 1 (margin in signal units).
    Reward constants (:mod:`video2stl.locomotion_reward`): GPT/Qwen carry the walk/trot/bound
    switch :data:`GPT_SWITCH` and the :class:`AuxiliaryTerms`; Gemini the walk/trot switch
    :data:`GEMINI_SWITCH` and the :class:`GroupAggregation` (w_pattern of ``mode``).
    """
    modes = {m: m for m in _MODES}
    if mode not in modes:
        raise GroundingError(f"unknown gait mode {mode!r}: expected one of {list(_MODES)}")
    gait = modes[mode]
    if name == "gpt":
        return _gpt_like("gpt", "tab:gpt_parameters", gait, roll=False, weights={})
    if name == "qwen":
        return _gpt_like("qwen", "tab:qwen_parameters", gait, roll=True, weights={"phi6": 0.70})
    if name == "gemini":
        return _gemini(gait)
    raise GroundingError(f"unknown locomotion preset {name!r}: expected gpt, qwen or gemini")


PRESET_NAMES = ("gpt", "qwen", "gemini")


def locomotion_library(swing_mirrors_contact: bool = False) -> dict[str, PredicateDefinition]:
    """Every groundable locomotion predicate definition, by name."""
    definitions: list[PredicateDefinition] = [
        Contact(), Swing(swing_mirrors_contact), Touchdown(), Liftoff(), SupportCount(),
        _Bounded("Trunk_height_stable", "the trunk height stays near its reset height",
                 "delta_height", "s_height", height_deviation,
                 "|trunk_height(t) - trunk_height(0)|"),
        _Bounded("Trunk_pitch_stable", "the trunk pitch stays small", "delta_pitch", "s_pitch",
                 _absolute("trunk_pitch"), "|trunk_pitch|"),
        _Bounded("Trunk_roll_stable", "the trunk roll stays small", "delta_roll", "s_roll",
                 _absolute("trunk_roll"), "|trunk_roll|"),
        TorqueWithinLimit(),
        _Bounded("Forward_velocity_tracked", "forward velocity follows the command", "eps_x",
                 "s_x", _tracking_error("base_lin_vel", 0), "|v_x - command_x|"),
        _Bounded("Lateral_velocity_tracked", "lateral velocity follows the command", "eps_y",
                 "s_y", _tracking_error("base_lin_vel", 1), "|v_y - command_y|"),
        _Bounded("Yaw_rate_tracked", "yaw rate follows the command", "eps_yaw", "s_yaw",
                 _tracking_error("base_ang_vel", 2), "|omega_z - command_yaw|"),
    ]
    return {d.name: d for d in definitions}
