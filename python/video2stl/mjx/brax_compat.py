"""Compatibility of brax 0.14.2 with current jax.

Brax 0.14.2's PPO copies its training state onto every local device with
``jax.device_put_replicated``, which jax 0.10 removed (the GPU machine runs jax 0.11.2).
:func:`device_put_replicated` rebuilds it from ``jax.device_put`` and a ``NamedSharding`` over a
one-axis mesh of the given devices: every leaf ``x`` becomes an array of shape ``(n, *x.shape)``
whose slice ``i`` lives on ``devices[i]``, which is what ``jax.pmap`` consumes. The mesh axis is
named ``"i"``, the axis brax's PPO, SAC and APG map their updates over (``_PMAP_AXIS_NAME``): jax
runs ``pmap`` as a ``shard_map`` over a mesh of that name, and jax 0.11 refuses a program that
meets two meshes once a host callback is inside it (the ``callback`` STL backend).
:func:`install` puts it on the ``jax`` module only when jax lacks the function.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import ModuleType
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

_AXIS = "i"


def device_put_replicated(x: Any, devices: Sequence[jax.Device]) -> Any:
    """Stack one copy of every leaf of ``x`` per device, slice ``i`` placed on ``devices[i]``."""
    if len(devices) == 0:
        raise ValueError("device_put_replicated: `devices` must name at least one device")
    spec = PartitionSpec(_AXIS)  # type: ignore[no-untyped-call]
    sharding = NamedSharding(Mesh(np.asarray(devices), (_AXIS,)), spec)

    def replicate(leaf: Any) -> jax.Array:
        value = np.asarray(leaf) if not isinstance(leaf, jax.Array) else leaf
        stacked = jax.numpy.broadcast_to(value[None], (len(devices), *value.shape))
        placed: jax.Array = jax.device_put(stacked, sharding)
        return placed

    return jax.tree_util.tree_map(replicate, x)


def install(module: ModuleType = jax) -> bool:
    """Give ``module`` (``jax`` by default) :func:`device_put_replicated` if it has none.

    Returns True when the function was added, False when the module already had one (then
    nothing is changed).
    """
    if hasattr(module, "device_put_replicated"):
        return False
    setattr(module, "device_put_replicated", device_put_replicated)  # noqa: B010
    return True
