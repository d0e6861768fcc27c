"""The Appendix locomotion reward (``tab:gpt_parameters``, ``tab:qwen_parameters``,
``tab:gemini_parameters``): gait-mode hysteresis, per-mode grounding, Gemini's group
aggregation, the GPT/Qwen auxiliary terms and their warm-up gate."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_grounding_synthetic import trot_like

import video2stl as v2s
from video2stl.filtering import filter_bank
from video2stl.grounding import GroundedBank, GroundingError, ground_bank, preset
from video2stl.grounding.locomotion import GEMINI_SWITCH, GPT_SWITCH, GaitModeSwitch
from video2stl.grounding.margins import MarginStream
from video2stl.locomotion_reward import (
    LocomotionReward,
    LocomotionRewardSpec,
    formula_group,
)
from video2stl.reward import build_reward

GPT_BANK = {
    "phi5": "G_[0,H](F_[0,h_c](Contact(front_left) AND Contact(hind_right)))",
    "phi9": "G_[0,H](Trunk_height_stable(trunk)) AND G_[0,H](Trunk_pitch_stable(trunk))",
    "phi7": "G_[0,H](Touchdown(front_left) -> F_[0,h_s](Touchdown(front_right)))",
}
GEMINI_BANK = {
    "phi1": "G_[0,H](Trunk_height_stable(trunk)) AND G_[0,H](Trunk_pitch_stable(trunk))",
    "phi3": "G_[0,H](F_[0,h_c](Touchdown(front_left)))",
    "phi7": "G_[0,H](Torque_within_limit(1) AND Torque_within_limit(2))",
    "phi8": "G_[0,W](Forward_velocity_tracked(trunk))",
}
LENGTH = 120


def _rewarded(bank: dict[str, str], name: str) -> GroundedBank:
    """The reward of ``bank`` with every candidate kept, whatever the pooled filter says on the
    synthetic gait (the terms, not the filter, are under test here)."""
    data = trot_like(count=6, length=LENGTH, seed=21)
    grounded = ground_bank(bank, data, bank_name=name, dataset_path="synthetic",
                           locomotion_preset=preset(name))
    filtered = filter_bank(grounded, data)
    kept = [f.model_copy(update={"filter": f.filter.model_copy(update={"kept": True})})
            if f.filter is not None else f for f in filtered.formulas]
    return build_reward(filtered.model_copy(update={"formulas": kept}), data)


@pytest.fixture(scope="module")
def gpt() -> GroundedBank:
    return _rewarded(GPT_BANK, "gpt")


@pytest.fixture(scope="module")
def gemini() -> GroundedBank:
    return _rewarded(GEMINI_BANK, "gemini")


def _signals(t: int, envs: int, speed: float = 0.8) -> dict[str, np.ndarray]:
    trajectories = trot_like(count=envs, length=LENGTH, seed=4).trajectories
    out = {k: np.stack([tr.signals[k][t % LENGTH] for tr in trajectories])
           for k in trajectories[0].signals}
    out["base_lin_vel"] = out["base_lin_vel"].copy()
    out["base_lin_vel"][:, 0] = speed
    return out


def test_mode_switch_has_the_tables_hysteresis() -> None:
    speeds = [0.0, 0.70, 0.72, 0.66, 0.64, 1.0, 1.55, 1.46, 1.44, 0.6, 2.0, 1.5]
    expected = [0, 0, 1, 1, 0, 1, 2, 2, 1, 0, 2, 2]
    mode = np.zeros(1, dtype=np.int64)
    got = []
    for speed in speeds:
        mode = GPT_SWITCH.next_mode(mode, np.array([speed]))
        got.append(int(mode[0]))
    assert got == expected
    assert GEMINI_SWITCH.modes == ("walk", "trot")
    assert list(GEMINI_SWITCH.next_mode(np.array([1, 1, 0]), np.array([0.66, 0.64, 0.70]))) == [
        1, 0, 0]
    with pytest.raises(GroundingError, match="below its entry speed"):
        GaitModeSwitch(modes=("walk", "trot"), entry=(0.6,), exit=(0.7,))
    with pytest.raises(GroundingError, match="3 gait modes need 2"):
        GaitModeSwitch(modes=("walk", "trot", "bound"), entry=(0.7,), exit=(0.6,))


def test_every_mode_has_its_own_grounding(gpt: GroundedBank, gemini: GroundedBank) -> None:
    spec = LocomotionRewardSpec.from_artifact(gpt)
    assert [m.mode for m in spec.modes] == ["walk", "trot", "bound"]
    phi5 = spec.local_ids.index("phi5")
    assert [m.formulas[phi5].params["h_c"] for m in spec.modes] == [29, 20, 15]
    assert [m.window for m in spec.modes] == [59, 50, 45]
    gem = LocomotionRewardSpec.from_artifact(gemini)
    assert [m.mode for m in gem.modes] == ["walk", "trot"]
    pitch = [next(p.value for r in m.records for p in r.parameters if p.name == "delta_pitch")
             for m in gem.modes]
    assert pitch == pytest.approx([math.radians(8.0), math.radians(7.0)])
    eps = [next(p.value for r in m.records for p in r.parameters if p.name == "eps_x")
           for m in gem.modes]
    assert eps == [0.55, 0.60]
    assert [m.formulas[gem.local_ids.index("phi8")].params["W"] for m in gem.modes] == [30, 24]


def test_mode_follows_the_speed_and_picks_that_modes_robustness(gpt: GroundedBank) -> None:
    reward = LocomotionReward(gpt, num_envs=2)
    monitors = [v2s.RollingMonitor(v2s.Bank(m.formulas, predicates=m.model.predicates),
                                   num_envs=2, window=m.window, semantics=reward.spec.semantics)
                for m in reward.spec.modes]
    streams = [MarginStream(m.model, 2) for m in reward.spec.modes]
    zero = np.zeros((2, 12))
    for t, speed in enumerate([0.3] * 20 + [1.0] * 20 + [1.8] * 20 + [1.5] * 5):
        signals = _signals(t, 2, speed)
        step = reward.step(signals, zero, zero)
        per_mode = [mon.push(s.push(signals)) for mon, s in zip(monitors, streams, strict=True)]
        expected_mode = 0 if t < 20 else 1 if t < 40 else 2
        assert list(step.mode) == [expected_mode] * 2
        assert np.array_equal(step.robustness, per_mode[expected_mode])


def test_gpt_terms_and_the_warm_up_gate(gpt: GroundedBank) -> None:
    reward = LocomotionReward(gpt, num_envs=2)
    assert reward.spec.warmup_steps == 50 and reward.spec.auxiliary is not None
    aux = reward.spec.auxiliary
    rng = np.random.default_rng(0)
    gates = []
    for t in range(70):
        if t == 60:
            reward.reset(np.array([False, True]))
        signals = _signals(t, 2)
        action, prev = rng.normal(size=(2, 12)), rng.normal(size=(2, 12))
        step = reward.step(signals, action, prev)
        gates.append(step.terms["gate"])
        tau = signals["joint_torque"]
        safety = 0.25 * np.tanh(np.min((18.0 - np.abs(tau)) / 18.0, axis=1) / 0.25)
        np.testing.assert_allclose(step.terms["safety"], safety)
        np.testing.assert_allclose(step.terms["effort"], -1e-6 * np.sum(tau**2, axis=1))
        spec = np.tanh(step.robustness) @ reward.spec.weights / reward.spec.weights.sum()
        np.testing.assert_allclose(step.terms["spec"], spec)
        np.testing.assert_allclose(step.terms["stl"],
                                   step.terms["gate"] * spec + safety + step.terms["effort"])
        error = signals["base_lin_vel"][:, :2] - signals["command"][:, :2]
        linear = np.exp(-np.sum(error**2, axis=1) / 0.25)
        angular = np.exp(-(signals["base_ang_vel"][:, 2] - signals["command"][:, 2]) ** 2 / 0.25)
        rate = np.sum((action - prev) ** 2, axis=1)
        np.testing.assert_allclose(step.reward, step.terms["stl"] + aux.linear_tracking * linear
                                   + 0.5 * angular - 0.01 * rate)
    gate = np.stack(gates)
    assert np.all(gate[:50] == 0.0) and np.all(gate[50:60] == 1.0)
    assert np.all(gate[60:, 0] == 1.0) and np.all(gate[60:, 1] == 0.0)


def test_spec_weight_zero_leaves_the_auxiliary_terms_alone(gpt: GroundedBank,
                                                            gemini: GroundedBank) -> None:
    full, ablated = LocomotionReward(gpt, num_envs=2), LocomotionReward(gpt, 2, spec_weight=0.0)
    assert ablated.spec.auxiliary is not None and ablated.spec.auxiliary.spec_weight == 0.0
    rng = np.random.default_rng(4)
    for t in range(60):
        signals = _signals(t, 2)
        action, prev = rng.normal(size=(2, 12)), rng.normal(size=(2, 12))
        a, b = full.step(signals, action, prev), ablated.step(signals, action, prev)
        np.testing.assert_allclose(b.terms["spec"], a.terms["spec"])
        np.testing.assert_allclose(b.terms["stl"], a.terms["safety"] + a.terms["effort"])
        np.testing.assert_allclose(b.reward, a.reward - a.terms["gate"] * a.terms["spec"])
    assert np.any(a.terms["gate"] * a.terms["spec"] != 0.0)
    with pytest.raises(GroundingError, match="needs a preset with the GPT-5.6 / Qwen"):
        LocomotionReward(gemini, num_envs=1, spec_weight=0.0)
    with pytest.raises(GroundingError, match="spec_weight must be finite and >= 0"):
        LocomotionReward(gpt, num_envs=1, spec_weight=-1.0)


def test_gemini_groups_aggregate_by_soft_min(gemini: GroundedBank) -> None:
    reward = LocomotionReward(gemini, num_envs=3)
    spec = reward.spec
    assert spec.auxiliary is None and spec.group_beta == 0.5
    groups = {g.name: g for g in spec.groups or []}
    assert [spec.local_ids[i] for i in groups["safety"].members] == ["phi7"]
    assert [spec.local_ids[i] for i in groups["tracking"].members] == ["phi8"]
    assert sorted(spec.local_ids[i] for i in groups["pattern"].members) == ["phi1", "phi3"]
    assert groups["pattern"].weights == (1.1, 1.2) and groups["safety"].weights == (1.0, 1.0)
    zero = np.zeros((3, 12))
    for t in range(40):
        step = reward.step(_signals(t, 3, speed=0.3 if t < 20 else 1.0), zero, zero)
        mode = step.mode
        total = np.zeros(3)
        for name, group in groups.items():
            rho_g = np.asarray(v2s.smin_sp(step.robustness[:, list(group.members)], 0.5))
            np.testing.assert_allclose(step.terms[f"group_{name}"], rho_g)
            total += np.asarray(group.weights)[mode] * np.tanh(rho_g)
        np.testing.assert_allclose(step.reward, total)
    assert list(mode) == [1, 1, 1]


def test_formula_groups_and_spec_errors(gpt: GroundedBank) -> None:
    assert formula_group(["Torque_within_limit(3)"]) == "safety"
    assert formula_group(["Yaw_rate_tracked(trunk)", "Forward_velocity_tracked(trunk)"]) == \
        "tracking"
    assert formula_group(["Torque_within_limit(3)", "Contact(front_left)"]) == "pattern"
    with pytest.raises(GroundingError, match="no reward definition"):
        LocomotionRewardSpec.from_artifact(gpt.model_copy(update={"reward": None}))
    with pytest.raises(GroundingError, match="speed_source"):
        LocomotionRewardSpec.from_artifact(gpt, speed_source="gps")  # type: ignore[arg-type]
    with pytest.raises(GroundingError, match=r"\[2, A\]"):
        LocomotionReward(gpt, num_envs=2).step(_signals(0, 2), np.zeros((2, 12)),
                                               np.zeros((2, 6)))
