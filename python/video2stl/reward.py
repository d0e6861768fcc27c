"""The two-timescale temporal reward (paper Sec. 4.6, eqs. 5-6; Algorithm 1 lines 6-8).

:func:`build_reward` turns a filtered bank into a reward definition recorded in the artifact:

* ``Phi_local`` = kept candidates with ``span <= H_local`` (Sec. 4.6.1). ``H_local`` defaults
  (manipulation) to the largest span among the kept candidates other than the backbone, so
  every kept formula feeds the local term or — the backbone — the progress term
  (:data:`HORIZON_RULES`; docs/GROUNDING.md "Choices"), and to the largest for locomotion
  (every kept formula is local, as in the paper's locomotion rewards);
* normalisation scales ``s_i = Q_alpha(|rho_sp_i(W_t)|)`` over every step of every ``D_ground``
  trajectory (default ``alpha = 0.9``, :data:`DEFAULT_SCALE_QUANTILE`), or the locomotion
  tables' ``s_i = 1``;
* weights ``w_i`` (1 unless a preset or the caller gives others, e.g. Qwen's phi6 = 0.70);
* the backbone (Sec. 4.6.2, manipulation only unless named): among the kept candidates the
  kernel's :class:`video2stl.PrefixMonitor` accepts as a nested sequence, the one with the most
  stages; ties broken by the latest completion on ``D_ground`` (the median share of a
  demonstration that has passed when the monitor first reaches the last stage: the sequence
  that follows the demonstrated progression furthest, Sec. 4.6.2's "main progression of the
  task"), then by the longer span, then by bank order — or the candidate the caller names.

:class:`TwoTimescaleReward` computes, per environment and step,
``r_local = sum_i w_i tanh(rho_sp_i(W_t) / s_i) / sum_i w_i`` over ``Phi_local`` on the
trailing window (``video2stl.RollingMonitor`` with the sign-preserving Boltzmann semantics;
uniform weights give eq. 5's mean), ``r_progress = (b_t - b_{t-1}) / K`` from the prefix
monitor, and ``r = lambda_L r_local + lambda_P r_progress`` (eq. 6). So
``|lambda_L r_local| <= lambda_L`` per step and ``sum_t r_progress <= 1`` per episode.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

import video2stl as v2s
from video2stl.datasets import Trajectory, TrajectorySet
from video2stl.filtering import default_semantics, grounded_formula, recorded_split
from video2stl.grounding.artifact import (
    FormulaRecord,
    GroundedBank,
    RewardRecord,
    ScaleRecord,
)
from video2stl.grounding.locomotion import preset
from video2stl.grounding.margins import MarginModel, MarginStream
from video2stl.grounding.quantiles import (
    FloatArray,
    GroundingError,
    Sample,
    empirical_quantile,
)

DEFAULT_SCALE_QUANTILE = 0.9
"""``alpha`` of the scales ``s_i = Q_alpha(|rho|)`` (Sec. 4.6.1 leaves it unnamed). A high
quantile keeps ``tanh(rho / s_i)`` out of saturation over the range of robustness the experts
pass through, so a policy far from satisfying a formula still sees the reward change as it
comes closer; with the filter's 0.10 (eq. 4) or the median, PushCube PPO saw a constant return
and never learned (docs/GROUNDING.md "Choices", docs/RESULTS.md "ManiSkill PPO")."""


def _backbone_stages(record: FormulaRecord, predicates: Sequence[str]) -> int | None:
    """Stage count K if the kernel's prefix monitor accepts the candidate, else None."""
    try:
        monitor = v2s.PrefixMonitor.from_formula(grounded_formula(record), num_envs=1,
                                                 predicates=list(predicates))
    except ValueError:
        return None
    return int(monitor.num_stages)


