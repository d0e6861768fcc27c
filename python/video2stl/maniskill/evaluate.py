"""Evaluation as the paper reports it (Sec. 5.2 "Evaluation Metrics"): success-once and success-at-end.

ManiSkill's own success condition (``info["success"]``) is read at every step of every episode;
an episode counts for *success-once* when it holds at any step and for *success-at-end* when it
holds at the final step. Episodes run to ManiSkill's full ``max_episode_steps`` with terminations
ignored (as ManiSkill's evaluation does with ``ignore_terminations=True``), the policy acts with
its mean action, and the same fixed evaluation seeds are used for every policy: 128 episodes,
one per env, from ``reset(seed=EVAL_SEED)``. Means and standard deviations are over the episodes.

Also here: a learning-curve plot of training runs (from their ``progress.csv``) and a short
rendered rollout video (``env.render()`` RGB frames, H.264 through PyAV).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from video2stl.maniskill.ppo import Agent
from video2stl.maniskill.train import VectorEnv, read_progress, step_success
from video2stl.spec.atomic_io import write_png_atomic

EVAL_EPISODES = 128
EVAL_SEED = 10_000
"""The first evaluation seed (disjoint from the training seeds 1, 2, 3, ...)."""


class SuccessCounter:
    """Per-episode success-once / success-at-end from a stream of vector steps."""

    def __init__(self, num_envs: int) -> None:
        self.ever = torch.zeros(num_envs, dtype=torch.bool)
        self.once: list[bool] = []
        self.at_end: list[bool] = []

    def step(self, success: torch.Tensor, done: torch.Tensor) -> None:
        """``success`` [N]: the success of each env's post-action state; ``done`` [N]: the
        episode ended with this step (then ``success`` is its final state's)."""
        success = torch.as_tensor(success).to(torch.bool).cpu().reshape(-1)
        done = torch.as_tensor(done).to(torch.bool).cpu().reshape(-1)
        if success.shape != self.ever.shape or done.shape != self.ever.shape:
            raise ValueError(f"success {tuple(success.shape)} and done {tuple(done.shape)} must "
                             f"both have shape {tuple(self.ever.shape)}")
        self.ever |= success
        if bool(done.any()):
            self.once += self.ever[done].tolist()
            self.at_end += success[done].tolist()
            self.ever[done] = False

    @property
    def episodes(self) -> int:
        return len(self.once)


@dataclass(frozen=True)
class SuccessSummary:
    """Success rates over ``episodes`` episodes: mean and standard deviation (population)."""

    episodes: int
    success_once_mean: float
    success_once_std: float
    success_at_end_mean: float
    success_at_end_std: float

    @staticmethod
    def of(once: Sequence[bool], at_end: Sequence[bool]) -> SuccessSummary:
        if len(once) != len(at_end) or not once:
            raise ValueError(f"need the same non-zero number of once/at-end outcomes, got "
                             f"{len(once)} and {len(at_end)}")
        a = np.asarray(once, dtype=np.float64)
        b = np.asarray(at_end, dtype=np.float64)
        return SuccessSummary(len(a), float(a.mean()), float(a.std()), float(b.mean()),
                              float(b.std()))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def run_evaluation(agent: Agent, env: VectorEnv, max_episode_steps: int, seed: int,
                   device: torch.device) -> SuccessSummary:
    """One full-length episode per env of ``env`` (built with ``ignore_terminations=True``)."""
    obs, _ = env.reset(seed=seed)
    counter = SuccessCounter(env.num_envs)
    low = torch.as_tensor(np.asarray(env.single_action_space.low, np.float32), device=device)
    high = torch.as_tensor(np.asarray(env.single_action_space.high, np.float32), device=device)
    agent.eval()
    with torch.no_grad():
        for step in range(max_episode_steps):
            action = agent.mean_action(obs.to(device=device, dtype=torch.float32))
            obs, _, terminated, truncated, info = env.step(torch.clamp(action, low, high))
            done = (torch.as_tensor(terminated) | torch.as_tensor(truncated)).to(torch.bool).cpu()
            if step < max_episode_steps - 1 and bool(done.any()):
                raise RuntimeError(f"an evaluation episode ended at step {step + 1} of "
                                   f"{max_episode_steps}: build the env with "
                                   f"ignore_terminations=True")
            if step == max_episode_steps - 1 and not bool(done.all()):
                raise RuntimeError(f"evaluation episodes did not truncate at "
                                   f"max_episode_steps={max_episode_steps}")
            counter.step(step_success(info, done), done)
    return SuccessSummary.of(counter.once, counter.at_end)


POOL_UPDATES = 5
"""Updates pooled per point of a learning curve. The envs start in lockstep, so an update's
finished episodes are one phase of the episode cycle (e.g. only early successes, when no time
limit falls in it: PushCube's 50-step episodes and 20-step rollouts repeat every 5 updates);
pooling a full cycle weighs every episode that ended once."""


def pooled_rate(rows: Sequence[Mapping[str, float]], key: str,
                window: int = POOL_UPDATES) -> list[float]:
    """Per update, the rate ``key`` over all episodes that ended in it and the ``window - 1``
    updates before it (each update's rate weighted by its number of finished episodes)."""
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    rates = []
    for k in range(len(rows)):
        recent = rows[max(0, k - window + 1) : k + 1]
        ended = [r for r in recent if r["episodes"] > 0]  # the others log no rate (NaN)
        episodes = sum(r["episodes"] for r in ended)
        rates.append(sum(r[key] * r["episodes"] for r in ended) / episodes if episodes
                     else float("nan"))
    return rates


def plot_learning_curves(task: str, runs: Mapping[str, Path], out: Path) -> Path:
    """Training success-once / success-at-end against env steps, one line per method, each
    point pooled over the episodes of the last :data:`POOL_UPDATES` updates."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not runs:
        raise ValueError("plot_learning_curves needs at least one run")
    figure, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for method, progress in runs.items():
        rows = [{**r, "episodes": r.get("episodes", 0)} for r in read_progress(progress)]
        if not any(r["episodes"] > 0 for r in rows):
            raise ValueError(f"{progress}: no update with finished episodes to plot")
        steps = [r["global_step"] for r in rows]
        for axis, key in zip(axes, ("success_once", "success_at_end"), strict=True):
            axis.plot(steps, pooled_rate(rows, key), label=method)
    for axis, title in zip(axes, ("success-once", "success-at-end"), strict=True):
        axis.set_title(f"{task}: training episodes, {title}\n(pooled over {POOL_UPDATES} "
                       f"updates)")
        axis.set_xlabel("env steps")
        axis.grid(alpha=0.3)
    axes[0].set_ylabel("success rate")
    axes[0].legend()
    figure.tight_layout()
    write_png_atomic(out, figure)
    plt.close(figure)
    return out


def record_video(agent: Agent, env_id: str, out: Path, *, seed: int = EVAL_SEED,
                 episodes: int = 1, device: torch.device | None = None, fps: int = 30) -> Path:
    """Render ``episodes`` full-length episodes of the mean policy to an MP4 (PyAV, H.264).

    Uses one ManiSkill CPU env with ``render_mode="rgb_array"`` (SAPIEN renders through the
    machine's Vulkan device: Mesa lavapipe on CPU-only machines).
    """
    import av
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401  (registers the tasks)

    from video2stl.maniskill.tasks import CONTROL_MODE, OBS_MODE, SIM_BACKEND, task_spec

    spec = task_spec(env_id)
    device = device or torch.device("cpu")
    env = gym.make(spec.env_id, obs_mode=OBS_MODE, control_mode=CONTROL_MODE,
                   render_mode="rgb_array", sim_backend=SIM_BACKEND, num_envs=1)
    frames: list[np.ndarray] = []
    try:
        for episode in range(episodes):
            obs, _ = env.reset(seed=seed + episode)
            if obs.shape[-1] != agent.obs_dim:
                raise ValueError(f"{spec.env_id} observations have {obs.shape[-1]} entries, the "
                                 f"policy expects {agent.obs_dim}")
            frames.append(_frame(env.render()))
            with torch.no_grad():
                for _ in range(spec.max_episode_steps):
                    action = agent.mean_action(torch.as_tensor(obs, dtype=torch.float32,
                                                               device=device))
                    obs, *_ = env.step(action.clamp(-1.0, 1.0).cpu())
                    frames.append(_frame(env.render()))
    finally:
        env.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    temporary = out.with_name(f".{out.name}.tmp.mp4")
    height, width = frames[0].shape[:2]
    with av.open(str(temporary), mode="w") as container:
        stream = container.add_stream("libx264", rate=fps)
        stream.width, stream.height = width - width % 2, height - height % 2
        stream.pix_fmt = "yuv420p"
        for frame in frames:
            image = frame[: stream.height, : stream.width]
            for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    temporary.replace(out)
    return out


def _frame(rendered: Any) -> np.ndarray:
    array = np.asarray(rendered.cpu() if isinstance(rendered, torch.Tensor) else rendered)
    if array.ndim == 4:
        array = array[0]
    if array.ndim != 3 or array.shape[-1] != 3:
        raise ValueError(f"env.render() gave shape {array.shape}, expected [H, W, 3]")
    return np.ascontiguousarray(array.astype(np.uint8))
