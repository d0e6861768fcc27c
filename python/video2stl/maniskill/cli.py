"""``video2stl maniskill collect|ground|train|eval|plot TASK ...`` and ``table`` (issue 7, paper Sec. 5.2).

* ``collect TASK`` — expert trajectories ``D+`` (and failures) for ``TASK`` into an HDF5 file
  (:func:`video2stl.maniskill.experts.collect`).
* ``ground TASK DATA.h5`` — ground, filter and turn into a reward the task's embedded bank on the
  collected trajectories (Sec. 4.3-4.6, the same steps as ``video2stl ground`` + ``filter``).
* ``train TASK`` — PPO with the paper's settings and the task's batch layout and budget
  (appendix "Hyperparameters"); ``--reward native|stl|stl+native``; ``--max-wall-seconds`` and
  ``--resume CKPT|auto`` cut a run into pieces; on completion the policy is evaluated as ``eval``
  does unless ``--no-eval``.
* ``eval TASK --policy policy.pt`` — success-once / success-at-end over 128 fixed-seed episodes,
  written to ``results/maniskill/<task>/<method>.json`` with the weights beside it, and a
  rendered rollout video.
* ``plot TASK METHOD=progress.csv ...`` — the learning curves of several runs in one figure.
* ``table`` — every results JSON under ``results/maniskill`` as one Markdown table (mean ± std
  over the seeds that have a file), with the paper's figures beside each row.

TASK is a ManiSkill env id (``PushCube-v1``) or the task's bank name (``pushcube``). Defaults
follow ManiSkill's PPO baseline (state observations, ``pd_joint_delta_pos``, seed 1, partial
resets, native ``normalized_dense`` reward).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from video2stl.maniskill.tasks import TaskSpec

EXIT_OK = 0
EXIT_UNSUPPORTED = 1
EXIT_BAD_INPUT = 2


def _spec(task: str) -> Any:
    from video2stl.maniskill.tasks import task_spec

    return task_spec(task)


def _device(name: str) -> Any:
    import torch

    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"--device {name}: CUDA is not available on this machine")
    return torch.device(name)


def _method(reward_mode: str, bank_path: str | None) -> str:
    if reward_mode == "native":
        return "native"
    from video2stl.grounding.artifact import GroundedBank

    assert bank_path is not None
    name = Path(GroundedBank.load(bank_path).bank).stem
    return name if reward_mode == "stl" else f"{name}+native"


def _support_min(millimetres: float | None, spec: TaskSpec) -> float | None:
    """``--support-min-mm`` in metres: the task's default when not given, none for 0."""
    if millimetres is None:
        return spec.support_min
    if not millimetres >= 0.0:
        raise ValueError(f"--support-min-mm must be >= 0, got {millimetres}")
    return millimetres / 1000.0 or None


def _collect(args: argparse.Namespace) -> int:
    from video2stl.maniskill.experts import collect
    from video2stl.maniskill.train import command_line

    spec = _spec(args.task)
    path = collect(spec.env_id, args.output, successes=args.successes,
                   failures=args.failures, seed=args.seed, command=command_line(),
                   progress=print)
    print(f"wrote {path}")
    return EXIT_OK


def _ground(args: argparse.Namespace) -> int:
    from video2stl.datasets import TrajectorySet
    from video2stl.filtering import filter_bank
    from video2stl.grounding.config import GroundingConfig
    from video2stl.grounding.pipeline import ground_bank
    from video2stl.grounding.registry import groundable_predicates
    from video2stl.reward import build_reward
    from video2stl.spec.bank_models import bank_domain
    from video2stl.spec.banks import embedded_path
    from video2stl.spec.loading import load_bank
    from video2stl.spec.validator import validate_bank

    spec = _spec(args.task)
    bank_file = Path(args.bank) if args.bank else embedded_path(spec.bank)
    bank = load_bank(bank_file, None)
    domain = bank_domain(bank)
    report = validate_bank(bank, groundable=groundable_predicates(domain))
    data = TrajectorySet.load(args.data)
    grounded = ground_bank(
        {v.candidate_id: v.formula_text for v in report.accepted}, data,
        bank_name=spec.bank if args.bank is None else str(args.bank),
        dataset_path=str(args.data), domain=domain,
        rejected={v.candidate_id: (v.formula_text, v.reason or "") for v in report.rejected},
        config=GroundingConfig(upright_axis=spec.upright_axis,
                               upright_ends=args.upright_ends or spec.upright_ends,
                               support_min=_support_min(args.support_min_mm, spec)),
    )
    filtered = filter_bank(grounded, data)
    options = {} if args.scale_quantile is None else {"scale_quantile": args.scale_quantile}
    rewarded = build_reward(filtered, data, local_horizon=args.local_horizon, **options)
    rewarded.save(args.output)
    assert rewarded.reward is not None
    print(f"{spec.env_id}: {len(rewarded.kept)} of {len(rewarded.formulas)} candidates kept; "
          f"local {rewarded.reward.local} (H_local {rewarded.reward.local_horizon}), backbone "
          f"{rewarded.reward.backbone} -> {args.output}")
    return EXIT_OK


