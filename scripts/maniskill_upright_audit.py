"""LiftPegUpright episodes: ManiSkill's success against success with the peg's tilt bounded.

ManiSkill's success test for LiftPegUpright-v1 bounds the z angle of the peg's XYZ Euler
decomposition and its height, not its tilt (``video2stl.maniskill.peg``). This script reads
recorded episodes (``scripts/maniskill_policy_rollouts.py``; with ``--seed 10000 --steps 50
--episodes 128`` and the policy's mean action they are the evaluation's episodes) and prints,
per dataset, ManiSkill's success-once / success-at-end, the same with the tilt at most
``--max-tilt-deg`` (default: the peg's tipping angle, 11.77 deg), and the tilt at ManiSkill's
success steps, as a Markdown table.

Usage::

    python scripts/maniskill_upright_audit.py /tmp/native_eval.h5 /tmp/stl_eval.h5
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from video2stl.datasets import TrajectorySet
from video2stl.maniskill.peg import audit_upright, peg_tipping_angle


def _rate(count: int, episodes: int) -> str:
    return f"{100.0 * count / episodes:.1f} % ({count})"


def _deg(value: float) -> str:
    return "–" if math.isnan(value) else f"{math.degrees(value):.1f}°"


def main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("datasets", type=Path, nargs="+", help="LiftPegUpright-v1 rollouts (HDF5)")
    parser.add_argument("--max-tilt-deg", type=float, default=None,
                        help="tilt bound in degrees (default: the peg's tipping angle)")
    args = parser.parse_args(argv)
    bound = (peg_tipping_angle() if args.max_tilt_deg is None
             else math.radians(args.max_tilt_deg))
    print(f"tilt bound {math.degrees(bound):.2f}°; counts in parentheses\n")
    print("| dataset | policy steps | episodes | ManiSkill once | ManiSkill at end | "
          "tilt-bounded once | tilt-bounded at end | success steps above the bound | "
          "tilt at success steps: median / max |")
    print("|---|---|---|---|---|---|---|---|---|")
    for path in args.datasets:
        data = TrajectorySet.load(path)
        task = data.meta.get("task")
        if task != "LiftPegUpright-v1":
            raise SystemExit(f"{path}: the dataset's task is {task!r}, not LiftPegUpright-v1")
        audit = audit_upright(data.trajectories, bound)
        n = audit.episodes
        steps = data.meta.get("policy_env_steps")
        trained = "–" if steps is None else f"{int(steps):,}"
        print(f"| {path.name} | {trained} | {n} | "
              f"{_rate(audit.maniskill_once, n)} | {_rate(audit.maniskill_at_end, n)} | "
              f"{_rate(audit.upright_once, n)} | {_rate(audit.upright_at_end, n)} | "
              f"{audit.tilted_steps} of {audit.success_steps} | "
              f"{_deg(audit.tilt_median)} / {_deg(audit.tilt_max)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
