"""Building blocks of the scenario sections: number parsing, checked types, shared helpers.

Every section model of a scenario file derives from :class:`Section` and types its keys with
the aliases here (:data:`Metres`, :data:`Pose`, :data:`Seed`, ...), so that a key's range and
its error message are written once. A validator that finds several problems raises one
:func:`problem_error`, which :mod:`formation_mpc.scenarios.errors` expands into one
``(dotted field, message)`` pair per problem.
"""

from __future__ import annotations

import math
import re
import reprlib
from collections.abc import Callable
from typing import Annotated, Any

import numpy as np
from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict
from pydantic_core import PydanticCustomError

from formation_mpc.scenarios.expr import parse_number

__all__ = [
    "MAX_ANGLE",
    "MAX_LENGTH",
    "MAX_MAGNITUDE",
    "MAX_RATE",
    "MAX_SPEED",
    "MAX_WEIGHT",
    "PROBLEMS_KIND",
    "RESERVED_NAMES",
    "Angle",
    "Coordinate",
    "CostWeight",
    "Count",
    "FollowerName",
    "Metres",
    "MetresPerSecond",
    "NonNegativeNumber",
    "NonNegativeSpeed",
    "NonZeroNumber",
    "Number",
    "Point",
    "Pose",
    "PositiveCount",
    "PositiveNumber",
    "PositiveWeight",
    "RadiansPerSecond",
    "RobotName",
    "ScenarioName",
    "Seconds",
    "Section",
    "Seed",
    "SignedLength",
    "SpeedValue",
    "StepDelay",
    "TurnRate",
    "Weights",
    "at_most",
    "describe",
    "fmt",
    "magnitude_at_most",
    "non_negative_in",
    "none_is_empty",
    "plain",
    "problem_error",
    "sequence",
    "sequence_or_none",
    "to_number",
    "within",
]

_NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
_FOLLOWER_NAME_PATTERN = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,31}$")
PROBLEMS_KIND = "scenario_problems"
#: Largest coordinate of a position or heading (m, rad): farther is no place a ground robot
#: drives to, and squares of much larger values overflow the run's arithmetic.
MAX_MAGNITUDE = 1e6
#: Largest length (m) of a separation, spacing, radius or offset of a formation.
MAX_LENGTH = 1e4
#: Largest magnitude of a bearing (rad): every bearing is within pi of one below it.
MAX_ANGLE = 1e3
#: Largest speed (m/s) of a robot or a leader, and largest turn rate (rad/s): as the
#: robot's ``v_max`` and ``w_max`` bounds (with larger values every step fell back).
MAX_SPEED = 100.0
MAX_RATE = 100.0
#: Largest weight of a cost term (the MPC's ``P``, ``S``, ``K``, the avoidance's): the
#: costs are sums of squares times weights, and 1e300 overflowed them to inf.
MAX_WEIGHT = 1e6
#: Follower names refused: the leader's and the time's columns of ``trajectory.csv``.
RESERVED_NAMES = ("leader", "t")
#: Follower names may not start so: the formation states' columns (``l_ij``, ``psi_a_b``).
_RESERVED_PREFIXES = ("leader_", "l_", "psi_")


def within(section: str, field: str) -> str:
    """A domain error's field relative to its section: ``within("mpc", "mpc.step") == "step"``.

    The domain objects (leaders, :class:`~formation_mpc.mpc.MPCSettings`, the formation graph)
    name the field of a :class:`~formation_mpc.core.errors.ConfigurationError` by its dotted
    path in the scenario file, starting with the section (``leader.radius``, ``mpc.step``,
    ``followers.<name>.l``); a validator running at the section's location keeps the rest.
    """
    if field == section:
        return ""
    return field.removeprefix(section + ".") if field.startswith(section + ".") else field


def describe(value: object) -> str:
    """A short, typed rendering of an input value for messages.

    The value is cut before it is rendered (a few items per level, a few levels), so a
    huge or deeply shared value costs no more than a small one.
    """
    if value is None:
        return "null"
    short = reprlib.Repr()
    short.maxlevel, short.maxlist, short.maxtuple, short.maxdict = 3, 6, 6, 4
    short.maxstring, short.maxother, short.maxlong = 50, 50, 40
    text = short.repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{type(value).__name__} {text}"


