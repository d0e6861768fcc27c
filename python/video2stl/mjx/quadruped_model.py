"""Quadruped models for the MJX joystick env (paper Sec. 5.1, "Robot and Simulation Setup").

Two models share one naming scheme, so the env, the signals and the evaluation run unchanged on
either:

* Google's Barkour vb (``google_barkour_vb/scene_mjx.xml`` of the MuJoCo Menagerie), the robot
  of the paper. It is not in any package registry: :func:`barkour_model_path` finds it through an
  explicit path or ``$MENAGERIE_ROOT`` (the folder holding ``google_barkour_vb/``).
* :data:`QUADRUPED_XML`, a small quadruped written for this project for tests and CI: primitive
  geometry, Barkour-like link lengths and masses (torso 6.04 kg, legs 0.787 / 1.155 / 0.171 kg,
  14.5 kg in all) and the same names as Barkour vb: joints and actuators
  ``{abduction,hip,knee}_{front_left,hind_left,front_right,hind_right}`` in that order, 12
  position actuators (gain 50, damping 0.5, force limit ±18 N·m), sphere feet of radius
  0.0175 m with sites ``foot_<leg>``, a torso body ``torso`` with a free joint, and a ``home``
  keyframe with the Barkour home pose (abduction 0, hip 0.5, knee 1.0 rad per leg).
"""

from __future__ import annotations

import os
from pathlib import Path

MENAGERIE_ENV = "MENAGERIE_ROOT"
"""Environment variable naming a folder that holds ``google_barkour_vb/``."""

BARKOUR_FOLDER = "google_barkour_vb"
BARKOUR_SCENE = "scene_mjx.xml"

LEGS_ACTUATOR_ORDER = ("front_left", "hind_left", "front_right", "hind_right")
"""Leg order of Barkour vb's joints and actuators (three per leg: abduction, hip, knee)."""

FOOT_SITES = ("foot_front_left", "foot_front_right", "foot_hind_left", "foot_hind_right")
"""Foot sites in the FL, FR, HL, HR order of ``video2stl.datasets.LOCOMOTION_SIGNALS``."""

_LEG_PLACEMENT = {
    "front_left": (0.1717, 0.0892),
    "hind_left": (-0.1718, 0.0892),
    "front_right": (0.1717, -0.0908),
    "hind_right": (-0.1718, -0.0908),
}
_LINK = 0.16
"""Thigh and shank length of the project's model (m): with the home pose the feet sit under the
hips and the trunk rests at about 0.30 m."""


def _leg_xml(leg: str) -> str:
    x, y = _LEG_PLACEMENT[leg]
    side = 1.0 if y > 0 else -1.0
    return f"""
      <body name="leg_{leg}" pos="{x} {y} 0">
        <inertial pos="0 {0.03 * side} 0" mass="0.787" diaginertia="0.0014 0.0012 0.0010"/>
        <joint name="abduction_{leg}" class="abduction"/>
        <geom type="capsule" fromto="0 0 0 0 {0.06 * side} 0" size="0.03" class="visual"/>
        <body name="upper_leg_{leg}" pos="0 {0.06 * side} 0">
          <inertial pos="0 0 {-_LINK / 2}" mass="1.155" diaginertia="0.0056 0.0052 0.0013"/>
          <joint name="hip_{leg}" class="hip"/>
          <geom type="capsule" fromto="0 0 0 0 0 {-_LINK}" size="0.02" class="visual"/>
          <body name="lower_leg_{leg}" pos="0 0 {-_LINK}">
            <inertial pos="0 0 {-_LINK / 2}" mass="0.171" diaginertia="0.0014 0.0014 0.00003"/>
            <joint name="knee_{leg}" class="knee"/>
            <geom type="capsule" fromto="0 0 0 0 0 {-_LINK}" size="0.012" class="visual"/>
            <geom type="sphere" pos="0 0 {-_LINK}" size="0.0175" class="foot"/>
            <site name="foot_{leg}" pos="0 0 {-_LINK}"/>
          </body>
        </body>
      </body>"""


