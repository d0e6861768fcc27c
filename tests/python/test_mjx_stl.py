"""The JAX STL reward (issue 8): rolling semantics == the Rust kernel, reward == the numpy
reward, resets, the callback backend, and both backends over 2 host devices."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_grounding_synthetic import trot_like

import video2stl as v2s
from video2stl.filtering import filter_bank
from video2stl.grounding import GroundedBank, GroundingError, ground_bank, preset
from video2stl.locomotion_reward import LocomotionReward
from video2stl.reward import build_reward
from video2stl.spec.banks import load_embedded
from video2stl.testing.strategies import formula_cases, margin_arrays

pytestmark = pytest.mark.mjx
jax = pytest.importorskip("jax")
jnp = jax.numpy

from video2stl.mjx.stl_jax import RollingProgram
from video2stl.mjx.stl_reward import LocomotionSTLReward

ATOMS = (("pred", "a", ()), ("pred", "b", ()), ("pred", "Contact", ("front_left",)))
STEPS, ENVS = 60, 3
RESET_AT, RESET_ENV = 47, 1


def _scan_rolling(program: RollingProgram) -> Callable[..., jax.Array]:
    """One compiled pass over a whole ``[T, B, P]`` trace with resets ``[T, B]`` (applied
    before the step's push, as ``RollingMonitor.reset`` then ``push``)."""

    def run(x: jax.Array, resets: jax.Array) -> jax.Array:
        init = jax.vmap(lambda _: program.init(x.dtype))(jnp.arange(x.shape[1]))

        def body(state, inputs):  # type: ignore[no-untyped-def]
            row, done = inputs
            state = program.reset_where(done, state)
            state, out = jax.vmap(program.step)(state, row)
            return state, out

        return jax.lax.scan(body, init, (x, resets))[1]

    return jax.jit(run)


@st.composite
def _banks(draw: st.DrawFn) -> tuple[list[v2s.Formula], int, np.ndarray, np.ndarray]:
    cases = draw(st.lists(formula_cases(ATOMS, max_leaves=5, max_bound=5), min_size=1,
                          max_size=3))
    formulas = [v2s.parse(c.text, params=c.params) for c in cases]
    window = draw(st.integers(0, 9))
    steps = draw(st.integers(1, 14))
    predicates = v2s.Bank(formulas).predicates
    x = draw(margin_arrays((steps, 2, len(predicates)), allow_infinity=True))
    resets = draw(st.lists(st.lists(st.booleans(), min_size=2, max_size=2), min_size=steps,
                           max_size=steps))
    x = x.astype(np.float32)
    # XLA flushes float32 subnormals to zero on CPU and GPU, so the JAX path sees such a margin
    # as 0 while the kernel keeps its sign; margins here are normal floats or zero.
    x[np.abs(x) < np.finfo(np.float32).tiny] = 0.0
    return formulas, window, x, np.array(resets, dtype=bool)


def _kernel_rolling(bank: v2s.Bank, window: int, semantics: v2s.Semantics,
                    x: np.ndarray, resets: np.ndarray) -> np.ndarray:
    monitor = v2s.RollingMonitor(bank, num_envs=x.shape[1], window=window, semantics=semantics)
    out = []
    for t in range(x.shape[0]):
        monitor.reset(resets[t])
        out.append(monitor.push(x[t]))
    return np.stack(out)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=_banks(), beta=st.sampled_from((0.5, 3.0, 20.0)))
def test_rolling_program_equals_the_kernel_hard_and_smooth(
    case: tuple[list[v2s.Formula], int, np.ndarray, np.ndarray], beta: float
) -> None:
    formulas, window, x, resets = case
    bank = v2s.Bank(formulas)
    for semantics in ("hard", v2s.Boltzmann(beta=beta, beta_temporal=2.0 * beta)):
        program = RollingProgram(formulas, bank.predicates, window, semantics)
        got = np.asarray(_scan_rolling(program)(jnp.asarray(x), jnp.asarray(resets)),
                         dtype=np.float64)
        want = _kernel_rolling(bank, window, semantics, x, resets)
        assert np.array_equal(np.sign(got), np.sign(want)), (semantics, got, want)
        if semantics == "hard":
            assert np.array_equal(got, want)
        else:
            np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5)


def test_rolling_program_respects_episode_starts_on_long_traces() -> None:
    text = ["G_[0,6](F_[0,4](a AND NOT b)) AND F_[2,9](b)", "a -> G_[1,3](b OR a)", "b"]
    bank = v2s.Bank(text)
    rng = np.random.default_rng(4)
    x = rng.normal(size=(STEPS, ENVS, 2)).astype(np.float32)
    resets = np.zeros((STEPS, ENVS), dtype=bool)
    resets[RESET_AT, RESET_ENV] = resets[9, 0] = True
    for semantics in ("hard", v2s.Boltzmann(beta=4.0)):
        program = RollingProgram(text, bank.predicates, 12, semantics)
        got = np.asarray(_scan_rolling(program)(jnp.asarray(x), jnp.asarray(resets)))
        want = _kernel_rolling(bank, 12, semantics, x, resets)
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)


