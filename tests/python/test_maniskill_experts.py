"""Expert collection (issue 7), the ROC AUC ranking check and the grounding choices it measures.

The simulator tests (marked ``maniskill``) run the numpy-only scripted PushCube pusher for a few
episodes, and — where mplib can run (numpy < 2) — one motion-planned StackCube episode pair.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from test_grounding_synthetic import pushcube_like

from video2stl.cli import main
from video2stl.datasets import Trajectory, TrajectorySet
from video2stl.filtering import filter_bank
from video2stl.grounding import GroundingConfig, GroundingError, ground_bank
from video2stl.grounding.artifact import GroundedBank
from video2stl.grounding.manipulation import RestingMaximum, SettledSamples, Upright
from video2stl.grounding.margins import MarginModel
from video2stl.grounding.predicates import Atom
from video2stl.maniskill.peg import audit_upright, peg_tilt, tipping_angle
from video2stl.maniskill.planned_experts import PANDA_JOINT_VEL_LIMITS
from video2stl.maniskill.tasks import TASKS, task_spec
from video2stl.ranking import padded, ranking_check, roc_auc
from video2stl.reward import build_reward

PUSH_BANK = {
    "reach": "F_[0,H_task](Near(effector,object) AND F_[0,h_engage](Engaged(effector,object)))",
    "goal": "F_[0,H_task](Toward_goal(object) AND F_[0,h_goal](At_goal(object) AND "
            "F_[0,h_settle](Static(object))))",
    "support": "G_[0,H_task](On_support(object,support))",
}


def test_roc_auc_counts_pairs_and_ties() -> None:
    assert roc_auc([3.0, 4.0], [1.0, 2.0]) == 1.0
    assert roc_auc([1.0, 2.0], [3.0, 4.0]) == 0.0
    assert roc_auc([1.0], [1.0]) == 0.5
    # 0.9 and 0.8 beat both failures, 0.4 beats 0.3 only: 5 of 6 pairs.
    assert roc_auc([0.9, 0.8, 0.4], [0.5, 0.3]) == pytest.approx(5 / 6)
    # A tie counts half: (1 + 0.5 + 1 + 1) / 4.
    assert roc_auc([2.0, 3.0], [1.0, 2.0]) == pytest.approx(0.875)
    with pytest.raises(GroundingError, match="positive and negative"):
        roc_auc([], [1.0])
    with pytest.raises(GroundingError, match="finite"):
        roc_auc([math.nan], [1.0])


def test_padding_repeats_the_last_state() -> None:
    trajectory = Trajectory(signals={"x": np.arange(3.0)[:, None] * np.ones((3, 2))},
                            success=True, dt=0.05)
    longer = padded(trajectory, 5)
    np.testing.assert_array_equal(longer.signals["x"][:, 0], [0, 1, 2, 2, 2])
    assert padded(trajectory, 3).length == 3
    with pytest.raises(GroundingError, match="cannot pad"):
        padded(trajectory, 2)


@pytest.fixture(scope="module")
def push_data() -> TrajectorySet:
    return pushcube_like(successes=30, failures=8, seed=5)


def test_ranking_check_scores_add_up_and_misranked_failures_are_real(
        push_data: TrajectorySet) -> None:
    grounded = build_reward(filter_bank(ground_bank(PUSH_BANK, push_data, bank_name="t",
                                                    dataset_path="s"), push_data, alpha=0.0),
                            push_data)
    for common in (False, True):
        check = ranking_check(grounded, push_data, common_horizon=common)
        held = check.held_out
        assert len(held) == len(grounded.dataset.split["filter_indices"])
        assert len(check.failures) == 8
        for score in check.scores:
            assert sum(score.terms.values()) == pytest.approx(score.ret, abs=1e-9)
        by_index = {s.index: s for s in check.scores}
        expected = roc_auc([s.ret for s in held], [s.ret for s in check.failures])
        assert check.auc == pytest.approx(expected)
        for m in check.misranked:
            assert not by_index[m.failure].success
            assert m.beaten and all(by_index[b].held_out and by_index[b].ret < by_index[m.failure].ret
                                    for b in m.beaten)
        outranking = sum(1 for f in check.failures if any(s.ret < f.ret for s in held))
        assert len(check.misranked) == outranking
    assert check.horizon == max(t.length for t in push_data.trajectories)


def _trajectory(motion: np.ndarray, grasped: np.ndarray, z: np.ndarray) -> Trajectory:
    x = np.concatenate([[0.0], np.cumsum(motion)])
    n = x.size
    return Trajectory(signals={
        "object_pos": np.stack([x, np.zeros(n), z[:n]], axis=1),
        "effector_pos": np.zeros((n, 3)), "goal_pos": np.ones((n, 3)),
        "grasped": grasped[:n], "support_z": np.zeros(n)}, success=True, dt=0.05)


def test_static_threshold_comes_from_the_settled_steps() -> None:
    # Pushed at 10 mm/step, braking through 4 and 2 mm, then at rest (0.1 mm jitter).
    motion = np.array([0.01] * 6 + [0.004, 0.002] + [0.0001] * 5)
    trajectory = _trajectory(motion, np.zeros(14), np.zeros(14))
    values = np.concatenate([[0.0], motion])
    chosen = SettledSamples().select(trajectory, Atom("Static", ("object",)), values,
                                     GroundingConfig())
    np.testing.assert_array_equal(chosen, motion[6:])
    flat = SettledSamples().select(trajectory, Atom("Static", ("object",)), np.zeros(14),
                                   GroundingConfig())
    assert flat.size == 13
    # Carried fast (30 mm/step), lowered slowly while still grasped (8 mm/step, below the
    # split), released at step 10: only the motion after the release is settling.
    carried = np.array([0.03] * 5 + [0.008] * 4 + [0.002] + [0.0001] * 3)
    grasped = np.array([0.0] + [1.0] * 10 + [0.0] * 3)
    held = _trajectory(carried, grasped, np.zeros(14))
    chosen = SettledSamples().select(held, Atom("Static", ("object",)),
                                     np.concatenate([[0.0], carried]), GroundingConfig())
    np.testing.assert_array_equal(chosen, carried[10:])


def test_on_support_tolerance_is_taken_while_the_object_rests() -> None:
    grasped = np.array([0.0] * 3 + [1.0] * 5 + [0.0] * 4)
    offset = np.array([0.0, 0.0, 0.0, 0.02, 0.08, 0.1, 0.05, 0.001, 0.0002, 0.0003, 0.0, 0.0])
    trajectory = _trajectory(np.zeros(11), grasped, offset)
    atom = Atom("On_support", ("object", "support"))
    chosen = RestingMaximum().select(trajectory, atom, offset, GroundingConfig())
    np.testing.assert_array_equal(chosen, [0.0003])
    pushed = _trajectory(np.zeros(11), np.zeros(12), offset)
    assert RestingMaximum().select(pushed, atom, offset, GroundingConfig())[0] == 0.1


def _resting(offset: float, fallen: bool = False) -> Trajectory:
    """An object that lies still, is carried 5 cm up (steps 4-8) and set down resting ``offset``
    above its support — or, ``fallen``, dropped 0.9 m below it."""
    z = np.array([0.0] * 4 + [0.05] * 5 + [-0.9 if fallen else offset] * 5)
    grasped = np.array([0.0] * 4 + [1.0] * 5 + [0.0] * 5)
    return _trajectory(np.zeros(13), grasped, z)


def test_on_support_tolerance_can_have_a_floor_the_resting_data_are_too_exact_for() -> None:
    rng = np.random.default_rng(4)
    data = TrajectorySet(trajectories=[_resting(float(rng.uniform(1e-6, 3e-5)))
                                       for _ in range(12)])
    bank = {"rests": "F_[0,H_task](On_support(object,support))"}

    def grounded(config: GroundingConfig) -> tuple[float, str, MarginModel]:
        result = ground_bank(bank, data, bank_name="t", dataset_path="s", config=config)
        parameter = result.predicates[0].parameters[0]
        return parameter.value, parameter.rule, MarginModel.from_artifact(result)

    exact, rule, model = grounded(GroundingConfig())
    assert exact < 3e-5 and "at least" not in rule
    # A held-out expert resting 0.2 mm high is "off" its support at the data's tolerance ...
    assert model.margins(_resting(2e-4))[-1, 0] < 0.0
    floored, rule, model = grounded(GroundingConfig(support_min=0.005))
    assert floored == 0.005 and "at least 0.005" in rule and f"{exact:.6g}" in rule
    # ... and on it with the floor, while an object on the floor below stays off it.
    assert model.margins(_resting(2e-4))[-1, 0] == pytest.approx(0.005 - 2e-4)
    assert model.margins(_resting(0.0, fallen=True))[-1, 0] == pytest.approx(0.005 - 0.9)
    # A floor below the data's quantile leaves the data's value.
    assert grounded(GroundingConfig(support_min=1e-7))[0] == pytest.approx(exact)
    with pytest.raises(ValueError, match="support_min"):
        GroundingConfig(support_min=0.0)
    assert task_spec("LiftPegUpright-v1").support_min == 0.005
    assert [s.support_min for s in TASKS.values() if s.env_id != "LiftPegUpright-v1"] == [None] * 3


def _tilting(final_deg: float, rng: np.random.Generator) -> Trajectory:
    n = 30
    tilt = np.radians(np.concatenate([np.linspace(90.0, final_deg, 20),
                                      final_deg + rng.uniform(-1.0, 1.0, n - 20)]))
    # Rotation about world y by the tilt: the body z axis makes angle `tilt` with world z.
    quat = np.stack([np.cos(tilt / 2), np.zeros(n), np.sin(tilt / 2), np.zeros(n)], axis=1)
    x = np.linspace(0.0, 0.2, n)
    return Trajectory(signals={"object_pos": np.stack([x, np.zeros(n), np.zeros(n)], axis=1),
                               "object_quat": quat, "effector_pos": np.zeros((n, 3)),
                               "goal_pos": np.full((n, 3), 0.2), "grasped": np.zeros(n),
                               "support_z": np.zeros(n)}, success=True, dt=0.05)


def test_upright_tolerance_can_be_capped_at_the_tipping_angle() -> None:
    rng = np.random.default_rng(2)
    data = TrajectorySet(trajectories=[_tilting(float(rng.uniform(2.0, 16.0)), rng)
                                       for _ in range(12)])
    bank = {"up": "F_[0,H_task](Upright(object))"}

    def tolerance(config: GroundingConfig) -> tuple[float, str]:
        grounded = ground_bank(bank, data, bank_name="t", dataset_path="s", config=config)
        parameter = grounded.predicates[0].parameters[0]
        return parameter.value, parameter.rule

    loose, _ = tolerance(GroundingConfig())
    cap = tipping_angle(0.12, 0.025)
    assert math.degrees(cap) == pytest.approx(11.768, abs=1e-3)
    assert loose > cap
    capped, rule = tolerance(GroundingConfig(upright_max=cap))
    assert capped == pytest.approx(cap) and "capped at" in rule
    median, _ = tolerance(GroundingConfig(upright_quantile=0.5))
    assert median < loose
    with pytest.raises(ValueError):
        tipping_angle(0.0, 0.025)


def _flipped(trajectory: Trajectory) -> Trajectory:
    """The same motion with the object turned end over end (body z pointing down)."""
    w, x, y, z = trajectory.signals["object_quat"].T
    # q * (rotation by pi about body x) = (-x, w, -z, y): body z maps to minus itself.
    quat = np.stack([-x, w, -z, y], axis=1)
    return Trajectory(signals={**trajectory.signals, "object_quat": quat}, success=True, dt=0.05)


def test_upright_either_end_reads_an_object_standing_on_its_other_end_as_upright() -> None:
    rng = np.random.default_rng(3)
    data = TrajectorySet(trajectories=[_tilting(float(rng.uniform(2.0, 8.0)), rng)
                                       for _ in range(12)])
    bank = {"up": "F_[0,H_task](Upright(object))"}
    one = ground_bank(bank, data, bank_name="t", dataset_path="s", config=GroundingConfig())
    either = ground_bank(bank, data, bank_name="t", dataset_path="s",
                         config=GroundingConfig(upright_ends="either"))
    # The demonstrations stand on the +z end: both rules ground the same tolerance.
    assert one.predicates[0].parameters[0].value == pytest.approx(
        either.predicates[0].parameters[0].value)
    assert "either end up" in either.predicates[0].parameters[0].signal
    standing, flipped = data.trajectories[0], _flipped(data.trajectories[0])
    for grounded, flipped_sign in ((one, -1.0), (either, 1.0)):
        model = MarginModel.from_artifact(grounded)
        upright = model.predicates.index("Upright(object)")
        assert model.margins(standing)[-1, upright] > 0.0
        assert np.sign(model.margins(flipped)[-1, upright]) == flipped_sign
    one_model = MarginModel.from_artifact(one)
    flipped_margin = one_model.margins(flipped)[-1, one_model.predicates.index("Upright(object)")]
    assert flipped_margin < -math.radians(150.0)
    assert task_spec("LiftPegUpright-v1").upright_ends == "either"
    with pytest.raises(GroundingError, match="upright ends"):
        Upright("x", ends="both")


def peg_episode(tilts_deg: list[float], success: list[float]) -> Trajectory:
    """A peg episode whose body x axis tilts ``tilts_deg`` from vertical in the x-z plane."""
    half = np.radians(90.0 - np.asarray(tilts_deg)) / 2.0  # about world y, from body x = world x
    quat = np.stack([np.cos(half), np.zeros_like(half), -np.sin(half), np.zeros_like(half)], axis=1)
    flags = np.asarray(success, dtype=np.float64)
    return Trajectory(signals={"object_quat": quat, "task_success": flags},
                      success=bool(flags[1:].max(initial=0.0) > 0.5), dt=0.05)


def test_peg_tilt_reads_either_end_up() -> None:
    assert math.degrees(float(peg_tilt([1.0, 0.0, 0.0, 0.0]))) == pytest.approx(90.0)
    c = math.sqrt(0.5)
    assert float(peg_tilt([c, 0.0, -c, 0.0])) == pytest.approx(0.0, abs=1e-7)  # x up
    assert float(peg_tilt([c, 0.0, c, 0.0])) == pytest.approx(0.0, abs=1e-7)  # x down
    assert np.degrees(peg_tilt(peg_episode([25.0, 5.0], [0, 0]).signals["object_quat"])) == (
        pytest.approx([25.0, 5.0]))
    with pytest.raises(ValueError, match=r"\[\.\.\., 4\]"):
        peg_tilt([1.0, 0.0, 0.0])


def test_upright_audit_counts_success_with_the_tilt_bounded() -> None:
    bound = math.radians(11.77)
    episodes = [
        peg_episode([90, 40, 25, 30], [0, 1, 1, 0]),  # success only while tilted: ManiSkill once
        peg_episode([90, 30, 8, 3], [0, 1, 1, 1]),  # tilted first, upright at the end
        peg_episode([3, 90, 90, 90], [1, 0, 0, 0]),  # the reset row is not an evaluated state
    ]
    audit = audit_upright(episodes, bound)
    assert (audit.episodes, audit.maniskill_once, audit.maniskill_at_end) == (3, 2, 1)
    assert (audit.upright_once, audit.upright_at_end) == (1, 1)
    assert (audit.success_steps, audit.tilted_steps) == (5, 3)
    assert math.degrees(audit.tilt_median) == pytest.approx(25.0)
    assert math.degrees(audit.tilt_max) == pytest.approx(40.0)
    with pytest.raises(ValueError, match="object_quat"):
        audit_upright([Trajectory(signals={"task_success": np.zeros(3)}, success=False, dt=0.05)],
                      bound)
    with pytest.raises(ValueError, match="max_tilt"):
        audit_upright(episodes, -0.1)
    with pytest.raises(ValueError, match="no trajectories"):
        audit_upright([], bound)


@pytest.mark.maniskill
def test_scripted_pusher_collects_a_valid_dataset_with_provenance(tmp_path: Path) -> None:
    pytest.importorskip("mani_skill", reason="mani_skill is not installed")
    from video2stl.maniskill.experts import collect
    from video2stl.maniskill.signals import STANDARD_NAMES

    path = collect("PushCube-v1", tmp_path / "push.h5", successes=2, failures=1, seed=0,
                   progress=lambda message: None)
    data = TrajectorySet.load(path)
    assert [t.success for t in data.trajectories] == [True, True, False]
    meta = data.meta
    assert meta["task"] == "PushCube-v1" and meta["seed"] == 0
    assert meta["controller"] == "scripted_pusher" and meta["control_mode"] == "pd_ee_delta_pos"
    assert {"mani-skill", "sapien", "numpy"} <= set(meta["versions"])
    assert "collect PushCube-v1" in meta["command"]
    kept = [a for a in meta["attempts"] if a["kept"]]
    assert len(kept) == 3
    for trajectory, attempt in zip(data.trajectories, kept, strict=True):
        assert set(STANDARD_NAMES) <= set(trajectory.signals)
        assert trajectory.meta["env_seed"] == attempt["env_seed"]
        assert trajectory.meta["ended_by"] == "controller"
        # The success flag is ManiSkill's at the last step, recorded in the signals too.
        assert trajectory.signals["task_success"][-1] == float(trajectory.success)
        assert trajectory.length == trajectory.meta["steps"] + 1 <= 60
    assert data.trajectories[2].meta["mode"] == "misdirected"
    # Seed 0 reproduces the first episodes of the committed data set: the same env seeds,
    # reset states and goals bit for bit, the same length and outcome, and the same motion up
    # to CPU PhysX's float32 rounding, which differs between processors (measured on two
    # machines: up to 4.7 mm in the cube position and 0.03 in its quaternion after 30 steps;
    # the per-step success flag may then flip one step earlier or later at its threshold).
    committed = Path(__file__).parents[2] / "results/maniskill/pushcube/experts.h5"
    if committed.exists():
        reference = TrajectorySet.load(committed).trajectories[:2]
        for mine, theirs in zip(data.trajectories[:2], reference, strict=True):
            assert mine.meta["env_seed"] == theirs.meta["env_seed"]
            assert mine.length == theirs.length and mine.success == theirs.success
            for name, value in theirs.signals.items():
                np.testing.assert_array_equal(mine.signals[name][0], value[0])
                if name == "task_success":
                    assert mine.signals[name][-1] == value[-1]
                    continue
                tolerance = 0.1 if name.endswith("_quat") else 0.02
                np.testing.assert_allclose(mine.signals[name], value, rtol=0, atol=tolerance,
                                           err_msg=name)


@pytest.mark.maniskill
def test_planned_stack_cube_expert_succeeds_and_fails_on_request(tmp_path: Path) -> None:
    pytest.importorskip("mani_skill", reason="mani_skill is not installed")
    pytest.importorskip("mplib", reason="mplib is not installed")
    if int(np.__version__.split(".")[0]) >= 2:
        pytest.skip("mplib 0.1.1 crashes under numpy 2 (docs/MANISKILL_EXPERTS.md)")
    from video2stl.maniskill.experts import collect

    path = collect("StackCube-v1", tmp_path / "stack.h5", successes=1, failures=1, seed=1,
                   progress=lambda message: None)
    data = TrajectorySet.load(path)
    assert [t.success for t in data.trajectories] == [True, False]
    success = data.trajectories[0]
    assert success.meta["final_phase"] == "retreat"
    # It succeeds, released and settled, within ManiSkill's 50-step episode and stays so.
    assert success.meta["steps"] <= task_spec("StackCube-v1").train_episode_steps == 50
    assert np.all(success.signals["task_success"][-SUCCESS_HELD:] == 1.0)
    assert data.meta["step_limit"] == 50
    limits = data.meta["planner_limits"]
    assert limits["joint_vel_limits_rad_s"] == list(PANDA_JOINT_VEL_LIMITS)
    # Cube A ends on cube B (the goal signal is its stacked centre), released.
    final = success.signals["object_pos"][-1] - success.signals["goal_pos"][-1]
    assert np.linalg.norm(final) < 0.01 and success.signals["grasped"][-1] == 0.0


SUCCESS_HELD = 3
"""Final states over which a kept expert success must hold ManiSkill's success."""