def fmt(value: float) -> str:
    """A number as messages show it (six significant digits)."""
    return format(value, ".6g")


def problem_error(problems: list[tuple[str, str]]) -> PydanticCustomError:
    """One pydantic error carrying several ``(sub-field, message)`` problems.

    ``sub-field`` is relative to the location the validator runs at (``"P"``, ``"[1].name"``,
    or ``""`` for the location itself); :func:`problems_from_validation_error` expands it.
    """
    summary = "; ".join(f"{sub}: {msg}" if sub else msg for sub, msg in problems)
    return PydanticCustomError(
        PROBLEMS_KIND, "{summary}", {"summary": summary, "problems": tuple(problems)}
    )


def to_number(value: object) -> float:
    """A finite number from a number or an expression (:func:`~.expr.parse_number`)."""
    return parse_number(value)


def _coordinates_within(value: tuple[float, ...]) -> tuple[float, ...]:
    """Refuse a point or pose with a coordinate beyond :data:`MAX_MAGNITUDE`."""
    if not all(abs(x) <= MAX_MAGNITUDE for x in value):
        worst = max(value, key=abs)
        raise ValueError(
            f"coordinates must be within [-{MAX_MAGNITUDE:g}, {MAX_MAGNITUDE:g}] (m, rad; "
            f"farther is no place a ground robot drives to), got {fmt(worst)}"
        )
    return value


def at_most(limit: float, unit: str, why: str) -> Callable[[float], float]:
    """An after-validator refusing values above ``limit``, saying why the bound is there."""

    def check(value: float) -> float:
        if not value <= limit:
            raise ValueError(f"must be at most {fmt(limit)}{_unit(unit)} ({why}), got {fmt(value)}")
        return value

    return check


def _unit(unit: str) -> str:
    return f" {unit}" if unit else ""


def magnitude_at_most(limit: float, unit: str, why: str) -> Callable[[float], float]:
    """An after-validator refusing ``|value| > limit``, saying why the bound is there."""

    def check(value: float) -> float:
        if not abs(value) <= limit:
            raise ValueError(
                f"must be within [-{fmt(limit)}, {fmt(limit)}]{_unit(unit)} ({why}), "
                f"got {fmt(value)}"
            )
        return value

    return check


def _positive_in(unit: str = "") -> Callable[[float], float]:
    """An after-validator refusing values <= 0, naming the unit in its message."""

    def check(value: float) -> float:
        if not value > 0:
            raise ValueError(f"must be > 0{_unit(unit)}, got {fmt(value)}")
        return value

    return check


def non_negative_in(unit: str = "", what: str = "") -> Callable[[float], float]:
    """An after-validator refusing values < 0, naming the unit (and what it is)."""
    note = f" ({what})" if what else ""

    def check(value: float) -> float:
        if not value >= 0:
            raise ValueError(f"must be >= 0{_unit(unit)}{note}, got {fmt(value)}")
        return value

    return check


_positive = _positive_in()
_non_negative = non_negative_in()


def _non_zero(value: float) -> float:
    if value == 0:
        raise ValueError("must not be 0 (its sign sets the direction of travel)")
    return value


def _count(value: object) -> int:
    number = parse_number(value)
    if number != math.floor(number):
        raise ValueError(f"must be a whole number, got {fmt(number)}")
    return int(number)


def _at_least_one(value: int) -> int:
    if value < 1:
        raise ValueError(f"must be an integer >= 1, got {value}")
    return value


def sequence(value: object) -> object:
    """A before-validator refusing anything but a list (or tuple)."""
    if not isinstance(value, list | tuple):
        raise ValueError(f"expected a list, got {describe(value)}")
    return value


def _length(n: int, what: str) -> Callable[[tuple[float, ...]], tuple[float, ...]]:
    def check(value: tuple[float, ...]) -> tuple[float, ...]:
        if len(value) != n:
            raise ValueError(f"must be a list of {n} numbers {what}, got {len(value)}")
        return value

    return check