def _completion(
    record: FormulaRecord, predicates: Sequence[str], stages: int,
    demonstrations: Sequence[FloatArray],
) -> float:
    """Median over the demonstrations (margins ``[T, P]`` each) of the share of the
    demonstration that has passed when the prefix monitor first reaches stage ``stages``
    (``(t + 1) / T``; 0 for a demonstration that never reaches it). All demonstrations run
    as the envs of one monitor, the shorter ones padded with their last sample: the monitor
    is causal, so the padding cannot change a stage reached before a demonstration's end."""
    if not demonstrations:
        return 0.0
    lengths = np.array([len(m) for m in demonstrations])
    monitor = v2s.PrefixMonitor.from_formula(grounded_formula(record),
                                             num_envs=len(demonstrations),
                                             predicates=list(predicates))
    reached = np.zeros(len(demonstrations))
    for t in range(int(lengths.max())):
        monitor.step(np.stack([m[min(t, len(m) - 1)] for m in demonstrations]))
        first = (reached == 0.0) & (t < lengths) & (np.asarray(monitor.stage) == stages)
        reached[first] = (t + 1) / lengths[first]
    return float(np.median(reached))


BACKBONE_RULE = ("most stages, then the latest median completion on D_ground, then the longest "
                 "span, then bank order")


def _choose_backbone(
    kept: Sequence[FormulaRecord], predicates: Sequence[str], named: str | None, domain: str,
    demonstrations: Sequence[FloatArray],
) -> tuple[FormulaRecord | None, int | None, str]:
    if named is not None:
        matches = [r for r in kept if r.candidate_id == named]
        if not matches:
            raise GroundingError(
                f"backbone {named!r} is not a kept candidate; kept: "
                f"{[r.candidate_id for r in kept]}"
            )
        stages = _backbone_stages(matches[0], predicates)
        if stages is None:
            raise GroundingError(
                f"backbone {named!r} is not a nested-sequence formula F_[0,H](mu1 AND "
                f"F_[0,h1](mu2 AND ...)): {matches[0].formula}"
            )
        return matches[0], stages, "named by the user"
    if domain == "locomotion":
        return None, None, "none: the locomotion reward is local only (Sec. 4.6.2)"
    sequences = [(position, record, stages) for position, record in enumerate(kept)
                 if (stages := _backbone_stages(record, predicates)) is not None]
    if not sequences:
        return None, None, "none: no kept candidate is a nested sequence"
    most = max(stages for _, _, stages in sequences)
    ranked = [(_completion(record, predicates, stages, demonstrations), record.span or 0,
               -position, record)
              for position, record, stages in sequences if stages == most]
    record = max(ranked, key=lambda item: item[:3])[3]
    return record, most, BACKBONE_RULE


def _initially_satisfied(
    candidates: Sequence[FormulaRecord], predicates: Sequence[str],
    demonstrations: Sequence[FloatArray], semantics: v2s.Boltzmann,
) -> dict[str, str]:
    """The candidates whose robustness on the one-step window ``W_0`` (the first state alone)
    is >= 0 on every demonstration (margins ``[T, P]`` each), with the reason recorded."""
    if not demonstrations:
        raise GroundingError("the initial-satisfaction rule needs D_ground trajectories")
    bank = v2s.Bank([grounded_formula(r) for r in candidates], predicates=list(predicates))
    first = np.stack([np.asarray(bank.rolling(margins[:1], window=0, semantics=semantics))[0]
                      for margins in demonstrations])
    return {r.candidate_id: (f"holds on the first state of all {len(demonstrations)} D_ground "
                             f"trajectories (smallest rho_sp(W_0) = {first[:, i].min():.4g})")
            for i, r in enumerate(candidates) if bool((first[:, i] >= 0.0).all())}


HORIZON_RULES = ("all_but_backbone", "smallest", "largest")
"""Rules for ``H_local`` (Sec. 4.6.1 leaves it open): ``all_but_backbone`` — the largest span
among the kept candidates other than the backbone, so every kept formula feeds the local or the
progress term; ``smallest`` — the smallest kept span (the first rule: on PushCube only phi4 and
phi5 were local); ``largest`` — the largest kept span (every kept formula is local)."""


