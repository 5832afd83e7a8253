"""The scenario file format: a typed, frozen :class:`Scenario` validated at the door.

A scenario file is a YAML mapping::

    name: paper-fig2
    description: l-psi control, circle leader, follower starts at (1, -0.8, pi/2)
    model: l-psi            # l-psi | l-l | team
    duration: 40.0          # simulated seconds
    robot: {d: 0.1, v_max: 0.8, w_max: pi/2}   # v_min is 0
    leader: {path: circle, center: [0, 0], radius: 0.8, rate: 0.5, phase: 0}
    followers:              # l-psi: one follower (j); l-l: two (j, then k)
      - {name: j, pose: [1.0, -0.8, pi/2]}
    formation: {l_ij: 0.5, psi_ij: pi}          # l-l adds l_ik and l_jk
    mpc: {horizon: 2.0, step: 0.2, max_iterations: 5, P: [0.5, 0.5], S: [1, 1],
          K: [0.8, 0.8], terminal_region: true}
    disturbances:           # optional; every key optional, defaults: no disturbance
      seed: 0               # random generator seed (numpy default_rng), int >= 0
      pose_noise: [0, 0]    # measurement noise std: position (m, each axis), heading (rad)
      actuator_noise: [0, 0]  # executed-speed noise std: v (m/s), w (rad/s)
      input_delay: 0        # whole control steps between a command and its execution
      leader_preview: exact # exact | hold (the leader's current v, w held over the horizon)
      leader_loss: 0.0      # probability in [0, 1) that the leader's message is lost

A ``team`` scenario is a formation graph of any size, one MPC per follower. Each follower
carries its own link, and ``formation`` is not used (the desired values sit on the links)::

    model: team
    followers:              # a robot followed is `leader` (the virtual leader) or a follower
      - {name: a, pose: [-1, 0.5, 0], leader: leader, l: 0.5, psi: 3*pi/4}   # l-psi link
      - {name: b, pose: [-1, -0.5, 0], leader: leader, l: 0.5, psi: -3*pi/4}
      - {name: c, pose: [-1.6, 0, 0], leaders: [a, b], l: [0.6, 0.6]}       # l-l link
    safety_radius: 0.3      # optional (m): collision avoidance between robots' centres
    avoidance_weight: 1000  # optional, > 0; default 1000
    avoidance_order: priority  # optional: priority (default) | mutual
    obstacles:              # optional: circles the robots keep out of
      - {center: [0, 1.3], radius: 0.6}
    mpc: {..., P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8]}   # 2 weights, alike for every link

or, in place of ``followers``, a named pattern (followers ``f1`` ... ``fn``, starting in
their slots around the leader's pose at ``t = 0``, shifted and jittered; see
:mod:`formation_mpc.formations.patterns`)::

    pattern: {type: wedge, n: 10, spacing: 0.5, start_offset: [-1, 0], jitter: 0, seed: 0}
    # type: column | line | wedge | diamond (n a multiple of 3) | circle-around

The links must form a graph rooted at the leader (no cycles, no unknown robots, nobody
following itself), every l-l link must be placeable in the formation's steady state (every
robot heading as the leader; its two circles meet and do not just touch), no two slots may
coincide, and with ``safety_radius`` no two slots may be closer than it.

Every number may be written as an expression (``pi/2``, ``0.5*sqrt(2)``; see
:func:`~formation_mpc.scenarios.expr.parse_number`). Validation collects every problem it
finds and raises one :class:`~formation_mpc.core.errors.ScenarioError` whose ``problems`` name each
field by its dotted path (``robot.v_max``, ``followers[1].pose``, ``mpc.P``); an unknown key
is answered with the closest valid one and the list of allowed keys.

Beyond each field's type and range, the whole scenario is checked before anything runs:

- the leader keeps moving (speed > :data:`MIN_LEADER_SPEED`) over ``[0, duration + horizon]``
  (the controller previews one horizon past the end), which a recorded path may not;
- an l-l pattern is geometrically possible, and ``G`` is not singular at its steady state
  (every robot heading as the leader);
- no two followers (hand points or centres), and no follower's hand point and the leader,
  start within :data:`MIN_START_SEPARATION` of each other (team: the hand point and the
  leader only for followers linked to the leader), and no follower's centre starts inside an
  obstacle;
- ``disturbances.input_delay`` is shorter than the run, and the run has at most
  :data:`MAX_RUN_STEPS` control steps.

To add a section or key later, add a field with a default to :class:`Scenario` or to its
section model; old files keep loading, and the error messages, suggestions and
:meth:`Scenario.to_dict` pick the new field up by themselves.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from numpy.typing import NDArray
from pydantic import (
    AfterValidator,
    BeforeValidator,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from formation_mpc.core.errors import ScenarioError
from formation_mpc.core.robot import RobotSpec
from formation_mpc.formations import FormationModel, make_model
from formation_mpc.formations.feasibility import (
    FeasibilityWarning,
    check_feasibility,
    warned_spans,
)
from formation_mpc.formations.graph import LEADER, FormationGraph, Link
from formation_mpc.formations.patterns import make_pattern
from formation_mpc.leaders import Leader
from formation_mpc.results.criteria import WARNED_MERGE
from formation_mpc.scenarios import checks, team_checks
from formation_mpc.scenarios.disturbances import DisturbancesConfig
from formation_mpc.scenarios.errors import problems_from_validation_error
from formation_mpc.scenarios.fields import (
    MAX_ANGLE,
    Metres,
    PositiveWeight,
    ScenarioName,
    Seconds,
    Section,
    describe,
    fmt,
    none_is_empty,
    plain,
    problem_error,
    sequence_or_none,
)
from formation_mpc.scenarios.followers import FollowerConfig, FormationConfig
from formation_mpc.scenarios.leader import LeaderConfig, build_leader
from formation_mpc.scenarios.models import STATE_NAMES, TEAM_MODEL
from formation_mpc.scenarios.mpc import MpcConfig
from formation_mpc.scenarios.robot import RobotConfig
from formation_mpc.scenarios.team import (
    MAX_OBSTACLES,
    AvoidanceOrder,
    ObstacleConfig,
    PatternConfig,
)

__all__ = ["Scenario", "changed_document", "path_tokens", "validate_scenario"]


def _not_too_many_obstacles(
    value: tuple[ObstacleConfig, ...] | None,
) -> tuple[ObstacleConfig, ...] | None:
    if value is not None and len(value) > MAX_OBSTACLES:
        raise ValueError(
            f"at most {MAX_OBSTACLES} obstacles (each is a term of every robot's problem at "
            f"every instant of the horizon), got {len(value)}"
        )
    return value


def _bearing_problem(value: float) -> str:
    return (
        f"must be within [-{MAX_ANGLE:g}, {MAX_ANGLE:g}] rad (every bearing is within pi of "
        f"one below that; larger ones lose the angle's precision), got {fmt(value)}"
    )


class Scenario(Section):
    """A validated scenario: the model, robot, leader, followers, pattern and controller.

    Build one with :func:`~formation_mpc.scenarios.load_scenario`,
    :func:`~formation_mpc.scenarios.scenario_from_dict` or :func:`validate_scenario`; it is
    frozen, and :meth:`replace` gives a changed, re-validated copy.

    Attributes:
        name: Scenario name (letters, digits, ``_ . -``), used for result folders.
        description: One line on what the scenario shows; default empty.
        model: Formation model, ``"l-psi"``, ``"l-l"`` or ``"team"`` (a formation graph of
            any size: every follower's link, or a named ``pattern``).
        duration: Simulated time (s), > 0.
        robot: The followers' robot.
        leader: The virtual leader's path (one of the ``*Leader`` sections, by ``path``).
        safety_radius: (team) Smallest distance between two robots' centres (m), > 0;
            enables collision avoidance. ``None`` (default): no avoidance.
        avoidance_weight: (team) Weight of the soft avoidance penalty, > 0; default 1000
            (filled in for team scenarios, ``None`` for the others).
        avoidance_order: (team) Whom a follower keeps clear of: ``"priority"`` (default;
            the followers ahead of it in the graph's order from the leader outwards, so
            that of two robots only the later gives way) or ``"mutual"`` (the nearest
            others, whoever they are); ``None`` for the others.
        obstacles: (team) Circular obstacles; default none (``()`` for team scenarios,
            ``None`` for the others).
        pattern: (team) A named pattern, in place of ``followers``; else ``None``.
        followers: The followers: l-psi: ``j``; l-l: ``j`` then ``k``; team: each with its
            link, in the order given (``None`` when a pattern gives them).
        formation: The desired pattern (l-psi and l-l; ``None`` for team, whose desired
            values sit on the links).
        mpc: The controller.
        disturbances: Noise, delay and leader-message faults; by default none.
    """

    name: ScenarioName
    description: str = ""
    model: Literal["l-psi", "l-l", "team"]
    duration: Seconds
    robot: RobotConfig
    leader: LeaderConfig
    safety_radius: Metres | None = Field(default=None, validate_default=True)
    avoidance_weight: PositiveWeight | None = Field(default=None, validate_default=True)
    avoidance_order: AvoidanceOrder | None = Field(default=None, validate_default=True)
    obstacles: Annotated[
        tuple[ObstacleConfig, ...] | None,
        BeforeValidator(sequence_or_none),
        AfterValidator(_not_too_many_obstacles),
    ] = Field(default=None, validate_default=True)
    pattern: PatternConfig | None = Field(default=None, validate_default=True)
    followers: Annotated[tuple[FollowerConfig, ...] | None, BeforeValidator(sequence_or_none)] = (
        Field(default=None, validate_default=True)
    )
    formation: FormationConfig | None = Field(default=None, validate_default=True)
    mpc: MpcConfig
    disturbances: Annotated[DisturbancesConfig, BeforeValidator(none_is_empty)] = Field(
        default_factory=DisturbancesConfig
    )

    # ------------------------------------------------------------ cross checks
    @field_validator("leader")
    @classmethod
    def _leader_builds(cls, leader: Section) -> Section:
        return checks.leader_builds(leader)

    @field_validator("safety_radius", "avoidance_weight", "avoidance_order", "obstacles")
    @classmethod
    def _team_only(cls, value: Any, info: ValidationInfo) -> Any:
        return checks.team_only(value, info.field_name or "", info.data)

    @field_validator("pattern")
    @classmethod
    def _pattern_fits(
        cls, pattern: PatternConfig | None, info: ValidationInfo
    ) -> PatternConfig | None:
        return team_checks.pattern_fits(pattern, info.data)

    @field_validator("followers", mode="before")
    @classmethod
    def _links_only_for_team(cls, value: object, info: ValidationInfo) -> object:
        return checks.links_only_for_team(value, info.data)

    @field_validator("followers")
    @classmethod
    def _followers_fit(
        cls, followers: tuple[FollowerConfig, ...] | None, info: ValidationInfo
    ) -> tuple[FollowerConfig, ...] | None:
        return checks.followers_fit(followers, info.data)

    @field_validator("formation", mode="before")
    @classmethod
    def _no_formation_for_team(cls, value: object, info: ValidationInfo) -> object:
        return checks.no_formation_for_team(value, info.data)

    @field_validator("formation")
    @classmethod
    def _formation_fits(
        cls, formation: FormationConfig | None, info: ValidationInfo
    ) -> FormationConfig | None:
        return checks.formation_fits(formation, info.data)

    @field_validator("mpc")
    @classmethod
    def _weights_fit(cls, mpc: MpcConfig, info: ValidationInfo) -> MpcConfig:
        return team_checks.team_mpc(checks.weights_fit(mpc, info.data), info.data)

    @field_validator("disturbances")
    @classmethod
    def _delay_fits(
        cls, disturbances: DisturbancesConfig, info: ValidationInfo
    ) -> DisturbancesConfig:
        return checks.delay_fits(disturbances, info.data)

    @model_validator(mode="after")
    def _bearings_fit(self) -> Scenario:
        problems = []
        if self.formation is not None and not abs(self.formation.psi_ij) <= MAX_ANGLE:
            problems.append(("formation.psi_ij", _bearing_problem(self.formation.psi_ij)))
        for i, f in enumerate(self.followers or ()):
            if f.psi is not None and not abs(f.psi) <= MAX_ANGLE:
                problems.append((f"followers[{i}].psi", _bearing_problem(f.psi)))
        if problems:
            raise problem_error(problems)
        return self

    @model_validator(mode="after")
    def _run_fits(self) -> Scenario:
        problems = checks.run_problems(self)
        if problems:
            raise problem_error(problems)
        return self

    # ------------------------------------------------------------ derived views
    @property
    def is_team(self) -> bool:
        """Whether this is a ``team`` scenario (a formation graph of any size)."""
        return self.model == TEAM_MODEL

    def team_graph(self) -> FormationGraph:
        """The formation graph: the links in the order of ``followers``, or the pattern's.

        Models ``l-psi`` and ``l-l`` give their equivalent graph: ``j -> leader (l_ij,
        psi_ij)``, and for l-l also ``k -> [leader, j] (l_ik, l_jk)``.
        """
        if self.pattern is not None:
            p = self.pattern
            return FormationGraph(tuple(make_pattern(p.type, p.n, p.spacing, self.robot.d)))
        followers = self.followers or ()
        if self.is_team:
            return FormationGraph(tuple(f.to_link() for f in followers))
        f = self.formation
        assert f is not None
        links = [Link(followers[0].name, (LEADER,), "l-psi", (f.l_ij, f.psi_ij))]
        if self.model == "l-l":
            assert f.l_ik is not None and f.l_jk is not None
            links.append(
                Link(followers[1].name, (LEADER, followers[0].name), "l-l", (f.l_ik, f.l_jk))
            )
        return FormationGraph(tuple(links))

    @property
    def n_followers(self) -> int:
        """Number of followers."""
        return len(self.follower_names)

    @property
    def state_names(self) -> tuple[str, ...]:
        """The formation state names, in state order (team: link by link)."""
        if self.is_team:
            return tuple(name for lk in self.team_graph().links for name in lk.state_names)
        return STATE_NAMES[self.model]

    @property
    def desired(self) -> NDArray[np.float64]:
        """Desired formation states, in state order (team: link by link; a fresh array)."""
        if self.is_team:
            return np.array([x for lk in self.team_graph().links for x in lk.desired], float)
        return np.array([getattr(self.formation, key) for key in self.state_names], dtype=float)

    @property
    def initial_poses(self) -> NDArray[np.float64]:
        """Initial follower poses, shape ``(n_followers, 3)`` (a fresh array).

        For a pattern: the pattern's slots around the leader's pose at ``t = 0``, shifted by
        ``pattern.start_offset`` (in the leader's frame) and jittered; in the order of the
        graph's names.
        """
        if self.pattern is not None:
            return team_checks.pattern_start_poses(self.pattern, self.robot.d, self.build_leader())
        followers = self.followers or ()
        return np.array([f.pose for f in followers], dtype=float).reshape(-1, 3)

    @property
    def follower_names(self) -> list[str]:
        """Follower names in order (a pattern's: ``f1`` ... ``fn``)."""
        if self.pattern is not None:
            return [f"f{i}" for i in range(1, self.pattern.n + 1)]
        return [f.name for f in self.followers or ()]

    def obstacles_array(self) -> NDArray[np.float64]:
        """The obstacles as rows ``x, y, radius``, shape ``(m, 3)`` (``(0, 3)`` for none)."""
        rows = [(*o.center, o.radius) for o in self.obstacles or ()]
        return np.array(rows, dtype=float).reshape(-1, 3)

    def feasibility_warnings(self, duration: float | None = None) -> list[FeasibilityWarning]:
        """Where the formation cannot be held along the leader's path over the run.

        Over ``[0, duration]`` (default the scenario's own). See
        :func:`formation_mpc.formations.feasibility.check_feasibility`.
        """
        return check_feasibility(
            self.team_graph(),
            self.build_leader(),
            self.robot_spec(),
            self.duration if duration is None else duration,
        )

    def warned_spans(self, duration: float | None = None) -> list[list[float]]:
        """The intervals ``[start, end]`` (s) where a team's slots cannot be held, merged.

        From :meth:`feasibility_warnings` over ``[0, duration]`` (default the scenario's
        own); spans less than :data:`~formation_mpc.results.criteria.WARNED_MERGE` apart are
        one, and times are rounded to the nanosecond. Empty for a formation that can be
        held all along (each of the paper's scenarios).
        """
        merged = warned_spans(self.feasibility_warnings(duration), gap=WARNED_MERGE)
        return [[round(a, 9), round(b, 9)] for a, b in merged]

    def robot_spec(self) -> RobotSpec:
        """The followers' :class:`~formation_mpc.core.robot.RobotSpec`."""
        r = self.robot
        return RobotSpec(d=r.d, v_max=r.v_max, w_max=r.w_max, v_min=r.v_min)

    def formation_model(self) -> FormationModel:
        """The formation model (:func:`~formation_mpc.formations.make_model`) of this scenario.

        Raises:
            ValueError: For a team scenario, which has one model per link (see
                :meth:`team_graph`).
        """
        if self.is_team:
            raise ValueError(
                f"{self.name}: model {TEAM_MODEL} has one formation model per link; build them "
                "from team_graph() (formation_mpc.team.TeamMPC does)"
            )
        return make_model(self.model, self.robot.d, self.desired)

    def leader_spec(self) -> dict[str, Any]:
        """The leader as a plain dict: ``path`` and its parameters, defaults filled in."""
        spec: dict[str, Any] = plain(self.leader.model_dump())
        return spec

    def build_leader(self) -> Leader:
        """The leader, built by :func:`formation_mpc.leaders.paths.make_leader`."""
        return build_leader(self.leader)

    # ------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """The fully resolved scenario as plain data: numbers as floats, defaults filled.

        Formation keys the model does not use are left out, and so is ``disturbances`` when
        it is the default (none), so that undisturbed scenarios resolve as before; so are the
        team keys (``safety_radius``, ``avoidance_weight``, ``avoidance_order``,
        ``obstacles``, ``pattern``, the followers' links) where they do not apply. A pattern
        scenario resolves to its pattern, not to the links it expands to. The result
        validates back into an equal scenario.
        """
        doc: dict[str, Any] = plain(self.model_dump())
        for key in (
            "safety_radius",
            "avoidance_weight",
            "avoidance_order",
            "obstacles",
            "pattern",
            "formation",
        ):
            if doc[key] is None:
                del doc[key]
        if doc.get("followers") is None:
            doc.pop("followers", None)
        else:
            doc["followers"] = [_follower_dict(f) for f in doc["followers"]]
        if "formation" in doc:
            doc["formation"] = {k: v for k, v in doc["formation"].items() if v is not None}
        if self.disturbances == DisturbancesConfig():
            del doc["disturbances"]
        if self.is_team:  # the formation first, then avoidance, as in the files
            first = [k for k in doc if k not in _TEAM_KEYS]
            at = first.index("mpc")
            order = [*first[:at], *[k for k in _TEAM_KEYS if k in doc], *first[at:]]
            doc = {k: doc[k] for k in order}
        return doc

    def to_yaml(self) -> str:
        """:meth:`to_dict` as YAML text; loading it gives an equal scenario."""
        return yaml.safe_dump(
            self.to_dict(), sort_keys=False, default_flow_style=None, allow_unicode=True, width=100
        )

    def replace(self, changes: Mapping[str, Any] | None = None, /, **kwargs: Any) -> Scenario:
        """A copy with some values changed, validated again.

        Keys are dotted paths into the document (``"mpc.solver"``, ``"followers[0].pose"``);
        as keyword arguments write ``__`` for the dots (``mpc__solver="ipopt"``). A key naming
        a whole section (``leader``) replaces the section.

        Args:
            changes: Changes by dotted path.
            **kwargs: More changes, ``__`` standing for ``.``.

        Returns:
            The new scenario.

        Raises:
            ScenarioError: If a path cannot be set or the result is invalid.
        """
        items = dict(changes or {})
        items.update(kwargs)
        doc = changed_document(self.to_dict(), items)
        return validate_scenario(doc, source=f"{self.name} (replaced {', '.join(items)})")


_TEAM_KEYS = (
    "pattern",
    "followers",
    "safety_radius",
    "avoidance_weight",
    "avoidance_order",
    "obstacles",
)


def _follower_dict(follower: dict[str, Any]) -> dict[str, Any]:
    """A follower as plain data: no empty link keys; ``l`` a number for an l-psi link."""
    out = {k: v for k, v in follower.items() if v is not None}
    if "leader" in out and isinstance(out.get("l"), list) and len(out["l"]) == 1:
        out["l"] = out["l"][0]
    return out


_TOKEN = re.compile(r"\[(\d+)\]|([^.\[\]]+)")


def changed_document(doc: Any, changes: Mapping[str, Any]) -> Any:
    """A copy of a parsed scenario document with values set by dotted path.

    As :meth:`Scenario.replace`, but on the document as written, before any validation: a
    change can mend a file that is invalid without it. A document that is not a mapping
    is returned as it is (its validation says so).

    Raises:
        ScenarioError: A path that cannot be set (naming the path).
    """
    if not isinstance(doc, dict):
        return doc
    out = copy.deepcopy(doc)
    for key, value in changes.items():
        _set_path(out, key, plain(value))
    return out


#: A dotted path as :meth:`Scenario.replace` takes it: names (or item numbers) joined by
#: dots, each name with any ``[i]`` after it (no leading zeros, nothing between).
_SET_PATH = re.compile(
    r"^(?:[A-Za-z_][\w-]*|\d+)(?:\[(?:0|[1-9]\d*)\])*"
    r"(?:\.(?:[A-Za-z_][\w-]*|\d+)(?:\[(?:0|[1-9]\d*)\])*)*$"
)


def path_tokens(key: str) -> list[str | int]:
    """A dotted path's names and item numbers: ``followers[0].pose`` as ``followers, 0, pose``.

    ``__`` separates as ``.`` does, and a name of digits is an item number.
    """
    return [
        int(index) if index else int(name) if name.isdigit() else name
        for index, name in _TOKEN.findall(key.replace("__", "."))
    ]


def _set_path(doc: dict[str, Any], key: str, value: Any) -> None:
    """Set ``value`` at the dotted path ``key`` of ``doc`` (``__`` also separates)."""
    dotted = key.replace("__", ".")
    if "" in re.sub(r"\[[^\]]*\]", "", dotted).split("."):
        raise ScenarioError([(key, "cannot set: an empty name between dots")])
    if re.search(r"\[\s*-", dotted):
        raise ScenarioError([(key, "cannot set: list items are counted from [0]; no [-1]")])
    if not _SET_PATH.match(dotted):
        raise ScenarioError(
            [(key, "cannot set: not a dotted path such as mpc.horizon or followers[0].pose")]
        )
    tokens = path_tokens(key)
    if not tokens:
        raise ScenarioError([(key, "cannot set: empty path")])
    node: Any = doc
    for i, token in enumerate(tokens):
        last = i == len(tokens) - 1
        if isinstance(token, int):
            if not isinstance(node, list) or not -len(node) <= token < len(node):
                raise ScenarioError([(key, f"cannot set: no list item [{token}] there")])
        elif not isinstance(node, dict):
            raise ScenarioError([(key, f"cannot set: {token!r} is not inside a mapping")])
        if last:
            node[token] = value
        elif isinstance(token, str) and token not in node:
            node[token] = {}
            node = node[token]
        else:
            node = node[token]


def validate_scenario(
    doc: object, source: str | None = None, base_dir: str | Path | None = None
) -> Scenario:
    """Validate a scenario document (the parsed YAML mapping).

    Args:
        doc: The document.
        source: Where it came from (a file name), for messages.
        base_dir: Folder that relative file names (``leader.file``) start from.

    Returns:
        The validated scenario.

    Raises:
        ScenarioError: Listing every problem found.
    """
    if not isinstance(doc, Mapping):
        if doc is None:
            raise ScenarioError([("scenario", "the document is empty; expected a mapping")], source)
        raise ScenarioError(
            [("scenario", f"expected a mapping of keys to values, got {describe(doc)}")], source
        )
    context = {"base_dir": None if base_dir is None else Path(base_dir)}
    try:
        return Scenario.model_validate(dict(doc), context=context)
    except ValidationError as exc:
        raise ScenarioError(problems_from_validation_error(exc, Scenario), source) from None
