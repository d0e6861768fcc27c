"""A report a person reads: Markdown tables with provenance and PNG plots (Algorithm 1 at a glance).

:func:`write_report` writes ``report.md`` into a directory together with

* ``robustness.png`` — each grounded formula's robustness signal ``rho(phi_i, t)`` (hard
  semantics, Sec. 3.2) over an example successful and an example failed trajectory;
* ``reward.png`` — the two-timescale reward of those examples: ``r_local`` (eq. 5) and the
  cumulative progress ``sum r_progress`` (Sec. 4.6.2);
* ``stages.png`` — the backbone's furthest valid prefix ``b_t`` over every trajectory.

The tables give every threshold and bound with its signal, rule, quantile and sample counts,
every candidate's filter quantile and verdict (eq. 4), the reward definition, the reward of
every trajectory, and the ranking check a person can read before training: the ROC AUC of the
return of held-out successes vs failures, with every misranked failure and the term that lifts
it (:mod:`video2stl.ranking`). Plots use matplotlib's Agg canvas directly (no pyplot state); every file is
written atomically.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from video2stl.datasets import Trajectory, TrajectorySet
from video2stl.filtering import recorded_split, robustness_on
from video2stl.grounding.artifact import GroundedBank
from video2stl.ranking import ranking_check
from video2stl.spec.atomic_io import write_png_atomic, write_text_atomic

if TYPE_CHECKING:
    from matplotlib.figure import Figure
from video2stl.reward import EpisodeReward, evaluate_reward

Progress = Callable[[str], None]


@dataclass(frozen=True)
class ReportFiles:
    """Paths written by :func:`write_report`."""

    markdown: Path
    figures: tuple[Path, ...]


def _number(value: float | None) -> str:
    if value is None:
        return "—"
    if math.isinf(value):
        return "∞" if value > 0 else "−∞"
    return f"{value:.4g}"


def _cell(text: object) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return lines + [""]


def _figure(width: float, height: float) -> Figure:
    """A new figure; matplotlib is imported only where a report draws one."""
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height))


def _save(figure: Figure, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(figure)
    write_png_atomic(path, figure, dpi=100)
    return path


def _examples(grounded: GroundedBank, data: TrajectorySet) -> list[tuple[str, int, Trajectory]]:
    """An example successful trajectory (held out from grounding if possible) and a failed one."""
    split = recorded_split(grounded, data)
    successful = [i for i, t in enumerate(data.trajectories) if t.success]
    held_out = [successful[i] for i in split.filter_indices]
    failed = [i for i, t in enumerate(data.trajectories) if not t.success]
    chosen = []
    if held_out or successful:
        index = (held_out or successful)[0]
        chosen.append(("successful", index, data.trajectories[index]))
    if failed:
        chosen.append(("failed", failed[0], data.trajectories[failed[0]]))
    return chosen


def _robustness_figure(grounded: GroundedBank, examples: Sequence[tuple[str, int, Trajectory]],
                       path: Path) -> Path:
    records = grounded.grounded
    columns = 2
    rows = math.ceil(len(records) / columns)
    figure = _figure(11, 2.4 * rows)
    signals = [(label, index, robustness_on(grounded, t)) for label, index, t in examples]
    for k, record in enumerate(records):
        axis = figure.add_subplot(rows, columns, k + 1)
        for (label, index, values), colour in zip(signals, ("tab:green", "tab:red"), strict=False):
            axis.plot(values[:, k], color=colour, label=f"{label} #{index}")
        axis.axhline(0.0, color="black", linewidth=0.6)
        kept = record.filter.kept if record.filter is not None else None
        verdict = "" if kept is None else (" (kept)" if kept else " (filtered out)")
        axis.set_title(f"{record.candidate_id}{verdict}: span {record.span}", fontsize=9)
        axis.set_xlabel("step t", fontsize=8)
        axis.set_ylabel("ρ(φ, t)", fontsize=8)
        axis.tick_params(labelsize=7)
        if k == 0:
            axis.legend(fontsize=7)
    figure.suptitle("Robustness of each grounded formula (hard semantics)", fontsize=11)
    figure.tight_layout()
    return _save(figure, path)


def _reward_figure(examples: Sequence[tuple[str, int, Trajectory]],
                   episodes: Sequence[EpisodeReward], path: Path) -> Path:
    figure = _figure(11, 3.2)
    local_axis = figure.add_subplot(1, 2, 1)
    progress_axis = figure.add_subplot(1, 2, 2)
    colours = ("tab:green", "tab:red")
    for (label, index, _), episode, colour in zip(examples, episodes, colours, strict=False):
        local_axis.plot(episode.local, color=colour, label=f"{label} #{index}")
        progress_axis.plot(np.cumsum(episode.progress), color=colour, label=f"{label} #{index}")
    local_axis.set_title("local reward r_local (eq. 5)", fontsize=10)
    progress_axis.set_title("cumulative progress Σ r_progress", fontsize=10)
    for axis in (local_axis, progress_axis):
        axis.set_xlabel("step t", fontsize=8)
        axis.legend(fontsize=7)
    figure.tight_layout()
    return _save(figure, path)


def _stage_figure(data: TrajectorySet, episodes: Sequence[EpisodeReward], stages: int,
                  path: Path) -> Path:
    figure = _figure(8, 3.2)
    axis = figure.add_subplot(1, 1, 1)
    offsets = np.linspace(-0.15, 0.15, max(len(episodes), 1))
    for trajectory, episode, offset in zip(data.trajectories, episodes, offsets, strict=True):
        colour = "tab:green" if trajectory.success else "tab:red"
        axis.step(np.arange(episode.stage.size), episode.stage + offset, where="post",
                  color=colour, alpha=0.5, linewidth=0.9)
    axis.set_yticks(range(stages + 1))
    axis.set_xlabel("step t")
    axis.set_ylabel("b_t (stages reached)")
    axis.set_title("Backbone progress b_t: successful (green) and failed (red) trajectories",
                   fontsize=10)
    figure.tight_layout()
    return _save(figure, path)


def _header(grounded: GroundedBank, data: TrajectorySet) -> list[str]:
    dataset = grounded.dataset
    split = dataset.split
    lines = [
        f"# Video2STL report: bank `{grounded.bank}` ({grounded.domain})", "",
        (f"- Trajectories: `{dataset.path}` — {dataset.n_trajectories} trajectories, "
        f"{dataset.n_successful} successful; fingerprint `{dataset.fingerprint[:16]}`"),
        f"- Task: {dataset.meta.get('task', '—')}, robot: {dataset.meta.get('robot', '—')}",
        (f"- Split of the successful trajectories (Sec. 4.3): seed {split['seed']}, fraction "
        f"{split['fraction']} → D_ground {len(split['ground_indices'])}, D_filter "
        f"{len(split['filter_indices'])} (indices among the successful ones: "
        f"{split['filter_indices']})"),
    ]
    if grounded.preset is not None:
        lines.append(f"- Locomotion preset: {grounded.preset.name} ({grounded.preset.table}, "
                     f"{grounded.preset.mode} mode)")
    config = grounded.config
    lines += [
        (f"- Quantiles: upper-bound thresholds Q{config.upper_quantile:g}, lower-bound "
        f"Q{config.lower_quantile:g}; deadlines Q{config.deadline_quantile:g}, persistences "
        f"Q{config.persistence_quantile:g}; interaction phase {config.interaction_start:g}–"
        f"{config.interaction_end:g} of the final displacement; warm-up {config.warmup_steps}"),
        "",
    ]
    return lines


def _thresholds(grounded: GroundedBank) -> list[str]:
    rows = []
    for predicate in grounded.predicates:
        for p in predicate.parameters:
            rows.append((f"`{predicate.atom}`", p.name, _number(p.value), f"`{p.signal}`",
                         p.direction or "scale", p.rule, _number(p.quantile), p.n_trajectories,
                         p.n_samples, p.preset or p.source))
    margins = [(f"`{p.atom}`", f"`{p.margin}`") for p in grounded.predicates]
    return (["## Predicate margins (Sec. 4.3)", ""] + _table(("atom", "margin ρ"), margins)
            + ["### Thresholds and scales", ""]
            + _table(("atom", "parameter", "value", "signal", "direction", "samples",
                      "quantile", "trajectories", "samples used", "source"), rows))


def _bounds(grounded: GroundedBank) -> list[str]:
    rows = [(f"`{b.symbol}`", b.value, b.kind, _number(b.quantile), b.n_trajectories,
             b.n_samples, b.preset or b.source, b.note or "") for b in grounded.bounds]
    lines = ["## Time bounds (steps) from event delays", ""]
    lines += _table(("symbol", "value", "kind", "quantile", "trajectories", "observations",
                     "source", "note"), rows)
    for b in grounded.bounds:
        lines.append(f"- `{b.symbol}`:")
        lines += [f"  - {_cell(o)}" for o in b.occurrences]
    return lines + [""]


def _candidates(grounded: GroundedBank) -> list[str]:
    summary = grounded.filter
    lines = ["## Candidates and expert-consistency filter (Sec. 4.4)", ""]
    if summary is not None:
        rule = ("full-trajectory robustness, one value per D_filter trajectory (eq. 4)"
                if summary.rule == "trajectory" else
                f"per-step rolling outputs (window {summary.window}) after a warm-up of "
                f"{summary.warmup_steps} steps, pooled")
        lines += [(f"Rule: keep iff Q{summary.alpha:g} of the {rule} is ≥ 0; semantics "
                  f"{summary.semantics}; {summary.n_trajectories} held-out trajectories."), ""]
    rows = []
    for f in grounded.formulas:
        bounds = ", ".join(f"{k}={v}" for k, v in f.params.items()) or "—"
        if f.filter is None:
            value, verdict = "—", "rejected" if f.status == "rejected" else "not filtered"
        else:
            value, verdict = _number(f.filter.value), "kept" if f.filter.kept else "filtered out"
        rows.append((f.candidate_id, f"`{f.formula}`", bounds, f.span if f.span is not None
                     else "—", value, verdict, f.reason or ""))
    return lines + _table(("id", "formula", "bounds", "span", "filter quantile", "verdict",
                           "reason"), rows)


def _reward(grounded: GroundedBank, data: TrajectorySet,
            episodes: Sequence[EpisodeReward]) -> list[str]:
    spec = grounded.reward
    if spec is None:
        return []
    lines = [
        "## Two-timescale reward (Sec. 4.6)", "",
        (f"- r_t = λ_L r_local + λ_P r_progress with λ_L = {spec.lambda_local:g}, "
        f"λ_P = {spec.lambda_progress:g} (eq. 6)"),
        (f"- H_local = {spec.local_horizon} ({spec.local_horizon_rule}); smooth semantics "
        f"Boltzmann(β_bool = {spec.beta_bool:g}, β_temporal = {spec.beta_temporal:g})"),
        f"- Backbone: {spec.backbone or 'none'}"
        + (f" with K = {spec.num_stages} stages" if spec.num_stages else "")
        + f" ({spec.backbone_rule})",
    ]
    lines += [f"- {c} is left out of the local term: {reason}"
              for c, reason in spec.excluded.items()]
    lines += [""]
    lines += _table(("local formula", "scale s_i", "quantile", "trajectories", "samples", "weight",
                     "note"),
                    [(c, _number(spec.scales[c].value), _number(spec.scales[c].quantile),
                      spec.scales[c].n_trajectories, spec.scales[c].n_samples, spec.weights[c],
                      spec.scales[c].note or "") for c in spec.local])
    rows = []
    returns: dict[bool, list[float]] = {True: [], False: []}
    for index, (trajectory, episode) in enumerate(zip(data.trajectories, episodes, strict=True)):
        returns[trajectory.success].append(float(episode.reward.sum()))
        rows.append((index, "yes" if trajectory.success else "no", trajectory.length,
                     _number(float(episode.reward.sum())), _number(float(episode.local.mean())),
                     _number(float(episode.progress.sum())), int(episode.stage[-1])))
    means = [f"{'successful' if k else 'failed'}: mean return {np.mean(v):.4g} over {len(v)}"
             for k, v in returns.items() if v]
    lines += ["### Reward on every trajectory", "", "- " + "; ".join(means), ""]
    return lines + _table(("trajectory", "success", "steps", "Σ r_t", "mean r_local",
                           "Σ r_progress", "final b_t"), rows)


def _ranking(grounded: GroundedBank, data: TrajectorySet) -> list[str]:
    """The ROC AUC check of :mod:`video2stl.ranking`: held-out successes vs failures."""
    if grounded.reward is None:
        return []
    n_failed = sum(1 for t in data.trajectories if not t.success)
    lines = ["## Return ranking before training (ROC AUC)", ""]
    if n_failed == 0 or not grounded.dataset.split["filter_indices"]:
        return lines + ["No failed or no held-out successful trajectories: no ranking check.", ""]
    checks = [ranking_check(grounded, data), ranking_check(grounded, data, common_horizon=True)]
    lines += [
        ("Return R = Σ_t r_t (eq. 6) of every held-out successful trajectory (D_filter, not used "
        "to fit any number) against every failed one; AUC = P(R_success > R_failure) + "
        "P(tie)/2 (1 = every success ranks above every failure, 0.5 = chance). *Common horizon*:"
        " every trajectory padded with its last state to the longest one, so that a trajectory "
        "does not gain local reward from merely lasting longer."), "",
    ]
    lines += _table(("return", "horizon", "held-out successes", "failures", "ROC AUC",
                     "failures above some held-out success"),
                    [(c.label, c.horizon or "own length", len(c.held_out), len(c.failures),
                      f"{c.auc:.3f}", len(c.misranked)) for c in checks])
    for check in checks:
        if not check.misranked:
            continue
        by_index = {s.index: s for s in check.scores}
        lines += [f"### Misranked failures ({check.label})", ""]
        rows = []
        for m in check.misranked:
            failure = by_index[m.failure]
            rows.append((f"#{m.failure}", failure.mode or "—", _number(failure.ret),
                         ", ".join(f"#{b} ({_number(by_index[b].ret)})" for b in m.beaten),
                         m.reason))
        lines += _table(("failure", "mode", "R", "held-out successes it beats (R)",
                         "largest gain over them"), rows)
    return lines


def write_report(
    grounded: GroundedBank,
    data: TrajectorySet,
    out_dir: str | Path,
    *,
    progress: Progress | None = None,
) -> ReportFiles:
    """Write ``report.md`` and its PNG plots for a filtered, reward-ready bank into ``out_dir``."""
    say = progress or (lambda message: None)
    directory = Path(out_dir)
    directory.mkdir(parents=True, exist_ok=True)
    examples = _examples(grounded, data)
    say("plot robustness of every formula")
    figures = [_robustness_figure(grounded, examples, directory / "robustness.png")]
    episodes: list[EpisodeReward] = []
    if grounded.reward is not None:
        say(f"reward over all {len(data)} trajectories")
        episodes = evaluate_reward(grounded, data.trajectories)
        figures.append(_reward_figure(examples, [episodes[i] for _, i, _ in examples],
                                      directory / "reward.png"))
        if grounded.reward.num_stages:
            figures.append(_stage_figure(data, episodes, grounded.reward.num_stages,
                                         directory / "stages.png"))
    lines = _header(grounded, data) + _thresholds(grounded) + _bounds(grounded)
    lines += _candidates(grounded) + _reward(grounded, data, episodes)
    if grounded.reward is not None:
        say("rank held-out successes against failures")
        lines += _ranking(grounded, data)
    lines += ["## Figures", ""]
    lines += [f"![{path.stem}]({path.name})" for path in figures] + [""]
    example_text = ", ".join(f"{label} trajectory #{index}" for label, index, _ in examples)
    lines += [f"Examples: {example_text}.", ""]
    markdown = directory / "report.md"
    write_text_atomic(markdown, "\n".join(lines))
    return ReportFiles(markdown=markdown, figures=tuple(figures))