def _local_horizon(spans: Mapping[str, int], backbone: str | None, rule: str) -> tuple[int, str]:
    if rule == "smallest":
        return min(spans.values()), "the smallest span among kept candidates"
    if rule == "largest":
        return max(spans.values()), "the largest span among kept candidates"
    if rule == "all_but_backbone":
        others = [span for candidate, span in spans.items() if candidate != backbone]
        if not others:
            return max(spans.values()), "the backbone's span (it is the only kept candidate)"
        return max(others), ("the largest span among kept candidates other than the backbone "
                             "(every kept formula feeds the local or the progress term)")
    raise GroundingError(f"unknown local horizon rule {rule!r}; known: {list(HORIZON_RULES)}")


def _scale(
    column: int, rolled: Sequence[FloatArray], q: float, candidate: str
) -> ScaleRecord:
    finite = [np.abs(r[:, column][np.isfinite(r[:, column])]) for r in rolled]
    sample = Sample.pool(finite)
    what = f"the normalisation scale of {candidate}"
    value = empirical_quantile(sample, q, what)
    note = None
    if not value > 0.0:
        value = float(sample.values.max()) if sample.values.max() > 0.0 else 1.0
        note = (f"Q{q:g} of |rho| is 0 on D_ground; using the largest |rho| instead"
                if value != 1.0 else "|rho| is 0 on all of D_ground; scale set to 1")
    return ScaleRecord(value=value, quantile=q, n_trajectories=sample.n_trajectories,
                       n_samples=sample.n_samples, source="data", note=note)


def build_reward(
    grounded: GroundedBank,
    trajectories: TrajectorySet,
    *,
    local_horizon: int | None = None,
    backbone: str | None = None,
    lambda_local: float = 1.0,
    lambda_progress: float = 1.0,
    scale_quantile: float = DEFAULT_SCALE_QUANTILE,
    weights: Mapping[str, float] | None = None,
    semantics: v2s.Boltzmann | None = None,
    horizon_rule: str | None = None,
    exclude_initially_satisfied: bool = False,
) -> GroundedBank:
    """A copy of the filtered ``grounded`` with its :class:`RewardRecord` (see module docs).

    ``horizon_rule`` picks ``H_local`` when ``local_horizon`` is not given (one of
    :data:`HORIZON_RULES`; default ``all_but_backbone`` for manipulation, ``largest`` for
    locomotion). ``exclude_initially_satisfied`` leaves out of ``Phi_local`` every candidate
    that the first state of every ``D_ground`` trajectory already satisfies (robustness >= 0 on
    the one-step window ``W_0``): such a formula pays a policy that leaves the scene as it found
    it as much as one that does the task, and penalises the contact the task needs
    (docs/GROUNDING.md "Choices"). The excluded ids and the reason are recorded.
    """
    kept = grounded.kept
    if not kept:
        raise GroundingError("no candidate passed the filter: nothing to build a reward on")
    for name, value in (("lambda_local", lambda_local), ("lambda_progress", lambda_progress)):
        if not (np.isfinite(value) and value >= 0.0):
            raise GroundingError(f"{name} must be finite and >= 0, got {value}")
    spans = {r.candidate_id: r.span or 0 for r in kept}
    model = MarginModel.from_artifact(grounded)
    # D_ground's margins feed the data scales (banks without a locomotion preset) and the
    # automatic backbone choice (manipulation); a preset bank needs neither.
    demonstrations: list[FloatArray] = []
    if (grounded.preset is None or exclude_initially_satisfied
            or (backbone is None and grounded.domain != "locomotion")):
        split = recorded_split(grounded, trajectories)
        demonstrations = [model.margins(t) for t in split.ground.trajectories]
    chosen_backbone, stages, backbone_rule = _choose_backbone(
        kept, model.predicates, backbone, grounded.domain, demonstrations)
    if local_horizon is None:
        chosen_rule = horizon_rule or ("largest" if grounded.domain == "locomotion"
                                       else "all_but_backbone")
        local_horizon, rule = _local_horizon(
            spans, None if chosen_backbone is None else chosen_backbone.candidate_id,
            chosen_rule)
    else:
        rule = "given by the user"
    if local_horizon < 0:
        raise GroundingError(f"local_horizon must be >= 0, got {local_horizon}")
    local = [r for r in kept if spans[r.candidate_id] <= local_horizon]
    if not local:
        raise GroundingError(
            f"no kept candidate has span <= H_local = {local_horizon}; the smallest span is "
            f"{min(spans.values())}"
        )
    smooth = semantics or default_semantics(grounded)
    excluded: dict[str, str] = {}
    if exclude_initially_satisfied:
        excluded = _initially_satisfied(local, model.predicates, demonstrations, smooth)
        local = [r for r in local if r.candidate_id not in excluded]
        if not local:
            raise GroundingError(f"every local candidate ({sorted(excluded)}) holds on the first "
                                 f"state of every D_ground trajectory: no local term is left")
    locomotion_preset = (preset(grounded.preset.name, grounded.preset.mode)
                         if grounded.preset is not None else None)
    if locomotion_preset is not None:
        scales = {r.candidate_id: ScaleRecord(value=1.0, quantile=scale_quantile, n_trajectories=0,
                                              n_samples=0, source="preset",
                                              note=f"s_i = 1 ({locomotion_preset.table})")
                  for r in local}
    else:
        bank = v2s.Bank([grounded_formula(r) for r in local], predicates=model.predicates)
        rolled = [bank.rolling(margins, window=local_horizon, semantics=smooth)
                  for margins in demonstrations]
        scales = {r.candidate_id: _scale(i, rolled, scale_quantile, r.candidate_id)
                  for i, r in enumerate(local)}
    given = dict(locomotion_preset.weights if locomotion_preset else {})
    given.update(weights or {})
    unknown = sorted(set(given) - {r.candidate_id for r in grounded.formulas})
    if unknown:
        raise GroundingError(f"weights name unknown candidates {unknown}")
    record = RewardRecord(
        local_horizon=local_horizon, local_horizon_rule=rule,
        local=[r.candidate_id for r in local],
        backbone=None if chosen_backbone is None else chosen_backbone.candidate_id,
        backbone_rule=backbone_rule, num_stages=stages, scales=scales,
        weights={r.candidate_id: float(given.get(r.candidate_id, 1.0)) for r in local},
        lambda_local=float(lambda_local), lambda_progress=float(lambda_progress),
        beta_bool=smooth.beta_bool, beta_temporal=smooth.beta_temporal, excluded=excluded,
    )
    if sum(record.weights.values()) <= 0.0:
        raise GroundingError("the local formulas' weights sum to 0")
    return grounded.model_copy(update={"reward": record})