def test_rolling_program_reset_where_clears_only_done_envs() -> None:
    program = RollingProgram(["F_[0,3](a)"], ["a"], 3)
    state = jax.vmap(lambda _: program.init())(jnp.arange(3))
    for value in (1.0, 2.0):
        state = jax.vmap(program.push)(state, jnp.full((3, 1), value))
    cleared = program.reset_where(jnp.array([False, True, False]), state)
    fresh = program.init()
    assert np.array_equal(cleared.length, [2, 0, 2]) and np.array_equal(cleared.head, [2, 0, 2])
    assert np.array_equal(cleared.rows[1], fresh.rows)
    assert np.array_equal(cleared.rows[0], state.rows[0])
    assert np.array_equal(cleared.rows[2], state.rows[2])


def test_rolling_program_errors_name_the_input() -> None:
    with pytest.raises(KeyError, match="'c'"):
        RollingProgram(["F_[0,2](c)"], ["a"], 3)
    with pytest.raises(ValueError, match="window"):
        RollingProgram(["a"], ["a"], -1)
    with pytest.raises(KeyError, match="unbound"):
        RollingProgram([v2s.parse("F_[0,h](a)")], ["a"], 3)
    with pytest.raises(ValueError, match="shape"):
        program = RollingProgram(["a"], ["a"], 2)
        program.push(program.init(), jnp.zeros(2))


def _paper_bank(name: str) -> dict[str, str]:
    """The validator-accepted candidates of the paper's bank (GPT phi11, Qwen phi11 rejected)."""
    return {c: str(f) for c, f in load_embedded(f"locomotion_{name}").formulas().items()}


@pytest.fixture(scope="module", params=["gpt", "qwen", "gemini"])
def rewarded(request: pytest.FixtureRequest) -> GroundedBank:
    data = trot_like(count=6, length=120, seed=5)
    grounded = ground_bank(_paper_bank(request.param), data, bank_name=request.param,
                           dataset_path="synthetic", locomotion_preset=preset(request.param))
    return build_reward(filter_bank(grounded, data, alpha=0.0), data)


