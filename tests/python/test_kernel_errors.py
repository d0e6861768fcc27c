"""Bad input to the kernel: a ValueError, KeyError or TypeError naming the offending field,
shape, predicate or position, never a panic, a crash or a silent NaN (issue 2)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import video2stl as v2s

BANK_TEXT = "F_[0,2](a AND b)"


@pytest.fixture
def bank() -> v2s.Bank:
    return v2s.Bank([BANK_TEXT])


# --- parse errors ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "position", "token"),
    [
        ("F_[0,3](a", 9, ""),
        ("a AND", 5, ""),
        ("", 0, ""),
        ("F_[0,](a)", 5, "]"),
        ("a && b", 2, "&"),
        ("a b", 2, "b"),
        ("F_[-1,2](a)", 3, "-"),
        ("a -> -> b", 5, "->"),
        ("Near(e,", 7, ""),
        ("G_[1,2]", 7, ""),
    ],
)
def test_parse_errors_carry_position_and_token(text: str, position: int, token: str) -> None:
    with pytest.raises(v2s.ParseError) as info:
        v2s.parse(text)
    assert isinstance(info.value, ValueError)
    assert info.value.position == position
    assert info.value.token == token
    assert str(position) in str(info.value)


def test_out_of_range_bound_is_a_parse_error() -> None:
    with pytest.raises(v2s.ParseError) as info:
        v2s.parse("F_[0,99999999999999999999999](a)")
    assert info.value.position == 5


# --- intervals and parameters ------------------------------------------------------------------


def test_reversed_interval_is_named() -> None:
    with pytest.raises(ValueError, match=r"F_\[5,2\]\(a\)"):
        v2s.parse("F_[5,2](a)")
    with pytest.raises(ValueError, match=r"reversed interval \[5, 2\].*F_\[H,2\]"):
        v2s.parse("F_[H,2](a)", params={"H": 5})
    with pytest.raises(ValueError, match=r"reversed"):
        v2s.parse("G_[H,h](a)", params={"H": 1, "h": 3}).bind({"H": 4})


def test_negative_or_non_integer_parameter_is_named() -> None:
    with pytest.raises(ValueError, match=r"'H'|\"H\""):
        v2s.parse("F_[0,H](a)", params={"H": -1})
    with pytest.raises(TypeError, match=r"'H'|\"H\""):
        v2s.parse("F_[0,H](a)", params={"H": 2.5})  # type: ignore[dict-item]


def test_unbound_symbol_is_named() -> None:
    f = v2s.parse("F_[0,H](a AND G_[0,h](b))", params={"h": 2})
    with pytest.raises(KeyError, match="H"):
        _ = f.span
    with pytest.raises(KeyError, match="H"):
        v2s.Bank([f])
    with pytest.raises(KeyError, match="H"):
        v2s.PrefixMonitor.from_formula(f, num_envs=1)
    assert v2s.Bank([f], params={"H": 3}).spans == [5]


# --- predicates and shapes ---------------------------------------------------------------------


def test_unknown_predicate_is_named() -> None:
    with pytest.raises(KeyError, match="zzz"):
        v2s.Bank(["a AND zzz"], predicates=["a", "b"])
    with pytest.raises(KeyError, match="Near\\(e,o\\)"):
        v2s.PrefixMonitor.from_formula(
            v2s.parse("F_[0,3](Near(e,o))"), num_envs=1, predicates=["a"]
        )


def test_duplicate_predicate_column_is_named() -> None:
    with pytest.raises(ValueError, match=r"'a'|\"a\""):
        v2s.Bank(["a"], predicates=["a", "a"])


@pytest.mark.parametrize("shape", [(3,), (1, 1, 3, 2), ()])
def test_wrong_rank_is_named(bank: v2s.Bank, shape: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match=r"shape"):
        bank.robustness(np.zeros(shape))
    with pytest.raises(ValueError, match=r"shape"):
        bank.rolling(np.zeros(shape), window=2)


@pytest.mark.parametrize("shape", [(4, 3), (4, 1), (2, 4, 3)])
def test_predicate_count_mismatch_is_named(bank: v2s.Bank, shape: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match=rf"{shape[-1]}\].*2 predicate columns"):
        bank.robustness(np.zeros(shape))


def test_non_float_input_is_a_type_error(bank: v2s.Bank) -> None:
    with pytest.raises(TypeError, match="int64"):
        bank.robustness(np.zeros((3, 2), dtype=np.int64))  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="margins"):
        bank.robustness([[0.0, 0.0]])  # type: ignore[arg-type]


def test_monitor_push_shape_is_named(bank: v2s.Bank) -> None:
    monitor = v2s.RollingMonitor(bank, num_envs=2, window=3)
    with pytest.raises(ValueError, match=r"\[3, 2\].*\[2, 2\]"):
        monitor.push(np.zeros((3, 2)))
    prefix = v2s.PrefixMonitor.from_formula(v2s.parse("F_[0,3](a AND F_[0,2](b))"), num_envs=2)
    with pytest.raises(ValueError, match=r"\[2, 3\].*\[2, 2\]"):
        prefix.step(np.zeros((2, 3)))


# --- NaN ---------------------------------------------------------------------------------------


def test_nan_in_signals_names_env_time_and_predicate(bank: v2s.Bank) -> None:
    x = np.zeros((2, 4, 2))
    x[1, 3, 1] = np.nan
    with pytest.raises(ValueError, match=r"env 1.*time 3.*\"b\"|env 1.*time 3.*'b'"):
        bank.robustness(x)
    with pytest.raises(ValueError, match=r"env 1.*time 3"):
        bank.rolling(x, window=2)
    with pytest.raises(ValueError, match=r"env 0.*time 2.*a"):
        bank.robustness(np.array([[0.0, 0.0], [0.0, 0.0], [np.nan, 0.0]]))


def test_nan_pushed_into_monitors_names_env_time_and_predicate(bank: v2s.Bank) -> None:
    bad = np.zeros((2, 2))
    bad[1, 0] = np.nan
    monitor = v2s.RollingMonitor(bank, num_envs=2, window=2)
    monitor.push(np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"env 1.*time 1.*a"):
        monitor.push(bad)
    prefix = v2s.PrefixMonitor.from_formula(v2s.parse("F_[0,3](a AND F_[0,2](b))"), num_envs=2)
    prefix.step(np.zeros((2, 2)))
    prefix.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"env 1.*time 2.*a"):
        prefix.step(bad)
    with pytest.raises(ValueError, match="NaN"):
        v2s.smax_sp(np.array([1.0, math.nan]), 1.0)


def test_a_refused_push_leaves_the_monitor_unchanged(bank: v2s.Bank) -> None:
    rng = np.random.default_rng(41)
    x = rng.normal(size=(6, 2, 2))
    clean = v2s.RollingMonitor(bank, num_envs=2, window=3)
    dirty = v2s.RollingMonitor(bank, num_envs=2, window=3)
    bad = np.full((2, 2), np.nan)
    for t in range(6):
        if t == 3:
            with pytest.raises(ValueError):
                dirty.push(bad)
        np.testing.assert_array_equal(dirty.push(x[t]), clean.push(x[t]))


# --- window, beta, semantics, masks ----------------------------------------------------------


def test_negative_window_is_named(bank: v2s.Bank) -> None:
    with pytest.raises(ValueError, match="window"):
        bank.rolling(np.zeros((3, 2)), window=-1)
    with pytest.raises(ValueError, match="window"):
        v2s.RollingMonitor(bank, num_envs=1, window=-1)


def test_non_positive_num_envs_is_named(bank: v2s.Bank) -> None:
    with pytest.raises(ValueError, match="num_envs"):
        v2s.RollingMonitor(bank, num_envs=0, window=1)
    with pytest.raises(ValueError, match="num_envs"):
        v2s.PrefixMonitor.from_formula(v2s.parse("F_[0,3](a)"), num_envs=0)


@pytest.mark.parametrize("beta", [0.0, -1.0, math.nan, math.inf])
def test_bad_beta_is_named(beta: float) -> None:
    with pytest.raises(ValueError, match="beta"):
        v2s.Boltzmann(beta=beta)
    with pytest.raises(ValueError, match="beta_bool"):
        v2s.Boltzmann(beta=1.0, beta_bool=beta)
    with pytest.raises(ValueError, match="beta_temporal"):
        v2s.Boltzmann(beta=1.0, beta_temporal=beta)
    with pytest.raises(ValueError, match="beta"):
        v2s.smin_sp(np.ones(3), beta)
    with pytest.raises(ValueError, match="beta"):
        v2s.smax_sp(np.ones(3), beta)


def test_bad_semantics_is_named(bank: v2s.Bank) -> None:
    with pytest.raises(ValueError, match="soft"):
        bank.robustness(np.zeros((3, 2)), semantics="soft")
    with pytest.raises(TypeError, match="semantics"):
        bank.robustness(np.zeros((3, 2)), semantics=3)  # type: ignore[arg-type]


def test_out_of_range_axis_is_named() -> None:
    with pytest.raises(ValueError, match="axis"):
        v2s.smin_sp(np.ones((2, 3)), 1.0, axis=2)
    with pytest.raises(ValueError, match="axis"):
        v2s.smax_sp(np.ones((2, 3)), 1.0, axis=-3)


def test_bad_mask_length_is_named(bank: v2s.Bank) -> None:
    monitor = v2s.RollingMonitor(bank, num_envs=2, window=2)
    with pytest.raises(ValueError, match=r"mask.*\[1\].*\[2\]"):
        monitor.reset(mask=np.array([True]))
    prefix = v2s.PrefixMonitor.from_formula(v2s.parse("F_[0,3](a)"), num_envs=2)
    with pytest.raises(ValueError, match=r"mask.*\[3\].*\[2\]"):
        prefix.reset(mask=np.array([True, False, True]))
    with pytest.raises(TypeError, match="mask"):
        monitor.reset(mask=np.array([1, 0]))


def test_non_backbone_formula_is_named() -> None:
    with pytest.raises(ValueError, match=r"G_\[0,3\]\(a\)"):
        v2s.PrefixMonitor.from_formula(v2s.parse("G_[0,3](a)"), num_envs=1)
    with pytest.raises(ValueError, match=r"a OR F_\[0,1\]\(b\)"):
        v2s.PrefixMonitor.from_formula(v2s.parse("F_[0,3](a OR F_[0,1](b))"), num_envs=1)


def test_bank_formula_of_wrong_type_is_named() -> None:
    with pytest.raises(TypeError, match="formula 1"):
        v2s.Bank(["a", 3])  # type: ignore[list-item]


# --- sizes too large to allocate: refused, not a panic or an abort ----------------------------


def run_in_child(body: str) -> str:
    """Run ``body`` (with ``video2stl`` imported as ``v2s``) in a child interpreter and return
    its output: a crash (stack overflow, abort) fails the calling test instead of the run."""
    script = "import video2stl as v2s\n" + textwrap.dedent(body)
    env = {**os.environ, "RUST_BACKTRACE": "0"}
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120, env=env, check=False
    )
    assert done.returncode == 0, f"exit status {done.returncode}: {done.stderr[-600:]}"
    return done.stdout


@pytest.mark.parametrize(
    "construct",
    [
        "v2s.RollingMonitor(v2s.Bank(['a']), num_envs=1, window=2**40)",
        "v2s.RollingMonitor(v2s.Bank(['a']), num_envs=1, window=2**62)",
        "v2s.RollingMonitor(v2s.Bank(['a']), num_envs=2**40, window=1)",
        "v2s.PrefixMonitor.from_formula(v2s.parse('F_[0,2](a)'), num_envs=2**40)",
    ],
)
def test_huge_monitor_sizes_are_refused_with_an_exception(construct: str) -> None:
    """Run in a child process: an allocation failure aborts the interpreter."""
    out = run_in_child(
        f"""
        try:
            {construct}
        except ValueError as e:
            print("refused:", e)
        else:
            print("accepted")
        """
    )
    assert out.startswith("refused:") and "allocate" in out, out


# --- nesting: a clear error, never a stack overflow (issue 9) --------------------------------

NESTING_LIMIT = 256
"""The parser's documented limit on operator nesting (``MAX_DEPTH`` in rust/formula.rs)."""

