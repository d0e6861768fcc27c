"""The two-timescale reward (paper Sec. 4.6, eqs. 5-6): bounds, resets, weights, backbone."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
from test_grounding_synthetic import pushcube_like, trot_like

import video2stl as v2s
from video2stl.datasets import TrajectorySet
from video2stl.filtering import filter_bank, recorded_split
from video2stl.grounding import GroundedBank, GroundingError, MarginModel, ground_bank, preset
from video2stl.reward import (
    BACKBONE_RULE,
    DEFAULT_SCALE_QUANTILE,
    TwoTimescaleReward,
    build_reward,
    evaluate_margins,
    evaluate_reward,
)

BANK = {
    "near": "F_[0,H_task](Near(effector,object))",
    "support": "G_[0,H_task](On_support(object,support))",
    "sequence": "F_[0,H_task](Near(effector,object) AND F_[0,h_engage](Engaged(effector,object) "
                "AND F_[0,h_progress](Toward_goal(object))))",
    "pair": "F_[0,H_task](Toward_goal(object) AND F_[0,h_goal](At_goal(object)))",
}


@pytest.fixture(scope="module")
def data() -> TrajectorySet:
    return pushcube_like(successes=30, failures=6, seed=31)


@pytest.fixture(scope="module")
def filtered(data: TrajectorySet) -> GroundedBank:
    grounded = ground_bank(BANK, data, bank_name="t", dataset_path="s")
    return filter_bank(grounded, data, alpha=0.0)


@pytest.fixture(scope="module")
def rewarded(filtered: GroundedBank, data: TrajectorySet) -> GroundedBank:
    return build_reward(filtered, data, lambda_local=0.7, lambda_progress=2.5)


def test_reward_definition_follows_the_documented_rules(rewarded: GroundedBank) -> None:
    spec = rewarded.reward
    assert spec is not None
    kept = {f.candidate_id: f.span or 0 for f in rewarded.kept}
    assert spec.backbone == "sequence" and spec.num_stages == 3
    # docs/GROUNDING.md "Choices": H_local is the largest kept span other than the backbone's.
    assert spec.local_horizon == max(s for c, s in kept.items() if c != "sequence")
    assert set(spec.local) == {c for c, span in kept.items() if span <= spec.local_horizon}
    assert all(s.value > 0 and s.quantile == DEFAULT_SCALE_QUANTILE for s in spec.scales.values())


def test_smallest_span_horizon_rule_is_still_available(filtered: GroundedBank,
                                                       data: TrajectorySet) -> None:
    spec = build_reward(filtered, data, horizon_rule="smallest").reward
    assert spec is not None
    kept = {f.candidate_id: f.span or 0 for f in filtered.kept}
    assert spec.local_horizon == min(kept.values())
    assert set(spec.local) == {c for c, span in kept.items() if span <= spec.local_horizon}
    with pytest.raises(GroundingError, match="unknown local horizon rule"):
        build_reward(filtered, data, horizon_rule="median")


def test_initially_satisfied_candidates_leave_the_local_term(filtered: GroundedBank,
                                                           data: TrajectorySet) -> None:
    base = build_reward(filtered, data).reward
    spec = build_reward(filtered, data, exclude_initially_satisfied=True).reward
    assert base is not None and spec is not None and not base.excluded
    # Independently: on a one-state window every F / G reduces to its body at t = 0, and the
    # sign-preserving AND has the sign of the smallest atom, so a candidate of F, G and AND
    # holds on the first state iff every atom it names holds there.
    model = MarginModel.from_artifact(filtered)
    split = recorded_split(filtered, data)
    first = np.stack([model.margins(t)[0] for t in split.ground.trajectories])
    records = {r.candidate_id: r for r in filtered.kept}
    holds = {c for c in base.local
             if (first[:, [i for i, p in enumerate(model.predicates)
                           if p in records[c].formula]].min(axis=1) >= 0.0).all()}
    assert holds == {"support"}
    assert set(spec.excluded) == holds
    assert spec.local == [c for c in base.local if c not in holds]
    assert set(spec.scales) == set(spec.local) == set(spec.weights)
    assert "first state of all" in spec.excluded["support"]
    for c in spec.local:
        assert spec.scales[c].value == base.scales[c].value


def _random_margins(rng: np.random.Generator, steps: int, envs: int, columns: int) -> np.ndarray:
    return rng.normal(0.0, 0.05, (steps, envs, columns))


def test_reward_is_bounded_and_progress_sums_to_at_most_lambda_p(rewarded: GroundedBank) -> None:
    envs = 6
    reward = TwoTimescaleReward(rewarded, num_envs=envs)
    assert (reward.lambda_L, reward.lambda_P) == (0.7, 2.5) and reward.num_stages == 3
    rng = np.random.default_rng(0)
    totals = np.zeros(envs)
    for t, margins in enumerate(_random_margins(rng, 120, envs, len(reward.predicates))):
        step = reward.step_margins(margins + 0.04 * np.sin(t / 7.0))
        local_part = step.reward - reward.lambda_P * step.progress
        assert np.all(np.abs(local_part) <= reward.lambda_L + 1e-12)
        assert np.all(np.abs(step.local) <= 1.0)
        assert np.all(step.progress >= 0.0)
        totals += reward.lambda_P * step.progress
        assert np.all(totals <= reward.lambda_P + 1e-12)
        if t % 40 == 39:
            done = rng.random(envs) < 0.5
            reward.reset(done)
            totals[done] = 0.0


def test_progress_reaches_lambda_p_on_a_completed_backbone(rewarded: GroundedBank,
                                                           data: TrajectorySet) -> None:
    episodes = evaluate_reward(rewarded, data.successful().trajectories)
    assert all(e.progress.sum() <= 1.0 + 1e-12 for e in episodes)
    assert np.mean([e.stage[-1] == 3 for e in episodes]) > 0.8
    completed = next(e for e in episodes if e.stage[-1] == 3)
    assert completed.progress.sum() == pytest.approx(1.0)
    assert np.all(np.diff(completed.stage) >= 0)


def test_reset_clears_the_state_of_the_chosen_env_only(rewarded: GroundedBank) -> None:
    rng = np.random.default_rng(1)
    columns = len(TwoTimescaleReward(rewarded, num_envs=1).predicates)
    stream = rng.normal(0.0, 0.05, (50, columns))
    pair = TwoTimescaleReward(rewarded, num_envs=2)
    alone = TwoTimescaleReward(rewarded, num_envs=1)
    reference = [alone.step_margins(row[None]) for row in stream]
    for t in range(30):
        pair.step_margins(np.stack([stream[t], stream[t]]))
    pair.reset(np.array([False, True]))
    for t in range(20):
        step = pair.step_margins(np.stack([stream[30 + t], stream[t]]))
        for key in ("reward", "local", "progress", "robustness", "stage"):
            np.testing.assert_allclose(getattr(step, key)[1], getattr(reference[t], key)[0])
            np.testing.assert_allclose(getattr(step, key)[0], getattr(reference[30 + t], key)[0])


def _rows(data: TrajectorySet, plan: list[tuple[int, int]]) -> dict[str, np.ndarray]:
    """One batched signal row: env ``e`` shows step ``t`` of trajectory ``i`` for ``(i, t)``."""
    names = data.trajectories[0].signals
    return {n: np.stack([data.trajectories[i].signals[n][t] for i, t in plan]) for n in names}


def test_saved_state_continues_exactly_after_staggered_resets(rewarded: GroundedBank,
                                                              data: TrajectorySet) -> None:
    envs = 3
    length = min(len(t.signals["object_pos"]) for t in data.trajectories)
    # env e restarts every `period[e]` steps on the next trajectory; env 2 never restarts
    period, episode, clock = [7, 11, length], [0, 1, 2], [0, 0, 0]

    def advance(reward: TwoTimescaleReward) -> list[tuple[int, int]]:
        plan = [(episode[e] % len(data.trajectories), clock[e]) for e in range(envs)]
        done = np.array([clock[e] + 1 == period[e] for e in range(envs)])
        for e in range(envs):
            clock[e], episode[e] = (0, episode[e] + 3) if done[e] else (clock[e] + 1, episode[e])
        return plan

    first = TwoTimescaleReward(rewarded, num_envs=envs, keep_history=True)
    for _ in range(17):
        plan = advance(first)
        first.step(_rows(data, plan))
        first.reset(np.array([c == 0 for c in clock]))
    saved = copy.deepcopy(first.state())
    assert saved["margins"].shape == (int(saved["age"].max()), envs, len(first.predicates))
    assert saved["age"].tolist() == [17 % 7, 17 % 11, 17]
    second = TwoTimescaleReward(rewarded, num_envs=envs, keep_history=True)
    second.step(_rows(data, [(5, 3)] * envs))  # state from elsewhere is replaced entirely
    second.load_state(saved)
    for _ in range(12):
        plan = advance(first)
        a, b = first.step(_rows(data, plan)), second.step(_rows(data, plan))
        for key in ("reward", "local", "progress", "robustness", "stage"):
            np.testing.assert_allclose(getattr(b, key), getattr(a, key), rtol=0, atol=1e-12)
        mask = np.array([c == 0 for c in clock])
        first.reset(mask)
        second.reset(mask)
    assert len(second.state()["margins"]) == 29  # env 2's whole episode, no more


def test_reward_state_errors(rewarded: GroundedBank, filtered: GroundedBank,
                             data: TrajectorySet) -> None:
    plain = TwoTimescaleReward(rewarded, num_envs=2)
    with pytest.raises(GroundingError, match="keep_history=True"):
        plain.state()
    kept = TwoTimescaleReward(rewarded, num_envs=2, keep_history=True)
    kept.step(_rows(data, [(0, 0), (1, 0)]))
    state = kept.state()
    with pytest.raises(GroundingError, match=r"'margins' must have shape \(1, 2,"):
        kept.load_state({**state, "margins": state["margins"][:, :1]})
    with pytest.raises(GroundingError, match="'age' must be integers of shape"):
        kept.load_state({**state, "age": np.array([1.0, 1.0])})
    with pytest.raises(GroundingError, match="frame state 'fresh'"):
        kept.load_state({**state, "frames": {**state["frames"], "fresh": np.zeros(3, bool)}})
    other = build_reward(filtered, data, horizon_rule="smallest")
    assert other.reward is not None and rewarded.reward is not None
    assert other.reward.local != rewarded.reward.local
    with pytest.raises(GroundingError, match="'local' is .* saved for another bank"):
        TwoTimescaleReward(other, num_envs=2, keep_history=True).load_state(state)


def test_local_robustness_is_the_kernels_rolling_smooth_robustness(
        rewarded: GroundedBank, data: TrajectorySet) -> None:
    spec = rewarded.reward
    assert spec is not None
    model = MarginModel.from_artifact(rewarded)
    trajectory = data.trajectories[0]
    margins = model.margins(trajectory)
    formulas = [v2s.parse(rewarded.formula(c).formula, params=rewarded.formula(c).params)
                for c in spec.local]
    semantics = v2s.Boltzmann(beta=spec.beta_bool, beta_bool=spec.beta_bool,
                              beta_temporal=spec.beta_temporal)
    expected = v2s.Bank(formulas, predicates=model.predicates).rolling(
        margins, window=spec.local_horizon, semantics=semantics)
    episode = evaluate_reward(rewarded, [trajectory])[0]
    np.testing.assert_allclose(episode.robustness, expected)
    scales = np.array([spec.scales[c].value for c in spec.local])
    np.testing.assert_allclose(episode.local, np.tanh(expected / scales).mean(axis=1))


def test_raw_signals_and_margins_give_the_same_reward(rewarded: GroundedBank,
                                                      data: TrajectorySet) -> None:
    trajectory = data.trajectories[2]
    model = MarginModel.from_artifact(rewarded)
    by_margins = TwoTimescaleReward(rewarded, num_envs=1)
    by_signals = TwoTimescaleReward(rewarded, num_envs=1)
    for t, row in enumerate(model.margins(trajectory)):
        a = by_margins.step_margins(row[None])
        b = by_signals.step({k: v[t][None] for k, v in trajectory.signals.items()})
        np.testing.assert_allclose(a.reward, b.reward)


def test_weighted_local_reward(filtered: GroundedBank, data: TrajectorySet) -> None:
    base = build_reward(filtered, data, local_horizon=10_000)
    assert base.reward is not None and len(base.reward.local) >= 2
    first, second = base.reward.local[:2]
    weighted = build_reward(filtered, data, local_horizon=10_000, weights={first: 3.0})
    assert weighted.reward is not None and weighted.reward.weights[first] == 3.0
    episode = evaluate_reward(weighted, [data.trajectories[0]])[0]
    spec = weighted.reward
    scales = np.array([spec.scales[c].value for c in spec.local])
    weights = np.array([spec.weights[c] for c in spec.local])
    expected = np.tanh(episode.robustness / scales) @ weights / weights.sum()
    np.testing.assert_allclose(episode.local, expected)
    assert not np.allclose(episode.local, np.tanh(episode.robustness / scales).mean(axis=1))


def test_named_backbone_and_errors(filtered: GroundedBank, data: TrajectorySet) -> None:
    named = build_reward(filtered, data, backbone="pair")
    assert named.reward is not None and named.reward.backbone == "pair"
    assert named.reward.num_stages == 2 and named.reward.backbone_rule == "named by the user"
    with pytest.raises(GroundingError, match="not a nested-sequence"):
        build_reward(filtered, data, backbone="support")
    with pytest.raises(GroundingError, match="not a kept candidate"):
        build_reward(filtered, data, backbone="phi99")
    with pytest.raises(GroundingError, match="H_local = 3"):
        build_reward(filtered, data, local_horizon=3)
    with pytest.raises(GroundingError, match="lambda_progress"):
        build_reward(filtered, data, lambda_progress=-1.0)
    with pytest.raises(GroundingError, match="unknown candidates"):
        build_reward(filtered, data, weights={"nope": 1.0})


STACKCUBE = Path(__file__).resolve().parents[2] / "results/maniskill/stackcube"


def test_backbone_is_the_sequence_the_experts_complete_last() -> None:
    """Sec. 4.6.2: the backbone follows the task's main progression. StackCube keeps two
    3-stage sequences: phi2 (grasp, carry toward cube B, at cube B) has the longer span, phi4
    (on cube B, released, static) is the one a demonstration completes last."""
    bank_path, data_path = STACKCUBE / "grounded_bank.json", STACKCUBE / "experts.h5"
    if not data_path.exists():
        pytest.skip(f"{data_path} is not committed")
    grounded, data = GroundedBank.load(bank_path), TrajectorySet.load(data_path)
    spans = {f.candidate_id: f.span for f in grounded.kept}
    assert spans["phi2"] > spans["phi4"]
    ground = recorded_split(grounded, data).ground.trajectories

    def completion(backbone: str) -> float:
        rewarded = build_reward(grounded, data, backbone=backbone)
        assert rewarded.reward is not None and rewarded.reward.num_stages == 3
        shares = [(np.argmax(e.stage == 3) + 1) / len(e.stage) if np.any(e.stage == 3) else 0.0
                  for e in evaluate_reward(rewarded, ground)]
        return float(np.median(shares))

    assert completion("phi4") > completion("phi2")
    chosen = build_reward(grounded, data).reward
    assert chosen is not None and chosen.backbone == "phi4" and chosen.backbone_rule == BACKBONE_RULE


def test_reward_input_errors(rewarded: GroundedBank, filtered: GroundedBank) -> None:
    reward = TwoTimescaleReward(rewarded, num_envs=2)
    with pytest.raises(GroundingError, match=r"shape \(2, "):
        reward.step_margins(np.zeros((3, len(reward.predicates))))
    with pytest.raises(GroundingError, match="bool array of shape"):
        reward.reset(np.array([1, 0]))
    with pytest.raises(GroundingError, match="no reward definition"):
        TwoTimescaleReward(filtered, num_envs=1)
    with pytest.raises(GroundingError, match="lambda_L"):
        TwoTimescaleReward(rewarded, num_envs=1, lambda_L=float("nan"))


def test_locomotion_reward_is_local_and_weighted_by_the_preset() -> None:
    data = trot_like(count=8, length=150, seed=12)
    bank = {"phi5": "G_[0,H](Trunk_height_stable(trunk))",
            "phi6": "G_[0,H](F_[0,h_c](Contact(front_left)))"}
    grounded = ground_bank(bank, data, bank_name="qwen", dataset_path="s",
                           locomotion_preset=preset("qwen", "trot"))
    rewarded = build_reward(filter_bank(grounded, data, alpha=0.0), data)
    spec = rewarded.reward
    assert spec is not None and spec.backbone is None and spec.num_stages is None
    assert spec.weights == {"phi5": 1.0, "phi6": 0.70}
    assert {s.value for s in spec.scales.values()} == {1.0}
    assert spec.local_horizon == 50 and spec.beta_bool == pytest.approx(10.0)
    episode = evaluate_reward(rewarded, [data.trajectories[0]])[0]
    assert np.all(episode.progress == 0.0) and np.all(np.abs(episode.reward) <= 1.0)


def test_reward_from_margins_equals_the_reward_from_signals(rewarded: GroundedBank,
                                                           data: TrajectorySet) -> None:
    model = MarginModel.from_artifact(rewarded)
    trajectories = data.trajectories[:5]
    from_signals = evaluate_reward(rewarded, trajectories)
    from_margins = evaluate_margins(rewarded, [model.margins(t) for t in trajectories])
    for a, b in zip(from_signals, from_margins, strict=True):
        np.testing.assert_array_equal(a.reward, b.reward)
        np.testing.assert_array_equal(a.robustness, b.robustness)
        np.testing.assert_array_equal(a.stage, b.stage)


def test_a_cap_changes_the_reward_only_where_a_margin_exceeds_it(rewarded: GroundedBank,
                                                                 data: TrajectorySet) -> None:
    # The sign-preserving Boltzmann reductions are weighted means (video2stl.reference), not
    # monotone in each argument, so a lower margin may raise a formula a little; only where
    # the cap bites can the reward change at all.
    model = MarginModel.from_artifact(rewarded)
    margins = [model.margins(t) for t in data.trajectories[:8]]
    column = model.predicates.index("Toward_goal(object)")
    values = np.concatenate([m[:, column] for m in margins])
    plain = evaluate_margins(rewarded, margins)
    for cap, changes in ((float(values.max()), False), (float(np.median(values)), True)):
        capped = [m.copy() for m in margins]
        for m in capped:
            np.minimum(m[:, column], cap, out=m[:, column])
        after = evaluate_margins(rewarded, capped)
        moved = any(not np.array_equal(a.local, b.local) for a, b in zip(plain, after, strict=True))
        assert moved is changes


def test_margins_of_the_wrong_width_name_the_episode(rewarded: GroundedBank) -> None:
    width = len(rewarded.predicates)
    with pytest.raises(GroundingError, match=rf"margins of episode 1 must have shape \(T >= 1, "
                                             rf"{width}\), got \(4, {width + 1}\)"):
        evaluate_margins(rewarded, [np.zeros((3, width)), np.zeros((4, width + 1))])
    assert evaluate_margins(rewarded, []) == []
