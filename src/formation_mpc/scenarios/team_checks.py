"""Checks of a team scenario: its graph, its steady state, where its robots start.

A team's followers are checked in stages, each only if the one before passed: their links
and names, the graph (known robots, no cycles), the steady state (every l-l link placeable,
no two slots on one place) and the start poses (apart, off the leader, out of the obstacles).
A pattern is checked the same way from its expanded links.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.formations.graph import LEADER, FormationGraph, graph_problems
from formation_mpc.formations.patterns import make_pattern, pattern_slots
from formation_mpc.leaders import Leader
from formation_mpc.mpc.problem import Avoidance
from formation_mpc.scenarios.fields import fmt, problem_error
from formation_mpc.scenarios.followers import FollowerConfig, duplicate_names
from formation_mpc.scenarios.leader import leader_of
from formation_mpc.scenarios.models import TEAM_MODEL
from formation_mpc.scenarios.mpc import MpcConfig
from formation_mpc.scenarios.robot import RobotConfig
from formation_mpc.scenarios.starts import MIN_START_SEPARATION, start_problems
from formation_mpc.scenarios.team import (
    DEFAULT_TEAM_ESCAPE,
    DEFAULT_TEAM_RATE_WEIGHT,
    DEFAULT_TEAM_START_FACTOR,
    MAX_TEAM_SIZE,
    PatternConfig,
)

if TYPE_CHECKING:
    from formation_mpc.scenarios.document import Scenario

__all__ = [
    "pattern_fits",
    "pattern_start_poses",
    "safety_problem",
    "team_followers",
    "team_mpc",
]


def _graph_problems(followers: tuple[FollowerConfig, ...]) -> list[tuple[str, str]]:
    """The graph's problems (:func:`~formation_mpc.formations.graph.graph_problems`) by field."""
    found = graph_problems([(f.name, f.refs) for f in followers])
    return [
        (f"[{i}].name" if key == "name" else f"[{i}].{followers[i].link_key}", message)
        for i, key, message in found
    ]


def _field_of(message_field: str, followers: tuple[FollowerConfig, ...]) -> str:
    """``followers[i].<key>`` for a :class:`ConfigurationError` field ``followers.<name>...``."""
    rest = message_field.removeprefix("followers").lstrip(".")
    name, _, sub = rest.partition(".")
    for i, f in enumerate(followers):
        if f.name == name:
            return f"[{i}].{sub or f.link_key}"
    return ""


def _closest_slots(slots: NDArray[np.float64], limit: float) -> tuple[int, int, float] | None:
    """The closest two slot centres below ``limit``: ``(i, j, gap)``, else None."""
    if len(slots) < 2:
        return None
    c = slots[:, :2]
    gap = np.hypot(c[:, None, 0] - c[None, :, 0], c[:, None, 1] - c[None, :, 1])
    gap[np.diag_indices(len(c))] = np.inf
    i, j = np.unravel_index(int(np.argmin(gap)), gap.shape)
    if gap[i, j] >= limit:
        return None
    return (int(max(i, j)), int(min(i, j)), float(gap[i, j]))


def pattern_start_poses(pattern: PatternConfig, d: float, leader: Leader) -> NDArray[np.float64]:
    """Start poses of a pattern: its slots at the leader's pose at t = 0, shifted, jittered."""
    links = make_pattern(pattern.type, pattern.n, pattern.spacing, d)
    with np.errstate(all="ignore"):
        start = leader.state(0.0)
    poses = pattern_slots(links, start.pose, d)
    c, s = math.cos(start.theta), math.sin(start.theta)
    dx, dy = pattern.start_offset
    poses[:, 0] += c * dx - s * dy
    poses[:, 1] += s * dx + c * dy
    noise = np.random.default_rng(pattern.seed).normal(0.0, pattern.jitter, (pattern.n, 2))
    poses[:, :2] += noise
    return poses