def _actuators_xml() -> str:
    lines = []
    for leg in LEGS_ACTUATOR_ORDER:
        for part in ("abduction", "hip", "knee"):
            lines.append(f'    <general name="{part}_{leg}" class="{part}" joint="{part}_{leg}"/>')
    return "\n".join(lines)


QUADRUPED_XML = f"""<mujoco model="video2stl_quadruped">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.004" iterations="1" ls_iterations="4" solver="Newton">
    <flag eulerdamp="disable"/>
  </option>
  <default>
    <joint damping="0.024" armature="0.011"/>
    <geom contype="0" conaffinity="0"/>
    <general forcerange="-18 18" biastype="affine" gainprm="50 0 0" biasprm="0 -50 -0.5"/>
    <default class="abduction">
      <joint axis="1 0 0" range="-1.0472 1.0472"/>
      <general ctrlrange="-0.9472 0.9472"/>
    </default>
    <default class="hip">
      <joint axis="0 1 0" range="-1.54706 3.02902"/>
      <general ctrlrange="-1.44706 2.92902"/>
    </default>
    <default class="knee">
      <joint axis="0 -1 0" range="0 2.44346"/>
      <general ctrlrange="0.1 2.34346"/>
    </default>
    <default class="visual">
      <geom rgba="0.62 0.81 0.93 1" density="0"/>
    </default>
    <default class="foot">
      <geom contype="0" conaffinity="1" friction="0.8 0.02 0.01" solimp="0.015 1 0.031"
            rgba="1 0 0 1" density="0"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" contype="1" conaffinity="0"
          rgba="0.2 0.3 0.4 1"/>
    <body name="torso" pos="0 0 0.30">
      <freejoint name="torso"/>
      <camera name="track" pos="1.2 -1.6 0.5" xyaxes="0.8 0.6 0 -0.1 0.13 0.99" mode="trackcom"/>
      <inertial pos="0.0055 0 0.0084" mass="6.04352" diaginertia="0.144664 0.12027 0.0511405"/>
      <geom type="box" size="0.22 0.07 0.05" class="visual"/>
      <site name="imu_frame"/>{"".join(_leg_xml(leg) for leg in LEGS_ACTUATOR_ORDER)}
    </body>
  </worldbody>
  <actuator>
{_actuators_xml()}
  </actuator>
  <keyframe>
    <key name="home" qpos="0 0 0.30 1 0 0 0 {" ".join(["0.0 0.5 1.0"] * 4)}"
         ctrl="{" ".join(["0.0 0.5 1.0"] * 4)}"/>
  </keyframe>
</mujoco>
"""
"""MJCF text of the project's quadruped (see the module docstring)."""


class ModelNotFoundError(FileNotFoundError):
    """The Barkour vb model files are not where they were looked for; the message says where."""


def barkour_model_path(path: str | os.PathLike[str] | None = None) -> Path:
    """Path of Barkour vb's ``scene_mjx.xml``.

    ``path`` may name the scene file itself, the ``google_barkour_vb`` folder or a menagerie
    root holding it; without ``path`` the root comes from ``$MENAGERIE_ROOT``. Raises
    :class:`ModelNotFoundError` naming every place looked at.
    """
    if path is None:
        root = os.environ.get(MENAGERIE_ENV)
        if not root:
            raise ModelNotFoundError(
                f"Barkour vb not found: pass a path or set ${MENAGERIE_ENV} to a folder holding "
                f"{BARKOUR_FOLDER}/{BARKOUR_SCENE} (the model is not in any package registry)"
            )
        path = root
    given = Path(path).expanduser()
    candidates = [given] if given.suffix == ".xml" else [
        given / BARKOUR_SCENE, given / BARKOUR_FOLDER / BARKOUR_SCENE,
    ]
    for candidate in candidates:
        if candidate.is_file():
            return candidate.resolve()
    looked = ", ".join(str(c) for c in candidates)
    raise ModelNotFoundError(f"Barkour vb scene not found; looked for {looked}")
