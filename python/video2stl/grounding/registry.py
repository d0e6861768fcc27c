"""The predicate registry: ontology predicate name -> margin definition, per domain.

``groundable_predicates(domain)`` is the set the specification layer's validator checks a
bank's predicates against (a candidate using anything else, e.g. ``Periodic_leg_motion``, is
rejected as ungrounded, as the paper rejects GPT's phi11). :func:`fit_predicate` fits (or takes
from a locomotion preset) every parameter of one atom on ``D_ground`` (paper Sec. 4.3).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

from video2stl.datasets import Trajectory
from video2stl.grounding.artifact import ParameterRecord, PredicateRecord
from video2stl.grounding.config import GroundingConfig
from video2stl.grounding.locomotion import LocomotionPreset, locomotion_library
from video2stl.grounding.manipulation import manipulation_library
from video2stl.grounding.predicates import Atom, Direction, Domain, PredicateDefinition
from video2stl.grounding.quantiles import GroundingError

DOMAINS: tuple[Domain, ...] = ("manipulation", "locomotion")


def check_domain(domain: str) -> Domain:
    """``domain`` as one of :data:`DOMAINS` (error naming it otherwise)."""
    for known in DOMAINS:
        if domain == known:
            return known
    raise GroundingError(f"unknown domain {domain!r}: expected one of {list(DOMAINS)}")


def library(
    domain: str, config: GroundingConfig, preset: LocomotionPreset | None = None
) -> Mapping[str, PredicateDefinition]:
    """The predicate definitions of ``domain`` under ``config`` (and a locomotion preset)."""
    if domain == "manipulation":
        if preset is not None:
            raise GroundingError("locomotion presets do not apply to the manipulation domain")
        return manipulation_library(config)
    if domain == "locomotion":
        return locomotion_library(preset.swing_mirrors_contact if preset else False)
    raise GroundingError(f"unknown domain {domain!r}: expected one of {list(DOMAINS)}")


def groundable_predicates(domain: str) -> frozenset[str]:
    """Names of the predicates this grounding layer gives margins for in ``domain``."""
    return frozenset(library(domain, GroundingConfig()))


def infer_domain(names: Iterable[str]) -> Domain:
    """The domain whose registry knows every predicate name (error naming the unknown ones)."""
    wanted = set(names)
    for domain in DOMAINS:
        if wanted <= groundable_predicates(domain):
            return domain
    best = min(DOMAINS, key=lambda d: len(wanted - groundable_predicates(d)))
    raise GroundingError(
        f"cannot infer the domain: predicates {sorted(wanted - groundable_predicates(best))} "
        f"are not groundable in {best} (the closest domain); pass the domain explicitly"
    )


def fit_predicate(
    definition: PredicateDefinition,
    atom: Atom,
    trajectories: Sequence[Trajectory],
    config: GroundingConfig,
    preset: LocomotionPreset | None = None,
) -> PredicateRecord:
    """Every parameter of ``atom``: a preset constant where the preset names it, else fitted."""
    definition.check(atom)
    records: dict[str, ParameterRecord] = {}
    for term in definition.terms(atom):
        if term.parameter not in records:
            records[term.parameter] = _preset_record(term.parameter, term.signal, term.direction,
                                                     preset) or term.fit(atom, trajectories, config)
        if term.scale is not None and term.scale not in records:
            records[term.scale] = _preset_record(term.scale, f"scale of {term.signal}", None,
                                                 preset) or term.fit_scale(
                atom, trajectories, config)
    return PredicateRecord(atom=atom.text, name=atom.name, args=list(atom.args),
                           margin=definition.describe(atom), parameters=list(records.values()))


def _preset_record(
    name: str, signal: str, direction: Direction | None, preset: LocomotionPreset | None
) -> ParameterRecord | None:
    if preset is None or name not in preset.parameters:
        return None
    return ParameterRecord(
        name=name, value=float(preset.parameters[name]), signal=signal,
        direction=direction,
        rule=f"fixed constant of {preset.table} ({preset.mode} mode)", quantile=None,
        n_trajectories=0, n_samples=0, source="preset", preset=preset.label,
    )
