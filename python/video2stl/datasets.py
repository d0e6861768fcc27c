"""Sets of robot trajectories on disk: the data that grounds and filters an STL bank.

Video2STL fits every predicate threshold, temporal bound and reward scale from successful
trajectories of the target robot and validates the grounded bank on a disjoint held-out set
(paper Sec. 4.3, Algorithm 1 line 3: ``D+ = D_ground ∪ D_filter``, ``D_ground ∩ D_filter = ∅``,
70/30 split). This module holds those trajectories in memory (:class:`Trajectory`,
:class:`TrajectorySet`), stores them in a versioned HDF5 layout, validates that layout on load and
makes the seeded, recorded split (:class:`DatasetSplit`). It depends on numpy, and on h5py for
reading and writing files (imported there, so the reward path runs where h5py is absent).

HDF5 layout (format ``video2stl-trajectories``, version 1; ``docs/DATASETS.md`` has the full
description and the standard signal names)::

    /                        attrs: format, format_version, num_trajectories, meta (JSON text)
    /trajectories/000000     attrs: success (bool), dt (float64, s), length (int), meta (JSON text)
    /trajectories/000000/signals/<name>    float32 or float64 dataset [length, ...]
    /trajectories/000001 ...

Signals are returned as read-only float64 arrays whatever the on-disk float width.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from video2stl.errors import Video2STLError
from video2stl.spec.atomic_io import temporary_beside

if TYPE_CHECKING:
    import h5py

FORMAT_NAME = "video2stl-trajectories"
FORMAT_VERSION = 1

MANIPULATION_SIGNALS: Mapping[str, tuple[int, ...]] = {
    "object_pos": (3,),
    "object_quat": (4,),
    "effector_pos": (3,),
    "effector_quat": (4,),
    "effector_vel": (3,),
    "goal_pos": (3,),
    "grasped": (),
    "support_z": (),
    "task_success": (),
}
"""Standard manipulation signals and their per-step shapes (quaternions are w, x, y, z).

