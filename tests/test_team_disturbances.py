"""Teams under disturbances: noise and delay through the one loop, and lost neighbour plans."""

from __future__ import annotations

import numpy as np
import pytest

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.scenarios import load_scenario
from formation_mpc.scenarios.simulation import simulate
from formation_mpc.sim.disturbances import Disturbances
from formation_mpc.sim.plans import PlanLoss, shifted_plan


def test_a_plan_seen_late_drops_the_past_intervals_and_holds_the_last():
    plan = np.arange(10.0).reshape(5, 1, 2)
    assert np.array_equal(shifted_plan(plan, 0), plan)
    two = shifted_plan(plan, 2)
    assert np.array_equal(two[:3], plan[2:])
    assert np.array_equal(two[3:], np.repeat(plan[-1:], 2, axis=0))
    assert np.array_equal(shifted_plan(plan, 9), np.repeat(plan[-1:], 5, axis=0))


def _plan(k: int) -> np.ndarray:
    """The stub's plan published at step k (zeros before the first step)."""
    if k == 0:
        return np.zeros((4, 2))
    return np.arange(4.0).reshape(4, 1).repeat(2, axis=1) + 10 * k


class _Team:
    """Publishes plan k at step k and records the plans it is shown at each step."""

    name = "stub"

    def __init__(self) -> None:
        self.published = {"a": _plan(0), "b": _plan(0)}
        self.seen: list[dict[str, np.ndarray]] = []
        self.k = 0

    def reset(self) -> None:
        self.k = 0

    def published_plans(self):
        return dict(self.published)

    def step(self, t, poses, leader, order=None, plans=None):
        self.seen.append({n: p.copy() for n, p in plans.items()})
        self.k += 1
        self.published = {n: _plan(self.k) for n in self.published}
        return np.zeros((2, 2)), {}


def test_a_lost_plan_is_replaced_by_the_last_one_received_shifted_by_its_age():
    team = _Team()
    wrapper = PlanLoss(team, 0.5, seed=3)
    for k in range(12):
        wrapper.step(0.2 * k, np.zeros((2, 3)), None)
    assert sum(wrapper.lost.values()) > 0
    for name in ("a", "b"):
        last_received, age = None, 0
        for k, shown in enumerate(team.seen):
            if np.array_equal(shown[name], _plan(k)):
                last_received, age = _plan(k), 0
            else:  # lost: the receivers see the last plan they had, shifted by its age
                age += 1
                assert np.array_equal(shown[name], shifted_plan(last_received, age))
        # the wrapper leaves what the robots published alone: the newest is still theirs
        assert np.array_equal(team.published_plans()[name], _plan(len(team.seen)))


def test_no_plan_loss_leaves_a_team_run_bit_for_bit_unchanged():
    sc = load_scenario("team-wedge-10")
    plain = simulate(sc, "mpc", duration=2.0)
    wrapped = simulate(sc, "mpc", duration=2.0, disturbances=Disturbances(seed=5))
    assert np.array_equal(plain.follower_poses, wrapped.follower_poses)
    assert np.array_equal(plain.commands, wrapped.commands)


def test_a_team_takes_noise_and_lost_plans_and_keeps_its_commands_in_limits():
    sc = load_scenario("team-wedge-10")
    dist = Disturbances(seed=1, pose_noise=(0.01, 0.01), plan_loss=0.2)
    res = simulate(sc, "mpc", duration=4.0, disturbances=dist)
    clean = simulate(sc, "mpc", duration=4.0)
    assert res.status == "completed"
    assert sc.robot_spec().contains(res.commands)
    assert not np.array_equal(res.follower_poses, clean.follower_poses)


def test_plan_loss_is_a_probability():
    with pytest.raises(ConfigurationError, match=r"disturbances\.plan_loss"):
        Disturbances(plan_loss=1.0)


TIGHT_WEDGE = """
name: tight-wedge
model: team
duration: 11.2
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}
leader: {path: circle, center: [0, 0], radius: 3.0, rate: 0.1, phase: 0}
pattern: {type: wedge, n: 6, spacing: 0.45, start_offset: [-0.5, 0]}
safety_radius: 0.4
disturbances: {seed: 1, pose_noise: [0.04, 0.02], plan_loss: 0.3, actuator_noise: [0.05, 0.1]}
mpc: {horizon: 2.0, step: 0.2, max_iterations: 5, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8],
      terminal_region: true}
"""


def test_the_final_poses_are_checked_for_the_safety_radius_like_every_sample(tmp_path):
    # Run so that this team's closest approach, a breach, falls on the final poses (11.2 s):
    # measured, f4-f6 0.390 m there against at least 0.439 m at every earlier sample.
    from formation_mpc.results.files import load_result, write_run
    from formation_mpc.results.metrics import compute_metrics
    from formation_mpc.results.warnings import closest_approach
    from formation_mpc.scenarios import load_scenario_text
    from formation_mpc.scenarios.building import build_team_controller

    sc = load_scenario_text(TIGHT_WEDGE)
    res = simulate(sc, build_team_controller(sc, workers=1))
    c = res.follower_poses[:, :, :2]
    gaps = np.linalg.norm(c[:, :, None] - c[:, None, :], axis=-1)
    gaps[:, np.arange(c.shape[1]), np.arange(c.shape[1])] = np.inf
    per_sample = gaps.min(axis=(1, 2))
    assert len(res.diagnostics["min_separation"]) == len(res.times)
    assert np.allclose(res.diagnostics["min_separation"], per_sample, rtol=0, atol=1e-12)
    assert int(np.argmin(per_sample)) == len(res.times) - 1  # the case this test is for
    closest = closest_approach(res)["robots"]
    assert closest["distance"] == pytest.approx(per_sample[-1], abs=1e-12)
    assert closest["time"] == pytest.approx(res.times[-1])
    kinds = {w["kind"]: w for w in compute_metrics(res)["warnings"]}
    assert kinds["safety_radius"]["time"] == pytest.approx(res.times[-1])
    # The final value survives trajectory.csv.
    write_run(res, tmp_path / "run")
    again = load_result(tmp_path / "run")
    assert np.allclose(again.diagnostics["min_separation"], per_sample, rtol=0, atol=1e-12)
