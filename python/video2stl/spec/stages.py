"""The two VLM stages of the paper (Sec. 4.1–4.2; Algorithm 1, lines 1–2).

Stage 1 sends sampled video frames with the domain's Stage-1 prompt and receives a semantic
trace; Stage 2 sends the trace (as JSON, not the video — Sec. 4.2) with the Stage-2 prompt and
receives a candidate bank, which the strict validator then checks.

A reply is parsed as JSON, validated with the stage's pydantic model and checked against the
ontology (Stage 1: every atom; Stage 2: candidate origins, plus — with ``reject_candidates`` —
the validator's verdicts). When any of that fails, the model is asked once more, with the error
text; a second failure raises :class:`StageError` carrying both located errors. Nothing is
repaired silently. Every request/response pair goes through a :class:`ResponseCache`.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Collection
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from pydantic import ValidationError

from video2stl.errors import Video2STLError
from video2stl.spec.bank_models import Bank, Candidate
from video2stl.spec.cache import (
    OfflineCacheMiss,
    ResponseCache,
    cache_key,
    canonical_json,
)
from video2stl.spec.client import ChatClient, ClientConfig, reply_text, request_body
from video2stl.spec.loading import (
    SpecFormatError,
    format_validation_error,
    parse_json_text,
)
from video2stl.spec.ontology import Domain
from video2stl.spec.prompts import Prompt, render
from video2stl.spec.trace_checks import check_trace, trace_domain
from video2stl.spec.trace_models import Trace
from video2stl.spec.validator import ValidationReport, validate_bank
from video2stl.spec.video import FrameSampling, file_sha256, sample_frames

T = TypeVar("T")


class StageError(Video2STLError, RuntimeError):
    """A stage got no acceptable reply after one re-ask; ``errors`` holds each attempt's error."""

    def __init__(self, stage: str, domain: str, errors: list[str]) -> None:
        self.stage = stage
        self.domain = domain
        self.errors = errors
        listing = "\n".join(f"attempt {i + 1}: {e}" for i, e in enumerate(errors))
        super().__init__(f"{stage} ({domain}): the VLM reply was rejected after one re-ask:\n{listing}")


class ReplyRejected(Video2STLError, ValueError):
    """One reply failed parsing, schema validation or the ontology checks (the message says where)."""


@dataclass(frozen=True)
class StageResult(Generic[T]):
    """A stage's accepted value, the reply text it came from and the cache keys used."""

    value: T
    reply: str
    attempts: int
    cache_keys: tuple[str, ...]


@dataclass(frozen=True)
class BankOutcome:
    """Stage 2's bank and the validator's report on it (rejected candidates included)."""

    bank: Bank
    report: ValidationReport


class VlmSession:
    """A client configuration plus the cache every request goes through."""

    def __init__(
        self,
        config: ClientConfig,
        cache: ResponseCache,
        client: ChatClient | None = None,
    ) -> None:
        self.config = config
        self.cache = cache
        self.client = client if client is not None else ChatClient(config)

    def complete(
        self, body: dict[str, Any], source_sha256: str, prompt_version: str
    ) -> tuple[str, dict[str, Any]]:
        """``(cache key, response)`` for ``body``, from the cache or else from the endpoint."""
        key = cache_key(source_sha256, prompt_version, self.config.model, body)
        cached = self.cache.get(key)
        if cached is not None:
            return key, cached
        if self.cache.offline:
            raise OfflineCacheMiss(
                f"offline: no cached response for this request (key {key}, prompt "
                f"{prompt_version}, model {self.config.model}) in {self.cache.root}"
            )
        response = self.client.create(body)
        self.cache.put(
            key,
            source_sha256=source_sha256,
            prompt_version=prompt_version,
            request=body,
            response=response,
        )
        return key, response


def _reask(error: str) -> str:
    return (
        "Your previous reply could not be used:\n"
        f"{error}\n"
        "Reply again with one JSON object only, valid against the schema in the system message, "
        "that fixes exactly these problems. Add no other text."
    )


