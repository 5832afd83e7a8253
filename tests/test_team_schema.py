"""Team scenarios: formation graphs and named patterns in scenario files."""

from __future__ import annotations

import copy
import inspect
import math
from importlib import resources
from typing import Any, get_args

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from formation_mpc.control.team import AVOIDANCE_ORDERS, TeamMPC
from formation_mpc.core.errors import ScenarioError
from formation_mpc.formations.graph import LEADER, FormationGraph, Link
from formation_mpc.formations.patterns import make_pattern, pattern_slots
from formation_mpc.mpc import Avoidance
from formation_mpc.scenarios import (
    DEFAULT_AVOIDANCE_ORDER,
    DEFAULT_AVOIDANCE_WEIGHT,
    MODEL_NAMES,
    TEAM_MODEL,
    PatternConfig,
    Scenario,
    load_scenario,
    load_scenario_text,
    registered_names,
    scenario_from_dict,
)

PI = math.pi
TEAM_SCENARIOS = ["team-column-20", "team-obstacle-gap", "team-paper-fig2", "team-wedge-10"]
MPC = {
    "horizon": 2.0,
    "step": 0.2,
    "max_iterations": 5,
    "P": [0.5, 0.5],
    "S": [1, 1],
    "K": [0.8, 0.8],
    "terminal_region": True,
}


def _raw(name: str) -> dict[str, Any]:
    text = resources.files("formation_mpc.scenarios").joinpath("data", f"{name}.yaml").read_text()
    return yaml.safe_load(text)


def _follower(name: str, pose: list[Any], **link: Any) -> dict[str, Any]:
    return {"name": name, "pose": pose, **link}


THREE = [
    _follower("a", [-1, 0.5, 0], leader="leader", l=0.5, psi="3*pi/4"),
    _follower("b", [-1, -0.5, 0], leader="leader", l=0.5, psi="-3*pi/4"),
    _follower("c", [-1.6, 0, 0], leaders=["a", "b"], l=[0.6, 0.6]),
]


def _doc(**changes: Any) -> dict[str, Any]:
    """A team document (a line leader, three followers), with top-level changes."""
    doc: dict[str, Any] = {
        "name": "team-test",
        "model": "team",
        "duration": 20.0,
        "robot": {"d": 0.1, "v_max": 0.8, "w_max": "pi/2"},
        "leader": {"path": "line", "start": [0, 0], "heading": 0, "speed": 0.3},
        "followers": copy.deepcopy(THREE),
        "mpc": dict(MPC),
    }
    for key, value in changes.items():
        if value is None:
            doc.pop(key, None)
        else:
            doc[key] = value
    return doc


def _refused(doc: dict[str, Any]) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(doc, source="doc")
    assert all(field and message for field, message in info.value.problems)
    return info.value


def _fields(exc: ScenarioError) -> list[str]:
    return [field for field, _ in exc.problems]


# --------------------------------------------------------------------------- registered
def test_team_scenarios_are_registered() -> None:
    assert set(TEAM_SCENARIOS) <= set(registered_names())
    assert TEAM_MODEL == "team" and TEAM_MODEL in MODEL_NAMES


@pytest.mark.parametrize("name", TEAM_SCENARIOS)
def test_team_scenario_loads_and_round_trips(name: str) -> None:
    s = load_scenario(name)
    assert s.name == name and s.is_team and s.model == "team"
    assert _raw(name)["name"] == name
    graph = s.team_graph()
    assert isinstance(graph, FormationGraph)
    assert list(graph.names) == s.follower_names
    assert s.n_followers == len(graph.links)
    poses = s.initial_poses
    assert poses.shape == (s.n_followers, 3)
    assert s.formation is None
    again = load_scenario_text(s.to_yaml(), "round-trip")
    assert again == s
    assert again.to_dict() == s.to_dict()
    np.testing.assert_array_equal(again.initial_poses, poses)
    assert (s.mpc.P, s.mpc.S, s.mpc.K) == ((0.5, 0.5), (1.0, 1.0), (0.8, 0.8))
    assert (s.mpc.horizon, s.mpc.step, s.mpc.max_iterations) == (2.0, 0.2, 5)
    # the column's hand point sits as far ahead as its spacing (see the scenario file)
    assert s.robot_spec().d == (0.5 if name == "team-column-20" else 0.1)
    assert s.robot.v_max == 0.8
    assert s.avoidance_weight == DEFAULT_AVOIDANCE_WEIGHT
    with pytest.raises(ValueError, match="one formation model per link"):
        s.formation_model()


