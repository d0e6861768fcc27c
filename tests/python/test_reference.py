"""The pure-numpy reference semantics (video2stl.reference) against hand-computed golden cases.

Trees are built by hand so these tests need no kernel. Every expected array below is worked out
in the comment above it from the definitions in issue 2 and the paper (Sec. 3.2, 4.5, 4.6).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from video2stl import reference as ref
from video2stl.reference import Tree
from video2stl.testing import strategies as v2st
from video2stl.testing.rtamt_oracle import rtamt_robustness

INF = math.inf
LN2 = math.log(2.0)  # with beta = ln 2 the Boltzmann weights exp(+-beta z) are powers of two
LN4 = math.log(4.0)

A: Tree = ("pred", "a", ())
B: Tree = ("pred", "b", ())
C: Tree = ("pred", "c", ())
PREDS = ["a", "b", "c"]

# columns a, b, c over T = 5
X = np.array(
    [
        [1.0, -1.0, 0.0],
        [-2.0, 4.0, 0.0],
        [3.0, -3.0, -4.0],
        [0.0, 2.0, 1.0],
        [-1.0, -5.0, 2.0],
    ]
)


@dataclass(frozen=True)
class Smooth:
    """A stand-in for video2stl.Boltzmann: the reference only reads the two temperatures."""

    beta_bool: float
    beta_temporal: float


def hard(tree: Tree, x: np.ndarray = X, preds: list[str] = PREDS) -> np.ndarray:
    return ref.robustness(tree, x, preds)


def test_atom_is_its_column() -> None:
    np.testing.assert_array_equal(hard(A), [1, -2, 3, 0, -1])


def test_not_negates() -> None:
    # -a = [-1, 2, -3, -0, 1]
    np.testing.assert_array_equal(hard(("not", A)), [-1, 2, -3, 0, 1])


def test_and_is_min_or_is_max() -> None:
    # a = [1,-2,3,0,-1], b = [-1,4,-3,2,-5]
    # min: [-1,-2,-3,0,-5]; max: [1,4,3,2,-1]
    np.testing.assert_array_equal(hard(("and", (A, B))), [-1, -2, -3, 0, -5])
    np.testing.assert_array_equal(hard(("or", (A, B))), [1, 4, 3, 2, -1])


def test_nary_and_chain() -> None:
    # c = [0,0,-4,1,2]; min(a,b,c) = [-1,-2,-4,0,-5]
    np.testing.assert_array_equal(hard(("and", (A, B, C))), [-1, -2, -4, 0, -5])


def test_implies_is_max_of_negated_left_and_right() -> None:
    # -a = [-1,2,-3,0,1], b = [-1,4,-3,2,-5] -> max = [-1,4,-3,2,1]
    np.testing.assert_array_equal(hard(("implies", A, B)), [-1, 4, -3, 2, 1])


def test_eventually_clips_at_trace_end() -> None:
    # F_[0,2] a: max(a[0..2])=3, max(a[1..3])=3, max(a[2..4])=3, max(a[3..4])=0, max(a[4])=-1
    np.testing.assert_array_equal(hard(("F", 0, 2, A)), [3, 3, 3, 0, -1])


def test_always_clips_at_trace_end() -> None:
    # G_[0,2] a: min(1,-2,3)=-2, min(-2,3,0)=-2, min(3,0,-1)=-1, min(0,-1)=-1, min(-1)=-1
    np.testing.assert_array_equal(hard(("G", 0, 2, A)), [-2, -2, -1, -1, -1])


def test_eventually_with_lower_bound_and_empty_window() -> None:
    # F_[1,3] b: max(b1..b3)=4, max(b2..b4)=2, max(b3..b4)=2, max(b4)=-5, t=4: [5,4] empty -> -inf
    np.testing.assert_array_equal(hard(("F", 1, 3, B)), [4, 2, 2, -5, -INF])


def test_always_with_lower_bound_and_empty_window() -> None:
    # G_[2,4] b: min(b2..b4)=-5, min(b3..b4)=-5, min(b4)=-5, then [5,..] and [6,..] empty -> +inf
    np.testing.assert_array_equal(hard(("G", 2, 4, B)), [-5, -5, -5, INF, INF])


def test_operands_of_different_depth() -> None:
    # F_[0,1] b = [4,4,2,2,-5]; a AND that = min([1,-2,3,0,-1], [4,4,2,2,-5]) = [1,-2,2,0,-5]
    np.testing.assert_array_equal(hard(("and", (A, ("F", 0, 1, B)))), [1, -2, 2, 0, -5])


def test_nested_always_of_implication() -> None:
    # F_[0,1] b = [4,4,2,2,-5]; a -> F_[0,1] b = max(-a, .) = max([-1,2,-3,0,1], .) = [4,4,2,2,1]
    # G_[0,3]: min(4,4,2,2)=2, min(4,2,2,1)=1, min(2,2,1)=1, min(2,1)=1, min(1)=1
    tree: Tree = ("G", 0, 3, ("implies", A, ("F", 0, 1, B)))
    np.testing.assert_array_equal(hard(tree), [2, 1, 1, 1, 1])


def test_trace_shorter_than_span() -> None:
    # T = 2 < span 6 of F_[4,6] a: every window is empty -> -inf; G_[0,6] a = min of the rest
    x = X[:2]
    np.testing.assert_array_equal(hard(("F", 4, 6, A), x), [-INF, -INF])
    np.testing.assert_array_equal(hard(("G", 0, 6, A), x), [-2, -2])


def test_single_sample_trace() -> None:
    # T = 1: F_[0,3] a = a0 = 1; F_[1,3] a has an empty window; G_[1,1] a too (+inf)
    x = X[:1]
    np.testing.assert_array_equal(hard(("F", 0, 3, A), x), [1])
    np.testing.assert_array_equal(hard(("F", 1, 3, A), x), [-INF])
    np.testing.assert_array_equal(hard(("G", 1, 1, A), x), [INF])


def test_symbolic_bounds_resolve_through_params() -> None:
    np.testing.assert_array_equal(
        ref.robustness(("F", 0, "H", A), X, PREDS, params={"H": 2}), [3, 3, 3, 0, -1]
    )


def test_atoms_with_arguments_use_canonical_text() -> None:
    near: Tree = ("pred", "Near", ("effector", "object"))
    x = np.array([[0.5], [-0.5]])
    np.testing.assert_array_equal(ref.robustness(near, x, ["Near(effector,object)"]), [0.5, -0.5])
    assert ref.atom_text(("pred", "Cell", ("grid", 3))) == "Cell(grid,3)"


# --- rolling window (paper Sec. 4.6.1) ---


def test_rolling_evaluates_at_first_sample_of_trailing_window() -> None:
    # window 1, F_[0,2] a: trailing windows [1], [1,-2], [-2,3], [3,0], [0,-1]; F over each = max
    np.testing.assert_array_equal(ref.rolling(("F", 0, 2, A), X, PREDS, window=1), [1, 1, 3, 3, 0])


def test_rolling_with_lower_bound_clips_at_current_step() -> None:
    # window 2, G_[1,1] a = a at (first + 1) if that is <= t:
    # t0: [a0] -> empty -> +inf; t1: a1=-2; t2: a1=-2; t3: window a1..a3 -> a2=3; t4: a2..a4 -> a3=0
    np.testing.assert_array_equal(
        ref.rolling(("G", 1, 1, A), X, PREDS, window=2), [INF, -2, -2, 3, 0]
    )


def test_rolling_window_zero_sees_one_sample() -> None:
    np.testing.assert_array_equal(ref.rolling(("F", 0, 2, A), X, PREDS, window=0), X[:, 0])
    np.testing.assert_array_equal(ref.rolling(("F", 1, 2, A), X, PREDS, window=0), [-INF] * 5)


def test_rolling_window_longer_than_trace_matches_robustness_at_zero() -> None:
    tree: Tree = ("F", 0, 3, ("and", (A, B)))
    rolled = ref.rolling(tree, X, PREDS, window=100)
    for t in range(X.shape[0]):
        assert rolled[t] == ref.robustness(tree, X[: t + 1], PREDS)[0]


# --- sign-preserving smooth reductions (paper Sec. 4.5) ---


@pytest.mark.parametrize(
    ("z", "expected"),
    [
        # min 1 > 0: all coordinates, weights 2^-1, 2^-2: (0.5*1 + 0.25*2) / 0.75 = 4/3
        ([1.0, 2.0], 4.0 / 3.0),
        # min -2 < 0: negatives only, weights 2^1, 2^2: (2*-1 + 4*-2) / 6 = -5/3
        ([-1.0, -2.0, 3.0], -5.0 / 3.0),
        # min == 0 -> exactly 0
        ([0.0, 5.0, 7.0], 0.0),
        # the only negative coordinate
        ([0.0, -1.0], -1.0),
        # weights 2^-1, 2^-2, 2^-3: (0.5 + 0.5 + 0.375) / 0.875 = 11/7
        ([1.0, 2.0, 3.0], 11.0 / 7.0),
    ],
)
def test_smin_sp_golden(z: list[float], expected: float) -> None:
    assert float(ref.smin_sp(np.array(z), LN2)) == pytest.approx(expected, rel=1e-14, abs=0)


@pytest.mark.parametrize(
    ("z", "expected"),
    [
        # max 2 > 0: positives, weights 2^1, 2^2: (2 + 8) / 6 = 5/3
        ([1.0, 2.0], 5.0 / 3.0),
        # max -1 < 0: all, weights 2^-1, 2^-2: (-0.5 - 0.5) / 0.75 = -4/3
        ([-1.0, -2.0], -4.0 / 3.0),
        ([-3.0, 0.0], 0.0),
        # positives only: {2}
        ([2.0, -3.0], 2.0),
    ],
)
def test_smax_sp_golden(z: list[float], expected: float) -> None:
    assert float(ref.smax_sp(np.array(z), LN2)) == pytest.approx(expected, rel=1e-14, abs=0)


@pytest.mark.parametrize(
    ("z", "smin", "smax"),
    [
        ([-INF, 1.0], -INF, 1.0),
        # +inf has zero weight in the all-positive smin: (0.5*1 + 0.25*2)/0.75 = 4/3
        ([INF, 1.0, 2.0], 4.0 / 3.0, INF),
        ([INF, INF], INF, INF),
        ([-INF, -INF], -INF, -INF),
        ([INF, -1.0], -1.0, INF),
        # -inf has zero weight in the all-negative smax: -4/3 as above
        ([-INF, -1.0, -2.0], -INF, -4.0 / 3.0),
        ([-INF, INF], -INF, INF),
    ],
)
def test_smooth_infinity_rules(z: list[float], smin: float, smax: float) -> None:
    assert float(ref.smin_sp(np.array(z), LN2)) == pytest.approx(smin, rel=1e-14)
    assert float(ref.smax_sp(np.array(z), LN2)) == pytest.approx(smax, rel=1e-14)


def test_smooth_large_magnitudes_do_not_overflow() -> None:
    with np.errstate(all="raise"):
        assert float(ref.smin_sp(np.array([1e6, -1e6, 5.0]), 100.0)) == -1e6
        assert float(ref.smin_sp(np.array([1e6, 1e6 + 1.0]), 100.0)) == pytest.approx(1e6)
        assert float(ref.smax_sp(np.array([-1e6, -1e6 + 1.0]), 100.0)) == pytest.approx(-1e6 + 1)
        assert float(ref.smax_sp(np.array([-1e6, 1e6]), 100.0)) == 1e6


def test_smooth_reduces_along_axis() -> None:
    z = np.array([[1.0, -1.0], [2.0, -2.0]])
    # axis 0: columns (1,2) -> 4/3 and (-1,-2) -> -5/3
    np.testing.assert_allclose(ref.smin_sp(z, LN2, axis=0), [4 / 3, -5 / 3], rtol=1e-14)
    # axis -1: rows (1,-1) -> -1 and (2,-2) -> -2
    np.testing.assert_allclose(ref.smin_sp(z, LN2), [-1.0, -2.0], rtol=1e-14)


def test_smooth_empty_reduction_is_identity() -> None:
    assert float(ref.smin_sp(np.empty(0), 1.0)) == INF
    assert float(ref.smax_sp(np.empty(0), 1.0)) == -INF


def test_smooth_and_uses_beta_bool_and_one_reduction_per_chain() -> None:
    # a AND b AND c at one sample (1, 2, 3), beta_bool = ln 2: 11/7 (one reduction), not
    # smin(smin(1,2),3); beta_temporal = ln 4 must not be used here.
    x = np.array([[1.0, 2.0, 3.0]])
    out = ref.robustness(("and", (A, B, C)), x, PREDS, Smooth(LN2, LN4))
    assert out[0] == pytest.approx(11.0 / 7.0, rel=1e-14)


def test_smooth_eventually_uses_beta_temporal() -> None:
    # a = [1, 2], b = a, so a AND b is exact (smin of equal values); F_[0,1] with ln 4:
    # weights 4^1, 4^2: (4*1 + 16*2) / 20 = 1.8 at t0; t1 window [2] -> 2
    x = np.array([[1.0, 1.0, 0.0], [2.0, 2.0, 0.0]])
    out = ref.robustness(("F", 0, 1, ("and", (A, B))), x, PREDS, Smooth(LN2, LN4))
    np.testing.assert_allclose(out, [1.8, 2.0], rtol=1e-14)


def test_smooth_always_window() -> None:
    # G_[0,2] a with ln 2 on a = [1, -2, 3]: t0 negatives {-2} -> -2; t1 (-2, 3) -> -2;
    # t2 window [3] -> 3
    x = np.array([[1.0, 0, 0], [-2.0, 0, 0], [3.0, 0, 0]])
    out = ref.robustness(("G", 0, 2, A), x, PREDS, Smooth(LN2, LN2))
    np.testing.assert_allclose(out, [-2.0, -2.0, 3.0], rtol=1e-14)


def test_smooth_implies_is_smax_of_negated_left() -> None:
    # (a, b) = (1, 2): smax(-1, 2) = 2; (-1, -2): smax(1, -2) = 1;
    # (1, -2): smax(-1, -2) over all, weights 2^-1, 2^-2 -> -4/3
    x = np.array([[1.0, 2.0, 0.0], [-1.0, -2.0, 0.0], [1.0, -2.0, 0.0]])
    out = ref.robustness(("implies", A, B), x, PREDS, Smooth(LN2, LN2))
    np.testing.assert_allclose(out, [2.0, 1.0, -4.0 / 3.0], rtol=1e-14)


def test_smooth_empty_window_matches_hard_infinities() -> None:
    out = ref.robustness(("F", 1, 3, B), X, PREDS, Smooth(1.0, 1.0))
    assert out[-1] == -INF
    out = ref.robustness(("G", 2, 4, B), X, PREDS, Smooth(1.0, 1.0))
    assert list(out[-2:]) == [INF, INF]


# --- causal prefix progress (paper Sec. 4.6.2) ---


def prefix(tree: Tree, a: Sequence[float], b: Sequence[float]) -> tuple[list[int], list[float]]:
    x = np.column_stack([a, b])
    stages = ref.prefix_stages(tree, x, ["a", "b"])
    rewards = ref.prefix_progress(tree, x, ["a", "b"])
    return [int(s) for s in stages], [float(r) for r in rewards]


def test_prefix_stage_two_missed_window() -> None:
    # F_[0,4](a AND F_[0,2] b): a holds at 2 (and at 5, too late for [0,4]); b must hold in [2,4]
    # but holds only at 0 and 7 -> b_t = 0,0,1,1,1,1,1,1
    tree: Tree = ("F", 0, 4, ("and", (A, ("F", 0, 2, B))))
    stages, rewards = prefix(tree, [-1, -1, 1, -1, -1, 1, -1, -1], [1, -1, -1, -1, -1, -1, -1, 1])
    assert stages == [0, 0, 1, 1, 1, 1, 1, 1]
    assert rewards == [0, 0, 0.5, 0, 0, 0, 0, 0]


def test_prefix_uses_a_later_stage_one_witness() -> None:
    # F_[0,4](a AND F_[0,1] b): a holds at 0 and 3, b only at 4. The witness t1 = 0 leaves the
    # window [0,1] without b; t1 = 3 gives [3,4] and b at 4 -> stage 2 at t = 4.
    tree: Tree = ("F", 0, 4, ("and", (A, ("F", 0, 1, B))))
    stages, rewards = prefix(tree, [1, -1, -1, 1, -1, -1], [-1, -1, -1, -1, 1, -1])
    assert stages == [1, 1, 1, 1, 2, 2]
    assert rewards == [0.5, 0, 0, 0, 0.5, 0]


def test_prefix_same_step_counts_for_zero_lower_bound() -> None:
    # F_[0,3](a AND F_[0,2] b), a and b both first hold at t = 1 -> two stages at once
    tree: Tree = ("F", 0, 3, ("and", (A, ("F", 0, 2, B))))
    stages, rewards = prefix(tree, [-1, 1, -1], [-1, 1, -1])
    assert stages == [0, 2, 2]
    assert rewards == [0, 1.0, 0]


def test_prefix_positive_lower_bound_excludes_early_steps() -> None:
    # F_[0,3](a AND F_[2,3] b): t1 = 0; b holds at 0 and 1 (too early, a = 2) and at 3 (in [2,3])
    tree: Tree = ("F", 0, 3, ("and", (A, ("F", 2, 3, B))))
    stages, _ = prefix(tree, [1, -1, -1, -1, -1, -1], [1, 1, -1, 1, -1, -1])
    assert stages == [1, 1, 1, 2, 2, 2]


def test_prefix_first_stage_lower_bound() -> None:
    # F_[2,4] a: a holds at 0, 1 (before the window), then at 3 -> stage 1 at t = 3
    stages, rewards = prefix(("F", 2, 4, A), [1, 1, -1, 1, 1, 1], [0] * 6)
    assert stages == [0, 0, 0, 1, 1, 1]
    assert rewards == [0, 0, 0, 1.0, 0, 0]


def test_prefix_terminal_always_reached_at_end_of_hold() -> None:
    # F_[0,3](a AND F_[0,2] G_[0,2] b): stage 1 at 0; tau in [0,2] with b >= 0 on [tau, tau+2]:
    # tau = 1 (b1, b2, b3 >= 0) -> reached at 3
    tree: Tree = ("F", 0, 3, ("and", (A, ("F", 0, 2, ("G", 0, 2, B)))))
    a = [1, -1, -1, -1, -1, -1, -1, -1]
    stages, rewards = prefix(tree, a, [-1, 1, 1, 1, -1, -1, -1, -1])
    assert stages == [1, 1, 1, 2, 2, 2, 2, 2]
    assert rewards == [0.5, 0, 0, 0.5, 0, 0, 0, 0]
    # the hold starting at tau = 3 lies outside the window [0, 2]: never reached
    stages, _ = prefix(tree, a, [-1, -1, -1, 1, 1, 1, 1, 1])
    assert stages == [1] * 8


def test_prefix_is_causal_and_rewards_sum_to_at_most_one() -> None:
    tree: Tree = ("F", 0, 5, ("and", (A, ("F", 0, 3, B))))
    rng = np.random.default_rng(7)
    x = rng.normal(size=(30, 2))
    stages = ref.prefix_stages(tree, x, ["a", "b"])
    for t in range(30):
        assert ref.prefix_stages(tree, x[: t + 1], ["a", "b"])[-1] == stages[t]
    rewards = ref.prefix_progress(tree, x, ["a", "b"])
    assert 0.0 <= rewards.sum() <= 1.0
    assert (rewards >= 0).all()


def test_prefix_stage_condition_may_be_a_conjunction_in_any_order() -> None:
    # F_[0,3](F_[0,1](b) AND a AND c): stage 1 needs a >= 0 and c >= 0 at one step; a holds at
    # 0 and 1, c at 1 only -> t1 = 1; b holds at 2, inside [1, 2] -> stage 2 at t = 2
    tree: Tree = ("F", 0, 3, ("and", (("F", 0, 1, B), A, C)))
    x = np.array([[1.0, -1.0, -1.0], [1.0, -1.0, 0.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, -1.0]])
    assert list(ref.prefix_stages(tree, x, PREDS)) == [0, 1, 2, 2]


def test_prefix_rejects_non_backbone_shapes() -> None:
    with pytest.raises(ValueError, match="stage 1"):
        ref.prefix_stages(("F", 0, 3, ("or", (A, ("F", 0, 1, B)))), X, PREDS)
    with pytest.raises(ValueError, match="stage 2"):
        ref.prefix_stages(
            ("F", 0, 3, ("and", (A, ("F", 0, 1, ("or", (B, ("F", 0, 1, A))))))), X, PREDS
        )
    with pytest.raises(ValueError, match="'G' node at the top"):
        ref.prefix_stages(("G", 0, 3, A), X, PREDS)


# --- bad input ---


def test_unknown_predicate_is_named() -> None:
    with pytest.raises(KeyError, match="zzz"):
        ref.robustness(("pred", "zzz", ()), X, PREDS)


def test_nan_names_time_and_predicate() -> None:
    x = X.copy()
    x[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"time 3 .*'b'"):
        ref.robustness(A, x, PREDS)


def test_shape_errors() -> None:
    with pytest.raises(ValueError, match=r"2-D"):
        ref.robustness(A, X[None], PREDS)
    with pytest.raises(ValueError, match=r"3 predicate columns but 2"):
        ref.robustness(A, X, ["a", "b"])


def test_interval_errors() -> None:
    with pytest.raises(ValueError, match=r"F_\[5,2\]"):
        ref.robustness(("F", 5, 2, A), X, PREDS)
    with pytest.raises(ValueError, match=">= 0"):
        ref.robustness(("G", -1, 2, A), X, PREDS)
    with pytest.raises(KeyError, match="'H'"):
        ref.robustness(("F", 0, "H", A), X, PREDS)


def test_window_and_beta_errors() -> None:
    with pytest.raises(ValueError, match="window"):
        ref.rolling(A, X, PREDS, window=-1)
    with pytest.raises(ValueError, match="beta_bool"):
        ref.robustness(A, X, PREDS, Smooth(0.0, 1.0))
    with pytest.raises(ValueError, match="beta"):
        ref.smin_sp(np.ones(3), -1.0)
    with pytest.raises(ValueError, match="semantics"):
        ref.robustness(A, X, PREDS, "soft")


# --- algebraic properties the reference must have (both semantics) ---

SEMANTICS = st.one_of(
    st.just("hard"),
    st.builds(Smooth, st.sampled_from([0.5, 1.0, 10.0]), st.sampled_from([0.5, 1.0, 10.0])),
)
TRACES = v2st.margin_arrays(st.tuples(st.integers(1, 12), st.just(3)), allow_infinity=True)
TREES = v2st.formula_trees(v2st.DEFAULT_ATOMS[:3], max_leaves=4, max_bound=4)


@settings(max_examples=60, deadline=None)
@given(tree=TREES, x=TRACES, semantics=SEMANTICS)
def test_dualities_hold_exactly(tree: Tree, x: np.ndarray, semantics: ref.SemanticsLike) -> None:
    """G = NOT F NOT and De Morgan hold exactly, because smax_sp(z) = -smin_sp(-z)."""

    def rho(t: Tree) -> np.ndarray:
        return ref.robustness(t, x, PREDS, semantics)

    np.testing.assert_array_equal(rho(("G", 1, 3, tree)), -rho(("F", 1, 3, ("not", tree))))
    np.testing.assert_array_equal(
        rho(("not", ("and", (tree, B)))), rho(("or", (("not", tree), ("not", B))))
    )
    np.testing.assert_array_equal(rho(("implies", tree, A)), rho(("or", (("not", tree), A))))


@settings(max_examples=60, deadline=None)
@given(
    tree=TREES,
    x=TRACES,
    beta_bool=st.sampled_from([0.1, 1.0, 100.0]),
    beta_temporal=st.sampled_from([0.1, 1.0, 100.0]),
)
def test_smooth_preserves_the_sign_of_hard(
    tree: Tree, x: np.ndarray, beta_bool: float, beta_temporal: float
) -> None:
    hard_out = ref.robustness(tree, x, PREDS)
    smooth_out = ref.robustness(tree, x, PREDS, Smooth(beta_bool, beta_temporal))
    assert not np.isnan(smooth_out).any()
    np.testing.assert_array_equal(smooth_out >= 0, hard_out >= 0)
    np.testing.assert_array_equal(smooth_out > 0, hard_out > 0)
    np.testing.assert_array_equal(np.isposinf(smooth_out), np.isposinf(hard_out))
    np.testing.assert_array_equal(np.isneginf(smooth_out), np.isneginf(hard_out))


@settings(max_examples=100, deadline=None)
@given(z=v2st.margin_arrays(st.integers(1, 8), allow_infinity=True), beta=st.floats(0.01, 100))
def test_smooth_reductions_lie_between_min_and_max(z: np.ndarray, beta: float) -> None:
    """A weighted mean of the coordinates, up to rounding (8 ulps of the largest finite one);
    the sign is exact."""
    lo, hi = z.min(), z.max()
    finite = np.abs(z[np.isfinite(z)])
    slack = 8 * np.finfo(np.float64).eps * (finite.max() if finite.size else 0.0)
    for value in (float(ref.smin_sp(z, beta)), float(ref.smax_sp(z, beta))):
        assert lo - slack <= value <= hi + slack
    assert (float(ref.smin_sp(z, beta)) >= 0) == (lo >= 0)
    assert (float(ref.smax_sp(z, beta)) >= 0) == (hi >= 0)


# --- an independent check: RTAMT's discrete-time offline monitor (in the test extra) ---


@settings(max_examples=60, deadline=None)
@given(
    tree=v2st.formula_trees(v2st.DEFAULT_ATOMS[:3], max_leaves=5, max_bound=5),
    x=v2st.margin_arrays(st.tuples(st.integers(2, 10), st.just(3)), large=False),
)
def test_hard_semantics_agree_with_rtamt_offline(tree: Tree, x: np.ndarray) -> None:
    """RTAMT's offline discrete-time monitor implements the same clipped bounded semantics
    (anchor-libraries notes: its offline path is correct); it needs T >= 2. The
    reference must give RTAMT's values."""
    np.testing.assert_array_equal(ref.robustness(tree, x, PREDS), rtamt_robustness(tree, x, PREDS))
