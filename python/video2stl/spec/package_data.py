"""Where the package's data files live: ``video2stl/data`` (embedded banks, prompt templates,
trajectory files), and how a command line names an embedded trajectory file."""

from __future__ import annotations

from pathlib import Path

DATA_DIR = Path(__file__).resolve().parent.parent / "data"

EMBEDDED_PREFIX = "embedded:"
"""``embedded:NAME`` on a command line names ``video2stl/data/trajectories/NAME.h5``."""


def embedded_trajectory_names() -> list[str]:
    """The names of the trajectory files shipped with the package, e.g. ``pushcube_v1``."""
    return sorted(p.stem for p in (DATA_DIR / "trajectories").glob("*.h5"))


def trajectory_path(argument: str) -> Path:
    """The file a command-line trajectory argument names: ``embedded:NAME`` for a shipped file,
    anything else a path.

    Raises:
        FileNotFoundError: ``embedded:NAME`` with no shipped file of that name (the message
            lists the names there are).
    """
    if not argument.startswith(EMBEDDED_PREFIX):
        return Path(argument)
    name = argument[len(EMBEDDED_PREFIX):]
    names = embedded_trajectory_names()
    if name not in names:
        raise FileNotFoundError(
            f"no embedded trajectory file {name!r}: the package ships {', '.join(names) or 'none'} "
            f"(name one as {EMBEDDED_PREFIX}NAME)"
        )
    return DATA_DIR / "trajectories" / f"{name}.h5"
