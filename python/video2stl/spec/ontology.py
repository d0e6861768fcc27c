"""The two versioned ontologies of the paper (Sec. 4.1): roles, typed predicates, relations, classes.

A predicate argument is typed in one of two ways:

* a *role argument* is an identifier that must be one of a fixed set of role names of the
  ontology (``Near(effector,object)``, ``Contact(front_left)``);
* an *integer argument* is a non-negative integer literal in an inclusive range
  (``Support_count_at_least(2)``, k in 1..4).

Atoms are written ``Name(arg1,arg2)`` (or bare ``Name`` for a predicate without arguments), the
canonical atom text of the kernel's parser. Each ontology also carries an *extension vocabulary*:
predicates that no VLM may use but that the reward implementation supplies itself (the Gemini
bank's torque-safety and velocity-tracking terms, Appendix table ``tab:gemini_specs``), and
``default_groundable``, the predicate names the project's grounding layer gives margins for
(``video2stl.grounding.registry.groundable_predicates``): every manipulation predicate, and every
locomotion predicate except ``Periodic_leg_motion`` plus the extension vocabulary, as in the
paper's reward implementations (Appendix, GPT-5.6 paragraph: its phi11 was not implemented).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

Domain = Literal["manipulation", "locomotion"]
DOMAINS: tuple[Domain, ...] = ("manipulation", "locomotion")

AtomRule = Literal["unknown_predicate", "arity", "argument_type", "argument_role"]


@dataclass(frozen=True)
class Role:
    """An entity role an argument may name (Sec. 4.1, the set R)."""

    name: str
    meaning: str


@dataclass(frozen=True)
class RoleArgument:
    """A predicate argument that must be the name of one of ``roles``."""

    name: str
    roles: tuple[str, ...]


@dataclass(frozen=True)
class IntegerArgument:
    """A predicate argument that must be an integer literal in ``[minimum, maximum]``."""

    name: str
    minimum: int
    maximum: int


Argument = RoleArgument | IntegerArgument


@dataclass(frozen=True)
class PredicateSpec:
    """One predicate of the vocabulary P (Sec. 4.1) with its typed arguments.

    ``distinct`` requires all role arguments to name different roles (``Near(object,object)``
    says nothing).
    """

    name: str
    arguments: tuple[Argument, ...]
    meaning: str
    distinct: bool = False

    @property
    def arity(self) -> int:
        return len(self.arguments)

    @property
    def signature(self) -> str:
        """``Name(a, b)`` with the argument names, as the prompts list it."""
        if not self.arguments:
            return self.name
        return f"{self.name}({', '.join(a.name for a in self.arguments)})"

    def argument_types(self) -> str:
        """A readable description of what each argument accepts."""
        parts = []
        for argument in self.arguments:
            if isinstance(argument, RoleArgument):
                parts.append(f"{argument.name} in {{{', '.join(argument.roles)}}}")
            else:
                parts.append(
                    f"{argument.name} an integer in {argument.minimum}..{argument.maximum}"
                )
        return "; ".join(parts)


@dataclass(frozen=True)
class Named:
    """A temporal relation or an observation class with its meaning."""

    name: str
    meaning: str


@dataclass(frozen=True)
class AtomProblem:
    """Why an atom does not fit the ontology: the rule, the offending token and a sentence."""

    rule: AtomRule
    token: str
    detail: str


_INTEGER = re.compile(r"^[0-9]+$")


def is_integer_token(value: object) -> bool:
    """Whether a tree argument is an integer literal (the kernel gives ``int`` or digit text)."""
    return isinstance(value, int) or (isinstance(value, str) and bool(_INTEGER.match(value)))


def atom_text(name: str, args: tuple[object, ...]) -> str:
    """Canonical atom text, ``Name`` or ``Name(a,b)``, as the kernel prints predicates."""
    if not args:
        return name
    return f"{name}({','.join(str(a) for a in args)})"


@dataclass(frozen=True)
class Ontology:
    """A domain ontology of Sec. 4.1, identified by ``version`` (part of every cache key)."""

    domain: Domain
    version: str
    roles: tuple[Role, ...]
    predicates: tuple[PredicateSpec, ...]
    relations: tuple[Named, ...]
    event_classes: tuple[Named, ...]
    extension_predicates: tuple[PredicateSpec, ...]
    default_groundable: frozenset[str]

    @property
    def role_names(self) -> tuple[str, ...]:
        return tuple(role.name for role in self.roles)

    @property
    def predicate_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.predicates)

    @property
    def relation_names(self) -> tuple[str, ...]:
        return tuple(r.name for r in self.relations)

    @property
    def event_class_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.event_classes)

    def predicate(self, name: str, *, extension: bool = False) -> PredicateSpec | None:
        """The predicate called ``name`` (the extension vocabulary too when ``extension``)."""
        pool = self.predicates + self.extension_predicates if extension else self.predicates
        for spec in pool:
            if spec.name == name:
                return spec
        return None

    def check_atom(
        self, name: str, args: tuple[object, ...], *, extension: bool = False
    ) -> list[AtomProblem]:
        """Problems of the atom ``name(args)``: unknown name, wrong arity, wrongly typed arguments."""
        spec = self.predicate(name, extension=extension)
        text = atom_text(name, args)
        if spec is None:
            return [AtomProblem("unknown_predicate", name, self._unknown_detail(name, extension))]
        if len(args) != spec.arity:
            return [
                AtomProblem(
                    "arity",
                    text,
                    f"{name} takes {spec.arity} argument(s) ({spec.signature}), got {len(args)}",
                )
            ]
        problems: list[AtomProblem] = []
        for argument, value in zip(spec.arguments, args, strict=True):
            problems.extend(_check_argument(spec, argument, value))
        role_values = [
            str(v) for a, v in zip(spec.arguments, args, strict=True) if isinstance(a, RoleArgument)
        ]
        if spec.distinct and not problems and len(set(role_values)) != len(role_values):
            problems.append(
                AtomProblem(
                    "argument_role", text, f"{name} relates two different roles, got {text}"
                )
            )
        return problems

    def _unknown_detail(self, name: str, extension: bool) -> str:
        detail = f"{name!r} is not a predicate of the {self.domain} ontology ({self.version})"
        pool = self.predicates + (self.extension_predicates if extension else ())
        near = [p.name for p in pool if p.name.lower() == name.lower()]
        if near:
            return f"{detail}; predicate names are case-sensitive, did you mean {near[0]}?"
        if not extension and self.predicate(name, extension=True) is not None:
            return f"{detail}; it belongs to the implementation-supplied vocabulary"
        return detail


def _check_argument(spec: PredicateSpec, argument: Argument, value: object) -> list[AtomProblem]:
    token = str(value)
    if isinstance(argument, IntegerArgument):
        if not is_integer_token(value):
            return [
                AtomProblem(
                    "argument_type",
                    token,
                    f"argument {argument.name} of {spec.name} must be an integer, got {token!r}",
                )
            ]
        number = int(token)
        if not argument.minimum <= number <= argument.maximum:
            return [
                AtomProblem(
                    "argument_type",
                    token,
                    f"argument {argument.name} of {spec.name} must lie in "
                    f"{argument.minimum}..{argument.maximum}, got {number}",
                )
            ]
        return []
    if is_integer_token(value):
        return [
            AtomProblem(
                "argument_type",
                token,
                f"argument {argument.name} of {spec.name} must be a role name, got the number {token}",
            )
        ]
    if token not in argument.roles:
        return [
            AtomProblem(
                "argument_role",
                token,
                f"argument {argument.name} of {spec.name} must be one of "
                f"{', '.join(argument.roles)}, got {token!r}",
            )
        ]
    return []


_MANIPULATION_ROLES = (
    Role("effector", "the part that acts on the scene: a human hand, a robot gripper"),
    Role("object", "a movable object whose position or state can change"),
    Role("receptacle", "a container or region that an object can be put into"),
    Role("handle", "a part one grasps or pushes to operate an articulated object"),
    Role("articulated_part", "a jointed part that moves, such as a drawer or a door"),
    Role("goal", "a visible target location or region"),
    Role("support", "a surface or structure that holds an object up"),
)
_ANY_MANIPULATION_ROLE = tuple(r.name for r in _MANIPULATION_ROLES)
_OBJECT = ("object",)


def _object_predicate(name: str, meaning: str) -> PredicateSpec:
    return PredicateSpec(name, (RoleArgument("object", _OBJECT),), meaning)


MANIPULATION = Ontology(
    domain="manipulation",
    version="manipulation-ontology/1",
    roles=_MANIPULATION_ROLES,
    predicates=(
        PredicateSpec(
            "Near",
            (RoleArgument("a", _ANY_MANIPULATION_ROLE), RoleArgument("b", _ANY_MANIPULATION_ROLE)),
            "a is close to b in space",
            distinct=True,
        ),
        PredicateSpec(
            "Engaged",
            (
                RoleArgument("effector", ("effector",)),
                RoleArgument("x", tuple(r for r in _ANY_MANIPULATION_ROLE if r != "effector")),
            ),
            "the effector acts on x so that x moves or changes state",
        ),
        _object_predicate("Grasped", "the effector holds the object firmly"),
        _object_predicate("Released", "the effector has let go of the object"),
        _object_predicate("Displaced", "the object has moved clearly away from where it started"),
        _object_predicate("Toward_goal", "the object has come clearly closer to the goal"),
        _object_predicate("Upright", "the object stands roughly upright"),
        _object_predicate("At_goal", "the object is inside the goal region"),
        PredicateSpec(
            "On_support",
            (RoleArgument("object", _OBJECT), RoleArgument("support", ("support",))),
            "the object rests on the intended support",
        ),
        PredicateSpec(
            "In_receptacle",
            (RoleArgument("object", _OBJECT), RoleArgument("receptacle", ("receptacle",))),
            "the object is inside the receptacle",
        ),
        PredicateSpec(
            "Static",
            (RoleArgument("x", _ANY_MANIPULATION_ROLE),),
            "x is roughly at rest",
        ),
        PredicateSpec(
            "Open",
            (RoleArgument("articulated_part", ("articulated_part",)),),
            "the articulated part is in an open position",
        ),
    ),
    relations=(
        Named("before", "the first event ends before the second starts"),
        Named("after", "the first event starts after the second ends"),
        Named("overlaps", "the two events hold at the same time for a while"),
        Named("persists_until", "the first holds without a break until the second happens"),
    ),
    event_classes=(
        Named(
            "essential_candidate",
            "clearly visible and needed to describe the task, independent of who performs it",
        ),
        Named("terminal_candidate", "a state or event that looks like the completed outcome"),
        Named("incidental", "visible but not needed to describe the task"),
    ),
    extension_predicates=(),
    default_groundable=frozenset(
        {
            "Near",
            "Engaged",
            "Grasped",
            "Released",
            "Displaced",
            "Toward_goal",
            "Upright",
            "At_goal",
            "On_support",
            "In_receptacle",
            "Static",
            "Open",
        }
    ),
)

LEGS = ("front_left", "front_right", "hind_left", "hind_right")
_LEG = RoleArgument("leg", LEGS)
_TRUNK = RoleArgument("trunk", ("trunk",))


def _leg_predicate(name: str, meaning: str) -> PredicateSpec:
    return PredicateSpec(name, (_LEG,), meaning)


def _trunk_predicate(name: str, meaning: str) -> PredicateSpec:
    return PredicateSpec(name, (_TRUNK,), meaning)


LOCOMOTION = Ontology(
    domain="locomotion",
    version="locomotion-ontology/1",
    roles=(
        Role("trunk", "the torso, the main body"),
        Role("front_left", "the front-left leg and foot"),
        Role("front_right", "the front-right leg and foot"),
        Role("hind_left", "the hind-left leg and foot"),
        Role("hind_right", "the hind-right leg and foot"),
        Role("support", "the surface the animal moves on: ground or treadmill belt"),
    ),
    predicates=(
        _leg_predicate("Contact", "the foot visibly touches the support surface"),
        _leg_predicate("Swing", "the leg is in the air, swinging forward"),
        _leg_predicate("Touchdown", "the foot goes from swing to contact"),
        _leg_predicate("Liftoff", "the foot goes from contact to swing"),
        PredicateSpec(
            "Support_count_at_least",
            (IntegerArgument("k", 1, len(LEGS)),),
            "at least k feet carry the body",
        ),
        _trunk_predicate(
            "Trunk_height_stable", "the trunk's height varies within a bounded band over gait cycles"
        ),
        _trunk_predicate(
            "Trunk_pitch_stable", "the trunk's pitch varies within a bounded band over gait cycles"
        ),
        _trunk_predicate(
            "Trunk_roll_stable", "the trunk's roll varies within a bounded band over gait cycles"
        ),
        _leg_predicate("Periodic_leg_motion", "the leg repeats a locomotion cycle"),
    ),
    relations=(
        Named("before", "the first event happens before the second"),
        Named("after", "the first event happens after the second"),
        Named("overlaps", "the two hold at the same time for a while"),
        Named("alternates_with", "the two recur in alternating parts of the gait cycle"),
        Named("approximately_synchronous_with", "the two recur at nearly the same moment"),
        Named("phase_shifted_from", "the two recur with a steady nonzero time offset"),
    ),
    event_classes=(
        Named(
            "essential_candidate",
            "clearly visible, independent of the body that performs it, and needed to "
            "describe the gait",
        ),
        Named("persistent_candidate", "a body-level property that lasts over several gait cycles"),
        Named("incidental", "visible but not needed (head or tail motion, one irregular step)"),
    ),
    extension_predicates=(
        PredicateSpec(
            "Torque_within_limit",
            (IntegerArgument("joint", 1, 12),),
            "joint j's torque magnitude stays within the torque limit (implementation-supplied)",
        ),
        _trunk_predicate(
            "Forward_velocity_tracked",
            "forward velocity is within a tolerance of the command (implementation-supplied)",
        ),
        _trunk_predicate(
            "Lateral_velocity_tracked",
            "lateral velocity is within a tolerance of the command (implementation-supplied)",
        ),
        _trunk_predicate(
            "Yaw_rate_tracked",
            "yaw rate is within a tolerance of the command (implementation-supplied)",
        ),
    ),
    default_groundable=frozenset(
        {
            "Contact",
            "Swing",
            "Touchdown",
            "Liftoff",
            "Support_count_at_least",
            "Trunk_height_stable",
            "Trunk_pitch_stable",
            "Trunk_roll_stable",
            "Torque_within_limit",
            "Forward_velocity_tracked",
            "Lateral_velocity_tracked",
            "Yaw_rate_tracked",
        }
    ),
)

ONTOLOGIES: dict[Domain, Ontology] = {"manipulation": MANIPULATION, "locomotion": LOCOMOTION}


def as_domain(value: str) -> Domain:
    """``value`` as a :data:`Domain`; a ``ValueError`` names it when it is not one."""
    if value == "manipulation":
        return "manipulation"
    if value == "locomotion":
        return "locomotion"
    raise ValueError(f"unknown domain {value!r}: expected one of {', '.join(DOMAINS)}")


def ontology_for(domain: str) -> Ontology:
    """The ontology of ``domain``; a ``ValueError`` names the domain when it is unknown."""
    return ONTOLOGIES[as_domain(domain)]