def _name(pattern: re.Pattern[str], what: str) -> Callable[[str], str]:
    def check(value: str) -> str:
        if not pattern.match(value):
            raise ValueError(f"{what}, got {value!r}")
        return value

    return check


def _at_most_length(value: float) -> float:
    if not value <= MAX_LENGTH:
        raise ValueError(
            f"must be at most {MAX_LENGTH:g} m (lengths of a formation of ground robots), "
            f"got {fmt(value)}"
        )
    return value


def _not_reserved(value: str) -> str:
    """Refuse follower names whose columns would collide with others in ``trajectory.csv``."""
    if value == "leader":
        raise ValueError(
            "'leader' is reserved: it is the virtual leader's name (its columns leader_x, "
            "leader_y, ... in trajectory.csv); give the follower another name"
        )
    if value in RESERVED_NAMES:
        raise ValueError(f"{value!r} is reserved (the time column of trajectory.csv)")
    for prefix in _RESERVED_PREFIXES:
        if value.startswith(prefix):
            columns = (
                "the leader's columns of trajectory.csv (leader_x, leader_y, leader_v, ...)"
                if prefix == "leader_"
                else "the formation states' columns of trajectory.csv (l_ij, psi_ij, ...)"
            )
            raise ValueError(
                f"{value!r} is reserved: names starting with {prefix!r} collide with {columns}"
            )
    return value


def _seed(value: object) -> int:
    """A random generator's seed: a whole number >= 0 (plain integers of any size)."""
    if isinstance(value, bool):
        raise ValueError(f"must be a whole number >= 0, got {describe(value)}")
    if isinstance(value, int | np.integer):
        seed = int(value)
    else:
        number = parse_number(value)
        if number != math.floor(number):
            raise ValueError(f"must be a whole number >= 0, got {fmt(number)}")
        if abs(number) > 2**53:
            raise ValueError(
                f"{fmt(number)} is too large to be exact as a number; "
                "write a large seed as a plain integer"
            )
        seed = int(number)
    if seed < 0:
        raise ValueError(f"must be a whole number >= 0, got {seed}")
    return seed


def _delay(value: object) -> int:
    number = parse_number(value)
    if number != math.floor(number) or number < 0:
        raise ValueError(
            f"must be a whole number of control steps >= 0 (0 = no delay), got {fmt(number)}"
        )
    return int(number)


