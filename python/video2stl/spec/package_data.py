"""Where the package's data files live: ``video2stl/data`` (embedded banks, prompt templates)."""

from __future__ import annotations

from pathlib import Path

DATA_DIR = Path(__file__).resolve().parent.parent / "data"
