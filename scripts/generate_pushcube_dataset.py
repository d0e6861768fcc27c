"""Generate PushCube-v1 trajectories from the real ManiSkill simulator with a scripted pusher.

The trajectories ground and filter the paper's PushCube bank (appendix "Example Grounding -
PushCube"; paper Sec. 4.3 and Algorithm 1 line 3 need successful trajectories D+ and the reward
report also plots failed ones). Each episode resets ``PushCube-v1`` (Panda arm, CPU PhysX,
``pd_ee_delta_pos`` control, state observations) with its own seed and drives the end effector
with a closed-loop scripted controller:

1. ``approach``: fly to a point behind the cube (on the far side from the goal) at a safe height;
2. ``descend``: lower the closed gripper to pushing height;
3. ``push``: push the cube along the cube→target line, re-aiming every step;
4. ``retreat``: back away from the cube and lift;
5. ``hold``: keep still for a few steps so the cube settles.

Episodes requested as successful push to a target near the goal centre. Failed episodes use one
of four seeded failure modes: ``misdirected`` (push at 70°–120° away from the goal direction),
``short`` (stop after at most 6 cm of push), ``miss`` (pass 6–9 cm beside the cube) and
``truncated`` (the successful controller cut off after 15–35 % of the push). An episode's
success flag is ManiSkill's ``info["success"]`` at its final step (success-at-end); an attempt
whose flag does not match the requested outcome is discarded and retried with fresh seeds, and
every attempt is recorded in the dataset metadata.

Usage::

    python scripts/generate_pushcube_dataset.py --episodes-success 40 --episodes-failed 10 \
        --seed 0 --max-steps 100 --out python/video2stl/data/trajectories/pushcube_v1.h5
"""

from __future__ import annotations

import argparse
import datetime
import math
import platform
import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from video2stl.datasets import Trajectory, TrajectorySet
from video2stl.maniskill.signals import STANDARD_NAMES, pushcube_signals

ENV_ID = "PushCube-v1"
ENV_KWARGS: dict[str, Any] = {
    "obs_mode": "state_dict",
    "control_mode": "pd_ee_delta_pos",
    "sim_backend": "physx_cpu",
    "num_envs": 1,
    "robot_uids": "panda",
}
FAILURE_MODES = ("misdirected", "short", "miss", "truncated")
GRIPPER_CLOSED = -1.0
"""Gripper command of ``pd_ee_delta_pos`` (last action entry): -1 closes the Panda fingers."""
METRES_PER_ACTION = 0.04
"""End-effector travel (m) per control step of a constant unit arm action, measured on PushCube-v1.

Panda's ``pd_ee_delta_pos`` sets the end-effector target 0.1 m per unit action ahead of the current
pose, but the PD tracking covers about 40 % of that within one 20 Hz control step."""
PUSH_BRAKE_GAIN = 0.25
"""Push speed (m/step) per metre still to go, so the cube is not flung past its target."""
PUSH_MIN_SPEED = 0.006
PUSH_DONE_DISTANCE = 0.01
"""The push ends when the cube is this close (m, along the push direction) to its target."""
STALL_STEPS = 8
STALL_DISTANCE = 0.002
"""The push also ends once the cube has moved less than STALL_DISTANCE (m) in STALL_STEPS steps."""
MISS_OVERSHOOT = 0.05
"""A ``miss`` push ends once the TCP is this far (m) past the cube along the push direction."""
REACHED_XY = 0.01
REACHED_Z = 0.006
MAX_ATTEMPT_FACTOR = 20

Vector = npt.NDArray[np.float64]


