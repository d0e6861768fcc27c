"""The main job on the embedded default: Algorithm 1 of the paper end to end, in seconds.

:func:`run_demo` loads the PushCube trajectories shipped with the package (generated from the
real ManiSkill3 simulator by ``scripts/generate_pushcube_dataset.py``, see docs/DATASETS.md) and
the paper's PushCube bank (Appendix ``app:pushcube_specs``), grounds the bank on ``D_ground``
(Sec. 4.3), filters it on ``D_filter`` (Sec. 4.4), builds the two-timescale reward (Sec. 4.6),
evaluates it over every trajectory and writes ``grounded_bank.json``, ``report.md`` and the
report's PNG plots into the output directory. Progress goes to stderr.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from video2stl.datasets import TrajectorySet
from video2stl.filtering import filter_bank
from video2stl.grounding.artifact import GroundedBank
from video2stl.grounding.pipeline import ground_bank
from video2stl.grounding.registry import groundable_predicates
from video2stl.report import ReportFiles, write_report
from video2stl.reward import build_reward
from video2stl.spec.banks import load_embedded

EMBEDDED_DATASET = Path(__file__).resolve().parent / "data" / "trajectories" / "pushcube_v1.h5"
EMBEDDED_BANK = "pushcube"


class StageProgress:
    """``[k/N] stage`` lines with elapsed seconds, and indented details, on a text stream."""

    def __init__(self, total: int, stream: TextIO | None = None) -> None:
        self.total, self.stream = total, stream or sys.stderr
        self.count, self.started = 0, time.perf_counter()

    def stage(self, name: str) -> None:
        self.count += 1
        elapsed = time.perf_counter() - self.started
        print(f"[{self.count}/{self.total}] {name} ({elapsed:.2f} s)", file=self.stream, flush=True)

    def detail(self, message: str) -> None:
        print(f"      {message}", file=self.stream, flush=True)


@dataclass(frozen=True)
class DemoResult:
    grounded: GroundedBank
    bank_file: Path
    report: ReportFiles
    seconds: float


def run_demo(out_dir: str | Path, stream: TextIO | None = None) -> DemoResult:
    """Run the embedded PushCube pipeline and write its artifacts into ``out_dir``."""
    started = time.perf_counter()
    progress = StageProgress(6, stream)
    directory = Path(out_dir)
    directory.mkdir(parents=True, exist_ok=True)
    progress.stage(f"load trajectories {EMBEDDED_DATASET.name}")
    data = TrajectorySet.load(EMBEDDED_DATASET)
    progress.detail(f"{len(data)} trajectories, {len(data.successful())} successful")
    progress.stage(f"load and validate the paper's {EMBEDDED_BANK} bank")
    embedded = load_embedded(EMBEDDED_BANK, groundable=groundable_predicates("manipulation"))
    candidates = {v.candidate_id: v.formula_text for v in embedded.accepted}
    rejected = {v.candidate_id: (v.formula_text, v.reason or "") for v in embedded.report.rejected}
    progress.detail(f"{len(candidates)} candidates accepted, {len(rejected)} rejected")
    progress.stage("ground thresholds and time bounds on D_ground")
    grounded = ground_bank(candidates, data, bank_name=EMBEDDED_BANK,
                           dataset_path=f"embedded:{EMBEDDED_DATASET.name}", domain="manipulation",
                           rejected=rejected, progress=progress.detail)
    progress.stage("filter on D_filter (Q0.10 >= 0)")
    grounded = filter_bank(grounded, data)
    kept = [f.candidate_id for f in grounded.kept]
    progress.detail(f"kept {len(kept)} of {len(grounded.grounded)}: {', '.join(kept)}")
    progress.stage("build the two-timescale reward")
    grounded = build_reward(grounded, data)
    assert grounded.reward is not None
    progress.detail(f"local {grounded.reward.local} (H_local = {grounded.reward.local_horizon}), "
                    f"backbone {grounded.reward.backbone}")
    bank_file = directory / "grounded_bank.json"
    grounded.save(bank_file)
    progress.stage("write the report")
    report = write_report(grounded, data, directory, progress=progress.detail)
    seconds = time.perf_counter() - started
    progress.detail(f"done in {seconds:.2f} s")
    return DemoResult(grounded=grounded, bank_file=bank_file, report=report, seconds=seconds)
