"""Run by ``test_mjx_stl.py`` in a subprocess with ``XLA_FLAGS=--xla_force_host_platform_device_count=2``:
both STL reward backends under ``jax.pmap`` (what Brax PPO does over local devices) and under
``jax.jit`` with the env axis sharded over a 2-device mesh, against the numpy reward."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from test_grounding_synthetic import trot_like

from video2stl.filtering import filter_bank
from video2stl.grounding import ground_bank, preset
from video2stl.locomotion_reward import LocomotionReward
from video2stl.mjx.stl_reward import LocomotionSTLReward
from video2stl.reward import build_reward

ENVS, STEPS = 4, 40
LENGTH = 80
BANK = {"phi5": "G_[0,H](F_[0,h_c](Contact(front_left) AND Contact(hind_right)))",
        "phi9": "G_[0,H](Trunk_height_stable(trunk)) AND G_[0,H](Trunk_pitch_stable(trunk))"}


def main() -> None:
    devices = jax.devices()
    print("devices", len(devices))
    data = trot_like(count=ENVS + 2, length=LENGTH, seed=3)
    grounded = ground_bank(BANK, data, bank_name="gpt", dataset_path="synthetic",
                           locomotion_preset=preset("gpt"))
    rewarded = build_reward(filter_bank(grounded, data, alpha=0.0), data)
    trajectories = data.trajectories[:ENVS]
    signals = [{k: np.stack([t.signals[k][s] for t in trajectories]).astype(np.float32)
                for k in trajectories[0].signals} for s in range(STEPS)]
    action = np.zeros((ENVS, 12), dtype=np.float32)
    reference = LocomotionReward(rewarded, num_envs=ENVS)
    want = np.stack([reference.step(s, action, action).reward for s in signals])
    mesh = Mesh(np.array(devices), ("envs",))
    sharded = NamedSharding(mesh, PartitionSpec("envs"))
    for backend in ("jax", "callback"):
        reward = LocomotionSTLReward(rewarded, backend=backend)  # type: ignore[arg-type]
        start = jax.vmap(lambda _, r=reward: r.init())(jnp.arange(ENVS))
        split = jax.tree_util.tree_map(lambda x: x.reshape((len(devices), -1) + x.shape[1:]),
                                       start)
        pmapped = jax.pmap(jax.vmap(reward.step))
        got = []
        for sample in signals:
            per_device = {k: v.reshape((len(devices), -1) + v.shape[1:]) for k, v in sample.items()}
            acts = action.reshape(len(devices), -1, 12)
            split, r, _ = pmapped(split, per_device, acts, acts)
            got.append(np.asarray(r).reshape(-1))
        np.testing.assert_allclose(np.stack(got), want, rtol=1e-4, atol=1e-5)
        jitted = jax.jit(jax.vmap(reward.step))
        state = jax.device_put(start, sharded)
        got = []
        for sample in signals:
            placed = jax.device_put(sample, sharded)
            acts = jax.device_put(action, sharded)
            state, r, _ = jitted(state, placed, acts, acts)
            got.append(np.asarray(r))
        assert len(r.sharding.device_set) == len(devices)
        np.testing.assert_allclose(np.stack(got), want, rtol=1e-4, atol=1e-5)
        print(backend, "pmap and sharded jit agree with the numpy reward")


if __name__ == "__main__":
    main()
