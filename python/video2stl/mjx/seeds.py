"""Evaluation files of several training seeds as one table, mean ± std over seeds (issue 8).

``video2stl brax eval`` writes one ``<method>.json`` per trained policy (paper Sec. 5.1,
"Evaluation Metrics": per commanded velocity the survival rate, the velocity-tracking success
rate and the cost of transport over 20 rollouts). :func:`aggregate_seeds` combines the files of
one method trained with different PPO seeds: per command, the mean and the standard deviation
over seeds (``ddof`` 0, as ``video2stl maniskill table`` reports its seeds) of each seed's success
rate, survival rate, mean CoT and mean forward velocity. A seed whose rollouts all fell has no
CoT at that command; it is left out of that cell, and the cell says over how many seeds it is.

The files must describe the same experiment: one method, the same commanded velocities, the
same protocol (rollouts, steps, warm-up, reset noise) and distinct training seeds. The training
seed is read from the file's ``ppo_settings.seed`` (the settings the policy was trained with).
The env steps may differ (runs stopped where machine time ran out); the table lists each seed's.

:func:`load_seeds_record` reads such an aggregate back from its JSON (``brax seeds --json``) and
:func:`write_seeds_plot` draws several methods' aggregates in one figure: success and CoT per
command, mean ± std over seeds, beside the paper's figures at 400M steps.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from video2stl.spec.atomic_io import write_png_atomic

PROTOCOL_KEYS = ("episodes_per_velocity", "steps_per_episode", "warmup_steps", "init_joint_noise")
"""Keys of an evaluation file that must agree across the seeds of one table."""
RESULT_KEYS = ("command", "survival", "success", "cot_mean", "forward_velocity_mean")

PAPER_COLUMNS: Mapping[str, str] = {
    "heuristic": "Heuristic",
    "locomotion_gpt": "Video2STL (GPT-5.6)",
    "locomotion_qwen": "Video2STL (Qwen 3.8)",
}
"""The paper's column (Table ``locomotion_main_results``) for each method name of ours."""

PAPER_LOCOMOTION: Mapping[str, Mapping[float, tuple[float, float]]] = {
    "Heuristic": {0.3: (100, 1.20), 0.5: (100, 1.00), 0.7: (100, 1.00), 1.0: (100, 1.20),
                  1.3: (100, 1.30), 1.6: (100, 1.40), 1.9: (100, 1.40), 2.0: (5, 1.40),
                  2.1: (0, 1.40)},
    "Video2STL (GPT-5.6)": {0.3: (100, 2.63), 0.5: (100, 1.80), 0.7: (100, 1.52),
                            1.0: (100, 1.26), 1.3: (100, 1.17), 1.6: (100, 1.12),
                            1.9: (100, 1.13), 2.0: (100, 1.13), 2.1: (100, 1.15)},
    "Video2STL (Qwen 3.8)": {0.3: (100, 2.63), 0.5: (100, 1.86), 0.7: (100, 1.58),
                             1.0: (100, 1.37), 1.3: (100, 1.22), 1.6: (100, 0.92),
                             1.9: (100, 0.98), 2.0: (100, 1.00), 2.1: (100, 1.02)},
}
"""Success (%) and CoT per commanded velocity at 400M steps, Table ``locomotion_main_results``
of the paper (survival is 100 % in every cell there)."""


@dataclass(frozen=True)
class SeedEvaluation:
    """One evaluation file: the method, its training seed and its per-command results."""

    path: str
    method: str
    train_seed: int
    env_steps: int
    protocol: tuple[tuple[str, Any], ...]
    results: tuple[Mapping[str, float], ...]

    @property
    def commands(self) -> tuple[float, ...]:
        return tuple(float(r["command"]) for r in self.results)


@dataclass(frozen=True)
class Spread:
    """Mean and standard deviation over the ``n`` seeds that have a value."""

    mean: float
    std: float
    n: int

    @staticmethod
    def of(values: Sequence[float]) -> Spread:
        kept = np.asarray([v for v in values if math.isfinite(v)], dtype=np.float64)
        if kept.size == 0:
            return Spread(float("nan"), float("nan"), 0)
        return Spread(float(kept.mean()), float(kept.std()), int(kept.size))


