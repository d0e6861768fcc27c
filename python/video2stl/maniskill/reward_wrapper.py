"""The two-timescale STL reward on a ManiSkill vector env (paper Sec. 4.6, eqs. 5-6; Alg. 1 l. 6-8).

:class:`STLRewardWrapper` sits on a vector env with ManiSkill's interface (:class:`CpuVectorEnv`,
or ``ManiSkillVectorEnv`` over a :class:`SignalInfoWrapper`-wrapped GPU-sim env) and scores every
vector step with ONE batched :meth:`TwoTimescaleReward.step` over all envs. The signals scored at
a step are the post-action state's: for envs that were done and auto-reset in that step (SAME-STEP
reset, mask ``info["_final_info"]``), the pre-reset signals of ``info["final_info"]``. After
scoring, exactly those envs' monitors are reset, so the next step starts their new episode and the
reset state is never scored as part of the finished one.

An episode's first scored sample is the state after its first action: the kernel monitors advance
all envs together, so the reset state of envs reset mid-batch cannot be pushed alone; episodes
started by :meth:`reset` are treated the same way, so every episode is scored alike (the
displacement and goal progress predicates measure from that first scored sample).

Reward modes (an enumerated argument, in the style of ManiSkill's ``reward_mode``): ``stl``
replaces the env's reward by the STL reward, ``stl+native`` adds the two, ``native`` keeps the
env's reward (with a bank, the STL terms are still computed into ``info`` for logging).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from video2stl.grounding.artifact import GroundedBank
from video2stl.reward import RewardStep, TwoTimescaleReward

REWARD_MODES = ("stl", "stl+native", "native")

FloatArray = npt.NDArray[np.float64]


def _numpy(value: Any) -> npt.NDArray[Any]:
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().numpy()
    return np.asarray(value)


def done_mask(info: Mapping[str, Any], num_envs: int) -> npt.NDArray[np.bool_]:
    """The envs a SAME-STEP auto-reset restarted in this step (``info["_final_info"]``)."""
    if "_final_info" not in info:
        return np.zeros(num_envs, dtype=np.bool_)
    mask = _numpy(info["_final_info"]).astype(np.bool_).reshape(-1)
    if mask.shape != (num_envs,):
        raise ValueError(f"info['_final_info'] must have shape ({num_envs},), got {mask.shape}")
    return mask


def scored_signals(info: Mapping[str, Any], done: npt.NDArray[np.bool_]) -> dict[str, FloatArray]:
    """The post-action signals of every env: ``final_info``'s for done envs, else ``info``'s."""
    if "stl_signals" not in info:
        raise ValueError("info has no 'stl_signals': wrap the ManiSkill env in SignalInfoWrapper "
                         "(under ManiSkillVectorEnv) or use CpuVectorEnv")
    current: Mapping[str, Any] = info["stl_signals"]
    if not done.any():
        return {name: _numpy(value).astype(np.float64, copy=False)
                for name, value in current.items()}
    final: Mapping[str, Any] | None = info.get("final_info", {}).get("stl_signals")
    if final is None:
        raise ValueError("done envs but info['final_info'] has no 'stl_signals'")
    if final is current:
        return {name: _numpy(value).astype(np.float64, copy=False)
                for name, value in current.items()}
    if set(final) != set(current):
        raise ValueError(f"final_info signals {sorted(final)} differ from info signals "
                         f"{sorted(current)}")
    out = {}
    for name, value in current.items():
        now, before = _numpy(value).astype(np.float64), _numpy(final[name]).astype(np.float64)
        rows = done.reshape((-1,) + (1,) * (now.ndim - 1))
        out[name] = np.where(rows, before, now)
    return out


class STLRewardWrapper:
    """A vector env whose reward is the grounded bank's two-timescale STL reward.

    Args:
        env: a vector env with ManiSkill's interface whose infos carry ``stl_signals``.
        grounded: the filtered grounded bank with its reward definition (``build_reward``);
            may be None only for ``reward_mode="native"``.
        reward_mode: ``stl``, ``stl+native`` or ``native``.
        lambda_local, lambda_progress: override the artifact's ``lambda_L`` / ``lambda_P``.

    ``step`` returns the env's tuple with the chosen reward (float32 on the env reward's device)
    and ``info["stl"]`` = ``{"reward", "local", "progress", "stage", "robustness"}``: the STL
    reward and its terms ``[N]``, the backbone's progress stage ``[N]`` after this step, and the
    rolling robustness ``[N]`` of each local formula by candidate id. :attr:`stl_seconds` is the
    running total of seconds spent computing the STL reward (signals to reward tensors),
    :attr:`stl_steps` the vector steps scored.
    """

    def __init__(
        self,
        env: Any,
        grounded: GroundedBank | None,
        reward_mode: str = "stl",
        *,
        lambda_local: float | None = None,
        lambda_progress: float | None = None,
    ) -> None:
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode must be one of {REWARD_MODES}, got {reward_mode!r}")
        if grounded is None and reward_mode != "native":
            raise ValueError(f"reward_mode {reward_mode!r} needs a grounded bank")
        self.env = env
        self.num_envs = int(env.num_envs)
        self.reward_mode = reward_mode
        self.reward = None if grounded is None else TwoTimescaleReward(
            grounded, self.num_envs, lambda_L=lambda_local, lambda_P=lambda_progress,
            keep_history=True)
        self.formulas: list[str] = [] if self.reward is None else list(self.reward.local_ids)
        self.stl_seconds = 0.0
        self.stl_steps = 0

    def __getattr__(self, name: str) -> Any:
        if name == "env":
            raise AttributeError(name)
        return getattr(self.env, name)

    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env and the monitors (only ``options["env_idx"]``'s for a partial reset)."""
        if options:
            obs, info = self.env.reset(seed=seed, options=options)
        else:
            obs, info = self.env.reset(seed=seed)
        if self.reward is not None:
            mask = None
            if options and "env_idx" in options:
                mask = np.zeros(self.num_envs, dtype=np.bool_)
                mask[_numpy(options["env_idx"]).astype(np.int64)] = True
            self.reward.reset(mask)
        return obs, info

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        obs, native, terminated, truncated, info = self.env.step(actions)
        if self.reward is None:
            return obs, native, terminated, truncated, info
        started = time.perf_counter()
        done = done_mask(info, self.num_envs)
        scored = self.reward.step(scored_signals(info, done))
        if done.any():
            self.reward.reset(done)
        device = native.device if isinstance(native, torch.Tensor) else torch.device("cpu")
        info["stl"] = self._info(scored, device)
        stl = info["stl"]["reward"]
        self.stl_seconds += time.perf_counter() - started
        self.stl_steps += 1
        if self.reward_mode == "stl":
            return obs, stl, terminated, truncated, info
        native_tensor = torch.as_tensor(native, dtype=torch.float32, device=device)
        if self.reward_mode == "stl+native":
            return obs, native_tensor + stl, terminated, truncated, info
        return obs, native, terminated, truncated, info

    def get_state(self) -> dict[str, Any]:
        """The env's state (its ``get_state``) and the monitors' (:meth:`TwoTimescaleReward.state`),
        for a checkpoint from which training continues mid-episode."""
        get_state = getattr(self.env, "get_state", None)
        if not callable(get_state):
            raise AttributeError(f"{type(self.env).__name__} has no get_state: its simulator "
                                 f"state cannot be saved")
        return {"reward_mode": self.reward_mode, "env": get_state(),
                "reward": None if self.reward is None else self.reward.state()}

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Continue from :meth:`get_state` of a wrapper with the same reward mode and bank."""
        if state["reward_mode"] != self.reward_mode:
            raise ValueError(f"the state was saved with reward_mode {state['reward_mode']!r}, "
                             f"this wrapper has {self.reward_mode!r}")
        if (state["reward"] is None) != (self.reward is None):
            raise ValueError("the state and this wrapper differ in having a grounded bank")
        set_state = getattr(self.env, "set_state", None)
        if not callable(set_state):
            raise AttributeError(f"{type(self.env).__name__} has no set_state")
        if self.reward is not None:
            self.reward.load_state(state["reward"])
        set_state(state["env"])

    def _info(self, scored: RewardStep, device: torch.device) -> dict[str, Any]:
        def tensor(array: npt.ArrayLike, dtype: torch.dtype = torch.float32) -> torch.Tensor:
            return torch.as_tensor(np.asarray(array), dtype=dtype, device=device)

        return {
            "reward": tensor(scored.reward),
            "local": tensor(scored.local),
            "progress": tensor(scored.progress),
            "stage": tensor(scored.stage, torch.int64),
            "robustness": {c: tensor(scored.robustness[:, i]) for i, c in enumerate(self.formulas)},
        }

    def close(self) -> None:
        self.env.close()
