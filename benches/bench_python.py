"""Python comparison bench for issue 2's workloads W1-W3 (paper Sec. 4.5-4.6).

Runs each workload through the ``video2stl`` bindings, through a vectorised numpy implementation
written here (sliding-window views, one array operation per formula node), and, when ``rtamt`` is
installed, through RTAMT's discrete-time monitors; prints one markdown table with the time per
call, the throughput, how many times slower than ``video2stl`` each one is, and the largest
difference from ``video2stl``'s output (a semantics check riding along with the timing).

    python benches/bench_python.py            # the full workloads
    python benches/bench_python.py --quick    # a smoke run on small sizes

Workloads (issue 2): W1 the full robustness signal of
``F_[0,200](a AND F_[0,50](b AND F_[0,50](c)))`` over T = 1e5 random-walk samples, hard and
Boltzmann(10); W2 one env pushed sample by sample through a rolling monitor of
``G_[0,30](F_[0,20](a))`` with window 50; W3 ``RollingMonitor.push`` for 2048 envs, window 50,
``F_[0,10](a AND F_[0,10](b))``, the same for 4096 envs and the paper's 8 PushCube formula shapes
(appendix, PushCube-v1), and ``PrefixMonitor.step`` for 4096 envs and a 3-stage backbone.
All data are seeded random walks.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.lib.stride_tricks import sliding_window_view

import video2stl as v2s

FloatArray = npt.NDArray[np.float64]
Tree = tuple[object, ...]

W1_FORMULA = "F_[0,200](a AND F_[0,50](b AND F_[0,50](c)))"
W2_FORMULA = "G_[0,30](F_[0,20](a))"
W3_FORMULA = "F_[0,10](a AND F_[0,10](b))"
WINDOW = 50
BETA = 10.0

# PushCube-v1 (paper appendix, phi_1..phi_8) with H_task = 50 and h_* between 10 and 20.
PUSHCUBE_PARAMS = {"H_task": 50, "h_engage": 10, "h_goal": 20, "h_progress": 15, "h_settle": 10}
PUSHCUBE_BANK = [
    "F_[0,H_task](Near(e,o) AND F_[0,h_engage](Engaged(e,o)))",
    "F_[0,H_task](Toward_goal(o) AND F_[0,h_goal](At_goal(o)))",
    "F_[0,H_task](Engaged(e,o) AND F_[0,h_progress](Toward_goal(o) AND F_[0,h_goal](At_goal(o))))",
    "F_[0,H_task](Displaced(o)) AND F_[0,H_task](Toward_goal(o))",
    "G_[0,H_task](On_support(o,s))",
    "F_[0,H_task](At_goal(o) AND F_[0,h_settle](Static(o)))",
    "F_[0,H_task](Toward_goal(o) AND F_[0,h_goal](At_goal(o) AND F_[0,h_settle](Static(o))))",
    "F_[0,H_task](Toward_goal(o) AND F_[0,h_goal](At_goal(o))) AND G_[0,H_task](On_support(o,s))",
]
PUSHCUBE_BACKBONE = PUSHCUBE_BANK[2]


# --- the vectorised numpy implementation -------------------------------------------------


def np_smax_sp(z: FloatArray, beta: float) -> FloatArray:
    """Sign-preserving Boltzmann max (paper Sec. 4.5) over the last axis, vectorised.

    BMax over the positive entries when the maximum is positive, over all entries when it is
    negative, 0 when it is 0; ``-inf`` entries have zero weight, ``+inf`` dominates.
    """
    top = z.max(axis=-1, keepdims=True)
    selected = (z > 0.0) | (top <= 0.0)
    finite = np.isfinite(z)
    shift = np.where(np.isfinite(top), top, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        weights = np.where(
            selected & finite, np.exp(beta * (np.where(finite, z, 0.0) - shift)), 0.0
        )
        mean = (weights * np.where(finite, z, 0.0)).sum(axis=-1) / weights.sum(axis=-1)
    top = top[..., 0]
    return np.where(np.isinf(top), top, np.where(top == 0.0, 0.0, mean))


def np_smin_sp(z: FloatArray, beta: float) -> FloatArray:
    """Sign-preserving Boltzmann min over the last axis: ``-smax_sp(-z)``."""
    return -np_smax_sp(-z, beta)


@dataclass(frozen=True)
class NumpyFormula:
    """A formula evaluated node by node with whole-array numpy operations.

    ``signal(x, count)`` gives the first ``count`` robustness values of ``x[..., T, P]``: a
    temporal node asks its operand for ``count + hi`` values, pads past the trace end with the
    empty-window value (``-inf`` for F, ``+inf`` for G) and reduces a sliding-window view.
    """

    tree: Tree
    columns: dict[str, int]
    beta: float | None

    def signal(self, x: FloatArray, count: int) -> FloatArray:
        return self._eval(self.tree, x, min(count, x.shape[-2]))

    def _reduce(self, stack: FloatArray, use_min: bool) -> FloatArray:
        if self.beta is None:
            reduced: FloatArray = stack.min(axis=-1) if use_min else stack.max(axis=-1)
            return reduced
        return np_smin_sp(stack, self.beta) if use_min else np_smax_sp(stack, self.beta)

    def _eval(self, node: Tree, x: FloatArray, count: int) -> FloatArray:
        kind = node[0]
        if kind == "pred":
            args = node[2]
            assert isinstance(args, tuple)
            name = f"{node[1]}({','.join(map(str, args))})" if args else str(node[1])
            return x[..., :count, self.columns[name]]
        if kind == "not":
            return -self._eval(_sub(node[1]), x, count)
        if kind in ("and", "or"):
            operands = node[1]
            assert isinstance(operands, tuple)
            stack = np.stack([self._eval(_sub(op), x, count) for op in operands], axis=-1)
            return self._reduce(stack, kind == "and")
        if kind == "implies":
            left, right = self._eval(_sub(node[1]), x, count), self._eval(_sub(node[2]), x, count)
            return self._reduce(np.stack([-left, right], axis=-1), False)
        lo, hi = int(str(node[1])), int(str(node[2]))
        child = self._eval(_sub(node[3]), x, min(count + hi, x.shape[-2]))
        fill = -np.inf if kind == "F" else np.inf
        pad = np.full((*child.shape[:-1], count + hi - child.shape[-1]), fill)
        padded = np.concatenate([child, pad], axis=-1)
        if self.beta is None:
            return window_extreme(padded[..., lo:], hi - lo + 1, count, kind == "G")
        windows = sliding_window_view(padded, hi - lo + 1, axis=-1)[..., lo : lo + count, :]
        return self._reduce(windows, kind == "G")


def window_extreme(z: FloatArray, width: int, count: int, use_min: bool) -> FloatArray:
    """``out[t] = min/max(z[t : t + width])`` for ``t < count`` by doubling: after ``k`` rounds
    ``table[i]`` reduces ``z[i : i + 2^k]``, and two overlapping power-of-two windows cover any
    width, so the cost is ``O(T log width)`` whole-array operations."""
    pick = np.minimum if use_min else np.maximum
    table, span = z[..., : count + width - 1], 1
    while 2 * span <= width:
        table = pick(table[..., :-span], table[..., span:])
        span *= 2
    return pick(table[..., :count], table[..., width - span : width - span + count])


def _sub(value: object) -> Tree:
    assert isinstance(value, tuple)
    return value


def numpy_formula(formula: v2s.Formula, columns: Sequence[str], beta: float | None) -> NumpyFormula:
    columns_index = {c: i for i, c in enumerate(columns)}
    return NumpyFormula(_bind_tree(formula.tree(), formula.params), columns_index, beta)


def _bind_tree(node: Tree, params: dict[str, int]) -> Tree:
    kind = node[0]
    if kind == "pred":
        return node
    if kind == "not":
        return ("not", _bind_tree(_sub(node[1]), params))
    if kind in ("and", "or"):
        operands = node[1]
        assert isinstance(operands, tuple)
        return (kind, tuple(_bind_tree(_sub(op), params) for op in operands))
    if kind == "implies":
        return ("implies", _bind_tree(_sub(node[1]), params), _bind_tree(_sub(node[2]), params))
    lo, hi = (params[b] if isinstance(b, str) else b for b in (node[1], node[2]))
    return (kind, lo, hi, _bind_tree(_sub(node[3]), params))


class NumpyRolling:
    """Rolling-window robustness (paper Sec. 4.6.1) for ``B`` envs with a numpy history buffer:
    each push shifts the buffer and re-evaluates every formula at the window's first sample."""

    def __init__(
        self, formulas: Sequence[NumpyFormula], num_envs: int, num_preds: int, window: int
    ):
        self.formulas = formulas
        self.buffer = np.zeros((num_envs, window + 1, num_preds))
        self.filled = 0

    def prefill(self, history: FloatArray) -> None:
        """Loads the last ``window + 1`` samples of ``history[S, B, P]`` as if pushed one by one."""
        kept = history[-self.buffer.shape[1] :]
        self.buffer[:, : kept.shape[0]] = np.moveaxis(kept, 0, 1)
        self.filled = kept.shape[0]

    def push(self, margins: FloatArray) -> FloatArray:
        length = self.buffer.shape[1]
        if self.filled < length:
            self.buffer[:, self.filled] = margins
            self.filled += 1
        else:
            self.buffer[:, :-1] = self.buffer[:, 1:]
            self.buffer[:, -1] = margins
        history = self.buffer[:, : self.filled]
        return np.stack([f.signal(history, 1)[..., 0] for f in self.formulas], axis=-1)


