"""Margins of the grounded locomotion predicates in JAX, one env per call.

The same definitions as :mod:`video2stl.grounding.locomotion` (docs/GROUNDING.md "Locomotion";
Appendix tables ``tab:gpt_parameters``, ``tab:qwen_parameters``, ``tab:gemini_parameters``),
evaluated on a :class:`Frame` — the current LOCOMOTION_SIGNALS sample, the previous one and the
episode's first one — exactly as :class:`video2stl.grounding.margins.MarginStream` does with
its ``SignalFrame``: ``Touchdown``/``Liftoff`` are ``-8`` (``INVALID_EVENT``) at an episode's
first step, ``Trunk_height_stable`` measures from the reset height.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp

from video2stl.grounding.artifact import PredicateRecord
from video2stl.grounding.locomotion import INVALID_EVENT, LEGS
from video2stl.grounding.quantiles import GroundingError

Array = jax.Array
Signals = Mapping[str, Array]


class Frame(NamedTuple):
    """Current, previous and first sample of every signal; ``has_previous`` is false at an
    episode's first step (``previous`` then holds the current sample)."""

    now: Signals
    previous: Signals
    first: Signals
    has_previous: Array


Margin = Callable[[Frame], Array]


def _leg(record: PredicateRecord) -> int:
    return LEGS.index(record.args[0])


def _integer(record: PredicateRecord) -> int:
    return int(record.args[0])


def _contact(values: Mapping[str, float], leg: int, suffix: str = "") -> Callable[[Signals], Array]:
    delta, scale = values[f"delta_contact{suffix}"], values[f"s_contact{suffix}"]
    return lambda s: (delta - s["foot_height"][leg]) / scale


def _margin(record: PredicateRecord, swing_mirrors_contact: bool) -> Margin:
    v = record.values()
    name = record.name
    if name == "Contact":
        contact = _contact(v, _leg(record))
        return lambda f: contact(f.now)
    if name == "Swing":
        leg = _leg(record)
        if swing_mirrors_contact:
            contact = _contact(v, leg)
            return lambda f: -contact(f.now)
        delta, scale = v["delta_swing"], v["s_swing"]
        return lambda f: (f.now["foot_height"][leg] - delta) / scale
    if name in ("Touchdown", "Liftoff"):
        contact = _contact(v, _leg(record))
        down = name == "Touchdown"

        def event(f: Frame) -> Array:
            now, before = contact(f.now), contact(f.previous)
            value = jnp.minimum(now, -before) if down else jnp.minimum(-now, before)
            return jnp.where(f.has_previous, value, jnp.asarray(INVALID_EVENT, value.dtype))

        return event
    if name == "Support_count_at_least":
        k = _integer(record)
        legs = [_contact(v, i, f"_{leg}") for i, leg in enumerate(LEGS)]
        return lambda f: jnp.sort(jnp.stack([c(f.now) for c in legs]))[len(LEGS) - k]
    if name == "Trunk_height_stable":
        delta, scale = v["delta_height"], v["s_height"]
        return lambda f: (delta - jnp.abs(f.now["trunk_height"] - f.first["trunk_height"])) / scale
    if name in ("Trunk_pitch_stable", "Trunk_roll_stable"):
        key = "pitch" if name == "Trunk_pitch_stable" else "roll"
        delta, scale, signal = v[f"delta_{key}"], v[f"s_{key}"], f"trunk_{key}"
        return lambda f: (delta - jnp.abs(f.now[signal])) / scale
    if name == "Torque_within_limit":
        joint = _integer(record) - 1
        delta, scale = v["tau_max"], v["s_torque"]
        return lambda f: (delta - jnp.abs(f.now["joint_torque"][joint])) / scale
    tracked = {
        "Forward_velocity_tracked": ("base_lin_vel", 0, "x"),
        "Lateral_velocity_tracked": ("base_lin_vel", 1, "y"),
        "Yaw_rate_tracked": ("base_ang_vel", 2, "yaw"),
    }
    if name in tracked:
        velocity, component, key = tracked[name]
        delta, scale = v[f"eps_{key}"], v[f"s_{key}"]
        return lambda f: (delta - jnp.abs(f.now[velocity][component]
                                          - f.now["command"][component])) / scale
    raise GroundingError(f"predicate {record.atom!r} has no JAX locomotion margin")


class MarginProgram:
    """``[P]`` margins of grounded locomotion atoms (column order of ``records``)."""

    def __init__(self, records: Sequence[PredicateRecord], swing_mirrors_contact: bool) -> None:
        self.predicates = [r.atom for r in records]
        self._margins = [_margin(r, swing_mirrors_contact) for r in records]

    def __call__(self, frame: Frame) -> Array:
        return jnp.stack([m(frame) for m in self._margins])
