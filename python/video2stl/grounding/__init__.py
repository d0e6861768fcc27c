"""Target-embodiment grounding (paper Sec. 4.3): symbolic bank + trajectories -> numbers.

* :func:`ground_bank` — split ``D+`` into ``D_ground`` / ``D_filter`` and fit every predicate
  threshold (:mod:`.manipulation`, :mod:`.locomotion`, via :mod:`.registry`) and every symbolic
  time bound (:mod:`.temporal`) on ``D_ground``;
* :class:`GroundedBank` — the JSON artifact with each number's provenance (:mod:`.artifact`);
* :class:`MarginModel` / :class:`MarginStream` — raw signals to grounded margins, offline and
  online (:mod:`.margins`);
* :func:`groundable_predicates` — the predicate names with a margin, per domain;
* :func:`preset` — the paper's fixed locomotion constants (Appendix parameter tables).
"""

from __future__ import annotations

from video2stl.grounding.artifact import GroundedBank
from video2stl.grounding.config import GroundingConfig
from video2stl.grounding.locomotion import LocomotionPreset, preset
from video2stl.grounding.margins import MarginModel, MarginStream
from video2stl.grounding.pipeline import ground_bank
from video2stl.grounding.quantiles import GroundingError
from video2stl.grounding.registry import groundable_predicates

__all__ = [
    "GroundedBank",
    "GroundingConfig",
    "GroundingError",
    "LocomotionPreset",
    "MarginModel",
    "MarginStream",
    "ground_bank",
    "groundable_predicates",
    "preset",
]
