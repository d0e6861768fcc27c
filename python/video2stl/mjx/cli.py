"""``video2stl brax train|eval|seeds|seeds-plot|experts`` (paper Sec. 5.1 on MuJoCo MJX with Brax PPO).

* ``video2stl brax train --run-dir DIR [--reward heuristic|stl --bank GROUNDED.json]`` — PPO
  with the paper's settings towards ``--num-timesteps``, resuming from ``DIR/checkpoint.pkl``;
  ``--max-seconds`` ends the run at the next checkpoint past that time.
* ``video2stl brax eval --checkpoint DIR/checkpoint.pkl --method NAME --out RESULTS_DIR`` —
  the evaluation protocol; writes ``NAME.json``, ``NAME.md``, ``NAME_params.pkl`` (normaliser and
  policy), ``comparison.png`` (every method in ``RESULTS_DIR``) and, with ``--video``, an MP4.
* ``video2stl brax experts --checkpoint CKPT -o experts.h5`` — the trot-expert trajectories.
* ``video2stl brax seeds A.json B.json ... [-o TABLE.md] [--json OUT.json]`` — evaluations of
  one method trained with different seeds, as mean ± std over seeds per commanded velocity.
* ``video2stl brax seeds-plot A_SEEDS.json B_SEEDS.json ... -o PLOT.png`` — several methods'
  aggregates (``seeds --json``) in one figure, success and CoT, beside the paper's figures.

``--model barkour`` (default) loads Barkour vb through ``--menagerie`` or ``$MENAGERIE_ROOT``;
``--model quadruped`` the project's own model; anything else is read as an MJCF path.
Exit codes: 0 done; 2 bad input (missing file, bad option).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import subprocess
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from video2stl.mjx.ppo_settings import PPOSettings

EXIT_OK = 0
EXIT_BAD_INPUT = 2
RESULTS_DIR = Path("results/brax/barkour_joystick")


def _model(args: argparse.Namespace) -> Any:
    from video2stl.mjx.quadruped_model import barkour_model_path

    if args.model == "quadruped":
        return None
    if args.model == "barkour":
        return barkour_model_path(args.menagerie)
    return Path(args.model)


def _env(args: argparse.Namespace, reward_mode: str = "heuristic", stl_reward: Any = None,
         evaluation: bool = False, obs_history: int | None = None) -> Any:
    from video2stl.mjx.joystick_env import JoystickConfig, JoystickEnv

    config = JoystickConfig(obs_history=obs_history or args.obs_history or 15)
    if evaluation:
        config = replace(config, command_resample_steps=0,
                         init_joint_noise=args.init_joint_noise)
    return JoystickEnv(_model(args), config, reward_mode, stl_reward)  # type: ignore[arg-type]


def _git_commit() -> str:
    """``$VIDEO2STL_GIT_COMMIT`` (for copies of the tree without ``.git``), else ``git``'s HEAD."""
    given = os.environ.get("VIDEO2STL_GIT_COMMIT")
    if given:
        return given
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             check=True, cwd=Path(__file__).resolve().parent)
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _train(args: argparse.Namespace) -> int:
    from video2stl.mjx.train import stl_step_share, train

    settings = PPOSettings(
        num_timesteps=args.num_timesteps, num_envs=args.num_envs, batch_size=args.batch_size,
        unroll_length=args.unroll_length, num_minibatches=args.num_minibatches,
        num_updates_per_batch=args.num_updates_per_batch, discounting=args.discounting,
        learning_rate=args.learning_rate, entropy_cost=args.entropy_cost,
        episode_length=args.episode_length, checkpoint_every=args.checkpoint_every,
        run_evals=not args.no_evals, num_eval_envs=args.num_eval_envs,
        domain_randomization=not args.no_randomization, seed=args.seed,
    )
    extra: dict[str, Any] = {"reward": args.reward, "bank": str(args.bank) if args.bank else None}
    stl_reward = None
    if args.reward == "stl":
        if args.bank is None:
            raise FileNotFoundError("--reward stl needs --bank GROUNDED.json (a filtered bank)")
        from video2stl.grounding.artifact import GroundedBank
        from video2stl.mjx.stl_reward import LocomotionSTLReward

        stl_reward = LocomotionSTLReward(GroundedBank.load(args.bank), backend=args.stl_backend,
                                         spec_weight=args.spec_weight)
        extra["stl_backend"] = args.stl_backend
        if args.spec_weight is not None:
            extra["spec_weight"] = args.spec_weight
    elif args.spec_weight is not None:
        raise ValueError("--spec-weight applies to --reward stl only")
    env = _env(args, args.reward, stl_reward)
    if stl_reward is not None and args.measure_stl_share:
        share = stl_step_share(env, _env(args), num_envs=args.share_envs)
        print(f"STL reward share of the env step: {share['stl_share']:.1%} "
              f"({share['stl_step_seconds'] * 1e3:.2f} ms vs {share['base_step_seconds'] * 1e3:.2f}"
              f" ms per step of {args.share_envs} envs)")
        extra["stl_step_share"] = share
        Path(args.run_dir).mkdir(parents=True, exist_ok=True)
        from video2stl.spec.atomic_io import write_json_atomic

        write_json_atomic(Path(args.run_dir) / "stl_step_share.json", share)
    if args.branch_from is not None:
        _branch(args.branch_from, Path(args.run_dir))
    result = train(env, settings, args.run_dir, max_seconds=args.max_seconds,
                   extra_progress=extra)
    state = "finished" if result.finished else "paused (run again to continue)"
    print(f"train: {result.env_steps:,} of {settings.num_timesteps:,} env steps, {state}; "
          f"{result.run_seconds:.0f}s this run, {result.env_steps_per_second:,.0f} env-steps/s")
    return EXIT_OK