def _train_config(args: argparse.Namespace) -> Any:
    from video2stl.maniskill.ppo import PPOConfig
    from video2stl.maniskill.train import TrainConfig

    spec = _spec(args.task)
    ppo = PPOConfig(learning_rate=args.learning_rate, gamma=args.gamma,
                    gae_lambda=args.gae_lambda, clip_coef=args.clip_coef, vf_coef=args.vf_coef,
                    ent_coef=args.ent_coef, max_grad_norm=args.max_grad_norm,
                    target_kl=args.target_kl if args.target_kl > 0 else None,
                    update_epochs=args.update_epochs, num_minibatches=args.num_minibatches)
    bank = None if args.bank is None else str(Path(args.bank).resolve())
    if args.reward != "native" and bank is None:
        raise ValueError(f"--reward {args.reward} needs --bank GROUNDED.json (a grounded, "
                         f"filtered bank: `video2stl maniskill ground {args.task} DATA.h5`)")
    method = args.method or _method(args.reward, bank)
    return TrainConfig(
        task=spec.env_id, reward_mode=args.reward,
        num_envs=args.num_envs or spec.num_envs, num_steps=args.num_steps or spec.rollout_steps,
        total_steps=args.total_steps or spec.total_env_steps, seed=args.seed,
        num_workers=args.num_workers or min(os.cpu_count() or 1, args.num_envs or spec.num_envs),
        bank_path=bank, method=method,
        bootstrap_at_done=args.bootstrap_at_done, ppo=ppo,
    )


def _train(args: argparse.Namespace) -> int:
    from video2stl.maniskill.envs import make_training_env
    from video2stl.maniskill.train import CHECKPOINT_NAME, train

    config = _train_config(args)
    device = _device(args.device)
    run_dir = args.out / config.task / config.method / f"seed{config.seed}"
    resume: Path | None = None
    if args.resume == "auto":
        candidate = run_dir / CHECKPOINT_NAME
        resume = candidate if candidate.exists() else None
    elif args.resume is not None:
        resume = Path(args.resume)
        if not resume.exists():
            raise FileNotFoundError(f"--resume {resume}: no such checkpoint")
    elif (run_dir / CHECKPOINT_NAME).exists():
        raise ValueError(f"{run_dir / CHECKPOINT_NAME} exists: pass --resume auto to continue "
                         f"it or choose another --out")
    result = train(config, run_dir, make_training_env, device=device, resume=resume,
                   max_wall_seconds=args.max_wall_seconds)
    print(f"run directory {result.run_dir}: {result.updates_done} updates, "
          f"{result.global_step} env steps, {result.wall_seconds:.1f} s training")
    if result.finished and result.policy is not None and not args.no_eval:
        return _evaluate_and_write(result.policy, args, train_wall=result.wall_seconds)
    return EXIT_OK


def _evaluate_and_write(policy: Path, args: argparse.Namespace, train_wall: float | None) -> int:
    from video2stl.maniskill.envs import make_eval_env
    from video2stl.maniskill.evaluate import record_video, run_evaluation
    from video2stl.maniskill.results import (
        EvaluationRecord,
        results_path,
        write_results,
    )
    from video2stl.maniskill.train import (
        command_line,
        git_commit,
        load_policy,
        machine_description,
    )

    device = _device(args.device)
    agent, record = load_policy(policy, device)
    config = record["config"]
    spec = _spec(config["task"])
    if spec.env_id != _spec(args.task).env_id:
        raise ValueError(f"{policy} was trained on {spec.env_id}, not {args.task}")
    workers = args.eval_workers or min(os.cpu_count() or 1, args.episodes)
    started = time.perf_counter()
    env = make_eval_env(spec.env_id, args.episodes, workers, device)
    try:
        summary = run_evaluation(agent, env, spec.max_episode_steps, args.eval_seed, device)
    finally:
        env.close()
    eval_wall = time.perf_counter() - started
    method = args.method or config["method"]
    out = write_results(EvaluationRecord(
        task=spec.env_id, method=method, reward_mode=config["reward_mode"],
        env_steps_trained=int(record["global_step"]), seed=int(config["seed"]),
        eval_seed=args.eval_seed, summary=summary,
        train_wall_seconds=float(train_wall if train_wall is not None
                                 else record.get("wall_seconds", float("nan"))),
        eval_wall_seconds=eval_wall, machine=machine_description(device),
        git_commit=git_commit(), command=command_line(), train_config=config,
        notes=_notes(config, record),
    ), policy, args.results_dir)
    print(f"{spec.env_id} {method}: success-once {100 * summary.success_once_mean:.1f} ± "
          f"{100 * summary.success_once_std:.1f} %, success-at-end "
          f"{100 * summary.success_at_end_mean:.1f} ± {100 * summary.success_at_end_std:.1f} % "
          f"over {summary.episodes} episodes -> {out}")
    if not args.no_video:
        video = results_path(spec.env_id, method, args.results_dir).with_suffix(".mp4")
        record_video(agent, spec.env_id, video, seed=args.eval_seed, device=device)
        print(f"wrote {video}")
    return EXIT_OK


