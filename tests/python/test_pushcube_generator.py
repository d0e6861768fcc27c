"""The PushCube generator script against the real ManiSkill simulator (marker ``maniskill``)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

import video2stl
from video2stl.datasets import TrajectorySet

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "scripts" / "generate_pushcube_dataset.py"
PACKAGE_ROOT = Path(video2stl.__file__).parent.parent

needs_maniskill = pytest.mark.skipif(
    importlib.util.find_spec("mani_skill") is None,
    reason="mani_skill is not installed (pip install mani-skill==3.0.1; needs a Vulkan device, "
    "see .ci/install-system.sh)",
)


def run_generator(*arguments: str) -> subprocess.CompletedProcess[str]:
    environment = dict(os.environ)
    # The script must import the same video2stl package as this test process.
    environment["PYTHONPATH"] = os.pathsep.join(
        [str(PACKAGE_ROOT), *filter(None, [environment.get("PYTHONPATH")])]
    )
    return subprocess.run(
        [sys.executable, str(SCRIPT), *arguments],
        cwd=REPO,
        env=environment,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )


@pytest.mark.maniskill
@needs_maniskill
def test_generator_writes_requested_successes_and_failures(tmp_path: Path) -> None:
    out = tmp_path / "push.h5"
    result = run_generator(
        "--episodes-success", "1", "--episodes-failed", "1", "--seed", "3",
        "--max-steps", "70", "--out", str(out),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    dataset = TrajectorySet.load(out)
    assert [t.success for t in dataset.trajectories] == [True, False]
    assert [t.meta["mode"] for t in dataset.trajectories] == ["success", "misdirected"]
    for trajectory in dataset.trajectories:
        assert trajectory.length <= 71
        assert trajectory.dt == pytest.approx(0.05)
        assert trajectory.success == bool(trajectory.signals["task_success"][-1])
    assert dataset.meta["task"] == "PushCube-v1"
    assert dataset.meta["seed"] == 3
    assert dataset.meta["versions"]["mani-skill"] == "3.0.1"
    assert "--episodes-success 1 --episodes-failed 1 --seed 3" in dataset.meta["command"]
    kept = [a for a in dataset.meta["attempts"] if a["kept"]]
    assert [(a["env_seed"], a["controller_seed"]) for a in kept] == [
        (t.meta["env_seed"], t.meta["controller_seed"]) for t in dataset.trajectories
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["push.h5"]


@pytest.mark.parametrize(
    ("arguments", "fragment"),
    [
        (["--episodes-success", "0", "--episodes-failed", "0"], "at least one episode"),
        (["--episodes-success", "-1", "--episodes-failed", "2"], "--episodes-success must be >= 0"),
        (["--episodes-success", "1", "--episodes-failed", "0", "--max-steps", "0"], "--max-steps"),
    ],
)
def test_generator_rejects_bad_arguments(tmp_path: Path, arguments: list[str], fragment: str) -> None:
    result = run_generator(*arguments, "--out", str(tmp_path / "x.h5"))
    assert result.returncode == 2
    assert fragment in result.stderr
    assert not (tmp_path / "x.h5").exists()
