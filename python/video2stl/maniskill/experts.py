"""Expert trajectories D+ (and failures) for the four ManiSkill tasks (paper Sec. 4.3, 5.2).

:func:`collect` runs a task's expert controller until it has the requested numbers of
successful and failed episodes and writes them, with their provenance, as a trajectory file
(``video2stl.datasets``, written atomically). Every recorded step is the signal dict of
:func:`video2stl.maniskill.signals.signals_from_env` — the same function the STL reward wrapper
reads during training — so the bank is grounded on the very signals it later rewards. Signals
are state-based, so the expert's control mode does not matter for grounding.

Controllers: PushCube-v1 — :mod:`.scripted_pusher` (numpy only, ``pd_ee_delta_pos``);
StackCube-v1, PlaceSphere-v1, LiftPegUpright-v1 — :mod:`.planned_experts` (mplib screw motions,
``pd_joint_pos``; needs ``numpy<2``, see ``docs/MANISKILL_EXPERTS.md``). An episode's success is
ManiSkill's ``info["success"]`` at its last step (success-at-end; a kept success holds it over
its last :data:`SUCCESS_HOLD_STEPS` states); an attempt whose outcome is not the one asked for
(a failure mode that happens to succeed, a success run that fails or holds success too briefly,
a path mplib cannot plan, or an episode longer than the task's training episode) is discarded
and retried with fresh seeds; every attempt is recorded in the dataset meta.

One command per task (``video2stl maniskill collect TASK -o FILE`` calls :func:`collect`)::

    python -m video2stl.maniskill.experts PushCube-v1 -o results/maniskill/pushcube/experts.h5
"""

from __future__ import annotations

import argparse
import datetime
import platform
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from video2stl.datasets import Trajectory, TrajectorySet
from video2stl.maniskill.signals import signals_from_env
from video2stl.maniskill.tasks import SIM_BACKEND, task_spec

Progress = Callable[[str], None]

SUCCESS_HOLD_STEPS = 3
"""Final states over which a successful episode must hold ManiSkill's success: the task's
post-conditions (released, static) are kept for a few steps, not only touched at the end."""
MAX_ATTEMPT_FACTOR = 10
"""An episode is retried at most this many times before collection gives up."""
CONTROL_MODES = {
    "PushCube-v1": "pd_ee_delta_pos",
    "StackCube-v1": "pd_joint_pos",
    "PlaceSphere-v1": "pd_joint_pos",
    "LiftPegUpright-v1": "pd_joint_pos",
}
"""Control mode of each task's expert (the planner follows joint paths with ``pd_joint_pos``)."""
PACKAGES = ("mani-skill", "sapien", "torch", "gymnasium", "numpy", "h5py", "mplib")


class CollectionError(RuntimeError):
    """The expert could not produce the requested episodes; the message says which."""


class _StepLimit(Exception):
    """Raised inside a controller's env.step once the episode has used its step budget."""


class _Recorder:
    """A gymnasium wrapper that records the signals of every state the expert passes through."""

    def __init__(self, env: Any, task: str, limit: int) -> None:
        self.env = env
        self.task = task
        self.limit = limit
        self.rows: list[dict[str, np.ndarray]] = []
        self.success = False
        self.steps = 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)

    @property
    def unwrapped(self) -> Any:
        return self.env.unwrapped

    def reset(self, **kwargs: Any) -> Any:
        obs, info = self.env.reset(**kwargs)
        self.rows = [self._row(info)]
        self.success = bool(self.rows[-1]["task_success"] > 0.5)
        self.steps = 0
        return obs, info

    def step(self, action: Any) -> Any:
        if self.steps >= self.limit:
            raise _StepLimit
        result = self.env.step(action)
        self.steps += 1
        self.rows.append(self._row(result[4]))
        self.success = bool(self.rows[-1]["task_success"] > 0.5)
        return result

    def _row(self, info: Any) -> dict[str, np.ndarray]:
        return {name: value[0] for name, value in signals_from_env(self.task, self.env,
                                                                   info).items()}

    def success_held(self, states: int) -> bool:
        """Whether ManiSkill's success holds in each of the last ``states`` recorded states."""
        return len(self.rows) >= states and all(row["task_success"] > 0.5
                                                for row in self.rows[-states:])

    def signals(self) -> dict[str, np.ndarray]:
        return {name: np.stack([row[name] for row in self.rows]) for name in self.rows[0]}


def failure_modes(task: str) -> tuple[str, ...]:
    """The seeded failure modes of ``task``'s expert."""
    env_id = task_spec(task).env_id
    if env_id == "PushCube-v1":
        from video2stl.maniskill.scripted_pusher import FAILURE_MODES

        return FAILURE_MODES
    from video2stl.maniskill.planned_experts import PLANNED

    return PLANNED[env_id][1]


