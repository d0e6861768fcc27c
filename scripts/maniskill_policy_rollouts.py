"""Record a trained ManiSkill policy's rollouts as a trajectory dataset, for reward diagnosis.

The grounded reward is judged on expert data before training (``video2stl report``,
``scripts/maniskill_reward_by_phase.py``); what PPO actually optimises is the reward along the
policy's own episodes. This script runs ``--episodes`` envs of the task for its training episode
length (``TaskSpec.train_episode_steps``; ``--steps`` for another), terminations ignored so every
episode has the same length, records the signals of every visited state exactly as the expert
collector does (the reset state, then each post-action state; ``video2stl.maniskill.signals``),
and writes them in the ``video2stl-trajectories`` format. ``success`` is ManiSkill's success at
any step. Any grounded bank can then be evaluated on the rollouts offline
(``maniskill_reward_by_phase.py --per-formula``).

Usage::

    python scripts/maniskill_policy_rollouts.py PlaceSphere-v1 \
        results/maniskill/placesphere/cpu_128x50_2m/placesphere_checkpoint.pt \
        -o /tmp/placesphere_policy.h5 --episodes 32
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from video2stl.datasets import Trajectory, TrajectorySet
from video2stl.maniskill.tasks import task_spec
from video2stl.maniskill.train import command_line, load_policy
from video2stl.maniskill.vector_env import CpuVectorEnv, episode_seed


def _control_timestep(env_id: str) -> float:
    """Seconds per env step of ``env_id`` at the training control mode, as the expert data."""
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401  (registers the tasks)

    from video2stl.maniskill.tasks import CONTROL_MODE

    probe = gym.make(env_id, obs_mode="state", control_mode=CONTROL_MODE)
    try:
        return float(probe.unwrapped.control_timestep)
    finally:
        probe.close()


def _rows(signals: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {name: np.asarray(value, dtype=np.float64).copy() for name, value in signals.items()}


def main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("task")
    parser.add_argument("policy", type=Path, help="a checkpoint or policy file of `maniskill train`")
    parser.add_argument("-o", "--output", type=Path, required=True, help="HDF5 file to write")
    parser.add_argument("--episodes", type=int, default=32)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--seed", type=int, default=20_000,
                        help="first reset seed (disjoint from training and evaluation seeds)")
    parser.add_argument("--steps", type=int, default=None,
                        help="steps per episode (default: the task's training episode length; "
                             "ManiSkill's registered length, e.g. 50, is the evaluation's)")
    parser.add_argument("--sample", action="store_true",
                        help="sample actions from the policy, as in training (default: its mean)")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        raise SystemExit(f"--episodes must be >= 1, got {args.episodes}")
    if args.steps is not None and args.steps < 1:
        raise SystemExit(f"--steps must be >= 1, got {args.steps}")
    spec = task_spec(args.task)
    device = torch.device("cpu")
    agent, record = load_policy(args.policy, device)
    if record["config"]["task"] != spec.env_id:
        raise SystemExit(f"{args.policy} was trained on {record['config']['task']}, "
                         f"not {spec.env_id}")
    steps = spec.train_episode_steps if args.steps is None else args.steps
    dt = _control_timestep(spec.env_id)
    env = CpuVectorEnv(spec.env_id, args.episodes, min(args.workers, args.episodes),
                       seed=args.seed, ignore_terminations=True, device=device,
                       max_episode_steps=steps)
    generator = torch.Generator().manual_seed(args.seed)
    try:
        obs, info = env.reset(seed=args.seed)
        history = [_rows(info["stl_signals"])]
        low = torch.as_tensor(np.asarray(env.single_action_space.low, np.float32))
        high = torch.as_tensor(np.asarray(env.single_action_space.high, np.float32))
        agent.eval()
        with torch.no_grad():
            for _ in range(steps):
                observation = obs.to(dtype=torch.float32)
                action = (agent.sample(observation, generator)[0] if args.sample
                          else agent.mean_action(observation))
                obs, _, _, _, info = env.step(torch.clamp(action, low, high))
                history.append(_rows(info["stl_signals"]))
    finally:
        env.close()
    trajectories = []
    for index in range(args.episodes):
        signals = {name: np.stack([row[name][index] for row in history]) for name in history[0]}
        trajectories.append(Trajectory(
            signals=signals, success=bool(signals["task_success"].max() > 0.5),
            dt=dt, meta={"env_index": index,
                         "reset_seed": episode_seed(args.seed, index, 0)}))
    TrajectorySet(trajectories, meta={
        "task": spec.env_id, "generator": "policy rollouts (scripts/maniskill_policy_rollouts.py)",
        "policy": str(args.policy), "policy_env_steps": int(record["global_step"]),
        "policy_method": record["config"].get("method"), "actions": "sampled" if args.sample
        else "mean", "command": command_line(),
    }).save(args.output)
    successes = sum(t.success for t in trajectories)
    print(f"{spec.env_id}: {args.episodes} episodes of {steps} steps from {args.policy} "
          f"({int(record['global_step']):,} env steps), {successes} successful -> {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
