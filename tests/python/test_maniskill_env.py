"""ManiSkill3 signals, the process vector env and the STL reward wrapper on the CPU backend."""

from __future__ import annotations

import io
import math
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

pytest.importorskip("mani_skill", reason="mani_skill is not installed (pip install '.[maniskill]')")

import torch
from mani_skill.utils.structs import Pose
from mani_skill.vector.wrappers.gymnasium import ManiSkillVectorEnv

from video2stl.datasets import MANIPULATION_SIGNALS, Trajectory, TrajectorySet
from video2stl.demo import EMBEDDED_BANK, EMBEDDED_DATASET
from video2stl.filtering import filter_bank
from video2stl.grounding.artifact import GroundedBank
from video2stl.grounding.manipulation import up_component
from video2stl.grounding.pipeline import ground_bank
from video2stl.grounding.registry import groundable_predicates
from video2stl.maniskill.peg import audit_upright, peg_tilt, peg_tipping_angle
from video2stl.maniskill.reward_wrapper import STLRewardWrapper
from video2stl.maniskill.signals import (
    STANDARD_NAMES,
    reads_grasp_flag,
    signals_from_env,
)
from video2stl.maniskill.tasks import (
    TASKS,
    registered_max_episode_steps,
    task_spec,
)
from video2stl.maniskill.vector_env import (
    CpuVectorEnv,
    EnvConfig,
    SignalInfoWrapper,
    episode_seed,
    make_single_env,
)
from video2stl.reward import TwoTimescaleReward, build_reward
from video2stl.spec.banks import load_embedded

pytestmark = pytest.mark.maniskill

REPO = Path(__file__).resolve().parents[2]
EXTRAS = {"StackCube-v1": {"support_pos"}, "PlaceSphere-v1": {"receptacle_pos"}}


@pytest.fixture(scope="module")
def grounded() -> GroundedBank:
    """The embedded PushCube bank grounded and filtered on the embedded data; every kept formula
    in the local term (H_local = the largest kept span) so all of them are monitored."""
    data = TrajectorySet.load(EMBEDDED_DATASET)
    embedded = load_embedded(EMBEDDED_BANK, groundable=groundable_predicates("manipulation"))
    bank = ground_bank({v.candidate_id: v.formula_text for v in embedded.accepted}, data,
                       bank_name=EMBEDDED_BANK, dataset_path="embedded", domain="manipulation")
    bank = filter_bank(bank, data)
    return build_reward(bank, data, local_horizon=max(f.span or 0 for f in bank.kept))


@pytest.fixture(scope="module")
def pusher_module(load_script: Callable[[str], ModuleType]) -> ModuleType:
    """The scripted PushCube controller of scripts/generate_pushcube_dataset.py."""
    return load_script("generate_pushcube_dataset")


def single_env(task: str, max_episode_steps: int | None = None, **overrides: Any) -> Any:
    spec = task_spec(task)
    config = EnvConfig(env_id=spec.env_id,
                       max_episode_steps=max_episode_steps or spec.max_episode_steps,
                       ignore_terminations=False, **overrides)
    return make_single_env(config)


def test_grasp_flag_is_read_only_by_grasp_predicates(grounded: GroundedBank) -> None:
    assert not reads_grasp_flag(grounded)
    peg = REPO / "results" / "maniskill" / "liftpegupright" / "grounded_bank.json"
    if peg.exists():  # phi2 = F(Grasped(object) AND F(Displaced(object)))
        assert reads_grasp_flag(GroundedBank.load(peg))
    with_grasp = grounded.model_copy(update={"predicates": [
        grounded.predicates[0].model_copy(update={"name": "Released"}), *grounded.predicates[1:]]})
    assert reads_grasp_flag(with_grasp)


def test_task_specs_follow_the_registry_and_the_paper() -> None:
    budgets = {"PushCube-v1": (2048, 20, 2_000_000), "StackCube-v1": (1024, 50, 30_000_000),
               "LiftPegUpright-v1": (1024, 50, 25_000_000),
               "PlaceSphere-v1": (1024, 50, 10_000_000)}
    assert set(TASKS) == set(budgets)
    for env_id, spec in TASKS.items():
        assert (spec.num_envs, spec.rollout_steps, spec.total_env_steps) == budgets[env_id]
        assert spec.max_episode_steps == registered_max_episode_steps(env_id)
        assert task_spec(spec.bank) is spec and task_spec(env_id) is spec
    assert TASKS["PushCube-v1"].num_updates == 48
    with pytest.raises(ValueError, match="unknown ManiSkill task 'PushT-v1'"):
        task_spec("PushT-v1")