``effector_quat``, ``effector_vel`` and ``task_success`` (the simulator's own per-step success
check, 0/1) are optional; the others are what the manipulation predicates are grounded on."""

LOCOMOTION_SIGNALS: Mapping[str, tuple[int, ...]] = {
    "foot_height": (4,),
    "trunk_height": (),
    "trunk_pitch": (),
    "trunk_roll": (),
    "joint_torque": (12,),
    "base_lin_vel": (3,),
    "base_ang_vel": (3,),
    "command": (3,),
}
"""Standard quadruped signals and their per-step shapes (feet in FL, FR, HL, HR order)."""

STANDARD_SIGNALS: Mapping[str, tuple[int, ...]] = {**MANIPULATION_SIGNALS, **LOCOMOTION_SIGNALS}
"""Every standard signal name; a signal with one of these names must have the listed shape."""

BINARY_SIGNALS = frozenset({"grasped", "task_success"})
QUATERNION_SIGNALS = frozenset({"object_quat", "effector_quat"})
QUATERNION_NORM_TOLERANCE = 1e-3

_STORAGE_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))
_LIBVER = ("v110", "latest")
"""HDF5 file-format bounds for writing: files are readable by HDF5 >= 1.10 and, with the 1.10
compact group and chunk indexes, about 4x smaller than the 1.8-compatible layout."""

FloatArray = npt.NDArray[np.float64]


class DatasetError(Video2STLError, ValueError):
    """A trajectory or trajectory file that breaks the format; the message names where."""


def _json_normalised(value: Mapping[str, Any], what: str) -> dict[str, Any]:
    """A detached copy of ``value`` as it reads back from JSON; error if it does not serialise."""
    if not isinstance(value, Mapping):
        raise DatasetError(f"{what} must be a mapping, got {type(value).__name__}")
    try:
        text = json.dumps(dict(value), allow_nan=False, sort_keys=False)
    except (TypeError, ValueError) as exc:
        raise DatasetError(f"{what} is not JSON-serialisable: {exc}") from exc
    loaded: dict[str, Any] = json.loads(text)
    return loaded


def _shape_text(per_step: tuple[int, ...]) -> str:
    """``[T]`` or ``[T, 3]`` style text for a per-step shape."""
    return "[" + ", ".join(["T", *map(str, per_step)]) + "]"


def _check_signal(name: str, array: FloatArray) -> None:
    """Shape and value rules for one signal already converted to float64 ``[T, ...]``."""
    if array.ndim < 1:
        raise DatasetError(f"signal {name!r} must have a time axis, got a scalar")
    if array.shape[0] < 1:
        raise DatasetError(f"signal {name!r} has no samples (shape {array.shape})")
    expected = STANDARD_SIGNALS.get(name)
    if expected is not None and array.shape[1:] != expected:
        raise DatasetError(
            f"signal {name!r} must have shape {_shape_text(expected)}, got {list(array.shape)}"
        )
    if not np.all(np.isfinite(array)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(array))[0])
        raise DatasetError(f"signal {name!r} has a non-finite value at index {bad}")
    if name in BINARY_SIGNALS and not np.all((array == 0.0) | (array == 1.0)):
        step = int(np.argwhere((array != 0.0) & (array != 1.0))[0][0])
        raise DatasetError(f"signal {name!r} must be 0 or 1, got {array[step]} at step {step}")
    if name in QUATERNION_SIGNALS:
        error = np.abs(np.linalg.norm(array, axis=-1) - 1.0)
        if np.any(error > QUATERNION_NORM_TOLERANCE):
            step = int(np.argmax(error))
            raise DatasetError(
                f"signal {name!r} must hold unit quaternions, norm is "
                f"{float(np.linalg.norm(array[step])):.6f} at step {step}"
            )


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One episode: named per-step signals, a success flag, the step duration and metadata.

    Every signal is a float64 array ``[T, ...]`` with the same ``T >= 1``; signals named in
    :data:`STANDARD_SIGNALS` must have the listed per-step shape. ``dt`` is seconds per step.
    ``meta`` must be JSON-serialisable (it is stored as a detached JSON round-tripped copy).
    Construction validates all of this and raises :class:`DatasetError` naming the field.
    """

    signals: Mapping[str, FloatArray]
    success: bool
    dt: float
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.signals, Mapping) or len(self.signals) == 0:
            raise DatasetError("signals must be a non-empty mapping of name -> array")
        converted: dict[str, FloatArray] = {}
        length: int | None = None
        first_name = ""
        for name, value in self.signals.items():
            if not isinstance(name, str) or not name or "/" in name or name in (".", ".."):
                raise DatasetError(f"signal name {name!r} must be a non-empty string without '/'")
            raw = np.asarray(value)
            if raw.dtype.kind not in "buif":
                raise DatasetError(
                    f"signal {name!r} is not a numeric array (dtype {raw.dtype}); "
                    "expected real numbers"
                )
            array = np.array(raw, dtype=np.float64, copy=True)
            _check_signal(name, array)
            if length is None:
                length, first_name = array.shape[0], name
            elif array.shape[0] != length:
                raise DatasetError(
                    f"signal {name!r} has length {array.shape[0]} but signal "
                    f"{first_name!r} has length {length}"
                )
            array.setflags(write=False)
            converted[name] = array
        if not isinstance(self.success, (bool, np.bool_)):
            raise DatasetError(f"success must be a bool, got {type(self.success).__name__}")
        if isinstance(self.dt, (bool, np.bool_)) or not isinstance(
            self.dt, (int, float, np.integer, np.floating)
        ):
            raise DatasetError(f"dt must be a number of seconds, got {type(self.dt).__name__}")
        if not (math.isfinite(float(self.dt)) and float(self.dt) > 0.0):
            raise DatasetError(f"dt must be finite and > 0, got {self.dt}")
        object.__setattr__(self, "signals", converted)
        object.__setattr__(self, "success", bool(self.success))
        object.__setattr__(self, "dt", float(self.dt))
        object.__setattr__(self, "meta", _json_normalised(self.meta, "trajectory meta"))

    @property
    def length(self) -> int:
        """Number of time steps ``T``."""
        return int(next(iter(self.signals.values())).shape[0])


