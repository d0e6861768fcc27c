"""Grounded margins: the ``[T, P]`` / ``[B, P]`` arrays the kernel's monitors consume.

A :class:`MarginModel` turns raw signals into the signed margins of a grounded bank's atoms,
column ``p`` for ``predicates[p]`` (paper Sec. 4.3, ``rho_p(x_t; theta_p)``), offline for whole
trajectories and online through :class:`MarginStream`; both go through the same
:class:`~video2stl.grounding.frames.SignalFrame` code, so they agree exactly.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt

from video2stl.datasets import Trajectory
from video2stl.grounding.artifact import GroundedBank, PredicateRecord
from video2stl.grounding.config import GroundingConfig
from video2stl.grounding.frames import FrameStream, SignalFrame
from video2stl.grounding.locomotion import LocomotionPreset, preset
from video2stl.grounding.predicates import Atom, PredicateDefinition
from video2stl.grounding.quantiles import FloatArray, GroundingError
from video2stl.grounding.registry import library


class MarginModel:
    """Margins of a fixed list of grounded atoms."""

    def __init__(
        self,
        domain: str,
        records: Sequence[PredicateRecord],
        config: GroundingConfig,
        locomotion_preset: LocomotionPreset | None = None,
    ) -> None:
        definitions = library(domain, config, locomotion_preset)
        self._entries: list[tuple[PredicateDefinition, Atom, dict[str, float]]] = []
        for record in records:
            if record.name not in definitions:
                raise GroundingError(f"predicate {record.atom!r} has no {domain} margin definition")
            atom = Atom(record.name, tuple(record.args))
            definitions[record.name].check(atom)
            self._entries.append((definitions[record.name], atom, record.values()))
        self.predicates: list[str] = [record.atom for record in records]

    @classmethod
    def from_artifact(cls, grounded: GroundedBank) -> MarginModel:
        chosen = None
        if grounded.preset is not None:
            chosen = preset(grounded.preset.name, grounded.preset.mode)
        return cls(grounded.domain, grounded.predicates, grounded.config, chosen)

    def frame_margins(self, frame: SignalFrame) -> FloatArray:
        """``[N, P]`` margins of the rows of ``frame``."""
        columns = []
        for definition, atom, values in self._entries:
            column = np.asarray(definition.margin(atom, frame, values), dtype=np.float64)
            if column.shape != (frame.rows,):
                raise GroundingError(
                    f"margin of {atom.text} has shape {column.shape}, expected ({frame.rows},)"
                )
            if np.isnan(column).any():
                row = int(np.flatnonzero(np.isnan(column))[0])
                raise GroundingError(f"margin of {atom.text} is NaN at row {row}")
            columns.append(column)
        if not columns:
            return np.zeros((frame.rows, 0), dtype=np.float64)
        return np.stack(columns, axis=1)

    def margins(self, trajectory: Trajectory) -> FloatArray:
        """``[T, P]`` margins over a whole trajectory."""
        return self.frame_margins(SignalFrame.from_trajectory(trajectory))


class MarginStream:
    """Online margins for ``num_envs`` environments: raw signals ``[B, ...]`` in, ``[B, P]`` out."""

    def __init__(self, model: MarginModel, num_envs: int) -> None:
        self.model = model
        self._frames = FrameStream(num_envs)

    @property
    def num_envs(self) -> int:
        return self._frames.num_envs

    def push(self, signals: Mapping[str, npt.ArrayLike]) -> FloatArray:
        return self.model.frame_margins(self._frames.push(signals))

    def reset(self, mask: npt.ArrayLike | None = None) -> None:
        self._frames.reset(mask)

    def state(self) -> dict[str, object]:
        """The frame state the next push reads (:meth:`FrameStream.state`)."""
        return self._frames.state()

    def load_state(self, state: Mapping[str, object]) -> None:
        self._frames.load_state(state)

    def mask(self, mask: npt.ArrayLike | None) -> npt.NDArray[np.bool_]:
        return self._frames.mask(mask)