def _steady_state_problems(
    followers: tuple[FollowerConfig, ...], robot: object
) -> list[tuple[str, str]]:
    """The graph the links make, and its slots (robots heading as the leader) apart."""
    try:
        graph = FormationGraph(tuple(f.to_link() for f in followers))
    except ConfigurationError as exc:  # any check the graph makes beyond ours
        return [(_field_of(exc.field, followers), exc.problem)]
    if not isinstance(robot, RobotConfig):
        return []
    try:
        slots = pattern_slots(graph, (0.0, 0.0, 0.0), robot.d)
    except ConfigurationError as exc:
        return [(_field_of(exc.field, followers), exc.problem)]
    clash = _closest_slots(slots, MIN_START_SEPARATION)
    if clash is not None:
        i, j, gap = clash
        a, b = followers[i], followers[j]
        return [
            (
                f"[{i}]",
                f"{a.name}'s link puts it {gap:.4f} m from {b.name} (followers[{j}]) in the "
                "formation's steady state (every robot heading as the leader); two robots "
                "cannot hold the same place; change its l or psi",
            )
        ]
    return []


def team_followers(
    followers: tuple[FollowerConfig, ...] | None, data: Mapping[str, Any]
) -> tuple[FollowerConfig, ...] | None:
    """Check a team's followers: their links, the graph, its steady state, the start poses."""
    # an invalid pattern is missing from data; a pattern not given is there as None
    pattern_given = "pattern" not in data or data["pattern"] is not None
    if followers is None:
        if pattern_given:
            return None
        raise problem_error(
            [
                (
                    "",
                    f"missing required key: model {TEAM_MODEL} needs followers (a list of "
                    "followers, each with its link) or pattern (a named pattern)",
                )
            ]
        )
    if pattern_given:
        raise problem_error(
            [
                (
                    "",
                    f"model {TEAM_MODEL} takes followers or pattern, not both; remove one of them",
                )
            ]
        )
    if not followers:
        raise problem_error([("", "needs at least one follower")])
    if len(followers) > MAX_TEAM_SIZE:
        raise problem_error([("", f"at most {MAX_TEAM_SIZE} followers, got {len(followers)}")])
    problems = [
        (
            f"[{i}].leader",
            f"missing required key: in model {TEAM_MODEL} each follower names the robot it "
            "follows: leader (an l-psi link, with l and psi) or leaders (an l-l link, with "
            "l: [l_a, l_b])",
        )
        for i, f in enumerate(followers)
        if f.link_kind is None
    ]
    problems += duplicate_names(followers)
    if problems:
        raise problem_error(problems)
    problems = _graph_problems(followers)
    if problems:
        raise problem_error(problems)
    robot = data.get("robot")
    problems = _steady_state_problems(followers, robot)
    if problems:
        raise problem_error(problems)
    if not isinstance(robot, RobotConfig):
        return followers
    leader = leader_of(data.get("leader"))
    poses = np.array([f.pose for f in followers], dtype=float).reshape(-1, 3)
    problems = start_problems(
        [f.name for f in followers],
        poses,
        robot.d,
        [LEADER in f.refs for f in followers],
        leader,
        data.get("obstacles") or (),
        lambda i, kind: f"[{i}].pose",
        lambda j: f" (followers[{j}])",
        lambda i: "its separation from the leader",
    )
    if problems:
        raise problem_error(problems)
    return followers


def pattern_fits(pattern: PatternConfig | None, data: Mapping[str, Any]) -> PatternConfig | None:
    """A pattern: only for a team, its links buildable, its robots starting apart."""
    model = data.get("model")
    if pattern is None:
        return None
    if model != TEAM_MODEL:
        if isinstance(model, str):
            raise problem_error(
                [
                    (
                        "",
                        f"only for model {TEAM_MODEL} (a named pattern of any size); model "
                        f"{model} keeps its pattern in formation",
                    )
                ]
            )
        return pattern
    robot = data.get("robot")
    if not isinstance(robot, RobotConfig):
        return pattern

    try:
        links = make_pattern(pattern.type, pattern.n, pattern.spacing, robot.d)
    except ValueError as exc:
        raise problem_error([("spacing", str(exc))]) from None
    leader = leader_of(data.get("leader"))
    if leader is None:
        return pattern
    poses = pattern_start_poses(pattern, robot.d, leader)
    names = [lk.follower for lk in links]
    linked = ["leader" in lk.refs for lk in links]

    # Who is on the leader or in an obstacle without the jitter: the jitter put the others
    # there (a start the file does not give is not the offset's fault).
    unjittered: set[tuple[int, str]] = set()
    if pattern.jitter > 0:

        def seen(i: int, kind: str) -> str:
            unjittered.add((i, kind))
            return ""

        still = pattern_start_poses(pattern.model_copy(update={"jitter": 0.0}), robot.d, leader)
        obstacles = data.get("obstacles") or ()
        start_problems(names, still, robot.d, linked, leader, obstacles, seen, str, str)

    def field(i: int, kind: str) -> str:
        # Two robots on top of each other: the jitter put them there, or (the offset moves
        # all alike) the spacing; one on the leader or in an obstacle: where they start,
        # unless it is only there with the jitter.
        if kind == "pair":
            return "jitter" if pattern.jitter > 0 else "spacing"
        if pattern.jitter > 0 and (i, kind) not in unjittered:
            return "jitter"
        return "start_offset"

    problems = start_problems(
        names,
        poses,
        robot.d,
        linked,
        leader,
        data.get("obstacles") or (),
        field,
        lambda j: "",
        lambda i: "its separation from the leader",
    )
    if problems:
        raise problem_error(problems)
    return pattern


