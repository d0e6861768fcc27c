"""Brax PPO on the MJX joystick env, in runs that resume from a checkpoint (paper Sec. 5.1).

:class:`PPOSettings` defaults are the paper's (Appendix "Hyperparameters and Domain
Randomization"): 400M env steps, unroll 30, 32 minibatches, 4 updates per batch, gamma 0.955,
learning rate 1.5e-4, entropy 0.004, 8192 envs, batch 256; friction and actuator-gain
randomisation. The policy is Brax's tanh-Gaussian MLP (4 x 128, the same for every reward).

:func:`train` trains towards ``settings.num_timesteps`` in one process run of at most
``max_seconds``: it saves ``RUN_DIR/checkpoint.pkl`` (normaliser, policy and value parameters)
every ``checkpoint_every`` env steps and ``RUN_DIR/progress.json`` (env steps done, wall time,
env-steps/s, every run's command line), and a later call with the same ``RUN_DIR`` continues
from there, so a long budget is cut into runs of under 10 minutes. The Adam state is not kept
across runs (Brax's ``restore_params`` restores parameters only). Every run uses the same seed:
Brax bakes the randomised systems into the compiled programs as constants, so with an unchanged
seed a resumed run finds them in JAX's persistent compilation cache
(``JAX_COMPILATION_CACHE_DIR``) instead of compiling again. TensorBoard logs go to
``RUN_DIR/tensorboard``. Brax's training evaluation scores every saved chunk; the one with the
highest eval episode reward so far is copied to ``RUN_DIR/best.pkl`` and recorded as
``progress["best"]`` (env steps, eval reward), so a run whose last chunk regressed can still be
evaluated at its best (chunks saved before a run directory had ``best.pkl`` are not among the
candidates). For the STL reward, :func:`stl_step_share` measures the STL term's
share of the env step time by timing the jitted, vmapped env step with and without it.
"""

from __future__ import annotations

import functools
import json
import math
import os
import pickle
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from brax.training.acme import running_statistics
from brax.training.agents.ppo import networks as ppo_networks
from brax.training.agents.ppo import train as ppo

from video2stl.mjx import brax_compat
from video2stl.mjx.joystick_env import FRAME_SIZE, JoystickEnv, domain_randomize
from video2stl.mjx.ppo_settings import PPOSettings
from video2stl.spec.atomic_io import open_atomic, write_bytes_atomic, write_json_atomic

brax_compat.install()  # brax looks jax.device_put_replicated up at call time

CHECKPOINT = "checkpoint.pkl"
BEST = "best.pkl"
PROGRESS = "progress.json"
RUN_IDENTITY = ("reward", "spec_weight")
"""Run-record keys a resumed run must share with the runs before it in the same directory."""
Params = tuple[Any, Any, Any]
"""(normaliser state, policy parameters, value parameters) as Brax PPO returns them."""


@dataclass
class TrainResult:
    """What one :func:`train` call did."""

    env_steps: int
    finished: bool
    run_seconds: float
    env_steps_per_second: float
    progress: dict[str, Any] = field(default_factory=dict)


class _BudgetReached(Exception):
    """Raised from Brax's progress callback to end a run at its wall-time budget."""


def network_factory(settings: PPOSettings) -> Callable[..., Any]:
    return functools.partial(
        ppo_networks.make_ppo_networks,
        policy_hidden_layer_sizes=settings.policy_hidden,
        value_hidden_layer_sizes=settings.value_hidden,
    )


def _write_pickle_atomic(path: Path, value: Any) -> None:
    with open_atomic(path) as handle:
        pickle.dump(value, handle, protocol=pickle.HIGHEST_PROTOCOL)


def save_params(path: str | os.PathLike[str], params: Params, meta: Mapping[str, Any]) -> None:
    """Write ``params`` (as numpy arrays) and ``meta`` to ``path`` atomically."""
    host = jax.tree_util.tree_map(np.asarray, params)
    _write_pickle_atomic(Path(path), {"params": host, "meta": dict(meta)})


def load_params(path: str | os.PathLike[str]) -> tuple[Params, dict[str, Any]]:
    """Read a file written by :func:`save_params`: ``(params, meta)``."""
    source = Path(path)
    if not source.is_file():
        raise FileNotFoundError(f"policy checkpoint {str(source)!r} does not exist")
    with open(source, "rb") as handle:
        payload = pickle.load(handle)
    if not isinstance(payload, dict) or "params" not in payload or "meta" not in payload:
        raise ValueError(f"{source}: not a video2stl policy checkpoint (keys params, meta)")
    params = jax.tree_util.tree_map(jnp.asarray, payload["params"])
    restored: Params = tuple(params)
    return restored, dict(payload["meta"])


