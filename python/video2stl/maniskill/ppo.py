"""PPO for state-based ManiSkill3 tasks (paper appendix "Robot Manipulation", "Hyperparameters").

The paper trains every manipulation policy "with the PPO implementation provided with ManiSkill"
and lists its settings: learning rate 3e-4, gamma 0.8, GAE lambda 0.9, clip 0.2, value-function
coefficient 0.5, target KL 0.1, 8 update epochs and 32 minibatches per batch, actor and critic
three 256-unit tanh layers. :class:`PPOConfig` holds exactly these defaults; the rest of what a
user of ManiSkill's baseline expects is kept too: a Gaussian policy with a state-independent,
learnable log-std (initial -0.5), orthogonal initialisation, advantages normalised per minibatch,
gradient norm clipped at 0.5, no entropy bonus, Adam with eps 1e-5, the epoch loop stopped once
the approximate KL exceeds the target.

Randomness is drawn only from explicit :class:`torch.Generator` objects (action noise on the
network device, minibatch permutations on the CPU), so a checkpoint that stores their states
resumes to the same draws.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import torch
from torch import nn

LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)
HIDDEN_UNITS = 256
HIDDEN_LAYERS = 3
INITIAL_LOG_STD = -0.5


@dataclass(frozen=True)
class PPOConfig:
    """PPO settings; defaults are the paper's (appendix "Hyperparameters")."""

    learning_rate: float = 3e-4
    gamma: float = 0.8
    gae_lambda: float = 0.9
    clip_coef: float = 0.2
    vf_coef: float = 0.5
    ent_coef: float = 0.0
    max_grad_norm: float = 0.5
    target_kl: float | None = 0.1
    update_epochs: int = 8
    num_minibatches: int = 32
    norm_adv: bool = True
    adam_eps: float = 1e-5

    def __post_init__(self) -> None:
        for name in ("learning_rate", "max_grad_norm", "adam_eps", "clip_coef"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"PPOConfig.{name} must be > 0, got {getattr(self, name)}")
        for name in ("gamma", "gae_lambda"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"PPOConfig.{name} must lie in [0, 1], got {getattr(self, name)}")
        for name in ("update_epochs", "num_minibatches"):
            if getattr(self, name) < 1:
                raise ValueError(f"PPOConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.target_kl is not None and not self.target_kl > 0.0:
            raise ValueError(f"PPOConfig.target_kl must be > 0 or None, got {self.target_kl}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _mlp(inputs: int, outputs: int, output_gain: float) -> nn.Sequential:
    """``HIDDEN_LAYERS`` tanh layers of ``HIDDEN_UNITS``, orthogonal init (gain sqrt 2), zero bias."""
    layers: list[nn.Module] = []
    width = inputs
    for _ in range(HIDDEN_LAYERS):
        layers += [nn.Linear(width, HIDDEN_UNITS), nn.Tanh()]
        width = HIDDEN_UNITS
    layers.append(nn.Linear(width, outputs))
    linear = [m for m in layers if isinstance(m, nn.Linear)]
    for position, layer in enumerate(linear):
        gain = output_gain if position == len(linear) - 1 else math.sqrt(2.0)
        nn.init.orthogonal_(layer.weight, gain)
        nn.init.zeros_(layer.bias)
    return nn.Sequential(*layers)


class Agent(nn.Module):
    """Actor (Gaussian mean + learnable log-std) and critic, separate 3x256 tanh MLPs."""

    def __init__(self, obs_dim: int, act_dim: int) -> None:
        super().__init__()
        if obs_dim < 1 or act_dim < 1:
            raise ValueError(f"Agent needs obs_dim >= 1 and act_dim >= 1, got {obs_dim}, {act_dim}")
        self.obs_dim = obs_dim
        self.act_dim = act_dim
        self.critic = _mlp(obs_dim, 1, output_gain=1.0)
        self.actor_mean = _mlp(obs_dim, act_dim, output_gain=0.01 * math.sqrt(2.0))
        self.actor_logstd = nn.Parameter(torch.full((1, act_dim), INITIAL_LOG_STD))

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """V(obs), shape ``[B]``."""
        out: torch.Tensor = self.critic(obs).squeeze(-1)
        return out

    def mean_action(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic policy used for evaluation: the Gaussian mean."""
        out: torch.Tensor = self.actor_mean(obs)
        return out

    def sample(
        self, obs: torch.Tensor, generator: torch.Generator
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Action ``mean + std * eps`` with ``eps`` from ``generator``; its log-prob and V(obs)."""
        mean = self.actor_mean(obs)
        std = self.actor_logstd.exp().expand_as(mean)
        noise = torch.randn(mean.shape, generator=generator, device=mean.device, dtype=mean.dtype)
        action = mean + std * noise
        return action, _log_prob(action, mean, self.actor_logstd), self.value(obs)

    def evaluate(
        self, obs: torch.Tensor, action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Log-prob and entropy of ``action`` under the current policy, and V(obs)."""
        mean = self.actor_mean(obs)
        entropy = (0.5 + LOG_SQRT_2PI + self.actor_logstd).sum(-1).expand(mean.shape[0])
        return _log_prob(action, mean, self.actor_logstd), entropy, self.value(obs)


def _log_prob(action: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """Log-density of a diagonal Gaussian, summed over the action dimensions."""
    z = (action - mean) * torch.exp(-log_std)
    return (-0.5 * z * z - log_std - LOG_SQRT_2PI).sum(-1)


class RolloutBuffer:
    """One rollout of ``num_steps`` vector steps for ``num_envs`` envs, on ``device``.

    Row ``t`` holds the observation acted on, the action, its log-prob and value, the reward
    received, ``done[t]`` (the episode ended with that step: terminated or truncated) and
    ``bootstrap[t]`` (V of the pre-reset final observation where the episode was truncated
    without terminating, else 0).
    """

    def __init__(self, num_steps: int, num_envs: int, obs_dim: int, act_dim: int,
                 device: torch.device) -> None:
        if num_steps < 1 or num_envs < 1:
            raise ValueError(f"RolloutBuffer needs num_steps, num_envs >= 1, got {num_steps}, "
                             f"{num_envs}")
        self.num_steps = num_steps
        self.num_envs = num_envs

        def zeros(*shape: int) -> torch.Tensor:
            return torch.zeros((num_steps, num_envs, *shape), device=device)

        self.obs = zeros(obs_dim)
        self.actions = zeros(act_dim)
        self.logprobs = zeros()
        self.values = zeros()
        self.rewards = zeros()
        self.dones = zeros()
        self.bootstrap = zeros()


def compute_gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    dones: torch.Tensor,
    bootstrap: torch.Tensor,
    next_value: torch.Tensor,
    gamma: float,
    gae_lambda: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation over ``[T, N]`` tensors; returns (advantages, returns).

    The value after step ``t`` is ``V(obs[t+1])`` (``next_value`` after the last step) while the
    episode goes on, ``bootstrap[t]`` once it ended (the truncated episode's final-observation
    value; 0 after a termination). ``delta_t = r_t + gamma * v_next_t - V_t`` and
    ``A_t = delta_t + gamma * lambda * (1 - done_t) * A_{t+1}``; returns = A + V.
    """
    num_steps = rewards.shape[0]
    advantages = torch.zeros_like(rewards)
    running = torch.zeros_like(next_value)
    for t in reversed(range(num_steps)):
        following = next_value if t == num_steps - 1 else values[t + 1]
        alive = 1.0 - dones[t]
        v_next = alive * following + dones[t] * bootstrap[t]
        delta = rewards[t] + gamma * v_next - values[t]
        running = delta + gamma * gae_lambda * alive * running
        advantages[t] = running
    return advantages, advantages + values


@dataclass(frozen=True)
class UpdateStats:
    """What one PPO update reports (TensorBoard tags ``losses/*``)."""

    policy_loss: float
    value_loss: float
    entropy: float
    approx_kl: float
    clipfrac: float
    explained_variance: float
    epochs_run: int

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}


def ppo_update(
    agent: Agent,
    optimizer: torch.optim.Optimizer,
    buffer: RolloutBuffer,
    next_value: torch.Tensor,
    config: PPOConfig,
    shuffle: torch.Generator,
) -> UpdateStats:
    """One PPO update on a full rollout: ``update_epochs`` passes of ``num_minibatches``
    clipped-surrogate minibatches, stopped after the epoch whose last minibatch's approximate KL
    (``E[(r - 1) - log r]``) exceeds ``target_kl``."""
    with torch.no_grad():
        advantages, returns = compute_gae(buffer.rewards, buffer.values, buffer.dones,
                                          buffer.bootstrap, next_value, config.gamma,
                                          config.gae_lambda)
    obs = buffer.obs.reshape(-1, buffer.obs.shape[-1])
    actions = buffer.actions.reshape(-1, buffer.actions.shape[-1])
    old_logprobs = buffer.logprobs.reshape(-1)
    flat_adv = advantages.reshape(-1)
    flat_ret = returns.reshape(-1)
    batch = obs.shape[0]
    minibatch = batch // config.num_minibatches
    if minibatch < 1:
        raise ValueError(f"batch of {batch} samples cannot be cut into "
                         f"{config.num_minibatches} minibatches")
    clipfracs: list[float] = []
    policy_loss = value_loss = entropy_mean = approx_kl = torch.zeros(())
    epochs_run = 0
    agent.train()
    for _ in range(config.update_epochs):
        epochs_run += 1
        order = torch.randperm(batch, generator=shuffle).to(obs.device)
        for start in range(0, minibatch * config.num_minibatches, minibatch):
            index = order[start:start + minibatch]
            logprob, entropy, value = agent.evaluate(obs[index], actions[index])
            logratio = logprob - old_logprobs[index]
            ratio = logratio.exp()
            with torch.no_grad():
                approx_kl = ((ratio - 1.0) - logratio).mean()
                clipfracs.append(float(((ratio - 1.0).abs() > config.clip_coef).float().mean()))
            adv = flat_adv[index]
            if config.norm_adv:
                adv = (adv - adv.mean()) / (adv.std() + 1e-8)
            clipped = torch.clamp(ratio, 1.0 - config.clip_coef, 1.0 + config.clip_coef)
            policy_loss = torch.max(-adv * ratio, -adv * clipped).mean()
            value_loss = 0.5 * ((value - flat_ret[index]) ** 2).mean()
            entropy_mean = entropy.mean()
            loss = policy_loss - config.ent_coef * entropy_mean + config.vf_coef * value_loss
            optimizer.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            nn.utils.clip_grad_norm_(agent.parameters(), config.max_grad_norm)
            optimizer.step()
        if config.target_kl is not None and float(approx_kl) > config.target_kl:
            break
    agent.eval()
    values = buffer.values.reshape(-1)
    var_returns = float(flat_ret.var())
    explained = (float("nan") if var_returns == 0.0
                 else 1.0 - float((flat_ret - values).var()) / var_returns)
    return UpdateStats(policy_loss=float(policy_loss.detach()),
                       value_loss=float(value_loss.detach()),
                       entropy=float(entropy_mean.detach()), approx_kl=float(approx_kl),
                       clipfrac=sum(clipfracs) / max(len(clipfracs), 1),
                       explained_variance=explained, epochs_run=epochs_run)


def make_optimizer(agent: Agent, config: PPOConfig) -> torch.optim.Adam:
    """Adam over actor, log-std and critic (ManiSkill's baseline: one optimiser, eps 1e-5)."""
    return torch.optim.Adam(agent.parameters(), lr=config.learning_rate, eps=config.adam_eps)