def plain(value: Any) -> Any:
    """Tuples to lists, recursively (for YAML and plain-dict consumers)."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    return value


def sequence_or_none(value: object) -> object:
    """As :func:`sequence`, letting ``None`` (a key not given) through."""
    return value if value is None else sequence(value)


def none_is_empty(value: object) -> object:
    """``disturbances:`` with nothing under it (YAML null) means no disturbances."""
    return {} if value is None else value


#: A finite number, or an expression string such as ``pi/2``.
Number = Annotated[float, BeforeValidator(to_number)]
#: A finite number > 0.
PositiveNumber = Annotated[float, BeforeValidator(to_number), AfterValidator(_positive)]
#: A finite number >= 0.
NonNegativeNumber = Annotated[float, BeforeValidator(to_number), AfterValidator(_non_negative)]
#: Finite numbers > 0 in a unit the error message names.
Metres = Annotated[
    float,
    BeforeValidator(to_number),
    AfterValidator(_positive_in("m")),
    AfterValidator(_at_most_length),
]
Seconds = Annotated[float, BeforeValidator(to_number), AfterValidator(_positive_in("s"))]
MetresPerSecond = Annotated[float, BeforeValidator(to_number), AfterValidator(_positive_in("m/s"))]
RadiansPerSecond = Annotated[
    float, BeforeValidator(to_number), AfterValidator(_positive_in("rad/s"))
]
#: A finite speed >= 0 (m/s).
NonNegativeSpeed = Annotated[
    float, BeforeValidator(to_number), AfterValidator(non_negative_in("m/s"))
]
#: A finite number other than 0.
NonZeroNumber = Annotated[float, BeforeValidator(to_number), AfterValidator(_non_zero)]
#: A whole number.
Count = Annotated[int, BeforeValidator(_count)]
#: A whole number >= 1.
PositiveCount = Annotated[int, BeforeValidator(_count), AfterValidator(_at_least_one)]
#: A point ``[x, y]``.
Point = Annotated[
    tuple[Number, ...],
    BeforeValidator(sequence),
    AfterValidator(_length(2, "[x, y]")),
    AfterValidator(_coordinates_within),
]
#: A pose ``[x, y, theta]``.
Pose = Annotated[
    tuple[Number, ...],
    BeforeValidator(sequence),
    AfterValidator(_length(3, "[x, y, theta]")),
    AfterValidator(_coordinates_within),
]
#: A coordinate of a position (m): within :data:`MAX_MAGNITUDE`.
Coordinate = Annotated[
    float,
    BeforeValidator(to_number),
    AfterValidator(magnitude_at_most(MAX_MAGNITUDE, "m", "farther is no place a robot drives to")),
]
#: A heading or phase (rad): within :data:`MAX_ANGLE` (every angle is within pi of one).
Angle = Annotated[
    float,
    BeforeValidator(to_number),
    AfterValidator(
        magnitude_at_most(MAX_ANGLE, "rad", "every angle is within pi of one below that")
    ),
]
#: A signed length (m), such as an amplitude: within :data:`MAX_LENGTH`.
SignedLength = Annotated[
    float,
    BeforeValidator(to_number),
    AfterValidator(magnitude_at_most(MAX_LENGTH, "m", "lengths of a formation of ground robots")),
]
#: A speed (m/s; its sign may be checked elsewhere): within :data:`MAX_SPEED`.
SpeedValue = Annotated[
    float,
    BeforeValidator(to_number),
    AfterValidator(magnitude_at_most(MAX_SPEED, "m/s", "as robot.v_max")),
]
#: A turn rate (rad/s; its sign may be checked elsewhere): within :data:`MAX_RATE`.
TurnRate = Annotated[
    float,
    BeforeValidator(to_number),
    AfterValidator(magnitude_at_most(MAX_RATE, "rad/s", "as robot.w_max")),
]
_weight_at_most = at_most(MAX_WEIGHT, "", "costs are squares times weights")
#: A weight or gain of a cost term, at most :data:`MAX_WEIGHT` (its sign checked elsewhere).
CostWeight = Annotated[float, BeforeValidator(to_number), AfterValidator(_weight_at_most)]
#: A weight of a cost term, > 0 and at most :data:`MAX_WEIGHT`.
PositiveWeight = Annotated[
    float,
    BeforeValidator(to_number),
    AfterValidator(_positive),
    AfterValidator(_weight_at_most),
]
#: Diagonal weights, one positive number per formation state.
Weights = Annotated[tuple[PositiveWeight, ...], BeforeValidator(sequence)]
ScenarioName = Annotated[
    str,
    AfterValidator(
        _name(
            _NAME_PATTERN,
            "must be 1-64 letters, digits, '_', '.' or '-', starting with a letter or digit",
        )
    ),
]
FollowerName = Annotated[
    str,
    AfterValidator(
        _name(
            _FOLLOWER_NAME_PATTERN,
            "must be 1-32 letters, digits or '_', starting with a letter (such as j or k)",
        )
    ),
    AfterValidator(_not_reserved),
]


#: A robot a link follows: ``leader`` (the virtual leader) or a follower's name.
RobotName = Annotated[
    str,
    AfterValidator(
        _name(
            _FOLLOWER_NAME_PATTERN,
            "must be 'leader' (the virtual leader) or a follower's name (1-32 letters, digits "
            "or '_', starting with a letter)",
        )
    ),
]
#: A random generator's seed (``numpy.random.default_rng``): a whole number >= 0.
Seed = Annotated[int, BeforeValidator(_seed)]
#: Whole control steps between a command and its execution, >= 0.
StepDelay = Annotated[int, BeforeValidator(_delay)]


class Section(BaseModel):
    """Base of every part of a scenario: frozen, unknown keys refused."""

    model_config = ConfigDict(extra="forbid", frozen=True)
