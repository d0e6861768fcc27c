"""Does the grounded reward rank successes above failures? A check to read before training.

The return of a trajectory is its two-timescale reward (paper Sec. 4.6, eq. 6) summed over the
episode. If the grounded bank is a useful reward, held-out successful trajectories (``D_filter``,
not used to fit any number) should have higher returns than failed ones; the ROC AUC
``P(R_success > R_failure) + P(tie)/2`` (the Mann-Whitney statistic) says how often they do:
1 ranks every success above every failure, 0.5 is chance.

Two returns are reported: over the trajectories as recorded (``as recorded``), and over a common
horizon (``common horizon``) — every trajectory padded with its last state to the longest one,
as if the robot stood still until a fixed-length episode ended (ManiSkill evaluates fixed-length
episodes). The second removes the advantage a trajectory gets from merely being longer, since
the local term is collected every step. Failures that outrank held-out successes are listed with
the term that makes the difference, so a person can see *why*.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from video2stl.datasets import Trajectory, TrajectorySet
from video2stl.filtering import recorded_split
from video2stl.grounding.artifact import GroundedBank
from video2stl.grounding.quantiles import GroundingError
from video2stl.reward import EpisodeReward, evaluate_reward


def roc_auc(positive: Sequence[float], negative: Sequence[float]) -> float:
    """``P(p > n) + P(p = n)/2`` over all pairs of a positive and a negative score."""
    pos = np.asarray(positive, dtype=np.float64).ravel()
    neg = np.asarray(negative, dtype=np.float64).ravel()
    if pos.size == 0 or neg.size == 0:
        raise GroundingError(f"ROC AUC needs positive and negative scores, got {pos.size} "
                             f"positive and {neg.size} negative")
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(neg))):
        raise GroundingError("ROC AUC scores must be finite")
    greater = (pos[:, None] > neg[None, :]).sum()
    ties = (pos[:, None] == neg[None, :]).sum()
    return float((greater + 0.5 * ties) / (pos.size * neg.size))


def padded(trajectory: Trajectory, length: int) -> Trajectory:
    """``trajectory`` extended to ``length`` steps by repeating its last sample."""
    if length < trajectory.length:
        raise GroundingError(f"cannot pad a {trajectory.length}-step trajectory to {length}")
    extra = length - trajectory.length
    signals = {name: np.concatenate([value, np.repeat(value[-1:], extra, axis=0)])
               for name, value in trajectory.signals.items()}
    return Trajectory(signals=signals, success=trajectory.success, dt=trajectory.dt,
                      meta=trajectory.meta)


@dataclass(frozen=True)
class EpisodeScore:
    """One trajectory's return and its parts: ``terms`` maps each local formula id (and
    ``progress``) to its summed contribution, so ``sum(terms.values()) == ret``."""

    index: int
    success: bool
    held_out: bool
    length: int
    ret: float
    terms: dict[str, float]
    final_stage: int
    mode: str | None


@dataclass(frozen=True)
class Misranked:
    """A failure whose return exceeds that of some held-out successes, and the main reason."""

    failure: int
    beaten: list[int]
    reason: str


@dataclass(frozen=True)
class RankingCheck:
    """The AUC of one return definition over held-out successes vs failures."""

    label: str
    horizon: int | None
    auc: float
    scores: list[EpisodeScore]
    misranked: list[Misranked]

    @property
    def held_out(self) -> list[EpisodeScore]:
        return [s for s in self.scores if s.held_out]

    @property
    def failures(self) -> list[EpisodeScore]:
        return [s for s in self.scores if not s.success]


def _score(grounded: GroundedBank, index: int, trajectory: Trajectory, held_out: bool,
           episode: EpisodeReward) -> EpisodeScore:
    spec = grounded.reward
    assert spec is not None
    scales = np.array([spec.scales[c].value for c in spec.local])
    weights = np.array([spec.weights[c] for c in spec.local])
    local = np.tanh(episode.robustness / scales) * weights / weights.sum()
    terms = {c: spec.lambda_local * float(local[:, k].sum()) for k, c in enumerate(spec.local)}
    terms["progress"] = spec.lambda_progress * float(episode.progress.sum())
    mode = trajectory.meta.get("mode")
    return EpisodeScore(index=index, success=trajectory.success, held_out=held_out,
                        length=trajectory.length, ret=float(episode.reward.sum()), terms=terms,
                        final_stage=int(episode.stage[-1]) if episode.stage.size else 0,
                        mode=None if mode is None else str(mode))


def _reason(failure: EpisodeScore, beaten: Sequence[EpisodeScore]) -> str:
    """The term by which the failure gains most over the mean of the successes it beats."""
    gains = {term: value - float(np.mean([b.terms[term] for b in beaten]))
             for term, value in failure.terms.items()}
    term = max(gains, key=lambda k: gains[k])
    lengths = [b.length for b in beaten]
    text = (f"{term} contributes {failure.terms[term]:.3g} vs {failure.terms[term] - gains[term]:.3g}"
            f" on average for the successes it beats (+{gains[term]:.3g}); "
            f"{failure.length} steps vs {min(lengths)}–{max(lengths)}; "
            f"progress stage {failure.final_stage}")
    return text


def ranking_check(grounded: GroundedBank, data: TrajectorySet, *,
                  common_horizon: bool = False) -> RankingCheck:
    """Returns of every trajectory and the AUC of held-out successes vs failures."""
    if grounded.reward is None:
        raise GroundingError("the bank has no reward definition yet (run build_reward)")
    split = recorded_split(grounded, data)
    successful = [i for i, t in enumerate(data.trajectories) if t.success]
    held = {successful[i] for i in split.filter_indices}
    trajectories = list(data.trajectories)
    horizon = None
    if common_horizon:
        horizon = max(t.length for t in trajectories)
        trajectories = [padded(t, horizon) for t in trajectories]
    episodes = evaluate_reward(grounded, trajectories)
    scores = [_score(grounded, i, t, i in held, e)
              for i, (t, e) in enumerate(zip(data.trajectories, episodes, strict=True))]
    positives = [s for s in scores if s.held_out]
    negatives = [s for s in scores if not s.success]
    auc = roc_auc([s.ret for s in positives], [s.ret for s in negatives])
    misranked = []
    for failure in sorted(negatives, key=lambda s: -s.ret):
        beaten = [s for s in positives if s.ret < failure.ret]
        if beaten:
            misranked.append(Misranked(failure=failure.index, beaten=[b.index for b in beaten],
                                       reason=_reason(failure, beaten)))
    label = "common horizon" if common_horizon else "as recorded"
    return RankingCheck(label=label, horizon=horizon, auc=auc, scores=scores,
                        misranked=misranked)
