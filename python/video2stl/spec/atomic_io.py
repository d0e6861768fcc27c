"""Atomic file writes for every artifact the package writes (traces, banks, caches, schemas,
reports, checkpoints, results).

A file is written to a temporary file in its own directory, flushed to disk and moved over the
target with :func:`os.replace`, so a reader sees the old file or the whole new one, never a part.
The new file gets the target's current permissions, or ``0o666`` less the process umask (the
temporary file itself is created ``0o600``).
"""

from __future__ import annotations

import json
import os
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any


def new_file_mode(target: Path) -> int:
    """The target's current permissions, else the usual ``0o666`` less the process umask."""
    if target.exists():
        return stat.S_IMODE(target.stat().st_mode)
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


@contextmanager
def temporary_beside(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary path next to ``path`` (parents created) for writers that open files by name;
    moved over ``path`` when the block ends, removed if it raises."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    descriptor, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.",
                                        suffix=".tmp")
    os.close(descriptor)
    temporary = Path(name)
    try:
        yield temporary
        with open(temporary, "rb") as written:
            os.fsync(written.fileno())
        os.chmod(temporary, new_file_mode(target))
        os.replace(temporary, target)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


@contextmanager
def open_atomic(path: str | os.PathLike[str]) -> Iterator[IO[bytes]]:
    """A binary file handle whose content replaces ``path`` when the block ends."""
    with temporary_beside(path) as temporary, open(temporary, "wb") as handle:
        yield handle
        handle.flush()


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically, creating parent directories; returns the path."""
    with open_atomic(path) as handle:
        handle.write(data)
    return Path(path)


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically, creating parent directories; returns the path."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_png_atomic(path: str | os.PathLike[str], figure: Any, dpi: int = 120) -> Path:
    """Save a matplotlib figure (anything with ``savefig(file, format=, dpi=)``) as a PNG at
    ``path`` atomically; returns the path."""
    with open_atomic(path) as handle:
        figure.savefig(handle, format="png", dpi=dpi)
    return Path(path)


def dumps_json(data: Any) -> str:
    """The JSON text every artifact uses: two-space indent, non-ASCII kept, final newline."""
    return json.dumps(data, indent=2, ensure_ascii=False) + "\n"


def write_json_atomic(path: str | os.PathLike[str], data: Any) -> Path:
    """Write ``data`` as JSON to ``path`` atomically; returns the path."""
    return write_text_atomic(path, dumps_json(data))
