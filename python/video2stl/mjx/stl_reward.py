"""The paper's locomotion STL reward inside a jitted Brax step (Sec. 5.1; Appendix "Reward
Construction"), one env per call — Brax vmaps it.

:class:`LocomotionSTLReward` computes exactly what :class:`video2stl.locomotion_reward.
LocomotionReward` computes with the Rust kernel, from the same :class:`~video2stl.
locomotion_reward.LocomotionRewardSpec`: margins of the grounded predicates
(:mod:`video2stl.mjx.locomotion_margins`), one trailing-window ring buffer per gait mode, the
walk/trot/bound hysteresis, and the preset's aggregation (GPT/Qwen weighted tanh mean with the
warm-up gate, safety, tracking and action-rate terms; Gemini's group soft-min). The robustness
of the windows comes from one of two backends:

* ``"jax"`` — :class:`video2stl.mjx.stl_jax.RollingProgram`, pure ``jnp``;
* ``"callback"`` — ``jax.pure_callback`` into the Rust kernel (``Bank.robustness`` at
  ``t = 0`` of each trailing window, envs batched by window length) on the whole
  ``[B, W, P]`` batch at once (``vmap_method="broadcast_all"``, so Brax's vmap, and pmap over
  devices, make one host call per device and step). The ring buffers stay in the JAX state.

Every state leaf has a fixed shape from :meth:`init`; :meth:`reset_where` clears exactly the
envs that are done (Brax's AutoReset does not).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import numpy.typing as npt

import video2stl as v2s
from video2stl.datasets import LOCOMOTION_SIGNALS
from video2stl.grounding.artifact import GroundedBank
from video2stl.grounding.quantiles import GroundingError
from video2stl.locomotion_reward import LocomotionRewardSpec, SpeedSource, term_names
from video2stl.mjx.locomotion_margins import Frame, MarginProgram
from video2stl.mjx.stl_jax import RollingProgram, RollingState, reset_where, smin_sp

Array = jax.Array
Backend = Literal["jax", "callback"]
BACKENDS: tuple[Backend, ...] = ("jax", "callback")


class RewardState(NamedTuple):
    """Per-env reward state: one ring buffer per gait mode, the previous and the episode's
    first signal sample, samples since the reset (capped at the warm-up) and the mode index."""

    rolling: tuple[RollingState, ...]
    previous: dict[str, Array]
    first: dict[str, Array]
    steps: Array
    mode: Array


class LocomotionSTLReward:
    """The locomotion reward of a filtered, reward-ready grounded bank, in JAX.

    ``reward.init() -> RewardState``; ``reward.step(state, signals, action, prev_action) ->
    (state, r, terms)`` with ``signals`` the LOCOMOTION_SIGNALS sample of the current step (no
    batch axis) and ``terms`` a dict of scalars (:attr:`term_names`);
    ``reward.reset_where(done, state) -> state``.
    """

    def __init__(self, grounded: GroundedBank, backend: Backend = "jax",
                 speed_source: SpeedSource = "measured", dtype: type = jnp.float32,
                 spec_weight: float | None = None) -> None:
        if backend not in BACKENDS:
            raise GroundingError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
        self.backend = backend
        self.dtype = dtype
        self.spec = LocomotionRewardSpec.from_artifact(grounded, speed_source, spec_weight)
        self.predicates = self.spec.predicates
        self.term_names = term_names(self.spec)
        self._margins = [
            MarginProgram(m.records, m.preset.swing_mirrors_contact if m.preset else False)
            for m in self.spec.modes
        ]
        self._programs = [RollingProgram(m.formulas, m.model.predicates, m.window,
                                         self.spec.semantics) for m in self.spec.modes]
        self._banks = [v2s.Bank(m.formulas, predicates=m.model.predicates)
                       for m in self.spec.modes]
        self._cap = max(self.spec.warmup_steps, 1)

    @property
    def num_formulas(self) -> int:
        return len(self.spec.local_ids)

    @property
    def windows(self) -> list[int]:
        """The trailing window ``H`` of each gait mode."""
        return [p.window for p in self._programs]

    def init(self) -> RewardState:
        signals = {name: jnp.zeros(shape, dtype=self.dtype)
                   for name, shape in LOCOMOTION_SIGNALS.items()}
        return RewardState(
            rolling=tuple(p.init(self.dtype) for p in self._programs),
            previous=signals, first=dict(signals),
            steps=jnp.zeros((), dtype=jnp.int32), mode=jnp.zeros((), dtype=jnp.int32),
        )

    def reset_where(self, done: Array, state: RewardState) -> RewardState:
        """``state`` with the envs where ``done`` started over (``done`` scalar or ``[B]``)."""
        return reset_where(done, state, self.init())

    def step(self, state: RewardState, signals: Mapping[str, Array], action: Array,
             prev_action: Array) -> tuple[RewardState, Array, dict[str, Array]]:
        now = self._signals(signals)
        action, prev_action = jnp.asarray(action, self.dtype), jnp.asarray(prev_action, self.dtype)
        if action.ndim != 1 or action.shape != prev_action.shape:
            raise GroundingError(f"action and prev_action must be [A] vectors of one shape, got "
                                 f"{action.shape} and {prev_action.shape}")
        fresh = state.steps == 0
        previous = {k: jnp.where(fresh, now[k], state.previous[k]) for k in now}
        first = {k: jnp.where(fresh, now[k], state.first[k]) for k in now}
        frame = Frame(now=now, previous=previous, first=first, has_previous=~fresh)
        mode = self._next_mode(jnp.where(fresh, 0, state.mode), now)
        rolling = tuple(p.push(r, m(frame)) for p, r, m in
                        zip(self._programs, state.rolling, self._margins, strict=True))
        rho = self._robustness(rolling)[mode]
        reward, terms = self._aggregate(rho, mode, state.steps, now, action, prev_action)
        new_state = RewardState(rolling=rolling, previous=now, first=first,
                                steps=jnp.minimum(state.steps + 1, self._cap), mode=mode)
        return new_state, reward, terms

    def robustness(self, state: RewardState) -> Array:
        """``[modes, F]`` robustness of every mode's trailing window in ``state``."""
        return self._robustness(state.rolling)

    def _signals(self, signals: Mapping[str, Array]) -> dict[str, Array]:
        out = {}
        for name, shape in LOCOMOTION_SIGNALS.items():
            if name not in signals:
                raise GroundingError(f"signal {name!r} is missing; got {sorted(signals)}")
            value = jnp.asarray(signals[name], self.dtype)
            if value.shape != shape:
                raise GroundingError(f"signal {name!r} must have shape {shape} (one env), got "
                                     f"{value.shape}")
            out[name] = value
        return out

    def _next_mode(self, previous: Array, now: Mapping[str, Array]) -> Array:
        switch = self.spec.switch
        if switch is None:
            return jnp.zeros((), jnp.int32)
        name = "base_lin_vel" if self.spec.speed_source == "measured" else "command"
        speed = jnp.abs(now[name][0])
        mode = jnp.zeros((), jnp.int32)
        for k in range(1, len(switch.modes)):
            held = (speed >= switch.entry[k - 1]) | ((previous >= k) & (speed >= switch.exit[k - 1]))
            mode = jnp.where(held, k, mode)
        return mode

    def _robustness(self, rolling: Sequence[RollingState]) -> Array:
        if self.backend == "jax":
            return jnp.stack([p.evaluate(r) for p, r in zip(self._programs, rolling, strict=True)])
        windows = [p.window_rows(r) for p, r in zip(self._programs, rolling, strict=True)]
        shape = jax.ShapeDtypeStruct(  # type: ignore[no-untyped-call]
            (len(self._programs), self.num_formulas), self.dtype)
        args = [w for w, _ in windows] + [n for _, n in windows]
        result: Array = jax.pure_callback(self._host_robustness, shape, *args,
                                          vmap_method="broadcast_all")
        return result

    def _host_robustness(self, *args: npt.NDArray[np.generic]) -> npt.NDArray[np.generic]:
        modes = len(self._banks)
        windows, lengths = args[:modes], args[modes:]
        batch = np.shape(lengths[0])
        out = np.empty((int(np.prod(batch, dtype=np.int64)), modes, self.num_formulas))
        for m, (bank, window, length) in enumerate(zip(self._banks, windows, lengths,
                                                       strict=True)):
            rows = np.asarray(window).reshape((-1,) + np.shape(window)[len(batch):])
            out[:, m] = window_robustness(bank, rows, np.asarray(length).reshape(-1),
                                          self.spec.semantics)
        return out.reshape(batch + (modes, self.num_formulas)).astype(self.dtype)

    def _aggregate(self, rho: Array, mode: Array, steps: Array, now: Mapping[str, Array],
                   action: Array, prev_action: Array) -> tuple[Array, dict[str, Array]]:
        spec = self.spec
        terms: dict[str, Array] = {"mode": mode.astype(self.dtype)}
        if spec.groups is not None:
            stl = jnp.zeros((), self.dtype)
            for group in spec.groups:
                rho_g = smin_sp(rho[jnp.asarray(group.members)], spec.group_beta, 0)
                weight = jnp.asarray(group.weights, self.dtype)[mode]
                terms[f"group_{group.name}"] = rho_g
                stl = stl + weight * jnp.tanh(rho_g / group.alpha)
            terms["stl"] = stl
            return spec.lambda_stl * stl, terms
        weights = jnp.asarray(spec.weights, self.dtype)
        aggregate = jnp.sum(weights * jnp.tanh(rho / jnp.asarray(spec.scales, self.dtype)))
        aggregate = aggregate / float(spec.weights.sum())
        terms["spec"] = aggregate
        aux = spec.auxiliary
        if aux is None:
            return spec.lambda_stl * aggregate, terms
        tau = now["joint_torque"]
        gate = (steps >= spec.warmup_steps).astype(self.dtype)
        safety = aux.safety_weight * jnp.tanh(
            jnp.min((aux.tau_max - jnp.abs(tau)) / aux.tau_max) / aux.safety_scale)
        effort = -aux.torque_effort * jnp.sum(tau**2)
        stl = aux.spec_weight * gate * aggregate + safety + effort
        velocity, command = now["base_lin_vel"], now["command"]
        linear = jnp.exp(-jnp.sum((velocity[:2] - command[:2]) ** 2) / aux.tracking_sigma)
        angular = jnp.exp(-((now["base_ang_vel"][2] - command[2]) ** 2) / aux.tracking_sigma)
        rate = jnp.sum((action - prev_action) ** 2)
        terms.update(gate=gate, safety=safety, effort=effort, stl=stl, tracking_lin=linear,
                     tracking_ang=angular, action_rate=rate)
        reward = (spec.lambda_stl * stl + aux.linear_tracking * linear
                  + aux.angular_tracking * angular + aux.action_rate * rate)
        return reward, terms


def window_robustness(bank: v2s.Bank, windows: npt.NDArray[np.generic],
                      lengths: npt.NDArray[np.integer], semantics: v2s.Boltzmann | str
                      ) -> npt.NDArray[np.float64]:
    """``[N, F]`` robustness at the start of ``windows[i, :lengths[i]]`` by the Rust kernel.

    A window of length ``L`` is a whole trace of ``L`` samples, so ``Bank.robustness`` at
    ``t = 0`` of ``windows[i, :L]`` is its rolling value; the envs are batched by length (all
    full windows in one call, the windows of episodes' first steps by their length).
    """
    out = np.full((windows.shape[0], len(bank)), np.nan)
    data = np.ascontiguousarray(windows, dtype=np.float64)
    for length in np.unique(lengths[lengths > 0]):
        chosen = np.flatnonzero(lengths == length)
        out[chosen] = bank.robustness(data[chosen, : int(length)], semantics=semantics)[:, 0]
    return out
