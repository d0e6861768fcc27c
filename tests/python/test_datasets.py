"""Tests of the trajectory-set format, its validation and the D_ground / D_filter split."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

from video2stl import datasets
from video2stl.datasets import (
    FORMAT_NAME,
    FORMAT_VERSION,
    DatasetError,
    Trajectory,
    TrajectorySet,
)

EMBEDDED = Path(datasets.__file__).parent / "data" / "trajectories" / "pushcube_v1.h5"


def make_trajectory(rng: np.random.Generator, length: int, success: bool, index: int) -> Trajectory:
    quat = rng.normal(size=(length, 4))
    return Trajectory(
        signals={
            "object_pos": rng.normal(size=(length, 3)),
            "object_quat": quat / np.linalg.norm(quat, axis=1, keepdims=True),
            "effector_pos": rng.normal(size=(length, 3)),
            "grasped": (rng.random(length) < 0.5).astype(np.float64),
            "support_z": np.full(length, 0.02),
            "custom_feature": rng.normal(size=(length, 2, 2)),
        },
        success=success,
        dt=0.05,
        meta={"episode": index, "seed": [index, 7]},
    )


def make_set(count: int = 6, seed: int = 0) -> TrajectorySet:
    rng = np.random.default_rng(seed)
    return TrajectorySet(
        trajectories=[make_trajectory(rng, 5 + i, i % 3 != 2, i) for i in range(count)],
        meta={"task": "Synthetic-v0", "robot": "none", "note": "ünïcode"},
    )


@pytest.fixture
def saved(tmp_path: Path) -> tuple[TrajectorySet, Path]:
    dataset = make_set()
    path = tmp_path / "set.h5"
    dataset.save(path)
    return dataset, path


def test_round_trip_preserves_everything(saved: tuple[TrajectorySet, Path]) -> None:
    dataset, path = saved
    loaded = TrajectorySet.load(path)
    assert len(loaded) == len(dataset) == 6
    assert dict(loaded.meta) == dict(dataset.meta)
    assert loaded.signal_names() == [
        "object_pos",
        "object_quat",
        "effector_pos",
        "grasped",
        "support_z",
        "custom_feature",
    ]
    for before, after in zip(dataset.trajectories, loaded.trajectories, strict=True):
        assert after.success == before.success
        assert after.dt == before.dt
        assert after.length == before.length
        assert dict(after.meta) == dict(before.meta)
        for name, array in before.signals.items():
            assert after.signals[name].dtype == np.float64
            np.testing.assert_array_equal(after.signals[name], array)


def test_loaded_signals_are_read_only(saved: tuple[TrajectorySet, Path]) -> None:
    loaded = TrajectorySet.load(saved[1])
    with pytest.raises(ValueError):
        loaded.trajectories[0].signals["object_pos"][0, 0] = 1.0


def test_float32_on_disk_loads_as_float64(saved: tuple[TrajectorySet, Path]) -> None:
    dataset, path = saved
    with h5py.File(path, "r+") as handle:
        signals = handle["trajectories/000000/signals"]
        values = signals["object_pos"][()]
        del signals["object_pos"]
        signals.create_dataset("object_pos", data=values.astype(np.float32))
    loaded = TrajectorySet.load(path)
    array = loaded.trajectories[0].signals["object_pos"]
    assert array.dtype == np.float64
    np.testing.assert_allclose(array, dataset.trajectories[0].signals["object_pos"], rtol=1e-6)


def test_saved_file_is_world_readable_per_umask(saved: tuple[TrajectorySet, Path]) -> None:
    umask = os.umask(0)
    os.umask(umask)
    assert saved[1].stat().st_mode & 0o777 == 0o666 & ~umask


def test_save_leaves_no_temporary_file(saved: tuple[TrajectorySet, Path]) -> None:
    assert sorted(p.name for p in saved[1].parent.iterdir()) == ["set.h5"]


def test_failed_save_keeps_old_file_and_leaves_no_partial_file(
    saved: tuple[TrajectorySet, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    _, path = saved
    original = path.read_bytes()
    real_write = datasets._write_trajectory
    calls: list[int] = []

    def failing_write(group: h5py.Group, trajectory: Trajectory) -> None:
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("disk full (simulated)")
        real_write(group, trajectory)

    monkeypatch.setattr(datasets, "_write_trajectory", failing_write)
    with pytest.raises(RuntimeError, match="simulated"):
        make_set(seed=1).save(path)
    assert path.read_bytes() == original
    calls.clear()
    with pytest.raises(RuntimeError, match="simulated"):
        make_set(seed=1).save(path.parent / "new.h5")
    assert sorted(p.name for p in path.parent.iterdir()) == ["set.h5"]


def corrupt(path: Path, action: Callable[[h5py.File], Any]) -> None:
    with h5py.File(path, "r+") as handle:
        action(handle)


def replace_signal(handle: h5py.File, index: int, name: str, values: np.ndarray) -> None:
    signals = handle[f"trajectories/{index:06d}/signals"]
    del signals[name]
    signals.create_dataset(name, data=values)


def with_nan(handle: h5py.File) -> None:
    values = handle["trajectories/000002/signals/effector_pos"][()]
    values[3, 1] = np.nan
    replace_signal(handle, 2, "effector_pos", values)


CORRUPTIONS: list[tuple[str, Callable[[h5py.File], Any], list[str]]] = [
    (
        "missing signal",
        lambda h: h["trajectories/000001/signals"].__delitem__("object_pos"),
        ["trajectory 1", "missing ['object_pos']"],
    ),
    (
        "missing signals group",
        lambda h: h["trajectories/000004"].__delitem__("signals"),
        ["trajectory 4", "'signals'"],
    ),
    (
        "missing success flag",
        lambda h: h["trajectories/000003"].attrs.__delitem__("success"),
        ["trajectory 3", "'success'"],
    ),
    (
        "bad success flag",
        lambda h: h["trajectories/000003"].attrs.__setitem__("success", 3),
        ["trajectory 3", "'success'", "bool"],
    ),
    (
        "missing dt",
        lambda h: h["trajectories/000000"].attrs.__delitem__("dt"),
        ["trajectory 0", "'dt'"],
    ),
    (
        "non-positive dt",
        lambda h: h["trajectories/000005"].attrs.__setitem__("dt", -0.1),
        ["trajectory 5", "dt", "> 0"],
    ),
    (
        "wrong shape",
        lambda h: replace_signal(h, 2, "object_pos", np.zeros((7, 2))),
        ["trajectory 2", "'object_pos'", "[T, 3]", "[7, 2]"],
    ),
    (
        "length mismatch",
        lambda h: replace_signal(h, 1, "support_z", np.zeros(5)),
        ["trajectory 1", "'support_z'", "length is 6"],
    ),
    (
        "non-float dtype",
        lambda h: replace_signal(h, 0, "grasped", np.zeros(5, dtype=np.int32)),
        ["trajectory 0", "'grasped'", "int32"],
    ),
    ("nan value", with_nan, ["trajectory 2", "'effector_pos'", "non-finite", "(3, 1)"]),
    (
        "non-binary grasp flag",
        lambda h: replace_signal(h, 4, "grasped", np.full(9, 0.5)),
        ["trajectory 4", "'grasped'", "0 or 1"],
    ),
    (
        "wrong version",
        lambda h: h.attrs.__setitem__("format_version", FORMAT_VERSION + 1),
        ["format_version", str(FORMAT_VERSION + 1)],
    ),
    (
        "wrong format name",
        lambda h: h.attrs.__setitem__("format", "something-else"),
        ["'format'", "something-else"],
    ),
    (
        "missing trajectory",
        lambda h: h["trajectories"].__delitem__("000002"),
        ["num_trajectories", "000002"],
    ),
    (
        "set meta not JSON",
        lambda h: h.attrs.__setitem__("meta", "{not json"),
        ["'meta'", "JSON"],
    ),
    (
        "trajectory meta not an object",
        lambda h: h["trajectories/000001"].attrs.__setitem__("meta", "[1, 2]"),
        ["trajectory 1", "'meta'", "object"],
    ),
]


@pytest.mark.parametrize(
    ("action", "fragments"),
    [(action, fragments) for _, action, fragments in CORRUPTIONS],
    ids=[name for name, _, _ in CORRUPTIONS],
)
def test_corruption_gives_clear_error(
    saved: tuple[TrajectorySet, Path],
    action: Callable[[h5py.File], Any],
    fragments: list[str],
) -> None:
    _, path = saved
    corrupt(path, action)
    with pytest.raises(DatasetError) as caught:
        TrajectorySet.load(path)
    message = str(caught.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message, f"{fragment!r} missing from {message!r}"


def test_truncated_file_gives_clear_error(saved: tuple[TrajectorySet, Path]) -> None:
    _, path = saved
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError, match="not a readable trajectory file") as caught:
        TrajectorySet.load(path)
    assert str(path) in str(caught.value)


def test_garbage_file_gives_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "garbage.h5"
    path.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(DatasetError, match="not a readable trajectory file"):
        TrajectorySet.load(path)


def test_foreign_hdf5_file_gives_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "foreign.h5"
    with h5py.File(path, "w") as handle:
        handle.create_dataset("x", data=np.arange(3.0))
    with pytest.raises(DatasetError, match="missing attribute 'format'"):
        TrajectorySet.load(path)


def test_missing_file_raises_file_not_found(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="nope.h5"):
        TrajectorySet.load(tmp_path / "nope.h5")


def test_written_layout_matches_documented_format(saved: tuple[TrajectorySet, Path]) -> None:
    with h5py.File(saved[1], "r") as handle:
        assert handle.attrs["format"] == FORMAT_NAME
        assert handle.attrs["format_version"] == FORMAT_VERSION
        assert handle.attrs["num_trajectories"] == 6
        assert json.loads(handle.attrs["meta"])["task"] == "Synthetic-v0"
        node = handle["trajectories/000004"]
        assert node.attrs["length"] == 9
        assert bool(node.attrs["success"]) is True
        assert node["signals/custom_feature"].shape == (9, 2, 2)


def good_signals(length: int = 4) -> dict[str, np.ndarray]:
    return {"object_pos": np.zeros((length, 3)), "support_z": np.zeros(length)}


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"signals": {}}, "non-empty mapping"),
        ({"signals": {"object_pos": np.zeros((4, 3)), "support_z": np.zeros(3)}}, "'support_z'"),
        ({"signals": {"object_pos": np.zeros((0, 3))}}, "no samples"),
        ({"signals": {"speed": np.float64(3.0)}}, "time axis"),
        ({"signals": {"a/b": np.zeros(4)}}, "'a/b'"),
        ({"signals": {"object_quat": np.ones((4, 4))}}, "unit quaternions"),
        ({"signals": {"foot_height": np.zeros((4, 3))}}, "[T, 4]"),
        ({"signals": {"trunk_height": np.zeros((4, 1))}}, "must have shape [T]"),
        ({"signals": {"x": np.array([1.0, np.inf])}}, "non-finite"),
        ({"signals": {"x": np.array(["a", "b"])}}, "not a numeric array"),
        ({"signals": {"x": ["1.0", "2.0"]}}, "not a numeric array"),
        ({"signals": {"x": np.array([1j, 2j])}}, "not a numeric array"),
        ({"success": 1}, "success must be a bool"),
        ({"dt": 0.0}, "dt must be finite and > 0"),
        ({"dt": float("nan")}, "dt must be finite"),
        ({"dt": "0.05"}, "dt must be a number"),
        ({"meta": {"when": object()}}, "not JSON-serialisable"),
    ],
)
def test_trajectory_construction_rejects_bad_input(kwargs: dict[str, Any], fragment: str) -> None:
    arguments: dict[str, Any] = {"signals": good_signals(), "success": True, "dt": 0.05}
    arguments.update(kwargs)
    with pytest.raises(DatasetError) as caught:
        Trajectory(**arguments)
    assert fragment in str(caught.value)


def test_trajectory_copies_its_input() -> None:
    source = good_signals()
    # numpy scalars are accepted and converted to the builtin types.
    trajectory = Trajectory(
        signals=source,
        success=np.bool_(True),  # type: ignore[arg-type]
        dt=np.float32(0.1),  # type: ignore[arg-type]
    )
    source["object_pos"][0, 0] = 5.0
    assert trajectory.signals["object_pos"][0, 0] == 0.0
    assert trajectory.success is True
    assert isinstance(trajectory.dt, float)
    assert trajectory.length == 4


def test_set_rejects_inconsistent_signals() -> None:
    first = Trajectory(
        signals={"object_pos": np.zeros((4, 3)), "contact": np.zeros(4)}, success=True, dt=0.05
    )
    fewer = Trajectory(signals={"object_pos": np.zeros((3, 3))}, success=True, dt=0.05)
    reshaped = Trajectory(
        signals={"object_pos": np.zeros((3, 3)), "contact": np.zeros((3, 2))},
        success=True,
        dt=0.05,
    )
    with pytest.raises(DatasetError, match=r"trajectory 1 signals differ.*missing \['contact'\]"):
        TrajectorySet([first, fewer])
    with pytest.raises(DatasetError, match=r"trajectory 2 signal 'contact'.*\[2\]"):
        TrajectorySet([first, first, reshaped])
    with pytest.raises(DatasetError, match="trajectory 1 must be a Trajectory"):
        TrajectorySet([first, "not a trajectory"])  # type: ignore[list-item]


def test_successful_and_failed_partition_by_flag() -> None:
    dataset = make_set(count=9)
    good, bad = dataset.successful(), dataset.failed()
    assert [t.meta["episode"] for t in good.trajectories] == [0, 1, 3, 4, 6, 7]
    assert [t.meta["episode"] for t in bad.trajectories] == [2, 5, 8]
    assert all(t.success for t in good.trajectories)
    assert not any(t.success for t in bad.trajectories)
    assert good.meta["selection"] == [{"operation": "successful", "indices": [0, 1, 3, 4, 6, 7]}]
    assert good.meta["task"] == "Synthetic-v0"
    assert len(bad.failed()) == 3 and len(bad.successful()) == 0
    assert len(bad.failed().meta["selection"]) == 2


def test_split_is_disjoint_covering_and_sized() -> None:
    dataset = make_set(count=20)
    split = dataset.split()
    ground, held = set(split.ground_indices), set(split.filter_indices)
    assert ground.isdisjoint(held)
    assert ground | held == set(range(20))
    assert len(ground) == 14 and len(held) == 6
    assert list(split.ground_indices) == sorted(split.ground_indices)
    for position, index in enumerate(split.ground_indices):
        assert split.ground.trajectories[position] is dataset.trajectories[index]
    for position, index in enumerate(split.filter_indices):
        assert split.filter.trajectories[position] is dataset.trajectories[index]


def test_split_is_reproducible_and_seed_dependent() -> None:
    dataset = make_set(count=20)
    first = dataset.split(fraction=0.7, seed=3)
    again = make_set(count=20).split(fraction=0.7, seed=3)
    assert first.ground_indices == again.ground_indices
    assert first.filter_indices == again.filter_indices
    others = {dataset.split(fraction=0.7, seed=s).ground_indices for s in range(6)}
    assert len(others) > 1


def test_split_record_is_json_and_complete() -> None:
    split = make_set(count=10).split(fraction=0.6, seed=11)
    record = json.loads(json.dumps(split.to_record()))
    assert record == {
        "seed": 11,
        "fraction": 0.6,
        "num_trajectories": 10,
        "ground_indices": list(split.ground_indices),
        "filter_indices": list(split.filter_indices),
    }
    assert len(record["ground_indices"]) == 6
    assert split.ground.meta["selection"][-1]["indices"] == list(split.ground_indices)


def test_split_keeps_both_sides_non_empty() -> None:
    pair = make_set(count=2)
    for fraction in (0.01, 0.5, 0.99):
        split = pair.split(fraction=fraction, seed=0)
        assert len(split.ground) == 1 and len(split.filter) == 1


@pytest.mark.parametrize(
    ("count", "kwargs", "fragment"),
    [
        (1, {}, "need at least 2"),
        (0, {}, "need at least 2"),
        (5, {"fraction": 1.0}, "strictly between 0 and 1"),
        (5, {"fraction": 0.0}, "strictly between 0 and 1"),
        (5, {"fraction": "0.7"}, "fraction must be a number"),
        (5, {"seed": -1}, "seed must be >= 0"),
        (5, {"seed": 1.5}, "seed must be an integer"),
    ],
)
def test_split_rejects_bad_arguments(count: int, kwargs: dict[str, Any], fragment: str) -> None:
    dataset = make_set(count=count)
    with pytest.raises(DatasetError) as caught:
        dataset.split(**kwargs)
    assert fragment in str(caught.value)


# The embedded default dataset: real PushCube-v1 rollouts from ManiSkill 3 (see docs/DATASETS.md).

PUSHCUBE_GOAL_OFFSET_X = 0.2
"""PushCube-v1 places the goal at the cube's initial xy + [0.1 + goal_radius, 0] (radius 0.1)."""


