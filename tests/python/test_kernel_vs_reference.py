"""The Rust kernel's offline entry points (parse, Bank.robustness, Bank.rolling) against the
pure-numpy reference semantics (issue 2; paper Sec. 3.2, 4.5, 4.6.1).

Random formulas cover every operator; random margins include ties, signed zeros, ±1e6 and ±inf.
Deterministic cases pin the places where existing libraries go wrong: window edges, the trace
end, ``a > 0`` intervals, operands of different temporal depth, T < span and T = 1.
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
from video2stl.testing.rtamt_oracle import rtamt_robustness

RTOL = 1e-9
ATOL = 1e-300  # only subnormal results may differ in the last place; signs are checked exactly

SEMANTICS = st.one_of(
    st.just("hard"),
    st.builds(v2s.Boltzmann, beta=st.sampled_from([0.5, 1.0, 10.0, 100.0])),
    st.builds(
        v2s.Boltzmann,
        beta=st.just(1.0),
        beta_bool=st.sampled_from([0.3, 4.0]),
        beta_temporal=st.sampled_from([0.7, 25.0]),
    ),
)
TREES = v2st.formula_trees(max_leaves=6, max_bound=6)


def assert_matches(kernel: np.ndarray, expected: np.ndarray) -> None:
    """Same values (rtol 1e-9), same infinities, no NaN, and exactly the same signs."""
    assert kernel.dtype == np.float64
    assert kernel.shape == expected.shape
    assert not np.isnan(kernel).any()
    np.testing.assert_allclose(kernel, expected, rtol=RTOL, atol=ATOL)
    np.testing.assert_array_equal(kernel >= 0, expected >= 0)
    np.testing.assert_array_equal(kernel > 0, expected > 0)


def reference_bank(
    trees: Sequence[Tree], x: np.ndarray, predicates: Sequence[str], semantics: str | v2s.Boltzmann
) -> np.ndarray:
    """[T, F] from the reference, one column per formula."""
    return np.stack([ref.robustness(t, x, predicates, semantics) for t in trees], axis=-1)


def reference_rolling(
    trees: Sequence[Tree],
    x: np.ndarray,
    predicates: Sequence[str],
    window: int,
    semantics: str | v2s.Boltzmann,
) -> np.ndarray:
    return np.stack([ref.rolling(t, x, predicates, window, semantics) for t in trees], axis=-1)


@st.composite
def bank_and_trace(
    draw: st.DrawFn, batch: bool = False, max_steps: int = 12, allow_infinity: bool = True
) -> tuple[list[Tree], v2s.Bank, np.ndarray]:
    trees = draw(st.lists(TREES, min_size=1, max_size=3))
    bank = v2s.Bank([v2st.render(t) for t in trees])
    steps = draw(st.integers(1, max_steps))
    shape = (
        (draw(st.integers(1, 3)), steps, len(bank.predicates))
        if batch
        else (steps, len(bank.predicates))
    )
    x = draw(v2st.margin_arrays(shape, allow_infinity=allow_infinity))
    return trees, bank, x


# --- parsing -------------------------------------------------------------------------------


@settings(max_examples=150, deadline=None)
@given(tree=TREES)
def test_parse_reads_rendered_trees_back(tree: Tree) -> None:
    f = v2s.parse(v2st.render(tree))
    assert f.tree() == tree
    assert f.predicates == v2st.predicates_of(tree)
    assert f.span == ref.span(tree)
    assert v2s.parse(str(f)) == f


_a, _b, _c = ("pred", "a", ()), ("pred", "b", ()), ("pred", "c", ())


@pytest.mark.parametrize(
    ("text", "tree"),
    [
        # NOT/F/G bind tightest, then AND, then OR, then right-associative ->
        ("a OR b AND c", ("or", (_a, ("and", (_b, _c))))),
        ("a -> b -> c", ("implies", _a, ("implies", _b, _c))),
        ("NOT a AND b", ("and", (("not", _a), _b))),
        ("F_[0,2] a AND b", ("and", (("F", 0, 2, _a), _b))),
        ("a -> b OR c", ("implies", _a, ("or", (_b, _c)))),
        ("G_[1,2] F_[0,3] NOT a", ("G", 1, 2, ("F", 0, 3, ("not", _a)))),
        ("a AND b AND c", ("and", (_a, _b, _c))),
        ("(a AND b) AND c", ("and", (("and", (_a, _b)), _c))),
        ("  Near( e , o )AND b", ("and", (("pred", "Near", ("e", "o")), _b))),
        ("Cell(g,3)", ("pred", "Cell", ("g", "3"))),
    ],
)
def test_parse_precedence_and_layout(text: str, tree: Tree) -> None:
    assert v2s.parse(text).tree() == tree


@settings(max_examples=80, deadline=None)
@given(
    case=v2st.formula_cases(),
    x=v2st.margin_arrays((7, 5), allow_infinity=True),
    semantics=SEMANTICS,
)
def test_symbolic_bounds_evaluate_like_their_values(
    case: v2st.FormulaCase, x: np.ndarray, semantics: str | v2s.Boltzmann
) -> None:
    f = v2s.parse(case.text, params=case.params)
    assert f.params == case.params
    assert set(f.symbols) == set(case.params)
    assert v2s.parse(str(f), params=f.params) == f
    columns = [ref.atom_text(a) for a in v2st.DEFAULT_ATOMS]
    bank = v2s.Bank([f], predicates=columns)
    expected = ref.robustness(case.tree, x, columns, semantics)
    assert_matches(bank.robustness(x, semantics=semantics)[:, 0], expected)
    # the reference reading the kernel's own tree (symbols kept as names) agrees too
    np.testing.assert_array_equal(ref.robustness(f, x, columns, semantics), expected)


# --- Bank.robustness ---------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(case=bank_and_trace(), semantics=SEMANTICS)
def test_robustness_2d_matches_reference(
    case: tuple[list[Tree], v2s.Bank, np.ndarray], semantics: str | v2s.Boltzmann
) -> None:
    trees, bank, x = case
    out = bank.robustness(x, semantics=semantics)
    assert_matches(out, reference_bank(trees, x, bank.predicates, semantics))


@settings(max_examples=60, deadline=None)
@given(case=bank_and_trace(batch=True), semantics=SEMANTICS)
def test_robustness_3d_matches_reference_per_env(
    case: tuple[list[Tree], v2s.Bank, np.ndarray], semantics: str | v2s.Boltzmann
) -> None:
    trees, bank, x = case
    out = bank.robustness(x, semantics=semantics)
    expected = np.stack([reference_bank(trees, env, bank.predicates, semantics) for env in x])
    assert_matches(out, expected)


@settings(max_examples=60, deadline=None)
@given(tree=TREES, data=st.data())
def test_explicit_predicate_order_is_the_column_order(tree: Tree, data: st.DataObject) -> None:
    columns = data.draw(st.permutations([ref.atom_text(a) for a in v2st.DEFAULT_ATOMS]))
    x = data.draw(v2st.margin_arrays((6, len(columns))))
    bank = v2s.Bank([v2st.render(tree)], predicates=columns)
    assert bank.predicates == list(columns)
    assert_matches(bank.robustness(x)[:, 0], ref.robustness(tree, x, columns))


# --- Bank.rolling ----------------------------------------------------------------------------


@settings(max_examples=150, deadline=None)
@given(case=bank_and_trace(max_steps=14), window=st.integers(0, 8), semantics=SEMANTICS)
def test_rolling_2d_matches_reference(
    case: tuple[list[Tree], v2s.Bank, np.ndarray], window: int, semantics: str | v2s.Boltzmann
) -> None:
    trees, bank, x = case
    out = bank.rolling(x, window=window, semantics=semantics)
    assert_matches(out, reference_rolling(trees, x, bank.predicates, window, semantics))


@settings(max_examples=40, deadline=None)
@given(case=bank_and_trace(batch=True, max_steps=10), window=st.integers(0, 6), semantics=SEMANTICS)
def test_rolling_3d_matches_reference_per_env(
    case: tuple[list[Tree], v2s.Bank, np.ndarray], window: int, semantics: str | v2s.Boltzmann
) -> None:
    trees, bank, x = case
    out = bank.rolling(x, window=window, semantics=semantics)
    expected = np.stack(
        [reference_rolling(trees, env, bank.predicates, window, semantics) for env in x]
    )
    assert_matches(out, expected)


# --- deterministic edge cases -------------------------------------------------------------

PREDS = ["a", "b", "c"]
X = np.array(
    [
        [1.0, -1.0, 0.0],
        [-2.0, 4.0, 0.0],
        [3.0, -3.0, -4.0],
        [0.0, 2.0, 1.0],
        [-1.0, -5.0, 2.0],
    ]
)


def kernel(text: str, x: np.ndarray = X, semantics: str | v2s.Boltzmann = "hard") -> np.ndarray:
    out: np.ndarray = v2s.Bank([text], predicates=PREDS).robustness(x, semantics=semantics)[:, 0]
    return out


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        # hand-computed in test_reference.py for the same X
        ("F_[0,2](a)", [3, 3, 3, 0, -1]),
        ("G_[0,2](a)", [-2, -2, -1, -1, -1]),
        ("F_[1,3](b)", [4, 2, 2, -5, -math.inf]),
        ("G_[2,4](b)", [-5, -5, -5, math.inf, math.inf]),
        ("a AND F_[0,1](b)", [1, -2, 2, 0, -5]),
        ("G_[0,3](a -> F_[0,1](b))", [2, 1, 1, 1, 1]),
        ("a AND b AND c", [-1, -2, -4, 0, -5]),
        ("a -> b", [-1, 4, -3, 2, 1]),
        ("NOT a", [-1, 2, -3, 0, 1]),
        ("a OR b", [1, 4, 3, 2, -1]),
    ],
)
def test_golden_cases(text: str, expected: list[float]) -> None:
    np.testing.assert_array_equal(kernel(text), expected)


def test_last_window_sample_is_used() -> None:
    """F_[0,4] at t = 0 must see x[4] (a dropped last sample is a known bug elsewhere)."""
    x = np.zeros((5, 3))
    x[:, 0] = [-1, -1, -1, -1, 5]
    assert kernel("F_[0,4](a)", x)[0] == 5
    assert kernel("F_[0,3](a)", x)[0] == -1
    assert kernel("F_[0,4](a AND F_[0,0](b))", x)[0] == 0  # b is 0 everywhere


def test_bounded_operators_are_not_unbounded() -> None:
    """A bounded F must not look past t + b (argus evaluates it as unbounded)."""
    x = np.full((40, 3), -1.0)
    x[30, 0] = 1.0
    np.testing.assert_array_equal(kernel("F_[0,5](a)", x)[:25], -1.0)
    assert kernel("F_[0,5](a)", x)[25] == 1.0


def test_always_is_clipped_not_padded_at_trace_end() -> None:
    """G at the trace end reduces over the samples that exist (no -1e9 padding)."""
    x = np.ones((4, 3))
    np.testing.assert_array_equal(kernel("G_[0,10](a)", x), [1, 1, 1, 1])
    np.testing.assert_array_equal(kernel("G_[2,10](a)", x), [1, 1, math.inf, math.inf])


def test_operands_of_different_depth_are_not_delayed_twice() -> None:
    rng = np.random.default_rng(3)
    x = rng.normal(size=(40, 3))
    text = "G_[0,5](a AND F_[0,10](b)) OR F_[2,3](c -> G_[1,4](a))"
    tree = v2s.parse(text).tree()
    np.testing.assert_array_equal(kernel(text, x), ref.robustness(tree, x, PREDS))


def test_trace_shorter_than_span() -> None:
    x = X[:3]
    f = v2s.parse("F_[0,2](a AND G_[4,9](b))")
    assert f.span == 11
    np.testing.assert_array_equal(kernel(str(f), x), ref.robustness(f, x, PREDS))
    # every G window is empty (+inf), so a AND +inf = a, and F takes the max of a over [t, t+2]
    np.testing.assert_array_equal(kernel(str(f), x), [3, 3, 3])


def test_single_sample_trace() -> None:
    x = X[:1]
    np.testing.assert_array_equal(kernel("F_[0,3](a)", x), [1])
    np.testing.assert_array_equal(kernel("F_[1,3](a)", x), [-math.inf])
    np.testing.assert_array_equal(kernel("G_[1,1](a)", x), [math.inf])
    out = v2s.Bank(["F_[0,3](a)"], predicates=PREDS).rolling(x, window=5)
    np.testing.assert_array_equal(out[:, 0], [1])


def test_rolling_window_edges() -> None:
    bank = v2s.Bank(["F_[0,2](a)", "G_[1,1](a)"], predicates=PREDS)
    # hand-computed in test_reference.py: window 1 for F_[0,2] a, window 2 for G_[1,1] a
    np.testing.assert_array_equal(bank.rolling(X, window=1)[:, 0], [1, 1, 3, 3, 0])
    np.testing.assert_array_equal(bank.rolling(X, window=2)[:, 1], [math.inf, -2, -2, 3, 0])
    np.testing.assert_array_equal(bank.rolling(X, window=0)[:, 0], X[:, 0])
    np.testing.assert_array_equal(bank.rolling(X, window=0)[:, 1], [math.inf] * 5)


def test_zero_margins_keep_their_sign_exactly_in_smooth_semantics() -> None:
    x = np.zeros((6, 3))
    x[2, 1] = -0.0
    x[4, 2] = 1e-12
    texts = ["a", "F_[0,3](a AND b)", "G_[0,2](a OR c)", "a -> b", "F_[1,2](NOT c) AND G_[0,5](b)"]
    bank = v2s.Bank(texts, predicates=PREDS)
    hard = bank.robustness(x)
    for beta in (0.1, 10.0, 1000.0):
        smooth = bank.robustness(x, semantics=v2s.Boltzmann(beta=beta))
        np.testing.assert_array_equal(smooth >= 0, hard >= 0)
        np.testing.assert_array_equal(smooth > 0, hard > 0)
        np.testing.assert_array_equal(smooth[hard == 0], 0.0)


def test_large_margins_with_sharp_beta_give_no_overflow() -> None:
    rng = np.random.default_rng(5)
    x = rng.choice([-1e6, 1e6, -999_999.0, 0.5, -0.5], size=(30, 3))
    texts = ["F_[0,5](a AND G_[0,3](b))", "G_[0,9](a OR NOT c)", "a -> F_[2,4](b)"]
    bank = v2s.Bank(texts, predicates=PREDS)
    semantics = v2s.Boltzmann(beta=100.0)
    out = bank.robustness(x, semantics=semantics)
    assert np.isfinite(out).all()
    trees = [f.tree() for f in bank.formulas]
    assert_matches(out, reference_bank(trees, x, PREDS, semantics))
    assert_matches(
        bank.rolling(x, window=7, semantics=semantics),
        reference_rolling(trees, x, PREDS, 7, semantics),
    )


def test_infinite_margins_give_no_nan() -> None:
    x = np.array(
        [[math.inf, -math.inf, 1.0], [-math.inf, math.inf, -1.0], [math.inf, math.inf, 0.0]]
    )
    texts = [
        "a AND b",
        "a OR c",
        "a -> b",
        "F_[0,2](a AND c)",
        "G_[0,1](b OR NOT a)",
        "F_[1,2](G_[0,1](a))",
    ]
    bank = v2s.Bank(texts, predicates=PREDS)
    trees = [f.tree() for f in bank.formulas]
    for semantics in ("hard", v2s.Boltzmann(beta=1.0), v2s.Boltzmann(beta=100.0)):
        assert_matches(
            bank.robustness(x, semantics=semantics), reference_bank(trees, x, PREDS, semantics)
        )


def test_float32_input_is_computed_in_float64() -> None:
    rng = np.random.default_rng(11)
    x32 = rng.normal(size=(20, 3)).astype(np.float32)
    bank = v2s.Bank(["F_[0,4](a AND G_[0,2](b))", "c -> a"], predicates=PREDS)
    for semantics in ("hard", v2s.Boltzmann(beta=3.0)):
        out = bank.robustness(x32, semantics=semantics)
        assert out.dtype == np.float64
        np.testing.assert_array_equal(
            out, bank.robustness(x32.astype(np.float64), semantics=semantics)
        )
        rolled = bank.rolling(x32, window=5, semantics=semantics)
        np.testing.assert_array_equal(
            rolled, bank.rolling(x32.astype(np.float64), window=5, semantics=semantics)
        )


def test_non_contiguous_input_equals_the_contiguous_copy() -> None:
    rng = np.random.default_rng(13)
    bank = v2s.Bank(["F_[0,4](a AND G_[0,2](b))", "G_[1,3](c OR a)"], predicates=PREDS)
    wide = rng.normal(size=(2, 30, 6))
    views = {
        "strided time": wide[0, ::2, :3],
        "strided columns": wide[0, :, ::2],
        "transposed": np.ascontiguousarray(wide[0, :, :3].T).T,
        "3-D strided": wide[:, ::3, 1:4],
        "fortran": np.asfortranarray(wide[1, :, :3]),
    }
    for name, view in views.items():
        assert not view.flags.c_contiguous, name
        copy = np.ascontiguousarray(view)
        np.testing.assert_array_equal(bank.robustness(view), bank.robustness(copy), err_msg=name)
        np.testing.assert_array_equal(
            bank.rolling(view, window=4), bank.rolling(copy, window=4), err_msg=name
        )


def test_shared_subformulas_across_a_bank_are_evaluated_per_use() -> None:
    """The same subformula under different parents (and in different formulas of one bank)
    must give each parent its own correct value."""
    rng = np.random.default_rng(17)
    x = rng.normal(size=(25, 3))
    texts = [
        "F_[0,3](a AND b)",
        "G_[1,2](a AND b)",
        "F_[0,3](a AND b) OR G_[0,3](a AND b)",
        "NOT F_[0,3](a AND b)",
        "F_[0,3](a AND b AND c)",
        "F_[0,3](b AND a)",
    ]
    bank = v2s.Bank(texts, predicates=PREDS)
    trees = [f.tree() for f in bank.formulas]
    for semantics in ("hard", v2s.Boltzmann(beta=2.0)):
        assert_matches(
            bank.robustness(x, semantics=semantics), reference_bank(trees, x, PREDS, semantics)
        )
        assert_matches(
            bank.rolling(x, window=6, semantics=semantics),
            reference_rolling(trees, x, PREDS, 6, semantics),
        )


def test_long_trace_matches_reference() -> None:
    """A trace long enough for the kernel to split time into parallel blocks."""
    rng = np.random.default_rng(19)
    x = np.cumsum(rng.normal(0, 0.3, size=(3000, 3)), axis=0)
    texts = ["F_[0,40](a AND F_[0,20](b AND F_[5,20](c)))", "G_[3,30](a -> F_[0,7](b))"]
    bank = v2s.Bank(texts, predicates=PREDS)
    trees = [f.tree() for f in bank.formulas]
    for semantics in ("hard", v2s.Boltzmann(beta=5.0)):
        assert_matches(
            bank.robustness(x, semantics=semantics), reference_bank(trees, x, PREDS, semantics)
        )


@settings(max_examples=60, deadline=None)
@given(
    tree=v2st.formula_trees(v2st.DEFAULT_ATOMS[:3], max_leaves=5, max_bound=5),
    x=v2st.margin_arrays(st.tuples(st.integers(2, 10), st.just(3)), large=False),
)
def test_hard_semantics_agree_with_rtamt_offline(tree: Tree, x: np.ndarray) -> None:
    """The kernel against an outside oracle: RTAMT's offline discrete-time monitor (T >= 2)."""
    predicates = ["a", "b", "c"]
    bank = v2s.Bank([v2st.render(tree)], predicates=predicates)
    np.testing.assert_array_equal(bank.robustness(x)[:, 0], rtamt_robustness(tree, x, predicates))
