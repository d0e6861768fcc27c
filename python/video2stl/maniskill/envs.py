"""The vector envs PPO trains and evaluates on, built from a :class:`TrainConfig`.

Training: :class:`~video2stl.maniskill.vector_env.CpuVectorEnv` (partial resets, ManiSkill's
``normalized_dense`` reward), wrapped by the STL reward wrapper for ``reward_mode`` ``stl`` or
``stl+native`` (paper Sec. 4.6 on the grounded bank). Evaluation: the same CPU envs with
terminations ignored, so every episode runs ManiSkill's full ``max_episode_steps``.
"""

from __future__ import annotations

import torch

from video2stl.maniskill.train import TrainConfig, VectorEnv


def make_training_env(config: TrainConfig, device: torch.device) -> VectorEnv:
    """The training env of ``config``; tensors come back on ``device``."""
    from video2stl.maniskill.tasks import task_spec
    from video2stl.maniskill.vector_env import CpuVectorEnv

    # The episode length the task's grounded bank assumes (TaskSpec.train_episode_steps).
    steps = task_spec(config.task).train_episode_steps
    if config.reward_mode == "native":
        # No STL signal is scored: skip the CPU grasp contact query.
        return CpuVectorEnv(config.task, config.num_envs, config.num_workers, seed=config.seed,
                            device=device, grasp_flag=False, max_episode_steps=steps)
    from video2stl.grounding.artifact import GroundedBank
    from video2stl.maniskill.reward_wrapper import STLRewardWrapper
    from video2stl.maniskill.signals import reads_grasp_flag

    assert config.bank_path is not None
    bank = GroundedBank.load(config.bank_path)
    env = CpuVectorEnv(config.task, config.num_envs, config.num_workers, seed=config.seed,
                       device=device, grasp_flag=reads_grasp_flag(bank), max_episode_steps=steps)
    try:
        wrapped: VectorEnv = STLRewardWrapper(env, bank, config.reward_mode)
    except BaseException:
        env.close()
        raise
    return wrapped


def make_eval_env(task: str, num_envs: int, num_workers: int,
                  device: torch.device) -> VectorEnv:
    """``num_envs`` CPU envs of ``task`` with terminations ignored (full-length episodes)."""
    from video2stl.maniskill.vector_env import CpuVectorEnv

    return CpuVectorEnv(task, num_envs, min(num_workers, num_envs), ignore_terminations=True,
                        device=device, grasp_flag=False)
