"""The paper's locomotion reward, mode-switched and aggregated as the Appendix tables define it.

Appendix "Quadruped Locomotion" -> "Reward Construction" (``tab:gpt_parameters``,
``tab:qwen_parameters``, ``tab:gemini_parameters``). On top of the local rolling-window
robustness of :mod:`video2stl.reward` (Sec. 4.6.1, eq. 5) it adds the three pieces the tables
specify:

* **gait-mode hysteresis** (:class:`~video2stl.grounding.locomotion.GaitModeSwitch`): every
  step selects walk / trot (/ bound) from the forward speed with entry/exit thresholds 0.72 /
  0.65 m/s (and 1.55 / 1.45 m/s). Each mode has its own grounding — the preset constants of
  that mode (GPT/Qwen ``h_c = (29, 20, 15)``, ``h_s = (14, 10, 7)``; Gemini ``H = W = (30, 24)``,
  pitch (8, 7) deg, ``eps_x = (0.55, 0.60)`` m/s) replace the ones the artifact was grounded
  with, where those came from the preset; data-fitted values stay. Every mode's monitor sees
  every step (its own margins, its own trailing window), and the robustness of the current
  mode is used, so switching never starts a window over;
* **Gemini's group aggregation**
  (:class:`~video2stl.grounding.locomotion.GroupAggregation`): the kept specifications are
  grouped into safety (torque atoms only), tracking (velocity-tracking atoms only) and gait
  pattern (the rest); ``r = sum_g w_g tanh(rho_g / alpha_g)`` with ``rho_g`` the
  sign-preserving soft-min (beta 0.5) of the group's robustness values;
* **GPT-5.6 / Qwen safety, tracking and action-rate terms with the warm-up gate**
  (:class:`~video2stl.grounding.locomotion.AuxiliaryTerms`, formula there).

:class:`LocomotionReward` computes it for batched envs with the Rust kernel (one
:class:`video2stl.RollingMonitor` per mode); ``video2stl.mjx.stl_reward`` computes the same in
JAX from the same :class:`LocomotionRewardSpec`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
import numpy.typing as npt

import video2stl as v2s
from video2stl.grounding.artifact import GroundedBank, ParameterRecord, PredicateRecord
from video2stl.grounding.locomotion import (
    GEMINI_GROUPS,
    AuxiliaryTerms,
    GaitModeSwitch,
    GroupAggregation,
    LocomotionPreset,
    preset,
)
from video2stl.grounding.margins import MarginModel, MarginStream
from video2stl.grounding.quantiles import FloatArray, GroundingError

SpeedSource = Literal["measured", "command"]

TORQUE_PREDICATES = frozenset({"Torque_within_limit"})
TRACKING_PREDICATES = frozenset(
    {"Forward_velocity_tracked", "Lateral_velocity_tracked", "Yaw_rate_tracked"})


def formula_group(predicates: Sequence[str]) -> str:
    """Gemini's group of a specification from its atoms: ``safety`` (torque atoms only),
    ``tracking`` (velocity-tracking atoms only) or ``pattern``."""
    names = {p.split("(", 1)[0] for p in predicates}
    if names and names <= TORQUE_PREDICATES:
        return "safety"
    if names and names <= TRACKING_PREDICATES:
        return "tracking"
    return "pattern"


@dataclass(frozen=True)
class ModeBank:
    """One gait mode's grounding: margin records, local formulas and trailing window."""

    mode: str
    preset: LocomotionPreset | None
    records: list[PredicateRecord]
    formulas: list[v2s.Formula]
    window: int
    model: MarginModel


@dataclass(frozen=True)
class Group:
    """A Gemini group: its member columns of the local robustness vector, weight per mode."""

    name: str
    members: tuple[int, ...]
    weights: tuple[float, ...]
    alpha: float


