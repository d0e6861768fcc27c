"""video2stl: video → grounded Signal Temporal Logic specifications → RL rewards.

The robustness kernel is Rust (``video2stl._core``); this package re-exports it together with
the semantics selector and the pipeline's Python layers.
"""

from __future__ import annotations

from video2stl._core import (
    Bank,
    Formula,
    PrefixMonitor,
    RollingMonitor,
    __version__,
    get_num_threads,
    parse,
    set_num_threads,
    smax_sp,
    smin_sp,
)
from video2stl.errors import ParseError, Video2STLError
from video2stl.semantics import Boltzmann, Hard, Semantics

__all__ = [
    "Bank",
    "Boltzmann",
    "Formula",
    "Hard",
    "ParseError",
    "PrefixMonitor",
    "RollingMonitor",
    "Semantics",
    "Video2STLError",
    "__version__",
    "get_num_threads",
    "parse",
    "set_num_threads",
    "smax_sp",
    "smin_sp",
]