def safety_problem(scenario: Scenario, radius: float) -> tuple[str, str] | None:
    """Two slots of the formation closer than the plans keep robots apart (they would fight).

    The plans keep ``safety_radius`` plus :attr:`Avoidance.margin
    <formation_mpc.mpc.Avoidance>` between centres, so two slots closer than that can never
    both be held. The largest radius allowed is rounded down, so that it passes.
    """
    graph = scenario.team_graph()
    slots = pattern_slots(graph, (0.0, 0.0, 0.0), scenario.robot.d)
    margin = Avoidance.margin
    clash = _closest_slots(slots, radius + margin)
    if clash is None:
        return None
    i, j, gap = clash
    a, b = graph.names[j], graph.names[i]
    change = "pattern.spacing" if scenario.pattern is not None else f"{a}'s or {b}'s link"
    largest = _rounded_down(gap - margin)
    allowed = f"safety_radius <= {largest:.4g} m, or " if largest > 0 else ""
    return (
        "safety_radius",
        f"{a} and {b} would hold slots {gap:.4g} m apart (centres, in the formation's "
        f"steady state, every robot heading as the leader), closer than the "
        f"{fmt(radius + margin)} m the plans keep (safety_radius = {fmt(radius)} m plus a "
        f"margin of {fmt(margin)} m): collision avoidance would fight the formation for good; "
        f"allowed: {allowed}widen {change}",
    )


def _rounded_down(x: float) -> float:
    """``x`` to 4 significant digits, never above it (a limit quoted that still passes)."""
    if not x > 0 or not math.isfinite(x):
        return x
    value = float(f"{x:.4g}")
    if value > x:
        unit = 10.0 ** (math.floor(math.log10(x)) - 3)
        value = float(f"{math.floor(x / unit) * unit:.4g}")
    return value


def team_mpc(mpc: MpcConfig, data: Mapping[str, Any]) -> MpcConfig:
    """The ``mpc`` section with a team's defaults filled in, so that it resolves with them.

    A team whose section gives no ``rate_weight`` gets
    :data:`~formation_mpc.scenarios.team.DEFAULT_TEAM_RATE_WEIGHT`, and none ``start_factor``
    :data:`~formation_mpc.scenarios.team.DEFAULT_TEAM_START_FACTOR`; one with obstacles that
    gives no ``escape`` gets :data:`~formation_mpc.scenarios.team.DEFAULT_TEAM_ESCAPE`. The
    other models' sections are returned as they are (the paper's cost and first guesses).

    Args:
        mpc: The validated section.
        data: The fields of the scenario validated before it (``model``,
            ``safety_radius``, ``obstacles``).
    """
    if data.get("model") != TEAM_MODEL:
        return mpc
    given = mpc.model_fields_set
    update: dict[str, Any] = {}
    if "rate_weight" not in given:
        update["rate_weight"] = DEFAULT_TEAM_RATE_WEIGHT
    if "start_factor" not in given:
        update["start_factor"] = DEFAULT_TEAM_START_FACTOR
    if data.get("obstacles") and "escape" not in given:
        update["escape"] = DEFAULT_TEAM_ESCAPE
    return mpc.model_copy(update=update) if update else mpc
