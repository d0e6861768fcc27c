"""The demo and the pipeline CLI on the embedded PushCube data (real ManiSkill trajectories)."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from video2stl.cli import main
from video2stl.datasets import TrajectorySet
from video2stl.demo import EMBEDDED_DATASET
from video2stl.grounding import GroundedBank
from video2stl.reward import evaluate_reward

pytestmark = pytest.mark.skipif(not EMBEDDED_DATASET.exists(),
                                reason=f"embedded dataset {EMBEDDED_DATASET} not generated")


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("demo")
    progress = io.StringIO()
    with contextlib.redirect_stderr(progress):
        assert main(["demo", "--out", str(out)]) == 0
    return out, progress.getvalue()


@pytest.fixture(scope="module")
def demo_dir(demo_run: tuple[Path, str]) -> Path:
    return demo_run[0]


def test_demo_writes_the_artifact_report_and_plots(demo_dir: Path) -> None:
    names = sorted(p.name for p in demo_dir.iterdir())
    assert names == ["grounded_bank.json", "report.md", "reward.png", "robustness.png",
                     "stages.png"]
    for png in demo_dir.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = (demo_dir / "report.md").read_text()
    for heading in ("## Predicate margins", "### Thresholds and scales", "## Time bounds",
                    "## Candidates and expert-consistency filter", "## Two-timescale reward",
                    "### Reward on every trajectory"):
        assert heading in report
    assert "![robustness](robustness.png)" in report


def test_demo_artifact_records_the_grounding_with_provenance(demo_dir: Path) -> None:
    grounded = GroundedBank.load(demo_dir / "grounded_bank.json")
    assert grounded.bank == "pushcube" and grounded.domain == "manipulation"
    assert len(grounded.formulas) == 8
    assert {b.symbol for b in grounded.bounds} == {"H_task", "h_engage", "h_progress", "h_goal",
                                                   "h_settle"}
    ground = len(grounded.dataset.split["ground_indices"])
    for predicate in grounded.predicates:
        for parameter in predicate.parameters:
            assert parameter.source == "data" and 0 < parameter.n_trajectories <= ground
            assert parameter.n_samples >= parameter.n_trajectories
    assert grounded.reward is not None and grounded.reward.backbone is not None


def test_demo_reward_separates_successful_from_failed_trajectories(demo_dir: Path) -> None:
    grounded = GroundedBank.load(demo_dir / "grounded_bank.json")
    data = TrajectorySet.load(EMBEDDED_DATASET)
    episodes = evaluate_reward(grounded, data.trajectories)
    pairs = list(zip(episodes, data.trajectories, strict=True))
    returns = {flag: [float(e.reward.sum()) for e, t in pairs if t.success == flag]
               for flag in (True, False)}
    assert np.mean(returns[True]) > np.mean(returns[False])
    assert grounded.reward is not None and grounded.reward.num_stages is not None
    final = {flag: [int(e.stage[-1]) for e, t in pairs if t.success == flag]
             for flag in (True, False)}
    assert np.mean(final[True]) > np.mean(final[False])


def test_demo_reports_progress_on_stderr(demo_run: tuple[Path, str]) -> None:
    err = demo_run[1]
    stages = [line for line in err.splitlines() if line.startswith("[")]
    assert [line.split("]")[0] + "]" for line in stages] == [f"[{k}/6]" for k in range(1, 7)]
    assert "[6/6] write the report" in err and "done in" in err


def test_cli_ground_filter_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    grounded = tmp_path / "grounded.json"
    assert main(["ground", "pushcube", str(EMBEDDED_DATASET), "-o", str(grounded)]) == 0
    assert GroundedBank.load(grounded).filter is None
    filtered = tmp_path / "filtered.json"
    assert main(["filter", str(grounded), str(EMBEDDED_DATASET), "-o", str(filtered)]) == 0
    assert GroundedBank.load(filtered).reward is not None
    out = capsys.readouterr().out
    assert "phi1" in out and ("kept" in out or "filtered out" in out)
    assert main(["filter", str(grounded), str(EMBEDDED_DATASET), "--backbone", "phi2"]) == 0
    in_place = GroundedBank.load(grounded)
    assert in_place.reward is not None and in_place.reward.backbone == "phi2"
    report = tmp_path / "report"
    assert main(["report", str(grounded), str(EMBEDDED_DATASET), "-o", str(report)]) == 0
    assert (report / "report.md").exists() and (report / "robustness.png").exists()


def test_cli_a_corrupted_dataset_gives_a_clear_error(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    broken = tmp_path / "broken.h5"
    broken.write_bytes(EMBEDDED_DATASET.read_bytes()[:5000])
    output = tmp_path / "grounded.json"
    assert main(["ground", "pushcube", str(broken), "-o", str(output)]) == 2
    err = capsys.readouterr().err
    assert "video2stl ground: error:" in err and "broken.h5" in err
    assert not output.exists()


def test_cli_other_data_for_filter_is_refused(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    grounded = tmp_path / "grounded.json"
    assert main(["ground", "pushcube", str(EMBEDDED_DATASET), "-o", str(grounded)]) == 0
    data = TrajectorySet.load(EMBEDDED_DATASET)
    subset = TrajectorySet(trajectories=data.trajectories[:-1], meta=dict(data.meta))
    other = tmp_path / "other.h5"
    subset.save(other)
    before = grounded.read_bytes()
    assert main(["filter", str(grounded), str(other)]) == 1
    assert "fingerprint" in capsys.readouterr().err
    assert grounded.read_bytes() == before


def test_cli_bad_bank_and_option(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bank = tmp_path / "bank.json"
    bank.write_text(json.dumps({"candidate_specifications": "nope"}))
    assert main(["ground", str(bank), str(EMBEDDED_DATASET), "-o", str(tmp_path / "g.json")]) == 2
    assert "bank.json" in capsys.readouterr().err
    code = main(["ground", "pushcube", str(EMBEDDED_DATASET), "-o", str(tmp_path / "g.json"),
                 "--upper-quantile", "1.5"])
    assert code == 2 and "upper_quantile" in capsys.readouterr().err
    code = main(["ground", "pushcube", str(EMBEDDED_DATASET), "-o", str(tmp_path / "g.json"),
                 "--preset", "gpt"])
    assert code == 1 and "locomotion" in capsys.readouterr().err
    code = main(["ground", "pushcube", str(EMBEDDED_DATASET), "-o", str(tmp_path / "g.json"),
                 "--support-min-mm", "-1"])
    assert code == 2 and "support_min" in capsys.readouterr().err


def test_cli_ground_raises_the_support_tolerance_to_its_floor(tmp_path: Path) -> None:
    out = tmp_path / "g.json"
    assert main(["ground", "pushcube", str(EMBEDDED_DATASET), "-o", str(out),
                 "--support-min-mm", "50"]) == 0
    grounded = GroundedBank.load(out)
    record = next(p for p in grounded.predicates if p.atom.startswith("On_support"))
    assert record.parameters[0].value == 0.05 and "at least 0.05" in record.parameters[0].rule
    assert grounded.config.support_min == 0.05
    assert main(["ground", "pushcube", str(EMBEDDED_DATASET), "-o", str(out),
                 "--support-min-mm", "0"]) == 0
    assert GroundedBank.load(out).config.support_min is None


def test_embedded_dataset_copy_grounds_like_the_original(tmp_path: Path) -> None:
    copy = tmp_path / "copy.h5"
    shutil.copyfile(EMBEDDED_DATASET, copy)
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert main(["ground", "pushcube", str(EMBEDDED_DATASET), "-o", str(a)]) == 0
    assert main(["ground", "pushcube", str(copy), "-o", str(b)]) == 0
    first, second = GroundedBank.load(a), GroundedBank.load(b)
    assert first.dataset.fingerprint == second.dataset.fingerprint
    assert first.bounds == second.bounds and first.predicates == second.predicates
