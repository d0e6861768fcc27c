"""Evaluation summaries as committed files: ``results/maniskill/<task>/<method>.json`` (issue 7).

``<task>`` is the task's short name (``pushcube``, ...; the folder that also holds its expert data
and grounded bank); ``method`` is ``native`` for ManiSkill's dense reward or the grounded bank's name for the STL
reward. Next to each JSON lies ``<method>.pt``, the final policy weights it was evaluated with,
so the evaluation can be re-run (``video2stl maniskill eval TASK --policy <method>.pt``).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from video2stl.maniskill.evaluate import SuccessSummary
from video2stl.maniskill.tasks import task_spec
from video2stl.spec.atomic_io import write_json_atomic

RESULTS_ROOT = Path("results") / "maniskill"
REQUIRED = ("task", "method", "env_steps_trained", "seed", "episodes", "success_once",
            "success_at_end", "wall_seconds", "machine", "git_commit", "command")


@dataclass(frozen=True)
class EvaluationRecord:
    """Everything a results file holds (see :data:`REQUIRED` for the mandatory keys)."""

    task: str
    method: str
    reward_mode: str
    env_steps_trained: int
    seed: int
    eval_seed: int
    summary: SuccessSummary
    train_wall_seconds: float
    eval_wall_seconds: float
    machine: str
    git_commit: str
    command: str
    train_config: Mapping[str, Any]
    notes: str = ""

    def to_dict(self) -> dict[str, Any]:
        s = self.summary
        return {
            "task": self.task, "method": self.method, "reward_mode": self.reward_mode,
            "env_steps_trained": self.env_steps_trained, "seed": self.seed,
            "eval_seed": self.eval_seed, "episodes": s.episodes,
            "success_once": {"mean": s.success_once_mean, "std": s.success_once_std},
            "success_at_end": {"mean": s.success_at_end_mean, "std": s.success_at_end_std},
            "wall_seconds": {"train": self.train_wall_seconds, "eval": self.eval_wall_seconds},
            "machine": self.machine, "git_commit": self.git_commit, "command": self.command,
            "train_config": dict(self.train_config), "notes": self.notes,
        }


def results_path(task: str, method: str, root: Path = RESULTS_ROOT) -> Path:
    """``root/<task short name>/<method>.json``; ``task`` is an env id or short name."""
    if not method or "/" in method or method.startswith("."):
        raise ValueError(f"method {method!r} cannot name a results file")
    return root / task_spec(task).bank / f"{method}.json"


def write_results(record: EvaluationRecord, policy: Path, root: Path = RESULTS_ROOT) -> Path:
    """Write the JSON atomically and copy ``policy`` beside it as ``<method>.pt``."""
    path = results_path(record.task, record.method, root)
    data = record.to_dict()
    missing = [k for k in REQUIRED if k not in data]
    if missing:
        raise ValueError(f"results record lacks {missing}")
    path.parent.mkdir(parents=True, exist_ok=True)
    weights = path.with_suffix(".pt")
    if policy.resolve() != weights.resolve():
        temporary = weights.with_name(f".{weights.name}.tmp")
        shutil.copyfile(policy, temporary)
        temporary.replace(weights)
    return write_json_atomic(path, data)


PAPER_SUCCESS: Mapping[str, Mapping[str, tuple[float, float]]] = {
    "pushcube": {"video2stl": (95.0, 93.0), "native": (100.0, 84.0)},
    "stackcube": {"video2stl": (98.0, 95.0), "native": (73.0, 52.0)},
    "liftpegupright": {"video2stl": (59.0, 5.0), "native": (98.0, 47.0)},
    "placesphere": {"video2stl": (91.0, 75.0), "native": (55.0, 55.0)},
}
"""Success-once / success-at-end in % reported by the paper (Sec. 5.2 "Results" and
Fig. ``manip_results``), at the paper's budgets, for the table beside ours."""


@dataclass(frozen=True)
class ResultRow:
    """One (task, method, env-step budget) over every seed that has a results file."""

    task: str
    method: str
    reward_mode: str
    env_steps: int
    seeds: tuple[int, ...]
    once: tuple[float, ...]
    at_end: tuple[float, ...]
    episode_std: tuple[float, float]
    files: tuple[str, ...]

    def cell(self, which: int) -> str:
        """Success-once (``which`` 0) or -at-end (1) in %: ``mean ± std`` over the seeds, or
        with one seed its value and the standard deviation over its episodes (``± x ep``)."""
        a = np.asarray(self.at_end if which else self.once) * 100.0
        if a.size == 1:
            return f"{a[0]:.1f} (± {self.episode_std[which] * 100.0:.1f} ep)"
        return f"{a.mean():.1f} ± {a.std():.1f}"


def collect_rows(root: Path = RESULTS_ROOT) -> list[ResultRow]:
    """Every results JSON under ``root`` (at any depth: other seeds or budgets live in
    sub-folders), grouped by task, method and env steps trained."""
    groups: dict[tuple[str, str, str, int], list[tuple[Path, dict[str, Any]]]] = {}
    for path in sorted(root.rglob("*.json")):
        data = json.loads(path.read_text())
        if not isinstance(data, dict) or any(k not in data for k in REQUIRED):
            continue
        method = str(data["method"])
        mode = str(data.get("reward_mode") or ("native" if method == "native" else "stl"))
        key = (task_spec(data["task"]).bank, method, mode, int(data["env_steps_trained"]))
        groups.setdefault(key, []).append((path, data))
    rows = []
    for (task, method, mode, steps), entries in sorted(groups.items()):
        seeds = [int(d["seed"]) for _, d in entries]
        if len(set(seeds)) != len(seeds):
            where = ", ".join(str(p) for p, _ in entries)
            raise ValueError(f"{task} {method} at {steps} env steps: one seed twice ({where})")
        first = entries[0][1]
        rows.append(ResultRow(
            task, method, mode, steps, tuple(seeds),
            tuple(float(d["success_once"]["mean"]) for _, d in entries),
            tuple(float(d["success_at_end"]["mean"]) for _, d in entries),
            (float(first["success_once"]["std"]), float(first["success_at_end"]["std"])),
            tuple(str(p.relative_to(root)) for p, _ in entries)))
    return rows


def results_table(rows: list[ResultRow]) -> str:
    """A Markdown table of ``rows`` with the paper's figures of the same task and reward beside
    each: ManiSkill's dense reward (``reward_mode`` ``native``, whatever the method's name) or
    Video2STL (``stl``); the paper has no figure for ``stl+native``."""
    lines = ["| task | method | env steps | seeds | success-once % | success-at-end % | "
             "paper once / end % | files |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        kind = {"native": "native", "stl": "video2stl"}.get(r.reward_mode, "")
        paper = PAPER_SUCCESS.get(r.task, {}).get(kind)
        cited = f"{paper[0]:.0f} / {paper[1]:.0f}" if paper else ""
        seeds = ",".join(str(s) for s in r.seeds)
        lines.append(f"| {r.task} | {r.method} | {r.env_steps:,} | {seeds} | {r.cell(0)} | "
                     f"{r.cell(1)} | {cited} | {', '.join(r.files)} |")
    return "\n".join(lines) + "\n"
