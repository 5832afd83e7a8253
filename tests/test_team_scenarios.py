"""Issue 6's acceptance runs: the registered team scenarios in closed loop."""

import numpy as np
import pytest

from formation_mpc.scenarios import load_scenario
from formation_mpc.sim import simulate

L_TOL, PSI_TOL = 0.02, 0.05  # issue 3's thresholds, for every link, last 10 s


def last_errors(res, seconds=10.0):
    err = np.abs(res.errors[res.times >= res.times[-1] - seconds])
    ang = np.asarray(res.angle_states)
    return err[:, ~ang].max(), err[:, ang].max()


@pytest.fixture(scope="module")
def runs():
    return {}


def run(runs, name):
    if name not in runs:
        runs[name] = simulate(load_scenario(name))
    return runs[name]


def test_wedge_of_ten_behind_a_circle_settles_without_collisions(runs):
    sc = load_scenario("team-wedge-10")
    res = run(runs, "team-wedge-10")
    assert res.status == "completed"
    l_err, psi_err = last_errors(res)
    assert l_err < L_TOL and psi_err < PSI_TOL
    assert min(res.diagnostics["min_separation"]) >= sc.safety_radius
    assert sc.robot_spec().contains(res.commands)


def test_obstacle_gap_no_robot_enters_and_the_formation_recovers(runs):
    sc = load_scenario("team-obstacle-gap")
    res = run(runs, "team-obstacle-gap")
    assert min(res.diagnostics["min_clearance"]) > 0.0  # centres stay outside the discs
    assert min(res.diagnostics["min_separation"]) >= sc.safety_radius
    # The leader passes the obstacles' line (x = 0) at t = 20 s; the robots are past it a
    # few seconds later. Errors must be back under the thresholds within 15 s of that.
    err = np.abs(res.errors)
    ang = np.asarray(res.angle_states)
    deformed = err[:, ~ang].max(axis=1) > L_TOL
    assert deformed[(res.times > 19) & (res.times < 30)].any()  # the gap really squeezes
    after = res.times >= 20.0 + 15.0
    assert err[after][:, ~ang].max() < L_TOL and err[after][:, ang].max() < PSI_TOL


def test_team_paper_fig2_is_the_paper_run(runs):
    team = run(runs, "team-paper-fig2")
    paper = simulate(load_scenario("paper-fig2"))
    assert np.array_equal(team.follower_poses, paper.follower_poses)


def test_column_of_twenty_behind_a_lemniscate_settles(runs):
    sc = load_scenario("team-column-20")
    res = run(runs, "team-column-20")
    l_err, psi_err = last_errors(res)
    assert l_err < L_TOL and psi_err < PSI_TOL
    assert min(res.diagnostics["min_separation"]) >= sc.safety_radius


def _psi_rms_per_link(res, t0=15.0, t1=35.0):
    win = (res.times >= t0) & (res.times < t1)
    psi = np.abs(res.errors[win][:, 1::2])  # l-psi links: states (l, psi) per follower
    return np.sqrt((psi**2).mean(axis=0))


def test_heading_wobble_grows_down_a_column_when_d_is_below_the_spacing(runs):
    # The mechanism behind the column's choice of d = l (see its scenario file): with the
    # hand point at d = 0.1 and spacing 0.5, the wobble grows down the chain (measured: 60
    # times from robot 2 to robot 6, RMS over 15-35 s); with d = 0.5 it does not (0.7
    # times). Factors 10 and 2 leave wide margins on both.
    sc = load_scenario("team-column-20")
    small_d = sc.replace(**{"robot.d": 0.1, "pattern.n": 7, "duration": 35.0})
    res = simulate(small_d)
    rms = _psi_rms_per_link(res)
    assert rms[5] > 10 * rms[1]
    rms_ok = _psi_rms_per_link(run(runs, "team-column-20"))
    assert rms_ok[5] < 2 * rms_ok[1]