TOO_DEEP = [
    '"NOT " * 20000 + "a"',
    '"F_[0,1](" * 5000 + "a" + ")" * 5000',
    '"G_[0,1] " * 5000 + "a"',
    '"a -> " * 20000 + "b"',
    '"a AND (" * 5000 + "b" + ")" * 5000',
    '"(a OR NOT " * 3000 + "b" + ")" * 3000',
    f'"NOT " * {NESTING_LIMIT + 1} + "a"',
]


@pytest.mark.parametrize("text", TOO_DEEP)
def test_too_deep_formulas_are_a_parse_error_naming_the_limit(text: str) -> None:
    out = run_in_child(
        f"""
        for make in (v2s.parse, lambda t: v2s.Bank([t]), lambda t: v2s.PrefixMonitor.from_formula(t, 1)):
            try:
                make({text})
            except v2s.ParseError as e:
                print("refused", isinstance(e, ValueError), e.position, e)
            else:
                print("accepted")
        """
    )
    lines = out.splitlines()
    assert len(lines) == 3, out
    for line in lines:
        assert line.startswith("refused True "), line
        assert f"deeper than {NESTING_LIMIT} operators" in line, line


def test_deep_parentheses_alone_are_no_nesting() -> None:
    out = run_in_child(
        """
        f = v2s.parse("(" * 10000 + "a" + ")" * 10000)
        print(str(f), f.tree())
        try:
            v2s.parse("(" * 10000 + "a" + ")" * 9999)
        except v2s.ParseError as e:
            print(e.position, e.token == "", "expected ')'" in str(e))
        """
    )
    assert out.splitlines() == ["a ('pred', 'a', ())", "20000 True True"]