def test_team_wedge_10() -> None:
    s = load_scenario("team-wedge-10")
    assert s.leader_spec() == {
        "path": "circle",
        "center": [0.0, 0.0],
        "radius": 4.0,
        "rate": 0.1,
        "phase": 0.0,
    }
    assert (s.duration, s.safety_radius) == (60.0, 0.3)
    assert s.pattern is not None and (s.pattern.type, s.pattern.n) == ("wedge", 10)
    assert s.team_graph().links == tuple(make_pattern("wedge", 10, 0.5, 0.1))
    assert s.followers is None and s.obstacles_array().shape == (0, 3)
    assert "followers" not in s.to_dict() and s.to_dict()["pattern"]["type"] == "wedge"


def test_team_column_20() -> None:
    s = load_scenario("team-column-20")
    assert s.leader.path == "lemniscate" and s.leader.size == 4.0 and s.leader.rate == 0.05
    graph = s.team_graph()
    assert len(graph.links) == 20 and s.safety_radius == 0.3
    assert [lk.refs[0] for lk in graph.links] == [LEADER] + [f"f{i}" for i in range(1, 20)]
    assert all(lk.desired == (0.5, PI) for lk in graph.links)


def test_team_obstacle_gap() -> None:
    s = load_scenario("team-obstacle-gap")
    np.testing.assert_array_equal(s.obstacles_array(), [[0, 1.3, 0.6], [0, -1.3, 0.6]])
    slots = pattern_slots(s.team_graph(), (0, 0, 0), s.robot.d)
    width = slots[:, 1].max() - slots[:, 1].min()
    gap = (1.3 - 0.6) * 2
    assert width > gap  # the wedge must squeeze through
    assert s.leader_spec()["start"] == [-6.0, 0.0] and s.leader_spec()["speed"] == 0.3


def test_team_paper_fig2_is_the_paper_problem() -> None:
    team, paper = load_scenario("team-paper-fig2"), load_scenario("paper-fig2")
    (link,) = team.team_graph().links
    assert link == Link("j", (LEADER,), "l-psi", (0.5, PI))
    assert team.team_graph() == paper.team_graph()
    assert team.safety_radius is None and team.obstacles_array().shape == (0, 3)
    np.testing.assert_array_equal(team.initial_poses, paper.initial_poses)
    assert team.leader == paper.leader and team.robot == paper.robot and team.mpc == paper.mpc
    assert team.duration == paper.duration
    assert team.state_names == ("l_leader_j", "psi_leader_j")
    np.testing.assert_array_equal(team.desired, paper.desired)


def test_pattern_starts_behind_its_slots() -> None:
    s = load_scenario("team-wedge-10")
    leader = s.build_leader().state(0.0)
    slots = pattern_slots(s.team_graph(), leader.pose, s.robot.d)
    offset = np.array([-0.5 * math.cos(leader.theta), -0.5 * math.sin(leader.theta)])
    np.testing.assert_allclose(
        s.initial_poses[:, :2] - slots[:, :2], offset[None].repeat(10, 0), atol=1e-12
    )
    np.testing.assert_allclose(s.initial_poses[:, 2], leader.theta, atol=0)


def test_pattern_default_offset_and_seeded_jitter() -> None:
    doc = _doc(followers=None, pattern={"type": "line", "n": 6, "spacing": 0.5})
    s = scenario_from_dict(doc)
    assert s.pattern == PatternConfig(type="line", n=6, spacing=0.5)
    assert s.pattern.start_offset == (-1.0, 0.0) and s.pattern.jitter == 0.0
    slots = pattern_slots(s.team_graph(), (0, 0, 0), 0.1)
    np.testing.assert_allclose(s.initial_poses[:, :2], slots[:, :2] + [-1.0, 0.0], atol=1e-12)
    jittered = s.replace(pattern__jitter=0.05, pattern__seed=7)
    same = s.replace(pattern__jitter=0.05, pattern__seed=7)
    other = s.replace(pattern__jitter=0.05, pattern__seed=8)
    np.testing.assert_array_equal(jittered.initial_poses, same.initial_poses)
    assert not np.allclose(jittered.initial_poses, other.initial_poses)
    moved = jittered.initial_poses[:, :2] - s.initial_poses[:, :2]
    assert 0 < np.abs(moved).max() < 0.25
    np.testing.assert_array_equal(jittered.initial_poses[:, 2], 0.0)