def _notes(config: dict[str, Any], record: dict[str, Any]) -> str:
    """What differs from the paper's runs (appendix "Hyperparameters")."""
    restarts = int(record.get("env_restarts", 0))
    return (f"{config['num_envs']} CPU PhysX envs x {config['num_steps']} steps per update, "
            f"stepped by {config['num_workers']} processes (paper: ManiSkill GPU simulation); "
            f"bootstrap at done: {config['bootstrap_at_done']}; {restarts} resume(s) restarted "
            f"the env episodes (no simulator state in the checkpoint)")


def _eval(args: argparse.Namespace) -> int:
    if not args.policy.exists():
        raise FileNotFoundError(f"--policy {args.policy}: no such file")
    return _evaluate_and_write(args.policy, args, train_wall=None)


def _plot(args: argparse.Namespace) -> int:
    from video2stl.maniskill.evaluate import plot_learning_curves

    runs: dict[str, Path] = {}
    for item in args.runs:
        method, sep, path = item.partition("=")
        if not sep or not method or not path:
            raise ValueError(f"run {item!r}: expected METHOD=path/to/progress.csv")
        runs[method] = Path(path)
    spec = _spec(args.task)
    out = args.output or Path("results") / "maniskill" / spec.bank / "learning_curve.png"
    print(f"wrote {plot_learning_curves(spec.env_id, runs, out)}")
    return EXIT_OK


def _table(args: argparse.Namespace) -> int:
    from video2stl.maniskill.results import collect_rows, results_table

    if not args.root.is_dir():
        raise FileNotFoundError(f"--root {args.root}: no such folder")
    rows = collect_rows(args.root)
    if not rows:
        raise ValueError(f"--root {args.root}: no results JSON below it")
    text = results_table(rows)
    if args.output is None:
        print(text, end="")
    else:
        from video2stl.spec.atomic_io import write_text_atomic

        print(f"wrote {write_text_atomic(args.output, text)}")
    return EXIT_OK


