"""Motion-planned expert controllers for StackCube-v1, PlaceSphere-v1 and LiftPegUpright-v1.

Expert trajectories ``D+`` ground and filter a bank (paper Sec. 4.3, Algorithm 1 line 3). These
controllers plan joint-space paths with mplib through the Panda planner shipped in the
mani-skill 3.0.1 wheel (``PandaArmMotionPlanningSolver``: screw motions, time-parameterised at
the env's control step under the Panda's own joint speed and acceleration limits, followed with
``pd_joint_pos`` actions), so an episode takes about as long as the real arm would: StackCube
and PlaceSphere succeed within ManiSkill's 50-step episode, LiftPegUpright in about 60 steps. The grasp and place poses are
computed here from the true simulator state; the sequences (reach, grasp, lift, carry, place,
release, retreat) are this project's own. Each controller also has seeded failure modes that
produce the failed trajectories the report ranks against the successful ones.

mplib 0.1.1 crashes under numpy 2, so this module runs in an environment with ``numpy<2`` (see
``docs/MANISKILL_EXPERTS.md``); everything else of the package works there unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from video2stl.grounding.manipulation import up_component

Vector = npt.NDArray[np.float64]

PANDA_JOINT_VEL_LIMITS = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
"""The Panda's joint speed limits (rad/s, joints 1-7; Franka's datasheet): the time
parameterisation runs at these, as fast as the robot itself can move."""
PANDA_JOINT_ACC_LIMITS = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
"""The Panda's joint acceleration limits (rad/s^2, joints 1-7; Franka's datasheet)."""
GRIPPER_STEPS = 3
"""Control steps spent closing or opening the gripper."""
REACH_HEIGHT = 0.02
"""Height (m) above the grasp pose from which the hand descends onto the object."""
CARRY_CLEARANCE = 0.015
"""Height (m) above its place pose at which the grasped object is lifted and carried."""
SETTLE_STEPS = 2
"""Steps the hand holds the pose above the object, the grasp and the place pose: the arm lags
the fast path, and fingers that descend or close while it still moves push the object away."""
RETREAT_HEIGHT = 0.03
"""Height (m) the opened hand moves up after the release."""


class PlanningFailed(RuntimeError):
    """mplib found no screw path to a required pose."""


@dataclass(frozen=True)
class PlannedParams:
    """Seeded parameters of one planned episode (stored in the trajectory metadata)."""

    mode: str
    place_offset_x: float
    place_offset_y: float
    release_height: float
    hold_steps: int
    tilt_fraction: float

    @staticmethod
    def sample(mode: str, rng: np.random.Generator) -> PlannedParams:
        """Draw the parameters of a ``mode`` episode (``success`` or a task's failure mode)."""
        offset = np.zeros(2)
        if mode == "misplaced":
            angle = rng.uniform(0.0, 2.0 * math.pi)
            offset = rng.uniform(0.045, 0.07) * np.array([math.cos(angle), math.sin(angle)])
        else:
            offset = rng.uniform(-0.002, 0.002, size=2)
        return PlannedParams(
            mode=mode,
            place_offset_x=float(offset[0]),
            place_offset_y=float(offset[1]),
            release_height=float(rng.uniform(0.003, 0.008)),
            hold_steps=int(rng.integers(3, 7)),
            tilt_fraction=float(rng.uniform(0.35, 0.6)) if mode == "partial_tilt" else 1.0,
        )


def _pose(p: Vector, q: Vector) -> Any:
    import sapien

    return sapien.Pose(p=np.asarray(p, dtype=np.float64), q=np.asarray(q, dtype=np.float64))


def _first(value: Any) -> Vector:
    """First (only) environment's entry of a batched torch tensor, as float64 numpy."""
    return np.asarray(value.detach().cpu().numpy()[0], dtype=np.float64)


def _yaw(quaternion: Vector) -> float:
    w, x, y, z = quaternion
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def top_down_grasp(agent: Any, center: Vector, closing_yaw: float) -> Any:
    """TCP pose approaching straight down (-z) at ``center`` with fingers closing along yaw."""
    approaching = np.array([0.0, 0.0, -1.0])
    closing = np.array([math.cos(closing_yaw), math.sin(closing_yaw), 0.0])
    return agent.build_grasp_pose(approaching, closing, center)


def box_closing_yaw(box_quat: Vector, tcp_closing: Vector) -> float:
    """Yaw of the box face normal (one of four) closest to the TCP's current closing axis."""
    base = _yaw(box_quat)
    reference = math.atan2(tcp_closing[1], tcp_closing[0])
    candidates = [base + k * math.pi / 2 for k in range(4)]
    return min(candidates, key=lambda a: abs(math.remainder(a - reference, 2 * math.pi)))


class _Planner:
    """The mani-skill Panda planner with this module's limits; raises when a path is missing."""

    def __init__(self, env: Any) -> None:
        from mani_skill.examples.motionplanning.panda.motionplanner import (
            PandaArmMotionPlanningSolver,
        )

        self.solver = PandaArmMotionPlanningSolver(
            env, debug=False, vis=False, base_pose=env.unwrapped.agent.robot.pose,
            visualize_target_grasp_pose=False, print_env_info=False,
            joint_vel_limits=np.asarray(PANDA_JOINT_VEL_LIMITS),
            joint_acc_limits=np.asarray(PANDA_JOINT_ACC_LIMITS),
        )
        self.rrt_moves: list[str] = []

    def move(self, pose: Any, what: str, settle: int = 0) -> None:
        """Screw motion to ``pose``; a joint-space RRT-Connect path where no screw path exists
        (e.g. turning the peg through 90 deg passes a wrist singularity). ``settle`` extra steps
        repeat the last target, so the arm catches up with the path before the next phase."""
        try:
            if not isinstance(self.solver.move_to_pose_with_screw(pose, refine_steps=settle),
                              int):
                return
            self.rrt_moves.append(what)
            if not isinstance(self.solver.move_to_pose_with_RRTConnect(pose,
                                                                       refine_steps=settle),
                              int):
                return
        except RuntimeError as exc:  # mplib's time parameterisation of a degenerate path
            raise PlanningFailed(f"no path to the {what} pose: {exc}") from exc
        raise PlanningFailed(f"no path to the {what} pose")

    def close(self) -> None:
        self.solver.close_gripper(t=GRIPPER_STEPS)

    def open(self) -> None:
        self.solver.open_gripper(t=GRIPPER_STEPS)

    def hold(self, steps: int) -> None:
        """Keep the arm at its current joints with the gripper as it is for ``steps`` steps."""
        state = self.solver.gripper_state
        if state == self.solver.OPEN:
            self.solver.open_gripper(t=steps)
        else:
            self.solver.close_gripper(t=steps, gripper_state=state)


def _tcp_closing(agent: Any) -> Vector:
    matrix = agent.tcp.pose.to_transformation_matrix()[0].cpu().numpy()
    return np.asarray(matrix[:3, 1], dtype=np.float64)


def _pick_and_place(env: Any, params: PlannedParams, obj: Any, closing_yaw: float,
                    place_center: Vector) -> str:
    """Grasp ``obj`` from above, lift, carry so its centre reaches ``place_center``, release.

    Failure modes: ``truncated`` stops after the lift, ``no_release`` never opens, ``misplaced``
    carries it to ``place_center`` shifted by the sampled offset. Returns the last phase.
    """
    base = env.unwrapped
    planner = _Planner(env)
    start = _first(obj.pose.p)
    grasp = top_down_grasp(base.agent, start, closing_yaw)
    planner.move(_pose(grasp.p + np.array([0.0, 0.0, REACH_HEIGHT]), grasp.q), "reach",
                 settle=SETTLE_STEPS)
    planner.move(grasp, "grasp", settle=SETTLE_STEPS)
    planner.close()
    target = place_center + np.array([params.place_offset_x, params.place_offset_y,
                                      params.release_height])
    grip_offset = np.asarray(grasp.p) - start
    # Lift straight up to the carry height (the place pose plus a clearance), so the carry
    # is a level move that passes over cube B or the bin wall.
    carry_z = max(target[2] + CARRY_CLEARANCE, start[2] + CARRY_CLEARANCE)
    lift = np.array([start[0], start[1], carry_z]) + grip_offset
    planner.move(_pose(lift, grasp.q), "lift")
    if params.mode == "truncated":
        planner.hold(params.hold_steps)
        return "lift"
    above = np.array([target[0], target[1], carry_z]) + grip_offset
    planner.move(_pose(above, grasp.q), "carry")
    planner.move(_pose(target + grip_offset, grasp.q), "place", settle=SETTLE_STEPS)
    if params.mode == "no_release":
        planner.hold(params.hold_steps)
        return "place"
    planner.open()
    planner.move(_pose(target + grip_offset + np.array([0.0, 0.0, RETREAT_HEIGHT]), grasp.q),
                 "retreat")
    planner.hold(params.hold_steps)
    return "retreat"


def stack_cube(env: Any, params: PlannedParams) -> str:
    """StackCube-v1: put cube A on cube B (success: on top, static, released)."""
    base = env.unwrapped
    closing_yaw = box_closing_yaw(_first(base.cubeA.pose.q), _tcp_closing(base.agent))
    size = float(np.asarray(base.cube_half_size.cpu()).ravel()[-1])
    place = _first(base.cubeB.pose.p) + np.array([0.0, 0.0, 2.0 * size])
    return _pick_and_place(env, params, base.cubeA, closing_yaw, place)


def place_sphere(env: Any, params: PlannedParams) -> str:
    """PlaceSphere-v1: put the sphere in the bin (success: centred on the bin floor, static,
    released)."""
    base = env.unwrapped
    tcp_closing = _tcp_closing(base.agent)
    closing_yaw = math.atan2(tcp_closing[1], tcp_closing[0])
    floor = float(base.block_half_size[0])
    place = _first(base.bin.pose.p) + np.array([0.0, 0.0, floor + float(base.radius)])
    return _pick_and_place(env, params, base.obj, closing_yaw, place)


PEG_GRIP_FROM_CENTRE = 0.08
"""Grasp point (m) along the lying peg's long axis from its centre, toward its +x end."""
PEG_PIVOT_GRIP = -0.6
"""Gripper command of the pivot grasp: the fingers hold the peg's width with a moderate force,
so the peg turns about the fingers' closing axis under gravity instead of staying level."""
PEG_HAND_TILT = 1.0
"""Rotation (rad) of the hand about its closing axis after the lift, toward the hanging peg."""
PEG_SWING_STEPS = 2
"""Steps held after the tilt while the peg, already within ~3 deg of vertical, damps its swing."""


def lift_peg_upright(env: Any, params: PlannedParams) -> str:
    """LiftPegUpright-v1: pivot grasp near one end of the lying peg, lift it high enough for the
    peg to swing down about the fingers and hang vertically, stand it on its end, release.

    Failure modes: ``truncated`` stops after the lift, ``partial_tilt`` grips firmly (no
    pivot) and tilts the hand by only a fraction of the full tilt, so the peg is stood down
    far from vertical and falls over;
    ``no_release`` stands it down but never opens and stays above the table.
    """
    from transforms3d.quaternions import axangle2quat

    base = env.unwrapped
    planner = _Planner(env)
    peg = _first(base.peg.pose.p)
    half_length = float(base.peg_half_length)
    grip = peg + np.array([PEG_GRIP_FROM_CENTRE, 0.0, 0.0])
    # Fingers close across the peg: along world y, since the peg lies along world x.
    grasp = top_down_grasp(base.agent, grip, math.pi / 2 if _tcp_closing(base.agent)[1] > 0
                           else -math.pi / 2)
    planner.move(_pose(grasp.p + np.array([0.0, 0.0, REACH_HEIGHT]), grasp.q), "reach",
                 settle=SETTLE_STEPS)
    planner.move(grasp, "grasp", settle=SETTLE_STEPS)
    firm = params.mode == "partial_tilt"
    planner.solver.close_gripper(t=GRIPPER_STEPS, gripper_state=-1.0 if firm else PEG_PIVOT_GRIP)
    hang = half_length + PEG_GRIP_FROM_CENTRE
    high = np.array([grip[0], grip[1], hang + 0.06])
    planner.move(_pose(high, grasp.q), "lift")
    # Tilt the hand about its closing axis toward the hanging peg: the pivot does the rest.
    # (Lifting and tilting in one motion leaves the peg held ~25 deg off vertical.)
    tilted = grasp * _pose(np.zeros(3), axangle2quat([0.0, 1.0, 0.0],
                                                       PEG_HAND_TILT * params.tilt_fraction))
    planner.move(_pose(high, tilted.q), "tilt")
    planner.hold(PEG_SWING_STEPS)
    if params.mode == "truncated":
        planner.hold(params.hold_steps)
        return "lift"
    # Lower the hand until the peg's lowest point is release_height above the table.
    peg_z = float(_first(base.peg.pose.p)[2])
    theta = math.acos(float(np.clip(up_component(_first(base.peg.pose.q), "x"), -1.0, 1.0)))
    theta = min(theta, math.pi - theta)
    lowest = peg_z - half_length * math.cos(theta) - float(base.peg_half_width) * math.sin(theta)
    tcp = _first(base.agent.tcp.pose.p)
    down = tcp - np.array([0.0, 0.0, lowest - params.release_height])
    if params.mode == "no_release":
        planner.move(_pose(down + np.array([0.0, 0.0, 0.03]), tilted.q), "stand")
        planner.hold(params.hold_steps)
        return "stand"
    planner.move(_pose(down, tilted.q), "stand")
    planner.open()
    planner.move(_pose(down + np.array([0.0, 0.0, RETREAT_HEIGHT]), tilted.q), "retreat")
    planner.hold(params.hold_steps)
    return "retreat"


Controller = Callable[[Any, PlannedParams], str]

PLANNED: Mapping[str, tuple[Controller, tuple[str, ...]]] = {
    "StackCube-v1": (stack_cube, ("misplaced", "truncated", "no_release")),
    "PlaceSphere-v1": (place_sphere, ("misplaced", "truncated", "no_release")),
    "LiftPegUpright-v1": (lift_peg_upright, ("partial_tilt", "truncated", "no_release")),
}
"""Planned controller and its failure modes, per task."""
