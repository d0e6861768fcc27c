"""Predicate grounding (paper Sec. 4.3): threshold recovery, margins, registry, artifact."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from test_grounding_synthetic import (
    ADVANCE_HIGH,
    ADVANCE_LOW,
    CONTACT_HIGH,
    CONTACT_LOW,
    HEIGHT_NOISE,
    STANCE_HIGH,
    SWING_HIGH,
    SWING_LOW,
    pushcube_like,
    trot_like,
)

from video2stl.datasets import Trajectory, TrajectorySet
from video2stl.grounding import (
    GroundedBank,
    GroundingConfig,
    GroundingError,
    MarginModel,
    MarginStream,
    ground_bank,
    groundable_predicates,
    preset,
)
from video2stl.grounding.frames import SignalFrame
from video2stl.grounding.locomotion import INVALID_EVENT, otsu_split
from video2stl.grounding.predicates import Atom
from video2stl.grounding.registry import fit_predicate, infer_domain, library
from video2stl.spec.ontology import ontology_for

PUSHCUBE = {
    "phi1": "F_[0,H_task](Near(effector,object) AND F_[0,h_engage](Engaged(effector,object)))",
    "phi5": "G_[0,H_task](On_support(object,support))",
    "phi7": "F_[0,H_task](Toward_goal(object) AND F_[0,h_goal](At_goal(object) AND "
            "F_[0,h_settle](Static(object))))",
}


def _uniform_quantile(low: float, high: float, q: float) -> float:
    return low + q * (high - low)


@pytest.fixture(scope="module")
def push_data() -> TrajectorySet:
    return pushcube_like(successes=40, failures=6, seed=11)


@pytest.fixture(scope="module")
def grounded(push_data: TrajectorySet) -> GroundedBank:
    return ground_bank(PUSHCUBE, push_data, bank_name="test", dataset_path="synthetic")


def _parameter(bank: GroundedBank, atom: str, name: str) -> float:
    for predicate in bank.predicates:
        if predicate.atom == atom:
            return predicate.values()[name]
    raise KeyError(atom)


def test_quantile_grounding_recovers_the_generators_thresholds(grounded: GroundedBank) -> None:
    # d_eo is U(0.02, 0.04) while pushing: the 95th percentile is 0.039.
    near = _parameter(grounded, "Near(effector,object)", "delta_near")
    assert near == pytest.approx(_uniform_quantile(CONTACT_LOW, CONTACT_HIGH, 0.95), abs=1e-3)
    # the per-step advance is U(0.008, 0.012) while pushing: the 5th percentile is 0.0082.
    engaged = _parameter(grounded, "Engaged(effector,object)", "delta_engaged")
    assert engaged == pytest.approx(_uniform_quantile(ADVANCE_LOW, ADVANCE_HIGH, 0.05), abs=3e-4)
    # |z - z_support| is U(0, 1e-3) per step: per-trajectory maxima sit just below 1e-3.
    support = _parameter(grounded, "On_support(object,support)", "delta_z")
    assert 0.97 * HEIGHT_NOISE < support <= HEIGHT_NOISE


def test_only_successful_ground_trajectories_are_used(grounded: GroundedBank) -> None:
    record = next(p for p in grounded.predicates if p.atom == "Near(effector,object)")
    parameter = record.parameters[0]
    assert parameter.n_trajectories == len(grounded.dataset.split["ground_indices"]) == 28
    assert parameter.quantile == 0.95 and parameter.direction == "upper"
    assert parameter.rule == "interaction phase of argument 2"
    assert grounded.dataset.n_successful == 40


def test_thresholds_move_with_the_configured_quantile(push_data: TrajectorySet) -> None:
    strict = ground_bank(PUSHCUBE, push_data, bank_name="t", dataset_path="s",
                         config=GroundingConfig(upper_quantile=0.5))
    near = _parameter(strict, "Near(effector,object)", "delta_near")
    assert near == pytest.approx(_uniform_quantile(CONTACT_LOW, CONTACT_HIGH, 0.5), abs=1.5e-3)


def test_pushcube_margins_follow_the_appendix_formulas(grounded: GroundedBank,
                                                       push_data: TrajectorySet) -> None:
    model = MarginModel.from_artifact(grounded)
    trajectory = push_data.trajectories[0]
    margins = model.margins(trajectory)
    column = {name: i for i, name in enumerate(model.predicates)}
    s = trajectory.signals
    d_eo = np.linalg.norm(s["effector_pos"] - s["object_pos"], axis=1)
    d_g = np.linalg.norm(s["object_pos"][:, :2] - s["goal_pos"][:, :2], axis=1)
    step = np.linalg.norm(np.diff(s["object_pos"][:, :2], axis=0), axis=1)
    motion = np.concatenate([[0.0], step])
    values = {p.atom: p.values() for p in grounded.predicates}
    near = values["Near(effector,object)"]["delta_near"] - d_eo
    np.testing.assert_allclose(margins[:, column["Near(effector,object)"]], near)
    engaged = np.minimum(near, motion - values["Engaged(effector,object)"]["delta_engaged"])
    np.testing.assert_allclose(margins[:, column["Engaged(effector,object)"]], engaged)
    progress = (d_g[0] - d_g) - values["Toward_goal(object)"]["delta_progress"]
    np.testing.assert_allclose(margins[:, column["Toward_goal(object)"]], progress)
    np.testing.assert_allclose(margins[:, column["At_goal(object)"]],
                               values["At_goal(object)"]["delta_goal"] - d_g)
    np.testing.assert_allclose(margins[:, column["Static(object)"]],
                               values["Static(object)"]["delta_static"] - motion)
    support = values["On_support(object,support)"]["delta_z"] - np.abs(
        s["object_pos"][:, 2] - s["support_z"])
    np.testing.assert_allclose(margins[:, column["On_support(object,support)"]], support)


def test_online_margins_equal_offline_margins_with_resets(grounded: GroundedBank,
                                                          push_data: TrajectorySet) -> None:
    model = MarginModel.from_artifact(grounded)
    first, second = push_data.trajectories[0], push_data.trajectories[1]
    stream = MarginStream(model, num_envs=2)
    online = []
    # env 1 plays `second` twice in a row, with a reset in between; env 0 plays `first`.
    for t in range(2 * second.length):
        if t == second.length:
            stream.reset(np.array([False, True]))
        signals = {name: np.stack([first.signals[name][min(t, first.length - 1)],
                                   second.signals[name][t % second.length]])
                   for name in first.signals}
        online.append(stream.push(signals))
    rows = np.stack(online)
    np.testing.assert_allclose(rows[: first.length, 0], model.margins(first))
    np.testing.assert_allclose(rows[: second.length, 1], model.margins(second))
    np.testing.assert_allclose(rows[second.length:, 1], model.margins(second))


def test_reset_mask_is_checked(grounded: GroundedBank) -> None:
    stream = MarginStream(MarginModel.from_artifact(grounded), num_envs=3)
    with pytest.raises(GroundingError, match=r"shape \(3,\)"):
        stream.reset(np.array([True, False]))


def test_a_missing_signal_is_named(grounded: GroundedBank, push_data: TrajectorySet) -> None:
    model = MarginModel.from_artifact(grounded)
    trajectory = push_data.trajectories[0]
    signals = {k: v for k, v in trajectory.signals.items() if k != "goal_pos"}
    broken = Trajectory(signals=signals, success=True, dt=0.05)
    with pytest.raises(GroundingError, match="'goal_pos'"):
        model.margins(broken)


def test_an_ungrounded_predicate_rejects_only_its_candidate(push_data: TrajectorySet) -> None:
    bank = dict(PUSHCUBE, phi9="F_[0,H_task](Open(articulated_part))")
    result = ground_bank(bank, push_data, bank_name="t", dataset_path="s", domain="manipulation")
    record = result.formula("phi9")
    assert record.status == "rejected"
    assert "articulated_part_qpos" in (record.reason or "")
    assert result.formula("phi1").status == "grounded"


def test_nothing_groundable_is_an_error(push_data: TrajectorySet) -> None:
    with pytest.raises(GroundingError, match="no candidate could be grounded"):
        ground_bank({"phi1": "F_[0,H](In_receptacle(object,receptacle))"}, push_data,
                    bank_name="t", dataset_path="s")


def test_grounding_needs_two_successful_trajectories() -> None:
    data = pushcube_like(successes=1, failures=2, seed=2)
    with pytest.raises(GroundingError, match="at least 2 successful"):
        ground_bank(PUSHCUBE, data, bank_name="t", dataset_path="data.h5")


def test_registry_matches_the_ontologys_groundable_sets() -> None:
    for domain in ("manipulation", "locomotion"):
        assert groundable_predicates(domain) == ontology_for(domain).default_groundable
    assert "Periodic_leg_motion" not in groundable_predicates("locomotion")
    assert infer_domain({"Near", "Static"}) == "manipulation"
    assert infer_domain({"Contact", "Support_count_at_least"}) == "locomotion"
    with pytest.raises(GroundingError, match="Periodic_leg_motion"):
        infer_domain({"Contact", "Periodic_leg_motion"})


@pytest.mark.parametrize(
    ("atom", "message"),
    [
        (Atom("Near", ("effector", "effector")), "different roles"),
        (Atom("On_support", ("object", "goal")), "argument 2 is 'goal'"),
        (Atom("Static", ()), "takes 1 argument"),
    ],
)
def test_bad_manipulation_arguments_are_named(atom: Atom, message: str) -> None:
    definition = library("manipulation", GroundingConfig())[atom.name]
    with pytest.raises(GroundingError, match=message):
        definition.check(atom)


@pytest.mark.parametrize(
    ("atom", "message"),
    [
        (Atom("Support_count_at_least", ("5",)), "k must lie in 1..4"),
        (Atom("Torque_within_limit", ("13",)), "1..12"),
        (Atom("Contact", ("left",)), "argument 1 is 'left'"),
        (Atom("Support_count_at_least", ("two",)), "must be an integer"),
    ],
)
def test_bad_locomotion_arguments_are_named(atom: Atom, message: str) -> None:
    definition = library("locomotion", GroundingConfig())[atom.name]
    with pytest.raises(GroundingError, match=message):
        definition.check(atom)


def _single(signals: dict[str, np.ndarray], success: bool = True) -> Trajectory:
    return Trajectory(signals=signals, success=success, dt=0.05)


def test_upright_uses_the_tilt_angle_of_the_quaternion() -> None:
    angle = np.linspace(0.0, 0.6, 5)
    quat = np.stack([np.cos(angle / 2), np.sin(angle / 2), np.zeros(5), np.zeros(5)], axis=1)
    frame = SignalFrame.from_trajectory(_single({"object_quat": quat}))
    definition = library("manipulation", GroundingConfig())["Upright"]
    margin = definition.margin(Atom("Upright", ("object",)), frame, {"delta_upright": 0.3})
    np.testing.assert_allclose(margin, 0.3 - angle, atol=1e-12)


def test_grasped_follows_the_flag_and_released_combines_it_with_the_distance() -> None:
    flag = np.array([0.0, 1.0, 1.0, 0.0])
    obj = np.zeros((4, 3))
    eff = np.array([[0.2, 0, 0], [0.01, 0, 0], [0.02, 0, 0], [0.15, 0, 0]])
    frame = SignalFrame.from_trajectory(_single(
        {"grasped": flag, "object_pos": obj, "effector_pos": eff}))
    definitions = library("manipulation", GroundingConfig())
    grasped = definitions["Grasped"].margin(Atom("Grasped", ("object",)), frame,
                                            {"flag_grasped": 0.5, "delta_grasp": 0.03})
    # ungrasped: the distance sets the margin (-0.17, -0.12) down to 2 delta_grasp, then
    # -delta_grasp; grasped: +delta_grasp whatever the grasp offset (0.01 and 0.02 m here)
    np.testing.assert_allclose(grasped, [-0.17, 0.03, 0.03, -0.12])
    wide = definitions["Grasped"].margin(Atom("Grasped", ("object",)), frame,
                                         {"flag_grasped": 0.5, "delta_grasp": 0.005})
    np.testing.assert_allclose(wide, [-0.195, 0.005, 0.005, -0.145])
    near = definitions["Grasped"].margin(Atom("Grasped", ("object",)), SignalFrame.from_trajectory(
        _single({"grasped": np.zeros(2), "object_pos": np.zeros((2, 3)),
                 "effector_pos": np.array([[0.05, 0, 0], [0.0, 0, 0]])})),
        {"flag_grasped": 0.5, "delta_grasp": 0.03})
    np.testing.assert_allclose(near, [-0.03, -0.03])
    released = definitions["Released"].margin(Atom("Released", ("object",)), frame,
                                              {"flag_released": 0.5, "delta_release": 0.1})
    np.testing.assert_allclose(released, [0.1, -0.1, -0.1, 0.05])


def test_locomotion_thresholds_recover_stance_and_swing_levels() -> None:
    data = trot_like(count=12, length=260, seed=4)
    config = GroundingConfig()
    definitions = library("locomotion", config)
    ground = list(data.trajectories)
    contact = fit_predicate(definitions["Contact"], Atom("Contact", ("front_left",)), ground,
                            config)
    swing = fit_predicate(definitions["Swing"], Atom("Swing", ("hind_right",)), ground, config)
    assert contact.values()["delta_contact"] == pytest.approx(0.95 * STANCE_HIGH, abs=5e-5)
    expected_swing = _uniform_quantile(SWING_LOW, SWING_HIGH, 0.05)
    assert swing.values()["delta_swing"] == pytest.approx(expected_swing, abs=1e-3)
    assert contact.parameters[0].n_samples == pytest.approx(12 * (260 - 50) / 2, rel=0.05)
    assert otsu_split(np.array([0.0, 0.001, 0.05, 0.06])) == pytest.approx(0.0255)
    assert otsu_split(np.zeros(5)) is None


def test_touchdown_liftoff_and_support_count_margins() -> None:
    heights = np.zeros((4, 4))
    heights[:, 0] = [0.05, 0.0, 0.0, 0.05]   # front_left: touchdown at 1, liftoff at 3
    heights[:, 1:] = 0.05
    heights[2, 2] = 0.0                        # hind_left on the ground at step 2 only
    frame = SignalFrame.from_trajectory(_single({"foot_height": heights}))
    definitions = library("locomotion", GroundingConfig())
    values = {"delta_contact": 0.01, "s_contact": 0.01}
    contact = (0.01 - heights[:, 0]) / 0.01
    touchdown = definitions["Touchdown"].margin(Atom("Touchdown", ("front_left",)), frame, values)
    liftoff = definitions["Liftoff"].margin(Atom("Liftoff", ("front_left",)), frame, values)
    assert touchdown[0] == INVALID_EVENT == liftoff[0] == -8.0
    np.testing.assert_allclose(touchdown[1:], np.minimum(contact[1:], -contact[:-1]))
    np.testing.assert_allclose(liftoff[1:], np.minimum(-contact[1:], contact[:-1]))
    assert touchdown[1] > 0 and liftoff[3] > 0 and touchdown[2] < 0
    per_leg = {f"{p}_{leg}": v for leg in ("front_left", "front_right", "hind_left", "hind_right")
               for p, v in (("delta_contact", 0.01), ("s_contact", 0.01))}
    count = definitions["Support_count_at_least"].margin(
        Atom("Support_count_at_least", ("2",)), frame, per_leg)
    margins = (0.01 - heights) / 0.01
    np.testing.assert_allclose(count, np.sort(margins, axis=1)[:, 2])
    assert count[2] > 0 and count[1] < 0


def test_presets_carry_the_paper_tables() -> None:
    gpt = preset("gpt", "trot")
    assert gpt.bounds == {"H": 30, "h_c": 20, "h_s": 10}
    assert gpt.parameters["delta_contact"] == 0.001 and gpt.parameters["s_swing"] == 0.025
    assert preset("gpt", "walk").bounds["h_c"] == 29 and preset("gpt", "bound").bounds["h_s"] == 7
    assert preset("qwen").parameters["delta_roll"] == 0.30 and preset("qwen").weights == {
        "phi6": 0.70}
    gemini = preset("gemini", "walk")
    assert gemini.swing_mirrors_contact and gemini.bounds["W"] == 30
    assert gemini.parameters["delta_pitch"] == pytest.approx(math.radians(8.0))
    with pytest.raises(GroundingError, match="walk and trot"):
        preset("gemini", "bound")
    with pytest.raises(GroundingError, match="unknown locomotion preset"):
        preset("llama")


def test_a_preset_replaces_fitting_and_is_recorded() -> None:
    data = trot_like(count=6, length=120, seed=5)
    bank = {"phi5": "G_[0,H](F_[0,h_c](Contact(front_left) AND Contact(hind_right)))",
            "phi9": "G_[0,H](Trunk_height_stable(trunk)) AND G_[0,H](Trunk_pitch_stable(trunk))"}
    result = ground_bank(bank, data, bank_name="gpt", dataset_path="s",
                         locomotion_preset=preset("gpt", "trot"))
    contact = next(p for p in result.predicates if p.atom == "Contact(front_left)")
    assert {p.name: (p.value, p.source) for p in contact.parameters} == {
        "delta_contact": (0.001, "preset"), "s_contact": (0.020, "preset")}
    height = next(p for p in result.predicates if p.atom == "Trunk_height_stable(trunk)")
    assert height.values() == {"delta_height": 0.080, "s_height": 1.0}
    assert {b.symbol: (b.value, b.source) for b in result.bounds} == {
        "H": (30, "preset"), "h_c": (20, "preset")}
    assert result.preset is not None and result.preset.table == "tab:gpt_parameters"


def test_artifact_round_trips_and_is_written_atomically(grounded: GroundedBank,
                                                        tmp_path: Path) -> None:
    target = tmp_path / "grounded.json"
    grounded.save(target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grounded.json"]
    assert GroundedBank.load(target) == grounded
    text = json.loads(target.read_text())
    assert text["format"] == "video2stl-grounded-bank" and text["format_version"] == 1


def test_artifact_load_errors_name_the_problem(grounded: GroundedBank, tmp_path: Path) -> None:
    target = tmp_path / "bank.json"
    target.write_text("{not json")
    with pytest.raises(GroundingError, match="not JSON"):
        GroundedBank.load(target)
    target.write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(GroundingError, match="'something-else'"):
        GroundedBank.load(target)
    data = json.loads(grounded.model_dump_json())
    data["bounds"][0]["value"] = -3
    target.write_text(json.dumps(data))
    with pytest.raises(GroundingError, match=r"bounds\.0\.value"):
        GroundedBank.load(target)
    with pytest.raises(FileNotFoundError, match="missing.json"):
        GroundedBank.load(tmp_path / "missing.json")
