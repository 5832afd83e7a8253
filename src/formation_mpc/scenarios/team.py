"""The team sections: a named ``pattern``, the ``obstacles``, and the avoidance defaults."""

from __future__ import annotations

from typing import Annotated, Literal, get_args

from pydantic import AfterValidator, BeforeValidator, model_validator

from formation_mpc.control.team import AVOIDANCE_ORDERS
from formation_mpc.mpc import Avoidance
from formation_mpc.scenarios.fields import (
    MAX_LENGTH,
    Metres,
    Point,
    PositiveCount,
    Section,
    Seed,
    at_most,
    non_negative_in,
    problem_error,
    to_number,
)

__all__ = [
    "DEFAULT_AVOIDANCE_ORDER",
    "DEFAULT_AVOIDANCE_WEIGHT",
    "DEFAULT_TEAM_ESCAPE",
    "DEFAULT_TEAM_RATE_WEIGHT",
    "DEFAULT_TEAM_START_FACTOR",
    "MAX_OBSTACLES",
    "MAX_TEAM_SIZE",
    "PATTERN_TYPES",
    "AvoidanceOrder",
    "ObstacleConfig",
    "PatternConfig",
    "PatternType",
]

#: Weight of the soft collision-avoidance penalty when a team scenario gives none: the
#: default of :class:`~formation_mpc.mpc.Avoidance`.
DEFAULT_AVOIDANCE_WEIGHT: float = Avoidance.weight

#: Weights ``[r_v, r_w]`` of the input-rate penalty (``mpc.rate_weight``) for a team scenario
#: that gives none. Without avoidance, on the paper's cost, 57 of 72 teams written from the
#: documented patterns and leaders chattered (up to 19.5 steps a minute, while they close on
#: their slots); with it none does. Where
#: avoidance competes with the links, the paper's cost lets commands jump between their
#: limits from step to step: the capped iterations end unconverged and the first turn rate of
#: such a plan flips sign from one step to the next. A penalty on the speed alone, (0.1, 0),
#: left that (the worst robot 3 to 33 steps a minute in 11 of 18 teams tried); on the turn
#: rate as well it smooths them, but held robots back in obstacle fields (4 of 18 did not
#: settle) as long as a step kept a trapped plan over a roll-out 6 times better
#: (:data:`DEFAULT_TEAM_START_FACTOR`). Together: all 18 settle, 17 with no chatter at all
#: (``benchmarks/team_chatter_study.py``; see docs/settings.md).
DEFAULT_TEAM_RATE_WEIGHT: tuple[float, float] = (0.1, 0.05)

#: ``mpc.start_factor`` for every team scenario that gives none: every step starts from the
#: better of the constructed plan and the feed-forward roll-out (the paper's scenarios, and
#: ``team-paper-fig2``, which sets it, keep 10).
DEFAULT_TEAM_START_FACTOR: float = 1.0

#: ``mpc.escape`` for team scenarios with obstacles: a follower stopped facing an obstacle
#: (robots do not reverse) is offered first guesses that turn on the spot before they drive.
#: Without them a follower whose slot lay behind an obstacle, or two obstacles too close to
#: pass between, stopped facing it for the rest of the run (0.1 m gap across a line
#: leader's path: 7.8 m from its slot over the last 10 s; see ``tests/test_gaps.py``).
DEFAULT_TEAM_ESCAPE: bool = True

#: Values of ``avoidance_order``: those of :data:`formation_mpc.control.team.AVOIDANCE_ORDERS`
#: (a test keeps the two equal; a ``Literal`` cannot be built from a tuple for type checkers).
AvoidanceOrder = Literal["priority", "mutual"]
#: Whom a follower keeps clear of when a team scenario does not say (see ``Scenario``): the
#: first of :data:`~formation_mpc.control.team.AVOIDANCE_ORDERS`, ``TeamMPC``'s default.
DEFAULT_AVOIDANCE_ORDER: str = AVOIDANCE_ORDERS[0]

#: Values of ``pattern.type``: the patterns :func:`formation_mpc.formations.patterns.make_pattern`
#: builds (a test keeps this equal to its ``PATTERN_TYPES``).
PatternType = Literal["column", "line", "wedge", "diamond", "circle-around"]
#: Names of the patterns ``pattern.type`` may give.
PATTERN_TYPES: tuple[str, ...] = get_args(PatternType)
#: Most followers a team may have; more is surely a typo.
MAX_TEAM_SIZE = 1000
#: Most obstacles a team scenario may have: each is a term of every robot's problem at
#: every instant of the horizon, and the compiled problem grows with them (400 made 125 MB
#: of C source and a 2 s run took 40 s; 1200 ran out of memory while the problem was built).
MAX_OBSTACLES = 100


class PatternConfig(Section):
    """A named formation pattern (``pattern``, model ``team``), in place of ``followers``.

    The followers are named ``f1`` ... ``fn``; see :mod:`formation_mpc.formations.patterns` for the
    links of each type. They start in their slots of the pattern around the leader's pose at
    ``t = 0`` (every robot heading as the leader), shifted by ``start_offset`` and jittered.

    Attributes:
        type: ``column``, ``line``, ``wedge``, ``diamond`` or ``circle-around``.
        n: Number of followers, 1 ... :data:`MAX_TEAM_SIZE` (``diamond``: a multiple of 3).
        spacing: Spacing between neighbours (m), > 0.
        start_offset: Shift ``[dx, dy]`` of every start pose from its slot, in the leader's
            frame at ``t = 0`` (m; ``dx`` ahead, ``dy`` to the left); default ``[-1, 0]``.
        jitter: Standard deviation (m) of normal noise added to each start position
            (each axis), >= 0; default 0.
        seed: Seed of that noise (``numpy.random.default_rng``), an integer >= 0; default 0.
    """

    type: PatternType
    n: PositiveCount
    spacing: Metres
    start_offset: Point = (-1.0, 0.0)
    jitter: Annotated[
        float,
        BeforeValidator(to_number),
        AfterValidator(non_negative_in("m", "a standard deviation")),
        AfterValidator(at_most(MAX_LENGTH, "m", "lengths of a formation of ground robots")),
    ] = 0.0
    seed: Seed = 0

    @model_validator(mode="after")
    def _pattern_exists(self) -> PatternConfig:
        if self.n > MAX_TEAM_SIZE:
            raise problem_error([("n", f"at most {MAX_TEAM_SIZE} followers, got {self.n}")])
        if self.type == "diamond" and self.n % 3:
            raise problem_error(
                [
                    (
                        "n",
                        "a diamond pattern groups its robots in threes (left, right, back); n "
                        f"must be a multiple of 3 (3, 6, 9, ...), got {self.n}",
                    )
                ]
            )
        return self


class ObstacleConfig(Section):
    """A circular obstacle (an item of ``obstacles``, model ``team``).

    Attributes:
        center: Centre ``[x, y]`` (m).
        radius: Radius (m), > 0.
    """

    center: Point
    radius: Metres