@dataclass(frozen=True)
class RewardStep:
    """One batched step of the reward: every array has the env axis first."""

    reward: FloatArray
    local: FloatArray
    progress: FloatArray
    robustness: FloatArray
    stage: npt.NDArray[np.int64]


class TwoTimescaleReward:
    """``r_t = lambda_L r_local + lambda_P r_progress`` for ``num_envs`` environments (eq. 6).

    Feed raw signals with :meth:`step` (margins are computed from the grounded predicates) or
    ready margins ``[B, P]`` (columns :attr:`predicates`) with :meth:`step_margins`; call
    :meth:`reset` with a bool mask when environments start new episodes.
    ``lambda_L`` / ``lambda_P`` default to the values recorded in the artifact.

    With ``keep_history=True`` the margins of every env's current episode are kept (``[B, P]``
    per step back to the oldest episode start), so :meth:`state` can be saved in a checkpoint
    and :meth:`load_state` continues exactly: it replays each env's episode through fresh
    monitors, every env reset where its episode began. Episodes must end for that memory to
    stay bounded (ManiSkill's time limits ensure it).
    """

    def __init__(
        self,
        grounded: GroundedBank,
        num_envs: int,
        lambda_L: float | None = None,
        lambda_P: float | None = None,
        *,
        keep_history: bool = False,
    ) -> None:
        if grounded.reward is None:
            raise GroundingError("the bank has no reward definition yet (run build_reward or "
                                 "`video2stl filter`)")
        spec = grounded.reward
        self.lambda_L = spec.lambda_local if lambda_L is None else float(lambda_L)
        self.lambda_P = spec.lambda_progress if lambda_P is None else float(lambda_P)
        for name, value in (("lambda_L", self.lambda_L), ("lambda_P", self.lambda_P)):
            if not (np.isfinite(value) and value >= 0.0):
                raise GroundingError(f"{name} must be finite and >= 0, got {value}")
        model = MarginModel.from_artifact(grounded)
        self.predicates = model.predicates
        self.local_ids = list(spec.local)
        self.backbone_id = spec.backbone
        self._stream = MarginStream(model, num_envs)
        local_bank = v2s.Bank([grounded_formula(grounded.formula(c)) for c in self.local_ids],
                              predicates=model.predicates)
        semantics = v2s.Boltzmann(beta=spec.beta_bool, beta_bool=spec.beta_bool,
                                  beta_temporal=spec.beta_temporal)
        self._monitor = v2s.RollingMonitor(local_bank, num_envs=self.num_envs,
                                           window=spec.local_horizon, semantics=semantics)
        self._scales = np.array([spec.scales[c].value for c in self.local_ids])
        self._weights = np.array([spec.weights[c] for c in self.local_ids])
        self._prefix = None if spec.backbone is None else v2s.PrefixMonitor.from_formula(
            grounded_formula(grounded.formula(spec.backbone)), num_envs=self.num_envs,
            predicates=model.predicates)
        self._history: deque[FloatArray] | None = deque() if keep_history else None
        self._age = np.zeros(self.num_envs, dtype=np.int64)

    @property
    def num_envs(self) -> int:
        return self._stream.num_envs

    @property
    def num_stages(self) -> int:
        return 0 if self._prefix is None else int(self._prefix.num_stages)

    def step(self, signals: Mapping[str, npt.ArrayLike]) -> RewardStep:
        """One step from raw signals ``name -> [B, ...]``."""
        return self.step_margins(self._stream.push(signals))

    def step_margins(self, margins: npt.ArrayLike) -> RewardStep:
        """One step from grounded margins ``[B, P]``."""
        array = np.ascontiguousarray(margins, dtype=np.float64)
        if array.shape != (self.num_envs, len(self.predicates)):
            raise GroundingError(f"margins must have shape ({self.num_envs}, "
                                 f"{len(self.predicates)}), got {array.shape}")
        robustness = np.asarray(self._monitor.push(array))
        normalised = np.tanh(robustness / self._scales)
        local = normalised @ self._weights / self._weights.sum()
        if self._prefix is None:
            progress = np.zeros(self.num_envs)
            stage = np.zeros(self.num_envs, dtype=np.int64)
        else:
            progress = np.asarray(self._prefix.step(array), dtype=np.float64)
            stage = np.asarray(self._prefix.stage, dtype=np.int64)
        reward = self.lambda_L * local + self.lambda_P * progress
        self._age += 1
        if self._history is not None:
            self._history.append(array.copy())
        return RewardStep(reward=reward, local=local, progress=progress, robustness=robustness,
                          stage=stage)

    def reset(self, mask: npt.ArrayLike | None = None) -> None:
        """Start new episodes in the selected environments (bool ``[B]``; all when None)."""
        chosen = self._stream.mask(mask)
        self._stream.reset(chosen)
        self._reset_monitors(chosen)
        self._age[chosen] = 0
        if self._history is not None:
            while len(self._history) > int(self._age.max()):
                self._history.popleft()

    def _reset_monitors(self, chosen: npt.NDArray[np.bool_]) -> None:
        self._monitor.reset(chosen)
        if self._prefix is not None:
            self._prefix.reset(chosen)

    def state(self) -> dict[str, object]:
        """Everything the next step depends on, as plain arrays (for a checkpoint): the frame
        state of the margins, each env's steps since its reset (``age [B]``) and the margins
        ``[L, B, P]`` of the last ``L = max(age)`` steps. Needs ``keep_history=True``."""
        if self._history is None:
            raise GroundingError("TwoTimescaleReward.state() needs keep_history=True")
        margins = (np.stack(list(self._history)) if self._history else
                   np.zeros((0, self.num_envs, len(self.predicates))))
        return {"predicates": list(self.predicates), "local": list(self.local_ids),
                "backbone": self.backbone_id, "frames": self._stream.state(),
                "age": self._age.copy(), "margins": margins}

    def load_state(self, state: Mapping[str, object]) -> None:
        """Continue from :meth:`state` of a reward over the same bank and ``num_envs``: the
        monitors are rebuilt by replaying every env's episode from its start."""
        if self._history is None:
            raise GroundingError("TwoTimescaleReward.load_state() needs keep_history=True")
        for key, mine in (("predicates", list(self.predicates)), ("local", self.local_ids),
                          ("backbone", self.backbone_id)):
            theirs = state[key]
            if (list(theirs) if isinstance(theirs, (list, tuple)) else theirs) != mine:
                raise GroundingError(f"reward state {key!r} is {theirs!r}, this reward has "
                                     f"{mine!r}: it was saved for another bank")
        age = np.asarray(state["age"])
        margins = np.asarray(state["margins"], dtype=np.float64)
        width = len(self.predicates)
        if age.shape != (self.num_envs,) or not np.issubdtype(age.dtype, np.integer):
            raise GroundingError(f"reward state 'age' must be integers of shape "
                                 f"({self.num_envs},), got {age.dtype} {age.shape}")
        steps = int(age.max())
        if margins.shape != (steps, self.num_envs, width) or age.min() < 0:
            raise GroundingError(f"reward state 'margins' must have shape ({steps}, "
                                 f"{self.num_envs}, {width}) (max age, num_envs, predicates), "
                                 f"got {margins.shape}")
        self._reset_monitors(np.ones(self.num_envs, dtype=np.bool_))
        for k in range(steps):
            starting = age == steps - k
            if k > 0 and starting.any():
                self._reset_monitors(starting)
            self._monitor.push(np.ascontiguousarray(margins[k]))
            if self._prefix is not None:
                self._prefix.step(np.ascontiguousarray(margins[k]))
        self._reset_monitors(age == 0)
        self._stream.load_state(state["frames"])  # type: ignore[arg-type]
        self._age = age.astype(np.int64)
        self._history = deque(margins[k].copy() for k in range(steps))


