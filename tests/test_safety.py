"""The safety filter: the radius is kept where it can be, and a breach is said where not."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formation_mpc.control.safety import SafetyFilter, SafetyOutcome
from formation_mpc.control.team import TeamMPC
from formation_mpc.core.errors import ConfigurationError
from formation_mpc.core.robot import RobotSpec, arc_step
from formation_mpc.formations.graph import FormationGraph, Link
from formation_mpc.leaders import Line
from formation_mpc.mpc import Avoidance, MPCSettings
from formation_mpc.sim import min_separation, simulate_team

ROBOT = RobotSpec()
RADIUS = 0.3
LEADER = Line(start=(0.0, 0.0), heading=0.0, speed=0.3)


def _team(graph, weight=Avoidance.weight, safety=True, obstacles=None):
    avoidance = Avoidance(
        safety_radius=RADIUS,
        weight=weight,
        n_obstacles=0 if obstacles is None else len(obstacles),
    )
    return TeamMPC(
        graph, ROBOT, MPCSettings(), avoidance=avoidance, obstacles=obstacles, safety=safety
    )


def _run(graph, init, controller, duration=20.0, leader=LEADER):
    return simulate_team(
        graph=graph,
        robot=ROBOT,
        leader=leader,
        initial_poses=init,
        duration=duration,
        step=0.2,
        controller=controller,
        safety_radius=RADIUS,
    )


def _separations(res):
    return np.array(res.diagnostics["min_separation"])


def _fine_separation(res, samples=8):
    """Smallest centre distance along the exact arcs, also inside the steps."""
    out = np.inf
    for k, u in enumerate(res.commands):
        for s in np.linspace(0.0, 1.0, samples + 1):
            out = min(out, min_separation(arc_step(res.follower_poses[k], u, s * res.step)))
    return out


def test_two_robots_driven_head_on_by_their_links_do_not_meet():
    # a's slot is left of the leader, b's right; they start on the other sides, facing each
    # other on one line. With the soft terms off, only the filter keeps them apart.
    graph = FormationGraph(
        (
            Link("a", ("leader",), "l-psi", (0.6, np.pi / 2)),
            Link("b", ("leader",), "l-psi", (0.6, -np.pi / 2)),
        )
    )
    init = np.array([[0.0, -0.8, np.pi / 2], [0.0, 0.8, -np.pi / 2]])
    unfiltered = _run(graph, init, _team(graph, weight=0.0, safety=False))
    assert _separations(unfiltered).min() < 0.2  # the links alone drive them together
    res = _run(graph, init, _team(graph, weight=0.0))
    assert _fine_separation(res) >= RADIUS
    assert sum(res.diagnostics["safety_active"]) > 0
    assert ROBOT.contains(res.commands)


class _StopsDead:
    """A team controller whose first follower stops dead at ``when`` (its plans do not)."""

    def __init__(self, team: TeamMPC, when: float) -> None:
        self.team, self.when, self.name = team, when, team.name

    def reset(self) -> None:
        self.team.reset()

    def step(self, t, poses, leader):
        u, info = self.team.step(t, poses, leader)
        if t >= self.when - 1e-9:
            u[0] = 0.0
        return u, info


@pytest.mark.parametrize("weight", [Avoidance.weight, 0.0])
def test_a_neighbour_that_stops_dead_in_front_is_not_run_into(weight):
    # b's slot is 0.7 m behind a's along the leader's line; a stops at 3 s while its
    # published plans still say it drives on, and b's slot then runs through a.
    graph = FormationGraph(
        (
            Link("a", ("leader",), "l-psi", (0.3, np.pi)),
            Link("b", ("leader",), "l-psi", (1.0, np.pi)),
        )
    )
    init = np.array([[-0.4, 0.0, 0.0], [-1.1, 0.0, 0.0]])
    unfiltered = _run(graph, init, _StopsDead(_team(graph, weight, safety=False), 3.0))
    assert _separations(unfiltered).min() < 0.2
    res = _run(graph, init, _StopsDead(_team(graph, weight), 3.0))
    assert _fine_separation(res) >= RADIUS
    assert not any(res.diagnostics["safety_breach"])


def test_robots_started_inside_the_radius_report_a_breach_and_separate():
    graph = FormationGraph(
        (
            Link("a", ("leader",), "l-psi", (0.5, 3 * np.pi / 4)),
            Link("b", ("leader",), "l-psi", (0.5, -3 * np.pi / 4)),
        )
    )
    init = np.array([[-0.4, 0.08, 0.0], [-0.4, -0.08, 0.0]])  # 0.16 m apart
    res = _run(graph, init, _team(graph), duration=10.0)
    breach = res.diagnostics["safety_breach"]
    assert "a~b" in breach[0] and "b~a" in breach[0]
    sep = _separations(res)
    apart = int(np.argmax(sep >= RADIUS))
    assert 0 < apart and res.times[apart] <= 2.0  # separated within 2 s
    assert sep[apart:].min() >= RADIUS  # and stay apart
    assert not any(breach[apart:])
    assert all(np.diff(sep[: apart + 1]) > -1e-9)  # never closer on the way out


def test_an_obstacle_is_not_entered_even_against_the_link():
    # The leader drives through an obstacle, the follower's slot with it.
    graph = FormationGraph((Link("a", ("leader",), "l-psi", (0.5, np.pi)),))
    obstacles = np.array([[2.0, 0.0, 0.4]])
    team = _team(graph, weight=0.0, obstacles=obstacles)
    res = _run(graph, np.array([[-0.6, 0.0, 0.0]]), team, duration=15.0)
    centres = res.follower_poses[:, 0, :2]
    clearance = np.hypot(*(centres - obstacles[0, :2]).T) - obstacles[0, 2]
    assert clearance.min() >= RADIUS / 2


def test_nothing_near_leaves_the_command_bit_for_bit():
    sf = SafetyFilter(ROBOT, RADIUS, 0.2, np.array([[5.0, 5.0, 0.5]]))
    pose = np.array([0.0, 0.0, 0.3])
    u = np.array([0.61234, -0.4321])
    others = sf.predict(np.array([[1.5, 0.0, np.pi]]), np.array([[0.8, 0.0]]))
    sent, outcome = sf.filter(pose, u, others, ["x"])
    assert outcome is None and np.array_equal(sent, u)


def test_the_nearest_safe_command_is_taken():
    # A neighbour 0.45 m ahead stands still: full speed would end 0.29 m from it.
    sf = SafetyFilter(ROBOT, RADIUS, 0.2)
    others = sf.predict(np.array([[0.45, 0.0, 0.0]]), np.zeros((1, 2)))
    sent, outcome = sf.filter(np.zeros(3), np.array([0.8, 0.0]), others, ["x"])
    assert isinstance(outcome, SafetyOutcome) and not outcome.breach
    assert outcome.closest == "x" and outcome.distance >= RADIUS + sf.margin - 1e-12
    # Slowing down is nearer the request than turning away: about 0.65 m/s straight on.
    assert sent[1] == pytest.approx(0.0) and 0.6 < sent[0] < 0.66


def test_bad_filter_settings_are_refused():
    with pytest.raises(ConfigurationError, match=r"safety\.step"):
        SafetyFilter(ROBOT, RADIUS, 0.0)
    with pytest.raises(ConfigurationError, match=r"safety\.safety_radius"):
        SafetyFilter(ROBOT, -1.0, 0.2)


finite = st.floats(-3.0, 3.0, allow_nan=False)
anything = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=200, deadline=None)
@given(
    pose=st.tuples(finite, finite, st.floats(-4.0, 4.0)),
    command=st.tuples(anything, anything),
    others=st.lists(st.tuples(finite, finite, finite, finite, finite), max_size=4),
    obstacles=st.lists(st.tuples(finite, finite, st.floats(0.05, 1.0)), max_size=3),
)
def test_the_filter_never_leaves_the_limits(pose, command, others, obstacles):
    sf = SafetyFilter(ROBOT, RADIUS, 0.2, np.array(obstacles).reshape(-1, 3))
    rows = np.array(others).reshape(-1, 5)
    predicted = sf.predict(rows[:, :3], rows[:, 3:]) if len(rows) else None
    sent, _ = sf.filter(np.array(pose), np.array(command), predicted, ["n"] * len(rows))
    assert sent.shape == (2,) and np.all(np.isfinite(sent))
    assert ROBOT.contains(sent)


def test_the_team_reports_what_the_filter_did():
    graph = FormationGraph(
        (
            Link("a", ("leader",), "l-psi", (0.5, 3 * np.pi / 4)),
            Link("b", ("leader",), "l-psi", (0.5, -3 * np.pi / 4)),
        )
    )
    team = _team(graph)
    _, info = team.step(0.0, np.array([[-0.4, 0.05, 0.0], [-0.4, -0.05, 0.0]]), LEADER)
    row = info.as_row()
    assert row["safety_active"] == 2 and set(info.safety) == {"a", "b"}
    assert row["safety_breach"].startswith("a~b 0.")
    far = _team(graph)
    _, info = far.step(0.0, np.array([[-0.4, 0.4, 0.0], [-0.4, -0.4, 0.0]]), LEADER)
    assert info.as_row()["safety_active"] == 0 and info.as_row()["safety_breach"] == ""
    assert _team(graph, safety=False).safety is None


def test_a_robot_in_reach_without_a_plan_is_taken_to_stand_still():
    # A node may hold plans of its refs only; a robot within reach then counts as held.
    graph = FormationGraph(
        (
            Link("a", ("leader",), "l-psi", (0.5, 3 * np.pi / 4)),
            Link("b", ("leader",), "l-psi", (0.5, -3 * np.pi / 4)),
        )
    )
    team = _team(graph)
    poses = np.array([[-0.4, 0.05, 0.0], [-0.4, -0.05, 0.0]])
    track = LEADER.sample(np.arange(2 * team.N + 1) * team.dt / 2)
    plans = team.published_plans()
    command, info = team.step_follower("a", 0.0, poses, track, {"a": plans["a"]})
    assert ROBOT.contains(command) and info.extra["safety"].closest == "b"


def test_a_robot_stopped_beside_an_obstacle_turns_until_it_may_drive():
    # Started 0.171 m from an obstacle's edge (the filter keeps 0.15 m plus its 0.02 m
    # margin), the robot turned on the spot, then its plan asked to drive with the obstacle
    # 68 degrees off its heading. Every such command came nearer the edge, the filter held
    # v = 0 with the plan's small turn rate, and the robot stood there for the rest of the
    # 30 s run, 8.3 m from its slot; the escape starts look only 60 degrees either side.
    # Now the filter turns a robot stopped against its plan, at v = 0 (its centre does not
    # move), until driving is safe, and it settles.
    from formation_mpc.results.metrics import compute_metrics
    from formation_mpc.scenarios import load_scenario_text
    from formation_mpc.scenarios.building import build_team_controller
    from formation_mpc.scenarios.simulation import simulate

    sc = load_scenario_text(
        "name: beside\nmodel: team\nduration: 30\n"
        "robot: {d: 0.1, v_max: 0.8, w_max: pi/2}\n"
        "leader: {path: line, start: [0, 0], heading: 0, speed: 0.25}\n"
        "followers:\n  - {name: a, pose: [-1.36, 0.80, pi/2], leader: leader, l: 0.5, psi: pi}\n"
        "safety_radius: 0.3\nobstacles:\n  - {center: [-0.9, 0.9], radius: 0.3}\n"
        "mpc: {horizon: 2.0, step: 0.2, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8]}\n"
    )
    res = simulate(sc, build_team_controller(sc))
    metrics = compute_metrics(res)
    assert metrics["followers"]["a"]["settling_time"] is not None
    # never nearer the edge than the 0.15 m clearance after its start at 0.171 m
    assert np.nanmin(res.diagnostics["min_clearance"]) >= 0.15
    assert ROBOT.contains(res.commands)


def test_the_turn_that_frees_a_stopped_robot_keeps_its_centre_still():
    robot = RobotSpec()
    filt = SafetyFilter(robot, 0.3, 0.2, obstacles=np.array([[1.0, 0.0, 0.3]]))
    # 0.16 m from the edge, the obstacle 60 degrees to the right of its heading: driving
    # on is refused
    pose = np.array([1.0 - 0.46 * np.cos(0.0), 0.0, np.pi / 3])
    sent, outcome = filt.filter(pose, [0.8, 0.0])
    assert outcome is not None
    assert sent[0] == 0.0  # stopped: the centre does not move
    assert sent[1] > 0  # turned away from the obstacle, to the left
    assert robot.contains(sent[None, :])
    # a robot that may drive on is not turned
    away = np.array([0.54, 0.0, np.pi])
    assert filt.filter(away, [0.8, 0.0])[1] is None
