"""Brax PPO end to end on the CPU (one small compile, found again in JAX's persistent compilation
cache by the resumed run), the jax.device_put_replicated shim, and the evaluation metrics on a
scripted rollout."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import types
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.mjx
jax = pytest.importorskip("jax")
pytest.importorskip("brax")
pytest.importorskip("mujoco.mjx")
from brax.training.agents.ppo import train as brax_ppo

from video2stl.mjx.brax_compat import device_put_replicated, install
from video2stl.mjx.evaluate import Rollouts, rollout_metrics, summarise
from video2stl.mjx.joystick_env import JoystickConfig, JoystickEnv
from video2stl.mjx.ppo_settings import PPOSettings
from video2stl.mjx.train import BEST, CHECKPOINT, PROGRESS, branch, keep_best, load_params, train

CHUNK = 8 * 5 * 4
"""Env steps of one PPO update of the tiny settings (batch 8 x unroll 5 x 4 minibatches)."""


def test_ppo_checkpoints_and_resumes(tmp_path: Path) -> None:
    jax.config.update("jax_compilation_cache_dir", str(tmp_path / "xla_cache"))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    env = JoystickEnv(config=JoystickConfig(obs_history=2))
    settings = PPOSettings(num_timesteps=3 * CHUNK, num_envs=8, batch_size=8, unroll_length=5,
                           num_minibatches=4, num_updates_per_batch=1, episode_length=20,
                           policy_hidden=(16, 16), value_hidden=(16, 16),
                           checkpoint_every=CHUNK, num_eval_envs=2)
    run_dir = tmp_path / "run"
    lines: list[str] = []
    first = train(env, settings, run_dir, max_seconds=0.0, log=lines.append)
    assert not first.finished and first.env_steps == CHUNK
    params, meta = load_params(run_dir / CHECKPOINT)
    assert meta["env_steps"] == CHUNK and meta["reward_mode"] == "heuristic"
    assert meta["obs_history"] == 2
    progress = json.loads((run_dir / PROGRESS).read_text())
    assert progress["env_steps"] == CHUNK and not progress["finished"]
    assert any("time budget" in line for line in lines)
    assert list((run_dir / "tensorboard").iterdir())

    second = train(env, settings, run_dir, log=lines.append)
    assert second.finished and second.env_steps == 3 * CHUNK
    assert any("resuming" in line for line in lines)
    resumed, meta = load_params(run_dir / CHECKPOINT)
    assert meta["env_steps"] == 3 * CHUNK
    moved = jax.tree_util.tree_map(lambda a, b: float(np.abs(np.asarray(a) - np.asarray(b)).max()),
                                   params[1], resumed[1])
    assert max(jax.tree_util.tree_leaves(moved)) > 0.0
    progress = json.loads((run_dir / PROGRESS).read_text())
    assert progress["finished"] and len(progress["runs"]) == 2
    assert progress["runs"][1]["started_env_steps"] == CHUNK
    assert all(s > 0 for run in progress["runs"] for s in run["brax_env_steps_per_second"])
    _, meta = load_params(run_dir / BEST)
    assert meta["env_steps"] == progress["best"]["env_steps"] > 0
    assert np.isfinite(progress["best"]["eval_reward"])
    with pytest.raises(ValueError, match="trained with spec_weight None; this run asks for 0.0"):
        train(env, replace(settings, num_timesteps=4 * CHUNK), run_dir,
              extra_progress={"spec_weight": 0.0}, log=lines.append)
    start = branch(run_dir / CHECKPOINT, tmp_path / "ablation")
    assert start["env_steps"] == 3 * CHUNK and start["runs"] == []
    assert start["branched_from"]["reward_mode"] == "heuristic"
    branched, meta = load_params(tmp_path / "ablation" / CHECKPOINT)
    assert meta["env_steps"] == 3 * CHUNK
    same = jax.tree_util.tree_map(lambda a, b: bool(np.array_equal(a, b)), resumed, branched)
    assert all(jax.tree_util.tree_leaves(same))
    with pytest.raises(ValueError, match="already holds a run"):
        branch(run_dir / CHECKPOINT, tmp_path / "ablation")


def test_best_chunk_is_the_highest_training_eval_reward(tmp_path: Path) -> None:
    progress: dict[str, Any] = {"env_steps": 0, "runs": []}
    checkpoint = tmp_path / CHECKPOINT
    for steps, reward, kept in [(10, float("nan"), False), (20, 5.0, True), (30, 7.5, True),
                                (40, 7.5, False), (50, -1.0, False), (60, 9.0, True)]:
        checkpoint.write_bytes(f"params at {steps}".encode())
        assert keep_best(tmp_path, progress, steps, reward) is kept
        best = progress.get("best")
        if kept:
            assert best == {"env_steps": steps, "eval_reward": reward}
        assert (tmp_path / BEST).exists() == (best is not None)
    assert (tmp_path / BEST).read_bytes() == b"params at 60"


def test_settings_reject_inconsistent_batches() -> None:
    with pytest.raises(ValueError, match="multiple of num_envs"):
        PPOSettings(num_envs=100)
    assert PPOSettings().steps_per_update == 256 * 30 * 32


def test_device_put_replicated_shim() -> None:
    fake = types.ModuleType("fake_jax")
    assert install(fake) is True and fake.device_put_replicated is device_put_replicated
    assert install(fake) is False
    devices = jax.local_devices()
    tree = {"w": np.arange(6.0).reshape(2, 3), "n": 3}
    out = device_put_replicated(tree, devices)
    assert out["w"].shape == (len(devices), 2, 3) and out["n"].shape == (len(devices),)
    np.testing.assert_array_equal(np.asarray(out["w"])[0], tree["w"])
    assert out["w"].sharding.device_set == set(devices)
    assert out["w"].sharding.mesh.axis_names == (brax_ppo._PMAP_AXIS_NAME,)
    with pytest.raises(ValueError, match="devices"):
        device_put_replicated(tree, [])


def test_device_put_replicated_over_two_host_devices() -> None:
    script = (
        "import jax, numpy as np\n"
        "from video2stl.mjx.brax_compat import device_put_replicated\n"
        "devs = jax.local_devices(); assert len(devs) == 2, devs\n"
        "x = device_put_replicated({'a': np.arange(3.0)}, devs)['a']\n"
        "assert [s.device for s in x.addressable_shards] == devs\n"
        "y = jax.pmap(lambda v: v * 2)(x)\n"
        "np.testing.assert_array_equal(np.asarray(y), [[0, 2, 4], [0, 2, 4]])\n"
    )
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")
    result = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                            check=False, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]


def _scripted(command: float = 1.0) -> dict[str, Any]:
    """Three 100-step rollouts at dt 0.1: exact tracking, 20 % too slow, a fall at step 60."""
    rollouts, steps, dt = 3, 100, 0.1
    speed = np.array([1.0, 0.8, 1.0])[:, None] * np.ones((rollouts, steps))
    power = np.full((rollouts, steps), 50.0)
    x = np.cumsum(speed * dt, axis=1)
    xy = np.stack([x, np.zeros_like(x)], axis=-1)
    done = np.zeros((rollouts, steps))
    done[2, 60] = 1.0
    return {"forward_velocity": speed, "power": power, "position_xy": xy, "done": done,
            "command": command, "dt": dt, "mass": 10.0, "gravity": 10.0, "warmup": 10}


def test_evaluation_metrics_on_a_scripted_rollout() -> None:
    case = _scripted()
    metrics = rollout_metrics(**case)
    np.testing.assert_array_equal(metrics["survived"], [1.0, 1.0, 0.0])
    np.testing.assert_array_equal(metrics["success"], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(metrics["mean_vx"], [1.0, 0.8, 1.0])
    # E = 50 W * 90 steps * 0.1 s; d = v * 90 * 0.1 m; CoT = E / (m g d) = 50 / (100 v).
    np.testing.assert_allclose(metrics["energy"], [450.0, 450.0, 450.0])
    np.testing.assert_allclose(metrics["distance"], [9.0, 7.2, 9.0])
    np.testing.assert_allclose(metrics["cot"], [0.5, 0.625, 0.5])
    loose = rollout_metrics(**{**case, "command": 0.9})
    np.testing.assert_array_equal(loose["success"], [1.0, 1.0, 0.0])
    arrays = {k: case[k] for k in ("forward_velocity", "power", "position_xy", "done")}
    result = summarise(Rollouts(command=1.0, qpos=np.zeros((3, 100, 19)), **arrays),
                       dt=0.1, mass=10.0, gravity=10.0, warmup=10)
    assert result.episodes == 3
    assert result.survival == pytest.approx(2 / 3) and result.success == pytest.approx(1 / 3)
    assert result.cot_mean == pytest.approx(0.5625) and result.cot_std == pytest.approx(0.0625)
    with pytest.raises(ValueError, match="position_xy"):
        rollout_metrics(**{**case, "position_xy": case["position_xy"][:, :, :1]})
    with pytest.raises(ValueError, match="warmup"):
        rollout_metrics(**{**case, "warmup": 100})


def test_train_cli_refuses_a_spec_weight_without_stl_and_foreign_branches(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from video2stl.cli import main

    run = ["brax", "train", "--model", "quadruped", "--run-dir", str(tmp_path / "run")]
    assert main([*run, "--spec-weight", "0"]) == 2
    assert "--spec-weight applies to --reward stl only" in capsys.readouterr().err
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / PROGRESS).write_text(json.dumps({"env_steps": 0, "runs": []}))
    assert main([*run, "--branch-from", str(tmp_path / "other.pkl")]) == 2
    assert "was not branched from" in capsys.readouterr().err