def _gait_signals(steps: int, envs: int) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Synthetic trot signals ``[T, B, ...]`` whose forward speed sweeps 0 -> 2 -> 0 m/s (every
    gait mode, both hysteresis directions), and actions ``[T + 1, B, 12]``."""
    trajectories = trot_like(count=envs, length=steps, seed=9).trajectories
    signals = {k: np.stack([t.signals[k] for t in trajectories], axis=1).astype(np.float32)
               for k in trajectories[0].signals}
    sweep = np.concatenate([np.linspace(0.0, 2.0, steps // 2), np.linspace(2.0, 0.0,
                                                                          steps - steps // 2)])
    signals["base_lin_vel"][:, :, 0] += (sweep - 0.8)[:, None].astype(np.float32)
    actions = np.random.default_rng(2).normal(size=(steps + 1, envs, 12)).astype(np.float32)
    return signals, actions


def _scan_reward(reward: LocomotionSTLReward) -> Callable[..., tuple[object, tuple[jax.Array, dict[str, jax.Array]]]]:
    """One compiled pass over ``[T, B, ...]`` signals with resets ``[T, B]`` applied before
    each step; returns the final state and the per-step rewards and terms."""

    def run(signals, actions, resets):  # type: ignore[no-untyped-def]
        envs = resets.shape[1]
        init = jax.vmap(lambda _: reward.init())(jnp.arange(envs))

        def body(state, inputs):  # type: ignore[no-untyped-def]
            sample, action, prev, done = inputs
            state = reward.reset_where(done, state)
            state, r, terms = jax.vmap(reward.step)(state, sample, action, prev)
            return state, (r, terms)

        return jax.lax.scan(body, init, (signals, actions[1:], actions[:-1], resets))

    return jax.jit(run)


def _numpy_reward(grounded: GroundedBank, signals: dict[str, np.ndarray], actions: np.ndarray,
                  resets: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    reference = LocomotionReward(grounded, num_envs=resets.shape[1])
    rewards, terms = [], []
    for t in range(resets.shape[0]):
        reference.reset(resets[t])
        step = reference.step({k: v[t] for k, v in signals.items()}, actions[t + 1], actions[t])
        rewards.append(step.reward)
        terms.append(step.terms)
    return np.stack(rewards), {k: np.stack([s[k] for s in terms]) for k in terms[0]}


def _resets() -> np.ndarray:
    resets = np.zeros((STEPS * 2, ENVS), dtype=bool)
    resets[RESET_AT + 30, RESET_ENV] = True
    return resets


@pytest.fixture(scope="module")
def jax_run(rewarded: GroundedBank) -> tuple[LocomotionSTLReward, object, jax.Array,
                                             dict[str, jax.Array]]:
    """The JAX backend over the gait sweep: reward, final state, rewards, terms."""
    signals, actions = _gait_signals(STEPS * 2, ENVS)
    reward = LocomotionSTLReward(rewarded)
    state, (r, terms) = _scan_reward(reward)(signals, actions, _resets())
    return reward, state, r, terms


def test_jax_reward_equals_the_numpy_reward(rewarded: GroundedBank, jax_run: tuple) -> None:
    reward, _, got_r, got_terms = jax_run
    signals, actions = _gait_signals(STEPS * 2, ENVS)
    want_r, want_terms = _numpy_reward(rewarded, signals, actions, _resets())
    assert sorted(got_terms) == sorted(want_terms) == sorted(reward.term_names)
    modes = np.asarray(got_terms["mode"])
    assert np.array_equal(modes, want_terms["mode"])
    assert set(np.unique(modes)) == set(range(len(reward.spec.modes)))
    for name, want in want_terms.items():
        np.testing.assert_allclose(np.asarray(got_terms[name]), want, rtol=1e-4, atol=1e-5,
                                   err_msg=name)
    np.testing.assert_allclose(np.asarray(got_r), want_r, rtol=1e-4, atol=1e-5)


def test_callback_backend_equals_the_jax_backend(rewarded: GroundedBank, jax_run: tuple) -> None:
    if rewarded.bank != "gemini":
        pytest.skip("one bank suffices for the backend comparison (compile time)")
    _, _, jax_r, jax_terms = jax_run
    signals, actions = _gait_signals(STEPS * 2, ENVS)
    _, (cb_r, cb_terms) = _scan_reward(LocomotionSTLReward(rewarded, backend="callback"))(
        signals, actions, _resets())
    np.testing.assert_allclose(np.asarray(cb_r), np.asarray(jax_r), rtol=1e-4, atol=1e-5)
    for name in jax_terms:
        np.testing.assert_allclose(np.asarray(cb_terms[name]), np.asarray(jax_terms[name]),
                                   rtol=1e-4, atol=1e-5, err_msg=name)


def test_reward_reset_where_clears_exactly_the_done_envs(jax_run: tuple) -> None:
    reward, state, _, _ = jax_run
    done = jnp.array([True, False, True])
    cleared = reward.reset_where(done, state)
    fresh = reward.init()
    for new, old, init in zip(jax.tree_util.tree_leaves(cleared), jax.tree_util.tree_leaves(state),
                              jax.tree_util.tree_leaves(fresh), strict=True):
        assert new.shape == old.shape and new.dtype == old.dtype
        for env in range(ENVS):
            assert np.array_equal(new[env], init if done[env] else old[env])
    assert np.array_equal(cleared.steps, [0, state.steps[1], 0]) and state.steps[1] > 0


def test_reward_input_errors(rewarded: GroundedBank) -> None:
    if rewarded.bank != "qwen":
        pytest.skip("one bank suffices")
    with pytest.raises(GroundingError, match="backend"):
        LocomotionSTLReward(rewarded, backend="torch")  # type: ignore[arg-type]
    reward = LocomotionSTLReward(rewarded)
    signals, actions = _gait_signals(1, 1)
    sample = {k: v[0, 0] for k, v in signals.items()}
    with pytest.raises(GroundingError, match="'command' is missing"):
        reward.step(reward.init(), {k: v for k, v in sample.items() if k != "command"},
                    actions[1, 0], actions[0, 0])
    with pytest.raises(GroundingError, match="'foot_height' must have shape"):
        reward.step(reward.init(), {**sample, "foot_height": np.zeros(3)}, actions[1, 0],
                    actions[0, 0])
    with pytest.raises(GroundingError, match="prev_action"):
        reward.step(reward.init(), sample, actions[1, 0], actions[0, 0, :6])


DEVICES_SCRIPT = Path(__file__).with_name("mjx_two_devices.py")


def test_both_backends_run_sharded_over_two_host_devices() -> None:
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")
    done = subprocess.run([sys.executable, str(DEVICES_SCRIPT)], check=False, env=env, capture_output=True,
                          text=True, timeout=300, cwd=DEVICES_SCRIPT.parent)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "devices 2" in done.stdout and "agree" in done.stdout, done.stdout