@pytest.mark.parametrize("task", sorted(TASKS))
def test_signals_have_dataset_shapes_and_follow_the_state(task: str) -> None:
    env = SignalInfoWrapper(single_env(task))
    base = env.unwrapped
    actor = {"StackCube-v1": "cubeA", "LiftPegUpright-v1": "peg"}.get(task, "obj")
    rng = np.random.default_rng(0)
    _, info = env.reset(seed=3)
    rows = [info["stl_signals"]]
    for _ in range(30):
        action = rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)
        _, _, _, _, info = env.step(action)
        signals = info["stl_signals"]
        assert set(signals) == set(STANDARD_NAMES) | EXTRAS.get(task, set())
        for name, per_step in MANIPULATION_SIGNALS.items():
            assert signals[name].shape == (1, *per_step), name
            assert signals[name].dtype == np.float64
        pose = getattr(base, actor).pose
        np.testing.assert_allclose(signals["object_pos"], pose.p.numpy(), atol=1e-7)
        np.testing.assert_allclose(signals["effector_pos"], base.agent.tcp.pose.p.numpy(),
                                   atol=1e-7)
        assert signals["task_success"][0] == float(info["success"][0])
        assert signals["grasped"][0] == float(base.agent.is_grasping(getattr(base, actor))[0])
        rows.append(signals)
    lean = signals_from_env(task, env, info, grasp=False)
    assert ("grasped" in lean) is (task in ("StackCube-v1", "PlaceSphere-v1"))  # info has it
    for name, value in lean.items():
        np.testing.assert_array_equal(value, rows[-1][name])
    stacked = {name: np.concatenate([r[name] for r in rows]) for name in rows[0]}
    trajectory = Trajectory(signals=stacked, success=False, dt=float(base.control_timestep))
    assert trajectory.length == 31
    env.close()


def _teleport(actor: Any, position: list[float], quat: list[float]) -> None:
    actor.set_pose(Pose.create_from_pq(p=torch.tensor([position]), q=torch.tensor([quat])))


def _planar(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a[0, :2] - b[0, :2]))


def test_pushcube_goal_distance_matches_maniskill_success() -> None:
    env = single_env("PushCube-v1")
    env.reset(seed=4)
    base = env.unwrapped
    goal = base.goal_region.pose.p[0].tolist()
    for offset, expected in ((0.0, True), (0.09, True), (0.11, False)):
        _teleport(base.obj, [goal[0], goal[1] + offset, 0.02], [1.0, 0.0, 0.0, 0.0])
        s = signals_from_env("PushCube-v1", env)
        assert bool(s["task_success"][0]) is expected
        assert (_planar(s["object_pos"], s["goal_pos"]) < base.goal_radius) is expected
        assert abs(s["object_pos"][0, 2] - s["support_z"][0]) < 5e-3
    env.close()


def test_stackcube_goal_and_support_are_cube_b_top() -> None:
    env = single_env("StackCube-v1")
    env.reset(seed=4)
    base = env.unwrapped
    b = base.cubeB.pose
    _teleport(base.cubeA, [b.p[0, 0].item(), b.p[0, 1].item(), b.p[0, 2].item() + 0.04],
              b.q[0].tolist())
    s = signals_from_env("StackCube-v1", env)
    assert s["task_success"][0] == 1.0
    assert _planar(s["object_pos"], s["goal_pos"]) < 1e-6
    assert abs(s["object_pos"][0, 2] - s["support_z"][0]) < 1e-6
    np.testing.assert_allclose(s["support_pos"], b.p.numpy(), atol=1e-7)
    env.close()


