"""Causal sample frames: what a predicate margin may look at when it is evaluated.

Every margin of the predicate libraries is causal: at step ``t`` it uses the current sample, the
previous sample (contact transitions, instantaneous motion ``m(t)``) and the episode's first
sample (displacement and cumulative goal progress of the PushCube grounding, the reset trunk
height of the locomotion tables). A :class:`SignalFrame` holds those three views for a batch of
rows, so the same margin code serves whole trajectories offline (one row per time step) and
batched environments online (one row per environment, see :class:`FrameStream`); the two agree
sample for sample by construction.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from video2stl.datasets import Trajectory
from video2stl.grounding.quantiles import FloatArray, GroundingError

BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True)
class SignalFrame:
    """Rows of samples with their causal context.

    ``current[name]``, ``previous[name]`` and ``first[name]`` are float64 ``[N, ...]``; rows
    where ``has_previous`` is false (an episode's first step) carry the current sample in
    ``previous``.
    """

    current: Mapping[str, FloatArray]
    previous: Mapping[str, FloatArray]
    first: Mapping[str, FloatArray]
    has_previous: BoolArray

    @property
    def rows(self) -> int:
        return int(self.has_previous.shape[0])

    def _lookup(self, view: Mapping[str, FloatArray], name: str) -> FloatArray:
        if name not in view:
            raise GroundingError(
                f"signal {name!r} is needed but missing; available signals: {sorted(view)}"
            )
        return view[name]

    def now(self, name: str) -> FloatArray:
        """The current sample of signal ``name``."""
        return self._lookup(self.current, name)

    def before(self, name: str) -> FloatArray:
        """The previous sample of ``name`` (the current one where there is no previous)."""
        return self._lookup(self.previous, name)

    def start(self, name: str) -> FloatArray:
        """The episode's first sample of ``name``."""
        return self._lookup(self.first, name)

    @classmethod
    def from_trajectory(cls, trajectory: Trajectory) -> SignalFrame:
        """One row per time step of ``trajectory``."""
        current = dict(trajectory.signals)
        previous = {name: np.concatenate([a[:1], a[:-1]]) for name, a in current.items()}
        first = {name: np.broadcast_to(a[:1], a.shape) for name, a in current.items()}
        has_previous = np.ones(trajectory.length, dtype=np.bool_)
        has_previous[0] = False
        return cls(current=current, previous=previous, first=first, has_previous=has_previous)


class FrameStream:
    """Online frames for ``num_envs`` environments fed one step at a time.

    :meth:`push` takes the current samples ``[B, ...]`` of every signal and returns the frame of
    that step; :meth:`reset` marks environments whose next sample starts a new episode.
    """

    def __init__(self, num_envs: int) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise GroundingError(f"num_envs must be an int, got {type(num_envs).__name__}")
        if num_envs < 1:
            raise GroundingError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = int(num_envs)
        self._first: dict[str, FloatArray] = {}
        self._previous: dict[str, FloatArray] = {}
        self._fresh = np.ones(self.num_envs, dtype=np.bool_)

    def reset(self, mask: npt.ArrayLike | None = None) -> None:
        """Start new episodes in the environments ``mask`` selects (bool ``[B]``; None: all)."""
        self._fresh |= self.mask(mask)

    def mask(self, mask: npt.ArrayLike | None) -> BoolArray:
        """``mask`` checked as a bool ``[B]`` array (all true for None)."""
        if mask is None:
            return np.ones(self.num_envs, dtype=np.bool_)
        array = np.asarray(mask)
        if array.dtype != np.bool_ or array.shape != (self.num_envs,):
            raise GroundingError(
                f"reset mask must be a bool array of shape ({self.num_envs},), "
                f"got dtype {array.dtype} shape {array.shape}"
            )
        return array

    def _env_rows(self, value: npt.ArrayLike, label: str) -> FloatArray:
        """``value`` as float64 with one leading row per env, or an error naming ``label``."""
        array = np.asarray(value, dtype=np.float64)
        if array.ndim < 1 or array.shape[0] != self.num_envs:
            raise GroundingError(
                f"{label} must have a leading env axis of {self.num_envs}, got shape {array.shape}"
            )
        return array

    def state(self) -> dict[str, object]:
        """A copy of what the next :meth:`push` reads: each env's first and previous samples of
        the current episode and which envs start a new one (for checkpoints)."""
        return {
            "first": {name: a.copy() for name, a in self._first.items()},
            "previous": {name: a.copy() for name, a in self._previous.items()},
            "fresh": self._fresh.copy(),
        }

    def load_state(self, state: Mapping[str, object]) -> None:
        """Continue from a :meth:`state` of a stream with the same ``num_envs``."""
        fresh = np.asarray(state["fresh"])
        if fresh.dtype != np.bool_ or fresh.shape != (self.num_envs,):
            raise GroundingError(
                f"frame state 'fresh' must be a bool array of shape ({self.num_envs},), "
                f"got dtype {fresh.dtype} shape {fresh.shape}"
            )
        views: dict[str, dict[str, FloatArray]] = {}
        for key in ("first", "previous"):
            given = state[key]
            if not isinstance(given, Mapping):
                raise GroundingError(f"frame state {key!r} must map signal names to arrays")
            views[key] = {}
            for name, value in given.items():
                views[key][name] = self._env_rows(value, f"frame state {key}[{name!r}]").copy()
        if set(views["first"]) != set(views["previous"]):
            raise GroundingError(
                f"frame state signals differ: first {sorted(views['first'])}, "
                f"previous {sorted(views['previous'])}"
            )
        self._first, self._previous, self._fresh = views["first"], views["previous"], fresh.copy()

    def push(self, signals: Mapping[str, npt.ArrayLike]) -> SignalFrame:
        current: dict[str, FloatArray] = {}
        for name, value in signals.items():
            array = self._env_rows(value, f"signal {name!r}")
            if not np.all(np.isfinite(array)):
                env = int(np.argwhere(~np.isfinite(array))[0][0])
                raise GroundingError(f"signal {name!r} has a non-finite value in env {env}")
            current[name] = array
        if self._previous and set(current) != set(self._previous):
            raise GroundingError(
                f"signals changed between steps: expected {sorted(self._previous)}, "
                f"got {sorted(current)}"
            )
        fresh = self._fresh
        shape_of = {name: a.shape[1:] for name, a in current.items()}
        for name, array in self._previous.items():
            if array.shape[1:] != shape_of[name]:
                raise GroundingError(
                    f"signal {name!r} changed per-env shape from {list(array.shape[1:])} "
                    f"to {list(shape_of[name])}"
                )
        first = {
            name: np.where(_rows(fresh, a), a, self._first[name]) if name in self._first else a
            for name, a in current.items()
        }
        previous = {
            name: np.where(_rows(fresh, a), a, self._previous[name])
            if name in self._previous
            else a
            for name, a in current.items()
        }
        frame = SignalFrame(
            current=current, previous=previous, first=first, has_previous=~fresh.copy()
        )
        self._first = {name: a.copy() for name, a in first.items()}
        self._previous = {name: a.copy() for name, a in current.items()}
        self._fresh = np.zeros(self.num_envs, dtype=np.bool_)
        return frame


def _rows(mask: BoolArray, like: FloatArray) -> BoolArray:
    """``mask`` reshaped to broadcast over the per-env trailing axes of ``like``."""
    return mask.reshape((-1,) + (1,) * (like.ndim - 1))