@pytest.fixture(scope="module")
def embedded() -> TrajectorySet:
    return TrajectorySet.load(EMBEDDED)


def test_embedded_dataset_is_small_and_described(embedded: TrajectorySet) -> None:
    assert EMBEDDED.stat().st_size < 2 * 1024 * 1024
    assert len(embedded) == 50
    assert len(embedded.successful()) == 40 and len(embedded.failed()) == 10
    meta = embedded.meta
    assert meta["task"] == "PushCube-v1" and meta["robot"] == "panda"
    assert meta["versions"]["mani-skill"] == "3.0.1"
    assert meta["env_kwargs"]["sim_backend"] == "physx_cpu"
    assert meta["command"].startswith("python scripts/generate_pushcube_dataset.py")
    assert {"object_pos", "object_quat", "effector_pos", "goal_pos", "grasped", "support_z"} <= set(
        embedded.signal_names()
    )
    failure_modes = {t.meta["mode"] for t in embedded.failed().trajectories}
    assert failure_modes == {"misdirected", "short", "miss", "truncated"}


def test_embedded_dataset_has_pushcube_geometry(embedded: TrajectorySet) -> None:
    half = embedded.meta["cube_half_size"]
    for index, trajectory in enumerate(embedded.trajectories):
        s = trajectory.signals
        assert trajectory.dt == pytest.approx(1.0 / embedded.meta["control_freq_hz"]), index
        assert 2 <= trajectory.length <= embedded.meta["max_steps"] + 1, index
        start = s["object_pos"][0]
        assert start[2] == pytest.approx(half, abs=1e-4), f"trajectory {index} not on the table"
        assert np.all(np.abs(start[:2]) <= 0.1 + 1e-6), index
        np.testing.assert_allclose(s["object_quat"][0], [1.0, 0.0, 0.0, 0.0], atol=1e-4)
        goal = s["goal_pos"]
        np.testing.assert_allclose(goal, np.broadcast_to(goal[0], goal.shape), atol=1e-7)
        np.testing.assert_allclose(goal[0, :2], start[:2] + [PUSHCUBE_GOAL_OFFSET_X, 0.0], atol=1e-5)
        np.testing.assert_allclose(s["support_z"], half)
        assert s["effector_pos"][0, 2] > 0.1, f"trajectory {index}: TCP should start raised"
        assert np.all(s["object_pos"][:, 2] > half - 2e-3), f"trajectory {index}: cube sank"