@dataclass(frozen=True)
class CommandAggregate:
    """Every metric at one commanded velocity, over the seeds."""

    command: float
    success: Spread
    survival: Spread
    cot: Spread
    forward_velocity: Spread


@dataclass(frozen=True)
class SeedAggregate:
    """One method over several training seeds (see the module doc)."""

    method: str
    seeds: tuple[int, ...]
    env_steps: tuple[int, ...]
    files: tuple[str, ...]
    protocol: tuple[tuple[str, Any], ...]
    commands: tuple[CommandAggregate, ...]


def _require(data: Mapping[str, Any], key: str, where: str) -> Any:
    if key not in data:
        raise ValueError(f"{where}: missing key {key!r}")
    return data[key]


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _is_integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _read_object(path: str | os.PathLike[str], kind: str) -> tuple[dict[str, Any], str]:
    """The JSON object in ``path`` and the path as text; errors name the file."""
    source = Path(path)
    if not source.is_file():
        raise FileNotFoundError(f"{kind} file {str(source)!r} does not exist")
    try:
        data = json.loads(source.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{source}: not JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{source}: expected a JSON object, got {type(data).__name__}")
    return data, str(source)


def load_seed_evaluation(path: str | os.PathLike[str]) -> SeedEvaluation:
    """Read a ``video2stl brax eval`` file; the error names the file and the bad key."""
    data, where = _read_object(path, "evaluation")
    settings = _require(data, "ppo_settings", where)
    if not isinstance(settings, dict) or not isinstance(settings.get("seed"), int):
        raise ValueError(f"{where}: ppo_settings.seed is missing, so the training seed is unknown")
    results = _require(data, "results", where)
    if not isinstance(results, list) or not results:
        raise ValueError(f"{where}: results must be a non-empty list of per-command records")
    rows: list[Mapping[str, float]] = []
    for index, row in enumerate(results):
        at = f"{where}: results[{index}]"
        if not isinstance(row, dict):
            raise ValueError(f"{at}: expected an object")
        values = {}
        for key in RESULT_KEYS:
            value = _require(row, key, at)
            if not _is_number(value):
                raise ValueError(f"{at}.{key}: expected a number, got {value!r}")
            values[key] = float(value)
        rows.append(values)
    env_steps = _require(data, "env_steps", where)
    if not _is_integer(env_steps):
        raise ValueError(f"{where}: env_steps must be an integer, got {env_steps!r}")
    protocol = tuple((key, _require(data, key, where)) for key in PROTOCOL_KEYS)
    return SeedEvaluation(where, str(_require(data, "method", where)), int(settings["seed"]),
                          env_steps, protocol, tuple(rows))


def aggregate_seeds(evaluations: Sequence[SeedEvaluation]) -> SeedAggregate:
    """Mean ± std over the seeds, per command; refuses files that are not one experiment."""
    if not evaluations:
        raise ValueError("no evaluation files given")
    first = evaluations[0]
    seen: dict[int, str] = {}
    for ev in evaluations:
        if ev.method != first.method:
            raise ValueError(f"{ev.path}: method {ev.method!r}, but {first.path} has "
                             f"{first.method!r}; aggregate one method at a time")
        if ev.commands != first.commands:
            raise ValueError(f"{ev.path}: commanded velocities {list(ev.commands)} differ from "
                             f"{first.path}'s {list(first.commands)}")
        for (key, value), (_, expected) in zip(ev.protocol, first.protocol, strict=True):
            if value != expected:
                raise ValueError(f"{ev.path}: {key} = {value!r}, but {first.path} has "
                                 f"{expected!r}")
        if ev.train_seed in seen:
            raise ValueError(f"{ev.path}: training seed {ev.train_seed} is also the seed of "
                             f"{seen[ev.train_seed]}")
        seen[ev.train_seed] = ev.path
    commands = []
    for i, command in enumerate(first.commands):
        rows = [ev.results[i] for ev in evaluations]
        commands.append(CommandAggregate(
            command,
            Spread.of([r["success"] for r in rows]),
            Spread.of([r["survival"] for r in rows]),
            Spread.of([r["cot_mean"] for r in rows]),
            Spread.of([r["forward_velocity_mean"] for r in rows])))
    return SeedAggregate(first.method, tuple(ev.train_seed for ev in evaluations),
                         tuple(ev.env_steps for ev in evaluations),
                         tuple(ev.path for ev in evaluations), first.protocol, tuple(commands))


def _percent(spread: Spread) -> str:
    return f"{100 * spread.mean:.0f} ± {100 * spread.std:.0f} %"


def _cot(spread: Spread, seeds: int) -> str:
    if spread.n == 0:
        return "–"
    text = f"{spread.mean:.2f} ± {spread.std:.2f}"
    return text if spread.n == seeds else f"{text} ({spread.n} of {seeds} seeds)"


def seeds_table(aggregate: SeedAggregate) -> str:
    """A Markdown table: per command, mean ± std over seeds, and the paper's figures."""
    column = PAPER_COLUMNS.get(aggregate.method)
    paper = PAPER_LOCOMOTION.get(column, {}) if column else {}
    n = len(aggregate.seeds)
    steps = ", ".join(f"seed {s}: {e:,}" for s, e in zip(aggregate.seeds, aggregate.env_steps,
                                                          strict=True))
    lines = [f"**{aggregate.method}, {n} training seeds (env steps: {steps})**", "",
             "| v_x (m/s) | success | survival | CoT | mean v_x (m/s) |"
             + (f" paper {column}: succ. / CoT |" if paper else ""),
             "|---|---|---|---|---|" + ("---|" if paper else "")]
    for c in aggregate.commands:
        row = (f"| {c.command:.1f} | {_percent(c.success)} | {_percent(c.survival)} | "
               f"{_cot(c.cot, n)} | {c.forward_velocity.mean:.2f} ± {c.forward_velocity.std:.2f} |")
        if paper:
            cited = paper.get(round(c.command, 2))
            row += f" {cited[0]:.0f} % / {cited[1]:.2f} |" if cited else " |"
        lines.append(row)
    lines += ["", "Mean ± standard deviation over the training seeds (ddof 0) of each seed's "
              "rate or mean; files: " + ", ".join(aggregate.files) + "."]
    return "\n".join(lines) + "\n"


def _spread_record(spread: Spread) -> dict[str, float | int | None]:
    finite = spread.n > 0
    return {"mean": spread.mean if finite else None, "std": spread.std if finite else None,
            "seeds": spread.n}


def seeds_record(aggregate: SeedAggregate) -> dict[str, Any]:
    """The aggregate as a JSON-ready dict (``None`` where no seed has a value)."""
    return {
        "method": aggregate.method, "seeds": list(aggregate.seeds),
        "env_steps": list(aggregate.env_steps), "files": list(aggregate.files),
        "protocol": dict(aggregate.protocol), "std": "over training seeds, ddof 0",
        "results": [{"command": c.command, "success": _spread_record(c.success),
                     "survival": _spread_record(c.survival), "cot": _spread_record(c.cot),
                     "forward_velocity": _spread_record(c.forward_velocity)}
                    for c in aggregate.commands],
    }


def _spread_from(record: Any, where: str) -> Spread:
    if not isinstance(record, dict):
        raise ValueError(f"{where}: expected an object with mean, std and seeds")
    n = _require(record, "seeds", where)
    if not _is_integer(n) or n < 0:
        raise ValueError(f"{where}.seeds: expected a count of seeds, got {n!r}")
    values = []
    for key in ("mean", "std"):
        value = _require(record, key, where)
        if value is None and n == 0:
            values.append(float("nan"))
        elif _is_number(value) and n > 0:
            values.append(float(value))
        else:
            raise ValueError(f"{where}.{key}: expected a number over {n} seeds "
                             f"(null only over 0), got {value!r}")
    return Spread(values[0], values[1], n)


def load_seeds_record(path: str | os.PathLike[str]) -> SeedAggregate:
    """Read an aggregate written by :func:`seeds_record`; the error names the file and key."""
    data, where = _read_object(path, "seeds")
    seeds = _require(data, "seeds", where)
    env_steps = _require(data, "env_steps", where)
    lists = isinstance(seeds, list) and isinstance(env_steps, list)
    if not lists or not seeds or len(seeds) != len(env_steps) \
            or not all(_is_integer(v) for v in [*seeds, *env_steps]):
        raise ValueError(f"{where}: seeds and env_steps must be equally long, non-empty lists "
                         f"of integers, got {seeds!r} and {env_steps!r}")
    results = _require(data, "results", where)
    if not isinstance(results, list) or not results:
        raise ValueError(f"{where}: results must be a non-empty list of per-command records")
    commands = []
    for index, row in enumerate(results):
        at = f"{where}: results[{index}]"
        if not isinstance(row, dict):
            raise ValueError(f"{at}: expected an object")
        command = _require(row, "command", at)
        if not _is_number(command):
            raise ValueError(f"{at}.command: expected a number, got {command!r}")
        commands.append(CommandAggregate(
            float(command), *(_spread_from(_require(row, key, at), f"{at}.{key}")
                              for key in ("success", "survival", "cot", "forward_velocity"))))
    files = data.get("files", [])
    protocol = data.get("protocol", {})
    return SeedAggregate(str(_require(data, "method", where)), tuple(seeds), tuple(env_steps),
                         tuple(str(f) for f in files) if isinstance(files, list) else (),
                         tuple(protocol.items()) if isinstance(protocol, dict) else (),
                         tuple(commands))


def _steps_label(env_steps: Sequence[int]) -> str:
    return " / ".join(f"{steps / 1e6:.1f}M" for steps in env_steps)


def write_seeds_plot(path: str | os.PathLike[str],
                     aggregates: Sequence[SeedAggregate]) -> Path:
    """Success (%) and CoT against the command, mean ± std over seeds, one colour per method;
    the paper's figures for the same method (Table ``locomotion_main_results``) dashed."""
    if not aggregates:
        raise ValueError("no seed aggregates to plot")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(11, 3.9))
    for index, aggregate in enumerate(aggregates):
        colour = f"C{index}"
        v = [c.command for c in aggregate.commands]
        label = (f"{aggregate.method}, {len(aggregate.seeds)} seeds "
                 f"({_steps_label(aggregate.env_steps)})")
        axes[0].errorbar(v, [100 * c.success.mean for c in aggregate.commands],
                         yerr=[100 * c.success.std for c in aggregate.commands], marker="o",
                         capsize=3, color=colour, label=label)
        axes[1].errorbar(v, [c.cot.mean for c in aggregate.commands],
                         yerr=[c.cot.std for c in aggregate.commands], marker="o", capsize=3,
                         color=colour, label=label)
        column = PAPER_COLUMNS.get(aggregate.method)
        paper = PAPER_LOCOMOTION.get(column, {}) if column else {}
        cited = [(c, paper[round(c, 2)]) for c in v if round(c, 2) in paper]
        if cited:
            for axis, pick in ((axes[0], 0), (axes[1], 1)):
                axis.plot([c for c, _ in cited], [row[pick] for _, row in cited],
                          linestyle="--", marker="x", color=colour, alpha=0.7,
                          label=f"paper: {column}, 400M")
    for axis, label in zip(axes, ("success (%)", "cost of transport"), strict=True):
        axis.set_xlabel("commanded v_x (m/s)")
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
    axes[0].set_ylim(-5, 105)
    axes[1].legend(fontsize=7)
    figure.suptitle("mean ± std over training seeds", fontsize=9)
    figure.tight_layout()
    target = write_png_atomic(path, figure)
    plt.close(figure)
    return target


def seed_fields(meta: Mapping[str, Any], eval_seed: int) -> dict[str, int | None]:
    """The seed keys of an evaluation file: ``seed`` the policy's PPO training seed (from the
    checkpoint's settings; ``None`` if it has none) and ``eval_seed`` the rollouts' seed."""
    settings = meta.get("settings")
    train_seed = settings.get("seed") if isinstance(settings, Mapping) else None
    return {"seed": int(train_seed) if isinstance(train_seed, int) else None,
            "eval_seed": int(eval_seed)}
