"""The kernel's online monitors against the reference (issue 2; paper Sec. 4.6.1 and 4.6.2).

``RollingMonitor.push`` must equal the reference rolling-window robustness of each env's stream
since its last reset; ``PrefixMonitor.step`` must pay ``(b_t - b_{t-1}) / K`` with ``b_t`` the
brute-force furthest valid prefix of the reference, per env, across masked resets.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import video2stl as v2s
from video2stl import reference as ref
from video2stl.reference import Tree
from video2stl.testing import strategies as v2st

SEMANTICS = st.one_of(
    st.just("hard"),
    st.builds(v2s.Boltzmann, beta=st.sampled_from([0.5, 10.0])),
    st.builds(v2s.Boltzmann, beta=st.just(1.0), beta_bool=st.just(3.0), beta_temporal=st.just(0.4)),
)


@st.composite
def streams(
    draw: st.DrawFn,
    num_preds: int,
    max_envs: int = 3,
    max_steps: int = 24,
    allow_infinity: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """A stream of margins [S, B, P] and a reset mask [S, B] applied before each step."""
    envs = draw(st.integers(1, max_envs))
    steps = draw(st.integers(1, max_steps))
    margins = draw(v2st.margin_arrays((steps, envs, num_preds), allow_infinity=allow_infinity))
    rarely = st.sampled_from([False, False, False, True])
    resets = draw(
        st.lists(st.lists(rarely, min_size=envs, max_size=envs), min_size=steps, max_size=steps)
    )
    return margins, np.array(resets, dtype=bool).reshape(steps, envs)


def segments_since_reset(
    margins: np.ndarray, resets: np.ndarray, env: int, step: int
) -> np.ndarray:
    """The samples env ``env`` has seen since its last reset, up to and including ``step``."""
    start = 0
    for s in range(step + 1):
        if resets[s, env]:
            start = s
    return margins[start : step + 1, env]


# --- RollingMonitor --------------------------------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(
    trees=st.lists(v2st.formula_trees(max_leaves=5, max_bound=5), min_size=1, max_size=3),
    window=st.integers(0, 7),
    semantics=SEMANTICS,
    data=st.data(),
)
def test_rolling_monitor_matches_reference_across_resets(
    trees: list[Tree], window: int, semantics: str | v2s.Boltzmann, data: st.DataObject
) -> None:
    bank = v2s.Bank([v2st.render(t) for t in trees])
    margins, resets = data.draw(streams(len(bank.predicates)))
    steps, envs, _ = margins.shape
    monitor = v2s.RollingMonitor(bank, num_envs=envs, window=window, semantics=semantics)
    for step in range(steps):
        if resets[step].any():
            monitor.reset(mask=resets[step])
        out = monitor.push(margins[step])
        assert out.shape == (envs, len(trees))
        assert out.dtype == np.float64
        for env in range(envs):
            seen = segments_since_reset(margins, resets, env, step)
            expected = [ref.rolling(t, seen, bank.predicates, window, semantics)[-1] for t in trees]
            np.testing.assert_allclose(out[env], expected, rtol=1e-9, atol=1e-300)
            np.testing.assert_array_equal(out[env] >= 0, np.array(expected) >= 0)


@settings(max_examples=30, deadline=None)
@given(
    trees=st.lists(v2st.formula_trees(max_leaves=5, max_bound=6), min_size=1, max_size=3),
    window=st.integers(0, 9),
    semantics=SEMANTICS,
    data=st.data(),
)
def test_rolling_monitor_and_bank_rolling_match_the_reference_on_the_same_stream(
    trees: list[Tree], window: int, semantics: str | v2s.Boltzmann, data: st.DataObject
) -> None:
    bank = v2s.Bank([v2st.render(t) for t in trees])
    envs = data.draw(st.integers(1, 4))
    steps = data.draw(st.integers(1, 40))
    x = data.draw(v2st.margin_arrays((envs, steps, len(bank.predicates)), allow_infinity=True))
    monitor = v2s.RollingMonitor(bank, num_envs=envs, window=window, semantics=semantics)
    pushed = np.stack([monitor.push(x[:, t]) for t in range(steps)], axis=1)
    expected = np.stack(
        [
            np.stack([ref.rolling(t, x[env], bank.predicates, window, semantics) for t in trees], axis=-1)
            for env in range(envs)
        ]
    )
    for kernel in (pushed, bank.rolling(x, window=window, semantics=semantics)):
        np.testing.assert_allclose(kernel, expected, rtol=1e-9, atol=1e-300)
        np.testing.assert_array_equal(kernel >= 0, expected >= 0)


def test_rolling_monitor_ring_buffer_wraps_many_times() -> None:
    rng = np.random.default_rng(23)
    bank = v2s.Bank(["F_[0,3](a AND G_[1,2](b))", "G_[0,5](a -> F_[2,4](b))"])
    x = rng.normal(size=(3, 200, 2))
    for window in (0, 1, 4, 9):
        monitor = v2s.RollingMonitor(bank, num_envs=3, window=window)
        pushed = np.stack([monitor.push(x[:, t]) for t in range(200)], axis=1)
        for env in range(3):
            for f, formula in enumerate(bank.formulas):
                np.testing.assert_array_equal(
                    pushed[env, :, f], ref.rolling(formula.tree(), x[env], bank.predicates, window)
                )


def test_rolling_monitor_reset_all_and_masked() -> None:
    bank = v2s.Bank(["F_[0,2](a)"])
    monitor = v2s.RollingMonitor(bank, num_envs=2, window=2)
    # window 2, F_[0,2] a = max of the whole trailing window
    assert monitor.push(np.array([[5.0], [7.0]]))[:, 0].tolist() == [5, 7]
    assert monitor.push(np.array([[1.0], [1.0]]))[:, 0].tolist() == [5, 7]
    monitor.reset(mask=np.array([False, True]))
    assert monitor.push(np.array([[0.0], [-3.0]]))[:, 0].tolist() == [5, -3]
    monitor.reset()
    assert monitor.push(np.array([[-1.0], [-2.0]]))[:, 0].tolist() == [-1, -2]
    # the window has slid past the first sample: max(1, 0, -1) = 1 for env 0 without reset
    monitor = v2s.RollingMonitor(bank, num_envs=1, window=2)
    outs = [monitor.push(np.array([[v]]))[0, 0] for v in (5.0, 1.0, 0.0, -1.0)]
    assert outs == [5, 5, 5, 1]


def test_rolling_monitor_accepts_float32_and_non_contiguous_rows() -> None:
    bank = v2s.Bank(["F_[0,3](a AND G_[0,1](b))", "G_[0,2](a OR NOT b)"])
    rng = np.random.default_rng(29)
    x = rng.normal(size=(12, 4, 2))
    wide = np.zeros((12, 4, 4))
    wide[:, :, ::2] = x
    x32 = x.astype(np.float32)
    contiguous, f32, strided, transposed = (
        v2s.RollingMonitor(bank, num_envs=4, window=5) for _ in range(4)
    )
    pushed_f32 = []
    for t in range(12):
        expected = contiguous.push(x[t])
        view = wide[t, :, ::2]
        assert not view.flags.c_contiguous
        np.testing.assert_array_equal(strided.push(view), expected)
        fortran = np.asfortranarray(x[t])
        assert not fortran.flags.c_contiguous
        np.testing.assert_array_equal(transposed.push(fortran), expected)
        pushed_f32.append(f32.push(x32[t]))
    rolled = bank.rolling(np.moveaxis(x32.astype(np.float64), 0, 1), window=5)
    np.testing.assert_array_equal(np.stack(pushed_f32, axis=1), rolled)


# --- PrefixMonitor -----------------------------------------------------------------------------

BACKBONES = v2st.backbone_trees(max_stages=3, max_bound=6, allow_lower=True, allow_terminal_g=True)


@settings(max_examples=150, deadline=None)
@given(tree=BACKBONES, data=st.data())
def test_prefix_monitor_matches_brute_force_across_resets(tree: Tree, data: st.DataObject) -> None:
    f = v2s.parse(v2st.render(tree))
    predicates = [ref.atom_text(a) for a in v2st.DEFAULT_ATOMS]
    margins, resets = data.draw(streams(len(predicates), max_envs=3, max_steps=30))
    steps, envs, _ = margins.shape
    monitor = v2s.PrefixMonitor.from_formula(f, num_envs=envs, predicates=predicates)
    assert monitor.num_stages == _count_stages(tree)
    for step in range(steps):
        if resets[step].any():
            monitor.reset(mask=resets[step])
        reward = monitor.step(margins[step])
        assert reward.shape == (envs,)
        assert reward.dtype == np.float64
        for env in range(envs):
            seen = segments_since_reset(margins, resets, env, step)
            expected_stages = ref.prefix_stages(tree, seen, predicates)
            expected_reward = ref.prefix_progress(tree, seen, predicates)[-1]
            assert int(monitor.stage[env]) == int(expected_stages[-1]), (env, step)
            assert reward[env] == pytest.approx(expected_reward, abs=1e-15), (env, step)


def _count_stages(tree: Tree) -> int:
    count, node = 1, tree[3]
    while isinstance(node, tuple) and node[0] == "and":
        count += 1
        operands = node[1]
        assert isinstance(operands, tuple)
        node = operands[1][3]
    return count


def run_prefix(
    text: str, a: Sequence[float], b: Sequence[float], c: Sequence[float] | None = None
) -> tuple[list[int], list[float]]:
    predicates = ["a", "b", "c"]
    cols = [a, b, c if c is not None else [0.0] * len(a)]
    x = np.array(cols, dtype=np.float64).T
    monitor = v2s.PrefixMonitor.from_formula(v2s.parse(text), num_envs=1, predicates=predicates)
    stages, rewards = [], []
    for row in x:
        rewards.append(float(monitor.step(row[None, :])[0]))
        stages.append(int(monitor.stage[0]))
    expected = ref.prefix_stages(v2s.parse(text), x, predicates)
    assert stages == [int(s) for s in expected], "kernel differs from the reference"
    return stages, rewards


def test_prefix_golden_missed_window() -> None:
    # hand-computed in test_reference.py
    stages, rewards = run_prefix(
        "F_[0,4](a AND F_[0,2](b))", [-1, -1, 1, -1, -1, 1, -1, -1], [1, -1, -1, -1, -1, -1, -1, 1]
    )
    assert stages == [0, 0, 1, 1, 1, 1, 1, 1]
    assert rewards == [0, 0, 0.5, 0, 0, 0, 0, 0]


def test_prefix_golden_later_witness() -> None:
    stages, rewards = run_prefix(
        "F_[0,4](a AND F_[0,1](b))", [1, -1, -1, 1, -1, -1], [-1, -1, -1, -1, 1, -1]
    )
    assert stages == [1, 1, 1, 1, 2, 2]
    assert rewards == [0.5, 0, 0, 0, 0.5, 0]


def test_prefix_golden_same_step() -> None:
    stages, rewards = run_prefix("F_[0,3](a AND F_[0,2](b))", [-1, 1, -1], [-1, 1, -1])
    assert stages == [0, 2, 2]
    assert rewards == [0, 1.0, 0]


def test_prefix_golden_lower_bounds() -> None:
    stages, _ = run_prefix(
        "F_[0,3](a AND F_[2,3](b))", [1, -1, -1, -1, -1, -1], [1, 1, -1, 1, -1, -1]
    )
    assert stages == [1, 1, 1, 2, 2, 2]
    stages, rewards = run_prefix("F_[2,4](a)", [1, 1, -1, 1, 1, 1], [0] * 6)
    assert stages == [0, 0, 0, 1, 1, 1]
    assert rewards == [0, 0, 0, 1.0, 0, 0]


def test_prefix_golden_lower_bound_needs_an_older_witness() -> None:
    # F_[0,6](a AND F_[3,4](b)): a holds at 0 and 2; b holds at 3 only. The newest witness
    # (t1 = 2) opens [5, 6], too late; the older one (t1 = 0) opens [3, 4], which contains 3.
    stages, _ = run_prefix(
        "F_[0,6](a AND F_[3,4](b))", [1, -1, 1, -1, -1, -1, -1], [-1, -1, -1, 1, -1, -1, -1]
    )
    assert stages == [1, 1, 1, 2, 2, 2, 2]


def test_prefix_golden_terminal_hold() -> None:
    a = [1, -1, -1, -1, -1, -1, -1, -1]
    stages, rewards = run_prefix(
        "F_[0,3](a AND F_[0,2](G_[0,2](b)))", a, [-1, 1, 1, 1, -1, -1, -1, -1]
    )
    assert stages == [1, 1, 1, 2, 2, 2, 2, 2]
    assert rewards == [0.5, 0, 0, 0.5, 0, 0, 0, 0]
    stages, _ = run_prefix("F_[0,3](a AND F_[0,2](G_[0,2](b)))", a, [-1, -1, -1, 1, 1, 1, 1, 1])
    assert stages == [1] * 8


def test_prefix_zero_width_stage_is_its_own_stage() -> None:
    """K counts the levels of F nesting (paper Sec. 4.6.2: the stages and their bounds come from
    the grounded formula), so a grounded bound h = 0 keeps its stage: F_[0,3](a AND F_[0,0](b))
    has K = 2; a alone at t = 0 earns 1/2, and a with b at the same step (t = 1) the other 1/2."""
    f = v2s.parse("F_[0,3](a AND F_[0,0](b))")
    assert v2s.PrefixMonitor.from_formula(f, num_envs=1, predicates=["a", "b", "c"]).num_stages == 2
    stages, rewards = run_prefix(str(f), [1, 1, -1], [-1, 1, -1])
    assert stages == [1, 2, 2]
    assert rewards == [0.5, 0.5, 0]


def test_prefix_golden_conjunction_stage_in_any_order() -> None:
    stages, _ = run_prefix(
        "F_[0,3](F_[0,1](b) AND a AND c)", [1, 1, -1, -1], [-1, -1, 1, -1], [-1, 0, -1, -1]
    )
    assert stages == [0, 1, 2, 2]


def test_prefix_monitor_accepts_float32_and_non_contiguous_rows() -> None:
    f = v2s.parse("F_[0,8](a AND F_[0,3](b AND F_[1,4](c)))")
    rng = np.random.default_rng(43)
    x = rng.normal(0.2, 1.0, size=(20, 5, 3))
    wide = np.zeros((20, 5, 6))
    wide[:, :, ::2] = x
    x32 = x.astype(np.float32)
    contiguous, strided, fortran, f32, f32_ref = (
        v2s.PrefixMonitor.from_formula(f, num_envs=5, predicates=["a", "b", "c"]) for _ in range(5)
    )
    for t in range(20):
        expected = contiguous.step(x[t])
        np.testing.assert_array_equal(strided.step(wide[t, :, ::2]), expected)
        np.testing.assert_array_equal(fortran.step(np.asfortranarray(x[t])), expected)
        np.testing.assert_array_equal(f32.step(x32[t]), f32_ref.step(x32[t].astype(np.float64)))
        np.testing.assert_array_equal(strided.stage, contiguous.stage)
        np.testing.assert_array_equal(fortran.stage, contiguous.stage)


def test_prefix_rewards_sum_to_at_most_one_per_episode() -> None:
    rng = np.random.default_rng(31)
    f = v2s.parse("F_[0,30](a AND F_[0,8](b AND F_[0,8](c)))")
    monitor = v2s.PrefixMonitor.from_formula(f, num_envs=64, predicates=["a", "b", "c"])
    assert monitor.num_stages == 3
    total = np.zeros(64)
    for _ in range(60):
        reward = monitor.step(rng.normal(size=(64, 3)))
        assert ((reward >= 0) & (reward <= 1)).all()
        total += reward
    assert (total <= 1 + 1e-12).all()
    np.testing.assert_allclose(total, monitor.stage / 3, rtol=0, atol=1e-12)
    assert (monitor.stage == 3).any()


def test_prefix_reset_starts_chosen_envs_over() -> None:
    f = v2s.parse("F_[0,1](a)")
    monitor = v2s.PrefixMonitor.from_formula(f, num_envs=2, predicates=["a"])
    assert monitor.step(np.array([[1.0], [-1.0]])).tolist() == [1.0, 0.0]
    assert monitor.step(np.array([[1.0], [-1.0]])).tolist() == [0.0, 0.0]
    # env 1's window [0, 1] has passed; after a reset it is open again
    assert monitor.step(np.array([[1.0], [1.0]])).tolist() == [0.0, 0.0]
    monitor.reset(mask=np.array([False, True]))
    assert monitor.step(np.array([[1.0], [1.0]])).tolist() == [0.0, 1.0]
    assert monitor.stage.tolist() == [1, 1]
    monitor.reset()
    assert monitor.stage.tolist() == [0, 0]
    assert monitor.step(np.array([[1.0], [-math.inf]])).tolist() == [1.0, 0.0]


def test_rolling_with_a_window_longer_than_the_trace_equals_the_whole_prefix() -> None:
    bank = v2s.Bank(["F_[0,3](a AND G_[1,2](b))", "G_[0,5](a) -> F_[2,4](b)"])
    x = np.random.default_rng(3).normal(size=(2, 12, 2))
    whole = bank.rolling(x, window=11)
    np.testing.assert_array_equal(bank.rolling(x, window=2**40), whole)
    np.testing.assert_array_equal(whole, np.stack([bank.robustness(x[:, : t + 1])[:, 0] for t in range(12)], axis=1))
