"""ManiSkill3 CPU environments vectorised over processes, with ManiSkill's vector-env interface.

ManiSkill runs one env per CPU PhysX scene (``num_envs > 1`` needs GPU simulation, unavailable
here), while the paper trains PushCube with 2048 parallel envs and the other tasks with 1024
(appendix "Hyperparameters"). :class:`CpuVectorEnv` keeps that batch: ``num_workers`` processes,
each stepping its share of single CPU envs in turn, behind the interface of ManiSkill's
``ManiSkillVectorEnv`` (torch tensors in and out, SAME-STEP auto-reset of done envs with
``final_observation`` / ``final_info`` / ``_final_info``), plus the STL signals of every step
(:mod:`video2stl.maniskill.signals`). :class:`SignalInfoWrapper` adds the same signals to any
ManiSkill env, so the STL reward wrapper also runs over ``ManiSkillVectorEnv`` on GPU sim.

Workers start with the ``forkserver`` method (``spawn`` also works): a forked copy of a parent
that has already started SAPIEN/Vulkan or torch threads is not safe.

Seeding: the ``e``-th episode of global env ``i`` is reset with seed
``SeedSequence(base_seed, spawn_key=(i, e))``, so episodes do not depend on how envs are spread
over workers; ``reset(seed=s)`` restarts every env at episode 0 of base seed ``s``.
"""

from __future__ import annotations

import multiprocessing as mp
import traceback
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any, Self

import gymnasium as gym
import numpy as np
import numpy.typing as npt
import torch

from video2stl.maniskill.signals import signals_from_env
from video2stl.maniskill.tasks import (
    CONTROL_MODE,
    NATIVE_REWARD_MODE,
    OBS_MODE,
    SIM_BACKEND,
    TaskSpec,
    task_spec,
)

DEFAULT_START_METHOD = "forkserver"
SEED_MASK = 0x7FFFFFFF
"""Episode seeds are kept below 2**31 (ManiSkill seeds numpy RandomState and torch with them)."""

FloatArray = npt.NDArray[np.float64]
Batch = dict[str, Any]
_OWN_INFO = ("success", "elapsed_steps")
"""Info keys CpuVectorEnv returns itself; every other per-env ManiSkill info tensor is passed on."""


def episode_seed(base_seed: int, env_index: int, episode: int) -> int:
    """The reset seed of episode ``episode`` of global env ``env_index`` under ``base_seed``."""
    sequence = np.random.SeedSequence(entropy=base_seed, spawn_key=(env_index, episode))
    return int(sequence.generate_state(1, dtype=np.uint32)[0]) & SEED_MASK


@dataclass(frozen=True)
class EnvConfig:
    """What a worker needs to build its envs (picklable)."""

    env_id: str
    max_episode_steps: int
    ignore_terminations: bool
    control_mode: str = CONTROL_MODE
    obs_mode: str = OBS_MODE
    reward_mode: str = NATIVE_REWARD_MODE
    record_video_dir: str | None = None
    grasp_flag: bool = True
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)


def make_single_env(config: EnvConfig, record_video: bool = False) -> Any:
    """One CPU ManiSkill env (``num_envs=1``), optionally recording videos of its episodes."""
    import mani_skill.envs  # noqa: F401  (registers the tasks with gymnasium)

    env = gym.make(
        config.env_id, num_envs=1, obs_mode=config.obs_mode, control_mode=config.control_mode,
        sim_backend=SIM_BACKEND, reward_mode=config.reward_mode,
        max_episode_steps=config.max_episode_steps,
        render_mode="rgb_array" if record_video else None, **dict(config.env_kwargs),
    )  # fmt: skip
    if record_video:
        from mani_skill.utils.wrappers import RecordEpisode

        if config.record_video_dir is None:
            raise ValueError("record_video needs EnvConfig.record_video_dir")
        base: Any = env.unwrapped
        env = RecordEpisode(env, output_dir=config.record_video_dir, save_trajectory=False,
                            save_video=True, max_steps_per_video=config.max_episode_steps,
                            video_fps=int(base.control_freq))
    return env