@dataclass(frozen=True)
class PusherParams:
    """Seeded parameters of one scripted episode (stored in the trajectory metadata)."""

    mode: str
    approach_height: float
    push_height: float
    standoff: float
    transit_speed: float
    push_speed: float
    action_noise: float
    target_offset_along: float
    target_offset_across: float
    push_angle_deg: float
    push_length: float
    lateral_miss: float
    truncate_fraction: float
    retreat_distance: float
    hold_steps: int

    @staticmethod
    def sample(mode: str, rng: np.random.Generator) -> PusherParams:
        """Draw the parameters of a ``mode`` episode (``success`` or one of FAILURE_MODES)."""
        angle = 0.0
        if mode == "misdirected":
            angle = float(rng.choice([-1.0, 1.0]) * rng.uniform(70.0, 120.0))
        return PusherParams(
            mode=mode,
            approach_height=float(rng.uniform(0.06, 0.10)),
            push_height=float(rng.uniform(0.012, 0.020)),
            standoff=float(rng.uniform(0.045, 0.060)),
            transit_speed=float(rng.uniform(0.025, 0.035)),
            push_speed=float(rng.uniform(0.010, 0.018)),
            action_noise=float(rng.uniform(0.02, 0.08)),
            target_offset_along=float(rng.uniform(-0.03, 0.03)),
            target_offset_across=float(rng.uniform(-0.03, 0.03)),
            push_angle_deg=angle,
            push_length=float(rng.uniform(0.0, 0.06)) if mode == "short" else 0.0,
            lateral_miss=float(rng.choice([-1.0, 1.0]) * rng.uniform(0.06, 0.09))
            if mode == "miss"
            else 0.0,
            truncate_fraction=float(rng.uniform(0.15, 0.35)) if mode == "truncated" else 1.0,
            retreat_distance=float(rng.uniform(0.04, 0.07)),
            hold_steps=int(rng.integers(5, 16)),
        )


def _unit(vector: Vector) -> Vector:
    norm = float(np.linalg.norm(vector))
    if norm < 1e-9:
        raise ValueError(f"cannot normalise a zero vector {vector}")
    return vector / norm


def _rotate(vector: Vector, degrees: float) -> Vector:
    angle = math.radians(degrees)
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * vector[0] - s * vector[1], s * vector[0] + c * vector[1]])


class ScriptedPusher:
    """Closed-loop phase machine producing ``pd_ee_delta_pos`` actions from the true state."""

    def __init__(
        self,
        params: PusherParams,
        cube_xy: Vector,
        goal_xy: Vector,
        rng: np.random.Generator,
    ) -> None:
        self.params = params
        self.rng = rng
        goal_direction = _unit(goal_xy - cube_xy)
        across = np.array([-goal_direction[1], goal_direction[0]])
        if params.mode == "misdirected":
            direction = _rotate(goal_direction, params.push_angle_deg)
            self.target_xy = cube_xy + direction * float(np.linalg.norm(goal_xy - cube_xy))
        elif params.mode == "short":
            self.target_xy = cube_xy + goal_direction * params.push_length
        else:
            self.target_xy = (
                goal_xy
                + goal_direction * params.target_offset_along
                + across * params.target_offset_across
            )
        # A "short" target may sit on the cube itself; it is still pushed toward the goal.
        self.push_direction = (
            goal_direction if params.mode == "short" else _unit(self.target_xy - cube_xy)
        )
        self.start_distance = float(np.linalg.norm(self.target_xy - cube_xy))
        self.phase = "approach"
        self.hold_left = params.hold_steps
        self.retreat_xy: Vector | None = None
        self.push_history: list[float] = []

    def _aim(self, cube_xy: Vector) -> Vector:
        """Unit direction the cube should move in now (re-aimed at the target every step)."""
        to_target = self.target_xy - cube_xy
        if float(np.linalg.norm(to_target)) < 1e-3:
            return self.push_direction
        return _unit(to_target)

    def _behind(self, cube_xy: Vector, direction: Vector) -> Vector:
        across = np.array([-direction[1], direction[0]])
        return cube_xy - direction * self.params.standoff + across * self.params.lateral_miss

    def _move(self, tcp: Vector, target: Vector, speed: float) -> Vector:
        delta = target - tcp
        distance = float(np.linalg.norm(delta))
        step = delta if distance <= speed else delta * (speed / distance)
        noisy = step / METRES_PER_ACTION + self.rng.normal(0.0, self.params.action_noise, 3)
        return np.clip(noisy, -1.0, 1.0)

    def act(self, tcp: Vector, cube_xy: Vector) -> npt.NDArray[np.float32] | None:
        """Action for the current state, or None when the episode ends here."""
        p = self.params
        arm = np.zeros(3)
        if self.phase == "approach":
            behind = self._behind(cube_xy, self._aim(cube_xy))
            target = np.array([behind[0], behind[1], p.approach_height])
            if float(np.linalg.norm(tcp[:2] - behind)) < REACHED_XY:
                self.phase = "descend"
            arm = self._move(tcp, target, p.transit_speed)
        if self.phase == "descend":
            behind = self._behind(cube_xy, self._aim(cube_xy))
            target = np.array([behind[0], behind[1], p.push_height])
            if abs(float(tcp[2]) - p.push_height) < REACHED_Z:
                self.phase = "push"
            arm = self._move(tcp, target, p.transit_speed)
        if self.phase == "push":
            remaining = float(np.dot(self.target_xy - cube_xy, self.push_direction))
            travelled = self.start_distance - remaining
            self.push_history.append(travelled)
            stalled = (
                p.mode != "miss"
                and len(self.push_history) > STALL_STEPS
                and self.push_history[-1] - self.push_history[-1 - STALL_STEPS] < STALL_DISTANCE
            )
            if (
                remaining <= PUSH_DONE_DISTANCE
                or stalled
                or (
                    p.mode == "miss"
                    and float(np.dot(tcp[:2] - cube_xy, self.push_direction)) > MISS_OVERSHOOT
                )
            ):
                self.phase = "retreat"
            elif p.mode == "truncated" and travelled >= p.truncate_fraction * self.start_distance:
                return None
            elif p.mode == "miss":
                across = np.array([-self.push_direction[1], self.push_direction[0]])
                beside = (
                    cube_xy + self.push_direction * 2 * MISS_OVERSHOOT + across * p.lateral_miss
                )
                arm = self._move(tcp, np.array([*beside, p.push_height]), p.push_speed)
            else:
                # Aiming the TCP at the cube centre keeps the fingers pressed on its back face.
                speed = min(p.push_speed, max(PUSH_BRAKE_GAIN * remaining, PUSH_MIN_SPEED))
                arm = self._move(tcp, np.array([*cube_xy, p.push_height]), speed)
        if self.phase == "retreat":
            if self.retreat_xy is None:
                self.retreat_xy = tcp[:2] - self.push_direction * p.retreat_distance
            target = np.array([self.retreat_xy[0], self.retreat_xy[1], p.approach_height])
            if float(np.linalg.norm(tcp - target)) < REACHED_XY:
                self.phase = "hold"
            else:
                arm = self._move(tcp, target, p.transit_speed)
        if self.phase == "hold":
            if self.hold_left == 0:
                return None
            arm = np.zeros(3)
            self.hold_left -= 1
        return np.array([*arm, GRIPPER_CLOSED], dtype=np.float32)


