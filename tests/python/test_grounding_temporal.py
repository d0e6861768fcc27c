"""Temporal grounding (paper Sec. 4.3): symbolic bounds from event delays with known values."""

from __future__ import annotations

import math

import numpy as np
import pytest

import video2stl as v2s
from video2stl.grounding import GroundingConfig, GroundingError
from video2stl.grounding.artifact import BoundRecord
from video2stl.grounding.quantiles import extended_quantile
from video2stl.grounding.temporal import ground_bounds, next_true, persistence, run_lengths

PREDICATES = ["a", "b", "c"]
CONFIG = GroundingConfig()


def _trace(length: int, true_from: dict[int, tuple[int, int]]) -> np.ndarray:
    """Margins ``[T, 3]``: column ``p`` is +1 on ``[start, stop)`` and -1 elsewhere."""
    margins = -np.ones((length, len(PREDICATES)))
    for column, (start, stop) in true_from.items():
        margins[start:stop, column] = 1.0
    return margins


def _bounds(formulas: dict[str, str], margins: list[np.ndarray], domain: str = "manipulation",
            config: GroundingConfig = CONFIG,
            fixed: dict[str, BoundRecord] | None = None) -> dict[str, BoundRecord]:
    parsed = {k: v2s.parse(text) for k, text in formulas.items()}
    records = ground_bounds(parsed, margins, PREDICATES, domain, config, fixed)
    return {r.symbol: r for r in records}


def test_sequence_bounds_are_quantiles_of_stage_delays() -> None:
    rng = np.random.default_rng(0)
    onsets = rng.integers(3, 30, size=40)
    gaps = rng.integers(0, 12, size=40)
    margins = [_trace(60, {0: (int(s), 60), 1: (int(s + g), int(s + g) + 2)})
               for s, g in zip(onsets, gaps, strict=True)]
    found = _bounds({"phi": "F_[0,H](a AND F_[0,h](b))"}, margins)
    assert found["H"].value == math.ceil(np.quantile(onsets, 0.95))
    assert found["h"].value == math.ceil(np.quantile(gaps, 0.95))
    assert found["H"].kind == found["h"].kind == "deadline"
    assert found["h"].n_trajectories == 40 and found["h"].n_samples == 40
    # the grounded formula holds on (at least) 95 % of the grounding traces
    formula = v2s.parse("F_[0,H](a AND F_[0,h](b))", params={k: r.value for k, r in found.items()})
    bank = v2s.Bank([formula], predicates=PREDICATES)
    satisfied = np.mean([bank.robustness(m)[0, 0] >= 0 for m in margins])
    assert satisfied >= 0.95


def test_a_shared_symbol_takes_the_largest_occurrence_quantile() -> None:
    margins = [_trace(50, {0: (5 + i % 3, 50), 1: (20 + i % 5, 50)}) for i in range(20)]
    found = _bounds({"p1": "F_[0,H](a)", "p2": "F_[0,H](b)"}, margins)
    assert found["H"].value == math.ceil(np.quantile([20 + i % 5 for i in range(20)], 0.95))
    assert len(found["H"].occurrences) == 2


def test_unreached_stages_are_counted_not_fitted() -> None:
    margins = [_trace(30, {0: (4, 30)}) for _ in range(5)] + [_trace(30, {}) for _ in range(2)]
    found = _bounds({"phi": "F_[0,H](a)"}, margins)
    assert found["H"].value == 4 and found["H"].n_samples == 5
    assert "(2 unreached)" in found["H"].occurrences[0]


def test_unobserved_bound_falls_back_to_the_longest_trajectory() -> None:
    margins = [_trace(30, {}), _trace(41, {})]
    found = _bounds({"phi": "F_[0,H](a)"}, margins)
    assert found["H"].source == "unobserved" and found["H"].value == 40
    assert found["H"].note is not None


