"""The shipped stress scenario: twelve robots squeeze through an obstacle field and recover."""

from __future__ import annotations

import numpy as np
import pytest

from formation_mpc.cli import main
from formation_mpc.core.robot import arc_step
from formation_mpc.scenarios import load_scenario
from formation_mpc.scenarios.simulation import simulate
from formation_mpc.sim import min_clearance, min_separation

NAME = "team-stress-12"
L_TOL, PSI_TOL = 0.02, 0.05  # the settling thresholds, for every link

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run():
    sc = load_scenario(NAME)
    return sc, simulate(sc)


def test_it_validates():
    assert main(["validate", NAME]) == 0


def test_it_has_both_link_kinds_a_changing_curvature_and_an_obstacle_field():
    sc = load_scenario(NAME)
    kinds = {lk.kind for lk in sc.team_graph().links}
    assert kinds == {"l-psi", "l-l"} and len(sc.team_graph().names) >= 12
    assert sc.leader_spec()["path"] == "sinusoid" and len(sc.obstacles_array()) >= 6


def test_every_pair_and_every_obstacle_is_kept_clear_at_every_step(run):
    sc, res = run
    assert res.status == "completed"
    obstacles = sc.obstacles_array()
    radius = sc.safety_radius
    assert min(res.diagnostics["min_separation"]) >= radius
    assert min(res.diagnostics["min_clearance"]) >= radius / 2  # half a robot from an edge
    # Also inside the steps, along the exact arcs driven.
    for k, u in enumerate(res.commands):
        for s in (0.25, 0.5, 0.75):
            poses = arc_step(res.follower_poses[k], u, s * res.step)
            assert min_separation(poses) >= radius
            assert min_clearance(poses, obstacles) >= radius / 2
    # A breach report is a prediction against the others' announced paths (measured: one
    # robot-step, f10 against f12's path at 38.4 s, while the two were 0.375 m apart).
    assert sum(1 for b in res.diagnostics["safety_breach"] if b) <= 3
    assert sc.robot_spec().contains(res.commands)


def test_the_formation_squeezes_through_and_recovers(run):
    _, res = run
    err = np.abs(res.errors)
    ang = np.asarray(res.angle_states)
    worst_l, worst_psi = err[:, ~ang].max(axis=1), err[:, ang].max(axis=1)
    # In the field the links give way (the filter and the soft terms act) ...
    passing = (res.times > 15.0) & (res.times < 60.0)
    assert worst_l[passing].max() > 5 * L_TOL
    assert sum(res.diagnostics["safety_active"]) > 0
    # ... and every link is back under the thresholds once the last diamond is through.
    after = res.times >= 75.0
    assert worst_l[after].max() < L_TOL and worst_psi[after].max() < PSI_TOL


def test_it_does_not_chatter(run):
    from formation_mpc.results.metrics import compute_metrics

    _, res = run
    # Measured 0 steps a minute with the scenario's own rate penalty ([0.1, 0.1]), 5.3 on the
    # teams' default [0.1, 0.05], 15 without a penalty: at most 1, the issue's bound.
    assert compute_metrics(res)["chatter_max"] <= 1.0


WEDGE_OF_SEVEN = """
name: wedge-of-seven
model: team
duration: 60.0
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}
leader: {path: sinusoid, x0: -5.0, speed: 0.25, amplitude: 1.0, wavenumber: 0.4}
pattern: {type: wedge, n: 7, spacing: 0.5, start_offset: [-0.5, 0]}
safety_radius: 0.3
obstacles:
  - {center: [0.0, 0.5], radius: 0.3}
  - {center: [2.5, 0.3], radius: 0.35}
  - {center: [4.5, -0.5], radius: 0.3}
mpc: {horizon: 2.0, step: 0.2, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8], rate_weight: [0.1, 0]}
"""


@pytest.mark.parametrize(
    ("rate", "safety"), [((0.0, 0.0), False), ((0.0, 0.0), True), ((0.1, 0.0), True)]
)
def test_a_wedge_of_seven_past_three_obstacles_keeps_the_radius_with_the_filter(
    rate, safety, tmp_path
):
    # Without the filter the soft terms let two robots come to 0.288 m (measured); with it
    # every pair keeps 0.3 m and every link settles, with or without the rate penalty.
    from formation_mpc.scenarios.building import build_team_controller

    path = tmp_path / "wedge.yaml"
    path.write_text(WEDGE_OF_SEVEN)
    sc = load_scenario(str(path))
    team = build_team_controller(sc, rate_weight=rate)
    if not safety:
        team.safety = None
    res = simulate(sc, team)
    sep = min(res.diagnostics["min_separation"])
    if not safety:
        assert sep < sc.safety_radius
        return
    assert sep >= sc.safety_radius
    assert min(res.diagnostics["min_clearance"]) >= sc.safety_radius / 2
    err = np.abs(res.errors[res.times >= 50.0])
    ang = np.asarray(res.angle_states)
    assert err[:, ~ang].max() < L_TOL and err[:, ang].max() < PSI_TOL