def _host(value: Any) -> Any:
    """A torch tensor or array as a numpy copy (ManiSkill reuses some info tensors in place, e.g.
    ``elapsed_steps``, which its reset sets to 0)."""
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().numpy().copy()
    return np.array(value)


class _WorkerEnvs:
    """The envs one worker steps in turn (runs inside the worker process)."""

    def __init__(self, config: EnvConfig, env_indices: Sequence[int]) -> None:
        self.config = config
        self.indices = list(env_indices)
        record = config.record_video_dir is not None
        self.envs = [make_single_env(config, record_video=record and i == 0) for i in self.indices]
        self.base_seed = 0
        self.episodes = [0] * len(self.envs)

    def spaces(self) -> tuple[Any, Any]:
        env = self.envs[0]
        return env.unwrapped.single_observation_space, env.unwrapped.single_action_space

    def _signals(self, env: Any, info: Mapping[str, Any]) -> dict[str, FloatArray]:
        return signals_from_env(self.config.env_id, env, info, grasp=self.config.grasp_flag)

    def _reset_one(self, j: int) -> tuple[Any, Mapping[str, Any]]:
        seed = episode_seed(self.base_seed, self.indices[j], self.episodes[j])
        return self.envs[j].reset(seed=seed)  # type: ignore[no-any-return]

    def _stack(self, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
        return {name: np.concatenate([r[name] for r in rows]) for name in rows[0]}

    def reset(self, base_seed: int | None) -> Batch:
        if base_seed is None:
            self.episodes = [e + 1 for e in self.episodes]
        else:
            self.base_seed, self.episodes = base_seed, [0] * len(self.envs)
        obs, signals, success = [], [], []
        for j in range(len(self.envs)):
            o, info = self._reset_one(j)
            obs.append(_host(o))
            signals.append(self._signals(self.envs[j], info))
            success.append(_host(info["success"]))
        return {"obs": np.concatenate(obs), "stl_signals": self._stack(signals),
                "success": np.concatenate(success)}

    def step(self, actions: npt.NDArray[np.float32]) -> Batch:
        rows: dict[str, list[Any]] = {k: [] for k in (
            "obs", "final_obs", "reward", "terminated", "truncated", "success", "elapsed_steps",
            "done")}
        signals, reset_signals, extras = [], [], []
        for j, env in enumerate(self.envs):
            obs, reward, terminated, truncated, info = env.step(actions[j])
            step_signals = self._signals(env, info)
            terminated = _host(terminated).reshape(1).astype(bool)
            if self.config.ignore_terminations:
                terminated = np.zeros(1, dtype=bool)
            truncated = _host(truncated).reshape(1).astype(bool)
            done = bool(terminated[0] or truncated[0])
            rows["final_obs"].append(_host(obs))
            rows["reward"].append(_host(reward).reshape(1))
            rows["terminated"].append(terminated)
            rows["truncated"].append(truncated)
            rows["success"].append(_host(info["success"]).reshape(1))
            rows["elapsed_steps"].append(_host(info["elapsed_steps"]).reshape(1))
            rows["done"].append(np.array([done]))
            extras.append({k: _host(v).reshape(1) for k, v in info.items()
                           if isinstance(v, torch.Tensor) and k not in _OWN_INFO})
            signals.append(step_signals)
            if done:
                self.episodes[j] += 1
                obs, info = self._reset_one(j)
                reset_signals.append(self._signals(env, info))
            else:
                reset_signals.append(step_signals)
            rows["obs"].append(_host(obs))
        batch: Batch = {name: np.concatenate(values) for name, values in rows.items()}
        batch["stl_signals"] = self._stack(signals)
        batch["reset_stl_signals"] = self._stack(reset_signals)
        batch["extras"] = self._stack(extras) if extras[0] else {}
        return batch

    def get_state(self) -> list[dict[str, Any]]:
        """Per env: the simulator state (ManiSkill's ``get_state_dict``: actor and articulation
        states, the controller's where it has one), the step count and the episode number."""
        rows = []
        for env, episode in zip(self.envs, self.episodes, strict=True):
            base = env.unwrapped
            rows.append({"sim": _tree(base.get_state_dict(), _host),
                         "elapsed_steps": int(_host(base.elapsed_steps).reshape(-1)[0]),
                         "episode": episode})
        return rows

    def set_state(self, base_seed: int, rows: Sequence[Mapping[str, Any]]) -> None:
        if len(rows) != len(self.envs):
            raise ValueError(f"a worker with {len(self.envs)} envs got {len(rows)} env states")
        for j, (env, row) in enumerate(zip(self.envs, rows, strict=True)):
            base = env.unwrapped
            sim = _tree(row["sim"], torch.as_tensor)
            own = base.get_state_dict()
            for kind in ("actors", "articulations"):
                if set(sim.get(kind, {})) != set(own.get(kind, {})):
                    raise ValueError(f"env {self.indices[j]}: saved {kind} "
                                     f"{sorted(sim.get(kind, {}))} differ from this env's "
                                     f"{sorted(own.get(kind, {}))}")
            base.set_state_dict(sim)
            if "controller" in sim:
                base.agent.set_controller_state(sim["controller"])
            # ManiSkill keeps the step count only in this tensor (its TimeLimitWrapper reads it)
            base._elapsed_steps[:] = int(row["elapsed_steps"])
            self.episodes[j] = int(row["episode"])
        self.base_seed = base_seed

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _tree(value: Any, leaf: Any) -> Any:
    """``value``'s nested dicts with ``leaf`` applied to every other entry."""
    if isinstance(value, Mapping):
        return {key: _tree(item, leaf) for key, item in value.items()}
    return leaf(value)


def _worker_main(connection: Connection, config: EnvConfig, env_indices: list[int]) -> None:
    """Worker loop: build the envs, then answer ``reset`` / ``step`` / ``close`` commands.

    A closed pipe means the parent is gone (killed, or it crashed): the worker then returns at
    once, without closing its envs one by one (for thousands of ManiSkill envs that takes
    minutes of a core, and the process's exit frees them anyway).
    """
    torch.set_num_threads(1)
    envs: _WorkerEnvs | None = None
    parent_gone = False
    try:
        envs = _WorkerEnvs(config, env_indices)
        connection.send(("ok", envs.spaces()))
        while True:
            command, payload = connection.recv()
            if command == "reset":
                connection.send(("ok", envs.reset(payload)))
            elif command == "step":
                connection.send(("ok", envs.step(payload)))
            elif command == "get_state":
                connection.send(("ok", envs.get_state()))
            elif command == "set_state":
                envs.set_state(*payload)
                connection.send(("ok", None))
            elif command == "close":
                break
            else:
                raise ValueError(f"unknown worker command {command!r}")
    except (EOFError, BrokenPipeError, ConnectionResetError):
        parent_gone = True
    except KeyboardInterrupt:
        pass
    except Exception:  # noqa: BLE001 (the parent re-raises it with this traceback)
        try:
            connection.send(("error", traceback.format_exc()))
        except (BrokenPipeError, ConnectionResetError):
            parent_gone = True
    finally:
        if envs is not None and not parent_gone:
            envs.close()
        connection.close()


def _split(num_envs: int, num_workers: int) -> list[list[int]]:
    """Contiguous blocks of global env indices, as equal as possible, one per worker."""
    return [block.tolist() for block in np.array_split(np.arange(num_envs), num_workers)]


class CpuVectorEnv:
    """``num_envs`` single CPU ManiSkill envs of ``task`` stepped by ``num_workers`` processes.

    Args:
        task: a :class:`TaskSpec`, env id or bank name.
        num_envs: total envs; worker ``w`` steps a contiguous block of them in turn.
        num_workers: processes (at most ``num_envs``).
        seed: base seed of the first ``reset()`` (see the module docs).
        ignore_terminations: never end an episode on success (evaluation: full-length
            episodes); ``terminated`` is then always false, as in ``ManiSkillVectorEnv``.
        record_video_dir: record every episode of global env 0 as a video there.
        device: where the returned tensors live.
        max_episode_steps: episode length (default: ManiSkill's registered one, ``TaskSpec``).
        control_mode, reward_mode, env_kwargs: passed to ``gym.make``; the native reward is
            ManiSkill's ``normalized_dense``.
        grasp_flag: compute ``grasped`` where ManiSkill's ``evaluate`` does not (False skips
            the CPU contact query, ~45 % of a PushCube step, for banks that never read it).
        start_method: multiprocessing start method (``forkserver`` or ``spawn``).

    ``reset(seed=None) -> (obs [N, obs_dim] float32, info)`` and
    ``step(actions [N, act_dim]) -> (obs, reward, terminated, truncated, info)``. Done envs are
    reset in the same step: their ``obs`` rows are the new episode's first observation and
    ``info["final_observation"]`` / ``info["final_info"]`` hold the pre-reset observation and
    infos, ``info["_final_info"]`` the done mask. ``info["success"]`` (ManiSkill's success of the
    post-action state), ``info["elapsed_steps"]`` and ``info["stl_signals"]`` (name ->
    ``[N, ...]`` float64 numpy) describe the post-action, pre-reset state;
    ``info["reset_stl_signals"]`` the state each ``obs`` row shows. ``info["episode"]`` holds
    ManiSkill's episode metrics (return, length, success_once, success_at_end when terminations
    are ignored) up to this step.

    :meth:`get_state` / :meth:`set_state` save and restore every env mid-episode (simulator
    state, step count, episode number and metrics) for training checkpoints; a restored env may
    have another number of workers.
    """

    def __init__(
        self,
        task: str | TaskSpec,
        num_envs: int,
        num_workers: int,
        seed: int = 0,
        *,
        ignore_terminations: bool = False,
        record_video_dir: str | Path | None = None,
        device: str | torch.device = "cpu",
        max_episode_steps: int | None = None,
        control_mode: str = CONTROL_MODE,
        reward_mode: str = NATIVE_REWARD_MODE,
        env_kwargs: Mapping[str, Any] | None = None,
        start_method: str = DEFAULT_START_METHOD,
        grasp_flag: bool = True,
    ) -> None:
        self.task = task_spec(task)
        for name, value in (("num_envs", num_envs), ("num_workers", num_workers)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        if num_workers > num_envs:
            raise ValueError(f"num_workers ({num_workers}) must not exceed num_envs ({num_envs})")
        self._seed = _check_seed(seed)
        self.num_envs = num_envs
        self.num_workers = num_workers
        self.device = torch.device(device)
        self.ignore_terminations = ignore_terminations
        self.config = EnvConfig(
            env_id=self.task.env_id,
            max_episode_steps=max_episode_steps or self.task.max_episode_steps,
            ignore_terminations=ignore_terminations, control_mode=control_mode,
            reward_mode=reward_mode,
            record_video_dir=None if record_video_dir is None else str(record_video_dir),
            grasp_flag=grasp_flag, env_kwargs=dict(env_kwargs or {}),
        )  # fmt: skip
        self.max_episode_steps = self.config.max_episode_steps
        context: Any = mp.get_context(start_method)
        self._connections: list[Connection] = []
        self._processes: list[Any] = []
        self._closed = False
        for w, indices in enumerate(_split(num_envs, num_workers)):
            parent, child = context.Pipe()
            process = context.Process(target=_worker_main, args=(child, self.config, indices),
                                      name=f"maniskill-{self.task.env_id}-{w}", daemon=True)
            process.start()
            child.close()
            self._connections.append(parent)
            self._processes.append(process)
        spaces = self._gather()
        self.single_observation_space, self.single_action_space = spaces[0]
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space,
                                                              num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self.metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}
        self._started = False
        self._base_seed = self._seed
        self._returns = torch.zeros(num_envs, dtype=torch.float32)
        self._lengths = torch.zeros(num_envs, dtype=torch.int32)
        self._success_once = torch.zeros(num_envs, dtype=torch.bool)

    def _gather(self) -> list[Any]:
        results = []
        for w, connection in enumerate(self._connections):
            try:
                status, payload = connection.recv()
            except EOFError as exc:
                code = self._processes[w].exitcode
                self.close()
                raise RuntimeError(f"ManiSkill worker {w} died (exit code {code})") from exc
            if status == "error":
                self.close()
                raise RuntimeError(f"ManiSkill worker {w} failed:\n{payload}")
            results.append(payload)
        return results

    def _tensor(self, array: npt.ArrayLike, dtype: torch.dtype) -> torch.Tensor:
        return torch.as_tensor(np.asarray(array)).to(device=self.device, dtype=dtype)

    def _signals(self, batches: list[Batch], key: str) -> dict[str, FloatArray]:
        return {name: np.concatenate([b[key][name] for b in batches]) for name in batches[0][key]}

    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[torch.Tensor, dict[str, Any]]:
        """Reset every env (with base seed ``seed``; None continues each env's seed stream)."""
        if options:
            raise ValueError(f"CpuVectorEnv.reset supports no options, got {sorted(options)}")
        self._check_open()
        base = None if seed is None else _check_seed(seed)
        if base is None and not self._started:
            base = self._seed
        self._started = True
        if base is not None:
            self._base_seed = base
        for connection in self._connections:
            connection.send(("reset", base))
        batches = self._gather()
        self._returns.zero_()
        self._lengths.zero_()
        self._success_once.zero_()
        signals = self._signals(batches, "stl_signals")
        info = {
            "success": self._tensor(np.concatenate([b["success"] for b in batches]), torch.bool),
            "elapsed_steps": torch.zeros(self.num_envs, dtype=torch.int32, device=self.device),
            "stl_signals": signals,
            "reset_stl_signals": signals,
        }
        obs = self._tensor(np.concatenate([b["obs"] for b in batches]), torch.float32)
        return obs, info

    def step(
        self, actions: torch.Tensor | npt.ArrayLike
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict[str, Any]]:
        """Step every env once; done envs are reset in the same step (see the class docs)."""
        self._check_open()
        if not self._started:
            raise RuntimeError("call reset() before step()")
        array = _host(actions).astype(np.float32, copy=False)
        expected = (self.num_envs, *self.single_action_space.shape)
        if array.shape != expected:
            raise ValueError(f"actions must have shape {expected}, got {tuple(array.shape)}")
        blocks = _split(self.num_envs, self.num_workers)
        for connection, block in zip(self._connections, blocks, strict=True):
            connection.send(("step", array[block[0] : block[-1] + 1]))
        batches = self._gather()

        def column(name: str) -> npt.NDArray[Any]:
            return np.concatenate([b[name] for b in batches])

        obs = self._tensor(column("obs"), torch.float32)
        reward = self._tensor(column("reward"), torch.float32)
        terminated = self._tensor(column("terminated"), torch.bool)
        truncated = self._tensor(column("truncated"), torch.bool)
        success = self._tensor(column("success"), torch.bool)
        elapsed = self._tensor(column("elapsed_steps"), torch.int32)
        done = column("done").astype(bool)
        self._returns += reward.cpu()
        self._lengths += 1
        self._success_once |= success.cpu()
        episode = {
            "return": self._returns.clone().to(self.device),
            "episode_len": self._lengths.clone().to(self.device),
            "success_once": self._success_once.clone().to(self.device),
        }
        episode["reward"] = episode["return"] / episode["episode_len"]
        if self.ignore_terminations:
            episode["success_at_end"] = success.clone()
        signals = self._signals(batches, "stl_signals")
        info: dict[str, Any] = {"success": success, "elapsed_steps": elapsed,
                                "stl_signals": signals,
                                "reset_stl_signals": self._signals(batches, "reset_stl_signals"),
                                "episode": episode}
        extras = {name: self._tensor(np.concatenate([b["extras"][name] for b in batches]),
                                     _torch_dtype(batches[0]["extras"][name]))
                  for name in batches[0]["extras"]}
        info.update(extras)
        if done.any():
            mask = torch.as_tensor(done, device=self.device)
            info["final_observation"] = self._tensor(column("final_obs"), torch.float32)
            info["final_info"] = {"success": success.clone(), "elapsed_steps": elapsed.clone(),
                                  "stl_signals": signals, "episode": dict(episode), **extras}
            info["_final_info"] = mask
            info["_final_observation"] = mask
            info["_elapsed_steps"] = mask
            cpu_done = torch.as_tensor(done)
            self._returns[cpu_done] = 0.0
            self._lengths[cpu_done] = 0
            self._success_once[cpu_done] = False
        return obs, reward, terminated, truncated, info

    def get_state(self) -> dict[str, Any]:
        """Everything the next :meth:`step` depends on, as plain numpy arrays and numbers (for a
        checkpoint): per env the simulator state, step count and episode number (so later
        episodes get the same seeds), the base seed, and the episode metrics so far."""
        self._check_open()
        if not self._started:
            raise RuntimeError("call reset() before get_state()")
        for connection in self._connections:
            connection.send(("get_state", None))
        envs = [row for rows in self._gather() for row in rows]
        return {"config": _config_key(self.config), "num_envs": self.num_envs,
                "base_seed": self._base_seed, "envs": envs,
                "returns": self._returns.numpy().copy(), "lengths": self._lengths.numpy().copy(),
                "success_once": self._success_once.numpy().copy()}

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Continue from :meth:`get_state` of an env of the same task, size and settings (the
        number of workers may differ). The caller keeps the observations it last got."""
        self._check_open()
        if state["config"] != _config_key(self.config) or state["num_envs"] != self.num_envs:
            raise ValueError(f"the env state was saved for {state['num_envs']} envs with "
                             f"{state['config']}, this env has {self.num_envs} with "
                             f"{_config_key(self.config)}")
        envs = list(state["envs"])
        if len(envs) != self.num_envs:
            raise ValueError(f"the env state holds {len(envs)} envs, expected {self.num_envs}")
        base_seed = _check_seed(int(state["base_seed"]))
        blocks = _split(self.num_envs, self.num_workers)
        for connection, block in zip(self._connections, blocks, strict=True):
            connection.send(("set_state", (base_seed, envs[block[0] : block[-1] + 1])))
        self._gather()
        self._base_seed, self._started = base_seed, True
        self._returns = torch.as_tensor(np.array(state["returns"], dtype=np.float32))
        self._lengths = torch.as_tensor(np.array(state["lengths"], dtype=np.int32))
        self._success_once = torch.as_tensor(np.array(state["success_once"], dtype=np.bool_))

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the CpuVectorEnv is closed")

    def close(self) -> None:
        """Stop the workers (idempotent)."""
        if self._closed:
            return
        self._closed = True
        for connection in self._connections:
            try:
                connection.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for process in self._processes:
            process.join(timeout=10)
            if process.is_alive():
                process.terminate()
                process.join(timeout=5)
        for connection in self._connections:
            connection.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _config_key(config: EnvConfig) -> dict[str, Any]:
    """The settings an env state belongs to (recording and the grasp flag aside)."""
    return {"env_id": config.env_id, "max_episode_steps": config.max_episode_steps,
            "ignore_terminations": config.ignore_terminations,
            "control_mode": config.control_mode, "obs_mode": config.obs_mode,
            "reward_mode": config.reward_mode, "env_kwargs": dict(config.env_kwargs)}


def _torch_dtype(array: npt.NDArray[Any]) -> torch.dtype:
    return torch.bool if array.dtype == np.bool_ else torch.float32


def _check_seed(seed: int) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, got {seed!r}")
    return int(seed)


class SignalInfoWrapper(gym.Wrapper[Any, Any, Any, Any]):
    """Adds ``info["stl_signals"]`` (:func:`signals_from_env`) to ``reset`` and ``step`` of any
    ManiSkill env, CPU or GPU sim; put it under ``ManiSkillVectorEnv`` so that ``final_info``
    carries the pre-reset signals of done envs. ``grasp_flag`` as in :class:`CpuVectorEnv`."""

    def __init__(
        self, env: Any, task: str | TaskSpec | None = None, *, grasp_flag: bool = True
    ) -> None:
        super().__init__(env)
        self.task = task_spec(task if task is not None else env.unwrapped.spec.id)
        self.grasp_flag = grasp_flag

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        info["stl_signals"] = signals_from_env(self.task, self.env, info, grasp=self.grasp_flag)
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["stl_signals"] = signals_from_env(self.task, self.env, info, grasp=self.grasp_flag)
        return obs, reward, terminated, truncated, info
