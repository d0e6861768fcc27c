"""The PPO training loop on a ManiSkill vector env (paper Sec. 5.2, appendix "Hyperparameters").

One update collects ``num_envs x num_steps`` transitions (the paper's per-update batch: 2048 x 20
for PushCube, 1024 x 50 for the others) and runs :func:`video2stl.maniskill.ppo.ppo_update`;
``total_steps // (num_envs * num_steps)`` updates are run, as ManiSkill's baseline counts them.
The envs auto-reset done episodes on the same step (partial resets); by default every ended
episode, truncated or terminated by success, is bootstrapped from the value of its pre-reset
``final_observation``, as ManiSkill's PPO baseline (which the paper trains with) does
(``bootstrap_at_done="truncated"`` bootstraps only time-limit truncations).

A run lives in one directory: ``checkpoint.pt`` (written atomically after every update),
``progress.csv`` and TensorBoard events under ``tb/`` (one row / one set of scalars per update),
and ``policy.pt`` (the final weights). ``max_wall_seconds`` ends a run cleanly before the next
update would cross the limit; :func:`train` with ``resume=`` continues from the checkpoint:
policy, optimiser, both generators, the current observations, episode trackers, global step and
— where the env provides ``get_state`` / ``set_state`` — the simulator and reward-monitor state,
so the resumed run computes the same next update as an uninterrupted one.
"""

from __future__ import annotations

import csv
import io
import os
import platform
import shlex
import subprocess
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from video2stl.maniskill.ppo import (
    Agent,
    PPOConfig,
    RolloutBuffer,
    UpdateStats,
    make_optimizer,
    ppo_update,
)
from video2stl.spec.atomic_io import open_atomic, write_text_atomic

CHECKPOINT_VERSION = 1
CHECKPOINT_NAME = "checkpoint.pt"
POLICY_NAME = "policy.pt"
PROGRESS_NAME = "progress.csv"
REWARD_MODES = ("native", "stl", "stl+native")
BOOTSTRAP_MODES = ("truncated", "always")
"""Which ended episodes get ``V(final_observation)`` as their next value: only truncated ones
(a terminated episode has none), or every one (ManiSkill's PPO baseline bootstraps at every
done, success terminations included)."""


