"""scripts/maniskill_upright_audit.py: ManiSkill's success beside success with the tilt bounded."""

from __future__ import annotations

import pathlib
from collections.abc import Callable
from types import ModuleType

import numpy as np
import pytest
from test_maniskill_experts import peg_episode

from video2stl.datasets import Trajectory, TrajectorySet


@pytest.fixture(scope="module")
def audit(load_script: Callable[[str], ModuleType]) -> ModuleType:
    return load_script("maniskill_upright_audit")


def _held(tilt_deg: float) -> Trajectory:
    """A peg held at ``tilt_deg`` from vertical, ManiSkill's success on both post-action states."""
    return peg_episode([tilt_deg] * 3, [0.0, 1.0, 1.0])


def test_audit_table_counts_both_successes(audit: ModuleType, tmp_path: pathlib.Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "rollouts.h5"
    TrajectorySet([_held(25.0), _held(2.0)], meta={"task": "LiftPegUpright-v1",
                                                   "policy_env_steps": 1_299_200}).save(path)
    assert audit.main([str(path), "--max-tilt-deg", "11.77"]) == 0
    row = capsys.readouterr().out.strip().splitlines()[-1]
    assert row == ("| rollouts.h5 | 1,299,200 | 2 | 100.0 % (2) | 100.0 % (2) | 50.0 % (1) | "
                   "50.0 % (1) | 2 of 4 | 13.5° / 25.0° |")


def test_audit_refuses_another_task(audit: ModuleType, tmp_path: pathlib.Path) -> None:
    path = tmp_path / "cube.h5"
    TrajectorySet([_held(2.0)], meta={"task": "PushCube-v1"}).save(path)
    with pytest.raises(SystemExit, match="task is 'PushCube-v1', not LiftPegUpright-v1"):
        audit.main([str(path), "--max-tilt-deg", "11.77"])


def _placed(tilts_deg: list[float], heights: list[float]) -> Trajectory:
    episode = peg_episode(tilts_deg, [0.0] * len(tilts_deg))
    pos = np.zeros((len(heights), 3))
    pos[:, 2] = heights
    return Trajectory(signals={**episode.signals, "object_pos": pos}, success=False, dt=0.05)


def test_placement_tells_a_fallen_peg_from_a_stood_one(
        audit: ModuleType, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    fallen = _placed([90, 60, 5, 70], [0.025, 0.026, -0.2, -0.4])  # upright only in the fall
    stood = _placed([90, 40, 10, 20], [0.025, 0.03, 0.06, 0.055])
    off, low, low_level, upright = audit.placement([fallen, stood])
    assert (off, upright) == (1, 1)
    assert (low, low_level) == (pytest.approx(7.5), pytest.approx(35.0))
    path = tmp_path / "rollouts.h5"
    TrajectorySet([fallen, stood], meta={"task": "LiftPegUpright-v1"}).save(path)
    assert audit.main([str(path), "--placement"]) == 0
    row = capsys.readouterr().out.strip().splitlines()[-1]
    assert row == "| rollouts.h5 | 50.0 % (1) | 7.5° / 35.0° | 50.0 % (1) |"


def test_placement_needs_the_object_position(audit: ModuleType) -> None:
    with pytest.raises(SystemExit, match="no signal object_pos"):
        audit.placement([peg_episode([90, 5], [0, 0])])


def test_placement_needs_a_post_action_state(audit: ModuleType) -> None:
    with pytest.raises(SystemExit, match="1 rows: --placement needs the reset state"):
        audit.placement([_placed([90], [0.025])])
