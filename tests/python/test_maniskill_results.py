"""The ManiSkill results table: results files grouped over seeds, beside the paper's figures."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from video2stl.cli import main
from video2stl.maniskill.results import REQUIRED, collect_rows, results_table


def write_result(path: Path, method: str, seed: int, once: float, end: float,
                 steps: int = 2_000_000, reward_mode: str | None = None) -> None:
    record = {"task": "PushCube-v1", "method": method, "env_steps_trained": steps, "seed": seed,
              "episodes": 128, "success_once": {"mean": once, "std": 0.25},
              "success_at_end": {"mean": end, "std": 0.5}, "wall_seconds": {"train": 1.0},
              "machine": "test", "git_commit": "0" * 40, "command": "video2stl maniskill train"}
    assert all(k in record for k in REQUIRED)
    if reward_mode is not None:
        record["reward_mode"] = reward_mode
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record))


def test_rows_average_over_seeds_and_keep_budgets_apart(tmp_path: Path) -> None:
    write_result(tmp_path / "pushcube" / "pushcube.json", "pushcube", 1, 0.9, 0.8)
    write_result(tmp_path / "seed2" / "pushcube" / "pushcube.json", "pushcube", 2, 0.7, 0.6)
    write_result(tmp_path / "pushcube" / "native.json", "native", 1, 0.5, 0.25)
    write_result(tmp_path / "pushcube" / "cpu" / "native.json", "native", 1, 0.1, 0.0, 299_520)
    (tmp_path / "pushcube" / "grounded_bank.json").write_text(json.dumps({"formulas": []}))
    rows = {(r.method, r.env_steps): r for r in collect_rows(tmp_path)}
    assert sorted(rows) == [("native", 299_520), ("native", 2_000_000), ("pushcube", 2_000_000)]
    stl = rows[("pushcube", 2_000_000)]
    assert stl.seeds == (1, 2)
    assert stl.cell(0) == "80.0 ± 10.0"
    assert stl.cell(1) == "70.0 ± 10.0"
    native = rows[("native", 2_000_000)]
    assert native.cell(0) == "50.0 (± 25.0 ep)"
    assert native.cell(1) == "25.0 (± 50.0 ep)"
    table = results_table(list(rows.values()))
    assert "| pushcube | pushcube | 2,000,000 | 1,2 | 80.0 ± 10.0 | 70.0 ± 10.0 | 95 / 93 |" in table
    assert "| pushcube | native | 2,000,000 | 1 | 50.0 (± 25.0 ep) | 25.0 (± 50.0 ep) | 100 / 84 |" \
        in table


def test_the_paper_figures_follow_the_reward_mode_not_the_method_name(tmp_path: Path) -> None:
    write_result(tmp_path / "pushcube" / "native_ablation.json", "native_ablation", 1, 0.0, 0.0,
                 reward_mode="native")
    write_result(tmp_path / "pushcube" / "mixed.json", "mixed", 1, 0.5, 0.5,
                 reward_mode="stl+native")
    table = results_table(collect_rows(tmp_path))
    assert "| pushcube | native_ablation | 2,000,000 | 1 | 0.0 (± 25.0 ep) | 0.0 (± 50.0 ep) " \
        "| 100 / 84 |" in table
    assert "| pushcube | mixed | 2,000,000 | 1 | 50.0 (± 25.0 ep) | 50.0 (± 50.0 ep) |  |" in table


def test_the_same_seed_twice_is_an_error_naming_both_files(tmp_path: Path) -> None:
    write_result(tmp_path / "a" / "pushcube" / "native.json", "native", 1, 0.5, 0.5)
    write_result(tmp_path / "b" / "pushcube" / "native.json", "native", 1, 0.6, 0.6)
    with pytest.raises(ValueError, match="one seed twice.*a/pushcube/native.json.*b/pushcube"):
        collect_rows(tmp_path)


def test_table_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write_result(tmp_path / "pushcube" / "native.json", "native", 1, 1.0, 1.0)
    assert main(["maniskill", "table", "--root", str(tmp_path)]) == 0
    assert "| pushcube | native | 2,000,000 | 1 | 100.0 (± 25.0 ep)" in capsys.readouterr().out
    out = tmp_path / "table.md"
    assert main(["maniskill", "table", "--root", str(tmp_path), "-o", str(out)]) == 0
    assert out.read_text().startswith("| task | method |")
    assert main(["maniskill", "table", "--root", str(tmp_path / "missing")]) == 2
    assert "no such folder" in capsys.readouterr().err


def test_the_committed_results_make_one_table() -> None:
    # Every evaluation committed under results/maniskill must group without a clash (two files
    # of one method, seed and budget would be refused), so the command works on this repository.
    root = Path(__file__).resolve().parents[2] / "results" / "maniskill"
    rows = collect_rows(root)
    assert {row.task for row in rows} >= {"pushcube", "stackcube", "placesphere", "liftpegupright"}
    assert "| stackcube | stackcube_phi4 | 640,000 |" in results_table(rows)
