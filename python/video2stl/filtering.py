"""Expert-consistency filtering of a grounded bank (paper Sec. 4.4, eq. 4; Algorithm 1 line 5).

Every grounded candidate is evaluated on the held-out successful trajectories ``D_filter``,
which the grounding never saw:

* manipulation (eq. 4): ``phi_i`` is kept iff ``Q_alpha({rho(phi_i, tau_j)})  >= 0`` over
  ``tau_j in D_filter``, with ``rho`` the full-trajectory (t = 0) robustness and
  ``alpha = 0.10``;
* locomotion (Appendix "Reward Construction"): kept iff the pooled ``alpha = 0.05`` quantile of
  the per-step rolling-window monitor outputs, after discarding the first ``warmup`` (50) steps
  of every trajectory, is ``>= 0``. The window defaults to the largest span among the grounded
  candidates, so every candidate is evaluated whole; the semantics default to the sign-preserving
  smooth semantics of the preset (or ``Boltzmann(beta=10)``).

All robustness comes from the Rust kernel (:class:`video2stl.Bank`). Quantiles use linear
interpolation, extended to infinite robustness values as their limit.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

import video2stl as v2s
from video2stl.datasets import DatasetSplit, Trajectory, TrajectorySet
from video2stl.grounding.artifact import FilterRecord, FilterSummary, FormulaRecord, GroundedBank
from video2stl.grounding.locomotion import preset
from video2stl.grounding.margins import MarginModel
from video2stl.grounding.pipeline import fingerprint
from video2stl.grounding.quantiles import FloatArray, GroundingError, extended_quantile

MANIPULATION_ALPHA = 0.10
LOCOMOTION_ALPHA = 0.05
DEFAULT_BETA = 10.0


def grounded_formula(record: FormulaRecord) -> v2s.Formula:
    """The kernel formula of a grounded candidate, its symbols bound to the grounded values."""
    return v2s.parse(record.formula, params=record.params)


def default_semantics(grounded: GroundedBank) -> v2s.Boltzmann:
    """The smooth semantics of the bank: its preset's temperatures, else ``Boltzmann(10)``."""
    if grounded.preset is not None:
        chosen = preset(grounded.preset.name, grounded.preset.mode)
        return v2s.Boltzmann(beta=chosen.beta_bool, beta_bool=chosen.beta_bool,
                             beta_temporal=chosen.beta_temporal)
    return v2s.Boltzmann(beta=DEFAULT_BETA)


def describe_semantics(semantics: str | v2s.Boltzmann) -> str:
    if isinstance(semantics, str):
        return semantics
    return (f"Boltzmann(beta_bool={semantics.beta_bool:g}, "
            f"beta_temporal={semantics.beta_temporal:g})")


def recorded_split(grounded: GroundedBank, trajectories: TrajectorySet) -> DatasetSplit:
    """The ``D_ground`` / ``D_filter`` split recorded in ``grounded``, re-derived from
    ``trajectories`` after checking that they are the set the bank was grounded on."""
    found = fingerprint(trajectories)
    if found != grounded.dataset.fingerprint:
        raise GroundingError(
            f"the trajectories are not those the bank was grounded on ({grounded.dataset.path}): "
            f"fingerprint {found[:12]}… differs from the recorded "
            f"{grounded.dataset.fingerprint[:12]}…"
        )
    split = trajectories.successful().split(grounded.config.split_fraction,
                                             grounded.config.split_seed)
    if list(split.filter_indices) != list(grounded.dataset.split["filter_indices"]):
        raise GroundingError("the recorded D_filter indices do not match a fresh split of the data")
    return split


def _trajectory_values(bank: v2s.Bank, margins: Sequence[FloatArray],
                       semantics: str | v2s.Boltzmann) -> FloatArray:
    """``[N, F]`` full-trajectory robustness (at t = 0)."""
    return np.stack([bank.robustness(m, semantics=semantics)[0] for m in margins])


def _pooled_steps(bank: v2s.Bank, margins: Sequence[FloatArray], window: int, warmup: int,
                  semantics: str | v2s.Boltzmann) -> FloatArray:
    """``[S, F]`` per-step rolling outputs after the warm-up, pooled over trajectories."""
    parts = [bank.rolling(m, window=window, semantics=semantics)[warmup:] for m in margins]
    kept = [p for p in parts if p.shape[0]]
    if not kept:
        raise GroundingError(f"no D_filter trajectory is longer than the warm-up ({warmup} steps)")
    return np.concatenate(kept)


def filter_bank(
    grounded: GroundedBank,
    trajectories: TrajectorySet,
    *,
    alpha: float | None = None,
    warmup_steps: int | None = None,
    window: int | None = None,
    semantics: str | v2s.Boltzmann | None = None,
) -> GroundedBank:
    """A copy of ``grounded`` with each grounded candidate's filter quantile and verdict.

    ``trajectories`` must be the data set the bank was grounded on (checked by fingerprint);
    ``D_filter`` is re-derived from the recorded split.
    """
    held_out = recorded_split(grounded, trajectories).filter.trajectories
    records = grounded.grounded
    if not records:
        raise GroundingError("the bank has no grounded candidate to filter")
    model = MarginModel.from_artifact(grounded)
    bank = v2s.Bank([grounded_formula(r) for r in records], predicates=model.predicates)
    margins = [model.margins(t) for t in held_out]
    locomotion = grounded.domain == "locomotion"
    q = alpha if alpha is not None else (LOCOMOTION_ALPHA if locomotion else MANIPULATION_ALPHA)
    warmup = grounded.config.warmup_steps if warmup_steps is None else warmup_steps
    if locomotion:
        chosen = semantics if semantics is not None else default_semantics(grounded)
        width = window if window is not None else max(r.span or 0 for r in records)
        values = _pooled_steps(bank, margins, width, warmup, chosen)
        summary = FilterSummary(rule="pooled_steps", alpha=q, semantics=describe_semantics(chosen),
                                warmup_steps=warmup, window=width, n_trajectories=len(held_out))
    else:
        chosen = semantics if semantics is not None else "hard"
        values = _trajectory_values(bank, margins, chosen)
        summary = FilterSummary(rule="trajectory", alpha=q, semantics=describe_semantics(chosen),
                                warmup_steps=0, window=None, n_trajectories=len(held_out))
    verdicts = {}
    for column, record in enumerate(records):
        value = extended_quantile(values[:, column], q)
        verdicts[record.candidate_id] = FilterRecord(
            value=value, kept=value >= 0.0, n_trajectories=len(held_out),
            n_samples=int(values.shape[0]))
    formulas = [
        f.model_copy(update={"filter": verdicts[f.candidate_id]}) if f.candidate_id in verdicts
        else f for f in grounded.formulas
    ]
    return grounded.model_copy(update={"formulas": formulas, "filter": summary, "reward": None})


def robustness_on(grounded: GroundedBank, trajectory: Trajectory,
                  semantics: str | v2s.Boltzmann = "hard") -> FloatArray:
    """``[T, F]`` robustness signal of every grounded candidate over one trajectory."""
    model = MarginModel.from_artifact(grounded)
    bank = v2s.Bank([grounded_formula(r) for r in grounded.grounded], predicates=model.predicates)
    return np.asarray(bank.robustness(model.margins(trajectory), semantics=semantics))