class NumpyPrefix:
    """Vectorised causal prefix monitor (paper Sec. 4.6.2) for a backbone whose windows all
    start at 0: the latest witness of each stage is all that matters."""

    def __init__(self, columns: Sequence[int], deadlines: Sequence[int], num_envs: int):
        self.columns, self.deadlines = list(columns), list(deadlines)
        self.latest = np.full((len(columns), num_envs), -1, dtype=np.int64)
        self.reached = np.zeros(num_envs, dtype=np.int64)
        self.t = 0

    def step(self, margins: FloatArray) -> FloatArray:
        before = self.reached.copy()
        for k, (column, deadline) in enumerate(zip(self.columns, self.deadlines, strict=True)):
            if k == 0:
                enter = np.full(self.reached.shape, self.t <= deadline)
            else:
                origin = self.latest[k - 1]
                enter = (origin >= 0) & (self.t <= origin + deadline)
            hit = enter & (margins[:, column] >= 0.0)
            self.latest[k] = np.where(hit, self.t, self.latest[k])
            self.reached = np.maximum(self.reached, np.where(hit, k + 1, 0))
        self.t += 1
        return (self.reached - before) / len(self.columns)


# --- RTAMT ----------------------------------------------------------------------------------


def rtamt_version() -> str | None:
    try:
        return importlib.metadata.version("rtamt")
    except importlib.metadata.PackageNotFoundError:
        return None