@dataclass(frozen=True)
class LocomotionRewardSpec:
    """Everything both implementations of the locomotion reward need, resolved per mode."""

    modes: list[ModeBank]
    switch: GaitModeSwitch | None
    speed_source: SpeedSource
    local_ids: list[str]
    weights: FloatArray
    scales: FloatArray
    semantics: v2s.Boltzmann
    lambda_stl: float
    warmup_steps: int
    groups: list[Group] | None
    group_beta: float
    auxiliary: AuxiliaryTerms | None

    @property
    def predicates(self) -> list[str]:
        return self.modes[0].model.predicates

    @classmethod
    def from_artifact(cls, grounded: GroundedBank, speed_source: SpeedSource = "measured",
                      spec_weight: float | None = None) -> LocomotionRewardSpec:
        """The spec of a filtered locomotion bank with a reward record.

        With a preset, every mode of its table is resolved; without one the bank has a single
        mode (its grounded values), no hysteresis and the plain weighted mean. ``spec_weight``
        replaces the preset's ``w_spec`` (GPT-5.6 / Qwen terms only; 0 is the ablation whose
        reward keeps the safety, effort, tracking and action-rate terms alone).
        """
        if grounded.domain != "locomotion":
            raise GroundingError(f"the locomotion reward needs a locomotion bank, got "
                                 f"{grounded.domain!r}")
        if grounded.reward is None:
            raise GroundingError("the bank has no reward definition yet (run build_reward or "
                                 "`video2stl filter`)")
        if speed_source not in ("measured", "command"):
            raise GroundingError(f"speed_source must be 'measured' or 'command', got "
                                 f"{speed_source!r}")
        spec = grounded.reward
        base = None if grounded.preset is None else preset(grounded.preset.name,
                                                            grounded.preset.mode)
        names: Sequence[str | None] = [None] if base is None or base.switch is None else [
            str(m) for m in base.switch.modes]
        if not spec.local:
            raise GroundingError("the reward record has no local formula")
        modes = [_mode_bank(grounded, name) for name in names]
        weights = np.array([spec.weights[c] for c in spec.local], dtype=np.float64)
        groups = None
        aggregation = None if base is None else base.groups
        if aggregation is not None:
            groups = _groups(grounded, modes, aggregation, weights)
        auxiliary = None if base is None else base.auxiliary
        if spec_weight is not None:
            if auxiliary is None:
                raise GroundingError("spec_weight needs a preset with the GPT-5.6 / Qwen "
                                     "auxiliary terms (w_spec); this bank has none")
            if not (np.isfinite(spec_weight) and spec_weight >= 0.0):
                raise GroundingError(f"spec_weight must be finite and >= 0, got {spec_weight}")
            auxiliary = replace(auxiliary, spec_weight=float(spec_weight))
        return cls(
            modes=modes, switch=None if base is None else base.switch,
            speed_source=speed_source, local_ids=list(spec.local), weights=weights,
            scales=np.array([spec.scales[c].value for c in spec.local], dtype=np.float64),
            semantics=v2s.Boltzmann(beta=spec.beta_bool, beta_bool=spec.beta_bool,
                                    beta_temporal=spec.beta_temporal),
            lambda_stl=spec.lambda_local, warmup_steps=grounded.config.warmup_steps,
            groups=groups, group_beta=0.0 if aggregation is None else aggregation.beta,
            auxiliary=auxiliary,
        )


def _mode_bank(grounded: GroundedBank, mode: str | None) -> ModeBank:
    spec = grounded.reward
    assert spec is not None
    chosen = None
    if grounded.preset is not None:
        chosen = preset(grounded.preset.name, mode or grounded.preset.mode)
    preset_bounds = {b.symbol for b in grounded.bounds if b.source == "preset"}
    records = [_mode_record(r, chosen) for r in grounded.predicates]
    formulas = []
    for candidate in spec.local:
        record = grounded.formula(candidate)
        params = {s: (chosen.bounds[s] if chosen is not None and s in preset_bounds
                      and s in chosen.bounds else v) for s, v in record.params.items()}
        formulas.append(v2s.parse(record.formula, params=params))
    largest = spec.local_horizon_rule.startswith("the largest span")
    window = max(f.span for f in formulas) if largest else spec.local_horizon
    model = MarginModel(grounded.domain, records, grounded.config, chosen)
    return ModeBank(mode=mode or (grounded.preset.mode if grounded.preset else "grounded"),
                    preset=chosen, records=records, formulas=formulas, window=window,
                    model=model)