def make_inference(env: JoystickEnv, params: Params, meta: Mapping[str, Any],
                   deterministic: bool = True) -> Callable[[jax.Array, jax.Array], Any]:
    """The policy ``(obs, key) -> (action, extras)`` of a checkpoint, for one env or a batch."""
    settings = PPOSettings(**_settings_fields(meta["settings"]))
    network = network_factory(settings)(
        FRAME_SIZE * env.config.obs_history, env.action_size,
        preprocess_observations_fn=running_statistics.normalize,
    )
    policy: Callable[[jax.Array, jax.Array], Any] = ppo_networks.make_inference_fn(network)(
        params, deterministic=deterministic)
    return policy


def _settings_fields(record: Mapping[str, Any]) -> dict[str, Any]:
    values = dict(record)
    for name in ("policy_hidden", "value_hidden"):
        values[name] = tuple(values[name])
    return values


def keep_best(run_dir: Path, progress: dict[str, Any], env_steps: int, reward: float) -> bool:
    """Copy ``run_dir``'s checkpoint (just saved at ``env_steps``) to :data:`BEST` and record it
    in ``progress["best"]`` when its training eval ``reward`` beats the best kept so far; a
    non-finite reward (no evaluation) never does. Returns whether it was kept."""
    best = progress.get("best")
    if not math.isfinite(reward) or (best is not None and reward <= float(best["eval_reward"])):
        return False
    write_bytes_atomic(run_dir / BEST, (run_dir / CHECKPOINT).read_bytes())
    progress["best"] = {"env_steps": env_steps, "eval_reward": reward}
    return True


def _read_progress(run_dir: Path) -> dict[str, Any]:
    path = run_dir / PROGRESS
    if not path.is_file():
        return {"env_steps": 0, "wall_seconds": 0.0, "runs": [], "finished": False}
    loaded: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return loaded


