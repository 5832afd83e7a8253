"""Walls of obstacles: gaps no plan can pass are closed, and a follower stopped at one turns.

A follower whose link leads through a gap too narrow for it (or straight through an
obstacle) used to stop facing it (robots do not reverse) and stay there while the formation
drove on. Two parts keep it moving: :func:`~formation_mpc.control.gaps.bridge_gaps` fills
such gaps for the plans, and the escape starts of
:meth:`~formation_mpc.mpc.problem.MPCProblem._escape` offer a stopped follower near an
obstacle plans that turn on the spot before they drive.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formation_mpc.control.gaps import bridge_gaps
from formation_mpc.control.team import TeamMPC
from formation_mpc.core.robot import RobotSpec
from formation_mpc.formations import LPsiModel
from formation_mpc.formations.graph import FormationGraph, Link
from formation_mpc.mpc import Avoidance, MPCProblem, MPCSettings
from formation_mpc.results.metrics import compute_metrics
from formation_mpc.scenarios import load_scenario_text
from formation_mpc.scenarios.building import build_team_controller
from formation_mpc.scenarios.simulation import simulate

ROBOT = RobotSpec(d=0.1, v_max=0.8, w_max=np.pi / 2)


def _grown(circles, passage):
    """The circles as the plans keep clear of them: grown by half the passage."""
    return circles + np.array([0.0, 0.0, 0.5 * passage])


def _depth(circles, points):
    """How deep each point lies inside the union of the circles (< 0: outside)."""
    d = np.hypot(points[:, None, 0] - circles[None, :, 0], points[:, None, 1] - circles[None, :, 1])
    return (circles[None, :, 2] - d).max(axis=1)


def test_a_narrow_gap_is_filled_and_a_wide_one_left_open():
    ob = np.array([[0.0, 0.3, 0.25], [0.0, -0.3, 0.25], [3.0, 0.0, 0.3], [3.0, 1.2, 0.3]])
    out = bridge_gaps(ob, passage=0.4)
    np.testing.assert_array_equal(out[: len(ob)], ob)  # the obstacles first, unchanged
    fillers = out[len(ob) :]
    assert len(fillers) > 0
    # Only the first pair (gap 0.1 m < 0.4 m) is bridged; the second (0.6 m) is not.
    assert np.all(np.abs(fillers[:, 0]) < 1e-12)
    # The segment between the centres is inside what the plans keep clear of (each circle
    # grown by half the passage): halfway between two fillers (at most 0.5 grown radii
    # apart) a point of it lies at least 1 - 0.5 / 2 grown radii deep.
    seg = np.column_stack([np.zeros(201), np.linspace(-0.3, 0.3, 201)])
    assert _depth(_grown(out, 0.4), seg).min() >= (1 - 0.25) * (0.25 + 0.2) - 1e-12


def test_a_tiny_obstacle_needs_few_fillers():
    # Spaced on the grown radius: a 1 mm obstacle 0.15 m from a large one's edge (601
    # fillers when they were spaced on 0.75 of the smaller radius itself) takes four.
    out = bridge_gaps(np.array([[0.0, 0.0, 1e-3], [0.45, 0.0, 0.3]]), 0.4)
    assert len(out) - 2 == 4


def test_pairs_that_overlap_are_bridged_but_nested_ones_are_not():
    overlap = np.array([[0.0, 0.0, 0.3], [0.5, 0.0, 0.3]])
    assert len(bridge_gaps(overlap, 0.4)) > 2
    nested = np.array([[0.0, 0.0, 0.5], [0.1, 0.0, 0.2]])
    assert len(bridge_gaps(nested, 0.4)) == 2
    assert bridge_gaps(np.zeros((0, 3)), 0.4).shape == (0, 3)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(0.1, 0.6),
    st.floats(0.1, 0.6),
    st.floats(-0.3, 1.2),
    st.floats(0.0, 2 * np.pi),
    st.floats(0.1, 0.8),
)
def test_bridged_pairs_are_closed_along_their_centre_line(r1, r2, gap, angle, passage):
    dist = r1 + r2 + gap
    c2 = dist * np.array([np.cos(angle), np.sin(angle)])
    ob = np.array([[0.0, 0.0, r1], [c2[0], c2[1], r2]])
    out = bridge_gaps(ob, passage)
    dist = float(np.hypot(*c2))  # as the function measures it (gap == passage to rounding)
    if dist - r1 - r2 >= passage or dist <= abs(r1 - r2):
        assert len(out) == 2  # passable (or nested): left alone
        return
    # Closed: every point of the centre line lies inside the grown union, at least
    # 1 - 0.5 / 2 of the smaller grown radius deep (the first test's bound; the fillers'
    # radii lie between the two and their spacing is 0.5 of the smaller grown one).
    f = np.linspace(0.0, 1.0, 301)
    seg = f[:, None] * c2[None, :]
    grown = min(r1, r2) + 0.5 * passage
    assert np.all(_depth(_grown(out, passage), seg) >= (1 - 0.25) * grown - 1e-12)


def _wedge_of_one():
    return FormationGraph((Link("f1", ("leader",), "l-psi", (0.5, np.pi)),))


def test_the_plans_see_the_fillers_and_the_safety_filter_the_obstacles():
    ob = np.array([[1.0, 0.3, 0.25], [1.0, -0.3, 0.25]])
    team = TeamMPC(
        _wedge_of_one(), ROBOT, MPCSettings(), Avoidance(n_obstacles=2), ob, compile=False
    )
    assert len(team.planning_obstacles) > 2
    assert team.avoidance is not None
    assert team.avoidance.n_obstacles == len(team.planning_obstacles)  # slots raised
    assert team.safety is not None
    np.testing.assert_array_equal(team.safety.obstacles, ob)
    np.testing.assert_array_equal(team.obstacles, ob)


def _stopped_problem():
    """A follower stopped facing an obstacle, its slot 1 m behind the obstacle."""
    model = LPsiModel(ROBOT.d, (0.5, np.pi))
    prob = MPCProblem(
        model, ROBOT, MPCSettings(escape=True), compile=False, avoidance=Avoidance(n_obstacles=1)
    )
    nq = 2 * prob.N + 1
    times = prob.quad_offsets
    leader = np.column_stack([2.0 + 0.3 * times, 0 * times, 0 * times])
    inputs = np.tile([0.3, 0.0], (nq, 1))
    obstacle = np.array([[0.55, 0.0, 0.25]])  # 0.2 m from the follower's centre to its edge
    pose = np.array([[0.0, 0.0, 0.0]])

    def p(last, where=obstacle):
        return prob.pack(pose, leader, inputs, obstacles=where, last_command=last)

    return prob, p


def test_a_stopped_follower_facing_an_obstacle_is_offered_a_turn():
    prob, p = _stopped_problem()
    K = np.asarray(prob.settings.K)
    guess = np.zeros(prob.n_u)
    start = prob.numeric("start_fn")
    roll = prob.numeric("rollout_fn")
    # Stopped beside the obstacle: the start turns on the spot first, at the turn-rate
    # limit, and its merit is below the roll-out's (which drives at the obstacle).
    alt, _, m_alt, _, _, escaped = start(guess, p([0.0, 0.0]), K, 10.0)
    assert escaped[0] == 1.0
    plan = alt.reshape(-1, 2)
    assert plan[0, 0] == 0.0 and abs(plan[0, 1]) == pytest.approx(ROBOT.w_max)
    rolled = roll(p([0.0, 0.0]), K)[0]
    J_roll, h_roll = prob.numeric("merit_parts_fn")(rolled, p([0.0, 0.0]))
    assert float(m_alt[0]) < float(J_roll[0]) + 10.0 * float(np.maximum(h_roll, 0).sum())
    # Moving, or far from every obstacle: the roll-out, as without obstacles.
    alt, *_, escaped = start(guess, p([0.3, 0.0]), K, 10.0)
    np.testing.assert_array_equal(alt, roll(p([0.3, 0.0]), K)[0])
    assert escaped[0] == 0.0
    far = np.array([[0.55, 5.0, 0.25]])
    alt, *_, escaped = start(guess, p([0.0, 0.0], far), K, 10.0)
    np.testing.assert_array_equal(alt, roll(p([0.0, 0.0], far), K)[0])
    assert escaped[0] == 0.0


WALL = """
name: wall-across-the-path
model: team
duration: 40.0
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}
leader: {path: line, start: [-3, 0], heading: 0, speed: 0.3}
pattern: {type: column, n: 2, spacing: 0.5, start_offset: [-0.5, 0]}
safety_radius: 0.3
obstacles:
  - {center: [1.0, 0.3], radius: 0.25}
  - {center: [1.0, -0.3], radius: 0.25}
mpc: {horizon: 2.0, step: 0.2, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8]}
"""


def test_a_column_gets_round_a_wall_across_its_path():
    # Two obstacles 0.1 m apart straight across the path: before, the first follower
    # stopped facing them for good, 7.7 m from its slot over the last 10 s (7.8 m with the
    # fillers and no escape starts).
    sc = load_scenario_text(WALL)
    res = simulate(sc, build_team_controller(sc, workers=1))
    m = compute_metrics(res)
    for name, entry in m["followers"].items():
        assert entry["settling_time"] is not None, name
        assert entry["settling_time"] < 30.0, name
    # The safety filter's distance to the obstacles (half the radius from the edge), to
    # the sampling tolerance its docstring gives (1 mm).
    clear = [float(v) for v in res.diagnostics["min_clearance"] if v != ""]
    assert min(clear) >= 0.15 - 1e-3
    assert m["chatter_max"] <= 1.0