@dataclass(frozen=True)
class EpisodeReward:
    """The reward over one whole trajectory, per step."""

    reward: FloatArray
    local: FloatArray
    progress: FloatArray
    stage: npt.NDArray[np.int64]
    robustness: FloatArray


def evaluate_reward(
    grounded: GroundedBank, trajectories: Sequence[Trajectory]
) -> list[EpisodeReward]:
    """The reward of every trajectory, all trajectories batched as environments.

    The margins are the offline :meth:`MarginModel.margins`, which agree exactly with the
    online stream a training run pushes (:mod:`video2stl.grounding.margins`).
    """
    model = MarginModel.from_artifact(grounded)
    return evaluate_margins(grounded, [model.margins(t) for t in trajectories])


def evaluate_margins(
    grounded: GroundedBank, margins: Sequence[npt.ArrayLike]
) -> list[EpisodeReward]:
    """The reward of every episode given its grounded margins ``[T, P]`` (columns in the
    order of the bank's predicates), all episodes batched as environments.

    Shorter episodes are padded with their last row; the monitors are causal, so steps before
    an episode's end are unaffected and the padded steps are dropped.
    """
    if not margins:
        return []
    reward = TwoTimescaleReward(grounded, num_envs=len(margins))
    width = len(reward.predicates)
    arrays = [np.asarray(m, dtype=np.float64) for m in margins]
    for index, array in enumerate(arrays):
        if array.ndim != 2 or array.shape[1] != width or array.shape[0] == 0:
            raise GroundingError(f"margins of episode {index} must have shape (T >= 1, {width}), "
                                 f"got {array.shape}")
    lengths = [len(a) for a in arrays]
    steps = [reward.step_margins(np.stack([a[min(t, len(a) - 1)] for a in arrays]))
             for t in range(max(lengths))]
    out = []
    for index, length in enumerate(lengths):
        rows = steps[:length]
        out.append(EpisodeReward(
            reward=np.array([s.reward[index] for s in rows]),
            local=np.array([s.local[index] for s in rows]),
            progress=np.array([s.progress[index] for s in rows]),
            stage=np.array([s.stage[index] for s in rows], dtype=np.int64),
            robustness=np.stack([s.robustness[index] for s in rows]),
        ))
    return out
