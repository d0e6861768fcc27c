"""The expert-data table of docs/MANISKILL_EXPERTS.md, measured from the committed data sets.

Per task (``results/maniskill/<task>/experts.h5``): kept successes and failures, attempts and
why some were discarded, the step counts of successes and failures against the episode length
the task trains at (``TaskSpec.train_episode_steps``), the first step of ManiSkill's success and
for how many final states it holds, the planner's joint limits and the collection wall time.

Usage::

    python scripts/maniskill_expert_table.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from video2stl.datasets import TrajectorySet
from video2stl.maniskill.tasks import TASKS

RESULTS = Path("results/maniskill")


def _span(values: list[int]) -> str:
    return f"{min(values)}–{max(values)} (median {float(np.median(values)):g})"


def main() -> int:
    """Print the Markdown table."""
    print("| task | episode | successes | failures | attempts (discarded: failed / success held "
          "too briefly / over length / unplannable) | steps, successes | steps, failures | first success step | success "
          "held, final states | joint vel / acc limits | wall time |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for spec in TASKS.values():
        path = RESULTS / spec.bank / "experts.h5"
        if not path.exists():
            continue
        data = TrajectorySet.load(path)
        meta = data.meta
        won = [t for t in data.trajectories if t.success]
        lost = [t for t in data.trajectories if not t.success]
        attempts = meta["attempts"]
        limit = int(meta.get("step_limit", 0))
        unplannable = sum(a["success"] is None for a in attempts)
        over = sum(a["success"] is not None and not a["kept"] and a.get("steps", 0) >= limit
                   for a in attempts)
        brief = sum(a["mode"] == "success" and a["success"] is True and not a["kept"]
                    and a.get("steps", 0) < limit for a in attempts)
        failed = sum(not a["kept"] for a in attempts) - unplannable - over - brief
        first = [int(np.argmax(t.signals["task_success"] > 0.5)) for t in won]
        held = [int(t.length - f) for t, f in zip(won, first, strict=True)]
        limits = meta.get("planner_limits") or {}
        vel = limits.get("joint_vel_limits_rad_s")
        acc = limits.get("joint_acc_limits_rad_s2")
        joint = (f"{min(vel)}–{max(vel)} / {min(acc)}–{max(acc)}" if vel and acc else "—")
        print(f"| {spec.env_id} | {spec.train_episode_steps} | {len(won)} | {len(lost)} | "
              f"{len(attempts)} ({failed} / {brief} / {over} / {unplannable}) | "
              f"{_span([t.meta['steps'] for t in won])} | "
              f"{_span([t.meta['steps'] for t in lost])} | {_span(first)} | {_span(held)} | "
              f"{joint} | {meta['generation_seconds']:.0f} s |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