def branch(source: str | os.PathLike[str], run_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """Start the new run ``run_dir`` from another run's checkpoint ``source``: its parameters
    (normaliser, policy, value) and its env-step count carry over, and ``progress.json`` says
    where it branched (an ablation that shares the first steps of a run). Returns the progress
    record; :func:`train` then continues the branch like any run."""
    root = Path(run_dir)
    if (root / CHECKPOINT).exists() or (root / PROGRESS).exists():
        raise ValueError(f"{root} already holds a run; a branch starts a new run directory")
    params, meta = load_params(source)
    if "env_steps" not in meta:
        raise ValueError(f"{source}: the checkpoint records no env_steps")
    root.mkdir(parents=True, exist_ok=True)
    save_params(root / CHECKPOINT, params, meta)
    progress = {"env_steps": int(meta["env_steps"]), "wall_seconds": 0.0, "runs": [],
                "finished": False,
                "branched_from": {"checkpoint": str(source), "env_steps": int(meta["env_steps"]),
                                  "reward_mode": meta.get("reward_mode")}}
    write_json_atomic(root / PROGRESS, progress)
    return progress


def train(
    env: JoystickEnv,
    settings: PPOSettings,
    run_dir: str | os.PathLike[str],
    max_seconds: float = math.inf,
    extra_progress: Mapping[str, Any] | None = None,
    log: Callable[[str], None] = print,
) -> TrainResult:
    """Train towards ``settings.num_timesteps`` from ``run_dir``'s checkpoint (see module doc).

    Stops after the first checkpoint past ``max_seconds`` of this run; returns what was done.
    """
    from tensorboardX import SummaryWriter

    root = Path(run_dir)
    root.mkdir(parents=True, exist_ok=True)
    progress = _read_progress(root)
    done_steps = int(progress["env_steps"])
    remaining = settings.num_timesteps - done_steps
    progress["settings"] = asdict(settings)
    if remaining <= 0:
        progress["finished"] = True
        write_json_atomic(root / PROGRESS, progress)
        return TrainResult(done_steps, True, 0.0, 0.0, progress)

    extra = dict(extra_progress or {})
    last = (progress.get("runs") or [{}])[-1]
    for key in RUN_IDENTITY:
        if progress.get("runs") and last.get(key) != extra.get(key):
            raise ValueError(f"{root} was trained with {key} {last.get(key)!r}; this run asks "
                             f"for {extra.get(key)!r} (use another run directory)")
    restore = None
    if (root / CHECKPOINT).is_file():
        restore, _ = load_params(root / CHECKPOINT)
        log(f"resuming from {root / CHECKPOINT} at {done_steps} env steps")
    chunks = max(1, math.ceil(remaining / settings.checkpoint_every))
    writer = SummaryWriter(str(root / "tensorboard"))
    started = time.monotonic()
    run_record: dict[str, Any] = {
        "command": " ".join(sys.argv), "started_env_steps": done_steps,
        "machine": _machine(), **extra,
    }
    prior_wall = float(progress.get("wall_seconds", 0.0))
    state: dict[str, Any] = {"steps": 0, "sps": []}

    def save_progress() -> None:
        write_json_atomic(root / PROGRESS, progress | {"runs": [*progress["runs"], run_record]})

    def on_params(step: int, make_policy: Any, params: Params) -> None:
        if step == 0:
            return
        total = done_steps + step
        save_params(root / CHECKPOINT, params, {"env_steps": total, "settings": asdict(settings),
                                                "reward_mode": env.reward_mode,
                                                "obs_history": env.config.obs_history})
        state["steps"] = step
        progress["env_steps"] = total
        progress["wall_seconds"] = prior_wall + time.monotonic() - started
        save_progress()

    def on_progress(step: int, metrics: Mapping[str, Any]) -> None:
        total = done_steps + step
        scalars = {k: float(np.asarray(v)) for k, v in metrics.items()
                   if np.asarray(v).size == 1}
        for name, value in scalars.items():
            writer.add_scalar(name, value, total)
        if "training/sps" in scalars:
            state["sps"].append(scalars["training/sps"])
        reward = scalars.get("eval/episode_reward", float("nan"))
        log(f"env steps {total:,}  eval reward {reward:.3f}  "
            f"env-steps/s {scalars.get('training/sps', float('nan')):,.0f}  "
            f"wall {time.monotonic() - started:.0f}s")
        writer.flush()
        if step > 0 and keep_best(root, progress, total, reward):
            save_progress()
        if step > 0 and time.monotonic() - started > max_seconds:
            raise _BudgetReached

    randomization = (functools.partial(domain_randomize) if settings.domain_randomization
                     else None)
    finished = False
    try:
        ppo.train(
            environment=env,
            num_timesteps=remaining,
            num_evals=chunks + 1,
            num_envs=settings.num_envs,
            batch_size=settings.batch_size,
            unroll_length=settings.unroll_length,
            num_minibatches=settings.num_minibatches,
            num_updates_per_batch=settings.num_updates_per_batch,
            discounting=settings.discounting,
            learning_rate=settings.learning_rate,
            entropy_cost=settings.entropy_cost,
            episode_length=settings.episode_length,
            reward_scaling=settings.reward_scaling,
            normalize_observations=True,
            network_factory=network_factory(settings),
            randomization_fn=randomization,
            num_eval_envs=settings.num_eval_envs,
            run_evals=settings.run_evals,
            seed=settings.seed,
            restore_params=restore,
            progress_fn=on_progress,
            policy_params_fn=on_params,
        )
        finished = True
    except _BudgetReached:
        log(f"time budget of {max_seconds:.0f}s reached; checkpoint at "
            f"{done_steps + state['steps']:,} env steps")
    finally:
        writer.close()
    elapsed = time.monotonic() - started
    run_record.update({"env_steps": state["steps"], "seconds": elapsed,
                       "brax_env_steps_per_second": state["sps"]})
    progress["runs"] = [*progress["runs"], run_record]
    progress["wall_seconds"] = prior_wall + elapsed
    progress["finished"] = finished
    write_json_atomic(root / PROGRESS, progress)
    sps = float(np.mean(state["sps"])) if state["sps"] else 0.0
    return TrainResult(done_steps + state["steps"], finished, elapsed, sps, progress)


def _machine() -> str:
    import platform

    devices = jax.devices()
    return f"{platform.node()}: {len(devices)} x {devices[0].device_kind} ({jax.default_backend()})"


def stl_step_share(stl_env: JoystickEnv, base_env: JoystickEnv, num_envs: int = 1024,
                   steps: int = 50, seed: int = 0) -> dict[str, float]:
    """Share of the env step time taken by the STL term.

    Times ``steps`` jitted, vmapped env steps (zero actions, inside one ``lax.scan``) of
    ``stl_env`` and of ``base_env`` (the same env with the heuristic reward) after compiling
    each; returns both times per step and ``share = 1 - t_base / t_stl``.
    """
    def seconds_per_step(env: JoystickEnv) -> float:
        keys = jax.random.split(jax.random.PRNGKey(seed), num_envs)
        state = jax.device_put(jax.jit(jax.vmap(env.reset))(keys))
        action = jnp.zeros((num_envs, env.action_size))

        @jax.jit
        def run(s: Any) -> Any:
            def body(c: Any, _: Any) -> tuple[Any, None]:
                return jax.vmap(env.step)(c, action), None

            return jax.lax.scan(body, s, None, length=steps)[0]

        jax.block_until_ready(run(state))  # type: ignore[no-untyped-call]
        started = time.perf_counter()
        jax.block_until_ready(run(state))  # type: ignore[no-untyped-call]
        return (time.perf_counter() - started) / steps

    t_stl = seconds_per_step(stl_env)
    t_base = seconds_per_step(base_env)
    return {"stl_step_seconds": t_stl, "base_step_seconds": t_base,
            "stl_share": max(0.0, 1.0 - t_base / t_stl), "num_envs": float(num_envs),
            "env_steps_per_second_stl": num_envs / t_stl,
            "env_steps_per_second_base": num_envs / t_base}