def test_liftpeg_support_goal_and_tilt_follow_the_peg_pose() -> None:
    env = single_env("LiftPegUpright-v1")
    env.reset(seed=4)
    base = env.unwrapped
    lying = signals_from_env("LiftPegUpright-v1", env)
    assert abs(lying["object_pos"][0, 2] - lying["support_z"][0]) < 1e-4  # flat on the table
    assert _planar(lying["object_pos"], lying["goal_pos"]) == pytest.approx(0.12, abs=1e-4)
    assert math.degrees(math.acos(up_component(lying["object_quat"], "x")[0])) == pytest.approx(
        90.0, abs=0.1)
    p = base.peg.pose.p[0].tolist()
    # Rx(90) Rz(90): body x along world z, the orientation ManiSkill's success test expects (it
    # reads only the XYZ-Euler z angle, so the same upright peg as Ry(-90) fails it).
    for quat, success in (([0.5, 0.5, -0.5, 0.5], 1.0), ([0.5**0.5, 0.0, -(0.5**0.5), 0.0], 0.0)):
        _teleport(base.peg, [p[0], p[1], 0.12], quat)
        upright = signals_from_env("LiftPegUpright-v1", env)
        assert upright["task_success"][0] == success
        assert up_component(upright["object_quat"], "x")[0] == pytest.approx(1.0, abs=1e-6)
        assert upright["support_z"][0] == pytest.approx(0.12, abs=1e-6)
        assert _planar(upright["object_pos"], upright["goal_pos"]) < 1e-6
        assert upright["goal_pos"][0, 2] == pytest.approx(0.12)
    env.close()


def test_liftpeg_maniskill_success_admits_a_tilted_peg() -> None:
    """ManiSkill's LiftPegUpright success bounds the XYZ-Euler z angle and the height, not the
    tilt: a peg held 27 deg off vertical at the standing height passes it; the audit's tilt
    bound (the tipping angle) does not."""
    from mani_skill.utils.geometry import rotation_conversions

    env = single_env("LiftPegUpright-v1")
    env.reset(seed=4)
    base = env.unwrapped
    euler = torch.tensor([[1.1, 0.67, math.pi / 2]], dtype=torch.float64)
    quat = rotation_conversions.matrix_to_quaternion(
        rotation_conversions.euler_angles_to_matrix(euler, "XYZ"))[0].tolist()
    p = base.peg.pose.p[0].tolist()
    _teleport(base.peg, [p[0], p[1], 0.12], quat)
    tilted = signals_from_env("LiftPegUpright-v1", env)
    assert tilted["task_success"][0] == 1.0
    tilt = float(peg_tilt(tilted["object_quat"])[0])
    assert math.degrees(tilt) == pytest.approx(27.0, abs=0.1)
    assert tilt > peg_tipping_angle()
    steps = Trajectory(signals={"object_quat": np.repeat(tilted["object_quat"], 2, axis=0),
                                "task_success": np.ones(2)}, success=True, dt=0.05)
    audit = audit_upright([steps])
    assert (audit.maniskill_once, audit.upright_once) == (1, 0)
    env.close()


def test_placesphere_receptacle_is_the_resting_spot_in_the_bin() -> None:
    env = single_env("PlaceSphere-v1")
    env.reset(seed=4)
    base = env.unwrapped
    s = signals_from_env("PlaceSphere-v1", env)
    _teleport(base.obj, s["receptacle_pos"][0].tolist(), [1.0, 0.0, 0.0, 0.0])
    placed = signals_from_env("PlaceSphere-v1", env)
    assert placed["task_success"][0] == 1.0
    assert np.linalg.norm(placed["object_pos"] - placed["receptacle_pos"]) < 1e-6
    np.testing.assert_array_equal(placed["goal_pos"], placed["receptacle_pos"])
    env.close()


@pytest.fixture(scope="module")
def pushing_env(grounded: GroundedBank) -> Iterator[CpuVectorEnv]:
    assert not reads_grasp_flag(grounded)  # the PushCube bank has no Grasped / Released
    env = CpuVectorEnv("PushCube-v1", num_envs=4, num_workers=2, seed=5,
                       control_mode="pd_ee_delta_pos", max_episode_steps=100, grasp_flag=False)
    yield env
    env.close()


def test_vector_env_seeds_are_per_env_and_reproducible(pushing_env: CpuVectorEnv) -> None:
    obs, info = pushing_env.reset()
    again, _ = pushing_env.reset(seed=5)
    assert obs.shape == (4, *pushing_env.single_observation_space.shape)
    assert obs.dtype == torch.float32 and torch.equal(obs, again)
    assert len({tuple(row.tolist()) for row in obs}) == 4
    assert info["stl_signals"]["object_pos"].shape == (4, 3)
    reference = single_env("PushCube-v1", control_mode="pd_ee_delta_pos")
    for index in (0, 3):
        single_obs, _ = reference.reset(seed=episode_seed(5, index, 0))
        torch.testing.assert_close(obs[index], single_obs[0], rtol=0, atol=0)
    following, _ = pushing_env.reset()  # no seed: every env goes on to its next episode
    for index in (1, 2):
        single_obs, _ = reference.reset(seed=episode_seed(5, index, 1))
        torch.testing.assert_close(following[index], single_obs[0], rtol=0, atol=0)
    reference.close()
    with pytest.raises(ValueError, match=r"actions must have shape \(4, 4\)"):
        pushing_env.step(torch.zeros(4, 3))


