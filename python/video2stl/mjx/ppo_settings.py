"""Brax PPO hyperparameters of the locomotion runs (Appendix "Hyperparameters and Domain
Randomization"): 400M env steps, unroll 30, 32 minibatches, 4 updates per batch, gamma 0.955,
learning rate 1.5e-4, entropy 0.004, 8192 envs, batch 256. No jax import, so the command line
can read the defaults without loading the heavy stack."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PPOSettings:
    """Brax PPO hyperparameters; defaults from the paper's appendix (see module docstring)."""

    num_timesteps: int = 400_000_000
    num_envs: int = 8192
    batch_size: int = 256
    unroll_length: int = 30
    num_minibatches: int = 32
    num_updates_per_batch: int = 4
    discounting: float = 0.955
    learning_rate: float = 1.5e-4
    entropy_cost: float = 0.004
    episode_length: int = 1000
    reward_scaling: float = 1.0
    policy_hidden: tuple[int, ...] = (128, 128, 128, 128)
    value_hidden: tuple[int, ...] = (256, 256, 256, 256, 256)
    checkpoint_every: int = 20_000_000
    run_evals: bool = True
    num_eval_envs: int = 128
    domain_randomization: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        if (self.batch_size * self.num_minibatches) % self.num_envs:
            raise ValueError(
                f"PPOSettings: batch_size * num_minibatches ({self.batch_size} * "
                f"{self.num_minibatches}) must be a multiple of num_envs ({self.num_envs})"
            )
        for name in ("num_timesteps", "num_envs", "episode_length", "checkpoint_every"):
            if getattr(self, name) <= 0:
                raise ValueError(f"PPOSettings.{name} must be > 0, got {getattr(self, name)}")

    @property
    def steps_per_update(self) -> int:
        """Env steps of one PPO training step (batch * unroll * minibatches)."""
        return self.batch_size * self.unroll_length * self.num_minibatches
