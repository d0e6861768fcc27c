"""The motion summary of scripts/maniskill_reward_by_phase.py (``--motion``)."""

from __future__ import annotations

import pathlib
from collections.abc import Callable
from types import ModuleType

import numpy as np
import pytest

from video2stl.datasets import Trajectory, TrajectorySet
from video2stl.grounding import GroundedBank, MarginModel

BANK = (pathlib.Path(__file__).resolve().parents[2] / "results" / "maniskill" / "pushcube"
        / "grounded_bank.json")


@pytest.fixture(scope="module")
def by_phase(load_script: Callable[[str], ModuleType]) -> ModuleType:
    return load_script("maniskill_reward_by_phase")


def _episode(object_pos: np.ndarray, effector_pos: np.ndarray, grasped: np.ndarray) -> Trajectory:
    steps = len(object_pos)
    return Trajectory(signals={"object_pos": object_pos, "effector_pos": effector_pos,
                               "grasped": grasped,
                               "goal_pos": np.tile([0.3, 0.0, 0.02], (steps, 1))},
                      success=False, dt=0.05)


def test_motion_summary_tells_a_left_object_from_a_handled_one(by_phase: ModuleType) -> None:
    still = np.tile([0.0, 0.0, 0.02], (4, 1))
    hover = np.tile([0.0, 0.0, 0.06], (4, 1))
    carried = np.array([[0.0, 0.0, 0.02], [0.0, 0.0, 0.05], [0.1, 0.0, 0.05], [0.2, 0.0, 0.02]])
    left = _episode(still, hover, np.zeros(4))
    handled = _episode(carried, carried + [0.0, 0.0, 0.005], np.array([0.0, 1.0, 1.0, 0.0]))
    alone = by_phase.motion_summary(TrajectorySet([left]))
    assert alone["closest effector-object (mm)"] == pytest.approx(40.0)
    assert alone["steps grasped (%)"] == 0.0
    assert alone["largest rise (mm)"] == 0.0
    assert alone["planar displacement (mm)"] == 0.0
    assert alone["closest to goal (mm)"] == pytest.approx(300.0)
    assert alone["episodes with a grasp (%)"] == 0.0
    both = by_phase.motion_summary(TrajectorySet([left, handled, handled]))
    assert both["closest effector-object (mm)"] == pytest.approx(5.0)
    assert both["steps grasped (%)"] == pytest.approx(50.0)
    assert both["largest rise (mm)"] == pytest.approx(30.0)
    assert both["planar displacement (mm)"] == pytest.approx(200.0)
    assert both["closest to goal (mm)"] == pytest.approx(100.0)
    assert both["episodes with a grasp (%)"] == pytest.approx(200.0 / 3.0)


def test_motion_summary_names_the_missing_signal(by_phase: ModuleType) -> None:
    episode = Trajectory(signals={"object_pos": np.zeros((3, 3)), "effector_pos": np.zeros((3, 3)),
                                  "grasped": np.zeros(3)}, success=False, dt=0.05)
    with pytest.raises(SystemExit, match="trajectory 0 has no signal goal_pos"):
        by_phase.motion_summary(TrajectorySet([episode]))


def test_motion_summary_refuses_an_empty_dataset(by_phase: ModuleType) -> None:
    with pytest.raises(SystemExit, match="no trajectories"):
        by_phase.motion_summary(TrajectorySet([]))


def test_an_empty_rollout_file_is_named(by_phase: ModuleType, tmp_path: pathlib.Path) -> None:
    dataset = tmp_path / "empty_rollouts.h5"
    TrajectorySet([]).save(dataset)
    with pytest.raises(SystemExit, match="empty_rollouts.h5 holds no trajectories"):
        by_phase.main([str(BANK), str(dataset), "--motion"])


