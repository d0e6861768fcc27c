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


def load_seed_evaluation(path: str | os.PathLike[str]) -> SeedEvaluation:
    """Read a ``video2stl brax eval`` file; the error names the file and the bad key."""
    source = Path(path)
    if not source.is_file():
        raise FileNotFoundError(f"evaluation file {str(source)!r} does not exist")
    try:
        data = json.loads(source.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{source}: not JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{source}: expected a JSON object, got {type(data).__name__}")
    where = str(source)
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
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ValueError(f"{at}.{key}: expected a number, got {value!r}")
            values[key] = float(value)
        rows.append(values)
    env_steps = _require(data, "env_steps", where)
    if not isinstance(env_steps, int) or isinstance(env_steps, bool):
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


def seed_fields(meta: Mapping[str, Any], eval_seed: int) -> dict[str, int | None]:
    """The seed keys of an evaluation file: ``seed`` the policy's PPO training seed (from the
    checkpoint's settings; ``None`` if it has none) and ``eval_seed`` the rollouts' seed."""
    settings = meta.get("settings")
    train_seed = settings.get("seed") if isinstance(settings, Mapping) else None
    return {"seed": int(train_seed) if isinstance(train_seed, int) else None,
            "eval_seed": int(eval_seed)}
