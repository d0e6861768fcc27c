"""Evaluation summaries as committed files: ``results/maniskill/<task>/<method>.json`` (issue 7).

``<task>`` is the task's short name (``pushcube``, ...; the folder that also holds its expert data
and grounded bank); ``method`` is ``native`` for ManiSkill's dense reward or the grounded bank's name for the STL
reward. Next to each JSON lies ``<method>.pt``, the final policy weights it was evaluated with,
so the evaluation can be re-run (``video2stl maniskill eval TASK --policy <method>.pt``).
"""

from __future__ import annotations

import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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