def test_a_phase_without_steps_prints_dashes(by_phase: ModuleType, tmp_path: pathlib.Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    lift = BANK.parents[1] / "liftpegupright"
    rollouts = TrajectorySet.load(lift / "gpu_128x50_1299k" / "rollouts"
                                  / "liftpegupright_1.30M_eval.h5")
    failed = [t for t in rollouts.trajectories if not t.success][:2]
    dataset = tmp_path / "failed.h5"
    TrajectorySet(failed).save(dataset)
    assert by_phase.main([str(lift / "grounded_bank.json"), str(dataset)]) == 0
    rows = {line.split(" | ")[0]: line for line in capsys.readouterr().out.splitlines()}
    assert rows["| success"] == "| success | 0 | – | – | – |"
    assert "nan" not in rows["| failed"]
    failed_steps = sum(t.length - 5 for t in failed)
    assert rows["| failed"].startswith(f"| failed | {failed_steps} | -")


LIFT = BANK.parents[1] / "liftpegupright"


def test_cap_lowers_the_displaced_pay_at_the_experts_level(
        by_phase: ModuleType, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    bank = GroundedBank.load(LIFT / "grounded_bank_on_support.json")
    model = MarginModel.from_artifact(bank)
    experts = TrajectorySet.load(LIFT / "experts.h5")
    column, cap = by_phase.experts_cap(bank, model, experts, "Displaced(object)")
    assert model.predicates[column] == "Displaced(object)"
    peaks = np.array([model.margins(experts.trajectories[i])[:, column].max()
                      for i in bank.dataset.split["ground_indices"]])
    assert len(peaks) == 42 and cap == pytest.approx(np.quantile(peaks, by_phase.CAP_QUANTILE))
    rollouts = TrajectorySet.load(LIFT / "on_support_128x50_2202k" / "rollouts"
                                  / "liftpegupright_on_support_2.20M_eval.h5")
    dataset = tmp_path / "rollouts.h5"
    TrajectorySet(rollouts.trajectories[:6]).save(dataset)
    assert by_phase.main([str(LIFT / "grounded_bank_on_support.json"), str(dataset),
                          "--cap", "Displaced(object)",
                          "--experts", str(LIFT / "experts.h5")]) == 0
    out = capsys.readouterr().out
    plain, capped = out.split(f"with Displaced(object) capped at {cap:.6g}")
    failed = [float(line.split(" | ")[2]) for part in (plain, capped)
              for line in part.splitlines() if line.startswith("| failed")]
    assert len(failed) == 2 and failed[1] < failed[0]


def test_cap_names_an_unknown_atom_and_foreign_experts(by_phase: ModuleType) -> None:
    bank = GroundedBank.load(LIFT / "grounded_bank_on_support.json")
    model = MarginModel.from_artifact(bank)
    experts = TrajectorySet.load(LIFT / "experts.h5")
    with pytest.raises(SystemExit, match=r"--cap 'Lifted\(object\)' is not an atom of the bank; "
                                         r"it has Near\(effector,object\)"):
        by_phase.experts_cap(bank, model, experts, "Lifted(object)")
    foreign = TrajectorySet(experts.trajectories[:10])
    with pytest.raises(SystemExit, match="--cap needs the bank's own experts: the trajectories are "
                                         "not those the bank was grounded on"):
        by_phase.experts_cap(bank, model, foreign, "Displaced(object)")


def test_cap_options_are_checked_before_any_work(by_phase: ModuleType, tmp_path: pathlib.Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    bank, rollouts = (str(LIFT / "grounded_bank_on_support.json"),
                      str(LIFT / "gpu_128x50_1299k" / "rollouts" / "liftpegupright_1.30M_eval.h5"))
    with pytest.raises(SystemExit) as exited:
        by_phase.main([bank, rollouts, "--experts", str(LIFT / "experts.h5")])
    assert exited.value.code == 2
    assert "--experts is read only with --cap" in capsys.readouterr().err
    missing = tmp_path / "nowhere.h5"
    with pytest.raises(SystemExit, match="--cap needs the bank's experts: .*nowhere.h5.* does not "
                                         r"exist \(give them with --experts\)"):
        by_phase.main([bank, rollouts, "--cap", "Displaced(object)", "--experts", str(missing)])
