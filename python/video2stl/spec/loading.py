"""Reading Stage-1 trace and Stage-2 bank JSON (paper Appendix formats) with located errors.

The domain of a file is taken from the caller, else from the file: a trace by its context key
(``manipulation_context`` / ``locomotion_context``), a bank by its ``provenance.domain`` when
present, else by which of the two bank models it validates against.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from video2stl.errors import Video2STLError
from video2stl.spec.bank_models import BANK_MODELS, Bank
from video2stl.spec.ontology import DOMAINS, Domain, as_domain
from video2stl.spec.trace_models import TRACE_MODELS, Trace


class SpecFormatError(Video2STLError, ValueError):
    """A trace or bank document is malformed: bad JSON, a schema violation, an unknown domain."""


def format_validation_error(error: ValidationError) -> str:
    """One line per problem: ``field.path: message (got value)``."""
    lines = []
    for item in error.errors():
        location = ".".join(str(part) for part in item["loc"]) or "(document)"
        got = item.get("input")
        shown = "" if isinstance(got, dict | list) else f" (got {got!r})"
        lines.append(f"{location}: {item['msg']}{shown}")
    return "\n".join(lines)


def parse_json_text(text: str, what: str) -> Any:
    """``json.loads`` whose error names ``what``, the line and the column."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        raise SpecFormatError(
            f"{what} is not valid JSON: {error.msg} at line {error.lineno} column {error.colno} "
            f"(char {error.pos})"
        ) from error


def read_json_file(path: str | os.PathLike[str], what: str) -> Any:
    source = Path(path)
    try:
        text = source.read_text(encoding="utf-8")
    except OSError as error:
        raise SpecFormatError(f"cannot read {what} {source}: {error.strerror}") from error
    return parse_json_text(text, f"{what} {source}")


def _check_domain(domain: str) -> Domain:
    try:
        return as_domain(domain)
    except ValueError as error:
        raise SpecFormatError(str(error)) from error


def trace_from_data(data: Any, what: str, domain: str | None = None) -> Trace:
    """Validate ``data`` as a Stage-1 trace of ``domain`` (detected when ``None``)."""
    if not isinstance(data, dict):
        raise SpecFormatError(f"{what} must be a JSON object, got {type(data).__name__}")
    if domain is None:
        found = [d for d in DOMAINS if f"{d}_context" in data]
        if len(found) != 1:
            raise SpecFormatError(
                f"{what}: cannot tell the domain (expected exactly one of manipulation_context, "
                "locomotion_context); pass the domain explicitly"
            )
        domain = found[0]
    model = TRACE_MODELS[_check_domain(domain)]
    try:
        return model.model_validate(data)
    except ValidationError as error:
        raise SpecFormatError(
            f"{what} is not a valid {domain} trace:\n{format_validation_error(error)}"
        ) from error


def bank_from_data(data: Any, what: str, domain: str | None = None) -> Bank:
    """Validate ``data`` as a Stage-2 bank of ``domain`` (detected when ``None``)."""
    if not isinstance(data, dict):
        raise SpecFormatError(f"{what} must be a JSON object, got {type(data).__name__}")
    if domain is None:
        provenance = data.get("provenance")
        if isinstance(provenance, dict) and isinstance(provenance.get("domain"), str):
            domain = provenance["domain"]
    if domain is not None:
        model = BANK_MODELS[_check_domain(domain)]
        try:
            return model.model_validate(data)
        except ValidationError as error:
            raise SpecFormatError(
                f"{what} is not a valid {domain} bank:\n{format_validation_error(error)}"
            ) from error
    failures: dict[str, ValidationError] = {}
    for name, candidate_model in BANK_MODELS.items():
        try:
            return candidate_model.model_validate(data)
        except ValidationError as error:
            failures[name] = error
    closest = min(failures, key=lambda name: failures[name].error_count())
    raise SpecFormatError(
        f"{what} is a valid bank of neither domain; as a {closest} bank:\n"
        f"{format_validation_error(failures[closest])}"
    )


def load_trace(path: str | os.PathLike[str], domain: str | None = None) -> Trace:
    """Read and validate a Stage-1 trace file."""
    return trace_from_data(read_json_file(path, "trace"), f"trace {path}", domain)


def load_bank(path: str | os.PathLike[str], domain: str | None = None) -> Bank:
    """Read and validate a Stage-2 bank file."""
    return bank_from_data(read_json_file(path, "bank"), f"bank {path}", domain)