def test_team_with_links_round_trips() -> None:
    s = scenario_from_dict(
        _doc(safety_radius=0.2, avoidance_weight=50, obstacles=[{"center": [3, 2], "radius": 0.5}])
    )
    graph = s.team_graph()
    assert graph.links == (
        Link("a", (LEADER,), "l-psi", (0.5, 3 * PI / 4)),
        Link("b", (LEADER,), "l-psi", (0.5, -3 * PI / 4)),
        Link("c", ("a", "b"), "l-l", (0.6, 0.6)),
    )
    assert s.follower_names == ["a", "b", "c"]
    assert s.state_names == (
        "l_leader_a",
        "psi_leader_a",
        "l_leader_b",
        "psi_leader_b",
        "l_a_c",
        "l_b_c",
    )
    np.testing.assert_allclose(s.desired, [0.5, 3 * PI / 4, 0.5, -3 * PI / 4, 0.6, 0.6])
    np.testing.assert_array_equal(s.initial_poses, [[-1, 0.5, 0], [-1, -0.5, 0], [-1.6, 0, 0]])
    assert (s.safety_radius, s.avoidance_weight) == (0.2, 50.0)
    assert s.avoidance_order == "priority"  # the default, filled in for teams
    np.testing.assert_array_equal(s.obstacles_array(), [[3, 2, 0.5]])
    out = s.to_dict()
    assert list(out)[:10] == [
        "name",
        "description",
        "model",
        "duration",
        "robot",
        "leader",
        "followers",
        "safety_radius",
        "avoidance_weight",
        "avoidance_order",
    ]
    assert out["followers"][0] == {
        "name": "a",
        "pose": [-1.0, 0.5, 0.0],
        "leader": "leader",
        "l": 0.5,
        "psi": 3 * PI / 4,
    }
    assert out["followers"][2] == {
        "name": "c",
        "pose": [-1.6, 0.0, 0.0],
        "leaders": ["a", "b"],
        "l": [0.6, 0.6],
    }
    assert "formation" not in out and "pattern" not in out
    assert load_scenario_text(s.to_yaml()) == s
    mutual = s.replace(avoidance_order="mutual")
    assert mutual.avoidance_order == "mutual" and load_scenario_text(mutual.to_yaml()) == mutual
    assert s.replace({"followers[2].l": [0.7, 0.6]}).team_graph().link("c").desired == (0.7, 0.6)


def test_other_models_keep_their_shape() -> None:
    s = load_scenario("paper-fig7")
    assert not s.is_team and s.safety_radius is None and s.pattern is None
    assert s.obstacles_array().shape == (0, 3)
    out = s.to_dict()
    assert s.avoidance_order is None
    keys = {"safety_radius", "avoidance_weight", "avoidance_order", "obstacles", "pattern"}
    assert not keys & set(out)
    assert out["followers"] == [
        {"name": "j", "pose": [0.8, -0.4, PI / 2]},
        {"name": "k", "pose": [0.8, -0.8, PI / 2]},
    ]
    j, k = s.team_graph().links
    assert j == Link("j", (LEADER,), "l-psi", (0.5, 3 * PI / 4))
    assert k == Link("k", (LEADER, "j"), "l-l", (0.5, 0.5 * math.sqrt(2)))