class VectorEnv(Protocol):
    """The ``ManiSkillVectorEnv`` interface the loop needs (docs: team MANISKILL.md)."""

    num_envs: int
    single_observation_space: Any
    single_action_space: Any

    def reset(self, *, seed: int | None = None) -> tuple[torch.Tensor, dict[str, Any]]: ...

    def step(self, actions: torch.Tensor) -> tuple[
        torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict[str, Any]]: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class TrainConfig:
    """One training run. ``num_envs`` / ``num_steps`` / ``total_steps`` default per task."""

    task: str
    reward_mode: str
    num_envs: int
    num_steps: int
    total_steps: int
    seed: int = 1
    num_workers: int = 1
    bank_path: str | None = None
    method: str = "native"
    bootstrap_at_done: str = "always"
    ppo: PPOConfig = field(default_factory=PPOConfig)

    def __post_init__(self) -> None:
        if self.reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode must be one of {REWARD_MODES}, got {self.reward_mode!r}")
        if self.bootstrap_at_done not in BOOTSTRAP_MODES:
            raise ValueError(f"bootstrap_at_done must be one of {BOOTSTRAP_MODES}, got "
                             f"{self.bootstrap_at_done!r}")
        if self.reward_mode != "native" and self.bank_path is None:
            raise ValueError(f"reward_mode {self.reward_mode!r} needs a grounded bank (bank_path)")
        for name in ("num_envs", "num_steps", "num_workers"):
            if getattr(self, name) < 1:
                raise ValueError(f"TrainConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.num_envs % self.num_workers != 0:
            raise ValueError(f"num_envs ({self.num_envs}) must be a multiple of num_workers "
                             f"({self.num_workers})")
        if self.total_steps < self.batch_size:
            raise ValueError(f"total_steps ({self.total_steps}) is below one update's batch "
                             f"num_envs x num_steps = {self.batch_size}")
        if self.batch_size < 2 * self.ppo.num_minibatches:
            raise ValueError(f"batch num_envs x num_steps = {self.batch_size} gives minibatches "
                             f"of fewer than 2 samples with {self.ppo.num_minibatches} "
                             f"minibatches (the advantage normalisation needs 2)")

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.num_steps

    @property
    def num_updates(self) -> int:
        return self.total_steps // self.batch_size

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["ppo"] = self.ppo.to_dict()
        return out

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> TrainConfig:
        values = dict(data)
        values["ppo"] = PPOConfig(**values["ppo"])
        return TrainConfig(**values)


@dataclass
class EpisodeTracker:
    """Per-env running return, length and success-once of the episodes in progress."""

    returns: torch.Tensor
    lengths: torch.Tensor
    ever_success: torch.Tensor

    @staticmethod
    def zeros(num_envs: int) -> EpisodeTracker:
        return EpisodeTracker(torch.zeros(num_envs, dtype=torch.float64),
                              torch.zeros(num_envs, dtype=torch.int64),
                              torch.zeros(num_envs, dtype=torch.bool))


def step_success(info: Mapping[str, Any], done: torch.Tensor) -> torch.Tensor:
    """ManiSkill's success of each env's post-action state ``[N]`` bool.

    For envs that auto-reset on this step the pre-reset value is read from
    ``info["final_info"]["success"]`` where the env reports it there (``ManiSkillVectorEnv``
    replaces ``info`` by the reset's info); otherwise ``info["success"]`` is used as is.
    """
    if "success" not in info:
        raise KeyError("the vector env's info has no 'success' entry (ManiSkill's success flag)")
    success = torch.as_tensor(info["success"]).to(torch.bool).cpu().clone()
    final = info.get("final_info")
    if isinstance(final, Mapping) and "success" in final and bool(done.any()):
        mask = done.cpu()
        success[mask] = torch.as_tensor(final["success"]).to(torch.bool).cpu()[mask]
    return success


def reward_seconds(env: object) -> float:
    """Seconds the STL reward wrapper spent computing rewards so far (its ``stl_seconds``; 0 for
    the native env)."""
    return float(getattr(env, "stl_seconds", 0.0))


def git_commit() -> str:
    """The commit the code runs at: ``$VIDEO2STL_GIT_COMMIT`` where set (a machine that has the
    files but not the repository), else ``git rev-parse HEAD`` in this package's directory, then
    in the working directory; ``unknown`` if none answers."""
    given = os.environ.get("VIDEO2STL_GIT_COMMIT")
    if given:
        return given
    for where in (Path(__file__).resolve().parent, Path.cwd()):
        try:
            out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=where, capture_output=True,
                                 text=True, check=True, timeout=10)
        except (OSError, subprocess.SubprocessError):
            continue
        return out.stdout.strip()
    return "unknown"


def machine_description(device: torch.device) -> str:
    """CPU count, platform and accelerator, for results files."""
    text = f"{platform.node()} {platform.machine()} {os.cpu_count()} CPUs, Python " \
           f"{platform.python_version()}, torch {torch.__version__}"
    if device.type == "cuda":
        text += f", {torch.cuda.get_device_name(device)}"
    return text


def save_torch_atomic(path: Path, payload: Mapping[str, Any]) -> Path:
    """``torch.save`` to a temporary file next to ``path``, then ``os.replace`` over it."""
    with open_atomic(path) as handle:
        torch.save(dict(payload), handle)
    return path


def _tb_writer(directory: Path) -> Any:
    """A TensorBoard writer: tensorboardX (the ``maniskill`` extra), else torch's own."""
    try:
        from tensorboardX import SummaryWriter
    except ImportError:
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError as exc:
            raise ImportError("TensorBoard logs need tensorboardX (pip install tensorboardX) "
                              "or tensorboard") from exc
    return SummaryWriter(str(directory))


PROGRESS_FIELDS = (
    "update", "global_step", "wall_seconds", "env_steps_per_second", "reward_share",
    "episodes", "episode_return", "episode_length", "success_once", "success_at_end",
    "policy_loss", "value_loss", "entropy", "approx_kl", "clipfrac", "explained_variance",
    "epochs_run", "stl_local", "stl_progress",
)