Scored = list[list[tuple[dict[str, np.ndarray], dict[str, Any]]]]


def _episode_check(grounded: GroundedBank, episodes: Scored) -> None:
    """Each episode's scored signals, fed alone to a fresh one-env reward, give what the wrapper
    reported for it (reward always; terms, stage and robustness where recorded)."""
    for episode in episodes:
        alone = TwoTimescaleReward(grounded, num_envs=1)
        for row, scored in episode:
            expected = alone.step(row)
            assert scored["reward"] == pytest.approx(float(expected.reward[0]), abs=1e-6)
            assert scored["stage"] == int(expected.stage[0])
            for term in ("local", "progress"):
                if term in scored:
                    assert scored[term] == pytest.approx(float(getattr(expected, term)[0]),
                                                         abs=1e-6)
            for c, value in scored.get("robustness", {}).items():
                column = alone.local_ids.index(c)
                assert value == pytest.approx(float(expected.robustness[0, column]), abs=1e-5)


class Pushers:
    """One scripted PushCube pusher per env, restarted from each new episode's first state."""

    def __init__(self, module: ModuleType, num_envs: int) -> None:
        self.module, self.rngs = module, [np.random.default_rng(i) for i in range(num_envs)]
        self.pushers: list[Any] = [None] * num_envs

    def restart(self, index: int, signals: dict[str, np.ndarray]) -> None:
        rng = self.rngs[index]
        params = self.module.PusherParams.sample("success", rng)
        self.pushers[index] = self.module.ScriptedPusher(
            params, signals["object_pos"][index, :2], signals["goal_pos"][index, :2], rng)

    def act(self, signals: dict[str, np.ndarray]) -> torch.Tensor:
        actions = np.zeros((len(self.pushers), 4), dtype=np.float32)
        actions[:, 3] = -1.0
        for i, pusher in enumerate(self.pushers):
            action = pusher.act(signals["effector_pos"][i], signals["object_pos"][i, :2])
            if action is not None:
                actions[i] = action
        return torch.from_numpy(actions)


def test_partial_auto_resets_clear_only_the_reset_envs(
    pushing_env: CpuVectorEnv, grounded: GroundedBank, pusher_module: ModuleType
) -> None:
    env = STLRewardWrapper(pushing_env, grounded, "stl+native")
    _, info = env.reset(seed=11)
    pushers = Pushers(pusher_module, env.num_envs)
    for i in range(env.num_envs):
        pushers.restart(i, info["reset_stl_signals"])
    episodes: Scored = [[] for _ in range(4)]
    finished: Scored = []
    partial_steps = 0
    signals = info["reset_stl_signals"]
    for _ in range(70):
        obs, reward, _, _, info = env.step(pushers.act(signals))
        stl = info["stl"]
        assert reward.shape == (4,) and stl["stage"].dtype == torch.int64
        for i in range(4):
            row = {name: value[i : i + 1] for name, value in info["stl_signals"].items()}
            episodes[i].append((row, {k: (v[i].item() if k != "robustness" else
                                          {c: r[i].item() for c, r in v.items()})
                                      for k, v in stl.items()}))
        done = info.get("_final_info", torch.zeros(4, dtype=torch.bool)).numpy()
        if done.any():
            partial_steps += int(not done.all())
            final_signals = info["final_info"]["stl_signals"]
            for i in np.flatnonzero(done):
                # the scored sample is the pre-reset state, the new obs row is the reset state
                assert final_signals["task_success"][i] == 1.0
                assert info["reset_stl_signals"]["task_success"][i] == 0.0
                assert not torch.equal(obs[i], info["final_observation"][i])
                finished.append(episodes[i])
                episodes[i] = []
                pushers.restart(int(i), info["reset_stl_signals"])
        signals = info["reset_stl_signals"]
    assert partial_steps >= 2 and len(finished) >= 4
    # Every episode, fed alone to a fresh one-env reward, scores exactly what the wrapper gave.
    _episode_check(grounded, finished + [e for e in episodes if e])
    assert max(s["stage"] for e in finished for _, s in e) >= 1
    assert env.stl_steps == 70 and env.stl_seconds > 0.0


