"""Synthetic trajectory sets with known ground truth, shared by the grounding, filtering, reward
and demo tests, and tests that the generators produce what they claim.

``pushcube_like``: a cube pushed along +x onto a goal. The effector approaches for
``approach`` steps (object at rest), pushes with per-step advances drawn from
``U(ADVANCE_LOW, ADVANCE_HIGH)`` at a contact distance drawn from ``U(CONTACT_LOW,
CONTACT_HIGH)``, then the cube rests. Failed episodes push along +y instead.
``trot_like``: four feet alternating diagonal pairs, stance clearance ``U(0, STANCE_HIGH)``,
swing clearance ``U(SWING_LOW, SWING_HIGH)``.
"""

from __future__ import annotations

import numpy as np

from video2stl.datasets import Trajectory, TrajectorySet

ADVANCE_LOW, ADVANCE_HIGH = 0.008, 0.012
CONTACT_LOW, CONTACT_HIGH = 0.02, 0.04
HEIGHT_NOISE = 1e-3
REST_MOTION = 1e-4
GOAL_RADIUS = 0.025
LENGTH = 70
STANCE_HIGH, SWING_LOW, SWING_HIGH = 0.002, 0.03, 0.08
PERIOD = 20


def _pushcube_episode(rng: np.random.Generator, success: bool) -> Trajectory:
    start = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), 0.02])
    distance = rng.uniform(0.18, 0.24)
    goal = start + np.array([distance, 0.0, 0.0])
    direction = np.array([1.0, 0.0, 0.0]) if success else np.array([0.0, 1.0, 0.0])
    approach = int(rng.integers(12, 19))
    obj = np.zeros((LENGTH, 3))
    eff = np.zeros((LENGTH, 3))
    position = start.copy()
    pushed = 0.0
    for t in range(LENGTH):
        if t >= approach and pushed + ADVANCE_HIGH < distance:
            step = rng.uniform(ADVANCE_LOW, ADVANCE_HIGH)
            position = position + step * direction
            pushed += step
            eff[t] = position - rng.uniform(CONTACT_LOW, CONTACT_HIGH) * direction
        elif t >= approach:
            position = position + rng.uniform(0.0, REST_MOTION) * direction
            eff[t] = position - 0.05 * direction + np.array([0.0, 0.0, 0.02])
        else:
            fraction = t / approach
            eff[t] = start + (1 - fraction) * np.array([-0.15, 0.0, 0.08]) - 0.03 * direction
        obj[t] = position
    obj[:, 2] = 0.02 + rng.uniform(0.0, HEIGHT_NOISE, LENGTH)
    ends_at_goal = np.linalg.norm(obj[-1, :2] - goal[:2]) <= GOAL_RADIUS
    return Trajectory(
        signals={
            "object_pos": obj,
            "effector_pos": eff,
            "goal_pos": np.tile(goal, (LENGTH, 1)),
            "object_quat": np.tile([1.0, 0.0, 0.0, 0.0], (LENGTH, 1)),
            "grasped": np.zeros(LENGTH),
            "support_z": np.full(LENGTH, 0.02),
        },
        success=bool(ends_at_goal),
        dt=0.05,
        meta={"approach": approach},
    )


def pushcube_like(successes: int = 30, failures: int = 6, seed: int = 0) -> TrajectorySet:
    rng = np.random.default_rng(seed)
    episodes = [_pushcube_episode(rng, True) for _ in range(successes)]
    episodes += [_pushcube_episode(rng, False) for _ in range(failures)]
    return TrajectorySet(trajectories=episodes, meta={"task": "synthetic-push", "seed": seed})


def _trot_episode(rng: np.random.Generator, length: int) -> Trajectory:
    phase = int(rng.integers(0, PERIOD))
    t = np.arange(length) + phase
    swing_first = (t % PERIOD) < PERIOD // 2
    pattern = np.stack([swing_first, ~swing_first, ~swing_first, swing_first], axis=1)
    stance = rng.uniform(0.0, STANCE_HIGH, (length, 4))
    swing = rng.uniform(SWING_LOW, SWING_HIGH, (length, 4))
    command = np.tile([0.8, 0.0, 0.0], (length, 1))
    return Trajectory(
        signals={
            "foot_height": np.where(pattern, swing, stance),
            "trunk_height": 0.28 + rng.normal(0.0, 0.005, length),
            "trunk_pitch": rng.normal(0.0, 0.03, length),
            "trunk_roll": rng.normal(0.0, 0.03, length),
            "joint_torque": rng.uniform(-12.0, 12.0, (length, 12)),
            "base_lin_vel": command + rng.normal(0.0, 0.05, (length, 3)),
            "base_ang_vel": rng.normal(0.0, 0.02, (length, 3)),
            "command": command,
        },
        success=True,
        dt=0.02,
        meta={"phase": phase},
    )


def trot_like(count: int = 10, length: int = 200, seed: int = 0) -> TrajectorySet:
    rng = np.random.default_rng(seed)
    return TrajectorySet(
        trajectories=[_trot_episode(rng, length) for _ in range(count)],
        meta={"task": "synthetic-trot", "seed": seed},
    )


def test_pushcube_like_successes_reach_the_goal_and_failures_do_not() -> None:
    data = pushcube_like(successes=8, failures=4, seed=3)
    assert [t.success for t in data.trajectories] == [True] * 8 + [False] * 4
    for trajectory in data.trajectories:
        motion = np.linalg.norm(np.diff(trajectory.signals["object_pos"][:, :2], axis=0), axis=1)
        approach = trajectory.meta["approach"]
        assert np.all(motion[: approach - 1] == 0.0)
        assert motion.max() <= ADVANCE_HIGH + 1e-12


def test_trot_like_alternates_diagonal_pairs() -> None:
    heights = trot_like(count=1, length=40, seed=1).trajectories[0].signals["foot_height"]
    airborne = heights > STANCE_HIGH
    assert np.array_equal(airborne[:, 0], airborne[:, 3])
    assert np.array_equal(airborne[:, 1], airborne[:, 2])
    assert np.all(airborne[:, 0] != airborne[:, 1])
