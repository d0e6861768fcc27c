"""The LiftPegUpright-v1 peg's tipping angle, from its geometry (paper Sec. 5.2).

The peg is a box with half sizes ``(L, w, w)`` (ManiSkill's ``build_twocolor_peg``: long axis
body x, ``L = peg_half_length = 0.12 m``, ``w = peg_half_width = 0.025 m``). Standing on its
square end, its centre of mass is ``L`` above the table and ``w`` from each bottom edge, so it
falls over once its axis tilts past ``atan(w / L)`` — the angle at which the centre of mass
passes over the edge it pivots on (quasi-static, no friction needed): 11.77 deg, the paper's
11.8 deg. A grounded ``Upright`` tolerance above it admits tilts from which the released peg
tips over.

ManiSkill's own success test for the task (``LiftPegUprightEnv.evaluate``) reads only the z angle
of the peg's XYZ Euler decomposition (within 0.08 rad of 90 deg) and its height (within 5 mm of
``L``); it does not bound the tilt, so a peg held in the gripper 30 deg off vertical at that
height passes it. :func:`audit_upright` counts, beside ManiSkill's success-once and
success-at-end, the same episodes with the tilt bounded as well (by default at the tipping
angle): success that a released peg would keep.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from video2stl.datasets import Trajectory
from video2stl.grounding.manipulation import axis_tilt


def tipping_angle(half_length: float, half_width: float) -> float:
    """Tilt (rad) past which a box of half length ``half_length`` standing on its
    ``2 half_width`` square end tips over: ``atan(half_width / half_length)``."""
    if not (half_length > 0.0 and half_width > 0.0):
        raise ValueError(f"peg half sizes must be > 0, got {half_length}, {half_width}")
    return math.atan2(half_width, half_length)


def peg_tipping_angle() -> float:
    """The tipping angle (rad) of the peg of mani-skill's ``LiftPegUprightEnv``."""
    from mani_skill.envs.tasks.tabletop.lift_peg_upright import LiftPegUprightEnv

    return tipping_angle(float(LiftPegUprightEnv.peg_half_length),
                         float(LiftPegUprightEnv.peg_half_width))


def peg_tilt(object_quat: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Angle (rad) between the peg's long axis (body x) and the vertical, either end up, from
    unit quaternions ``[..., 4]`` (wxyz, the ``object_quat`` signal)."""
    quat = np.asarray(object_quat, dtype=np.float64)
    if quat.ndim < 1 or quat.shape[-1] != 4:
        raise ValueError(f"object_quat must have shape [..., 4] (wxyz), got {quat.shape}")
    return axis_tilt(quat, "x", either_end=True)


@dataclass(frozen=True)
class UprightAudit:
    """ManiSkill's success against success with the tilt bounded, over ``episodes`` episodes.

    ``*_once`` / ``*_at_end``: episodes whose success holds at some post-action state / at the
    last one. ``success_steps``: post-action states where ManiSkill's success holds, of which
    ``tilted_steps`` have a tilt above ``max_tilt`` (rad); ``tilt_median`` and ``tilt_max`` (rad)
    are over the success steps (NaN when there are none)."""

    episodes: int
    max_tilt: float
    maniskill_once: int
    maniskill_at_end: int
    upright_once: int
    upright_at_end: int
    success_steps: int
    tilted_steps: int
    tilt_median: float
    tilt_max: float


def audit_upright(trajectories: Sequence[Trajectory], max_tilt: float | None = None) -> UprightAudit:
    """Count ManiSkill's success and success with ``peg_tilt <= max_tilt`` (default: the
    tipping angle of mani-skill's peg) on recorded episodes. Row 0 of every trajectory is the
    reset state and is not counted; rows 1.. are the post-action states, as the evaluation reads
    them (``scripts/maniskill_policy_rollouts.py`` records them so)."""
    bound = peg_tipping_angle() if max_tilt is None else float(max_tilt)
    if not (math.isfinite(bound) and 0.0 <= bound <= math.pi / 2):
        raise ValueError(f"max_tilt must be in [0, pi/2] rad, got {bound}")
    if not trajectories:
        raise ValueError("no trajectories to audit")
    once = at_end = upright_once = upright_at_end = 0
    tilts: list[npt.NDArray[np.float64]] = []
    for index, trajectory in enumerate(trajectories):
        for name in ("task_success", "object_quat"):
            if name not in trajectory.signals:
                raise ValueError(f"trajectory {index} has no {name!r} signal")
        if trajectory.length < 2:
            raise ValueError(f"trajectory {index} has {trajectory.length} rows: it needs the reset "
                             f"state and at least one post-action state")
        success = np.asarray(trajectory.signals["task_success"], dtype=np.float64)[1:] > 0.5
        tilt = peg_tilt(trajectory.signals["object_quat"])[1:]
        upright = success & (tilt <= bound)
        once += bool(success.any())
        at_end += bool(success[-1])
        upright_once += bool(upright.any())
        upright_at_end += bool(upright[-1])
        tilts.append(tilt[success])
    pooled = np.concatenate(tilts)
    return UprightAudit(
        episodes=len(trajectories), max_tilt=bound, maniskill_once=once,
        maniskill_at_end=at_end, upright_once=upright_once, upright_at_end=upright_at_end,
        success_steps=int(pooled.size), tilted_steps=int((pooled > bound).sum()),
        tilt_median=float(np.median(pooled)) if pooled.size else float("nan"),
        tilt_max=float(pooled.max()) if pooled.size else float("nan"))


if __name__ == "__main__":
    print(f"{math.degrees(peg_tipping_angle()):.4f}")
    sys.exit(0)
