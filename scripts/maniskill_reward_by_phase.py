"""Per-step STL reward of a grounded ManiSkill bank over the phases of its expert episodes.

Where a policy can earn the most per step decides what PPO learns when every episode end is
bootstrapped (docs/MANISKILL_PPO.md): a policy that reaches success and stays there keeps the
reward of the success states. This script evaluates the two-timescale reward (paper Sec. 4.6,
eq. 6; ``video2stl.reward.evaluate_reward``) on every trajectory of a dataset and reports the
mean local term, progress term and total reward per step for three phases:

* ``start``: the first ``--start-steps`` steps of every episode;
* ``success``: every step of a successful episode where the simulator's ``task_success`` is 1;
* ``failed``: the steps of failed episodes from ``--start-steps`` on.

``--per-formula`` adds, per phase, the mean normalised robustness ``tanh(rho_i / s_i)`` of every
local formula (the summands of ``r_local``), to see which formulas hold the local term where it
is. ``--motion`` adds what the object and the gripper did (medians over the episodes), to tell a
policy that leaves the object alone from one that handles it. ``--cap ATOM`` adds the same
tables with ATOM's margin capped at the experts' level (:func:`experts_cap`): what the reward
would pay if the predicate paid nothing beyond what the demonstrations reached. (The
sign-preserving Boltzmann reductions are weighted means, not monotone in each margin, so a
capped column can also raise a formula slightly where the capped margin lay far above the
others.) The dataset may also be a policy's rollouts (``scripts/maniskill_policy_rollouts.py``).

Usage::

    python scripts/maniskill_reward_by_phase.py results/maniskill/pushcube/grounded_bank.json \
        results/maniskill/pushcube/experts.h5
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

from video2stl.datasets import TrajectorySet
from video2stl.filtering import recorded_split
from video2stl.grounding.artifact import GroundedBank
from video2stl.grounding.margins import MarginModel
from video2stl.grounding.quantiles import GroundingError
from video2stl.reward import EpisodeReward, evaluate_margins

CAP_QUANTILE = 0.95
"""The quantile of the experts' per-trajectory largest margins that ``--cap`` caps at."""


def _phase_masks(
    trajectories: TrajectorySet, start_steps: int
) -> dict[str, list[np.ndarray]]:
    masks: dict[str, list[np.ndarray]] = {"start": [], "success": [], "failed": []}
    for trajectory in trajectories.trajectories:
        steps = np.arange(trajectory.length)
        masks["start"].append(steps < start_steps)
        if "task_success" not in trajectory.signals:
            raise SystemExit("the dataset has no `task_success` signal: the success phase "
                             "cannot be found")
        success = np.asarray(trajectory.signals["task_success"]) > 0.5
        masks["success"].append(success if trajectory.success else np.zeros_like(success))
        masks["failed"].append(steps >= start_steps if not trajectory.success
                               else np.zeros(trajectory.length, dtype=bool))
    return masks


def _mean_cell(rewards: Sequence[EpisodeReward], masks: Sequence[np.ndarray], field: str) -> str:
    """The phase's mean of ``field`` over its steps, or "–" for a phase without steps."""
    values = [getattr(r, field)[m] for r, m in zip(rewards, masks, strict=True)]
    pooled = np.concatenate(values)
    return f"{float(pooled.mean()):+.3f}" if pooled.size else "–"


def main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("bank", help="grounded bank with its reward (`video2stl filter`)")
    parser.add_argument("dataset", help="trajectories (HDF5, video2stl-trajectories format)")
    parser.add_argument("--start-steps", type=int, default=5)
    parser.add_argument("--per-formula", action="store_true",
                        help="also the mean tanh(rho_i / s_i) of every local formula per phase")
    parser.add_argument("--motion", action="store_true",
                        help="also how the object and the gripper moved (medians over episodes)")
    parser.add_argument("--cap", metavar="ATOM",
                        help="also the reward with ATOM's margin capped at the experts' level, "
                             "e.g. 'Displaced(object)'")
    parser.add_argument("--experts", help="the bank's expert trajectories for --cap (default: "
                                          "the dataset path recorded in the bank)")
    args = parser.parse_args(argv)
    if args.experts is not None and args.cap is None:
        parser.error("--experts is read only with --cap")
    bank = GroundedBank.load(args.bank)
    trajectories = TrajectorySet.load(args.dataset)
    if not trajectories.trajectories:
        raise SystemExit(f"{args.dataset} holds no trajectories: there is nothing to summarise")
    model = MarginModel.from_artifact(bank)
    margins = [model.margins(t) for t in trajectories.trajectories]
    masks = _phase_masks(trajectories, args.start_steps)
    print(f"{args.bank} on {args.dataset}: {sum(t.success for t in trajectories.trajectories)} "
          f"successful, {sum(not t.success for t in trajectories.trajectories)} failed episodes")
    _print_phases(bank, evaluate_margins(bank, margins), masks, args.per_formula)
    if args.cap is not None:
        try:
            experts = TrajectorySet.load(args.experts or bank.dataset.path)
        except FileNotFoundError as error:
            raise SystemExit(f"--cap needs the bank's experts: {error} (give them with "
                             "--experts)") from error
        column, cap = experts_cap(bank, model, experts, args.cap)
        print()
        print(f"with {args.cap} capped at {cap:.6g} (Q{CAP_QUANTILE} of the largest margin of each "
              f"D_ground trajectory):")
        capped = [m.copy() for m in margins]
        for m in capped:
            np.minimum(m[:, column], cap, out=m[:, column])
        _print_phases(bank, evaluate_margins(bank, capped), masks, args.per_formula)
    if args.motion:
        _print_motion(motion_summary(trajectories))
    return 0