def _to_numpy(value: Any) -> Vector:
    """First (only) environment's entry of a batched torch tensor, as float64 numpy."""
    return np.asarray(value.detach().cpu().numpy()[0], dtype=np.float64)


class Recorder:
    """Per-step standard manipulation signals read from the simulator state.

    The signals are :func:`video2stl.maniskill.signals.pushcube_signals`, the same function the
    STL reward reads during training.
    """

    def __init__(self) -> None:
        self.rows: dict[str, list[Vector]] = {name: [] for name in STANDARD_NAMES}

    def record(self, env: Any, info: dict[str, Any]) -> None:
        for name, value in pushcube_signals(env, info).items():
            self.rows[name].append(value[0])

    def signals(self) -> dict[str, Vector]:
        return {name: np.stack(rows) for name, rows in self.rows.items()}


def run_episode(
    env: Any, mode: str, env_seed: int, controller_seed: int, max_steps: int
) -> tuple[Trajectory, bool]:
    """One episode; returns the trajectory and whether ManiSkill reported success at the end."""
    rng = np.random.default_rng(controller_seed)
    params = PusherParams.sample(mode, rng)
    env.reset(seed=env_seed)
    base = env.unwrapped
    cube_xy = _to_numpy(base.obj.pose.p)[:2]
    goal_xy = _to_numpy(base.goal_region.pose.p)[:2]
    pusher = ScriptedPusher(params, cube_xy, goal_xy, rng)
    recorder = Recorder()
    evaluated = base.evaluate()
    success = bool(evaluated["success"][0])
    recorder.record(base, evaluated)
    ever_success = success
    steps = 0
    ended_by = "max_steps"
    while steps < max_steps:
        action = pusher.act(_to_numpy(base.agent.tcp.pose.p), _to_numpy(base.obj.pose.p)[:2])
        if action is None:
            ended_by = "controller"
            break
        _, _, _, _, info = env.step(action)
        steps += 1
        success = bool(info["success"][0])
        ever_success = ever_success or success
        recorder.record(base, info)
    signals = recorder.signals()
    final_goal_distance = float(np.linalg.norm(signals["object_pos"][-1, :2] - goal_xy))
    meta = {
        "mode": mode,
        "env_seed": env_seed,
        "controller_seed": controller_seed,
        "steps": steps,
        "final_phase": pusher.phase,
        "ended_by": ended_by,
        "success_at_end": success,
        "success_ever": ever_success,
        "final_goal_distance": final_goal_distance,
        "controller": asdict(params),
    }
    trajectory = Trajectory(
        signals=signals, success=success, dt=float(base.control_timestep), meta=meta
    )
    return trajectory, success


