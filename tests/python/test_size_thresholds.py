"""The kernel's size-gated paths against the reference (issue 9, section 3).

The kernel switches code paths on input size: a single trace of at least 16384 samples runs its
window passes on a shared parallel workspace, and a window pass of at least 32768 samples splits
into blocks on the thread pool (rust/batch.rs, rust/window.rs); offline rolling robustness cuts
time into blocks of 2048 steps and goes parallel from 4096 samples (rust/batch.rs); the online
monitors go parallel from 64 (rolling) and 512 (prefix) environments. Each test here is sized to
cross those thresholds (T = 40000 > 32768, T = 5000 > 2 blocks of 2048, B = 600 > 512) and
compares the kernel with ``video2stl.reference``, never with itself.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import video2stl as v2s
from video2stl import reference as ref
from video2stl.reference import Tree
from video2stl.testing import strategies as v2st

LONG_TRACE = 40_000
"""Above both the parallel-workspace (16384) and the parallel-pass (32768) thresholds."""
ROLLING_TRACE = 5_000
"""Three rolling blocks of 2048 steps, each replaying the history of its window."""
MANY_ENVS = 600
"""Above both monitors' parallel thresholds (64 and 512 environments)."""

SEMANTICS = st.one_of(
    st.just("hard"),
    st.builds(v2s.Boltzmann, beta=st.sampled_from([0.5, 10.0])),
    st.builds(v2s.Boltzmann, beta=st.just(1.0), beta_bool=st.just(3.0), beta_temporal=st.just(0.4)),
)


def temporal_trees(max_bound: int) -> st.SearchStrategy[Tree]:
    """Random trees under an ``F``/``G`` root, so that every example runs a window pass."""
    return st.builds(
        lambda op, lo, width, child: (op, lo, lo + width, child),
        st.sampled_from(("F", "G")),
        st.integers(0, max_bound // 3),
        st.integers(0, max_bound),
        v2st.formula_trees(max_leaves=4, max_bound=max_bound),
    )


# Bounds large enough that a window straddles the blocks a long pass is cut into.
TREES = temporal_trees(60)


def assert_matches(kernel: np.ndarray, expected: np.ndarray) -> None:
    """Same values (rtol 1e-9), no NaN, and exactly the same signs."""
    assert kernel.shape == expected.shape
    assert not np.isnan(kernel).any()
    np.testing.assert_allclose(kernel, expected, rtol=1e-9, atol=1e-300)
    np.testing.assert_array_equal(kernel >= 0, expected >= 0)


def random_walk(seed: int, shape: tuple[int, ...]) -> np.ndarray:
    """Margins that cross zero now and then, as real predicate margins do."""
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(0.0, 0.3, size=shape), axis=-2) + rng.normal(0.0, 0.5, size=shape)


@settings(max_examples=4, deadline=None)
@given(tree=TREES, seed=st.integers(0, 2**32 - 1), semantics=SEMANTICS)
def test_long_single_trace_matches_reference(tree: Tree, seed: int, semantics: str | v2s.Boltzmann) -> None:
    bank = v2s.Bank([v2st.render(tree)])
    x = random_walk(seed, (LONG_TRACE, len(bank.predicates)))
    assert_matches(bank.robustness(x, semantics=semantics)[:, 0], ref.robustness(tree, x, bank.predicates, semantics))


@settings(max_examples=3, deadline=None)
@given(tree=temporal_trees(12), seed=st.integers(0, 2**32 - 1), window=st.integers(0, 30), semantics=SEMANTICS)
def test_rolling_over_many_blocks_matches_reference(
    tree: Tree, seed: int, window: int, semantics: str | v2s.Boltzmann
) -> None:
    bank = v2s.Bank([v2st.render(tree)])
    x = random_walk(seed, (ROLLING_TRACE, len(bank.predicates)))
    assert_matches(
        bank.rolling(x, window=window, semantics=semantics)[:, 0],
        ref.rolling(tree, x, bank.predicates, window, semantics),
    )


def segments(resets: np.ndarray, env: int) -> list[tuple[int, int]]:
    """The step ranges ``[start, stop)`` between env ``env``'s resets."""
    starts = [0, *[s for s in range(1, resets.shape[0]) if resets[s, env]]]
    return list(zip(starts, [*starts[1:], resets.shape[0]], strict=True))


def reset_masks(seed: int, steps: int, envs: int) -> np.ndarray:
    """Partial resets before some steps: about one env in eight each time."""
    return np.random.default_rng(seed).random((steps, envs)) < 0.125


@settings(max_examples=3, deadline=None)
@given(
    trees=st.lists(temporal_trees(5), min_size=1, max_size=2),
    seed=st.integers(0, 2**32 - 1),
    window=st.integers(0, 6),
    semantics=SEMANTICS,
)
def test_rolling_monitor_with_many_envs_matches_reference(
    trees: list[Tree], seed: int, window: int, semantics: str | v2s.Boltzmann
) -> None:
    bank = v2s.Bank([v2st.render(t) for t in trees])
    steps = 12
    x = random_walk(seed, (MANY_ENVS, steps, len(bank.predicates)))
    resets = reset_masks(seed, steps, MANY_ENVS)
    monitor = v2s.RollingMonitor(bank, num_envs=MANY_ENVS, window=window, semantics=semantics)
    pushed = np.empty((MANY_ENVS, steps, len(trees)))
    for step in range(steps):
        if resets[step].any():
            monitor.reset(mask=resets[step])
        pushed[:, step] = monitor.push(x[:, step])
    expected = np.empty_like(pushed)
    for env in range(MANY_ENVS):
        for start, stop in segments(resets, env):
            for f, tree in enumerate(trees):
                seen = x[env, start:stop]
                expected[env, start:stop, f] = ref.rolling(tree, seen, bank.predicates, window, semantics)
    assert_matches(pushed, expected)


@settings(max_examples=3, deadline=None)
@given(
    tree=v2st.backbone_trees(max_stages=3, max_bound=5, allow_lower=True, allow_terminal_g=True),
    seed=st.integers(0, 2**32 - 1),
)
def test_prefix_monitor_with_many_envs_matches_reference(tree: Tree, seed: int) -> None:
    predicates = [ref.atom_text(a) for a in v2st.DEFAULT_ATOMS]
    steps = 16
    x = random_walk(seed, (MANY_ENVS, steps, len(predicates)))
    resets = reset_masks(seed, steps, MANY_ENVS)
    monitor = v2s.PrefixMonitor.from_formula(v2st.render(tree), num_envs=MANY_ENVS, predicates=predicates)
    stages = np.empty((MANY_ENVS, steps), dtype=np.int64)
    rewards = np.empty((MANY_ENVS, steps))
    for step in range(steps):
        if resets[step].any():
            monitor.reset(mask=resets[step])
        rewards[:, step] = monitor.step(x[:, step])
        stages[:, step] = monitor.stage
    for env in range(MANY_ENVS):
        for start, stop in segments(resets, env):
            seen = x[env, start:stop]
            np.testing.assert_array_equal(stages[env, start:stop], ref.prefix_stages(tree, seen, predicates))
            np.testing.assert_allclose(rewards[env, start:stop], ref.prefix_progress(tree, seen, predicates), atol=1e-15)