# --------------------------------------------------------------------------- refusals
@pytest.mark.parametrize(
    ("followers", "field", "fragment"),
    [
        (
            [
                _follower("a", [-1, 0.5, 0], leader="b", l=0.5, psi=PI),
                _follower("b", [-1, -0.5, 0], leader="c", l=0.5, psi=PI),
                _follower("c", [-2, 0, 0], leader="a", l=0.5, psi=PI),
            ],
            "followers[0].leader",
            "the links form a cycle (a -> b -> c -> a)",
        ),
        (
            [
                _follower("x", [-3, 0.5, 0], leader="b", l=0.5, psi=PI),
                _follower("a", [-1, 0.5, 0], leaders=["leader", "b"], l=[0.5, 0.5]),
                _follower("b", [-1, -0.5, 0], leader="a", l=0.5, psi=PI),
            ],
            "followers[1].leaders",
            "cycle (a -> b -> a)",
        ),
        (
            [_follower("a", [-1, 0.5, 0], leader="leadr", l=0.5, psi=PI)],
            "followers[0].leader",
            "follows unknown robot 'leadr'; did you mean 'leader'? (known: leader, a)",
        ),
        (
            [*THREE[:2], _follower("c", [-1.6, 0, 0], leaders=["a", "bb"], l=[0.6, 0.6])],
            "followers[2].leaders",
            "unknown robot 'bb'; did you mean 'b'?",
        ),
        (
            [_follower("a", [-1, 0.5, 0], leader="a", l=0.5, psi=PI)],
            "followers[0].leader",
            "a cannot follow itself",
        ),
        (
            [THREE[0], {**THREE[1], "name": "a"}],
            "followers[1].name",
            "duplicate follower name 'a'",
        ),
        (
            [_follower("leader", [-1, 0.5, 0], leader="leader", l=0.5, psi=PI)],
            "followers[0].name",
            "the virtual leader's name",
        ),
        (
            [*THREE[:2], _follower("c", [-1.6, 0, 0], leaders=["a", "a"], l=[0.6, 0.6])],
            "followers[2].leaders",
            "the two leaders must differ",
        ),
        (
            [_follower("a", [-1, 0.5, 0])],
            "followers[0].leader",
            "each follower names the robot it follows",
        ),
        (
            [_follower("a", [-1, 0.5, 0], leader="leader", l=[0.5, 0.6], psi=PI)],
            "followers[0].l",
            "an l-psi link (leader: ...) keeps one distance l",
        ),
        (
            [*THREE[:2], _follower("c", [-1.6, 0, 0], leaders=["a", "b"], l=0.6)],
            "followers[2].l",
            "keeps 2 distances",
        ),
        (
            [*THREE[:2], {**THREE[2], "psi": 1.0}],
            "followers[2].psi",
            "an l-l link has no bearing",
        ),
        (
            [_follower("a", [-1, 0.5, 0], leader="leader", leaders=["leader", "b"], l=0.5)],
            "followers[0].leaders",
            "not both",
        ),
        (
            [*THREE[:2], _follower("c", [-1.6, 0, 0], leaders=["a", "b"], l=[0.2, 0.2])],
            "followers[2].l",
            "cannot meet; allowed: |l_a - l_b| <= 0.707107 m <= l_a + l_b",
        ),
        (
            [*THREE[:2], _follower("c", [-1.6, 0, 0], leaders=["a", "b"], l=[0.5**1.5] * 2)],
            "followers[2].l",
            "degenerate link: the two circles touch",
        ),
        (
            [THREE[0], {**THREE[0], "name": "b", "pose": [-1, -0.5, 0]}],
            "followers[1]",
            "two robots cannot hold the same place",
        ),
        (
            [THREE[0], {**THREE[1], "pose": [-1, 0.5, 0]}],
            "followers[1].pose",
            "b's hand point starts 0.0000 m from a's hand point (followers[0])",
        ),
        (
            [_follower("a", [-0.1, 0, 0], leader="leader", l=0.5, psi=PI)],
            "followers[0].pose",
            "a's hand point starts 0.0000 m from the leader's position (0, 0) at t = 0",
        ),
        ([], "followers", "needs at least one follower"),
    ],
)
def test_bad_team_followers(followers: list[Any], field: str, fragment: str) -> None:
    exc = _refused(_doc(followers=followers))
    assert field in _fields(exc), exc
    assert fragment in str(exc), exc


