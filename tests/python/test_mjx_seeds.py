"""Several training seeds' Brax evaluation files as mean ± std over seeds (video2stl.mjx.seeds)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from video2stl.cli import main
from video2stl.mjx.seeds import (
    aggregate_seeds,
    load_seed_evaluation,
    load_seeds_record,
    seed_fields,
    seeds_record,
    seeds_table,
)

COMMANDS = (0.3, 1.6, 2.1)


def _evaluation(tmp_path: Path, name: str, train_seed: int, success: list[float],
                cot: list[float], method: str = "locomotion_qwen", env_steps: int = 1000,
                commands: tuple[float, ...] = COMMANDS, **overrides: Any) -> Path:
    record: dict[str, Any] = {
        "method": method, "env_steps": env_steps, "seed": train_seed, "eval_seed": 0,
        "episodes_per_velocity": 20, "steps_per_episode": 500, "warmup_steps": 50,
        "init_joint_noise": 0.05, "ppo_settings": {"seed": train_seed, "num_envs": 8192},
        "results": [{"command": v, "episodes": 20, "survival": 1.0, "success": s,
                     "success_std": 0.0, "survival_std": 0.0, "cot_mean": c, "cot_std": 0.01,
                     "forward_velocity_mean": v * s, "forward_velocity_std": 0.0}
                    for v, s, c in zip(commands, success, cot, strict=True)],
    }
    record.update(overrides)
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(record))
    return path


def test_mean_and_std_over_seeds_per_command(tmp_path: Path) -> None:
    a = _evaluation(tmp_path, "a", 0, [1.0, 1.0, 0.5], [2.0, 1.0, 1.5], env_steps=400)
    b = _evaluation(tmp_path, "b", 1, [1.0, 0.5, 0.0], [3.0, 0.8, 1.1], env_steps=200)
    agg = aggregate_seeds([load_seed_evaluation(a), load_seed_evaluation(b)])
    assert agg.seeds == (0, 1) and agg.env_steps == (400, 200)
    low, mid, high = agg.commands
    assert low.cot.mean == pytest.approx(2.5) and low.cot.std == pytest.approx(0.5)
    assert mid.success.mean == pytest.approx(0.75) and mid.success.std == pytest.approx(0.25)
    assert high.success.mean == pytest.approx(0.25) and high.cot.mean == pytest.approx(1.3)
    assert high.forward_velocity.mean == pytest.approx(2.1 * 0.25)
    table = seeds_table(agg)
    assert "| 1.6 | 75 ± 25 % | 100 ± 0 % | 0.90 ± 0.10 |" in table
    assert "seed 0: 400, seed 1: 200" in table
    assert "100 % / 0.92 |" in table  # the paper's Qwen at 1.6 m/s


def test_a_seed_without_survivors_is_left_out_of_the_cot_cell(tmp_path: Path) -> None:
    a = _evaluation(tmp_path, "a", 0, [1.0] * 3, [2.0, 1.0, 1.2])
    b = _evaluation(tmp_path, "b", 1, [1.0, 1.0, 0.0], [2.0, 1.0, float("nan")])
    agg = aggregate_seeds([load_seed_evaluation(a), load_seed_evaluation(b)])
    assert agg.commands[2].cot.n == 1 and agg.commands[2].cot.mean == pytest.approx(1.2)
    assert "1.20 ± 0.00 (1 of 2 seeds)" in seeds_table(agg)
    record = seeds_record(agg)
    assert record["results"][2]["cot"] == {"mean": 1.2, "std": 0.0, "seeds": 1}
    json.dumps(record, allow_nan=False)


def test_different_methods_are_refused_naming_the_file(tmp_path: Path) -> None:
    a = _evaluation(tmp_path, "a", 0, [1.0] * 3, [1.0] * 3)
    b = _evaluation(tmp_path, "b", 1, [1.0] * 3, [1.0] * 3, method="heuristic")
    with pytest.raises(ValueError, match=r"b\.json: method 'heuristic'"):
        aggregate_seeds([load_seed_evaluation(a), load_seed_evaluation(b)])


def test_one_training_seed_twice_is_refused(tmp_path: Path) -> None:
    a = _evaluation(tmp_path, "a", 3, [1.0] * 3, [1.0] * 3)
    b = _evaluation(tmp_path, "b", 3, [1.0] * 3, [1.0] * 3)
    with pytest.raises(ValueError, match=r"training seed 3 is also the seed of .*a\.json"):
        aggregate_seeds([load_seed_evaluation(a), load_seed_evaluation(b)])


def test_other_commands_or_protocol_are_refused(tmp_path: Path) -> None:
    a = _evaluation(tmp_path, "a", 0, [1.0] * 3, [1.0] * 3)
    b = _evaluation(tmp_path, "b", 1, [1.0] * 3, [1.0] * 3, commands=(0.3, 1.6, 2.0))
    c = _evaluation(tmp_path, "c", 2, [1.0] * 3, [1.0] * 3, warmup_steps=20)
    with pytest.raises(ValueError, match=r"b\.json: commanded velocities"):
        aggregate_seeds([load_seed_evaluation(a), load_seed_evaluation(b)])
    with pytest.raises(ValueError, match=r"c\.json: warmup_steps = 20"):
        aggregate_seeds([load_seed_evaluation(a), load_seed_evaluation(c)])


def test_bad_files_name_the_key(tmp_path: Path) -> None:
    no_seed = _evaluation(tmp_path, "a", 0, [1.0] * 3, [1.0] * 3, ppo_settings=None)
    with pytest.raises(ValueError, match=r"a\.json: ppo_settings\.seed is missing"):
        load_seed_evaluation(no_seed)
    bad = _evaluation(tmp_path, "b", 0, [1.0] * 3, [1.0] * 3)
    data = json.loads(bad.read_text())
    data["results"][1]["cot_mean"] = "low"
    bad.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"results\[1\]\.cot_mean: expected a number"):
        load_seed_evaluation(bad)
    no_steps = _evaluation(tmp_path, "c", 0, [1.0] * 3, [1.0] * 3, env_steps=None)
    with pytest.raises(ValueError, match=r"c\.json: env_steps must be an integer, got None"):
        load_seed_evaluation(no_steps)
    with pytest.raises(FileNotFoundError, match="missing.json"):
        load_seed_evaluation(tmp_path / "missing.json")


def test_cli_writes_the_table_and_the_numbers(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    a = _evaluation(tmp_path, "a", 0, [1.0] * 3, [1.0, 1.2, 1.4], method="heuristic")
    b = _evaluation(tmp_path, "b", 1, [1.0, 1.0, 0.0], [1.2, 1.2, 1.2], method="heuristic")
    md, out = tmp_path / "seeds.md", tmp_path / "seeds.json"
    assert main(["brax", "seeds", str(a), str(b), "-o", str(md), "--json", str(out)]) == 0
    assert "0 % / 1.40 |" in md.read_text()  # the paper's heuristic at 2.1 m/s
    numbers = json.loads(out.read_text())
    assert numbers["seeds"] == [0, 1]
    assert numbers["results"][2]["success"]["mean"] == pytest.approx(0.5)
    assert main(["brax", "seeds", str(a), str(a)]) == 2
    assert "training seed 0 is also" in capsys.readouterr().err


def test_seed_fields_hold_the_training_and_the_evaluation_seed() -> None:
    assert seed_fields({"settings": {"seed": 1}}, 0) == {"seed": 1, "eval_seed": 0}
    assert seed_fields({}, 4) == {"seed": None, "eval_seed": 4}
    assert seed_fields({"settings": None}, 2) == {"seed": None, "eval_seed": 2}


def test_a_written_aggregate_reads_back_equal(tmp_path: Path) -> None:
    a = _evaluation(tmp_path, "a", 0, [1.0] * 3, [2.0, 1.0, 1.2])
    b = _evaluation(tmp_path, "b", 1, [1.0, 1.0, 0.0], [2.0, 1.0, float("nan")])
    agg = aggregate_seeds([load_seed_evaluation(a), load_seed_evaluation(b)])
    out = tmp_path / "agg.json"
    out.write_text(json.dumps(seeds_record(agg), allow_nan=False))
    back = load_seeds_record(out)
    assert back.method == agg.method and back.seeds == agg.seeds
    assert back.env_steps == agg.env_steps and back.files == agg.files
    assert back.commands == agg.commands


def test_a_bad_aggregate_names_the_key(tmp_path: Path) -> None:
    a = _evaluation(tmp_path, "a", 0, [1.0] * 3, [1.0] * 3)
    record = seeds_record(aggregate_seeds([load_seed_evaluation(a)]))
    bad = tmp_path / "bad.json"
    record["results"][1]["cot"]["mean"] = None
    bad.write_text(json.dumps(record))
    with pytest.raises(ValueError, match=r"bad\.json: results\[1\]\.cot\.mean: expected a number "
                                         r"over 1 seeds"):
        load_seeds_record(bad)
    record["results"][1]["cot"]["mean"] = 1.0
    record["env_steps"] = [1000, 2000]
    bad.write_text(json.dumps(record))
    with pytest.raises(ValueError, match=r"bad\.json: seeds and env_steps must be equally long"):
        load_seeds_record(bad)


def test_cli_plots_several_methods_and_refuses_an_evaluation_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    aggregates = []
    for method in ("heuristic", "locomotion_qwen"):
        files = [str(_evaluation(tmp_path, f"{method}{seed}", seed, [1.0] * 3,
                                 [1.0 + seed, 1.1, 1.2], method=method)) for seed in (0, 1)]
        out = tmp_path / f"{method}_seeds.json"
        assert main(["brax", "seeds", *files, "-o", str(tmp_path / "t.md"), "--json",
                     str(out)]) == 0
        aggregates.append(str(out))
    png = tmp_path / "plot.png"
    assert main(["brax", "seeds-plot", *aggregates, "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*.tmp"))
    evaluation = tmp_path / "heuristic0.json"
    assert main(["brax", "seeds-plot", str(evaluation), "-o", str(png)]) == 2
    assert "heuristic0.json: missing key 'seeds'" in capsys.readouterr().err