def test_reward_modes_combine_native_and_stl(
    pushing_env: CpuVectorEnv, grounded: GroundedBank
) -> None:
    actions = torch.zeros(4, 4)
    actions[:, 0] = 0.5
    runs: dict[str, list[tuple[torch.Tensor, torch.Tensor]]] = {}
    for mode in ("native", "stl", "stl+native"):
        env = STLRewardWrapper(pushing_env, grounded, mode)
        env.reset(seed=2)
        runs[mode] = []
        for _ in range(4):
            _, reward, _, _, info = env.step(actions)
            runs[mode].append((reward, info["stl"]["reward"]))
    for (native, stl), (only_stl, stl_again), (both, _) in zip(
        runs["native"], runs["stl"], runs["stl+native"], strict=False
    ):
        assert native.dtype == torch.float32 and native.shape == (4,)
        torch.testing.assert_close(stl, stl_again)
        torch.testing.assert_close(only_stl, stl)
        torch.testing.assert_close(both, native + stl)
    assert not torch.equal(runs["native"][-1][0], runs["native"][-1][1])
    with pytest.raises(ValueError, match="reward_mode must be one of"):
        STLRewardWrapper(pushing_env, grounded, "dense")
    with pytest.raises(ValueError, match="needs a grounded bank"):
        STLRewardWrapper(pushing_env, None, "stl")


@pytest.mark.parametrize("task", sorted(TASKS))
def test_wrapper_over_maniskill_vector_env_scores_final_info_signals(
    task: str, grounded: GroundedBank
) -> None:
    """The GPU-sim stack (ManiSkillVectorEnv over SignalInfoWrapper), here with one CPU env:
    the done step's signals come from ManiSkill's own final_info, and the new episode starts
    with fresh monitors."""
    vector = ManiSkillVectorEnv(SignalInfoWrapper(single_env(task, max_episode_steps=12)),
                                auto_reset=True)
    env = STLRewardWrapper(vector, grounded, "stl")
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    episodes: Scored = [[]]
    dones = 0
    for _ in range(30):
        action = torch.from_numpy(rng.uniform(-1, 1, (1, 8)).astype(np.float32))
        _, reward, _, _, info = env.step(action)
        assert reward.shape == (1,) and torch.isfinite(reward).all()
        assert set(info["stl"]["robustness"]) == set(env.formulas)
        assert 0 <= int(info["stl"]["stage"][0]) <= env.reward.num_stages
        done = bool(info.get("_final_info", torch.zeros(1, dtype=torch.bool))[0])
        source = info["final_info"]["stl_signals"] if done else info["stl_signals"]
        episodes[-1].append(({k: v.copy() for k, v in source.items()},
                             {"reward": float(reward[0]), "stage": int(info["stl"]["stage"][0])}))
        if done:
            dones += 1
            assert int(info["final_info"]["elapsed_steps"][0]) == 12
            assert int(info["elapsed_steps"][0]) == 0  # ManiSkill's info is the reset state's
            episodes.append([])
    assert dones == 2
    _episode_check(grounded, episodes)
    env.close()


def test_cpu_vector_env_matches_a_maniskill_env_step_for_step(
    pushing_env: CpuVectorEnv, grounded: GroundedBank
) -> None:
    ours = STLRewardWrapper(pushing_env, grounded, "stl+native")
    theirs = STLRewardWrapper(ManiSkillVectorEnv(SignalInfoWrapper(single_env(
        "PushCube-v1", max_episode_steps=100, control_mode="pd_ee_delta_pos"), grasp_flag=False),
        auto_reset=True), grounded, "stl+native")
    obs, _ = ours.reset(seed=8)
    single_obs, _ = theirs.reset(seed=episode_seed(8, 0, 0))
    torch.testing.assert_close(obs[:1], single_obs, rtol=0, atol=0)
    rng = np.random.default_rng(2)
    for _ in range(15):
        action = rng.uniform(-1, 1, (4, 4)).astype(np.float32)
        obs, reward, _, _, info = ours.step(torch.from_numpy(action))
        single_obs, single_reward, _, _, single_info = theirs.step(torch.from_numpy(action[:1]))
        torch.testing.assert_close(obs[:1], single_obs, rtol=0, atol=0)
        torch.testing.assert_close(reward[:1], single_reward, rtol=0, atol=1e-6)
        assert set(single_info["stl_signals"]) == set(info["stl_signals"])
        for name, value in single_info["stl_signals"].items():
            np.testing.assert_array_equal(info["stl_signals"][name][:1], value)
    theirs.close()


