"""The MJX joystick env on the project's quadruped: batched jit, fixed info shapes, termination
on fall, buffers cleared on done, domain-randomisation ranges, signals against MuJoCo."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.mjx
jax = pytest.importorskip("jax")
pytest.importorskip("brax")
pytest.importorskip("mujoco.mjx")

import jax.numpy as jnp
import mujoco
from mujoco import mjx

from video2stl.datasets import LOCOMOTION_SIGNALS
from video2stl.mjx.joystick_env import (
    FRAME_SIZE,
    JoystickConfig,
    JoystickEnv,
    domain_randomize,
)
from video2stl.mjx.quadruped_model import (
    QUADRUPED_XML,
    ModelNotFoundError,
    barkour_model_path,
)
from video2stl.mjx.signals import SignalLayout, locomotion_signals

ENVS = 4
HISTORY = 3


@pytest.fixture(scope="module")
def compiled() -> tuple[JoystickEnv, Any, Any, Any]:
    """The env with one compiled, vmapped reset and step, and a committed batch of states."""
    env = JoystickEnv(config=JoystickConfig(obs_history=HISTORY))
    reset = jax.jit(jax.vmap(env.reset))
    step = jax.jit(jax.vmap(env.step))
    states = jax.device_put(reset(jax.random.split(jax.random.PRNGKey(0), ENVS)))
    return env, reset, step, states


def _actions(env: JoystickEnv, value: float) -> Any:
    """Actions of one dtype and commitment for every call, so the step compiles once."""
    return jax.device_put(np.full((ENVS, env.action_size), value, dtype=np.float32))


def _shapes(tree: Any) -> Any:
    return jax.tree_util.tree_map(lambda x: (x.shape, x.dtype), tree)


def test_batched_reset_and_step_keep_fixed_shapes(compiled: tuple[Any, ...]) -> None:
    env, _, step, states = compiled
    assert states.obs.shape == (ENVS, FRAME_SIZE * HISTORY)
    low = np.array([r[0] for r in (env.config.lin_vel_x, env.config.lin_vel_y,
                                   env.config.yaw_rate)])
    high = np.array([r[1] for r in (env.config.lin_vel_x, env.config.lin_vel_y,
                                    env.config.yaw_rate)])
    command = np.asarray(states.info["command"])
    assert np.all((command >= low) & (command <= high))
    assert len({tuple(c) for c in command.round(6)}) == ENVS
    after = step(states, _actions(env, 0.0))
    assert _shapes(after.info) == _shapes(states.info)
    assert _shapes(after.metrics) == _shapes(states.metrics)
    assert after.obs.shape == states.obs.shape
    np.testing.assert_array_equal(np.asarray(after.done), 0.0)
    assert np.all(np.isfinite(np.asarray(after.reward)))
    assert np.all(np.asarray(after.reward) >= 0.0)
    # The newest frame leads the history and the oldest is dropped.
    np.testing.assert_array_equal(after.obs[:, FRAME_SIZE:], states.obs[:, :-FRAME_SIZE])
    np.testing.assert_array_equal(np.asarray(after.info["step_count"]), 1)


def test_fall_terminates_and_clears_buffers_of_that_env_only(
    compiled: tuple[Any, ...],
) -> None:
    env, _, step, states = compiled
    data = states.pipeline_state
    qpos = data.qpos.at[0, 2].set(0.08)  # env 0: trunk on the ground
    qpos = qpos.at[1, 3:7].set(jnp.array([0.0, 1.0, 0.0, 0.0]))  # env 1: upside down
    fallen = states.replace(pipeline_state=data.replace(qpos=qpos))
    after = step(fallen, _actions(env, 0.5))
    np.testing.assert_array_equal(np.asarray(after.done), [1.0, 1.0, 0.0, 0.0])
    np.testing.assert_array_equal(np.asarray(after.info["step_count"]), [0, 0, 1, 1])
    last = np.asarray(after.info["last_action"])
    np.testing.assert_array_equal(last[:2], 0.0)
    np.testing.assert_array_equal(last[2:], 0.5)
    np.testing.assert_array_equal(np.asarray(after.info["feet_air_time"])[:2], 0.0)


def test_domain_randomization_stays_in_the_paper_ranges(
    compiled: tuple[Any, ...],
) -> None:
    env = compiled[0]
    systems, in_axes = domain_randomize(env.sys, jax.random.split(jax.random.PRNGKey(3), 256))
    friction = np.asarray(systems.geom_friction)
    assert friction.shape == (256, *env.sys.geom_friction.shape)
    assert np.all((friction[:, :, 0] >= 0.6) & (friction[:, :, 0] <= 1.4))
    assert friction[:, :, 0].min() < 0.7 and friction[:, :, 0].max() > 1.3
    np.testing.assert_array_equal(friction[:, :, 1:], np.broadcast_to(
        np.asarray(env.sys.geom_friction)[:, 1:], friction[:, :, 1:].shape))
    gain = np.asarray(systems.actuator_gainprm)[:, :, 0]
    assert np.all((gain >= 45.0) & (gain <= 55.0)) and gain.std() > 1.0
    np.testing.assert_allclose(np.asarray(systems.actuator_biasprm)[:, :, 1], -gain)
    np.testing.assert_array_equal(np.asarray(systems.actuator_biasprm)[:, :, 2], -0.5)
    batched = {jax.tree_util.keystr(path) for path, _ in
               jax.tree_util.tree_flatten_with_path(in_axes)[0]}
    assert batched == {".geom_friction", ".actuator_gainprm", ".actuator_biasprm"}


def test_signals_agree_with_mujoco_on_a_tilted_pose() -> None:
    model = mujoco.MjModel.from_xml_string(QUADRUPED_XML)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    roll, pitch, yaw = 0.1, -0.2, 0.4
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, np.array([roll, pitch, yaw]), "XYZ")
    data.qpos[3:7] = quat
    data.qvel[0:3] = [0.7, -0.2, 0.1]
    data.qvel[3:6] = [0.05, 0.1, 0.3]
    data.ctrl[:] = model.key_ctrl[0] + 0.1
    mujoco.mj_forward(model, data)
    layout = SignalLayout.from_model(model)
    signals = locomotion_signals(layout, mjx.put_data(model, data), jnp.array([1.0, 0.0, 0.2]))
    assert {k: tuple(v.shape) for k, v in signals.items()} == dict(LOCOMOTION_SIGNALS)
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, data.qpos[3:7])
    rotation = rotation.reshape(3, 3)
    np.testing.assert_allclose(float(signals["trunk_pitch"]), -math.asin(rotation[2, 0]),
                               atol=1e-5)
    np.testing.assert_allclose(float(signals["trunk_roll"]),
                               math.atan2(rotation[2, 1], rotation[2, 2]), atol=1e-5)
    np.testing.assert_allclose(np.asarray(signals["base_lin_vel"]),
                               rotation.T @ data.qvel[0:3], atol=1e-5)
    feet = ["foot_front_left", "foot_front_right", "foot_hind_left", "foot_hind_right"]
    site_z = [data.site_xpos[model.site(name).id][2] for name in feet]
    np.testing.assert_allclose(np.asarray(signals["foot_height"]),
                               np.array(site_z) - 0.0175, atol=1e-5)
    np.testing.assert_allclose(np.asarray(signals["joint_torque"]), data.actuator_force,
                               atol=1e-4)
    assert layout.total_mass == pytest.approx(14.4955, abs=1e-3)


def test_barkour_path_lookup_names_the_places_it_looked(
    tmp_path: Any, monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv("MENAGERIE_ROOT", raising=False)
    with pytest.raises(ModelNotFoundError, match="MENAGERIE_ROOT"):
        barkour_model_path()
    with pytest.raises(ModelNotFoundError, match=str(tmp_path)):
        barkour_model_path(tmp_path)
    scene = tmp_path / "google_barkour_vb" / "scene_mjx.xml"
    scene.parent.mkdir()
    scene.write_text("<mujoco/>")
    monkeypatch.setenv("MENAGERIE_ROOT", str(tmp_path))
    assert barkour_model_path() == scene.resolve()
    assert barkour_model_path(scene.parent) == scene.resolve()


def test_env_rejects_bad_reward_configuration() -> None:
    with pytest.raises(ValueError, match="reward_mode"):
        JoystickEnv(reward_mode="dense")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="stl_reward"):
        JoystickEnv(reward_mode="stl")
    with pytest.raises(ValueError, match="lin_vel_x"):
        JoystickConfig(lin_vel_x=(1.0, 0.0))