def experts_cap(bank: GroundedBank, model: MarginModel, experts: TrajectorySet,
                atom: str) -> tuple[int, float]:
    """The column of ``atom`` and the level ``--cap`` caps it at: the ``CAP_QUANTILE``
    quantile, over the bank's ``D_ground`` (the split recorded in the bank), of each
    trajectory's largest margin of ``atom``."""
    if atom not in model.predicates:
        raise SystemExit(f"--cap {atom!r} is not an atom of the bank; it has "
                         f"{', '.join(model.predicates)}")
    column = model.predicates.index(atom)
    try:
        split = recorded_split(bank, experts)
    except GroundingError as error:
        raise SystemExit(f"--cap needs the bank's own experts: {error}") from error
    peaks = [float(model.margins(t)[:, column].max()) for t in split.ground.trajectories]
    return column, float(np.quantile(peaks, CAP_QUANTILE))


def _print_phases(bank: GroundedBank, rewards: Sequence[EpisodeReward],
                  masks: dict[str, list[np.ndarray]], per_formula: bool) -> None:
    print("| phase | steps | local | progress | reward |")
    print("|---|---|---|---|---|")
    for phase, phase_masks in masks.items():
        count = int(sum(m.sum() for m in phase_masks))
        cells = " | ".join(_mean_cell(rewards, phase_masks, f)
                           for f in ("local", "progress", "reward"))
        print(f"| {phase} | {count} | {cells} |")
    if per_formula:
        _print_per_formula(bank, rewards, masks)


MOTION_SIGNALS = ("object_pos", "effector_pos", "grasped", "goal_pos")


def motion_summary(trajectories: TrajectorySet) -> dict[str, float]:
    """Medians over the episodes of how the object and the gripper moved, in mm and %.

    Per episode: the closest effector-to-object distance, the share of steps with the grasp
    flag above 0.5, the object's largest rise above its first height, its planar displacement
    from the first to the last step, and its closest distance to the goal position.
    """
    if not trajectories.trajectories:
        raise SystemExit("the dataset holds no trajectories: --motion has no episode to summarise")
    per_episode: dict[str, list[float]] = {
        "closest effector-object (mm)": [], "steps grasped (%)": [],
        "largest rise (mm)": [], "planar displacement (mm)": [], "closest to goal (mm)": []}
    grasping = 0
    for index, trajectory in enumerate(trajectories.trajectories):
        missing = [n for n in MOTION_SIGNALS if n not in trajectory.signals]
        if missing:
            raise SystemExit(f"trajectory {index} has no signal {', '.join(missing)}: "
                             "--motion needs " + ", ".join(MOTION_SIGNALS))
        obj = np.asarray(trajectory.signals["object_pos"])
        effector = np.asarray(trajectory.signals["effector_pos"])
        grasped = np.asarray(trajectory.signals["grasped"]).reshape(-1) > 0.5
        goal = np.asarray(trajectory.signals["goal_pos"])
        per_episode["closest effector-object (mm)"].append(
            1e3 * float(np.linalg.norm(obj - effector, axis=1).min()))
        per_episode["steps grasped (%)"].append(100.0 * float(grasped.mean()))
        per_episode["largest rise (mm)"].append(1e3 * float(obj[:, 2].max() - obj[0, 2]))
        per_episode["planar displacement (mm)"].append(
            1e3 * float(np.linalg.norm(obj[-1, :2] - obj[0, :2])))
        per_episode["closest to goal (mm)"].append(
            1e3 * float(np.linalg.norm(obj - goal, axis=1).min()))
        grasping += bool(grasped.any())
    summary = {name: float(np.median(values)) for name, values in per_episode.items()}
    summary["episodes with a grasp (%)"] = 100.0 * grasping / len(trajectories.trajectories)
    return summary


def _print_motion(summary: dict[str, float]) -> None:
    print()
    print("| " + " | ".join(summary) + " |")
    print("|" + "---|" * len(summary))
    print("| " + " | ".join(f"{v:.1f}" for v in summary.values()) + " |")


def _print_per_formula(bank: GroundedBank, rewards: Sequence[EpisodeReward],
                       masks: dict[str, list[np.ndarray]]) -> None:
    spec = bank.reward
    assert spec is not None
    ids = list(spec.local)
    scales = np.array([spec.scales[i].value for i in ids])
    print()
    print("| phase | " + " | ".join(ids) + " |")
    print("|---|" + "---|" * len(ids))
    for phase, phase_masks in masks.items():
        rows = [np.tanh(r.robustness[m] / scales) for r, m in zip(rewards, phase_masks,
                                                                   strict=True)]
        pooled = np.concatenate(rows)
        cells = (" | ".join(f"{v:+.3f}" for v in pooled.mean(axis=0)) if len(pooled)
                 else " | ".join("–" for _ in ids))
        print(f"| {phase} | {cells} |")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