def _branch(source: Path, run_dir: Path) -> None:
    """Branch ``run_dir`` from ``source`` once; the same command then resumes the branch."""
    from video2stl.mjx.train import PROGRESS, branch

    progress_path = run_dir / PROGRESS
    if progress_path.is_file():
        recorded = json.loads(progress_path.read_text()).get("branched_from", {})
        if recorded.get("checkpoint") != str(source):
            raise ValueError(f"{run_dir} holds a run that was not branched from {source}")
        return
    start = branch(source, run_dir)
    print(f"branched {run_dir} from {source} at {start['env_steps']:,} env steps")


def _eval(args: argparse.Namespace) -> int:
    commit = _git_commit()
    if args.video:
        os.environ.setdefault("MUJOCO_GL", "egl")
    import jax

    from video2stl.mjx.evaluate import (
        VelocityResult,
        evaluate_policy,
        result_records,
        write_plot,
        write_table,
        write_video,
    )
    from video2stl.mjx.seeds import seed_fields
    from video2stl.mjx.train import load_params, make_inference, save_params
    from video2stl.spec.atomic_io import write_json_atomic

    started = time.monotonic()
    params, meta = load_params(args.checkpoint)
    env = _env(args, evaluation=True, obs_history=meta.get("obs_history"))
    policy = make_inference(env, params, meta)
    results, recorded = evaluate_policy(env, policy, args.velocities, args.rollouts,
                                        args.steps, args.warmup, args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    progress_path = Path(args.checkpoint).parent / "progress.json"
    progress = json.loads(progress_path.read_text()) if progress_path.is_file() else {}
    devices = jax.devices()
    record = {
        "method": args.method, "env": "barkour_joystick", "model": str(_model(args) or
                                                                      "video2stl quadruped"),
        "env_steps": int(meta.get("env_steps", 0)), **seed_fields(meta, args.seed),
        "episodes_per_velocity": args.rollouts, "steps_per_episode": args.steps,
        "warmup_steps": args.warmup, "reward_mode": meta.get("reward_mode"),
        "ppo_settings": meta.get("settings"), "results": result_records(results),
        "train_wall_seconds": progress.get("wall_seconds"),
        "train_runs": progress.get("runs", []),
        "eval_wall_seconds": time.monotonic() - started,
        "machine": f"{platform.node()}: {len(devices)} x {devices[0].device_kind}",
        "init_joint_noise": args.init_joint_noise,
        "git_commit": commit, "command_line": " ".join(sys.argv),
    }
    write_json_atomic(out / f"{args.method}.json", record)
    write_table(out / f"{args.method}.md", results, f"{args.method} ({record['env_steps']:,} "
                f"env steps)")
    save_params(out / f"{args.method}_params.pkl", (params[0], params[1], None),
                {k: v for k, v in meta.items()})
    runs: dict[str, list[VelocityResult]] = {}
    for path in sorted(out.glob("*.json")):
        loaded = json.loads(path.read_text())
        if isinstance(loaded, dict) and "results" in loaded and "method" in loaded:
            runs[str(loaded["method"])] = [VelocityResult(**r) for r in loaded["results"]]
    if importlib.util.find_spec("matplotlib") is None:
        print("matplotlib is not installed here: comparison.png not written")
    else:
        write_plot(out / "comparison.png", runs)
    if args.video:
        vx = min(recorded, key=lambda v: abs(v - args.video_velocity))
        frames = int(args.video_seconds / float(env.dt))
        write_video(args.video, env, recorded[vx].qpos[0, :frames])
        print(f"video of v_cmd {vx} -> {args.video}")
    print(f"eval: {out / (args.method + '.json')}")
    return EXIT_OK


def _seeds(args: argparse.Namespace) -> int:
    from video2stl.mjx.seeds import aggregate_seeds, load_seed_evaluation, seeds_record, seeds_table
    from video2stl.spec.atomic_io import write_json_atomic, write_text_atomic

    aggregate = aggregate_seeds([load_seed_evaluation(path) for path in args.files])
    text = seeds_table(aggregate)
    if args.output is None:
        print(text, end="")
    else:
        write_text_atomic(args.output, text)
        print(f"seeds: {args.output}")
    if args.json is not None:
        write_json_atomic(args.json, seeds_record(aggregate))
        print(f"seeds: {args.json}")
    return EXIT_OK


def _seeds_plot(args: argparse.Namespace) -> int:
    from video2stl.mjx.seeds import load_seeds_record, write_seeds_plot

    aggregates = [load_seeds_record(path) for path in args.files]
    print(f"seeds plot: {write_seeds_plot(args.output, aggregates)}")
    return EXIT_OK


def _experts(args: argparse.Namespace) -> int:
    from video2stl.mjx.experts import collect_experts
    from video2stl.mjx.train import load_params, make_inference

    commit = _git_commit()
    params, meta = load_params(args.checkpoint)
    env = _env(args, evaluation=True, obs_history=meta.get("obs_history"))
    policy = make_inference(env, params, meta)
    provenance = {"policy_checkpoint": str(args.checkpoint),
                  "policy_env_steps": int(meta.get("env_steps", 0)),
                  "policy_reward_mode": meta.get("reward_mode"),
                  "model": str(_model(args) or "video2stl quadruped"),
                  "init_joint_noise": args.init_joint_noise, "git_commit": commit}
    data = collect_experts(env, policy, args.num, args.steps, seed=args.seed,
                           provenance=provenance)
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    data.save(args.output)
    kept = sum(t.success for t in data.trajectories)
    tracked = sum(bool(t.meta["tracked"]) for t in data.trajectories)
    print(f"experts: {len(data)} trajectories ({kept} without a fall, {tracked} tracking the "
          f"command within 15 %) -> {args.output}")
    return EXIT_OK


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", default="barkour",
                        help="barkour (default), quadruped (the project's model) or an MJCF path")
    parser.add_argument("--menagerie", help="menagerie root or Barkour folder "
                                            "(default: $MENAGERIE_ROOT)")
    parser.add_argument("--obs-history", type=int,
                        help="observation frames stacked (train: 15; eval/experts: the "
                             "checkpoint's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--init-joint-noise", type=float, default=0.05,
                        help="eval/experts: uniform joint offset (rad) at reset, so rollouts "
                             "differ (0.05)")