def test_ignored_terminations_run_episodes_to_full_length(pusher_module: ModuleType) -> None:
    with CpuVectorEnv("PushCube-v1", num_envs=2, num_workers=1, seed=3, ignore_terminations=True,
                      control_mode="pd_ee_delta_pos", max_episode_steps=40) as env:
        _, info = env.reset()
        pushers = Pushers(pusher_module, 2)
        for i in range(2):
            pushers.restart(i, info["reset_stl_signals"])
        ever = torch.zeros(2, dtype=torch.bool)
        for step in range(1, 41):
            _, _, terminated, truncated, info = env.step(pushers.act(info["reset_stl_signals"]))
            ever |= info["success"]
            assert not terminated.any()
            assert ("_final_info" in info) is (step == 40)
            assert bool(truncated.all()) is (step == 40)
        assert ever.all()
        final = info["final_info"]
        assert final["elapsed_steps"].tolist() == [40, 40]
        torch.testing.assert_close(final["episode"]["success_once"], ever)
        torch.testing.assert_close(final["episode"]["success_at_end"], final["success"])


def _roundtrip(state: dict[str, Any]) -> dict[str, Any]:
    """``state`` as a checkpoint file gives it back."""
    handle = io.BytesIO()
    torch.save(state, handle)
    handle.seek(0)
    loaded: dict[str, Any] = torch.load(handle, weights_only=False)
    return loaded


def test_saved_state_continues_episodes_across_auto_resets(grounded: GroundedBank) -> None:
    """A wrapper restored from get_state on a fresh env (other worker count) goes on mid-episode:
    the same observations, rewards, dones, stages and the next episodes' seeds."""

    def make(workers: int) -> STLRewardWrapper:
        env = CpuVectorEnv("PushCube-v1", num_envs=3, num_workers=workers, seed=4,
                           control_mode="pd_ee_delta_pos", max_episode_steps=7, grasp_flag=False)
        return STLRewardWrapper(env, grounded, "stl+native")

    rng = np.random.default_rng(9)
    actions = torch.from_numpy(rng.uniform(-1, 1, (14, 3, 4)).astype(np.float32))
    first, second = make(1), make(2)
    try:
        first.reset(seed=21)
        for t in range(5):
            first.step(actions[t])
        state = _roundtrip(first.get_state())
        assert [row["elapsed_steps"] for row in state["env"]["envs"]] == [5, 5, 5]
        assert state["reward"]["age"].tolist() == [5, 5, 5]
        second.reset(seed=99)
        second.step(actions[0])
        second.set_state(state)
        resets = 0
        for t in range(5, 14):
            want, got = first.step(actions[t]), second.step(actions[t])
            for index in (0, 1):  # obs, reward
                torch.testing.assert_close(got[index], want[index], rtol=1e-4, atol=1e-4)
            for index in (2, 3):  # terminated, truncated
                assert torch.equal(got[index], want[index])
            assert torch.equal(got[4]["stl"]["stage"], want[4]["stl"]["stage"])
            torch.testing.assert_close(got[4]["episode"]["return"], want[4]["episode"]["return"],
                                       rtol=1e-4, atol=1e-4)
            if "_final_info" in want[4]:
                resets += 1
                # the new episode starts from the same seeded reset state in both
                torch.testing.assert_close(got[0], want[0], rtol=0, atol=0)
        assert resets == 2
        with pytest.raises(ValueError, match="saved with reward_mode 'stl\\+native'"):
            STLRewardWrapper(second.env, grounded, "stl").set_state(state)
    finally:
        first.close()
        second.close()
    with CpuVectorEnv("PushCube-v1", num_envs=3, num_workers=1, seed=4, max_episode_steps=7,
                      control_mode="pd_joint_delta_pos", grasp_flag=False) as other:
        other.reset()
        with pytest.raises(ValueError, match="'control_mode': 'pd_ee_delta_pos'"):
            other.set_state(state["env"])