@dataclass(frozen=True)
class DatasetSplit:
    """The disjoint grounding/filtering partition of a trajectory set (paper Sec. 4.3).

    Indices refer to positions in the set that was split; both tuples are sorted.
    """

    ground: TrajectorySet
    filter: TrajectorySet
    ground_indices: tuple[int, ...]
    filter_indices: tuple[int, ...]
    seed: int
    fraction: float

    def to_record(self) -> dict[str, Any]:
        """JSON-serialisable description of the split, for artifacts that must be reproducible."""
        return {
            "seed": self.seed,
            "fraction": self.fraction,
            "num_trajectories": len(self.ground_indices) + len(self.filter_indices),
            "ground_indices": list(self.ground_indices),
            "filter_indices": list(self.filter_indices),
        }


@dataclass(frozen=True, eq=False)
class TrajectorySet:
    """An ordered collection of trajectories with the same signals, plus set-level metadata.

    All trajectories must carry the same signal names with the same per-step shapes. ``meta``
    (task, robot, generator command, versions, creation time, ...) must be JSON-serialisable.
    Subsets made by :meth:`successful`, :meth:`failed` and :meth:`split` append an entry to
    ``meta["selection"]`` recording the operation and the chosen indices.
    """

    trajectories: Sequence[Trajectory]
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        items = tuple(self.trajectories)
        reference: dict[str, tuple[int, ...]] | None = None
        for index, trajectory in enumerate(items):
            if not isinstance(trajectory, Trajectory):
                raise DatasetError(
                    f"trajectory {index} must be a Trajectory, got {type(trajectory).__name__}"
                )
            shapes = {name: array.shape[1:] for name, array in trajectory.signals.items()}
            if reference is None:
                reference = shapes
                continue
            if set(shapes) != set(reference):
                missing = sorted(set(reference) - set(shapes))
                extra = sorted(set(shapes) - set(reference))
                raise DatasetError(
                    f"trajectory {index} signals differ from trajectory 0: "
                    f"missing {missing}, unexpected {extra}"
                )
            for name, shape in shapes.items():
                if shape != reference[name]:
                    raise DatasetError(
                        f"trajectory {index} signal {name!r} has per-step shape {list(shape)}, "
                        f"trajectory 0 has {list(reference[name])}"
                    )
        object.__setattr__(self, "trajectories", items)
        object.__setattr__(self, "meta", _json_normalised(self.meta, "trajectory set meta"))

    def __len__(self) -> int:
        return len(self.trajectories)

    def signal_names(self) -> list[str]:
        """Signal names in the order of the first trajectory (empty for an empty set)."""
        if not self.trajectories:
            return []
        return list(self.trajectories[0].signals)

    def _subset(self, indices: Sequence[int], operation: str) -> TrajectorySet:
        selection = list(self.meta.get("selection", []))
        selection.append({"operation": operation, "indices": [int(i) for i in indices]})
        return TrajectorySet(
            trajectories=[self.trajectories[i] for i in indices],
            meta={**self.meta, "selection": selection},
        )

    def successful(self) -> TrajectorySet:
        """The trajectories whose success flag is set, in their original order."""
        indices = [i for i, t in enumerate(self.trajectories) if t.success]
        return self._subset(indices, "successful")

    def failed(self) -> TrajectorySet:
        """The trajectories whose success flag is not set, in their original order."""
        indices = [i for i, t in enumerate(self.trajectories) if not t.success]
        return self._subset(indices, "failed")

    def split(self, fraction: float = 0.7, seed: int = 0) -> DatasetSplit:
        """Seeded partition into D_ground (``round(fraction * n)`` trajectories) and D_filter.

        Paper Sec. 4.3 / Algorithm 1 line 3 (70/30 by default). The two sides are disjoint by
        trajectory, cover the set and are both non-empty, so the set needs at least 2
        trajectories. The same ``seed`` on the same set gives the same split.
        """
        if isinstance(fraction, (bool, np.bool_)) or not isinstance(
            fraction, (int, float, np.floating)
        ):
            raise DatasetError(f"split fraction must be a number, got {type(fraction).__name__}")
        if not 0.0 < float(fraction) < 1.0:
            raise DatasetError(f"split fraction must lie strictly between 0 and 1, got {fraction}")
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
            raise DatasetError(f"split seed must be an integer, got {type(seed).__name__}")
        if seed < 0:
            raise DatasetError(f"split seed must be >= 0, got {seed}")
        count = len(self.trajectories)
        if count < 2:
            raise DatasetError(
                f"cannot split {count} trajectories into non-empty ground and filter sets "
                "(need at least 2)"
            )
        ground_count = min(max(int(round(float(fraction) * count)), 1), count - 1)
        order = np.random.default_rng(int(seed)).permutation(count)
        ground_indices = tuple(sorted(int(i) for i in order[:ground_count]))
        filter_indices = tuple(sorted(int(i) for i in order[ground_count:]))
        return DatasetSplit(
            ground=self._subset(ground_indices, f"split ground seed={seed} fraction={fraction}"),
            filter=self._subset(filter_indices, f"split filter seed={seed} fraction={fraction}"),
            ground_indices=ground_indices,
            filter_indices=filter_indices,
            seed=int(seed),
            fraction=float(fraction),
        )

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the set to ``path`` in the HDF5 layout above, atomically.

        The file is written to a temporary file in the same directory and moved over ``path``
        with :func:`os.replace`, so ``path`` is never left partially written. Signals are stored
        as float64, gzip-compressed (HDF5 1.10 file format).
        """
        import h5py

        with temporary_beside(path) as temporary, h5py.File(
            temporary, "w", libver=_LIBVER, track_order=True
        ) as handle:
            handle.attrs["format"] = FORMAT_NAME
            handle.attrs["format_version"] = FORMAT_VERSION
            handle.attrs["num_trajectories"] = len(self.trajectories)
            handle.attrs["meta"] = json.dumps(dict(self.meta))
            group = handle.create_group("trajectories", track_order=True)
            for index, trajectory in enumerate(self.trajectories):
                _write_trajectory(group.create_group(f"{index:06d}"), trajectory)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> TrajectorySet:
        """Read and validate a set written by :meth:`save` (or any writer of this layout).

        Raises :class:`FileNotFoundError` if ``path`` does not exist and :class:`DatasetError`
        (naming the file, the trajectory index and the field) for anything that breaks the
        format: not HDF5 or truncated, wrong format name or version, missing groups, datasets or
        attributes, non-float dtypes, wrong shapes, inconsistent lengths, non-finite values or a
        malformed success flag.
        """
        source = Path(path)
        if not source.exists():
            raise FileNotFoundError(f"trajectory file {str(source)!r} does not exist")
        import h5py

        try:
            with h5py.File(source, "r") as handle:
                return _read_set(handle, source)
        except DatasetError:
            raise
        except (OSError, KeyError, RuntimeError, TypeError, ValueError) as exc:
            raise DatasetError(f"{source}: not a readable trajectory file ({exc})") from exc


def _write_trajectory(group: h5py.Group, trajectory: Trajectory) -> None:
    group.attrs["success"] = np.bool_(trajectory.success)
    group.attrs["dt"] = np.float64(trajectory.dt)
    group.attrs["length"] = np.int64(trajectory.length)
    group.attrs["meta"] = json.dumps(dict(trajectory.meta))
    signals = group.create_group("signals", track_order=True)
    for name, array in trajectory.signals.items():
        signals.create_dataset(
            name, data=array, dtype=np.float64, compression="gzip", compression_opts=6, shuffle=True
        )


def _attr(node: h5py.Group | h5py.File, name: str, where: str) -> Any:
    if name not in node.attrs:
        raise DatasetError(f"{where}: missing attribute {name!r}")
    return node.attrs[name]


def _json_attr(node: h5py.Group | h5py.File, where: str) -> dict[str, Any]:
    raw = _attr(node, "meta", where)
    text = raw.decode("utf-8") if isinstance(raw, bytes) else raw
    if not isinstance(text, str):
        raise DatasetError(f"{where}: attribute 'meta' must be JSON text, got {type(raw).__name__}")
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{where}: attribute 'meta' is not valid JSON ({exc})") from exc
    if not isinstance(value, dict):
        raise DatasetError(f"{where}: attribute 'meta' must be a JSON object")
    return value


def _int_attr(node: h5py.Group | h5py.File, name: str, where: str) -> int:
    value = _attr(node, name, where)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise DatasetError(f"{where}: attribute {name!r} must be an integer, got {value!r}")
    return int(value)


def _read_set(handle: h5py.File, source: Path) -> TrajectorySet:
    import h5py

    where = str(source)
    name = _attr(handle, "format", where)
    name = name.decode("utf-8") if isinstance(name, bytes) else name
    if name != FORMAT_NAME:
        raise DatasetError(f"{where}: attribute 'format' is {name!r}, expected {FORMAT_NAME!r}")
    version = _int_attr(handle, "format_version", where)
    if version != FORMAT_VERSION:
        raise DatasetError(
            f"{where}: format_version {version} is not supported (this reader: {FORMAT_VERSION})"
        )
    count = _int_attr(handle, "num_trajectories", where)
    meta = _json_attr(handle, where)
    if "trajectories" not in handle or not isinstance(handle["trajectories"], h5py.Group):
        raise DatasetError(f"{where}: missing group 'trajectories'")
    group = handle["trajectories"]
    expected_keys = [f"{index:06d}" for index in range(count)]
    present = sorted(group.keys())
    if present != expected_keys:
        missing = sorted(set(expected_keys) - set(present))
        extra = sorted(set(present) - set(expected_keys))
        raise DatasetError(
            f"{where}: num_trajectories is {count} but group 'trajectories' has missing "
            f"entries {missing[:5]} and unexpected entries {extra[:5]}"
        )
    trajectories = []
    for index, key in enumerate(expected_keys):
        node = group[key]
        location = f"{where}: trajectory {index}"
        if not isinstance(node, h5py.Group):
            raise DatasetError(f"{location}: 'trajectories/{key}' must be a group")
        trajectories.append(_read_trajectory(node, location))
    try:
        return TrajectorySet(trajectories=trajectories, meta=meta)
    except DatasetError as exc:
        raise DatasetError(f"{where}: {exc}") from exc


def _read_trajectory(node: h5py.Group, location: str) -> Trajectory:
    import h5py

    success_raw = _attr(node, "success", location)
    if isinstance(success_raw, (bool, np.bool_)):
        success = bool(success_raw)
    elif isinstance(success_raw, (int, np.integer)) and int(success_raw) in (0, 1):
        success = bool(int(success_raw))
    else:
        raise DatasetError(f"{location}: attribute 'success' must be a bool, got {success_raw!r}")
    dt_raw = _attr(node, "dt", location)
    if isinstance(dt_raw, (bool, np.bool_)) or not isinstance(dt_raw, (float, np.floating)):
        raise DatasetError(f"{location}: attribute 'dt' must be a float, got {dt_raw!r}")
    length = _int_attr(node, "length", location)
    meta = _json_attr(node, location)
    if "signals" not in node or not isinstance(node["signals"], h5py.Group):
        raise DatasetError(f"{location}: missing group 'signals'")
    signals: dict[str, FloatArray] = {}
    for name, dataset in node["signals"].items():
        if not isinstance(dataset, h5py.Dataset):
            raise DatasetError(f"{location}: signal {name!r} must be a dataset")
        if dataset.dtype not in _STORAGE_DTYPES:
            raise DatasetError(
                f"{location}: signal {name!r} has dtype {dataset.dtype}, "
                "expected float32 or float64"
            )
        if dataset.ndim < 1 or dataset.shape[0] != length:
            raise DatasetError(
                f"{location}: signal {name!r} has shape {list(dataset.shape)}, "
                f"but the trajectory length is {length}"
            )
        signals[name] = np.asarray(dataset[()], dtype=np.float64)
    try:
        return Trajectory(signals=signals, success=success, dt=float(dt_raw), meta=meta)
    except DatasetError as exc:
        raise DatasetError(f"{location}: {exc}") from exc