def _run(body: Any, args: argparse.Namespace) -> int:
    try:
        code: int = body(args)
        return code
    except (FileNotFoundError, ValueError) as exc:
        print(f"video2stl brax {args.brax_command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


def register(subparsers: Any) -> None:
    """Add ``brax`` with its ``train``, ``eval``, ``seeds``, ``seeds-plot`` and ``experts``
    sub-commands."""
    defaults = PPOSettings()
    brax = subparsers.add_parser("brax", help="Brax PPO on MJX Barkour (Sec. 5.1)",
                                 description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = brax.add_subparsers(dest="brax_command", required=True, metavar="BRAX_COMMAND")

    train = commands.add_parser("train", help="PPO with checkpoint and resume")
    _common(train)
    train.add_argument("--run-dir", type=Path, required=True)
    train.add_argument("--reward", choices=("heuristic", "stl"), default="heuristic")
    train.add_argument("--bank", type=Path, help="filtered grounded bank JSON (--reward stl)")
    train.add_argument("--stl-backend", choices=("jax", "callback"), default="jax")
    train.add_argument("--branch-from", type=Path, default=None,
                       help="start a new run directory from another run's checkpoint.pkl "
                            "(parameters and env steps carry over), e.g. for an ablation")
    train.add_argument("--spec-weight", type=float, default=None,
                       help="replace the preset's w_spec (GPT-5.6 / Qwen banks); 0 trains the "
                            "ablation without the specification term")
    train.add_argument("--max-seconds", type=float, default=float("inf"))
    train.add_argument("--measure-stl-share", action="store_true",
                       help="time the env step with and without the STL term first")
    train.add_argument("--share-envs", type=int, default=1024)
    train.add_argument("--no-evals", action="store_true", help="skip Brax's periodic evals")
    train.add_argument("--no-randomization", action="store_true")
    for name, value in asdict(defaults).items():
        if isinstance(value, (int, float)) and not isinstance(value, bool) and name != "seed":
            train.add_argument(f"--{name.replace('_', '-')}", type=type(value), default=value)
    train.set_defaults(func=lambda a: _run(_train, a))

    evaluate = commands.add_parser("eval", help="the paper's evaluation protocol")
    _common(evaluate)
    evaluate.add_argument("--checkpoint", type=Path, required=True)
    evaluate.add_argument("--method", required=True, help="heuristic or the bank name")
    evaluate.add_argument("--out", type=Path, default=RESULTS_DIR)
    evaluate.add_argument("--rollouts", type=int, default=20)
    evaluate.add_argument("--steps", type=int, default=500)
    evaluate.add_argument("--warmup", type=int, default=50)
    evaluate.add_argument("--velocities", type=float, nargs="+",
                          default=[0.3, 0.5, 0.7, 1.0, 1.3, 1.6, 1.9, 2.0, 2.1])
    evaluate.add_argument("--video", type=Path, help="MP4 path (needs MUJOCO_GL=egl|osmesa)")
    evaluate.add_argument("--video-velocity", type=float, default=1.6)
    evaluate.add_argument("--video-seconds", type=float, default=6.0)
    evaluate.set_defaults(func=lambda a: _run(_eval, a))

    seeds = commands.add_parser("seeds", help="several seeds' evaluations as mean ± std")
    seeds.add_argument("files", nargs="+", type=Path,
                       help="evaluation JSONs of one method, one per training seed")
    seeds.add_argument("-o", "--output", type=Path, help="Markdown file (default: stdout)")
    seeds.add_argument("--json", type=Path, help="also write the aggregate as JSON")
    seeds.set_defaults(func=lambda a: _run(_seeds, a))

    seeds_plot = commands.add_parser("seeds-plot", help="methods' seed aggregates in one figure")
    seeds_plot.add_argument("files", nargs="+", type=Path,
                            help="aggregates written by `brax seeds --json`, one per method")
    seeds_plot.add_argument("-o", "--output", type=Path, required=True, help="PNG file")
    seeds_plot.set_defaults(func=lambda a: _run(_seeds_plot, a))

    experts = commands.add_parser("experts", help="trot-expert trajectories (dataset format)")
    _common(experts)
    experts.add_argument("--checkpoint", type=Path, required=True)
    experts.add_argument("-o", "--output", type=Path, required=True)
    experts.add_argument("--num", type=int, default=50)
    experts.add_argument("--steps", type=int, default=500)
    experts.set_defaults(func=lambda a: _run(_experts, a))

