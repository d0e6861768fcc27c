"""Atomic writes: whole files or none, with the permissions a plain ``open`` would give."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from video2stl.spec.atomic_io import (
    open_atomic,
    write_json_atomic,
    write_png_atomic,
    write_text_atomic,
)


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_new_files_follow_the_umask_and_parents_are_created(tmp_path: Path) -> None:
    previous = os.umask(0o022)
    try:
        path = write_json_atomic(tmp_path / "a" / "b" / "result.json", {"x": 1})
    finally:
        os.umask(previous)
    assert path.read_text() == '{\n  "x": 1\n}\n'
    assert mode(path) == 0o644


def test_an_existing_file_keeps_its_permissions(tmp_path: Path) -> None:
    path = tmp_path / "bank.json"
    path.write_text("old")
    path.chmod(0o640)
    write_text_atomic(path, "new")
    assert path.read_text() == "new"
    assert mode(path) == 0o640


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "checkpoint.pt"
    path.write_bytes(b"old")
    with pytest.raises(RuntimeError, match="disk full"), open_atomic(path) as handle:
        handle.write(b"half")
        raise RuntimeError("disk full")
    assert path.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.pt"]


def test_a_figure_is_saved_whole_or_not_at_all(tmp_path: Path) -> None:
    from matplotlib.figure import Figure

    figure = Figure(figsize=(2, 2))
    figure.add_subplot().plot([0, 1], [1, 0])
    path = tmp_path / "plots" / "curve.png"
    write_png_atomic(path, figure, dpi=50)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    class Broken:
        def savefig(self, handle: object, format: str, dpi: int) -> None:
            raise ValueError("cannot draw")

    with pytest.raises(ValueError, match="cannot draw"):
        write_png_atomic(path, Broken())
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in path.parent.iterdir()) == ["curve.png"]