def _versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for package in ("mani-skill", "sapien", "torch", "gymnasium", "numpy", "h5py"):
        versions[package] = metadata.version(package)
    return versions


def _parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes-success", type=int, required=True)
    parser.add_argument("--episodes-failed", type=int, required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-steps", type=int, default=100, help="control steps per episode")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    for name in ("episodes_success", "episodes_failed", "seed"):
        if getattr(args, name) < 0:
            parser.error(f"--{name.replace('_', '-')} must be >= 0")
    if args.episodes_success + args.episodes_failed == 0:
        parser.error("ask for at least one episode")
    if args.max_steps < 1:
        parser.error("--max-steps must be >= 1")
    return args


def generate(args: argparse.Namespace, command: str) -> TrajectorySet:
    """Run the simulator until the requested numbers of successful and failed episodes exist."""
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401  (registers the ManiSkill tasks with gymnasium)

    env = gym.make(ENV_ID, max_episode_steps=args.max_steps, **ENV_KWARGS)
    base: Any = env.unwrapped
    seeds = np.random.default_rng(args.seed)
    plan = ["success"] * args.episodes_success + [
        FAILURE_MODES[i % len(FAILURE_MODES)] for i in range(args.episodes_failed)
    ]
    trajectories: list[Trajectory] = []
    attempts: list[dict[str, Any]] = []
    started = time.monotonic()
    total_steps = 0
    for episode, mode in enumerate(plan):
        want_success = mode == "success"
        for attempt in range(MAX_ATTEMPT_FACTOR):
            env_seed, controller_seed = (int(s) for s in seeds.integers(0, 2**31 - 1, size=2))
            trajectory, success = run_episode(env, mode, env_seed, controller_seed, args.max_steps)
            total_steps += trajectory.length - 1
            kept = success == want_success
            attempts.append(
                {
                    "episode": episode,
                    "attempt": attempt,
                    "mode": mode,
                    "env_seed": env_seed,
                    "controller_seed": controller_seed,
                    "success": success,
                    "kept": kept,
                }
            )
            if kept:
                trajectories.append(
                    Trajectory(
                        signals=trajectory.signals,
                        success=trajectory.success,
                        dt=trajectory.dt,
                        meta={**trajectory.meta, "episode": episode, "attempt": attempt},
                    )
                )
                print(
                    f"episode {episode + 1}/{len(plan)} mode={mode} success={success} "
                    f"steps={trajectory.length - 1} attempt={attempt}",
                    file=sys.stderr,
                )
                break
        else:
            raise RuntimeError(
                f"episode {episode} (mode {mode}) did not reach success={want_success} in "
                f"{MAX_ATTEMPT_FACTOR} attempts"
            )
    elapsed = time.monotonic() - started
    env.close()
    meta = {
        "task": ENV_ID,
        "robot": "panda",
        "generator": "scripts/generate_pushcube_dataset.py",
        "command": command,
        "seed": args.seed,
        "max_steps": args.max_steps,
        "episodes_success": args.episodes_success,
        "episodes_failed": args.episodes_failed,
        "success_definition": 'ManiSkill info["success"] at the final step (success-at-end)',
        "env_kwargs": ENV_KWARGS,
        "control_freq_hz": int(base.control_freq),
        "sim_freq_hz": int(base.sim_freq),
        "goal_radius": float(base.goal_radius),
        "cube_half_size": float(base.cube_half_size),
        "attempts": attempts,
        "simulated_steps": total_steps,
        "generation_seconds": round(elapsed, 3),
        "versions": _versions(),
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
    return TrajectorySet(trajectories=trajectories, meta=meta)


def main(argv: Sequence[str] | None = None) -> int:
    raw = list(sys.argv[1:] if argv is None else argv)
    args = _parse_args(raw)
    command = shlex.join(["python", "scripts/generate_pushcube_dataset.py", *raw])
    dataset = generate(args, command)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    dataset.save(args.out)
    print(
        f"wrote {len(dataset)} trajectories ({len(dataset.successful())} successful, "
        f"{len(dataset.failed())} failed) to {args.out}",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
