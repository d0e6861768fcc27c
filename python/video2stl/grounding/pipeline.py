"""Ground a symbolic bank on trajectories: Algorithm 1 lines 3-4 of the paper.

:func:`ground_bank` splits the successful trajectories into ``D_ground`` / ``D_filter``
(Sec. 4.3, seeded 70/30), fits every atom's thresholds on ``D_ground`` (the predicate
libraries), then every symbolic time bound from observed event delays (:mod:`.temporal`), and
returns the :class:`~video2stl.grounding.artifact.GroundedBank` that records all of it.
Candidates that cannot be grounded (a predicate without a margin, an argument it cannot use, a
phase no trajectory shows) are kept in the artifact as rejected, with the reason.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Mapping

import numpy as np

import video2stl as v2s
from video2stl.datasets import TrajectorySet
from video2stl.grounding.artifact import (
    BoundRecord,
    DatasetRecord,
    FormulaRecord,
    GroundedBank,
    PredicateRecord,
    PresetRecord,
)
from video2stl.grounding.config import GroundingConfig
from video2stl.grounding.locomotion import LocomotionPreset
from video2stl.grounding.margins import MarginModel
from video2stl.grounding.predicates import Atom
from video2stl.grounding.quantiles import GroundingError
from video2stl.grounding.registry import check_domain, fit_predicate, infer_domain, library
from video2stl.grounding.temporal import ground_bounds
from video2stl.spec.formula_tree import Tree, preorder

Progress = Callable[[str], None]


def fingerprint(trajectories: TrajectorySet) -> str:
    """SHA-256 over every trajectory's success flag, dt and signals (names and float64 bytes)."""
    digest = hashlib.sha256()
    for trajectory in trajectories.trajectories:
        digest.update(f"{trajectory.success}|{trajectory.dt!r}|{trajectory.length}|".encode())
        for name in sorted(trajectory.signals):
            array = np.ascontiguousarray(trajectory.signals[name], dtype=np.float64)
            digest.update(f"{name}{list(array.shape)}".encode())
            digest.update(array.tobytes())
    return digest.hexdigest()


def atoms_of(tree: Tree) -> list[Atom]:
    """The distinct atoms of a formula tree in first-appearance order."""
    found: dict[str, Atom] = {}
    for node in preorder(tree):
        if node[0] == "pred":
            atom = Atom.from_tree(node)
            found.setdefault(atom.text, atom)
    return list(found.values())