def rtamt_spec(text: str, variables: Sequence[str], past: bool = False) -> Any:
    import rtamt

    spec = rtamt.StlDiscreteTimeSpecification()
    for name in variables:
        spec.declare_var(name, "float")
    spec.declare_var("out", "float")
    spec.spec = f"out = {text}"
    spec.parse()
    if past:
        spec.pastify()
    return spec


# --- measurement ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Row:
    workload: str
    implementation: str
    semantics: str
    seconds: float
    unit: str
    items: float
    max_diff: float | None
    note: str = ""


def per_call(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``repeats`` calls (after one warm-up call)."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def random_walk(rng: np.random.Generator, shape: tuple[int, ...], axis: int) -> FloatArray:
    return np.cumsum(rng.normal(0.0, 0.1, size=shape), axis=axis) + rng.normal(
        0.0, 0.5, size=shape[-1]
    )


def max_diff(a: FloatArray, b: FloatArray) -> float:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    with np.errstate(invalid="ignore"):
        return float(np.max(np.where(same, 0.0, np.abs(a - b)), initial=0.0))


def w1(rows: list[Row], quick: bool, rng: np.random.Generator) -> None:
    steps = 2_000 if quick else 100_000
    repeats = 3 if quick else 15
    formula = v2s.parse(W1_FORMULA)
    bank = v2s.Bank([formula])
    x = random_walk(rng, (steps, len(bank.predicates)), axis=0)
    label = f"W1 T={steps}"
    for name, semantics, beta in (
        ("hard", "hard", None),
        ("Boltzmann(10)", v2s.Boltzmann(beta=BETA), BETA),
    ):
        ours = bank.robustness(x, semantics=semantics)
        seconds = per_call(partial(bank.robustness, x, semantics=semantics), repeats)
        rows.append(Row(label, "video2stl", name, seconds, "samples", steps, None))
        npf = numpy_formula(formula, bank.predicates, beta)
        theirs = npf.signal(x, steps)
        seconds = per_call(partial(npf.signal, x, steps), max(1, repeats // 3))
        rows.append(
            Row(label, "numpy", name, seconds, "samples", steps, max_diff(ours[:, 0], theirs))
        )
    if rtamt_version() is not None:
        spec = rtamt_spec(
            "eventually[0,200]((a>=0) and eventually[0,50]((b>=0) and eventually[0,50](c>=0)))",
            bank.predicates,
        )
        data = {
            "time": list(range(steps)),
            **{p: x[:, i].tolist() for i, p in enumerate(bank.predicates)},
        }
        start = time.perf_counter()
        result = spec.evaluate(data)
        seconds = time.perf_counter() - start
        theirs = np.array([value for _, value in result])
        ours = bank.robustness(x)[:, 0]
        rows.append(
            Row(
                label,
                "rtamt offline",
                "hard",
                seconds,
                "samples",
                steps,
                max_diff(ours, theirs),
                "1 run",
            )
        )


def drive(
    push: Callable[[FloatArray], FloatArray],
    stream: FloatArray,
    warmup: int,
    prefill: Callable[[FloatArray], None] | None = None,
) -> tuple[float, FloatArray]:
    """Feeds ``stream[:warmup]`` untimed (through ``prefill`` when given, else pushed), then
    pushes the rest one at a time; returns the median seconds per push and the timed outputs.
    (The median keeps a push that another process delayed from skewing the figure.)"""
    if prefill is None:
        for step in stream[:warmup]:
            push(step)
    else:
        prefill(stream[:warmup])
    outputs, times = [], []
    for step in stream[warmup:]:
        start = time.perf_counter()
        outputs.append(push(step))
        times.append(time.perf_counter() - start)
    return statistics.median(times), np.stack(outputs)


def median_push(update: Callable[[int], object], count: int) -> float:
    """Median seconds of ``update(t)`` over ``t = 0..count-1``, timed one call at a time."""
    times = []
    for t in range(count):
        start = time.perf_counter()
        update(t)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def w2(rows: list[Row], quick: bool, rng: np.random.Generator) -> None:
    pushes = 2_000 if quick else 100_000
    bank = v2s.Bank([W2_FORMULA])
    stream = random_walk(rng, (WINDOW + 1 + pushes, 1, 1), axis=0)
    label = "W2 1 env, window 50"
    monitor = v2s.RollingMonitor(bank, num_envs=1, window=WINDOW)
    seconds, ours = drive(monitor.push, stream, WINDOW + 1)
    rows.append(Row(label, "video2stl", "hard", seconds, "pushes", 1, None))

    npf = numpy_formula(bank.formulas[0], bank.predicates, None)
    rolling = NumpyRolling([npf], num_envs=1, num_preds=1, window=WINDOW)
    short = stream[: WINDOW + 1 + min(pushes, 20_000)]
    seconds, theirs = drive(rolling.push, short, WINDOW + 1, rolling.prefill)
    diff = max_diff(ours[: theirs.shape[0]], theirs)
    rows.append(Row(label, "numpy", "hard", seconds, "pushes", 1, diff))

    if rtamt_version() is not None:
        spec = rtamt_spec("always[0,30](eventually[0,20](a>=0))", ["a"], past=True)
        samples = [[("a", float(v))] for v in stream[: min(pushes, 5_000), 0, 0]]
        seconds = median_push(lambda t: spec.update(t, samples[t]), len(samples))
        note = "output delayed by the span, 50"
        rows.append(Row(label, "rtamt online (Python)", "hard", seconds, "pushes", 1, None, note))


def w3_rolling(rows: list[Row], quick: bool, rng: np.random.Generator) -> None:
    cases = [
        (f"W3 {W3_FORMULA}", [W3_FORMULA], {}, 64 if quick else 2048),
        ("W3 PushCube bank (8)", PUSHCUBE_BANK, PUSHCUBE_PARAMS, 64 if quick else 4096),
    ]
    timed = 10 if quick else 200
    for label, formulas, params, envs in cases:
        bank = v2s.Bank(formulas, params=params)
        num_preds = len(bank.predicates)
        stream = random_walk(rng, (WINDOW + 1 + timed, envs, num_preds), axis=0)
        label = f"{label}, B={envs}"
        for name, semantics, beta in (
            ("hard", "hard", None),
            ("Boltzmann(10)", v2s.Boltzmann(beta=BETA), BETA),
        ):
            monitor = v2s.RollingMonitor(bank, num_envs=envs, window=WINDOW, semantics=semantics)
            seconds, ours = drive(monitor.push, stream, WINDOW + 1)
            rows.append(Row(label, "video2stl", name, seconds, "env-steps", envs, None))
            npfs = [numpy_formula(f, bank.predicates, beta) for f in bank.formulas]
            rolling = NumpyRolling(npfs, envs, num_preds, WINDOW)
            short = stream[: WINDOW + 1 + min(timed, 20)]
            seconds, theirs = drive(rolling.push, short, WINDOW + 1, rolling.prefill)
            diff = max_diff(ours[: theirs.shape[0]], theirs)
            rows.append(Row(label, "numpy", name, seconds, "env-steps", envs, diff))
        if rtamt_version() is not None and len(formulas) == 1:
            rtamt_rolling(rows, label, stream, bank.predicates)


def rtamt_rolling(
    rows: list[Row], label: str, stream: FloatArray, predicates: Sequence[str]
) -> None:
    """RTAMT online, one monitor per env, on a hand-written past form of ``W3_FORMULA``:
    ``once[0,10]((once[10,10](a>=0)) and (once[0,10](b>=0)))`` is ``F_[0,10](a AND F_[0,10] b)``
    delayed by its span (RTAMT's ``pastify`` mis-delays operands of different depth)."""
    envs = min(stream.shape[1], 16)
    steps = min(stream.shape[0], 200)
    text = "once[0,10]((once[10,10](a>=0)) and (once[0,10](b>=0)))"
    specs = [rtamt_spec(text, predicates) for _ in range(envs)]
    samples = [
        [[(p, float(stream[t, env, i])) for i, p in enumerate(predicates)] for env in range(envs)]
        for t in range(steps)
    ]

    def step(t: int) -> None:
        for spec, sample in zip(specs, samples[t], strict=True):
            spec.update(t, sample)

    seconds = median_push(step, steps) * (stream.shape[1] / envs)
    rows.append(
        Row(
            label,
            "rtamt online (Python)",
            "hard",
            seconds,
            "env-steps",
            stream.shape[1],
            None,
            f"{envs} envs x {steps} steps, scaled",
        )
    )


def w3_prefix(rows: list[Row], quick: bool, rng: np.random.Generator) -> None:
    envs = 64 if quick else 4096
    timed = 20 if quick else 400
    formula = v2s.parse(PUSHCUBE_BACKBONE, params=PUSHCUBE_PARAMS)
    bank = v2s.Bank([formula])
    monitor = v2s.PrefixMonitor.from_formula(formula, num_envs=envs, predicates=bank.predicates)
    stream = random_walk(rng, (1 + timed, envs, len(bank.predicates)), axis=0) - 0.5
    label = f"W3 PrefixMonitor.step K={monitor.num_stages}, B={envs}"
    seconds, ours = drive(monitor.step, stream, 1)
    rows.append(Row(label, "video2stl", "hard", seconds, "env-steps", envs, None))
    columns = [bank.predicates.index(p) for p in ("Engaged(e,o)", "Toward_goal(o)", "At_goal(o)")]
    deadlines = [
        PUSHCUBE_PARAMS["H_task"],
        PUSHCUBE_PARAMS["h_progress"],
        PUSHCUBE_PARAMS["h_goal"],
    ]
    baseline = NumpyPrefix(columns, deadlines, envs)
    seconds, theirs = drive(baseline.step, stream, 1)
    rows.append(Row(label, "numpy", "hard", seconds, "env-steps", envs, max_diff(ours, theirs)))


# --- report -----------------------------------------------------------------------------------

HEADER = (
    "| workload | implementation | semantics | time per call | throughput "
    "| x slower than video2stl | max abs diff | note |"
)


def fmt_time(seconds: float) -> str:
    if seconds < 1e-3:
        return f"{seconds * 1e6:.2f} us"
    if seconds < 1.0:
        return f"{seconds * 1e3:.3f} ms"
    return f"{seconds:.2f} s"


def fmt_rate(rate: float, unit: str) -> str:
    for scale, suffix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if rate >= scale:
            return f"{rate / scale:.2f} {suffix}{unit}/s"
    return f"{rate:.1f} {unit}/s"


def report(rows: Sequence[Row]) -> str:
    kernel = {(r.workload, r.semantics): r.seconds for r in rows if r.implementation == "video2stl"}
    lines = [HEADER, "|" + "---|" * 8]
    for r in rows:
        base = kernel.get((r.workload, r.semantics))
        ratio = (
            "1" if r.implementation == "video2stl" else (f"{r.seconds / base:.1f}" if base else "-")
        )
        diff = "-" if r.max_diff is None else f"{r.max_diff:.1e}"
        lines.append(
            f"| {r.workload} | {r.implementation} | {r.semantics} | {fmt_time(r.seconds)} | "
            f"{fmt_rate(r.items / r.seconds, r.unit)} | {ratio} | {diff} | {r.note} |"
        )
    return "\n".join(lines)


def machine() -> str:
    rtamt = rtamt_version()
    return (
        f"{platform.machine()} {platform.system()} {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, "
        f"numpy {np.__version__}, video2stl {importlib.metadata.version('video2stl')}, "
        f"rtamt {rtamt if rtamt else 'not installed'}"
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--quick", action="store_true", help="small sizes, for a smoke run")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random-walk data")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    rows: list[Row] = []
    for workload in (w1, w2, w3_rolling, w3_prefix):
        workload(rows, args.quick, rng)
    print(machine())
    print(report(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