@pytest.mark.parametrize(
    ("changes", "field", "fragment"),
    [
        (
            {"pattern": {"type": "wedge", "n": 3, "spacing": 0.5}},
            "followers",
            "takes followers or pattern, not both",
        ),
        ({"followers": None}, "followers", "needs followers (a list of followers"),
        (
            {"followers": None, "pattern": {"type": "wege", "n": 3, "spacing": 0.5}},
            "pattern.type",
            "unknown value 'wege'; did you mean 'wedge'? (choose one of column, line, "
            "wedge, diamond, circle-around)",
        ),
        (
            {"followers": None, "pattern": {"type": "diamond", "n": 4, "spacing": 0.5}},
            "pattern.n",
            "n must be a multiple of 3",
        ),
        (
            {"followers": None, "pattern": {"type": "diamond", "n": 3, "spacing": 0.15}},
            "pattern.spacing",
            "a diamond needs spacing > 2 d",
        ),
        (
            {"followers": None, "pattern": {"type": "line", "n": 3, "spacng": 0.5}},
            "pattern.spacng",
            "unknown key 'spacng'; did you mean 'spacing'? allowed: type, n, spacing, "
            "start_offset, jitter, seed",
        ),
        (
            {"followers": None, "pattern": {"type": "line", "n": 0, "spacing": 0.5}},
            "pattern.n",
            "must be an integer >= 1",
        ),
        (
            {"followers": None, "pattern": {"type": "line", "n": 5000, "spacing": 0.5}},
            "pattern.n",
            "at most 1000 followers",
        ),
        (
            {
                "followers": None,
                "pattern": {"type": "line", "n": 3, "spacing": 0.5, "jitter": -0.1},
            },
            "pattern.jitter",
            "must be >= 0 m (a standard deviation)",
        ),
        (
            {
                "followers": None,
                "pattern": {"type": "column", "n": 2, "spacing": 0.5, "start_offset": [0.5, 0]},
            },
            "pattern.start_offset",
            "f1's hand point starts 0.0000 m from the leader's position",
        ),
        (
            # Robots on top of each other with no jitter: the spacing did it, not the offset.
            {"followers": None, "pattern": {"type": "wedge", "n": 3, "spacing": 1e-9}},
            "pattern.spacing",
            "f2's hand point starts 0.0000 m from f1's hand point",
        ),
        (
            # In the obstacle only with the jitter (seed 1; unjittered the start is 0.45 m
            # from its centre): the jitter put it there, not the offset the file leaves out.
            {
                "followers": None,
                "pattern": {"type": "column", "n": 2, "spacing": 0.5, "jitter": 0.3, "seed": 1},
                "obstacles": [{"center": [-1.6, 0.45], "radius": 0.3}],
            },
            "pattern.jitter",
            "f1's centre starts inside obstacles[0] (0.2284 m from its centre",
        ),
        (
            # ... and inside without it as well: the offset put it there.
            {
                "followers": None,
                "pattern": {"type": "column", "n": 2, "spacing": 0.5, "jitter": 0.01, "seed": 1},
                "obstacles": [{"center": [-1.6, 0.1], "radius": 0.3}],
            },
            "pattern.start_offset",
            "f1's centre starts inside obstacles[0]",
        ),
        (
            {"obstacles": [{"center": [0, 3], "radus": 0.5}]},
            "obstacles[0].radus",
            "unknown key 'radus'; did you mean 'radius'? allowed: center, radius",
        ),
        ({"obstacles": [{"center": [0, 3], "radius": 0}]}, "obstacles[0].radius", "> 0 m"),
        (
            {"obstacles": [{"center": [-1, 0.5], "radius": 0.3}]},
            "followers[0].pose",
            "a's centre starts inside obstacles[0]",
        ),
        ({"formation": {"l_ij": 0.5, "psi_ij": PI}}, "formation", "not used by model team"),
        ({"safety_radius": 0}, "safety_radius", "must be > 0 m"),
        ({"safety_radius": 0.7}, "safety_radius", "collision avoidance would fight"),
        ({"avoidance_weight": -1}, "avoidance_weight", "must be > 0"),
        ({"avoidance_order": "nearest"}, "avoidance_order", "'priority' or 'mutual'"),
        (
            {"mpc": {**MPC, "P": [0.5, 0.5, 0.5]}},
            "mpc.P",
            "model team weighs every link alike: 2 weights",
        ),
        ({"mpc": {**MPC, "P": [1.0, 0.5]}}, "mpc.P", "stability condition"),
    ],
)
def test_bad_team_documents(changes: dict[str, Any], field: str, fragment: str) -> None:
    exc = _refused(_doc(**changes))
    assert field in _fields(exc), exc
    assert fragment in str(exc), exc


def test_bad_pattern_and_followers_are_both_reported() -> None:
    exc = _refused(_doc(pattern={"type": "wege", "n": 3, "spacing": 0.5}))
    assert _fields(exc) == ["pattern.type", "followers"]


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("safety_radius", 0.3),
        ("avoidance_weight", 10),
        ("avoidance_order", "mutual"),
        ("obstacles", [{"center": [0, 3], "radius": 0.5}]),
        ("pattern", {"type": "wedge", "n": 3, "spacing": 0.5}),
    ],
)
def test_team_keys_are_refused_elsewhere(key: str, value: Any) -> None:
    doc = _raw("paper-fig2")
    doc[key] = value
    exc = _refused(doc)
    assert _fields(exc) == [key]
    assert "only for model team" in str(exc)


