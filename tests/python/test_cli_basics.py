"""The command line's own options: ``--version`` and naming a shipped trajectory file as
``embedded:NAME`` (issue 9, section 4)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import video2stl as v2s
from video2stl.cli import main
from video2stl.spec.package_data import DATA_DIR, embedded_trajectory_names, trajectory_path


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"video2stl {v2s.__version__}"


def test_embedded_trajectory_names_resolve_to_the_shipped_files() -> None:
    assert "pushcube_v1" in embedded_trajectory_names()
    assert trajectory_path("embedded:pushcube_v1") == DATA_DIR / "trajectories" / "pushcube_v1.h5"
    assert trajectory_path("some/dir/data.h5") == Path("some/dir/data.h5")
    with pytest.raises(FileNotFoundError, match=r"'nope'.*pushcube_v1"):
        trajectory_path("embedded:nope")


def test_ground_reads_the_embedded_trajectory_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "grounded.json"
    assert main(["ground", "pushcube", "embedded:pushcube_v1", "-o", str(out)]) == 0
    grounded = json.loads(out.read_text())
    assert grounded["dataset"]["path"] == str(trajectory_path("embedded:pushcube_v1"))
    assert main(["ground", "pushcube", "embedded:nope", "-o", str(out)]) == 2
    assert "no embedded trajectory file 'nope'" in capsys.readouterr().err
