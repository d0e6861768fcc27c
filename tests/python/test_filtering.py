"""Expert-consistency filtering (paper Sec. 4.4, eq. 4; locomotion pooled rule of the Appendix)."""

from __future__ import annotations

import numpy as np
import pytest
from test_grounding_synthetic import pushcube_like, trot_like

import video2stl as v2s
from video2stl.datasets import TrajectorySet
from video2stl.filtering import filter_bank, recorded_split
from video2stl.grounding import GroundedBank, GroundingError, ground_bank, preset
from video2stl.grounding.margins import MarginModel

# phi_ok: the effector comes near the cube within H_task, which every synthetic push does.
# phi_bad: the cube displaced at the *first* step, which no trajectory satisfies (Displaced's
# threshold is the terminal displacement, reached only at the end).
BANK = {
    "phi_ok": "F_[0,H_task](Near(effector,object))",
    "phi_bad": "Displaced(object)",
}


@pytest.fixture(scope="module")
def data() -> TrajectorySet:
    return pushcube_like(successes=30, failures=5, seed=21)


@pytest.fixture(scope="module")
def filtered(data: TrajectorySet) -> GroundedBank:
    grounded = ground_bank(BANK, data, bank_name="t", dataset_path="s")
    return filter_bank(grounded, data)


def test_keeps_a_formula_all_held_out_trajectories_satisfy(filtered: GroundedBank,
                                                           data: TrajectorySet) -> None:
    record = filtered.formula("phi_ok")
    assert record.filter is not None and record.filter.kept and record.filter.value >= 0
    model = MarginModel.from_artifact(filtered)
    bank = v2s.Bank([v2s.parse(record.formula, params=record.params)], predicates=model.predicates)
    held_out = recorded_split(filtered, data).filter.trajectories
    values = [bank.robustness(model.margins(t))[0, 0] for t in held_out]
    assert min(values) >= 0.0
    assert record.filter.value == pytest.approx(np.quantile(values, 0.10))
    assert record.filter.n_trajectories == len(held_out) == 9


def test_rejects_a_formula_the_held_out_trajectories_violate(filtered: GroundedBank) -> None:
    record = filtered.formula("phi_bad")
    assert record.filter is not None and not record.filter.kept and record.filter.value < 0
    assert [f.candidate_id for f in filtered.kept] == ["phi_ok"]
    assert filtered.filter is not None and filtered.filter.rule == "trajectory"
    assert filtered.filter.alpha == 0.10


def test_alpha_selects_the_quantile_of_held_out_robustness(data: TrajectorySet) -> None:
    grounded = ground_bank(BANK, data, bank_name="t", dataset_path="s")
    model = MarginModel.from_artifact(grounded)
    record = grounded.formula("phi_bad")
    bank = v2s.Bank([v2s.parse(record.formula, params=record.params)], predicates=model.predicates)
    held_out = recorded_split(grounded, data).filter.trajectories
    values = [bank.robustness(model.margins(t))[0, 0] for t in held_out]
    lowest = filter_bank(grounded, data, alpha=0.0).formula("phi_bad").filter
    highest = filter_bank(grounded, data, alpha=1.0).formula("phi_bad").filter
    assert lowest is not None and highest is not None
    assert lowest.value == pytest.approx(min(values))
    assert highest.value == pytest.approx(max(values))


def test_the_filter_refuses_a_different_data_set(filtered: GroundedBank) -> None:
    other = pushcube_like(successes=30, failures=5, seed=22)
    with pytest.raises(GroundingError, match="fingerprint"):
        filter_bank(filtered, other)


def test_locomotion_filter_pools_steps_after_the_warm_up() -> None:
    data = trot_like(count=10, length=160, seed=8)
    bank = {"stable": "G_[0,H](Trunk_height_stable(trunk))",
            "never": "G_[0,H](Swing(front_left) AND Swing(front_right))"}
    grounded = ground_bank(bank, data, bank_name="g", dataset_path="s",
                           locomotion_preset=preset("gpt", "trot"))
    filtered = filter_bank(grounded, data)
    assert filtered.filter is not None
    assert filtered.filter.rule == "pooled_steps" and filtered.filter.alpha == 0.05
    assert filtered.filter.warmup_steps == 50 and filtered.filter.window == 30
    stable, never = filtered.formula("stable").filter, filtered.formula("never").filter
    assert stable is not None and never is not None
    assert stable.kept and not never.kept
    held_out = len(recorded_split(filtered, data).filter)
    assert stable.n_samples == held_out * (160 - 50)


def test_a_warm_up_longer_than_every_trajectory_is_an_error() -> None:
    data = trot_like(count=4, length=40, seed=9)
    grounded = ground_bank({"s": "G_[0,H](Trunk_height_stable(trunk))"}, data, bank_name="g",
                           dataset_path="s", locomotion_preset=preset("gpt"))
    with pytest.raises(GroundingError, match="warm-up"):
        filter_bank(grounded, data)


def test_rejected_candidates_pass_through_unfiltered(data: TrajectorySet) -> None:
    grounded = ground_bank(BANK, data, bank_name="t", dataset_path="s",
                           rejected={"phi_or": ("F_[0,H](a) OR F_[0,H](b)", "disjunction")})
    filtered = filter_bank(grounded, data)
    record = filtered.formula("phi_or")
    assert record.status == "rejected" and record.filter is None and record.reason == "disjunction"


def test_kept_needs_a_filtered_bank(data: TrajectorySet) -> None:
    grounded = ground_bank(BANK, data, bank_name="t", dataset_path="s")
    with pytest.raises(GroundingError, match="not been filtered"):
        _ = grounded.kept


