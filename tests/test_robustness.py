"""Disturbances: seeded, reproducible, and the paper's formations survive measurement noise."""

import numpy as np
import pytest

from formation_mpc.apps.paper import PAPER_SCENARIOS
from formation_mpc.leaders import HeldLeader
from formation_mpc.scenarios import load_scenario
from formation_mpc.scenarios.building import build_controller
from formation_mpc.scenarios.simulation import simulate
from formation_mpc.sim import Disturbances

# Issue 5: with 1 cm / 0.01 rad of pose noise the errors over the last 10 s stay below
# three times the noise-free thresholds of issue 3 (0.02 m, 0.05 rad).
L_TOL, PSI_TOL = 3 * 0.02, 3 * 0.05


def run(name, dist, duration=None):
    return simulate(load_scenario(name), duration=duration, disturbances=dist)


@pytest.mark.parametrize("name", PAPER_SCENARIOS)
def test_formation_settles_under_measurement_noise(name):
    res = run(name, Disturbances(seed=0, pose_noise=(0.01, 0.01)))
    assert res.status == "completed"
    assert load_scenario(name).robot_spec().contains(res.commands)
    last = np.abs(res.errors[res.times >= res.times[-1] - 10.0])
    for i, is_angle in enumerate(res.angle_states):
        assert last[:, i].max() < (PSI_TOL if is_angle else L_TOL), res.state_names[i]


def test_disturbed_runs_are_reproducible_and_seeded():
    d = Disturbances(seed=3, pose_noise=(0.01, 0.01), actuator_noise=(0.02, 0.05), leader_loss=0.3)
    a = run("paper-fig2", d, duration=4.0)
    b = run("paper-fig2", d, duration=4.0)
    c = run("paper-fig2", Disturbances(**{**d.__dict__, "seed": 4}), duration=4.0)
    assert np.array_equal(a.follower_poses, b.follower_poses)
    assert not np.array_equal(a.follower_poses, c.follower_poses)


def test_input_delay_shifts_the_commands():
    clean = run("paper-fig2", Disturbances(), duration=4.0)
    late = run("paper-fig2", Disturbances(input_delay=2), duration=4.0)
    assert np.array_equal(late.commands[:2], np.zeros((2, 1, 2)))  # nothing arrived yet
    # The first command computed is the same (same state); it is applied two steps later.
    assert np.allclose(late.commands[2], clean.commands[0])


def test_held_leader_extrapolates_an_arc():
    sc = load_scenario("paper-fig2")
    leader = sc.build_leader()
    held = HeldLeader(leader.state(1.0))
    tr = held.sample([1.0, 2.0, 3.0])
    truth = leader.sample([1.0, 2.0, 3.0])
    # A circle leader has constant v, w: holding them reproduces its path exactly.
    assert np.allclose(tr.poses, truth.poses, atol=1e-12)
    assert np.allclose(tr.inputs, truth.inputs)


def test_unknown_future_and_lost_messages_still_form_the_pattern():
    for dist in (Disturbances(leader_preview="hold"), Disturbances(seed=1, leader_loss=0.2)):
        res = run("paper-fig5", dist)
        last = np.abs(res.errors[res.times >= res.times[-1] - 10.0])
        assert last[:, 0].max() < L_TOL and last[:, 1].max() < PSI_TOL


def test_known_input_delay_is_compensated():
    sc = load_scenario("paper-fig2")
    tails = {}
    for comp in (0, 1):
        ctrl = build_controller(sc, input_delay=comp)
        res = simulate(sc, ctrl, disturbances=Disturbances(input_delay=1))
        tails[comp] = np.abs(res.errors[res.times >= 30.0]).max()
    # Measured: 0.24 uncompensated; 7e-15 when the MPC predicts through the delay.
    assert tails[0] > 0.1
    assert tails[1] < 1e-9


def test_with_input_delay_preview_times_are_what_step_samples():
    # step(t) plans from when its command acts, input_delay steps after t, and samples the
    # leader there; step_with_track on a track sampled at preview_times gives the same.
    from formation_mpc.core.robot import arc_step

    sc = load_scenario("paper-fig2")
    by_step, by_track = (build_controller(sc, input_delay=1) for _ in range(2))
    leader = sc.build_leader()
    dt = by_step.settings.step
    assert np.allclose(by_step.preview_times(1.0), 1.0 + dt + by_step.problem.quad_offsets)
    poses = sc.initial_poses
    for k in range(6):
        t = k * dt
        u1, _ = by_step.step(t, poses, leader)
        u2, _ = by_track.step_with_track(poses, leader.sample(by_track.preview_times(t)))
        assert np.array_equal(u1, u2), k
        poses = arc_step(poses, u1, dt)


def test_a_team_table_shows_the_closest_obstacle_edge_and_says_what_its_columns_hold():
    from formation_mpc.apps.robustness import _table

    def row(case, sep, clear):
        return {
            "case": case,
            "status": "completed",
            "rms_l": 0.07,
            "rms_psi": 0.1,
            "last10_l": 0.05,
            "last10_psi": 0.02,
            "settling_time": None,
            "within_limits": True,
            "fallbacks": 0,
            "min_separation": sep,
            "min_clearance": clear,
            "safety_radius": 0.3,
            "warnings": ["obstacle"] if clear < 0.15 else [],
        }

    # the delayed case broke the clearance (0.146 m < 0.15 m), which the table used to hide
    text = _table(
        "t", "mpc", 0, [row("clean", 0.437, 0.193), row("input delay 1 step", 0.431, 0.146)]
    )
    header = next(line for line in text.splitlines() if line.startswith("| case"))
    assert header.endswith("| closest robots (m) | closest obstacle edge (m) |")
    assert "| 0.431 | 0.146 |" in text
    assert "pool every distance (an l-l link's two included)" in text
    assert "(safety radius 0.3 m)" in text and "(clearance 0.15 m)" in text
    # without obstacles, no such column
    plain = _table("t", "mpc", 0, [{**row("clean", 0.5, 0.2), "min_clearance": None}])
    assert "closest obstacle edge" not in plain


def test_a_run_too_short_for_the_delayed_cases_is_refused(tmp_path):
    # A 1-step run ran its "input delay 1 step" cases, whose commands never take effect.
    from formation_mpc.apps.robustness import robustness_table
    from formation_mpc.core.errors import ConfigurationError

    short = load_scenario("paper-fig2").replace({"duration": 0.2})
    with pytest.raises(ConfigurationError, match=r"give at least 0\.4 s") as info:
        robustness_table(short, tmp_path / "r")
    assert info.value.field == "duration"
    assert not (tmp_path / "r").exists()