def test_embedded_success_flags_match_pushcube_rule(embedded: TrajectorySet) -> None:
    radius = embedded.meta["goal_radius"]
    half = embedded.meta["cube_half_size"]
    for index, trajectory in enumerate(embedded.trajectories):
        s = trajectory.signals
        distance = np.linalg.norm(s["object_pos"][:, :2] - s["goal_pos"][:, :2], axis=1)
        placed = (distance < radius) & (s["object_pos"][:, 2] < half + 5e-3)
        borderline = np.abs(distance - radius) < 1e-5
        np.testing.assert_array_equal(
            placed[~borderline],
            s["task_success"][~borderline] == 1.0,
            err_msg=f"trajectory {index}",
        )
        assert trajectory.success == bool(s["task_success"][-1]), index
        if trajectory.success:
            assert distance[-1] < radius, index
        else:
            assert not placed[-1], index


def test_embedded_successes_are_real_pushes(embedded: TrajectorySet) -> None:
    for trajectory in embedded.successful().trajectories:
        s = trajectory.signals
        moved = np.linalg.norm(s["object_pos"][-1, :2] - s["object_pos"][0, :2])
        reach = np.min(np.linalg.norm(s["effector_pos"] - s["object_pos"], axis=1))
        assert moved > 0.1, "the goal is 0.2 m away with radius 0.1: the cube must travel"
        assert reach < 0.05, "the effector must touch the cube to push it"
        step = np.linalg.norm(np.diff(s["object_pos"][:, :2], axis=0), axis=1)
        assert step[-3:].max() < 1e-3, "successful episodes end with the cube settled"
    for trajectory in embedded.failed().trajectories:
        if trajectory.meta["mode"] == "miss":
            s = trajectory.signals
            moved = np.linalg.norm(s["object_pos"][-1, :2] - s["object_pos"][0, :2])
            assert moved < 0.01


def test_reward_path_imports_without_h5py() -> None:
    """h5py is imported only to read or write files: the reward path runs where it is absent
    (the GPU machine is given no h5py wheel)."""
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['h5py'] = None\n"
        "import video2stl.reward, video2stl.grounding.pipeline\n"
        "from video2stl.datasets import TrajectorySet\n"
        "try:\n"
        "    TrajectorySet.load(sys.argv[1])\n"
        "except ImportError:\n"
        "    print('load needs h5py')\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(EMBEDDED)], capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "load needs h5py"