def test_links_are_refused_elsewhere() -> None:
    doc = _raw("paper-fig2")
    doc["followers"][0].update(leader="leader", l=0.5, psi=PI)
    exc = _refused(doc)
    assert _fields(exc) == ["followers[0].leader", "followers[0].l", "followers[0].psi"]
    doc = _raw("paper-fig2")
    doc["followers"][0]["leder"] = "leader"
    assert "did you mean 'leader'?" in str(_refused(doc))


def test_all_team_problems_are_collected() -> None:
    doc = _doc(safety_radius=-1, obstacles=[{"center": [0, 0]}])
    doc["robot"]["v_max"] = 0
    doc["followers"][1]["pose"] = [1, 2]
    doc["mpc"]["step"] = 0.3
    fields = _fields(_refused(doc))
    for field in (
        "robot.v_max",
        "safety_radius",
        "obstacles[0].radius",
        "followers[1].pose",
        "mpc.step",
    ):
        assert field in fields


# --------------------------------------------------------------------------- fuzzing
_TEAM_BASES = [
    _doc(),
    _doc(followers=None, pattern={"type": "diamond", "n": 6, "spacing": 0.5}),
    _raw("team-obstacle-gap"),
]
_KEYS = [
    "pattern",
    "followers",
    "leader",
    "leaders",
    "l",
    "psi",
    "type",
    "n",
    "spacing",
    "start_offset",
    "jitter",
    "seed",
    "obstacles",
    "center",
    "radius",
    "safety_radius",
    "avoidance_weight",
    "avoidance_order",
    "formation",
    "model",
    "name",
    "pose",
]
_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-5, 50)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.sampled_from(
        [
            "leader",
            "a",
            "b",
            "c",
            "f1",
            "wedge",
            "diamond",
            "pi/2",
            "team",
            "l-psi",
            [0.5, 0.5],
            ["a", "b"],
            ["a", "a"],
            [0, 0],
            [1, 2, 3],
        ]
    ).map(copy.deepcopy),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.sampled_from(_KEYS), inner, max_size=3)
    ),
    max_leaves=5,
)


def _locations(node: Any, here: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [here]
    if isinstance(node, dict):
        for key, value in node.items():
            out += _locations(value, (*here, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            out += _locations(value, (*here, i))
    return out


@st.composite
def _mutated(draw: st.DrawFn) -> Any:
    doc: Any = copy.deepcopy(draw(st.sampled_from(_TEAM_BASES)))
    for _ in range(draw(st.integers(1, 3))):
        loc = draw(st.sampled_from(_locations(doc)[1:]))
        parent = doc
        for key in loc[:-1]:
            parent = parent[key]
        action = draw(st.sampled_from(["set", "delete", "add"]))
        if action == "set":
            parent[loc[-1]] = draw(_VALUES)
        elif action == "delete":
            del parent[loc[-1]]
        elif isinstance(parent[loc[-1]], dict):
            parent[loc[-1]][draw(st.sampled_from(_KEYS))] = draw(_VALUES)
    return doc


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_mutated())
def test_mutated_team_documents_validate_or_raise_scenario_error(doc: Any) -> None:
    try:
        s = scenario_from_dict(doc)
    except ScenarioError as exc:
        assert exc.problems
        assert all(isinstance(f, str) and f and isinstance(m, str) and m for f, m in exc.problems)
        return
    assert load_scenario_text(s.to_yaml()) == s
    assert s.initial_poses.shape == (s.n_followers, 3)


def test_avoidance_values_are_the_controllers() -> None:
    # the file offers the team controller's orders, its default order and Avoidance's weight
    orders = get_args(get_args(Scenario.model_fields["avoidance_order"].annotation)[0])
    assert orders == AVOIDANCE_ORDERS
    default_order = inspect.signature(TeamMPC).parameters["avoidance_order"].default
    assert default_order == DEFAULT_AVOIDANCE_ORDER
    assert Avoidance().weight == DEFAULT_AVOIDANCE_WEIGHT
