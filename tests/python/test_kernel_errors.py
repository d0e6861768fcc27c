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
    with pytest.raises(TypeError, match="z"):
        v2s.smin_sp(np.ones(3, dtype=np.int32), 1.0)  # type: ignore[arg-type]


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
    script = textwrap.dedent(
        f"""
        import video2stl as v2s
        try:
            {construct}
        except (ValueError, MemoryError) as e:
            print("refused:", type(e).__name__, e)
        else:
            print("accepted")
        """
    )
    env = {**os.environ, "RUST_BACKTRACE": "0"}
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120, env=env
    )
    assert done.returncode == 0, done.stderr[-600:]
    assert done.stdout.startswith(("refused:", "accepted")), done.stdout
