"""The kernel's sign-preserving Boltzmann reductions and smooth semantics (paper Sec. 4.5).

``v2s.smin_sp``/``v2s.smax_sp`` against the reference definitions, the infinity rules, large
magnitudes, and the sign-preservation property ``smooth >= 0 iff hard >= 0`` on every output of
``Bank.robustness`` and ``Bank.rolling``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import array_shapes

import video2stl as v2s
from video2stl import reference as ref
from video2stl.reference import Tree
from video2stl.testing import strategies as v2st

INF = math.inf
LN2 = math.log(2.0)


def assert_same(kernel: np.ndarray, expected: np.ndarray) -> None:
    kernel, expected = np.asarray(kernel), np.asarray(expected)
    assert kernel.shape == expected.shape
    assert not np.isnan(kernel).any()
    np.testing.assert_allclose(kernel, expected, rtol=1e-12, atol=1e-300)
    np.testing.assert_array_equal(kernel >= 0, expected >= 0)
    np.testing.assert_array_equal(kernel > 0, expected > 0)


@settings(max_examples=150, deadline=None)
@given(
    z=v2st.margin_arrays(
        array_shapes(min_dims=1, max_dims=3, min_side=1, max_side=5), allow_infinity=True
    ),
    beta=st.one_of(st.floats(0.01, 200.0), st.sampled_from([1e-3, 1.0, 1e3])),
    data=st.data(),
)
def test_reductions_match_reference(z: np.ndarray, beta: float, data: st.DataObject) -> None:
    axis = data.draw(st.integers(-z.ndim, z.ndim - 1))
    assert_same(v2s.smin_sp(z, beta, axis=axis), ref.smin_sp(z, beta, axis=axis))
    assert_same(v2s.smax_sp(z, beta, axis=axis), ref.smax_sp(z, beta, axis=axis))


@pytest.mark.parametrize(
    ("z", "smin", "smax"),
    [
        # hand-computed with beta = ln 2 in test_reference.py
        ([1.0, 2.0], 4.0 / 3.0, 5.0 / 3.0),
        ([-1.0, -2.0], -5.0 / 3.0, -4.0 / 3.0),
        ([-1.0, -2.0, 3.0], -5.0 / 3.0, 3.0),
        ([1.0, 2.0, 3.0], 11.0 / 7.0, None),
        ([0.0, 5.0, 7.0], 0.0, None),
        ([-3.0, 0.0], -3.0, 0.0),
        ([-INF, 1.0], -INF, 1.0),
        ([INF, 1.0, 2.0], 4.0 / 3.0, INF),
        ([INF, INF], INF, INF),
        ([-INF, -1.0, -2.0], -INF, -4.0 / 3.0),
        ([-INF, INF], -INF, INF),
    ],
)
def test_reduction_golden_values(z: list[float], smin: float, smax: float | None) -> None:
    assert float(v2s.smin_sp(np.array(z), LN2)) == pytest.approx(smin, rel=1e-14)
    if smax is not None:
        assert float(v2s.smax_sp(np.array(z), LN2)) == pytest.approx(smax, rel=1e-14)


def test_reduction_axis_and_shape() -> None:
    z = np.array([[1.0, -1.0], [2.0, -2.0]])
    np.testing.assert_allclose(v2s.smin_sp(z, LN2, axis=0), [4 / 3, -5 / 3], rtol=1e-14)
    np.testing.assert_allclose(v2s.smin_sp(z, LN2), [-1.0, -2.0], rtol=1e-14)
    assert v2s.smax_sp(np.zeros((2, 3, 4)), 1.0, axis=1).shape == (2, 4)


def test_reduction_of_an_empty_axis_is_the_empty_window_value() -> None:
    assert_same(v2s.smin_sp(np.empty((3, 0)), 1.0), np.full(3, INF))
    assert_same(v2s.smax_sp(np.empty((3, 0)), 1.0), np.full(3, -INF))


def test_reductions_accept_float32_and_non_contiguous_input() -> None:
    rng = np.random.default_rng(37)
    z = rng.normal(size=(6, 8))
    expected = ref.smin_sp(z[:, ::2], 3.0)
    assert_same(v2s.smin_sp(z[:, ::2], 3.0), expected)
    assert_same(v2s.smin_sp(np.asfortranarray(z[:, ::2]), 3.0), expected)
    assert_same(v2s.smax_sp(z.T, 3.0, axis=0), ref.smax_sp(z, 3.0, axis=1))
    z32 = z.astype(np.float32)
    assert_same(v2s.smax_sp(z32, 3.0), ref.smax_sp(z32.astype(np.float64), 3.0))


def test_large_magnitudes_with_beta_100() -> None:
    z = np.array([[1e6, -1e6, 5.0], [1e6, 1e6 + 1.0, 2e6], [-1e6, -1e6 + 1.0, -3e6]])
    assert_same(v2s.smin_sp(z, 100.0), ref.smin_sp(z, 100.0))
    assert_same(v2s.smax_sp(z, 100.0), ref.smax_sp(z, 100.0))
    assert np.isfinite(v2s.smin_sp(z, 100.0)).all()


# --- smooth formula semantics ------------------------------------------------------------------

TREES = v2st.formula_trees(max_leaves=6, max_bound=5)


@st.composite
def bank_and_trace(draw: st.DrawFn) -> tuple[list[Tree], v2s.Bank, np.ndarray]:
    trees = draw(st.lists(TREES, min_size=1, max_size=3))
    bank = v2s.Bank([v2st.render(t) for t in trees])
    x = draw(
        v2st.margin_arrays((draw(st.integers(1, 12)), len(bank.predicates)), allow_infinity=True)
    )
    return trees, bank, x


@settings(max_examples=100, deadline=None)
@given(
    case=bank_and_trace(),
    beta_bool=st.sampled_from([0.01, 1.0, 100.0]),
    beta_temporal=st.sampled_from([0.01, 1.0, 100.0]),
    window=st.integers(0, 6),
)
def test_smooth_semantics_preserve_the_sign_of_every_output(
    case: tuple[list[Tree], v2s.Bank, np.ndarray],
    beta_bool: float,
    beta_temporal: float,
    window: int,
) -> None:
    _, bank, x = case
    semantics = v2s.Boltzmann(beta=1.0, beta_bool=beta_bool, beta_temporal=beta_temporal)
    for hard, smooth in (
        (bank.robustness(x), bank.robustness(x, semantics=semantics)),
        (bank.rolling(x, window=window), bank.rolling(x, window=window, semantics=semantics)),
    ):
        assert not np.isnan(smooth).any()
        np.testing.assert_array_equal(smooth >= 0, hard >= 0)
        np.testing.assert_array_equal(smooth > 0, hard > 0)
        np.testing.assert_array_equal(np.isinf(smooth), np.isinf(hard))


@settings(max_examples=60, deadline=None)
@given(tree=TREES, x=v2st.margin_arrays((8, 5), large=False).map(np.round))
def test_sharp_smooth_semantics_approach_hard(tree: Tree, x: np.ndarray) -> None:
    """On integer margins every gap is >= 1, so with beta = 200 each Boltzmann mean is within
    e^-200 of the extreme it replaces (ties contribute the extreme itself)."""
    bank = v2s.Bank([v2st.render(tree)], predicates=[ref.atom_text(a) for a in v2st.DEFAULT_ATOMS])
    hard = bank.robustness(x)
    smooth = bank.robustness(x, semantics=v2s.Boltzmann(beta=200.0))
    np.testing.assert_allclose(smooth, hard, rtol=0, atol=1e-12)


def test_one_beta_sets_both_and_overrides_split_them() -> None:
    both = v2s.Boltzmann(beta=3.0)
    assert (both.beta_bool, both.beta_temporal) == (3.0, 3.0)
    split = v2s.Boltzmann(beta=3.0, beta_bool=0.5, beta_temporal=7.0)
    assert (split.beta_bool, split.beta_temporal) == (0.5, 7.0)
    bank = v2s.Bank(["F_[0,1](a AND b)"])
    # a AND b is exact at each sample (equal operands), so only beta_temporal matters:
    # F over (1, 2) with beta ln 4: weights 4, 16 -> (4 + 32) / 20 = 1.8
    x = np.array([[1.0, 1.0], [2.0, 2.0]])
    out = bank.robustness(
        x, semantics=v2s.Boltzmann(beta=1.0, beta_bool=50.0, beta_temporal=math.log(4.0))
    )
    np.testing.assert_allclose(out[:, 0], [1.8, 2.0], rtol=1e-14)
    # and only beta_bool matters for a AND b at one sample (1, 2) with ln 2: 4/3
    out = v2s.Bank(["a AND b"]).robustness(
        np.array([[1.0, 2.0]]), semantics=v2s.Boltzmann(beta=9.0, beta_bool=LN2)
    )
    assert out[0, 0] == pytest.approx(4.0 / 3.0, rel=1e-14)


def test_nary_chain_is_one_reduction() -> None:
    # a AND b AND c at (1, 2, 3), beta ln 2: 11/7 (hand-computed in test_reference.py)
    out = v2s.Bank(["a AND b AND c"]).robustness(
        np.array([[1.0, 2.0, 3.0]]), semantics=v2s.Boltzmann(beta=LN2)
    )
    assert out[0, 0] == pytest.approx(11.0 / 7.0, rel=1e-14)
    nested = v2s.Bank(["(a AND b) AND c"]).robustness(
        np.array([[1.0, 2.0, 3.0]]), semantics=v2s.Boltzmann(beta=LN2)
    )
    expected = float(ref.smin_sp(np.array([4.0 / 3.0, 3.0]), LN2))
    assert nested[0, 0] == pytest.approx(expected, rel=1e-14)