def _mode_record(record: PredicateRecord, chosen: LocomotionPreset | None) -> PredicateRecord:
    if chosen is None:
        return record
    parameters: list[ParameterRecord] = []
    for p in record.parameters:
        if p.source == "preset" and p.name in chosen.parameters:
            p = p.model_copy(update={"value": float(chosen.parameters[p.name]),
                                     "preset": chosen.label})
        parameters.append(p)
    return record.model_copy(update={"parameters": parameters})


def _groups(grounded: GroundedBank, modes: Sequence[ModeBank], aggregation: GroupAggregation,
            weights: FloatArray) -> list[Group]:
    spec = grounded.reward
    assert spec is not None
    members: dict[str, list[int]] = {g: [] for g in GEMINI_GROUPS}
    for column, candidate in enumerate(spec.local):
        if weights[column] > 0.0:
            members[formula_group(grounded.formula(candidate).predicates)].append(column)
    out = []
    for name in GEMINI_GROUPS:
        if not members[name]:
            continue
        per_mode = tuple(
            float((m.preset.groups.weights if m.preset is not None and m.preset.groups
                   else aggregation.weights)[name]) for m in modes)
        out.append(Group(name=name, members=tuple(members[name]), weights=per_mode,
                         alpha=float(aggregation.alpha[name])))
    if not out:
        raise GroundingError("no local formula has a positive weight: no group to aggregate")
    return out


def forward_speed(signals: Mapping[str, FloatArray], source: SpeedSource) -> FloatArray:
    """The speed that selects the gait mode: ``|base_lin_vel[0]|`` or ``|command[0]|``."""
    name = "base_lin_vel" if source == "measured" else "command"
    if name not in signals:
        raise GroundingError(f"the gait-mode switch needs signal {name!r}")
    return np.abs(np.asarray(signals[name], dtype=np.float64)[..., 0])


@dataclass(frozen=True)
class LocomotionStep:
    """One batched step: reward ``[B]``, named terms ``[B]``, robustness of the current mode
    ``[B, F]`` (columns ``local_ids``), mode index ``[B]``."""

    reward: FloatArray
    terms: dict[str, FloatArray]
    robustness: FloatArray
    mode: npt.NDArray[np.int64]


