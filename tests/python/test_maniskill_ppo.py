"""PPO on ManiSkill3 (paper Sec. 5.2, appendix "Hyperparameters"): GAE, the success counts of the
evaluation, end-to-end training on PushCube-v1 (CPU) with the native and the STL reward,
checkpoint + resume, the wall-time stop, evaluation results and the rollout video."""

from __future__ import annotations

import copy
import io
import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("mani_skill")

from video2stl.cli import main
from video2stl.demo import EMBEDDED_DATASET
from video2stl.maniskill.envs import make_training_env
from video2stl.maniskill.evaluate import SuccessCounter, SuccessSummary, pooled_rate
from video2stl.maniskill.ppo import Agent, PPOConfig, compute_gae
from video2stl.maniskill.train import (
    TrainConfig,
    Trainer,
    VectorEnv,
    load_policy,
    read_progress,
    step_success,
    write_progress,
)

pytestmark = pytest.mark.maniskill

TINY = ["--num-envs", "4", "--num-steps", "8", "--num-workers", "2", "--num-minibatches", "4",
        "--device", "cpu"]


def test_gae_matches_the_discounted_sum_it_defines() -> None:
    rng = np.random.default_rng(3)
    steps, envs, gamma, lam = 7, 3, 0.8, 0.9
    rewards = rng.normal(size=(steps, envs))
    values = rng.normal(size=(steps, envs))
    dones = (rng.random((steps, envs)) < 0.3).astype(float)
    bootstrap = rng.normal(size=(steps, envs)) * (rng.random((steps, envs)) < 0.5) * dones
    next_value = rng.normal(size=envs)
    expected = np.zeros((steps, envs))
    for n in range(envs):
        for t in range(steps):
            total, weight = 0.0, 1.0
            for k in range(t, steps):
                after = next_value[n] if k == steps - 1 else values[k + 1, n]
                v_next = bootstrap[k, n] if dones[k, n] else after
                total += weight * (rewards[k, n] + gamma * v_next - values[k, n])
                if dones[k, n]:
                    break
                weight *= gamma * lam
            expected[t, n] = total
    as_t = [torch.as_tensor(a) for a in (rewards, values, dones, bootstrap, next_value)]
    advantages, returns = compute_gae(*as_t, gamma=gamma, gae_lambda=lam)
    np.testing.assert_allclose(advantages.numpy(), expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(returns.numpy(), expected + values, rtol=1e-12, atol=1e-12)


def test_success_counts_on_scripted_episodes() -> None:
    # env 0: success at step 3, then lost -> once 1, end 0;  env 1: success only at the last
    # step -> 1, 1;  env 2: never -> 0, 0;  env 3: success from step 2 to the end -> 1, 1.
    success = np.zeros((5, 4), dtype=bool)
    success[2, 0] = True
    success[4, 1] = True
    success[1:, 3] = True
    counter = SuccessCounter(4)
    for t in range(5):
        counter.step(torch.as_tensor(success[t]), torch.full((4,), t == 4))
    assert counter.once == [True, True, False, True]
    assert counter.at_end == [False, True, False, True]
    summary = SuccessSummary.of(counter.once, counter.at_end)
    assert (summary.episodes, summary.success_once_mean, summary.success_at_end_mean) == \
        (4, 0.75, 0.5)
    assert summary.success_once_std == pytest.approx(np.std([1, 1, 0, 1]))


def test_success_once_restarts_with_each_episode_of_an_env() -> None:
    counter = SuccessCounter(1)
    for succeeded, done in [(True, False), (False, True), (False, False), (False, True),
                            (False, False), (True, True)]:
        counter.step(torch.tensor([succeeded]), torch.tensor([done]))
    assert counter.once == [True, False, True]
    assert counter.at_end == [False, False, True]
    with pytest.raises(ValueError, match="shape"):
        counter.step(torch.zeros(2, dtype=torch.bool), torch.zeros(2, dtype=torch.bool))


def test_learning_curves_pool_the_episodes_of_several_updates() -> None:
    rows = [{"episodes": 4.0, "success_once": 1.0}, {"episodes": 0.0, "success_once": 0.0},
            {"episodes": 12.0, "success_once": 0.25}, {"episodes": 8.0, "success_once": 0.5}]
    assert pooled_rate(rows, "success_once", window=1)[2:] == [0.25, 0.5]
    assert pooled_rate(rows, "success_once", window=3) == [1.0, 1.0, 7 / 16, 7 / 20]
    assert np.isnan(pooled_rate([{"episodes": 0.0, "success_once": 0.0}], "success_once")[0])
    with pytest.raises(ValueError, match="window must be >= 1"):
        pooled_rate(rows, "success_once", window=0)


def test_step_success_takes_pre_reset_values_of_done_envs() -> None:
    info = {"success": torch.tensor([False, False, True]),
            "final_info": {"success": torch.tensor([True, False, False])}}
    done = torch.tensor([True, False, False])
    assert step_success(info, done).tolist() == [True, False, True]
    with pytest.raises(KeyError, match="success"):
        step_success({}, done)


def test_config_refuses_batches_that_cannot_be_cut() -> None:
    with pytest.raises(ValueError, match="minibatches"):
        TrainConfig(task="PushCube-v1", reward_mode="native", num_envs=4, num_steps=8,
                    total_steps=64)
    with pytest.raises(ValueError, match="grounded bank"):
        TrainConfig(task="PushCube-v1", reward_mode="stl", num_envs=4, num_steps=8,
                    total_steps=64, ppo=PPOConfig(num_minibatches=4))
    with pytest.raises(ValueError, match="gamma"):
        PPOConfig(gamma=1.5)


@pytest.fixture(scope="module")
def grounded_bank(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("bank") / "pushcube_grounded.json"
    assert main(["maniskill", "ground", "PushCube-v1", str(EMBEDDED_DATASET), "-o", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def native_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny native run cut in two: stopped by the wall limit before its first update, then
    resumed to the end."""
    out = tmp_path_factory.mktemp("runs")
    args = ["maniskill", "train", "PushCube-v1", *TINY, "--total-steps", "64", "--out", str(out),
            "--no-eval"]
    assert main([*args, "--max-wall-seconds", "0.5"]) == 0
    run = out / "PushCube-v1" / "native" / "seed1"
    stopped = torch.load(run / "checkpoint.pt", weights_only=False)
    assert stopped["updates_done"] == 0 and not (run / "policy.pt").exists()
    assert main(args) == 2  # an existing run is not silently restarted
    assert main([*args, "--resume", "auto"]) == 0
    return run


def test_native_training_writes_logs_checkpoint_and_policy(native_run: Path) -> None:
    rows = read_progress(native_run / "progress.csv")
    assert [r["update"] for r in rows] == [1.0, 2.0]
    assert [r["global_step"] for r in rows] == [32.0, 64.0]
    assert all(r["env_steps_per_second"] > 0 and r["reward_share"] == 0.0 for r in rows)
    assert all(np.isfinite(r["policy_loss"]) and np.isfinite(r["value_loss"]) for r in rows)
    assert list((native_run / "tb").glob("events.out.tfevents.*"))
    agent, record = load_policy(native_run / "policy.pt", torch.device("cpu"))
    assert (agent.obs_dim, agent.act_dim, record["global_step"]) == (35, 8, 64)
    checkpoint = torch.load(native_run / "checkpoint.pt", weights_only=False)
    assert checkpoint["updates_done"] == 2 and checkpoint["global_step"] == 64
    for name, tensor in agent.state_dict().items():
        assert torch.equal(tensor, checkpoint["agent"][name])


def _snapshot(trainer: Trainer) -> dict[str, object]:
    handle = io.BytesIO()
    torch.save(trainer.state_dict(), handle)
    handle.seek(0)
    state: dict[str, object] = torch.load(handle, weights_only=False)
    return state


def _parameters(agent: Agent) -> list[torch.Tensor]:
    return [p.detach().clone() for p in agent.parameters()]


def _after_one_update(config: TrainConfig, env: VectorEnv, device: torch.device,
                      run_dir: Path) -> Trainer:
    trainer = Trainer(config, env, device, run_dir)
    trainer.collect()
    trainer.update()
    trainer.updates_done = 1
    return trainer


def test_checkpoint_of_another_device_type_resumes_with_a_reseeded_action_generator(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = TrainConfig(task="PushCube-v1", reward_mode="native", num_envs=2, num_steps=4,
                         total_steps=32, num_workers=1, ppo=PPOConfig(num_minibatches=2))
    device = torch.device("cpu")
    env = make_training_env(config, device)
    try:
        first = _after_one_update(config, env, device, tmp_path / "a")
        saved = _snapshot(first)
        # A CUDA generator's state is 16 bytes (seed and offset); the CPU's is a Mersenne
        # Twister state of 5056 bytes. A checkpoint written on the GPU machine holds the former.
        saved["action_generator"] = torch.arange(16, dtype=torch.uint8)
        second = Trainer(config, env, device, tmp_path / "b")
        second.load_state_dict(saved)
        expected = torch.Generator().manual_seed(config.seed * 1_000_003 + 1)
        assert torch.equal(second.action_generator.get_state(), expected.get_state())
        assert torch.equal(second.shuffle_generator.get_state(), saved["shuffle_generator"])
        assert "re-seeded at update 1" in capsys.readouterr().out
        for got, want in zip(_parameters(second.agent), _parameters(first.agent), strict=True):
            assert torch.equal(got, want)
    finally:
        env.close()


def test_resumed_trainer_computes_the_same_next_update(tmp_path: Path) -> None:
    config = TrainConfig(task="PushCube-v1", reward_mode="native", num_envs=4, num_steps=8,
                         total_steps=96, num_workers=2, ppo=PPOConfig(num_minibatches=4))
    device = torch.device("cpu")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as train() does on CPU: the two workers take the cores
    env = make_training_env(config, device)
    try:
        first = _after_one_update(config, env, device, tmp_path / "a")
        saved = _snapshot(first)
        obs_before = first.obs.clone()
        first_episodes = copy.deepcopy(first.episodes)
        first.collect()
        rollout = copy.deepcopy(first.buffer)
        obs_after = first.obs.clone()
        first.update()
        expected = _parameters(first.agent)
        # A new learner on the same workers: it resets the env and then loads the checkpoint.
        second = Trainer(config, env, device, tmp_path / "b")
        second.load_state_dict(saved)
        assert (second.global_step, second.updates_done) == (32, 1)
        assert torch.equal(second.action_generator.get_state(), saved["action_generator"])
        # The simulator state came back: the envs go on mid-episode and give the same rollout,
        # up to PhysX's float32 rounding after a state is set (no contact cache is restored).
        assert second.env_state_restored and torch.equal(second.obs, obs_before)
        assert torch.equal(second.episodes.returns, first_episodes.returns)
        second.collect()
        for name in ("obs", "actions", "rewards", "dones", "bootstrap", "values"):
            torch.testing.assert_close(getattr(second.buffer, name), getattr(rollout, name),
                                       rtol=1e-4, atol=1e-4, msg=name)
        torch.testing.assert_close(second.obs, obs_after, rtol=1e-4, atol=1e-4)
        # On the very same rollout the learner takes the very same step.
        second.buffer, second.obs = rollout, obs_after
        second.update()
        for got, want in zip(_parameters(second.agent), expected, strict=True):
            assert torch.equal(got, want)
        assert torch.equal(second.shuffle_generator.get_state(),
                           first.shuffle_generator.get_state())
    finally:
        env.close()
        torch.set_num_threads(threads)


def test_stl_training_and_evaluation_results(grounded_bank: Path, tmp_path: Path) -> None:
    code = main(["maniskill", "train", "PushCube-v1", *TINY, "--total-steps", "64",
                 "--reward", "stl", "--bank", str(grounded_bank), "--out", str(tmp_path),
                 "--no-eval"])
    assert code == 0
    run = tmp_path / "PushCube-v1" / "pushcube" / "seed1"
    rows = read_progress(run / "progress.csv")
    assert len(rows) == 2 and all(0.0 < r["reward_share"] < 1.0 for r in rows)
    assert all(np.isfinite(r["stl_local"]) for r in rows)

    results = tmp_path / "results"
    code = main(["maniskill", "eval", "PushCube-v1", "--policy", str(run / "policy.pt"),
                 "--episodes", "2", "--eval-workers", "1", "--results-dir", str(results),
                 "--device", "cpu"])
    assert code == 0
    record = json.loads((results / "pushcube" / "pushcube.json").read_text())
    for key in ("task", "method", "env_steps_trained", "seed", "episodes", "success_once",
                "success_at_end", "wall_seconds", "machine", "git_commit", "command"):
        assert key in record
    assert (record["task"], record["method"], record["env_steps_trained"], record["episodes"]) \
        == ("PushCube-v1", "pushcube", 64, 2)
    assert 0.0 <= record["success_at_end"]["mean"] <= record["success_once"]["mean"] <= 1.0
    assert (results / "pushcube" / "pushcube.pt").exists()

    import av

    with av.open(str(results / "pushcube" / "pushcube.mp4")) as video:
        frames = sum(1 for _ in video.decode(video=0))
    assert frames == 51  # the reset frame and one per step of the 50-step episode



def test_learning_curve_plot_needs_finished_episodes(native_run: Path, tmp_path: Path) -> None:
    # 16 steps per env end no 50-step episode: nothing to plot, and the command says so.
    curve = tmp_path / "curve.png"
    assert main(["maniskill", "plot", "PushCube-v1", f"native={native_run / 'progress.csv'}",
                 "-o", str(curve)]) == 2
    rows = [dict(r) for r in read_progress(native_run / "progress.csv")]
    for row, rate in zip(rows, (0.25, 0.5), strict=True):
        row.update(episodes=4.0, success_once=rate, success_at_end=rate / 2)
    write_progress(tmp_path / "progress.csv", rows)
    assert main(["maniskill", "plot", "PushCube-v1", f"native={tmp_path / 'progress.csv'}",
                 f"stl={tmp_path / 'progress.csv'}", "-o", str(curve)]) == 0
    assert curve.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
