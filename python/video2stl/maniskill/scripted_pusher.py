"""A closed-loop scripted pusher for PushCube-v1 (numpy only, ``pd_ee_delta_pos`` control).

Expert trajectories ``D+`` for the PushCube bank (paper Sec. 4.3; Appendix "Example Grounding -
PushCube"). Every step the controller reads the true TCP, cube and goal positions and moves the
closed gripper through four phases: ``approach`` (to a point behind the cube on the cube→goal
line, at a safe height), ``descend`` (to pushing height), ``push`` (toward the cube centre, so the
fingers stay on its back face, re-aimed at the goal every step, braking near the stop point),
``retreat`` (back and up) and ``hold`` (still, so the cube is seen at rest). Seeded failure
modes: ``misdirected`` (the push line rotated 60–120° from the goal direction), ``short`` (the
push stops after 15–45 % of the way) and ``miss`` (the push passes 6–9 cm beside the cube).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Vector = npt.NDArray[np.float64]

ACTION_METRES = 0.04
"""End-effector travel (m) in one control step of a unit ``pd_ee_delta_pos`` arm action: the
Panda controller sets the target 0.1 m ahead, its PD tracking covers about 40 % of that per
20 Hz step (measured on PushCube-v1, as ``scripts/generate_pushcube_dataset.py`` records)."""
GRIPPER_CLOSED = -1.0
REACHED_XY = 0.012
REACHED_Z = 0.006
BRAKE_GAIN = 0.3
"""Push speed (m/step) per metre still to go along the push line."""
MIN_PUSH_SPEED = 0.01
STALL_STEPS = 6
STALL_DISTANCE = 0.002
"""The push also ends once the cube has moved less than STALL_DISTANCE (m) in STALL_STEPS steps
(it slid ahead of the fingers and stopped)."""
FAILURE_MODES = ("misdirected", "short", "miss")


@dataclass(frozen=True)
class PusherParams:
    """Seeded parameters of one scripted push (stored in the trajectory metadata)."""

    mode: str
    approach_height: float
    push_height: float
    standoff: float
    transit_speed: float
    push_speed: float
    stop_short_of_goal: float
    angle_deg: float
    push_fraction: float
    lateral_miss: float
    hold_steps: int

    @staticmethod
    def sample(mode: str, rng: np.random.Generator) -> PusherParams:
        """Draw the parameters of a ``mode`` episode (``success`` or one of FAILURE_MODES)."""
        if mode != "success" and mode not in FAILURE_MODES:
            raise ValueError(f"unknown pusher mode {mode!r}; known: success, {FAILURE_MODES}")
        return PusherParams(
            mode=mode,
            approach_height=float(rng.uniform(0.05, 0.08)),
            push_height=float(rng.uniform(0.012, 0.02)),
            standoff=float(rng.uniform(0.045, 0.06)),
            transit_speed=float(rng.uniform(0.03, 0.04)),
            push_speed=float(rng.uniform(0.012, 0.02)),
            stop_short_of_goal=float(rng.uniform(0.0, 0.04)),
            angle_deg=float(rng.choice([-1.0, 1.0]) * rng.uniform(60.0, 120.0))
            if mode == "misdirected" else 0.0,
            push_fraction=float(rng.uniform(0.15, 0.45)) if mode == "short" else 1.0,
            lateral_miss=float(rng.choice([-1.0, 1.0]) * rng.uniform(0.06, 0.09))
            if mode == "miss" else 0.0,
            hold_steps=int(rng.integers(3, 9)),
        )


def _unit(vector: Vector) -> Vector:
    norm = float(np.linalg.norm(vector))
    if norm < 1e-9:
        raise ValueError(f"cannot normalise a zero vector {vector}")
    return vector / norm


def _rotated(vector: Vector, degrees: float) -> Vector:
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    return np.array([c * vector[0] - s * vector[1], s * vector[0] + c * vector[1]])


class ScriptedPusher:
    """Phase machine mapping (TCP, cube, goal) positions to ``pd_ee_delta_pos`` actions."""

    def __init__(self, params: PusherParams, cube_xy: Vector, goal_xy: Vector) -> None:
        self.params = params
        line = _rotated(_unit(goal_xy - cube_xy), params.angle_deg)
        full = float(np.linalg.norm(goal_xy - cube_xy)) - params.stop_short_of_goal
        self.stop_xy = cube_xy + line * full * params.push_fraction
        self.line = line
        self.phase = "approach"
        self.hold_left = params.hold_steps
        self.retreat_target: Vector | None = None
        self.pushed: list[Vector] = []

    def _direction(self, cube_xy: Vector) -> Vector:
        to_stop = self.stop_xy - cube_xy
        return self.line if float(np.linalg.norm(to_stop)) < 0.01 else _unit(to_stop)

    def _behind(self, cube_xy: Vector) -> Vector:
        direction = self._direction(cube_xy)
        across: Vector = np.array([-direction[1], direction[0]], dtype=np.float64)
        return cube_xy - direction * self.params.standoff + across * self.params.lateral_miss

    @staticmethod
    def _toward(tcp: Vector, target: Vector, speed: float) -> Vector:
        delta = target - tcp
        distance = float(np.linalg.norm(delta))
        step = delta if distance <= speed else delta * (speed / distance)
        return np.clip(step / ACTION_METRES, -1.0, 1.0)

    def act(self, tcp: Vector, cube_xy: Vector) -> npt.NDArray[np.float32] | None:
        """The action for this state, or None once the episode is over."""
        p = self.params
        arm = np.zeros(3)
        if self.phase == "approach":
            behind = self._behind(cube_xy)
            if float(np.linalg.norm(tcp[:2] - behind)) < REACHED_XY:
                self.phase = "descend"
            else:
                arm = self._toward(tcp, np.array([*behind, p.approach_height]), p.transit_speed)
        if self.phase == "descend":
            behind = self._behind(cube_xy)
            if abs(float(tcp[2]) - p.push_height) < REACHED_Z:
                self.phase = "push"
            else:
                arm = self._toward(tcp, np.array([*behind, p.push_height]), p.transit_speed)
        if self.phase == "push":
            remaining = float(np.dot(self.stop_xy - cube_xy, self.line))
            passed = float(np.dot(tcp[:2] - cube_xy, self.line)) > 0.05
            self.pushed.append(cube_xy)
            stalled = p.mode != "miss" and len(self.pushed) > STALL_STEPS and float(
                np.linalg.norm(self.pushed[-1] - self.pushed[-1 - STALL_STEPS])) < STALL_DISTANCE
            if remaining <= 0.005 or stalled or (p.mode == "miss" and passed):
                self.phase = "retreat"
            else:
                across = np.array([-self.line[1], self.line[0]])
                aim = cube_xy + across * p.lateral_miss
                if p.mode == "miss":
                    aim = aim + self.line * 0.1
                speed = min(p.push_speed, max(BRAKE_GAIN * remaining, MIN_PUSH_SPEED))
                arm = self._toward(tcp, np.array([*aim, p.push_height]), speed)
        if self.phase == "retreat":
            if self.retreat_target is None:
                back = tcp[:2] - self.line * 0.05
                self.retreat_target = np.array([*back, p.approach_height])
            if float(np.linalg.norm(tcp - self.retreat_target)) < REACHED_XY:
                self.phase = "hold"
            else:
                arm = self._toward(tcp, self.retreat_target, p.transit_speed)
        if self.phase == "hold":
            if self.hold_left == 0:
                return None
            self.hold_left -= 1
        return np.array([*arm, GRIPPER_CLOSED], dtype=np.float32)