class LocomotionReward:
    """The locomotion reward for ``num_envs`` environments, computed by the Rust kernel.

    :meth:`step` takes the LOCOMOTION_SIGNALS ``name -> [B, ...]`` of the current step and the
    actions ``[B, A]`` of this and the previous step; :meth:`reset` starts chosen envs over.
    """

    def __init__(self, grounded: GroundedBank, num_envs: int,
                 speed_source: SpeedSource = "measured", spec_weight: float | None = None) -> None:
        self.spec = LocomotionRewardSpec.from_artifact(grounded, speed_source, spec_weight)
        self._streams = [MarginStream(m.model, num_envs) for m in self.spec.modes]
        self._monitors = [
            v2s.RollingMonitor(v2s.Bank(m.formulas, predicates=m.model.predicates),
                               num_envs=num_envs, window=m.window, semantics=self.spec.semantics)
            for m in self.spec.modes
        ]
        self._mode = np.zeros(num_envs, dtype=np.int64)
        self._steps = np.zeros(num_envs, dtype=np.int64)

    @property
    def num_envs(self) -> int:
        return self._streams[0].num_envs

    @property
    def term_names(self) -> list[str]:
        return term_names(self.spec)

    def reset(self, mask: npt.ArrayLike | None = None) -> None:
        chosen = self._streams[0].mask(mask)
        for stream, monitor in zip(self._streams, self._monitors, strict=True):
            stream.reset(chosen)
            monitor.reset(chosen)
        self._mode[chosen] = 0
        self._steps[chosen] = 0

    def step(self, signals: Mapping[str, npt.ArrayLike], action: npt.ArrayLike,
             prev_action: npt.ArrayLike) -> LocomotionStep:
        spec = self.spec
        arrays = {k: np.asarray(v, dtype=np.float64) for k, v in signals.items()}
        act = np.asarray(action, dtype=np.float64)
        prev = np.asarray(prev_action, dtype=np.float64)
        if act.shape != prev.shape or act.ndim != 2 or act.shape[0] != self.num_envs:
            raise GroundingError(f"action and prev_action must both be [{self.num_envs}, A], got "
                                 f"{act.shape} and {prev.shape}")
        fresh = self._steps == 0
        if spec.switch is not None:
            speed = forward_speed(arrays, spec.speed_source)
            self._mode = spec.switch.next_mode(np.where(fresh, 0, self._mode), speed)
        per_mode = np.stack([np.asarray(mon.push(stream.push(arrays)))
                             for stream, mon in zip(self._streams, self._monitors, strict=True)])
        rows = np.arange(self.num_envs)
        rho = per_mode[self._mode, rows]
        terms: dict[str, FloatArray] = {"mode": self._mode.astype(np.float64)}
        if spec.groups is not None:
            stl = np.zeros(self.num_envs)
            for group in spec.groups:
                rho_g = np.asarray(v2s.smin_sp(rho[:, list(group.members)], spec.group_beta))
                weight = np.asarray(group.weights)[self._mode]
                terms[f"group_{group.name}"] = rho_g
                stl = stl + weight * np.tanh(rho_g / group.alpha)
            terms["stl"] = stl
            reward = spec.lambda_stl * stl
        else:
            aggregate = np.tanh(rho / spec.scales) @ spec.weights / spec.weights.sum()
            terms["spec"] = aggregate
            reward = spec.lambda_stl * aggregate
            if spec.auxiliary is not None:
                reward = self._auxiliary(spec.auxiliary, arrays, act, prev, aggregate, terms)
        self._steps += 1
        return LocomotionStep(reward=reward, terms=terms, robustness=rho, mode=self._mode.copy())

    def _auxiliary(self, aux: AuxiliaryTerms, signals: Mapping[str, FloatArray],
                   action: FloatArray, prev: FloatArray, aggregate: FloatArray,
                   terms: dict[str, FloatArray]) -> FloatArray:
        tau = signals["joint_torque"]
        gate = (self._steps >= self.spec.warmup_steps).astype(np.float64)
        margin = np.min((aux.tau_max - np.abs(tau)) / aux.tau_max, axis=-1)
        safety = aux.safety_weight * np.tanh(margin / aux.safety_scale)
        effort = -aux.torque_effort * np.sum(tau**2, axis=-1)
        stl = aux.spec_weight * gate * aggregate + safety + effort
        velocity, command = signals["base_lin_vel"], signals["command"]
        linear = np.exp(-np.sum((velocity[:, :2] - command[:, :2]) ** 2, axis=-1)
                        / aux.tracking_sigma)
        angular = np.exp(-((signals["base_ang_vel"][:, 2] - command[:, 2]) ** 2)
                         / aux.tracking_sigma)
        rate = np.sum((action - prev) ** 2, axis=-1)
        terms.update(gate=gate, safety=safety, effort=effort, stl=stl, tracking_lin=linear,
                     tracking_ang=angular, action_rate=rate)
        total: FloatArray = (self.spec.lambda_stl * stl + aux.linear_tracking * linear
                             + aux.angular_tracking * angular + aux.action_rate * rate)
        return total


def term_names(spec: LocomotionRewardSpec) -> list[str]:
    """The keys of a step's ``terms``, in a fixed order."""
    if spec.groups is not None:
        return ["mode", *(f"group_{g.name}" for g in spec.groups), "stl"]
    if spec.auxiliary is not None:
        return ["mode", "spec", "gate", "safety", "effort", "stl", "tracking_lin",
                "tracking_ang", "action_rate"]
    return ["mode", "spec"]
