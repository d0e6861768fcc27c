"""Sub-commands of the specification layer: ``trace``, ``bank``, ``validate``, ``show``.

* ``video2stl trace VIDEO --domain D`` — Stage 1 (paper Sec. 4.1): video → semantic trace JSON.
* ``video2stl bank TRACE.json`` — Stage 2 (Sec. 4.2): trace → candidate bank JSON, validated.
* ``video2stl validate BANK.json [--trace T] [--domain D] [--json] [--strict]`` — the strict
  validator; exit 0 for a well-formed file, 1 with ``--strict`` when a candidate is rejected,
  2 for a malformed file.
* ``video2stl show BANK.json`` — a table of id, status, span, predicates and formula.

``BANK`` may also be the name of an embedded paper bank (``pushcube``, ``locomotion_gpt``, …).
Exit codes of ``trace``/``bank``: 0 done, 1 the VLM stage failed, 2 bad input or settings.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Collection
from pathlib import Path
from typing import Any

from video2stl.spec.atomic_io import dumps_json, write_text_atomic
from video2stl.spec.bank_models import Bank, bank_domain
from video2stl.spec.banks import EMBEDDED_BANKS, embedded_path
from video2stl.spec.cache import OfflineCacheMiss, ResponseCache, default_cache_dir
from video2stl.spec.client import ClientConfig, ClientError
from video2stl.spec.formula_tree import symbolic_span
from video2stl.spec.loading import load_bank, load_trace
from video2stl.spec.ontology import DOMAINS, ontology_for
from video2stl.spec.stages import StageError, VlmSession, run_stage1, run_stage2
from video2stl.spec.trace_checks import trace_domain
from video2stl.spec.trace_models import Trace
from video2stl.spec.validator import ValidationReport, validate_bank
from video2stl.spec.video import FrameSampling

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_MALFORMED = 2


def _error(command: str, message: str) -> None:
    print(f"video2stl {command}: error: {message}", file=sys.stderr)


def _add_client_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("VLM endpoint (defaults from VIDEO2STL_* variables)")
    group.add_argument("--model", help="model name (default $VIDEO2STL_MODEL)")
    group.add_argument("--base-url", help="OpenAI-compatible base URL (default $VIDEO2STL_BASE_URL)")
    group.add_argument("--temperature", type=float, default=0.0, help="sampling temperature (0)")
    group.add_argument("--timeout", type=float, default=120.0, help="seconds per request (120)")
    group.add_argument("--retries", type=int, default=4, help="retries on 429/5xx/timeouts (4)")
    group.add_argument("--max-tokens", type=int, help="reply token limit (server default)")
    group.add_argument(
        "--response-format",
        choices=("none", "json_object", "json_schema"),
        default="json_object",
        help="response_format sent to the server (json_object)",
    )
    group.add_argument("--cache-dir", type=Path, help="response cache (default $VIDEO2STL_CACHE_DIR)")
    group.add_argument(
        "--offline", action="store_true", help="never use the network; fail if a reply is not cached"
    )
    parser.add_argument("-o", "--output", type=Path, help="write the JSON here (default stdout)")


def _add_groundable_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--groundable",
        default="default",
        metavar="default|all|NAME,...",
        help="predicates with a grounded margin: the domain's default set (the grounding "
        "layer's), all (skip the ungrounded rule) or a comma-separated list",
    )


def _session(args: argparse.Namespace) -> VlmSession:
    config = ClientConfig.from_env(
        model=args.model,
        base_url=args.base_url,
        temperature=args.temperature,
        timeout_s=args.timeout,
        max_retries=args.retries,
        max_tokens=args.max_tokens,
        response_format=args.response_format,
    )
    cache = ResponseCache(args.cache_dir or default_cache_dir(), offline=args.offline)
    return VlmSession(config, cache)


def _groundable(value: str, domain: str) -> Collection[str] | None:
    if value == "default":
        return ontology_for(domain).default_groundable
    if value == "all":
        return None
    names = frozenset(name.strip() for name in value.split(",") if name.strip())
    if not names:
        raise ValueError("--groundable needs default, all or a comma-separated list of names")
    return names


def _write(document: Any, output: Path | None) -> None:
    text = dumps_json(document)
    if output is None:
        sys.stdout.write(text)
    else:
        write_text_atomic(output, text)


def _trace(args: argparse.Namespace) -> int:
    try:
        sampling = FrameSampling(
            num_frames=None if args.fps is not None else args.frames,
            fps=args.fps,
            max_side=args.max_side,
        )
        session = _session(args)
        result = run_stage1(args.video, args.domain, session, sampling)
    except (StageError, ClientError, OfflineCacheMiss) as error:
        _error("trace", str(error))
        return EXIT_FAILED
    except (ValueError, OSError) as error:
        _error("trace", str(error))
        return EXIT_MALFORMED
    _write(result.value.model_dump(mode="json"), args.output)
    return EXIT_OK


def _bank(args: argparse.Namespace) -> int:
    try:
        trace = load_trace(args.trace, args.domain)
        groundable = _groundable(args.groundable, trace_domain(trace))
        session = _session(args)
        result = run_stage2(trace, session, groundable=groundable, reject_candidates=args.strict)
    except (StageError, ClientError, OfflineCacheMiss) as error:
        _error("bank", str(error))
        return EXIT_FAILED
    except (ValueError, OSError) as error:
        _error("bank", str(error))
        return EXIT_MALFORMED
    _write(result.value.bank.model_dump(mode="json", exclude_defaults=True), args.output)
    print(_table(result.value.report), file=sys.stderr)
    return EXIT_OK


def _resolve_bank(argument: str) -> Path:
    path = Path(argument)
    if not path.exists() and argument in EMBEDDED_BANKS:
        return embedded_path(argument)
    return path


def _checked(args: argparse.Namespace) -> tuple[Bank, ValidationReport]:
    bank = load_bank(_resolve_bank(args.bank), args.domain)
    trace: Trace | None = None
    if args.trace is not None:
        trace = load_trace(args.trace, bank_domain(bank))
    groundable = _groundable(args.groundable, bank_domain(bank))
    return bank, validate_bank(bank, trace=trace, groundable=groundable)


def _validate(args: argparse.Namespace) -> int:
    try:
        _, report = _checked(args)
    except (ValueError, OSError) as error:
        _error("validate", str(error))
        return EXIT_MALFORMED
    if args.json:
        sys.stdout.write(json.dumps(report.to_json(), indent=2) + "\n")
    else:
        for verdict in report.verdicts:
            line = f"{verdict.candidate_id}: {verdict.status}"
            print(line if verdict.reason is None else f"{line}: {verdict.reason}")
        print(
            f"{len(report.accepted)} ok, {len(report.rejected)} rejected "
            f"({report.domain}, {report.ontology_version})"
        )
    return EXIT_FAILED if args.strict and report.rejected else EXIT_OK


def _table(report: ValidationReport) -> str:
    rows = [("id", "status", "span", "predicates", "formula")]
    for verdict in report.verdicts:
        if verdict.formula is None:
            span, predicates = "-", "-"
        else:
            span = str(symbolic_span(verdict.formula.tree()))
            predicates = ", ".join(verdict.formula.predicates)
        status = verdict.status if verdict.origin == "vlm" else f"{verdict.status} (implementation)"
        rows.append((verdict.candidate_id, status, span, predicates, verdict.formula_text))
    widths = [max(len(row[i]) for row in rows) for i in range(4)]
    lines = ["  ".join(row[i].ljust(widths[i]) for i in range(4)) + "  " + row[4] for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths) + "  " + "-" * len("formula"))
    for verdict in report.rejected:
        lines.append(f"{verdict.candidate_id}: rejected: {verdict.reason}")
    return "\n".join(lines)


def _show(args: argparse.Namespace) -> int:
    try:
        _, report = _checked(args)
    except (ValueError, OSError) as error:
        _error("show", str(error))
        return EXIT_MALFORMED
    print(_table(report))
    return EXIT_OK


def _add_bank_reading(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bank", help="Stage-2 bank JSON, or the name of an embedded bank")
    parser.add_argument("--trace", type=Path, help="Stage-1 trace the bank came from (support rule)")
    parser.add_argument("--domain", choices=DOMAINS, help="the bank's domain (default: detected)")
    _add_groundable_option(parser)


def register(subparsers: Any) -> None:
    """Add ``trace``, ``bank``, ``validate`` and ``show`` to the ``video2stl`` command line."""
    trace = subparsers.add_parser("trace", help="Stage 1: video -> semantic trace (JSON)")
    trace.add_argument("video", type=Path, help="source video file")
    trace.add_argument("--domain", choices=DOMAINS, required=True)
    sampling = trace.add_mutually_exclusive_group()
    sampling.add_argument("--frames", type=int, default=16, help="frames sampled uniformly (16)")
    sampling.add_argument("--fps", type=float, help="sample at this rate instead")
    trace.add_argument("--max-side", type=int, default=512, help="longest image side in pixels (512)")
    _add_client_options(trace)
    trace.set_defaults(func=_trace)

    bank = subparsers.add_parser("bank", help="Stage 2: semantic trace -> candidate bank (JSON)")
    bank.add_argument("trace", type=Path, help="Stage-1 trace JSON")
    bank.add_argument("--domain", choices=DOMAINS, help="the trace's domain (default: detected)")
    bank.add_argument(
        "--strict", action="store_true", help="treat any rejected candidate as a failed reply (re-ask)"
    )
    _add_groundable_option(bank)
    _add_client_options(bank)
    bank.set_defaults(func=_bank)

    validate = subparsers.add_parser("validate", help="check a bank against the strict grammar")
    _add_bank_reading(validate)
    validate.add_argument("--json", action="store_true", help="print [{candidate_id, status, reason}]")
    validate.add_argument("--strict", action="store_true", help="exit 1 when any candidate is rejected")
    validate.set_defaults(func=_validate)

    show = subparsers.add_parser("show", help="print a bank as a table")
    _add_bank_reading(show)
    show.set_defaults(func=_show)
