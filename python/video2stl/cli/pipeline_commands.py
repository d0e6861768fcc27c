"""Pipeline sub-commands ``ground``, ``filter``, ``report``, ``demo`` (Algorithm 1 lines 3-8).

* ``video2stl ground BANK.json DATA.h5 -o GROUNDED.json`` — split the successful trajectories,
  ground thresholds and time bounds on ``D_ground`` (Sec. 4.3); ``BANK`` may also name an
  embedded paper bank (``pushcube``, ``locomotion_gpt``, ...). Candidates the specification
  validator rejects (e.g. an ungrounded predicate) are carried along as rejected.
* ``video2stl filter GROUNDED.json DATA.h5 [-o OUT.json]`` — the expert-consistency filter on
  ``D_filter`` (Sec. 4.4) and the two-timescale reward definition (Sec. 4.6); updates
  ``GROUNDED.json`` in place unless ``-o`` is given.
* ``video2stl report GROUNDED.json DATA.h5 -o DIR`` — ``DIR/report.md`` with PNG plots (a bank
  not yet filtered is filtered in memory first).
* ``video2stl demo [--out DIR]`` — all of it on the embedded PushCube data and bank.

``DATA.h5`` may also be ``embedded:NAME``, a trajectory file shipped with the package
(``embedded:pushcube_v1``, the PushCube-v1 demonstrations).

Exit codes: 0 done; 1 the data do not support the requested step (nothing could be grounded,
no candidate passed the filter, ...); 2 bad input (a missing or malformed file or option).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from video2stl.datasets import DatasetError, TrajectorySet
from video2stl.demo import run_demo
from video2stl.filtering import filter_bank
from video2stl.grounding.artifact import GroundedBank
from video2stl.grounding.config import GroundingConfig
from video2stl.grounding.locomotion import PRESET_NAMES, preset
from video2stl.grounding.pipeline import ground_bank
from video2stl.grounding.quantiles import GroundingError
from video2stl.grounding.registry import DOMAINS, groundable_predicates
from video2stl.report import write_report
from video2stl.reward import DEFAULT_SCALE_QUANTILE, HORIZON_RULES, build_reward
from video2stl.spec.bank_models import bank_domain
from video2stl.spec.banks import EMBEDDED_BANKS, embedded_path
from video2stl.spec.loading import SpecFormatError, load_bank
from video2stl.spec.package_data import EMBEDDED_PREFIX, trajectory_path
from video2stl.spec.validator import validate_bank

_EMBEDDED_DATA = f"or {EMBEDDED_PREFIX}NAME for a file shipped with the package ({EMBEDDED_PREFIX}pushcube_v1)"

EXIT_OK = 0
EXIT_UNSUPPORTED = 1
EXIT_BAD_INPUT = 2


def _error(command: str, message: str) -> None:
    print(f"video2stl {command}: error: {message}", file=sys.stderr)


def _run(command: str, args: argparse.Namespace, body: Any) -> int:
    """Run ``body(args)``, mapping failures to the exit codes above with a one-line message."""
    try:
        code: int = body(args)
        return code
    except (FileNotFoundError, DatasetError, SpecFormatError) as exc:
        _error(command, str(exc))
        return EXIT_BAD_INPUT
    except ValidationError as exc:
        _error(command, "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}"
                                  for e in exc.errors()))
        return EXIT_BAD_INPUT
    except GroundingError as exc:
        _error(command, str(exc))
        return EXIT_UNSUPPORTED


def _ground(args: argparse.Namespace) -> int:
    bank_path = Path(args.bank)
    if not bank_path.exists() and args.bank in EMBEDDED_BANKS:
        bank_path = embedded_path(args.bank)
    bank = load_bank(bank_path, args.domain)
    domain = args.domain or bank_domain(bank)
    report = validate_bank(bank, groundable=groundable_predicates(domain))
    config = GroundingConfig(
        upper_quantile=args.upper_quantile, lower_quantile=args.lower_quantile,
        deadline_quantile=args.deadline_quantile,
        persistence_quantile=args.persistence_quantile, warmup_steps=args.warmup_steps,
        split_fraction=args.split_fraction, split_seed=args.split_seed,
        upright_axis=args.upright_axis, upright_ends=args.upright_ends,
        static_samples=args.static_samples,
        support_samples=args.support_samples, upright_quantile=args.upright_quantile,
        upright_max=None if args.upright_max_deg is None else math.radians(args.upright_max_deg),
        support_min=args.support_min_mm / 1000.0 if args.support_min_mm else None,
    )
    if args.preset is not None and domain != "locomotion":
        raise GroundingError(f"--preset applies to locomotion banks, this bank is {domain}")
    chosen = preset(args.preset, args.mode) if args.preset is not None else None
    data_path = trajectory_path(args.data)
    data = TrajectorySet.load(data_path)
    grounded = ground_bank(
        {v.candidate_id: v.formula_text for v in report.accepted}, data,
        bank_name=str(args.bank), dataset_path=str(data_path), domain=domain,
        rejected={v.candidate_id: (v.formula_text, v.reason or "") for v in report.rejected},
        config=config, locomotion_preset=chosen,
    )
    grounded.save(args.output)
    print(f"grounded {len(grounded.grounded)} of {len(grounded.formulas)} candidates of "
          f"{args.bank} on {len(data)} trajectories -> {args.output}")
    for bound in grounded.bounds:
        print(f"  {bound.symbol} = {bound.value} steps ({bound.kind}, {bound.source})")
    for record in grounded.formulas:
        if record.status == "rejected":
            print(f"  {record.candidate_id}: rejected: {record.reason}")
    return EXIT_OK


def _filter_and_reward(args: argparse.Namespace, grounded: GroundedBank,
                       data: TrajectorySet) -> tuple[GroundedBank, str | None]:
    filtered = filter_bank(grounded, data, alpha=args.alpha, warmup_steps=args.warmup_steps,
                           window=args.window)
    try:
        return build_reward(filtered, data, local_horizon=args.local_horizon,
                            backbone=args.backbone, lambda_local=args.lambda_local,
                            lambda_progress=args.lambda_progress,
                            scale_quantile=args.scale_quantile,
                            horizon_rule=args.horizon_rule,
                            exclude_initially_satisfied=args.exclude_initially_satisfied), None
    except GroundingError as exc:
        return filtered, str(exc)


def _filter(args: argparse.Namespace) -> int:
    grounded = GroundedBank.load(args.grounded)
    data = TrajectorySet.load(trajectory_path(args.data))
    result, problem = _filter_and_reward(args, grounded, data)
    output = args.output or args.grounded
    result.save(output)
    assert result.filter is not None
    print(f"filter: Q{result.filter.alpha:g} over {result.filter.n_trajectories} held-out "
          f"trajectories ({result.filter.rule}) -> {output}")
    for record in result.grounded:
        assert record.filter is not None
        verdict = "kept" if record.filter.kept else "filtered out"
        print(f"  {record.candidate_id:>10}  {record.filter.value: .5g}  {verdict}")
    if problem is not None:
        _error("filter", f"no reward could be built: {problem}")
        return EXIT_UNSUPPORTED
    assert result.reward is not None
    print(f"reward: local {result.reward.local} (H_local = {result.reward.local_horizon}), "
          f"backbone {result.reward.backbone}")
    for candidate, reason in result.reward.excluded.items():
        print(f"  {candidate} left out of the local term: {reason}")
    return EXIT_OK


def _report(args: argparse.Namespace) -> int:
    grounded = GroundedBank.load(args.grounded)
    data = TrajectorySet.load(trajectory_path(args.data))
    if grounded.filter is None:
        print("the bank is not filtered yet: filtering with the default settings for the report",
              file=sys.stderr)
        defaults = argparse.Namespace(alpha=None, warmup_steps=None, window=None,
                                      local_horizon=None, backbone=None, lambda_local=1.0,
                                      lambda_progress=1.0,
                                      scale_quantile=DEFAULT_SCALE_QUANTILE, horizon_rule=None,
                                      exclude_initially_satisfied=False)
        grounded, problem = _filter_and_reward(defaults, grounded, data)
        if problem is not None:
            print(f"no reward section: {problem}", file=sys.stderr)
    files = write_report(grounded, data, args.output)
    print(f"wrote {files.markdown}")
    for figure in files.figures:
        print(f"wrote {figure}")
    return EXIT_OK


def _demo(args: argparse.Namespace) -> int:
    result = run_demo(args.out)
    assert result.grounded.reward is not None
    print(f"wrote {result.bank_file}")
    print(f"wrote {result.report.markdown}")
    for figure in result.report.figures:
        print(f"wrote {figure}")
    kept = [f.candidate_id for f in result.grounded.kept]
    print(f"{len(kept)} of {len(result.grounded.formulas)} PushCube formulas kept; "
          f"local {result.grounded.reward.local}, backbone {result.grounded.reward.backbone}; "
          f"{result.seconds:.2f} s")
    return EXIT_OK


def _add_filter_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("filter (Sec. 4.4)")
    group.add_argument("--alpha", type=float, help="filter quantile (0.10 manipulation, 0.05 "
                       "locomotion)")
    group.add_argument("--warmup-steps", type=int, help="locomotion: steps discarded per "
                       "trajectory (the grounding's warm-up, 50)")
    group.add_argument("--window", type=int, help="locomotion: rolling window (largest span)")
    group = parser.add_argument_group("reward (Sec. 4.6)")
    group.add_argument("--local-horizon", type=int, help="H_local (default: by --horizon-rule)")
    group.add_argument("--horizon-rule", choices=HORIZON_RULES,
                       help="H_local rule when --local-horizon is not given (manipulation: "
                       "all_but_backbone; locomotion: largest)")
    group.add_argument("--exclude-initially-satisfied", action="store_true",
                       help="leave out of the local term every candidate that the first state "
                       "of every D_ground trajectory already satisfies")
    group.add_argument("--backbone", help="candidate id of the long-horizon backbone")
    group.add_argument("--lambda-local", type=float, default=1.0, help="lambda_L (1)")
    group.add_argument("--lambda-progress", type=float, default=1.0, help="lambda_P (1)")
    group.add_argument("--scale-quantile", type=float, default=DEFAULT_SCALE_QUANTILE,
                       help=f"alpha of s_i = Q_alpha(|rho|) over D_ground "
                       f"({DEFAULT_SCALE_QUANTILE})")


def register(subparsers: Any) -> None:
    """Add ``ground``, ``filter``, ``report`` and ``demo`` to the ``video2stl`` command."""
    ground = subparsers.add_parser(
        "ground", help="ground a bank's thresholds and time bounds on trajectories",
        description="Fit every predicate threshold and symbolic time bound on D_ground.")
    ground.add_argument("bank", help="Stage-2 bank JSON, or an embedded bank name")
    ground.add_argument("data", help=f"trajectory file (HDF5, docs/DATASETS.md), {_EMBEDDED_DATA}")
    ground.add_argument("-o", "--output", type=Path, required=True, help="grounded bank JSON")
    ground.add_argument("--domain", choices=DOMAINS, help="bank domain (default: from the file)")
    ground.add_argument("--preset", choices=PRESET_NAMES,
                        help="locomotion: take the constants of this paper table")
    ground.add_argument("--mode", choices=("walk", "trot", "bound"), default="trot",
                        help="gait mode of the preset (trot)")
    defaults = GroundingConfig()
    for name in ("upper_quantile", "lower_quantile", "deadline_quantile", "persistence_quantile",
                 "split_fraction"):
        ground.add_argument(f"--{name.replace('_', '-')}", type=float,
                            default=getattr(defaults, name), help=f"({getattr(defaults, name)})")
    for name in ("warmup_steps", "split_seed"):
        ground.add_argument(f"--{name.replace('_', '-')}", type=int,
                            default=getattr(defaults, name), help=f"({getattr(defaults, name)})")
    ground.add_argument("--upright-axis", choices=("x", "y", "z"), default=defaults.upright_axis,
                        help="object body axis that Upright bounds (z)")
    ground.add_argument("--upright-ends", choices=("one", "either"), default=defaults.upright_ends,
                        help="Upright's tilt: of the axis's + direction from +z (one), or of the "
                             "axis line from the vertical, either end up (either) "
                             f"({defaults.upright_ends})")
    ground.add_argument("--static-samples", choices=("settled", "terminal"),
                        default=defaults.static_samples,
                        help=f"samples of Static's threshold ({defaults.static_samples})")
    ground.add_argument("--support-samples", choices=("resting", "trajectory"),
                        default=defaults.support_samples,
                        help=f"samples of On_support's tolerance ({defaults.support_samples})")
    ground.add_argument("--support-min-mm", type=float,
                        help="least On_support height tolerance in mm (default, or 0: none, the "
                             "data's alone)")
    ground.add_argument("--upright-quantile", type=float,
                        help="quantile of the tilt for Upright's tolerance (--upper-quantile)")
    ground.add_argument("--upright-max-deg", type=float,
                        help="cap on Upright's tolerance in degrees, e.g. the tipping angle")
    ground.set_defaults(func=lambda a: _run("ground", a, _ground))

    filter_parser = subparsers.add_parser(
        "filter", help="filter a grounded bank on held-out trajectories and build the reward",
        description="Expert-consistency filter on D_filter, then the two-timescale reward.")
    filter_parser.add_argument("grounded", type=Path, help="grounded bank JSON")
    filter_parser.add_argument("data", help=f"the trajectory file it was grounded on, {_EMBEDDED_DATA}")
    filter_parser.add_argument("-o", "--output", type=Path,
                               help="write here instead of updating GROUNDED in place")
    _add_filter_options(filter_parser)
    filter_parser.set_defaults(func=lambda a: _run("filter", a, _filter))

    report = subparsers.add_parser(
        "report", help="Markdown report with tables and plots of a grounded bank",
        description="Write DIR/report.md and its PNG plots.")
    report.add_argument("grounded", type=Path, help="grounded (or filtered) bank JSON")
    report.add_argument("data", help=f"the trajectory file it was grounded on, {_EMBEDDED_DATA}")
    report.add_argument("-o", "--output", type=Path, required=True, help="report directory")
    report.set_defaults(func=lambda a: _run("report", a, _report))

    demo = subparsers.add_parser(
        "demo", help="the whole pipeline on the embedded PushCube data and bank",
        description="Ground, filter and reward the paper's PushCube bank on the embedded "
        "ManiSkill trajectories; write grounded_bank.json, report.md and plots.")
    demo.add_argument("--out", type=Path, default=Path("demo_out"),
                      help="output directory (demo_out)")
    demo.set_defaults(func=lambda a: _run("demo", a, _demo))
