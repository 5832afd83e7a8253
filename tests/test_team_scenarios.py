"""Issue 6's acceptance runs: the registered team scenarios in closed loop."""

import numpy as np
import pytest

from formation_mpc.scenarios import load_scenario
from formation_mpc.scenarios.simulation import simulate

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


def _before_the_gap(res, t0=8.0, t1=18.0):
    """Largest distance error (m), angle error (rad) and spread of any robot's turn rate
    (rad/s) over [t0, t1)."""
    win = (res.times >= t0) & (res.times < t1)
    err = np.abs(res.errors[win])
    ang = np.asarray(res.angle_states)
    w = res.commands[win[:-1], :, 1]
    return err[:, ~ang].max(), err[:, ang].max(), np.ptp(w, axis=0).max()


def test_obstacle_gap_holds_the_wedge_still_before_the_gap(runs):
    # Between the start transient and the gap the wedge drives straight and settles onto it:
    # with the teams' penalty on turn-rate changes the last approach is slow, the errors
    # shrinking about four times every 2 s (measured over [14, 18) s: 8.5e-6 m, 4.4e-6 rad,
    # a turn-rate spread of 8.8e-5 rad/s). Bounds: 2e-5 m and rad, twice those and far
    # below the settling thresholds, and a thousandth of a rad/s.
    l_err, psi_err, w_spread = _before_the_gap(run(runs, "team-obstacle-gap"), 14.0, 18.0)
    assert l_err < 2e-5 and psi_err < 2e-5 and w_spread < 1e-3


def test_mutual_avoidance_locks_a_follower_pair_in_a_cycle_on_the_earlier_defaults():
    # Why "priority" is the default: when f3 and its follower f5 both avoid each other's
    # published plans, each reacts to the other's last reaction. On the teams' earlier
    # defaults, the paper's choice of first guess (start_factor 10) and a penalty on speed
    # changes only, the pair settles into a cycle instead of the formation (measured 0.084 m
    # and 0.064 rad off, turn rate swinging 0.20 rad/s over [8, 18) s; "priority": 1.7e-7 m).
    # Bounds at a tenth of those.
    base = load_scenario("team-obstacle-gap").replace(avoidance_order="mutual", duration=18.0)
    paper_start = base.replace({"mpc.rate_weight": [0.1, 0.0], "mpc.start_factor": 10.0})
    l_err, psi_err, w_spread = _before_the_gap(simulate(paper_start))
    assert l_err > 8.4e-3 and psi_err > 6.4e-3 and w_spread > 0.02
    # The teams' defaults break the cycle (each of their two changes does alone, measured:
    # start_factor 1 on [0.1, 0], 1.5e-7 m; [0.1, 0.05] with 10, 6.7e-4 m): the same closed
    # loop as "priority" there (to 1e-9 m; measured equal).
    mutual = _before_the_gap(simulate(base))
    priority = _before_the_gap(simulate(base.replace(avoidance_order="priority")))
    assert np.allclose(mutual, priority, rtol=0.0, atol=1e-9)
    assert mutual[0] < 1e-3  # and that closed loop holds the links (0.67 mm, see above)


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
    # times). Factors 10 and 2 leave wide margins on both. The mechanism is the links' own,
    # so both runs take the paper's cost: the teams' default penalty on speed changes
    # (rate_weight [0.1, 0]) lets the d = 0.5 column's tiny wobble (2e-4 rad RMS) grow about
    # 3 times over those links, a separate effect that README reports.
    sc = load_scenario("team-column-20").replace(**{"mpc.rate_weight": [0.0, 0.0]})
    small_d = sc.replace(**{"robot.d": 0.1, "pattern.n": 7, "duration": 35.0})
    res = simulate(small_d)
    rms = _psi_rms_per_link(res)
    assert rms[5] > 10 * rms[1]
    rms_ok = _psi_rms_per_link(simulate(sc))
    assert rms_ok[5] < 2 * rms_ok[1]
    # The shipped column, with the default penalty: the growth measured was 3.1 times over
    # these links at 2e-4 rad RMS; bound it at 5 (and its size), so that a change that makes
    # the default amplify as d < l does (60 times) fails here.
    rms_default = _psi_rms_per_link(run(runs, "team-column-20"))
    assert rms_default[5] < 5 * rms_default[1]
    assert rms_default[5] < 1e-3