def write_progress(path: Path, rows: list[dict[str, Any]]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=PROGRESS_FIELDS)
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(path, buffer.getvalue())


def read_progress(path: Path) -> list[dict[str, float]]:
    """The rows of a ``progress.csv`` as floats (empty cells become NaN)."""
    with open(path, newline="", encoding="utf-8") as handle:
        return [{k: float(v) if v != "" else float("nan") for k, v in row.items()}
                for row in csv.DictReader(handle)]


@dataclass
class TrainResult:
    """What :func:`train` leaves behind."""

    run_dir: Path
    checkpoint: Path
    policy: Path | None
    global_step: int
    updates_done: int
    finished: bool
    wall_seconds: float
    env_state_restored: bool


EnvFactory = Callable[[TrainConfig, torch.device], VectorEnv]


def echo(line: str) -> None:
    """Print a progress line at once (also when stdout is a pipe or a file)."""
    print(line, flush=True)


class Trainer:
    """Holds the learner state of one run; :meth:`run` executes updates."""

    def __init__(self, config: TrainConfig, env: VectorEnv, device: torch.device,
                 run_dir: Path) -> None:
        self.config = config
        self.env = env
        self.device = device
        self.run_dir = run_dir
        obs_dim = int(np.prod(env.single_observation_space.shape))
        act_dim = int(np.prod(env.single_action_space.shape))
        torch.manual_seed(config.seed)
        self.agent = Agent(obs_dim, act_dim).to(device)
        self.agent.eval()
        self.optimizer = make_optimizer(self.agent, config.ppo)
        self.action_generator = torch.Generator(device=device)
        self.action_generator.manual_seed(config.seed)
        self.shuffle_generator = torch.Generator()
        self.shuffle_generator.manual_seed(config.seed + 1)
        self.buffer = RolloutBuffer(config.num_steps, config.num_envs, obs_dim, act_dim, device)
        low = np.asarray(env.single_action_space.low, dtype=np.float32)
        high = np.asarray(env.single_action_space.high, dtype=np.float32)
        self.action_low = torch.as_tensor(low, device=device)
        self.action_high = torch.as_tensor(high, device=device)
        self.global_step = 0
        self.updates_done = 0
        self.wall_seconds = 0.0
        self.env_seconds = 0.0
        self.reward_seconds_base = 0.0
        self.episodes = EpisodeTracker.zeros(config.num_envs)
        self.progress: list[dict[str, Any]] = []
        self.env_state_restored = False
        self.env_restarts = 0
        self.git_commit = git_commit()
        obs, _ = env.reset(seed=config.seed)
        self.obs = obs.to(device=device, dtype=torch.float32)

    # -- checkpoint -------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        get_state = getattr(self.env, "get_state", None)
        return {
            "version": CHECKPOINT_VERSION,
            "config": self.config.to_dict(),
            "agent": self.agent.state_dict(),
            "obs_dim": self.agent.obs_dim,
            "act_dim": self.agent.act_dim,
            "optimizer": self.optimizer.state_dict(),
            "action_generator": self.action_generator.get_state(),
            "shuffle_generator": self.shuffle_generator.get_state(),
            "obs": self.obs.cpu(),
            "episodes": asdict(self.episodes),
            "global_step": self.global_step,
            "updates_done": self.updates_done,
            "wall_seconds": self.wall_seconds,
            "env_seconds": self.env_seconds,
            "reward_seconds": self.reward_seconds_base + reward_seconds(self.env),
            "progress": list(self.progress),
            "env_state": get_state() if callable(get_state) else None,
            "env_restarts": self.env_restarts,
            "git_commit": self.git_commit,
        }

    def _restore_action_generator(self, saved: torch.Tensor) -> None:
        """The action-noise generator from a checkpoint. A generator's state is specific to its
        device type (CUDA's is 16 bytes, the CPU's 5056): a run that moves between a GPU and a
        CPU machine re-seeds it from the seed and the update count instead, so its action noise
        from here on differs from that of a run that stayed on one device type."""
        if saved.numel() == self.action_generator.get_state().numel():
            self.action_generator.set_state(saved)
            return
        self.action_generator.manual_seed(self.config.seed * 1_000_003 + self.updates_done)
        echo(f"resume: the checkpoint's action-noise generator is of another device type than "
             f"{self.action_generator.device.type}; re-seeded at update {self.updates_done}")

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        if state.get("version") != CHECKPOINT_VERSION:
            raise ValueError(f"checkpoint version {state.get('version')!r} is not "
                             f"{CHECKPOINT_VERSION}")
        saved = TrainConfig.from_dict(state["config"])
        same = replace(saved, total_steps=self.config.total_steps,
                       num_workers=self.config.num_workers)
        if same != self.config:
            raise ValueError(f"the checkpoint was written by a different run configuration: "
                             f"{saved} vs {self.config} (only total_steps and num_workers may "
                             f"change)")
        self.agent.load_state_dict(state["agent"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.shuffle_generator.set_state(state["shuffle_generator"])
        self.global_step = int(state["global_step"])
        self.updates_done = int(state["updates_done"])
        self._restore_action_generator(state["action_generator"])
        self.wall_seconds = float(state["wall_seconds"])
        self.env_seconds = float(state["env_seconds"])
        self.reward_seconds_base = float(state["reward_seconds"]) - reward_seconds(self.env)
        self.progress = list(state["progress"])
        self.env_restarts = int(state["env_restarts"])
        set_state = getattr(self.env, "set_state", None)
        if self.updates_done >= self.config.num_updates:
            return  # a finished run: nothing will be collected, the envs stay as they are
        if state["env_state"] is not None and callable(set_state):
            set_state(state["env_state"])
            self.obs = state["obs"].to(self.device)
            self.episodes = EpisodeTracker(**state["episodes"])
            self.env_state_restored = True
        else:
            seed = self.config.seed + 1_000_003 * self.global_step
            obs, _ = self.env.reset(seed=seed % 2**31)
            self.obs = obs.to(device=self.device, dtype=torch.float32)
            self.episodes = EpisodeTracker.zeros(self.config.num_envs)
            self.env_restarts += 1
            print(f"resume: the env cannot restore its simulator state; episodes restart with "
                  f"reset(seed={seed % 2**31}) at global step {self.global_step}", flush=True)

    def last_update_seconds(self) -> float:
        """Wall time of the latest update (0 before the first)."""
        if not self.progress:
            return 0.0
        previous = self.progress[-2]["wall_seconds"] if len(self.progress) > 1 else 0.0
        return float(self.progress[-1]["wall_seconds"] - previous)

    def save_checkpoint(self) -> Path:
        return save_torch_atomic(self.run_dir / CHECKPOINT_NAME, self.state_dict())

    def save_policy(self) -> Path:
        return save_policy(self.run_dir / POLICY_NAME, self.agent, self.config, self.global_step,
                           wall_seconds=self.wall_seconds, env_restarts=self.env_restarts)

    # -- one update -------------------------------------------------------------------------
    def collect(self) -> dict[str, float]:
        """Fill the rollout buffer; returns episode statistics of the episodes that ended."""
        buffer, env = self.buffer, self.env
        finished_returns: list[float] = []
        finished_lengths: list[int] = []
        finished_once: list[bool] = []
        finished_end: list[bool] = []
        stl_local = stl_progress = 0.0
        stl_rows = 0
        with torch.no_grad():
            for t in range(self.config.num_steps):
                buffer.obs[t] = self.obs
                action, logprob, value = self.agent.sample(self.obs, self.action_generator)
                buffer.actions[t] = action
                buffer.logprobs[t] = logprob
                buffer.values[t] = value
                clipped = torch.clamp(action, self.action_low, self.action_high)
                started = time.perf_counter()
                obs, reward, terminated, truncated, info = env.step(clipped)
                self.env_seconds += time.perf_counter() - started
                terminated = torch.as_tensor(terminated).to(torch.bool).cpu()
                truncated = torch.as_tensor(truncated).to(torch.bool).cpu()
                done = terminated | truncated
                reward = torch.as_tensor(reward).to(device=self.device, dtype=torch.float32)
                buffer.rewards[t] = reward.reshape(-1)
                buffer.dones[t] = done.to(self.device, torch.float32)
                buffer.bootstrap[t] = 0.0
                boot = done if self.config.bootstrap_at_done == "always" else \
                    truncated & ~terminated
                if bool(boot.any()):
                    final_obs = torch.as_tensor(info["final_observation"]).to(
                        device=self.device, dtype=torch.float32)
                    rows = boot.to(self.device)
                    buffer.bootstrap[t, rows] = self.agent.value(final_obs[rows])
                if "stl" in info:
                    stl_local += float(torch.as_tensor(info["stl"]["local"]).double().sum())
                    stl_progress += float(torch.as_tensor(info["stl"]["progress"]).double().sum())
                    stl_rows += self.config.num_envs
                success = step_success(info, done)
                tracker = self.episodes
                tracker.returns += reward.cpu().double()
                tracker.lengths += 1
                tracker.ever_success |= success
                if bool(done.any()):
                    finished_returns += tracker.returns[done].tolist()
                    finished_lengths += tracker.lengths[done].tolist()
                    finished_once += tracker.ever_success[done].tolist()
                    finished_end += success[done].tolist()
                    tracker.returns[done] = 0.0
                    tracker.lengths[done] = 0
                    tracker.ever_success[done] = False
                self.obs = obs.to(device=self.device, dtype=torch.float32)
        self.global_step += self.config.batch_size
        stats = {"stl_local": stl_local / stl_rows, "stl_progress": stl_progress / stl_rows} \
            if stl_rows else {}
        if not finished_returns:
            return {"episodes": 0.0, **stats}
        return {
            **stats,
            "episodes": float(len(finished_returns)),
            "episode_return": float(np.mean(finished_returns)),
            "episode_length": float(np.mean(finished_lengths)),
            "success_once": float(np.mean(finished_once)),
            "success_at_end": float(np.mean(finished_end)),
        }

    def update(self) -> UpdateStats:
        with torch.no_grad():
            next_value = self.agent.value(self.obs)
        return ppo_update(self.agent, self.optimizer, self.buffer, next_value, self.config.ppo,
                          self.shuffle_generator)

    def run(self, deadline: float | None = None, log: Callable[[str], None] = echo,
            writer: Any = None) -> bool:
        """Run updates until the budget is spent (True) or until the next update, estimated
        to last as long as the previous one, would end after ``deadline`` (a
        ``time.perf_counter()`` value; False)."""
        last_update_seconds = self.last_update_seconds()
        while self.updates_done < self.config.num_updates:
            if deadline is not None and time.perf_counter() + last_update_seconds > deadline:
                return False
            update_started = time.perf_counter()
            env_before = self.env_seconds
            reward_before = reward_seconds(self.env)
            episode_stats = self.collect()
            rollout_seconds = time.perf_counter() - update_started
            stats = self.update()
            self.updates_done += 1
            last_update_seconds = time.perf_counter() - update_started
            self.wall_seconds += last_update_seconds
            env_spent = self.env_seconds - env_before
            reward_spent = reward_seconds(self.env) - reward_before
            row: dict[str, Any] = {
                "update": self.updates_done, "global_step": self.global_step,
                "wall_seconds": round(self.wall_seconds, 3),
                "env_steps_per_second": self.config.batch_size / rollout_seconds,
                "reward_share": reward_spent / env_spent if env_spent > 0 else 0.0,
                **episode_stats, **stats.to_dict(),
            }
            self.progress.append(row)
            if writer is not None:
                for key, value in row.items():
                    if key not in ("update", "global_step") and np.isfinite(value):
                        group = "losses" if key in UpdateStats.__dataclass_fields__ else "charts"
                        writer.add_scalar(f"{group}/{key}", value, self.global_step)
                writer.flush()
            self.save_checkpoint()
            write_progress(self.run_dir / PROGRESS_NAME, self.progress)
            log(_progress_line(row, self.config))
        return True


def _progress_line(row: Mapping[str, Any], config: TrainConfig) -> str:
    done = row["global_step"] / (config.num_updates * config.batch_size)
    bar = "#" * int(20 * done) + "-" * (20 - int(20 * done))
    text = (f"[{bar}] update {row['update']}/{config.num_updates} step {row['global_step']} "
            f"| {row['env_steps_per_second']:.0f} env-steps/s | STL reward "
            f"{100 * row['reward_share']:.1f}% of step time")
    if row.get("episodes", 0) > 0:
        text += (f" | return {row['episode_return']:.2f} success once "
                 f"{row['success_once']:.2f} end {row['success_at_end']:.2f}")
    return text + f" | kl {row['approx_kl']:.3f}"


def save_policy(path: Path, agent: Agent, config: TrainConfig, global_step: int, *,
                wall_seconds: float, env_restarts: int) -> Path:
    """The final weights, small enough to commit: agent state, dims, config, steps trained,
    training wall time and how many resumes restarted the env episodes."""
    return save_torch_atomic(path, {
        "agent": {k: v.cpu() for k, v in agent.state_dict().items()},
        "obs_dim": agent.obs_dim, "act_dim": agent.act_dim,
        "config": config.to_dict(), "global_step": global_step,
        "wall_seconds": wall_seconds, "env_restarts": env_restarts,
    })


def load_policy(path: Path, device: torch.device) -> tuple[Agent, dict[str, Any]]:
    """An :class:`Agent` from ``policy.pt`` or ``checkpoint.pt``, and the saved record."""
    record: dict[str, Any] = torch.load(path, map_location="cpu", weights_only=False)
    for key in ("agent", "obs_dim", "act_dim", "config", "global_step"):
        if key not in record:
            raise ValueError(f"{path}: not a video2stl PPO policy (missing {key!r})")
    agent = Agent(int(record["obs_dim"]), int(record["act_dim"])).to(device)
    agent.load_state_dict(record["agent"])
    agent.eval()
    return agent, record


def default_device() -> torch.device:
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def train(
    config: TrainConfig,
    run_dir: Path,
    make_env: EnvFactory,
    *,
    device: torch.device | None = None,
    resume: Path | None = None,
    max_wall_seconds: float | None = None,
    log: Callable[[str], None] = echo,
) -> TrainResult:
    """Train (or continue from ``resume``) until done or ``max_wall_seconds``; see module docs."""
    started = time.perf_counter()
    deadline = None if max_wall_seconds is None else started + max_wall_seconds
    device = device or default_device()
    torch.backends.cudnn.deterministic = True
    run_dir.mkdir(parents=True, exist_ok=True)
    threads = torch.get_num_threads()
    if device.type == "cpu":
        # The env workers take num_workers cores; more torch threads than the cores left only
        # contend with them (10x slower updates measured on 2 cores).
        torch.set_num_threads(max(1, (os.cpu_count() or 1) - config.num_workers))
    writer = _tb_writer(run_dir / "tb")  # before the envs: a missing package fails at once
    try:
        env = make_env(config, device)
    except BaseException:
        writer.close()
        torch.set_num_threads(threads)
        raise
    try:
        trainer = Trainer(config, env, device, run_dir)
        if resume is not None:
            # Generator states must stay CPU byte tensors; the rest moves on load.
            trainer.load_state_dict(torch.load(resume, map_location="cpu", weights_only=False))
            log(f"resumed from {resume} at update {trainer.updates_done}, step "
                f"{trainer.global_step}")
        log(f"{config.task} {config.method} ({config.reward_mode}): {config.num_envs} envs x "
            f"{config.num_steps} steps = {config.batch_size} per update, "
            f"{config.num_updates} updates, {config.num_workers} workers, device {device}")
        finished = trainer.run(deadline, log, writer)
        checkpoint = trainer.save_checkpoint()
        policy = trainer.save_policy() if finished else None
        if not finished:
            log(f"stopped before the wall limit at update {trainer.updates_done}; continue "
                f"with --resume {checkpoint}")
        return TrainResult(run_dir=run_dir, checkpoint=checkpoint, policy=policy,
                           global_step=trainer.global_step, updates_done=trainer.updates_done,
                           finished=finished, wall_seconds=trainer.wall_seconds,
                           env_state_restored=trainer.env_state_restored)
    finally:
        writer.close()
        env.close()
        torch.set_num_threads(threads)


def command_line() -> str:
    """The command line of this process, for results files."""
    return shlex.join([Path(sys.argv[0]).name, *sys.argv[1:]])