def test_persistence_bound_is_a_low_quantile_of_hold_durations() -> None:
    durations = np.arange(10, 30)
    margins = [_trace(40, {0: (0, int(d))}) for d in durations]
    found = _bounds({"phi": "G_[0,H](a)"}, margins)
    assert found["H"].kind == "persistence"
    assert found["H"].value == math.floor(np.quantile(durations - 1, 0.05))


def test_a_persistence_never_violated_is_unbounded() -> None:
    margins = [_trace(25, {0: (0, 25)}), _trace(35, {0: (0, 35)})]
    found = _bounds({"phi": "G_[0,H](a)"}, margins)
    assert found["H"].value == 34 and "never violated" in (found["H"].note or "")


def test_terminal_stability_uses_the_longest_run() -> None:
    margins = []
    for i in range(10):
        trace = _trace(60, {0: (10 + i, 10 + i + 2)})       # a short early blip of `a`
        trace[30 + i: 30 + i + 15, 0] = 1.0                  # the long run: 15 steps
        margins.append(trace)
    found = _bounds({"phi": "F_[0,H](G_[0,h](a))"}, margins)
    assert found["h"].value == 14
    assert found["H"].value == math.ceil(np.quantile(30 + np.arange(10), 0.95))


def test_response_bound_is_observed_after_each_premise() -> None:
    trace = _trace(40, {})
    for start in (5, 15, 25):
        trace[start, 0] = 1.0          # premise a
        trace[start + 3, 1] = 1.0      # b three steps later
    found = _bounds({"phi": "G_[0,H](a -> F_[0,h](b))"}, [trace])
    assert found["h"].value == 3 and found["h"].n_samples == 3
    # H bounds a G over a temporal operand: grounded after h from the operand's truth, which
    # holds at every step, so H is unbounded by the data (the longest trace minus one)
    assert found["H"].kind == "persistence" and found["H"].value == 39


def test_locomotion_formulas_are_observed_after_the_warm_up() -> None:
    trace = _trace(100, {})
    trace[[10, 60, 70, 80, 90], 0] = 1.0   # gaps of 10 after the warm-up, 50 inside it
    config = GroundingConfig(warmup_steps=50)
    found = _bounds({"phi": "G_[0,H](F_[0,h](a))"}, [trace], domain="locomotion", config=config)
    assert 5 < found["h"].value <= 10


def test_fixed_bounds_are_kept_and_others_fitted() -> None:
    margins = [_trace(30, {0: (3, 30), 1: (6, 30)}) for _ in range(3)]
    fixed = {"H": BoundRecord(symbol="H", value=12, kind="deadline", quantile=None,
                              n_trajectories=0, n_samples=0, occurrences=[], source="preset")}
    found = _bounds({"phi": "F_[0,H](a AND F_[0,h](b))"}, margins, fixed=fixed)
    assert found["H"].value == 12 and found["H"].source == "preset"
    assert found["h"].value == 3 and found["h"].source == "data"


def test_a_symbolic_lower_bound_is_refused() -> None:
    with pytest.raises(GroundingError, match="lower bound 'L'"):
        _bounds({"phi": "F_[L,H](a)"}, [_trace(10, {0: (2, 10)})])


def test_helpers() -> None:
    holds = np.array([False, True, True, False, True])
    assert next_true(holds).tolist() == [1, 1, 2, 4, 4, -1]
    assert run_lengths(holds).tolist() == [0, 2, 1, 0, 1]
    values, violated = persistence(holds, np.array([0, 1, 2, 4]), 0, holds.size)
    assert violated == 1 and values.tolist() == [1.0, 0.0, math.inf]
    assert extended_quantile(np.array([1.0, 2.0, 3.0]), 0.5) == 2.0
    assert extended_quantile(np.array([-math.inf, 1.0, 2.0]), 0.25) == -math.inf
    assert extended_quantile(np.array([1.0, 2.0, math.inf]), 0.75) == math.inf
    assert extended_quantile(np.array([1.0, 2.0, math.inf]), 0.5) == 2.0
