"""``video2stl validate`` and ``video2stl show``: exit codes, ``--json`` output, the table."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from video2stl.cli import main
from video2stl.spec.banks import embedded_path

TRACE: dict[str, Any] = {
    "locomotion_context": {"type": "treadmill", "confidence": 0.9, "evidence": "belt"},
    "visibility": {
        "trunk": "clear",
        "front_left": "clear",
        "front_right": "clear",
        "hind_left": "clear",
        "hind_right": "clear",
    },
    "observed_events": [
        {
            "event_id": "e1",
            "predicate": "Touchdown(hind_right)",
            "event_class": "essential_candidate",
            "confidence": 0.8,
            "visual_evidence": "lands",
        },
        {
            "event_id": "e2",
            "predicate": "Touchdown(front_right)",
            "event_class": "essential_candidate",
            "confidence": 0.8,
            "visual_evidence": "lands next",
        },
    ],
    "repeated_states": [],
    "inter_leg_relations": [],
    "persistent_properties": [
        {"predicate": "Support_count_at_least(2)", "confidence": 0.9, "evidence": "two feet"}
    ],
    "uncertainties": [],
}


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_validate_embedded_bank_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "validate", str(embedded_path("locomotion_qwen")), "--json")
    assert code == 0
    rows = json.loads(out)
    assert len(rows) == 15 and set(rows[0]) == {"candidate_id", "status", "reason"}
    assert [r["candidate_id"] for r in rows if r["status"] == "rejected"] == ["phi11"]
    assert rows[10]["reason"].startswith("disjunction:")
    assert all(r["reason"] is None for r in rows if r["status"] == "ok")


def test_strict_exit_code(capsys: pytest.CaptureFixture[str]) -> None:
    assert _run(capsys, "validate", "locomotion_gpt", "--strict")[0] == 1
    assert _run(capsys, "validate", "locomotion_gpt", "--strict", "--groundable", "all")[0] == 0
    code, out, _ = _run(capsys, "validate", "pushcube", "--strict")
    assert code == 0
    assert out.splitlines()[-1] == "8 ok, 0 rejected (manipulation, manipulation-ontology/1)"
    code, out, _ = _run(capsys, "validate", "locomotion_gpt")
    assert code == 0 and "phi11: rejected: ungrounded" in out


def test_malformed_files_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    code, _, err = _run(capsys, "validate", str(broken))
    assert code == 2 and "not valid JSON" in err and "line 1 column 2" in err
    wrong = tmp_path / "wrong.json"
    data = json.loads(embedded_path("pushcube").read_text())
    data["candidate_specifications"][2]["semantic_complexity"] = "extreme"
    wrong.write_text(json.dumps(data))
    code, _, err = _run(capsys, "validate", str(wrong), "--strict")
    assert code == 2 and "candidate_specifications.2.semantic_complexity" in err
    assert _run(capsys, "validate", str(tmp_path / "absent.json"))[0] == 2
    assert _run(capsys, "show", str(broken))[0] == 2
    code, _, err = _run(capsys, "validate", "pushcube", "--domain", "locomotion")
    assert code == 2 and "not a valid locomotion bank" in err


def test_validate_against_a_trace(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    trace = tmp_path / "trace.json"
    trace.write_text(json.dumps(TRACE))
    code, out, _ = _run(capsys, "validate", "locomotion_qwen", "--trace", str(trace), "--json")
    assert code == 0
    verdicts = {row["candidate_id"]: row for row in json.loads(out)}
    assert verdicts["phi5"]["status"] == "ok"
    assert verdicts["phi13"]["status"] == "ok"
    assert verdicts["phi1"]["status"] == "rejected"
    assert verdicts["phi1"]["reason"].startswith("unsupported: Liftoff(hind_right) is not supported")
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"manipulation_context": {}}))
    assert _run(capsys, "validate", "locomotion_qwen", "--trace", str(other))[0] == 2


def test_show_prints_the_table(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "show", "stackcube")
    assert code == 0
    lines = out.splitlines()
    assert lines[0].split() == ["id", "status", "span", "predicates", "formula"]
    phi2 = next(line for line in lines if line.startswith("phi2 "))
    assert "H_task + h_goal + h_reach" in phi2
    assert "Grasped(object), Toward_goal(object), At_goal(object)" in phi2
    assert phi2.endswith(
        "F_[0,H_task](Grasped(object) AND F_[0,h_reach](Toward_goal(object) "
        "AND F_[0,h_goal](At_goal(object))))"
    )
    code, out, _ = _run(capsys, "show", "locomotion_gemini")
    assert code == 0
    assert "ok (implementation)" in next(line for line in out.splitlines() if line.startswith("track_y"))
    code, out, _ = _run(capsys, "show", "locomotion_gpt")
    assert out.splitlines()[-1].startswith("phi11: rejected: ungrounded: Periodic_leg_motion")