def _run(command: str, args: argparse.Namespace, body: Any) -> int:
    try:
        code: int = body(args)
        return code
    except (FileNotFoundError, ValueError, KeyError) as exc:
        print(f"video2stl maniskill {command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _add_eval_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("evaluation (Sec. 5.2)")
    group.add_argument("--episodes", type=int, default=128, help="evaluation episodes (128)")
    group.add_argument("--eval-seed", type=int, default=10_000,
                       help="reset seed of the evaluation envs (10000)")
    group.add_argument("--eval-workers", type=int, help="evaluation processes (CPU count)")
    group.add_argument("--results-dir", type=Path, default=Path("results") / "maniskill",
                       help="results root (results/maniskill)")
    group.add_argument("--method", help="name of the run and its results file (default: "
                       "native, the bank's name, or <bank>+native)")
    group.add_argument("--no-video", action="store_true", help="skip the rollout video")


def register(subparsers: Any) -> None:
    """Add ``maniskill`` with its sub-commands to the ``video2stl`` command."""
    top = subparsers.add_parser("maniskill", help="ManiSkill3 tasks: experts, grounding, PPO, "
                                "evaluation (Sec. 5.2)", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = top.add_subparsers(dest="maniskill_command", required=True, metavar="COMMAND")

    collect = sub.add_parser("collect", help="expert trajectories D+ for a task")
    collect.add_argument("task")
    collect.add_argument("-o", "--output", type=Path, required=True, help="HDF5 file to write")
    collect.add_argument("--successes", type=int, default=60, help="successful episodes (60)")
    collect.add_argument("--failures", type=int, default=20, help="failed episodes (20)")
    collect.add_argument("--seed", type=int, default=0)
    collect.set_defaults(func=lambda a: _run("collect", a, _collect))

    ground = sub.add_parser("ground", help="ground + filter + reward the task's bank")
    ground.add_argument("task")
    ground.add_argument("data", type=Path, help="trajectory file from `collect`")
    ground.add_argument("-o", "--output", type=Path, required=True, help="grounded bank JSON")
    ground.add_argument("--bank", help="candidate bank JSON (default: the task's embedded bank)")
    ground.add_argument("--upright-ends", choices=("one", "either"),
                        help="Upright's tilt: of the axis's + direction (one) or of the axis line, "
                             "either end up (either) (default: the task's; either for "
                             "LiftPegUpright-v1)")
    ground.add_argument("--support-min-mm", type=float,
                        help="least On_support height tolerance in mm, 0 for none (default: the "
                             "task's; 5 for LiftPegUpright-v1, none for the others)")
    ground.add_argument("--local-horizon", type=int,
                        help="H_local (default: the rule of docs/GROUNDING.md)")
    ground.add_argument("--scale-quantile", type=float,
                        help="alpha of the scales s_i (default: video2stl.reward's)")
    ground.set_defaults(func=lambda a: _run("ground", a, _ground))

    train = sub.add_parser("train", help="PPO on a task with the native or the STL reward")
    train.add_argument("task")
    train.add_argument("--reward", choices=("native", "stl", "stl+native"), default="native",
                       help="native: ManiSkill's normalized_dense; stl: the grounded bank's "
                       "two-timescale reward; stl+native: their sum (native)")
    train.add_argument("--bank", help="grounded, filtered bank JSON (needed for stl rewards)")
    train.add_argument("--num-envs", type=int, help="parallel envs (task default: 2048 "
                       "PushCube, 1024 others)")
    train.add_argument("--num-steps", type=int, help="rollout length per update (20 PushCube, "
                       "50 others)")
    train.add_argument("--total-steps", type=int, help="env-step budget (2M PushCube, 30M "
                       "StackCube, 25M LiftPegUpright, 10M PlaceSphere)")
    train.add_argument("--num-workers", type=int, help="env processes (CPU count)")
    train.add_argument("--seed", type=int, default=1, help="(1)")
    train.add_argument("--out", type=Path, default=Path("runs") / "maniskill",
                       help="runs root; the run is OUT/TASK/METHOD/seedN (runs/maniskill)")
    train.add_argument("--resume", help="checkpoint to continue, or `auto` (the run "
                       "directory's checkpoint.pt if there is one)")
    train.add_argument("--max-wall-seconds", type=float,
                       help="stop cleanly (checkpoint written) before this much wall time")
    train.add_argument("--device", default="auto", help="auto (cuda if available), cpu, cuda")
    train.add_argument("--no-eval", action="store_true",
                       help="do not evaluate the finished policy")
    ppo = train.add_argument_group("PPO (paper appendix \"Hyperparameters\")")
    ppo.add_argument("--learning-rate", type=float, default=3e-4)
    ppo.add_argument("--gamma", type=float, default=0.8)
    ppo.add_argument("--gae-lambda", type=float, default=0.9)
    ppo.add_argument("--clip-coef", type=float, default=0.2)
    ppo.add_argument("--vf-coef", type=float, default=0.5)
    ppo.add_argument("--ent-coef", type=float, default=0.0)
    ppo.add_argument("--max-grad-norm", type=float, default=0.5)
    ppo.add_argument("--target-kl", type=float, default=0.1, help="(0.1; 0 disables)")
    ppo.add_argument("--update-epochs", type=int, default=8)
    ppo.add_argument("--num-minibatches", type=int, default=32)
    ppo.add_argument("--bootstrap-at-done", choices=("always", "truncated"), default="always",
                     help="bootstrap V(final_observation) after every ended episode, success "
                     "terminations too, as ManiSkill's PPO baseline (always; with a success "
                     "termination and a positive dense reward, `truncated` teaches the policy "
                     "to avoid success: docs/MANISKILL_PPO.md), or after time limits only")
    _add_eval_options(train)
    train.set_defaults(func=lambda a: _run("train", a, _train))

    evaluate = sub.add_parser("eval", help="success-once / success-at-end of a policy")
    evaluate.add_argument("task")
    evaluate.add_argument("--policy", type=Path, required=True,
                          help="policy.pt or checkpoint.pt of a run")
    evaluate.add_argument("--device", default="auto")
    _add_eval_options(evaluate)
    evaluate.set_defaults(func=lambda a: _run("eval", a, _eval))

    plot = sub.add_parser("plot", help="learning curves of several runs")
    plot.add_argument("task")
    plot.add_argument("runs", nargs="+", help="METHOD=path/to/progress.csv")
    plot.add_argument("-o", "--output", type=Path,
                      help="PNG (results/maniskill/<task short name>/learning_curve.png)")
    plot.set_defaults(func=lambda a: _run("plot", a, _plot))

    table = sub.add_parser("table", help="all results files as one table, beside the paper's")
    table.add_argument("--root", type=Path, default=Path("results") / "maniskill",
                       help="results root (results/maniskill)")
    table.add_argument("-o", "--output", type=Path, help="Markdown file (default: stdout)")
    table.set_defaults(func=lambda a: _run("table", a, _table))