@pytest.mark.parametrize("bank", ["pushcube", "stackcube", "placesphere", "liftpegupright"])
def test_committed_expert_successes_fit_the_training_episode(bank: str) -> None:
    path = Path(__file__).parents[2] / f"results/maniskill/{bank}/experts.h5"
    if not path.exists():
        pytest.skip(f"{path} is not committed")
    data = TrajectorySet.load(path)
    spec = task_spec(bank)
    assert data.meta["task"] == spec.env_id
    successes = [t for t in data.trajectories if t.success]
    assert len(successes) >= 50
    for trajectory in data.trajectories:
        # Every episode, success or failure, is one a policy could live through in training.
        assert trajectory.meta["steps"] <= spec.train_episode_steps, trajectory.meta
    for trajectory in successes:
        # Success (released, static) is reached and held for the last steps, not only touched.
        held = trajectory.signals["task_success"][-SUCCESS_HELD:]
        assert np.all(held == 1.0), (trajectory.meta["episode"], held)
    if spec.env_id != "PushCube-v1":
        assert data.meta["step_limit"] == spec.train_episode_steps
        assert data.meta["planner_limits"]["joint_vel_limits_rad_s"] == list(
            PANDA_JOINT_VEL_LIMITS)


def test_liftpegupright_ground_keeps_the_on_support_formulas_with_the_task_floor(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = Path(__file__).parents[2] / "results/maniskill/liftpegupright/experts.h5"
    if not path.exists():
        pytest.skip(f"{path} is not committed")

    def ground(*options: str) -> GroundedBank:
        out = tmp_path / "bank.json"
        assert main(["maniskill", "ground", "LiftPegUpright-v1", str(path), "-o", str(out),
                     *options]) == 0
        return GroundedBank.load(out)

    def tolerance(bank: GroundedBank) -> float:
        record = next(p for p in bank.predicates if p.atom == "On_support(object,support)")
        return record.parameters[0].value

    floored, exact = ground(), ground("--support-min-mm", "0")
    assert tolerance(floored) == 0.005 and tolerance(exact) < 1e-4
    # With the simulator's resting precision the two formulas that read On_support (phi4, phi7)
    # fail held-out experts by a fraction of a millimetre; with ManiSkill's 5 mm they hold.
    assert {r.candidate_id for r in exact.kept} == {"phi1", "phi2", "phi3", "phi5", "phi6"}
    assert {r.candidate_id for r in floored.kept} == {f"phi{i}" for i in range(1, 8)}
    assert floored.config.support_min == 0.005 and exact.config.support_min is None
    capsys.readouterr()
    assert main(["maniskill", "ground", "LiftPegUpright-v1", str(path), "-o",
                 str(tmp_path / "x.json"), "--support-min-mm", "-1"]) == 2
    assert "--support-min-mm" in capsys.readouterr().err


def test_only_tasks_whose_expert_needs_longer_train_past_maniskills_episode() -> None:
    for spec in TASKS.values():
        if spec.expert_episode_steps is None:
            assert spec.train_episode_steps == spec.max_episode_steps == 50
        else:
            assert spec.train_episode_steps == spec.expert_episode_steps > spec.max_episode_steps
    assert TASKS["LiftPegUpright-v1"].train_episode_steps == 70


@pytest.mark.maniskill
def test_collect_refuses_the_planner_under_numpy_2(tmp_path: Path) -> None:
    pytest.importorskip("mani_skill", reason="mani_skill is not installed")
    if int(np.__version__.split(".")[0]) < 2:
        pytest.skip("numpy < 2: the planned experts can run")
    from video2stl.maniskill.experts import CollectionError, collect

    with pytest.raises(CollectionError, match="numpy<2"):
        collect("StackCube-v1", tmp_path / "x.h5", successes=1, failures=0)
    with pytest.raises(ValueError, match="at least one episode"):
        collect("PushCube-v1", tmp_path / "x.h5", successes=0, failures=0)
