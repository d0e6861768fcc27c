"""LiftPegUpright episodes: ManiSkill's success against success with the peg's tilt bounded.

ManiSkill's success test for LiftPegUpright-v1 bounds the z angle of the peg's XYZ Euler
decomposition and its height, not its tilt (``video2stl.maniskill.peg``). This script reads
recorded episodes (``scripts/maniskill_policy_rollouts.py``; with ``--seed 10000 --steps 50
--episodes 128`` and the policy's mean action they are the evaluation's episodes) and prints,
per dataset, ManiSkill's success-once / success-at-end, the same with the tilt at most
``--max-tilt-deg`` (default: the peg's tipping angle, 11.77 deg), and the tilt at ManiSkill's
success steps, as a Markdown table. ``--placement`` adds where the peg went: the episodes
whose peg ends off the table (more than ``OFF_TABLE_DROP`` below its starting height) and the
smallest tilt per episode, over all post-action states and over those with the peg still at table
height (within ``TABLE_HEIGHT_TOLERANCE`` of its starting height or above), to tell a peg stood on
the table from one that tumbles past vertical as it falls.

Usage::

    python scripts/maniskill_upright_audit.py /tmp/native_eval.h5 /tmp/stl_eval.h5
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from video2stl.datasets import Trajectory, TrajectorySet
from video2stl.maniskill.peg import audit_upright, peg_tilt, peg_tipping_angle

OFF_TABLE_DROP = 0.05
TABLE_HEIGHT_TOLERANCE = 0.005


def _rate(count: int, episodes: int) -> str:
    return f"{100.0 * count / episodes:.1f} % ({count})"


def _deg(value: float) -> str:
    return "–" if math.isnan(value) else f"{math.degrees(value):.1f}°"


def placement(trajectories: Sequence[Trajectory]) -> tuple[int, float, float, int]:
    """Episodes ending off the table, the median over episodes of the smallest tilt (deg) over
    all post-action states and over those at table height, and the episodes whose smallest tilt
    at table height is below 45 deg (an episode that never stays at table height counts 90 deg)."""
    off_table = 0
    smallest: list[float] = []
    at_table: list[float] = []
    for index, trajectory in enumerate(trajectories):
        if "object_pos" not in trajectory.signals:
            raise SystemExit(f"trajectory {index} has no signal object_pos: --placement needs it")
        if trajectory.length < 2:
            raise SystemExit(f"trajectory {index} has {trajectory.length} rows: --placement needs "
                             "the reset state and at least one post-action state")
        height = np.asarray(trajectory.signals["object_pos"], dtype=np.float64)[:, 2]
        tilt: npt.NDArray[np.float64] = np.degrees(peg_tilt(trajectory.signals["object_quat"]))
        off_table += bool(height[-1] < height[0] - OFF_TABLE_DROP)
        smallest.append(float(tilt[1:].min()))
        level = height[1:] >= height[0] - TABLE_HEIGHT_TOLERANCE
        at_table.append(float(tilt[1:][level].min(initial=90.0)))
    return (off_table, float(np.median(smallest)), float(np.median(at_table)),
            sum(t < 45.0 for t in at_table))


def main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("datasets", type=Path, nargs="+", help="LiftPegUpright-v1 rollouts (HDF5)")
    parser.add_argument("--max-tilt-deg", type=float, default=None,
                        help="tilt bound in degrees (default: the peg's tipping angle)")
    parser.add_argument("--placement", action="store_true",
                        help="also where the peg went (needs the object_pos signal)")
    args = parser.parse_args(argv)
    bound = (peg_tipping_angle() if args.max_tilt_deg is None
             else math.radians(args.max_tilt_deg))
    datasets = [(path, TrajectorySet.load(path)) for path in args.datasets]
    for path, data in datasets:
        task = data.meta.get("task")
        if task != "LiftPegUpright-v1":
            raise SystemExit(f"{path}: the dataset's task is {task!r}, not LiftPegUpright-v1")
    print(f"tilt bound {math.degrees(bound):.2f}°; counts in parentheses\n")
    print("| dataset | policy steps | episodes | ManiSkill once | ManiSkill at end | "
          "tilt-bounded once | tilt-bounded at end | success steps above the bound | "
          "tilt at success steps: median / max |")
    print("|---|---|---|---|---|---|---|---|---|")
    for path, data in datasets:
        audit = audit_upright(data.trajectories, bound)
        n = audit.episodes
        steps = data.meta.get("policy_env_steps")
        trained = "–" if steps is None else f"{int(steps):,}"
        print(f"| {path.name} | {trained} | {n} | "
              f"{_rate(audit.maniskill_once, n)} | {_rate(audit.maniskill_at_end, n)} | "
              f"{_rate(audit.upright_once, n)} | {_rate(audit.upright_at_end, n)} | "
              f"{audit.tilted_steps} of {audit.success_steps} | "
              f"{_deg(audit.tilt_median)} / {_deg(audit.tilt_max)} |")
    if args.placement:
        print("\n| dataset | episodes ending off the table | smallest tilt per episode, median: "
              "all states / at table height | episodes below 45° at table height |")
        print("|---|---|---|---|")
        for path, data in datasets:
            off, low, low_level, upright = placement(data.trajectories)
            n = len(data.trajectories)
            print(f"| {path.name} | {_rate(off, n)} | {low:.1f}° / {low_level:.1f}° | "
                  f"{_rate(upright, n)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