def ask_json(
    session: VlmSession,
    prompt: Prompt,
    user_content: str | list[dict[str, Any]],
    source_sha256: str,
    check: Callable[[str], T],
) -> StageResult[T]:
    """Ask, check the reply with ``check`` (raising :class:`ReplyRejected`), re-ask once."""
    messages: list[dict[str, Any]] = [
        {"role": "system", "content": prompt.system},
        {"role": "user", "content": user_content},
    ]
    schema = prompt.response_model.model_json_schema()
    errors: list[str] = []
    keys: list[str] = []
    for attempt in range(2):
        body = request_body(session.config, messages, schema, prompt.response_model.__name__)
        key, response = session.complete(body, source_sha256, prompt.version)
        keys.append(key)
        text = reply_text(response)
        try:
            return StageResult(check(text), text, attempt + 1, tuple(keys))
        except ReplyRejected as error:
            errors.append(f"{error} (cached response {session.cache.path(key)})")
            messages = messages + [
                {"role": "assistant", "content": text},
                {"role": "user", "content": _reask(str(error))},
            ]
    raise StageError(prompt.stage, prompt.domain, errors)


def _parse_model(text: str, prompt: Prompt) -> Any:
    try:
        data = parse_json_text(text, "the reply")
    except SpecFormatError as error:
        raise ReplyRejected(str(error)) from error
    try:
        return prompt.response_model.model_validate(data)
    except ValidationError as error:
        raise ReplyRejected(
            f"the reply does not match the {prompt.response_model.__name__} schema:\n"
            f"{format_validation_error(error)}"
        ) from error


def run_stage1(
    video: str | os.PathLike[str],
    domain: Domain,
    session: VlmSession,
    sampling: FrameSampling | None = None,
) -> StageResult[Trace]:
    """Video → semantic trace (Sec. 4.1)."""
    prompt = render("stage1", domain)
    frames = sample_frames(video, sampling or FrameSampling())
    content: list[dict[str, Any]] = [
        {
            "type": "text",
            "text": f"{len(frames)} frames sampled from the video, in time order.",
        }
    ]
    for number, frame in enumerate(frames, start=1):
        content.append({"type": "text", "text": f"Frame {number} at t = {frame.time_s:.2f} s:"})
        content.append({"type": "image_url", "image_url": {"url": frame.data_url()}})

    def check(text: str) -> Trace:
        trace: Trace = _parse_model(text, prompt)
        problems = check_trace(trace)
        if problems:
            raise ReplyRejected("the trace uses atoms outside the ontology:\n" + "\n".join(problems))
        return trace

    return ask_json(session, prompt, content, file_sha256(video), check)


def trace_sha256(trace: Trace) -> str:
    """Digest of a trace's canonical JSON (the input part of Stage 2's cache key)."""
    return hashlib.sha256(canonical_json(trace.model_dump(mode="json")).encode("utf-8")).hexdigest()


def run_stage2(
    trace: Trace,
    session: VlmSession,
    *,
    groundable: Collection[str] | None = None,
    reject_candidates: bool = False,
) -> StageResult[BankOutcome]:
    """Semantic trace → validated candidate bank (Sec. 4.2).

    Rejected candidates stay in the bank and report, as in the paper; with
    ``reject_candidates`` any rejection counts as a failed reply and triggers the re-ask.
    """
    domain = trace_domain(trace)
    prompt = render("stage2", domain)
    document = canonical_json(trace.model_dump(mode="json"))
    content = f"Semantic {domain} trace:\n{document}"

    def check(text: str) -> BankOutcome:
        bank: Bank = _parse_model(text, prompt)
        if bank.provenance is not None:
            raise ReplyRejected("provenance: the reply may not set this field")
        candidates: list[Candidate] = list(bank.candidate_specifications)
        for position, candidate in enumerate(candidates):
            if candidate.origin != "vlm":
                raise ReplyRejected(
                    f"candidate_specifications.{position}.origin: the reply may not set this field"
                )
        report = validate_bank(bank, trace=trace, groundable=groundable)
        if reject_candidates and report.rejected:
            raise ReplyRejected(
                "some candidates break the grammar rules:\n"
                + "\n".join(f"{v.candidate_id}: {v.reason}" for v in report.rejected)
            )
        return BankOutcome(bank, report)

    return ask_json(session, prompt, content, trace_sha256(trace), check)
