"""Effect of the reward's grounding choices on the return ranking, per ManiSkill task.

For every task's expert data (``results/maniskill/<task>/experts.h5``, and the embedded
PushCube data) the embedded bank is grounded, filtered and turned into a reward first with the
first rules, then with each choice of docs/GROUNDING.md "Choices" added in turn (:data:`STEPS`:
``Static`` on settled samples, ``On_support`` while resting, ``H_local`` = the largest span but
the backbone's, scales ``Q0.90``), and the ROC AUC of held-out successes vs failures
(``video2stl.ranking``) is measured, as recorded and over a common horizon. Writes a Markdown
table.

Usage::

    python scripts/maniskill_reward_choices.py --out results/maniskill/reward_choices.md
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from video2stl.datasets import TrajectorySet
from video2stl.filtering import filter_bank
from video2stl.grounding.artifact import GroundedBank
from video2stl.grounding.config import GroundingConfig
from video2stl.grounding.pipeline import ground_bank
from video2stl.grounding.registry import groundable_predicates
from video2stl.maniskill.tasks import TASKS
from video2stl.ranking import ranking_check
from video2stl.reward import build_reward
from video2stl.spec.atomic_io import write_text_atomic
from video2stl.spec.bank_models import bank_domain
from video2stl.spec.banks import embedded_path
from video2stl.spec.loading import load_bank
from video2stl.spec.validator import validate_bank

EMBEDDED_PUSHCUBE = Path("python/video2stl/data/trajectories/pushcube_v1.h5")
"""The embedded PushCube data (scripts/generate_pushcube_dataset.py), where failure #40 was
seen to outrank successes."""
STEPS: tuple[tuple[str, dict[str, str], dict[str, object]], ...] = (
    ("first rules", {"static_samples": "terminal", "support_samples": "trajectory"},
     {"horizon_rule": "smallest", "scale_quantile": 0.5}),
    ("+ Static on settled samples", {"static_samples": "settled",
                                     "support_samples": "trajectory"},
     {"horizon_rule": "smallest", "scale_quantile": 0.5}),
    ("+ On_support while resting", {"static_samples": "settled", "support_samples": "resting"},
     {"horizon_rule": "smallest", "scale_quantile": 0.5}),
    ("+ H_local all but backbone", {"static_samples": "settled", "support_samples": "resting"},
     {"horizon_rule": "all_but_backbone", "scale_quantile": 0.5}),
    ("+ scales Q0.10", {"static_samples": "settled", "support_samples": "resting"},
     {"horizon_rule": "all_but_backbone", "scale_quantile": 0.1}),
    ("+ scales Q0.90 (chosen)", {"static_samples": "settled", "support_samples": "resting"},
     {"horizon_rule": "all_but_backbone", "scale_quantile": 0.9}),
)
"""The first rules, then each choice of docs/GROUNDING.md "Choices" added in turn."""


def _candidates(bank_name: str) -> dict[str, str]:
    bank = load_bank(embedded_path(bank_name), None)
    report = validate_bank(bank, groundable=groundable_predicates(bank_domain(bank)))
    return {v.candidate_id: v.formula_text for v in report.accepted}


def _parameter_mm(grounded: GroundedBank, atom: str, name: str) -> str:
    for predicate in grounded.predicates:
        if predicate.atom == atom:
            return f"{1000.0 * predicate.values()[name]:.2f}"
    return "—"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", type=Path, default=Path("results/maniskill"))
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    lines = ["# Reward choices vs the return ranking (ROC AUC, held-out successes vs failures)",
             "", f"Command: `python scripts/maniskill_reward_choices.py --out {args.out}`", "",
             ("`δ_static` is Static's motion threshold, `δ_engaged` Engaged's motion floor "
             "(mm/step), `δ_z` On_support's height tolerance (mm)."), "",
             ("| task (data) | rules | δ_static | δ_engaged | δ_z | kept | H_local | local | "
             "backbone | AUC as recorded | AUC common horizon |"),
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    runs = [(spec, args.results / spec.bank / "experts.h5") for spec in TASKS.values()]
    runs.insert(1, (TASKS["PushCube-v1"], EMBEDDED_PUSHCUBE))
    for spec, data_path in runs:
        if not data_path.exists():
            print(f"skip {spec.env_id}: no {data_path}", file=sys.stderr)
            continue
        data = TrajectorySet.load(data_path)
        candidates = _candidates(spec.bank)
        started = time.monotonic()
        for label, grounding, reward in STEPS:
            config = GroundingConfig(upright_axis=spec.upright_axis, **grounding)
            grounded = filter_bank(ground_bank(candidates, data, bank_name=spec.bank,
                                               dataset_path=str(data_path), config=config), data)
            rewarded = build_reward(grounded, data, **reward)  # type: ignore[arg-type]
            assert rewarded.reward is not None
            raw = ranking_check(rewarded, data)
            common = ranking_check(rewarded, data, common_horizon=True)
            lines.append(
                f"| {spec.env_id} ({data_path.name}) | {label} | "
                f"{_parameter_mm(grounded, 'Static(object)', 'delta_static')} | "
                f"{_parameter_mm(grounded, 'Engaged(effector,object)', 'delta_engaged')} | "
                f"{_parameter_mm(grounded, 'On_support(object,support)', 'delta_z')} | "
                f"{len(rewarded.kept)}/{len(rewarded.formulas)} | "
                f"{rewarded.reward.local_horizon} | {', '.join(rewarded.reward.local)} | "
                f"{rewarded.reward.backbone} | {raw.auc:.3f} | {common.auc:.3f} |")
        print(f"{spec.env_id} ({data_path}): {time.monotonic() - started:.1f} s",
              file=sys.stderr)
    lines.append("")
    write_text_atomic(args.out, "\n".join(lines))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
