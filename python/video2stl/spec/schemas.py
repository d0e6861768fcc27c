"""JSON-schema export of the Stage-1 trace and Stage-2 bank models (paper Appendix output formats).

``python -m video2stl.spec.schemas DIR`` writes the four schemas into ``DIR``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from video2stl.spec.atomic_io import write_json_atomic
from video2stl.spec.bank_models import BANK_MODELS
from video2stl.spec.trace_models import TRACE_MODELS

SCHEMA_FILES: dict[str, type[BaseModel]] = {
    **{f"{domain}_trace.schema.json": model for domain, model in TRACE_MODELS.items()},
    **{f"{domain}_bank.schema.json": model for domain, model in BANK_MODELS.items()},
}


def schema_of(model: type[BaseModel]) -> dict[str, Any]:
    """The JSON schema the VLM is asked to follow for ``model``."""
    return model.model_json_schema()


def export(directory: str | os.PathLike[str]) -> list[Path]:
    """Write every schema into ``directory`` (atomically), returning the written paths."""
    root = Path(directory)
    return [write_json_atomic(root / name, schema_of(model)) for name, model in SCHEMA_FILES.items()]


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m video2stl.spec.schemas DIR", file=sys.stderr)
        return 2
    for path in export(argv[0]):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
