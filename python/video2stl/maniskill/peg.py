"""The LiftPegUpright-v1 peg's tipping angle, from its geometry (paper Sec. 5.2).

The peg is a box with half sizes ``(L, w, w)`` (ManiSkill's ``build_twocolor_peg``: long axis
body x, ``L = peg_half_length = 0.12 m``, ``w = peg_half_width = 0.025 m``). Standing on its
square end, its centre of mass is ``L`` above the table and ``w`` from each bottom edge, so it
falls over once its axis tilts past ``atan(w / L)`` — the angle at which the centre of mass
passes over the edge it pivots on (quasi-static, no friction needed): 11.77 deg, the paper's
11.8 deg. A grounded ``Upright`` tolerance above it admits tilts from which the released peg
tips over.
"""

from __future__ import annotations

import math
import sys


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


if __name__ == "__main__":
    print(f"{math.degrees(peg_tipping_angle()):.4f}")
    sys.exit(0)