def ground_bank(
    candidates: Mapping[str, str],
    trajectories: TrajectorySet,
    *,
    bank_name: str,
    dataset_path: str,
    domain: str | None = None,
    rejected: Mapping[str, tuple[str, str]] | None = None,
    config: GroundingConfig | None = None,
    locomotion_preset: LocomotionPreset | None = None,
    progress: Progress | None = None,
) -> GroundedBank:
    """Ground the ``candidates`` (id -> symbolic formula text) on the successful trajectories.

    ``rejected`` carries candidates refused before grounding (id -> (formula, reason)), e.g. by
    the specification validator; they stay in the artifact. ``locomotion_preset`` takes the
    paper's fixed constants (thresholds, scales, bounds it names) instead of fitting them.
    """
    config = config or GroundingConfig()
    say = progress or (lambda message: None)
    successful = trajectories.successful()
    if len(successful) < 2:
        raise GroundingError(
            f"{dataset_path}: grounding needs at least 2 successful trajectories, found "
            f"{len(successful)} of {len(trajectories)}"
        )
    split = successful.split(config.split_fraction, config.split_seed)
    ground = split.ground.trajectories
    say(f"split {len(successful)} successful trajectories: {len(ground)} ground, "
        f"{len(split.filter)} filter")

    formulas: dict[str, v2s.Formula] = {}
    records: dict[str, FormulaRecord] = {}
    for candidate, text in candidates.items():
        try:
            formulas[candidate] = v2s.parse(text)
        except v2s.ParseError as exc:
            raise GroundingError(f"candidate {candidate}: formula does not parse: {exc}") from exc
    chosen_domain = check_domain(domain) if domain is not None else infer_domain(
        {a.name for f in formulas.values() for a in atoms_of(f.tree())})
    definitions = library(chosen_domain, config, locomotion_preset)

    fitted: dict[str, PredicateRecord] = {}
    failures: dict[str, str] = {}
    for formula in formulas.values():
        for atom in atoms_of(formula.tree()):
            if atom.text in fitted or atom.text in failures:
                continue
            if atom.name not in definitions:
                failures[atom.text] = f"predicate {atom.name} has no {chosen_domain} margin " \
                                      "(ungrounded)"
                continue
            say(f"fit {atom.text}")
            try:
                fitted[atom.text] = fit_predicate(definitions[atom.name], atom, ground, config,
                                                  locomotion_preset)
            except GroundingError as exc:
                failures[atom.text] = str(exc)
    grounded: dict[str, v2s.Formula] = {}
    for candidate, formula in formulas.items():
        problems = [failures[a.text] for a in atoms_of(formula.tree()) if a.text in failures]
        if problems:
            records[candidate] = FormulaRecord(
                candidate_id=candidate, formula=candidates[candidate],
                predicates=list(formula.predicates), status="rejected",
                reason="; ".join(problems))
        else:
            grounded[candidate] = formula
    if not grounded:
        raise GroundingError(
            "no candidate could be grounded: "
            + "; ".join(f"{c}: {r.reason}" for c, r in records.items())
        )

    used: dict[str, PredicateRecord] = {}
    for formula in grounded.values():
        for atom in atoms_of(formula.tree()):
            used.setdefault(atom.text, fitted[atom.text])
    model = MarginModel(chosen_domain, list(used.values()), config, locomotion_preset)
    margins = [model.margins(t) for t in ground]
    say("ground time bounds from event delays")
    fixed = _preset_bounds(grounded, locomotion_preset)
    bounds = ground_bounds(grounded, margins, model.predicates, chosen_domain, config, fixed)
    values = {b.symbol: b.value for b in bounds}
    for candidate, formula in grounded.items():
        params = {s: values[s] for s in formula.symbols}
        records[candidate] = FormulaRecord(
            candidate_id=candidate, formula=candidates[candidate], params=params,
            span=formula.bind(params).span if params else formula.span,
            predicates=list(formula.predicates), status="grounded",
        )
    for candidate, (text, reason) in (rejected or {}).items():
        records[candidate] = FormulaRecord(candidate_id=candidate, formula=text,
                                           status="rejected", reason=reason)
    order = list(dict.fromkeys([*candidates, *(rejected or {})]))
    return GroundedBank(
        domain=chosen_domain,
        bank=bank_name,
        dataset=DatasetRecord(
            path=dataset_path, fingerprint=fingerprint(trajectories),
            n_trajectories=len(trajectories), n_successful=len(successful),
            split=split.to_record(), meta=dict(trajectories.meta),
        ),
        config=config,
        preset=None if locomotion_preset is None else PresetRecord(
            name=locomotion_preset.name, mode=locomotion_preset.mode,
            table=locomotion_preset.table),
        predicates=list(used.values()),
        bounds=bounds,
        formulas=[records[c] for c in order],
    )


def _preset_bounds(
    formulas: Mapping[str, v2s.Formula], preset: LocomotionPreset | None
) -> dict[str, BoundRecord]:
    if preset is None:
        return {}
    kinds: dict[str, set[str]] = {}
    for formula in formulas.values():
        for node in preorder(formula.tree()):
            if node[0] in ("F", "G") and isinstance(node[2], str):
                kinds.setdefault(node[2], set()).add(node[0])
    return {
        symbol: BoundRecord(
            symbol=symbol, value=value,
            kind="deadline" if "F" in kinds[symbol] else "persistence", quantile=None,
            n_trajectories=0, n_samples=0,
            occurrences=[f"fixed constant of {preset.table} ({preset.mode} mode)"],
            source="preset", preset=preset.label,
        )
        for symbol, value in preset.bounds.items()
        if symbol in kinds
    }
