"""Versioned prompts of the two VLM stages (paper Sec. 4.1–4.2, Appendix VLM prompts).

One template per stage and domain lives in ``video2stl/data/prompts/``; it is rendered from the
domain ontology (:mod:`.ontology`), the grammar forms (:mod:`.grammar`) and the pydantic
schema (:mod:`.trace_models`, :mod:`.bank_models`), so the prompt cannot drift from what the
validator accepts. A prompt's version string — part of every cache key — joins the declared
template version, a digest of the template text and the ontology version, so editing a
template or the ontology changes it.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from string import Template
from typing import Literal

from pydantic import BaseModel

from video2stl.spec.bank_models import BANK_MODELS
from video2stl.spec.grammar import FORMS
from video2stl.spec.ontology import Domain, Ontology, ontology_for
from video2stl.spec.package_data import DATA_DIR
from video2stl.spec.trace_models import TRACE_MODELS

Stage = Literal["stage1", "stage2"]
TEMPLATE_VERSION = 1
"""Declared version of the four templates; bump it with any change of their meaning."""


@dataclass(frozen=True)
class Prompt:
    """A rendered system prompt, the response model it asks for, and its version string."""

    stage: Stage
    domain: Domain
    version: str
    system: str
    response_model: type[BaseModel]


def template_text(stage: Stage, domain: Domain) -> str:
    """The raw template of ``stage`` and ``domain``."""
    return (DATA_DIR / "prompts" / f"{stage}_{domain}.txt").read_text(encoding="utf-8")


def prompt_version(stage: Stage, domain: Domain) -> str:
    """``stage1-manipulation/v1#<template digest>+manipulation-ontology/1`` and the like."""
    digest = hashlib.sha256(template_text(stage, domain).encode("utf-8")).hexdigest()[:12]
    return f"{stage}-{domain}/v{TEMPLATE_VERSION}#{digest}+{ontology_for(domain).version}"


def response_model(stage: Stage, domain: Domain) -> type[BaseModel]:
    """The pydantic model a stage's reply must validate against."""
    return TRACE_MODELS[domain] if stage == "stage1" else BANK_MODELS[domain]


def _bullets(items: list[str]) -> str:
    return "\n".join(f"- {item}" for item in items)


def _predicate_lines(ontology: Ontology) -> str:
    lines = []
    for spec in ontology.predicates:
        types = spec.argument_types()
        lines.append(f"{spec.signature}: {spec.meaning}" + (f" [{types}]" if types else ""))
    return _bullets(lines)


def render(stage: Stage, domain: Domain) -> Prompt:
    """The system prompt of ``stage`` for ``domain``, rendered from ontology, grammar and schema."""
    ontology = ontology_for(domain)
    model = response_model(stage, domain)
    fields = {
        "ontology_version": ontology.version,
        "roles": _bullets([f"{r.name}: {r.meaning}" for r in ontology.roles]),
        "predicates": _predicate_lines(ontology),
        "relations": _bullets([f"{r.name}: {r.meaning}" for r in ontology.relations]),
        "classes": _bullets([f"{c.name}: {c.meaning}" for c in ontology.event_classes]),
        "forms": _bullets([f"{form.name}: {form.text}" for form in FORMS[domain]]),
        "schema": json.dumps(model.model_json_schema(), indent=2),
    }
    system = Template(template_text(stage, domain)).substitute(fields)
    return Prompt(stage, domain, prompt_version(stage, domain), system, model)