def _check_planner_stack() -> None:
    major = int(np.__version__.split(".")[0])
    if major >= 2:
        raise CollectionError(
            f"the motion-planned experts need mplib 0.1.1, which crashes under numpy "
            f"{np.__version__}: run collection in an environment with numpy<2 "
            "(docs/MANISKILL_EXPERTS.md: python3 -m venv --system-site-packages /work/venv-mp; "
            "/work/venv-mp/bin/pip install 'numpy<2' mplib==0.1.1)")


def _push_episode(recorder: _Recorder, mode: str, rng: np.random.Generator) -> dict[str, Any]:
    from video2stl.maniskill.scripted_pusher import PusherParams, ScriptedPusher

    base = recorder.unwrapped
    params = PusherParams.sample(mode, rng)

    def first(value: Any) -> np.ndarray:
        return np.asarray(value.detach().cpu().numpy()[0], dtype=np.float64)

    pusher = ScriptedPusher(params, first(base.obj.pose.p)[:2],
                            first(base.goal_region.pose.p)[:2])
    ended_by = "controller"
    while True:
        action = pusher.act(first(base.agent.tcp.pose.p), first(base.obj.pose.p)[:2])
        if action is None:
            break
        try:
            recorder.step(action)
        except _StepLimit:
            ended_by = "step_limit"
            break
    return {"controller": "scripted_pusher", "params": asdict(params),
            "final_phase": pusher.phase, "ended_by": ended_by}


def _planned_episode(recorder: _Recorder, mode: str, rng: np.random.Generator) -> dict[str, Any]:
    from video2stl.maniskill.planned_experts import PLANNED, PlannedParams

    controller, _ = PLANNED[recorder.task]
    params = PlannedParams.sample(mode, rng)
    try:
        phase = controller(recorder, params)
        ended_by = "controller"
    except _StepLimit:
        phase, ended_by = "?", "step_limit"
    return {"controller": f"planned_experts.{controller.__name__}", "params": asdict(params),
            "final_phase": phase, "ended_by": ended_by}


def _planner_limits() -> dict[str, Any]:
    from video2stl.maniskill import planned_experts as pe

    return {"joint_vel_limits_rad_s": list(pe.PANDA_JOINT_VEL_LIMITS),
            "joint_acc_limits_rad_s2": list(pe.PANDA_JOINT_ACC_LIMITS),
            "gripper_steps": pe.GRIPPER_STEPS, "settle_steps": pe.SETTLE_STEPS,
            "reach_height_m": pe.REACH_HEIGHT, "carry_clearance_m": pe.CARRY_CLEARANCE,
            "retreat_height_m": pe.RETREAT_HEIGHT, "peg_swing_steps": pe.PEG_SWING_STEPS}


def _versions() -> dict[str, str]:
    found = {"python": platform.python_version()}
    for package in PACKAGES:
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            found[package] = "not installed"
    return found


