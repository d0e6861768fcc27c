"""Prompt templates (paper Appendix VLM prompts): rendered from ontology, grammar and schema."""

from __future__ import annotations

import hashlib
import json

import pytest

from video2stl.spec import prompts
from video2stl.spec.bank_models import LocomotionBank, ManipulationBank
from video2stl.spec.grammar import FORMS
from video2stl.spec.ontology import DOMAINS, Domain, ontology_for
from video2stl.spec.prompts import Stage
from video2stl.spec.trace_models import LocomotionTrace, ManipulationTrace

STAGES: tuple[Stage, ...] = ("stage1", "stage2")
CASES: list[tuple[Stage, Domain]] = [(stage, domain) for stage in STAGES for domain in DOMAINS]


@pytest.mark.parametrize(("stage", "domain"), CASES)
def test_prompt_lists_the_whole_vocabulary_and_schema(stage: Stage, domain: Domain) -> None:
    prompt = prompts.render(stage, domain)
    ontology = ontology_for(domain)
    for spec in ontology.predicates:
        assert f"- {spec.signature}: {spec.meaning}" in prompt.system
    for spec in ontology.extension_predicates:
        assert spec.name not in prompt.system
    schema = json.dumps(prompt.response_model.model_json_schema(), indent=2)
    assert prompt.system.rstrip().endswith(schema)
    assert "$" not in prompt.system[: prompt.system.rindex(schema)]
    assert "no markdown" in prompt.system
    assert ontology.version in prompt.system


def test_stage1_prompts_carry_the_paper_rules() -> None:
    manipulation = prompts.render("stage1", "manipulation").system
    for role in ontology_for("manipulation").roles:
        assert f"- {role.name}: {role.meaning}" in manipulation
    assert "missing_concepts" in manipulation and "Never make up a predicate" in manipulation
    assert "wrist angle" in manipulation
    locomotion = prompts.render("stage1", "locomotion").system
    assert "Treadmill" in locomotion and "zero forward speed" in locomotion
    assert "torques" in locomotion
    for relation in ontology_for("locomotion").relations:
        assert f"- {relation.name}: {relation.meaning}" in locomotion
    assert prompts.render("stage1", "manipulation").response_model is ManipulationTrace
    assert prompts.render("stage1", "locomotion").response_model is LocomotionTrace


@pytest.mark.parametrize("domain", DOMAINS)
def test_stage2_prompts_list_exactly_the_validator_forms(domain: Domain) -> None:
    prompt = prompts.render("stage2", domain)
    for form in FORMS[domain]:
        assert f"- {form.name}: {form.text}" in prompt.system
    assert "OR and NOT are not part of the grammar" in prompt.system
    assert "Never write a number as a bound" in prompt.system
    expected = ManipulationBank if domain == "manipulation" else LocomotionBank
    assert prompt.response_model is expected
    assert "origin" not in json.dumps(prompt.response_model.model_json_schema())


def test_version_follows_template_and_ontology(monkeypatch: pytest.MonkeyPatch) -> None:
    text = prompts.template_text("stage2", "locomotion")
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    version = prompts.prompt_version("stage2", "locomotion")
    assert version == f"stage2-locomotion/v{prompts.TEMPLATE_VERSION}#{digest}+locomotion-ontology/1"
    assert len({prompts.prompt_version(s, d) for s, d in CASES}) == 4
    monkeypatch.setattr(prompts, "template_text", lambda stage, domain: text + "\nOne more rule.")
    assert prompts.prompt_version("stage2", "locomotion") != version
