"""The paper's candidate banks, embedded as Stage-2 JSON files in ``video2stl/data/banks/``.

Manipulation (Appendix sections ``app:pushcube_specs`` … ``app:placesphere_specs``):
``pushcube`` (8), ``stackcube`` (7), ``liftpegupright`` (7), ``placesphere`` (8).
Locomotion (Appendix tables ``tab:gpt_specs``, ``tab:qwen_specs``, ``tab:gemini_specs``):
``locomotion_gpt`` (11), ``locomotion_qwen`` (15), ``locomotion_gemini`` (6 VLM candidates plus
4 implementation-supplied safety/tracking terms). The tables' macros
``R(p) = G_[0,H](F_[0,h_c] p)`` and ``B(p,q) = G_[0,H](p -> F_[0,h] q)`` are expanded in the files.

:func:`load_embedded` parses and validates a bank; with the default ``groundable`` it
reproduces the paper's two rejections (Qwen phi11: disjunction; GPT-5.6 phi11: the ungrounded
``Periodic_leg_motion``).
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path

import video2stl as v2s
from video2stl.spec.bank_models import Bank, bank_domain
from video2stl.spec.loading import bank_from_data, parse_json_text
from video2stl.spec.ontology import Domain, ontology_for
from video2stl.spec.package_data import DATA_DIR
from video2stl.spec.validator import CandidateVerdict, ValidationReport, validate_bank

EMBEDDED_BANKS: tuple[str, ...] = (
    "pushcube",
    "stackcube",
    "liftpegupright",
    "placesphere",
    "locomotion_gpt",
    "locomotion_qwen",
    "locomotion_gemini",
)


@dataclass(frozen=True)
class EmbeddedBank:
    """An embedded bank: the parsed Stage-2 document and the validator's report on it."""

    name: str
    bank: Bank
    report: ValidationReport

    @property
    def domain(self) -> Domain:
        return bank_domain(self.bank)

    @property
    def accepted(self) -> tuple[CandidateVerdict, ...]:
        """Verdicts of the candidates that passed validation, in bank order."""
        return self.report.accepted

    def formulas(self) -> dict[str, v2s.Formula]:
        """``candidate_id -> Formula`` (symbols unbound) of the accepted candidates."""
        out: dict[str, v2s.Formula] = {}
        for verdict in self.accepted:
            assert verdict.formula is not None
            out[verdict.candidate_id] = verdict.formula
        return out


def embedded_path(name: str) -> Path:
    """The file of the embedded bank ``name``; ``KeyError`` lists the known names."""
    if name not in EMBEDDED_BANKS:
        raise KeyError(f"no embedded bank {name!r}; known: {', '.join(EMBEDDED_BANKS)}")
    return DATA_DIR / "banks" / f"{name}.json"


def load_embedded(name: str, *, groundable: Collection[str] | None = None) -> EmbeddedBank:
    """Load, parse and validate the embedded bank ``name``.

    ``groundable``: predicate names with a grounded margin; ``None`` uses the bank domain's
    :attr:`~video2stl.spec.ontology.Ontology.default_groundable` (what the project's grounding
    layer and the paper's reward implementations provide).
    """
    path = embedded_path(name)
    bank = bank_from_data(
        parse_json_text(path.read_text(encoding="utf-8"), f"embedded bank {name}"),
        f"embedded bank {name}",
    )
    names = ontology_for(bank_domain(bank)).default_groundable if groundable is None else groundable
    return EmbeddedBank(name, bank, validate_bank(bank, groundable=names))