@pytest.mark.parametrize(
    "text",
    [
        "NOT " * NESTING_LIMIT + "a",
        "F_[0,1](" * NESTING_LIMIT + "a" + ")" * NESTING_LIMIT,
        "a AND (" * NESTING_LIMIT + "b" + ")" * NESTING_LIMIT,
        "a -> " * NESTING_LIMIT + "b",
        "(a OR NOT " * (NESTING_LIMIT // 2) + "b" + ")" * (NESTING_LIMIT // 2),
    ],
)
def test_formulas_at_the_limit_go_through_every_walk(text: str) -> None:
    """At the limit, the kernel and the Python walks over its trees all work."""
    out = run_in_child(
        f"""
        import pickle
        import numpy as np
        from video2stl import reference as ref
        from video2stl.grounding.temporal import is_temporal_free, symbols_of
        from video2stl.spec.formula_tree import preorder, render, symbolic_span
        from video2stl.spec.grammar import conjuncts
        from video2stl.spec.ontology import ontology_for
        from video2stl.spec.validator import check_formula
        f = v2s.parse({text!r})
        verdict = check_formula({text!r}, ontology_for("manipulation"), candidate_id="deep")
        assert verdict.formula == f and verdict.status == "rejected", verdict
        tree = f.tree()
        assert v2s.parse(str(f)) == f and v2s.parse(render(tree)) == f
        assert pickle.loads(pickle.dumps(f)) == f and repr(f).startswith("Formula(")
        x = np.linspace(-1.0, 1.0, 4 * len(f.predicates)).reshape(4, len(f.predicates))
        bank = v2s.Bank([f])
        np.testing.assert_allclose(bank.robustness(x)[:, 0], ref.robustness(f, x, bank.predicates))
        assert bank.spans == [ref.span(f)] and str(symbolic_span(tree)) == str(f.span)
        print(len(list(preorder(tree))), len(conjuncts(tree)), is_temporal_free(tree), symbols_of(tree))
        """
    )
    assert out.strip(), out


# --- small things a user hit (issue 9, section 4) ---------------------------------------------


def test_hard_is_the_default_semantics_spelled_three_ways(bank: v2s.Bank) -> None:
    x = np.random.default_rng(3).normal(size=(2, 6, 2))
    plain = bank.robustness(x)
    for semantics in ("hard", v2s.Hard(), v2s.Hard):
        np.testing.assert_array_equal(bank.robustness(x, semantics=semantics), plain)
        np.testing.assert_array_equal(bank.rolling(x, window=2, semantics=semantics), bank.rolling(x, window=2))
    monitor = v2s.RollingMonitor(bank, num_envs=2, window=2, semantics=v2s.Hard())
    np.testing.assert_array_equal(monitor.push(x[:, 0]), bank.rolling(x[:, :1], window=2)[:, 0])


def test_soft_reductions_take_any_array_like() -> None:
    expected = v2s.smin_sp(np.array([[1.0, -2.0, 3.0]]), 2.0)
    for z in ([[1, -2, 3]], ((1.0, -2.0, 3.0),), np.array([[1, -2, 3]], dtype=np.int32)):
        np.testing.assert_array_equal(v2s.smin_sp(z, 2.0), expected)
    np.testing.assert_array_equal(v2s.smax_sp([True, False], 1.0), v2s.smax_sp(np.array([1.0, 0.0]), 1.0))
    with pytest.raises(TypeError, match="z must be an array of numbers"):
        v2s.smin_sp(["a", "b"], 1.0)
    with pytest.raises(ValueError, match="at least one dimension"):
        v2s.smax_sp(3.0, 1.0)


def test_parameter_range_is_the_bound_range() -> None:
    assert v2s.parse("F_[0,H](a)", params={"H": 2**63}).span == 2**63
    assert v2s.parse("F_[0,H](a)", params={"H": 2**64 - 1}).span == v2s.parse(f"F_[0,{2**64 - 1}](a)").span
    for huge in (2**64, 10**30):
        with pytest.raises(ValueError, match=r"'H'|\"H\"") as info:
            v2s.parse("F_[0,H](a)", params={"H": huge})
        assert "out of range" in str(info.value) and "integer" not in str(info.value)
    with pytest.raises(ValueError, match="non-negative"):
        v2s.parse("F_[0,H](a)", params={"H": -(2**70)})
    assert v2s.parse("F_[0,H](a)", params={"H": np.int64(7)}).span == 7
    assert v2s.parse("F_[0,H](a)", params={"H": np.uint64(2**64 - 1)}).span == 2**64 - 1
    with pytest.raises(TypeError, match="must be an integer"):
        v2s.parse("F_[0,H](a)", params={"H": np.float64(3.0)})  # type: ignore[dict-item]


def test_the_package_exceptions_share_one_base() -> None:
    from video2stl.datasets import DatasetError
    from video2stl.grounding.quantiles import GroundingError
    from video2stl.spec.cache import OfflineCacheMiss
    from video2stl.spec.client import ClientError
    from video2stl.spec.loading import SpecFormatError
    from video2stl.spec.stages import ReplyRejected, StageError
    from video2stl.spec.trace_checks import AtomSyntaxError

    for cls in (
        v2s.ParseError, DatasetError, GroundingError, OfflineCacheMiss, ClientError, SpecFormatError,
        ReplyRejected, StageError, AtomSyntaxError,
    ):
        assert issubclass(cls, v2s.Video2STLError), cls
    with pytest.raises(v2s.Video2STLError):
        v2s.parse("a AND")
    assert issubclass(v2s.ParseError, ValueError)
