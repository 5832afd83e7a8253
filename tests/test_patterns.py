"""Named formation patterns, their steady-state slots, and the feasibility check."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.core.geometry import circle_intersections, circle_meet
from formation_mpc.core.robot import RobotSpec
from formation_mpc.formations import DistanceDistanceModel, LPsiModel
from formation_mpc.formations.feasibility import FeasibilityWarning, _hold_slot, check_feasibility
from formation_mpc.formations.graph import LEADER, FormationGraph, Link
from formation_mpc.formations.patterns import (
    PATTERN_TYPES,
    circle_points,
    circle_radius,
    diamond_distance,
    make_pattern,
    pattern_slots,
)
from formation_mpc.leaders.paths import make_leader
from formation_mpc.scenarios import PATTERN_TYPES as SCHEMA_PATTERN_TYPES
from formation_mpc.scenarios import load_scenario

PI = math.pi
D = 0.1
ROBOT = RobotSpec(d=D, v_max=0.8, w_max=PI / 2)
SIZES = {"column": 7, "line": 8, "wedge": 9, "diamond": 9, "circle-around": 11}
LEADER_POSES = [(0.0, 0.0, 0.0), (1.5, -2.0, 0.7), (-3.0, 4.0, -2.9), (0.2, 0.1, PI)]


def _graph(kind: str, n: int, spacing: float = 0.5, d: float = D) -> FormationGraph:
    return FormationGraph(tuple(make_pattern(kind, n, spacing, d)))


def _measured(graph: FormationGraph, leader_pose: np.ndarray, slots: np.ndarray, d: float):
    """(link, measured states) of every link, with the models the controllers use."""
    index = {name: i for i, name in enumerate(graph.names)}

    def pose(robot: str) -> np.ndarray:
        return leader_pose if robot == LEADER else slots[index[robot]]

    for lk in graph.links:
        if lk.kind == "l-psi":
            states = LPsiModel(d, lk.desired).states(pose(lk.refs[0]), slots[index[lk.follower]])
        else:
            refs = np.r_[pose(lk.refs[0]), pose(lk.refs[1])]
            states = DistanceDistanceModel(d, lk.desired).states(refs, slots[index[lk.follower]])
        yield lk, states


def _hands(slots: np.ndarray, d: float) -> np.ndarray:
    return slots[:, :2] + d * np.column_stack([np.cos(slots[:, 2]), np.sin(slots[:, 2])])


# --------------------------------------------------------------------------- patterns
def test_pattern_types_match_the_schema() -> None:
    assert PATTERN_TYPES == SCHEMA_PATTERN_TYPES


@pytest.mark.parametrize("kind", PATTERN_TYPES)
@pytest.mark.parametrize("leader_pose", LEADER_POSES)
def test_slots_hold_every_link_exactly(kind: str, leader_pose: tuple[float, ...]) -> None:
    graph = _graph(kind, SIZES[kind])
    lp = np.asarray(leader_pose)
    slots = pattern_slots(graph, lp, D)
    assert slots.shape == (SIZES[kind], 3)
    np.testing.assert_allclose(slots[:, 2], lp[2], rtol=0, atol=0)  # all head as the leader
    for lk, states in _measured(graph, lp, slots, D):
        np.testing.assert_allclose(states, lk.desired, rtol=0, atol=1e-12, err_msg=lk.follower)


@pytest.mark.parametrize("kind", PATTERN_TYPES)
@pytest.mark.parametrize("spacing", [0.3, 0.5, 1.2])
def test_slots_stand_apart(kind: str, spacing: float) -> None:
    n = SIZES[kind]
    graph = _graph(kind, n, spacing)
    slots = pattern_slots(graph, (0.5, -1.0, 0.3), D)
    centres = slots[:, :2]
    gaps = np.linalg.norm(centres[:, None] - centres[None], axis=-1)
    gaps[np.diag_indices(n)] = np.inf
    assert gaps.min() >= 0.9 * spacing, gaps.min()
    # no hand point comes closer to the leader's centre than the spacing
    hands = _hands(slots, D)
    assert np.linalg.norm(hands - [0.5, -1.0], axis=1).min() >= spacing * (1 - 1e-12)


@pytest.mark.parametrize("n", [1, 2, 3, 6, 7, 30])
def test_circle_around_is_a_ring(n: int) -> None:
    s = 0.5
    graph = _graph("circle-around", n, s)
    slots = pattern_slots(graph, (1.0, 2.0, 0.4), D)
    hands = _hands(slots, D) - [1.0, 2.0]
    radius = circle_radius(n, s)
    assert radius == max(s, n * s / (2 * PI))
    np.testing.assert_allclose(np.linalg.norm(hands, axis=1), radius, rtol=1e-12)
    bearings = np.unwrap(np.arctan2(hands[:, 1], hands[:, 0]) - 0.4 - PI)
    np.testing.assert_allclose(np.diff(bearings) if n > 1 else [], 2 * PI / n, rtol=1e-9)
    assert graph.link("f1").desired == (radius, PI)  # the first one straight behind


def test_column_line_and_wedge_geometry() -> None:
    s = 0.5
    column = pattern_slots(_graph("column", 4, s), (0, 0, 0), D)
    np.testing.assert_allclose(column[:, 0], [-(s + D) * k for k in range(1, 5)], atol=1e-15)
    np.testing.assert_allclose(column[:, 1], 0.0, atol=1e-15)
    line = pattern_slots(_graph("line", 6, s), (0, 0, 0), D)
    np.testing.assert_allclose(line[:, 1], [s, -s, 2 * s, -2 * s, 3 * s, -3 * s], atol=1e-15)
    np.testing.assert_allclose(line[:, 0], [-D, -D, -2 * D, -2 * D, -3 * D, -3 * D], atol=1e-15)
    wedge = pattern_slots(_graph("wedge", 6, s), (0, 0, 0), D)
    np.testing.assert_allclose(wedge[0::2, 1], -wedge[1::2, 1], atol=1e-15)  # mirror image
    np.testing.assert_allclose(wedge[0::2, 0], wedge[1::2, 0], atol=1e-15)
    assert np.all(np.diff(wedge[0::2, 0]) < 0) and np.all(np.diff(wedge[0::2, 1]) > 0)
    links = {lk.follower: lk for lk in _graph("wedge", 6, s).links}
    assert links["f3"].refs == ("f1",) and links["f4"].refs == ("f2",)
    assert links["f1"].desired == (s, 3 * PI / 4) and links["f2"].desired == (s, -3 * PI / 4)


def test_diamond_is_square_and_chains() -> None:
    s = 0.5
    graph = _graph("diamond", 6, s)
    kinds = [(lk.follower, lk.refs, lk.kind) for lk in graph.links]
    assert kinds == [
        ("f1", (LEADER,), "l-psi"),
        ("f2", (LEADER,), "l-psi"),
        ("f3", ("f1", "f2"), "l-l"),
        ("f4", ("f3",), "l-psi"),
        ("f5", ("f3",), "l-psi"),
        ("f6", ("f4", "f5"), "l-l"),
    ]
    back = diamond_distance(s, D)
    assert graph.link("f3").desired == (back, back)
    slots = pattern_slots(graph, (0, 0, 0), D)
    hands = _hands(slots, D)
    # the back robot's hand point sits s sqrt(2) straight behind the front robot's centre
    np.testing.assert_allclose(hands[2], [-s * math.sqrt(2), 0.0], atol=1e-12)
    np.testing.assert_allclose(hands[5], slots[2, :2] + [-s * math.sqrt(2), 0.0], atol=1e-12)
    # a square of side s: front centre, left, back, right hand points
    for a, b in [(0, 2), (1, 2)]:
        assert np.linalg.norm(hands[a] - hands[b]) == pytest.approx(s, rel=1e-12)
    assert np.linalg.norm(hands[0]) == pytest.approx(s, rel=1e-12)


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (("diamond", 4, 0.5, D), "multiple of 3"),
        (("diamond", 3, 0.15, D), "spacing > 2 d"),
        (("wege", 3, 0.5, D), "did you mean 'wedge'?"),
        (("column", 0, 0.5, D), "n must be a whole number >= 1"),
        (("column", 2.5, 0.5, D), "n must be a whole number >= 1"),
        (("column", 3, 0.0, D), "spacing must be a finite number > 0"),
        (("column", 3, 0.5, -1.0), "d must be a finite number > 0"),
    ],
)
def test_bad_pattern_requests(args: tuple, fragment: str) -> None:
    with pytest.raises(ValueError, match=None) as info:
        make_pattern(*args)
    assert fragment in str(info.value)


def test_impossible_ll_link_is_named() -> None:
    links = [
        Link("a", (LEADER,), "l-psi", (0.5, 3 * PI / 4)),
        Link("b", (LEADER,), "l-psi", (0.5, -3 * PI / 4)),
        Link("c", ("a", "b"), "l-l", (0.2, 0.2)),
    ]
    with pytest.raises(ConfigurationError) as info:
        pattern_slots(links, (0, 0, 0), D)
    assert info.value.field == "followers.c.l"
    assert "cannot meet" in info.value.problem


def test_ll_side_is_behind_for_user_links() -> None:
    links = [
        Link("a", (LEADER,), "l-psi", (0.5, PI / 2)),
        Link("b", (LEADER,), "l-psi", (0.5, -PI / 2)),
        Link("c", ("a", "b"), "l-l", (0.8, 0.8)),
    ]
    slots = pattern_slots(links, (0, 0, 0), D)
    assert _hands(slots, D)[2, 0] < -0.5  # of the two intersections, the one behind


# --------------------------------------------------------------------------- feasibility
def _line_leader(speed: float = 0.3) -> object:
    return make_leader({"path": "line", "start": [0, 0], "heading": 0.4, "speed": speed})


def test_wide_line_on_a_tight_circle_warns() -> None:
    graph = _graph("line", 10, 0.5)
    leader = make_leader({"path": "circle", "center": [0, 0], "radius": 1.0, "rate": 0.3})
    warnings = check_feasibility(graph, leader, ROBOT, 20.0)
    assert all(isinstance(w, FeasibilityWarning) for w in warnings)
    by_kind: dict[str, set[str]] = {}
    for w in warnings:
        by_kind.setdefault(w.kind, set()).add(w.robot)
        assert w.message.startswith(f"{w.robot} would need ")
        assert str(w) == w.message
    # the leader turns left (counter-clockwise): odd robots are on the inside
    assert by_kind["v_max"] == {"f8", "f10"}  # far out on the right
    outer = next(w for w in warnings if w.robot == "f10" and w.kind == "v_max")
    assert outer.value > ROBOT.v_max
    assert outer.message == f"f10 would need v = {outer.value:.3g} m/s > v_max = 0.8 m/s at t = 0 s"
    # f3 and f7 sit 1 cm and 2 mm from the turn's centre, nearer than d = 0.1 m: a hand point
    # d ahead of its axle cannot circle there. In a closed loop of 40 s these two and the
    # two over v_max are the robots that do not settle.
    assert by_kind["turn_centre"] == {"f3", "f7"}
    inner = next(w for w in warnings if w.robot == "f3")
    assert inner.value == pytest.approx(0.0101, abs=1e-4)
    assert "circle the turn's centre 0.0101 m away, nearer than its hand point's offset" in str(
        inner
    )
    # f5 and f9, past the centre, move against their refs' heading all along: they hold
    # their slots facing the other way, driving forwards, as the closed loop does.
    assert not by_kind.keys() - {"v_max", "turn_centre"}


def test_a_slot_that_moves_against_its_refs_heading_all_along_is_not_backwards() -> None:
    # A chain a -> leader, b -> a, c -> b, each 0.5 m at 3 pi / 4, behind a 0.6 m circle:
    # c's slot moves against b's heading all the time. The closed loop settles it in 5.4 s,
    # facing about 108 degrees from b and driving forwards at 0.2 m/s.
    graph = FormationGraph(
        (
            Link("a", (LEADER,), "l-psi", (0.5, 3 * PI / 4)),
            Link("b", ("a",), "l-psi", (0.5, 3 * PI / 4)),
            Link("c", ("b",), "l-psi", (0.5, 3 * PI / 4)),
        )
    )
    leader = make_leader({"path": "circle", "center": [0, 0], "radius": 0.6, "rate": 0.6})
    assert check_feasibility(graph, leader, ROBOT, 30.0) == []


def test_steady_turn_speed_is_exact() -> None:
    """One follower straight behind the leader on a circle: v = w sqrt(R^2 + l^2 - d^2)."""
    R, rate, l = 2.0, 0.25, 0.5
    graph = FormationGraph((Link("j", (LEADER,), "l-psi", (l, PI)),))
    leader = make_leader({"path": "circle", "center": [0, 0], "radius": R, "rate": rate})
    slow = RobotSpec(d=D, v_max=0.01, w_max=0.1)
    warnings = {w.kind: w for w in check_feasibility(graph, leader, slow, 10.0)}
    assert warnings["v_max"].time == 0.0
    assert warnings["v_max"].value == pytest.approx(rate * math.sqrt(R**2 + l**2 - D**2), 1e-12)
    assert warnings["w_max"].value == pytest.approx(rate, rel=1e-9)


def test_column_on_a_straight_line_is_feasible() -> None:
    graph = _graph("column", 10, 0.5)
    assert check_feasibility(graph, _line_leader(), ROBOT, 30.0) == []
    # every robot needs the leader's speed: below it, each warns at once
    slow = RobotSpec(d=D, v_max=0.29, w_max=PI / 2)
    warnings = check_feasibility(graph, _line_leader(), slow, 30.0)
    assert [w.robot for w in warnings] == list(graph.names)
    assert all(w.kind == "v_max" and w.time == 0 for w in warnings)
    assert all(w.value == pytest.approx(0.3, rel=1e-9) for w in warnings)


@pytest.mark.parametrize("name", ["team-wedge-10", "team-column-20", "team-obstacle-gap"])
def test_registered_team_scenarios_are_feasible(name: str) -> None:
    s = load_scenario(name)
    assert check_feasibility(s.team_graph(), s.build_leader(), s.robot_spec(), s.duration) == []
    assert s.feasibility_warnings() == []


@pytest.mark.parametrize("d, warns", [(0.1, True), (0.3, True), (0.4, False), (0.5, False)])
def test_check_sees_the_columns_heading_wobble_grow_when_d_is_below_the_spacing(
    d: float, warns: bool
) -> None:
    # Closed loop (README): the 20-robot column on the lemniscate fails at d = 0.1 and 0.3
    # and settles at 0.4 and 0.5. Holding every slot exactly needs more than w_max far down
    # the chain in the first two cases only, and never near its head.
    s = load_scenario("team-column-20").replace(**{"robot.d": d})
    warnings = s.feasibility_warnings()
    assert bool(warnings) == warns
    assert all(w.kind == "w_max" for w in warnings)
    assert all(int(w.robot[1:]) > 5 for w in warnings)


def test_holding_a_slot_on_a_steady_turn_turns_at_the_leaders_rate() -> None:
    R, rate, l = 2.0, 0.25, 0.5
    leader = make_leader({"path": "circle", "center": [0, 0], "radius": R, "rate": rate})
    t = np.linspace(0.0, 20.0, 401)
    tr = leader.sample(t)
    ref = (tr.poses[:, :2], tr.poses[:, 2], tr.inputs[:, 0], tr.inputs[:, 1])
    rho = math.sqrt(R**2 + l**2 - D**2)  # the centre's radius in the steady turn
    heading0 = tr.poses[0, 2] - math.atan2(l, R) - math.atan2(D, rho)
    centre, _, v, w = _hold_slot(ref, l, PI, D, t, heading0)
    # RK4 on a linearly interpolated slot velocity: measured errors 3e-6 (w), 2e-8 (v)
    np.testing.assert_allclose(w, rate, rtol=0, atol=1e-5)
    np.testing.assert_allclose(v, rate * rho, rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.hypot(centre[:, 0], centre[:, 1]), rho, rtol=0, atol=1e-5)


def test_placement_warning_for_an_l_l_link() -> None:
    links = (
        Link("a", (LEADER,), "l-psi", (0.5, 3 * PI / 4)),
        Link("b", (LEADER,), "l-psi", (0.5, -3 * PI / 4)),
        Link("c", ("a", "b"), "l-l", (0.2, 0.2)),
    )
    warnings = check_feasibility(FormationGraph(links), _line_leader(), ROBOT, 5.0)
    (placement,) = [w for w in warnings if w.kind == "placement"]
    assert placement.robot == "c" and placement.time == 0.0
    assert "cannot hold its l-l link: its circles about a and b miss by" in placement.message


def test_diamond_on_a_wide_turn_is_feasible() -> None:
    leader = make_leader({"path": "circle", "center": [0, 0], "radius": 2.0, "rate": 0.2})
    assert check_feasibility(_graph("diamond", 9, 0.5), leader, ROBOT, 40.0) == []


def test_fifty_robots_get_at_most_one_warning_per_robot_and_limit() -> None:
    graph = _graph("wedge", 50, 0.5)
    leader = make_leader({"path": "lemniscate", "size": 6.0, "rate": 0.05})
    warnings = check_feasibility(graph, leader, ROBOT, 60.0)
    keys = [(w.robot, w.kind) for w in warnings]
    assert warnings and len(keys) == len(set(keys))
    # robot by robot in the order of the links, each robot's warnings in time order
    order = {name: k for k, name in enumerate(graph.names)}
    assert [order[w.robot] for w in warnings] == sorted(order[w.robot] for w in warnings)
    for name in {w.robot for w in warnings}:
        times = [w.time for w in warnings if w.robot == name]
        assert times == sorted(times)


def test_bad_feasibility_requests() -> None:
    graph = _graph("column", 2)
    with pytest.raises(ValueError, match="duration"):
        check_feasibility(graph, _line_leader(), ROBOT, 0.0)
    with pytest.raises(ValueError, match="n_samples"):
        check_feasibility(graph, _line_leader(), ROBOT, 5.0, n_samples=2)
    assert check_feasibility(graph, _line_leader(), ROBOT, 5.0, n_samples=11) == []


def test_holding_a_slot_gives_way_to_the_rigid_model_where_it_cannot_be_integrated() -> None:
    leader = make_leader({"path": "circle", "center": [0, 0], "radius": 2.0, "rate": 0.25})
    t = np.linspace(0.0, 5.0, 101)
    tr = leader.sample(t)
    ref = (tr.poses[:, :2], tr.poses[:, 2], tr.inputs[:, 0], tr.inputs[:, 1])
    assert _hold_slot(ref, 0.5, PI, 1e-6, t, 0.0) is None  # would need 10^5 RK4 steps
    bad = (ref[0], ref[1], np.where(t > 2.0, np.nan, ref[2]), ref[3])
    assert _hold_slot(bad, 0.5, PI, D, t, 0.0) is None
    assert _hold_slot(ref, 0.5, PI, D, t[:1], 0.0) is not None  # a single sample


def test_circle_meet_agrees_with_the_vectorised_intersection() -> None:
    ca, cb = np.array([0.3, -0.2]), np.array([1.1, 0.4])
    meet = circle_meet(ca, cb, 0.7, 0.6)
    assert meet is not None
    left, right, sine, gap = circle_intersections(ca, cb, 0.7, 0.6)
    np.testing.assert_allclose(meet[0], left, atol=1e-15)
    np.testing.assert_allclose(meet[1], right, atol=1e-15)
    assert float(gap) <= 0 and float(sine) > 0
    for point in meet:
        assert math.isclose(float(np.hypot(*(point - ca))), 0.7, rel_tol=1e-12)
        assert math.isclose(float(np.hypot(*(point - cb))), 0.6, rel_tol=1e-12)
    assert circle_meet(ca, ca, 0.7, 0.6) is None  # one centre: no place
    assert circle_meet(ca, cb, 0.1, 0.1) is None  # too far apart to meet
    # the patterns' view is the same function
    np.testing.assert_array_equal(circle_points(ca, cb, 0.7, 0.6)[0], left)