def collect(
    task: str,
    out_path: str | Path,
    *,
    successes: int,
    failures: int,
    seed: int = 0,
    step_limit: int | None = None,
    command: str | None = None,
    progress: Progress | None = None,
) -> Path:
    """Collect ``successes`` successful and ``failures`` failed expert episodes of ``task`` into
    ``out_path`` (HDF5, written atomically); returns the path.

    Episode ``k``'s env and controller seeds are drawn from ``numpy.random.default_rng(seed)``
    in order, so one ``seed`` reproduces the whole file. Failed episodes cycle through the
    task's failure modes. An attempt still running after ``step_limit`` control steps (default:
    the task's training episode length, ``TaskSpec.train_episode_steps``) is discarded, so every
    kept episode is one the robot completes within an RL episode.
    """
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401  (registers the ManiSkill tasks with gymnasium)

    from video2stl.maniskill.planned_experts import PlanningFailed

    spec = task_spec(task)
    for name, value in (("successes", successes), ("failures", failures), ("seed", seed)):
        if value < 0:
            raise ValueError(f"{name} must be >= 0, got {value}")
    if successes + failures == 0:
        raise ValueError("ask for at least one episode")
    step_limit = spec.train_episode_steps if step_limit is None else step_limit
    if step_limit < 1:
        raise ValueError(f"step_limit must be >= 1, got {step_limit}")
    planned = spec.env_id != "PushCube-v1"
    if planned:
        _check_planner_stack()
    say = progress or (lambda message: print(message, file=sys.stderr))
    env_kwargs: dict[str, Any] = {"obs_mode": "state", "control_mode": CONTROL_MODES[spec.env_id],
                                  "sim_backend": SIM_BACKEND, "robot_uids": "panda"}
    env = gym.make(spec.env_id, max_episode_steps=step_limit + 10, **env_kwargs)
    recorder = _Recorder(env, spec.env_id, step_limit)
    modes = failure_modes(spec.env_id)
    plan = ["success"] * successes + [modes[i % len(modes)] for i in range(failures)]
    seeds = np.random.default_rng(seed)
    trajectories: list[Trajectory] = []
    attempts: list[dict[str, Any]] = []
    started = time.monotonic()
    try:
        for episode, mode in enumerate(plan):
            for attempt in range(MAX_ATTEMPT_FACTOR):
                env_seed, controller_seed = (int(s) for s in seeds.integers(0, 2**31 - 1, 2))
                recorder.reset(seed=env_seed)
                rng = np.random.default_rng(controller_seed)
                try:
                    run = (_planned_episode if planned else _push_episode)(recorder, mode, rng)
                except PlanningFailed as exc:
                    attempts.append({"episode": episode, "attempt": attempt, "mode": mode,
                                     "env_seed": env_seed, "controller_seed": controller_seed,
                                     "success": None, "kept": False, "reason": str(exc)})
                    continue
                success = recorder.success
                held = recorder.success_held(SUCCESS_HOLD_STEPS)
                kept = (success == (mode == "success") and run["ended_by"] == "controller"
                        and (held or mode != "success"))
                attempts.append({"episode": episode, "attempt": attempt, "mode": mode,
                                 "env_seed": env_seed, "controller_seed": controller_seed,
                                 "success": success, "kept": kept, "steps": recorder.steps,
                                 "success_held": held, "ended_by": run["ended_by"]})
                if kept:
                    signals = recorder.signals()
                    trajectories.append(Trajectory(
                        signals=signals, success=success,
                        dt=float(recorder.unwrapped.control_timestep),
                        meta={"mode": mode, "episode": episode, "attempt": attempt,
                              "env_seed": env_seed, "controller_seed": controller_seed,
                              "steps": recorder.steps, "success_at_end": success,
                              "success_ever": bool(signals["task_success"].max() > 0.5), **run},
                    ))
                    say(f"{spec.env_id}: episode {episode + 1}/{len(plan)} mode={mode} "
                        f"success={success} steps={recorder.steps} attempt={attempt}")
                    break
            else:
                raise CollectionError(
                    f"{spec.env_id}: episode {episode} (mode {mode}) did not reach "
                    f"success={mode == 'success'} in {MAX_ATTEMPT_FACTOR} attempts")
    finally:
        env.close()
    meta = {
        "task": spec.env_id,
        "robot": "panda",
        "generator": "video2stl.maniskill.experts.collect",
        "command": command or f"video2stl maniskill collect {spec.env_id} -o {out_path} "
                              f"--successes {successes} --failures {failures} --seed {seed}",
        "controller": "scripted_pusher" if not planned else "planned_experts (mplib screw "
                      "motions through mani-skill's PandaArmMotionPlanningSolver)",
        "control_mode": CONTROL_MODES[spec.env_id],
        "env_kwargs": env_kwargs,
        "seed": seed,
        "episodes_success": successes,
        "episodes_failed": failures,
        "failure_modes": list(modes),
        "step_limit": step_limit,
        "train_episode_steps": spec.train_episode_steps,
        "registered_max_episode_steps": spec.max_episode_steps,
        "planner_limits": _planner_limits() if planned else None,
        "success_definition": 'ManiSkill info["success"] at the final step (success-at-end); '
                              f"a kept success holds it over the last {SUCCESS_HOLD_STEPS} "
                              "states",
        "signals": "video2stl.maniskill.signals.signals_from_env",
        "upright_axis": spec.upright_axis,
        "attempts": attempts,
        "generation_seconds": round(time.monotonic() - started, 3),
        "versions": _versions(),
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
    target = Path(out_path)
    target.parent.mkdir(parents=True, exist_ok=True)
    TrajectorySet(trajectories=trajectories, meta=meta).save(target)
    return target


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m video2stl.maniskill.experts TASK -o FILE [--successes N] [--failures N]``."""
    raw = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("task", help="env id (PushCube-v1, ...) or bank name (pushcube, ...)")
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument("--successes", type=int, default=60)
    parser.add_argument("--failures", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--step-limit", type=int, default=None,
                        help="discard attempts longer than this (default: the task's training "
                             "episode length)")
    args = parser.parse_args(raw)
    command = shlex.join(["python", "-m", "video2stl.maniskill.experts", *raw])
    path = collect(args.task, args.output, successes=args.successes, failures=args.failures,
                   seed=args.seed, step_limit=args.step_limit, command=command)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
