"""Run warnings: each problem a completed run can hide, raised when present and only then."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from formation_mpc.results import SimResult
from formation_mpc.results.metrics import compute_metrics
from formation_mpc.results.warnings import (
    CHATTER_LIMIT,
    FALLBACK_SHARE,
    SATURATION_AFTER,
    SATURATION_HOLD,
    closest_pair,
    run_warnings,
    warning_line,
)

LIMITS = {"v_min": 0.0, "v_max": 0.8, "w_max": math.pi / 2, "d": 0.1}
STEP = 0.2


def team(*, duration=30.0, gap=0.5, safety_radius=0.3, obstacles=None):
    """Three robots in a row behind a straight leader, in perfect formation throughout."""
    t = np.arange(0.0, duration + STEP / 2, STEP)
    n = len(t)
    leader = np.column_stack([0.3 * t, np.zeros(n), np.zeros(n)])
    names = ["f1", "f2", "f3"]
    poses = np.stack(
        [
            np.column_stack([0.3 * t - 0.5, (i - 1) * gap * np.ones(n), np.zeros(n)])
            for i in range(3)
        ],
        axis=1,
    )
    k = n - 1
    commands = np.tile([0.3, 0.0], (k, 3, 1))
    sep = [gap] * k
    return SimResult(
        name="synthetic-team",
        model="team",
        step=STEP,
        times=t,
        leader_poses=leader,
        leader_inputs=np.tile([0.3, 0.0], (n, 1)),
        follower_names=names,
        follower_poses=poses,
        commands=commands,
        state_names=["l_leader_f1", "psi_leader_f1", "l_leader_f2", "psi_leader_f2"],
        angle_states=[False, True, False, True],
        states=np.tile([0.5, math.pi, 0.7, 2.5], (n, 1)),
        desired=np.array([0.5, math.pi, 0.7, 2.5]),
        limits=dict(LIMITS),
        diagnostics={
            "status": ["converged"] * k,
            "terminal_ok": [True] * k,
            "fallback": [""] * k,
            "min_separation": sep,
            "min_clearance": [math.inf] * k,
        },
        controller="team-mpc",
        state_followers=[0, 0, 1, 1],
        obstacles=obstacles or [],
        safety_radius=safety_radius,
    )


def kinds(result):
    return [w["kind"] for w in run_warnings(result)]


def test_a_clean_run_has_no_warnings():
    assert run_warnings(team()) == []
    assert warning_line([]) == ""


def test_fallbacks_above_the_share_warn():
    result = team()
    k = len(result.commands)
    few = int(FALLBACK_SHARE * k)  # at the share: no warning
    result.diagnostics["fallback"] = ["previous_plan"] * few + [""] * (k - few)
    assert kinds(result) == []
    result.diagnostics["fallback"] = ["previous_plan"] * k
    (w,) = run_warnings(result)
    assert w["kind"] == "fallbacks" and w["steps"] == k and w["of"] == k
    assert w["share"] == 1.0 and w["fallbacks"] == {"previous_plan": k}
    assert "100%" in w["message"] and "previous_plan" in w["message"]


def test_a_team_s_fallbacks_are_counted_per_command_and_per_robot():
    from formation_mpc.control.team import TeamStepInfo
    from formation_mpc.mpc.controller import StepInfo

    def info(fallback):
        empty = np.zeros((0,))
        return StepInfo(0.1, 5, "ok", 1.0, True, empty, empty, empty, fallback)

    # One step at which two robots fell back: the column names both.
    row = TeamStepInfo(
        per_robot={"f1": info(""), "f2": info("previous_plan"), "f3": info("stop")}
    ).as_row()
    assert row["fallback"] == "f2:previous_plan,f3:stop"
    result = team()
    k = len(result.commands)
    both = "f2:previous_plan,f3:previous_plan"
    result.diagnostics["fallback"] = [both] * 5 + ["f2:previous_plan"] + [""] * (k - 6)
    metrics = compute_metrics(result)
    # 11 commands from the plan fallback (not 5 steps of one pair and 1 of another).
    assert metrics["fallbacks"] == {"previous_plan": 11}
    assert metrics["fallback_robots"] == {"f2": 6, "f3": 5}
    result.diagnostics["fallback"] = [both] * k
    (w,) = run_warnings(result)
    assert w["steps"] == k and w["fallbacks"] == {"previous_plan": 2 * k}


def test_a_breach_of_the_safety_radius_names_the_pair_time_and_distance():
    result = team()
    k0 = 62  # at t = 12.4 s, f2 moves to within 0.226 m of f3
    result.follower_poses[k0:, 1, 1] = result.follower_poses[k0:, 2, 1] - 0.226
    sep = np.array(result.diagnostics["min_separation"], dtype=float)
    sep[k0:] = 0.226
    result.diagnostics["min_separation"] = list(sep)
    (w,) = run_warnings(result)
    assert w["kind"] == "safety_radius"
    assert w["time"] == pytest.approx(12.4)
    assert w["robots"] == ["f2", "f3"]
    assert w["distance"] == pytest.approx(0.226)
    assert w["safety_radius"] == 0.3
    assert "12.4 s" in w["message"] and "f2-f3 0.226 m" in w["message"]
    # the same distances without a safety radius, or above it, are no warning
    assert kinds(team(gap=0.31)) == []
    result.safety_radius = None
    assert kinds(result) == []


def test_closest_pair():
    poses = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [3.0, 0.5, 1.0]])
    assert closest_pair(poses, ["a", "b", "c"]) == (["b", "c"], 0.5)


def test_entering_an_obstacle_warns():
    result = team(obstacles=[[5.0, 0.5, 0.3]])
    clear = np.full(len(result.commands), 2.0)
    assert kinds(result) == []
    # f3 (at y = 0.5) passes through the disc around x = 5
    x = result.follower_poses[: len(clear), 2, 0]
    clear = np.abs(x - 5.0) - 0.3
    result.diagnostics["min_clearance"] = list(clear)
    (w,) = run_warnings(result)
    assert w["kind"] == "obstacle" and w["robots"] == ["f3"] and w["obstacle"] == 0
    assert w["distance"] < 0 and w["min_distance"] == pytest.approx(clear.min())


def test_breaking_an_obstacles_clearance_warns_without_entering_it():
    # A robot counts as a disc of half the safety radius: f3 (at y = 0.5) passes 0.08 m
    # from the edge of a disc at (5, 0.5 + 0.38), inside the 0.15 m clearance the plans and
    # the filter keep, but outside the obstacle itself. It used to pass unreported, while
    # two robots 0.1 m apart did not.
    result = team(obstacles=[[5.0, 0.88, 0.3]])
    x = result.follower_poses[: len(result.commands), 2, 0]
    clear = np.hypot(x - 5.0, 0.38) - 0.3
    assert 0.07 < clear.min() < 0.15
    result.diagnostics["min_clearance"] = list(clear)
    (w,) = run_warnings(result)
    assert w["kind"] == "obstacle" and w["robots"] == ["f3"] and w["obstacle"] == 0
    assert w["clearance"] == pytest.approx(0.15)
    assert w["min_distance"] == pytest.approx(clear.min())
    assert w["message"].startswith("obstacle clearance 0.15 m broken at ")
    assert "f3 " in w["message"] and "from obstacle 0's edge" in w["message"]
    # At the clearance itself, nothing; without a safety radius only entering counts.
    result.diagnostics["min_clearance"] = list(np.maximum(clear, 0.15))
    assert kinds(result) == []
    result.diagnostics["min_clearance"] = list(clear)
    result.safety_radius = None
    assert kinds(result) == []


@pytest.mark.parametrize(("col", "value"), [(0, 0.8), (1, -math.pi / 2), (1, math.pi / 2)])
def test_a_command_held_at_its_limit_warns(col, value):
    result = team()
    hold = SATURATION_HOLD + 1.0
    start = round((SATURATION_AFTER + 2.0) / STEP)
    end = start + round(hold / STEP)
    result.commands[start:end, 2, col] = value
    (w,) = run_warnings(result)
    assert w["kind"] == "saturation" and w["robots"] == ["f3"]
    assert w["command"] == ("v" if col == 0 else "w")
    assert w["duration"] == pytest.approx(hold)
    assert w["time"] == pytest.approx(SATURATION_AFTER + 2.0)


def test_saturation_in_the_first_seconds_or_briefly_is_no_warning():
    result = team()
    result.commands[: int(SATURATION_AFTER / STEP), :, 0] = 0.8  # the approach
    result.commands[50 : 50 + int(SATURATION_HOLD / STEP), 0, 1] = math.pi / 2  # exactly 5 s
    result.commands[80:140, 1, 0] = 0.0  # standing still at v_min = 0
    assert kinds(result) == []


def test_chatter_over_one_step_a_minute_warns_and_one_burst_in_two_minutes_does_not():
    # 120 s: one 3-step bang-bang burst of f2's v is 1.5 steps a minute; over 2 minutes of
    # a run it would be 1 (not over the limit)
    result = team(duration=120.0)
    result.commands[100:103, 1, 0] = [0.8, 0.0, 0.8]  # steps 100..102 each reverse
    (w,) = run_warnings(result)
    assert w["kind"] == "chatter" and w["robots"] == ["f2"]
    assert w["per_minute"] == {"f2": pytest.approx(1.5)}
    assert w["message"] == "commands chatter (steps a minute, over 1): f2 1.5"
    quiet = team(duration=120.0)
    quiet.commands[100:102, 1, 0] = [0.8, 0.0]  # a dip: 2 reversing steps, no oscillation
    assert kinds(quiet) == []
    assert CHATTER_LIMIT == 1.0


def test_terminal_region_rarely_held_warns():
    result = team()
    k = len(result.commands)
    result.diagnostics["terminal_ok"] = [True] * (k // 2) + [False] * (k - k // 2)
    assert kinds(result) == []
    result.diagnostics["terminal_ok"] = [False] * k
    (w,) = run_warnings(result)
    assert w["kind"] == "terminal_region" and w["share"] == 0.0


def test_a_run_that_did_not_settle_warns():
    result = team()
    result.states[-20:, 2] = 0.9  # f2's distance off at the end
    (w,) = run_warnings(result)
    assert w["kind"] == "not_settled" and w["robots"] == ["f2"]


def test_settling_needs_a_hold_of_10_s_or_half_a_short_run():
    from formation_mpc.results.metrics import settling_time

    thr = np.array([0.02])

    def settled(duration, enter):
        times = np.arange(0.0, duration + 1e-9, 0.2)
        errors = np.where(times < enter - 1e-9, 0.5, 0.001)[:, None]
        return settling_time(times, errors, thr)

    # A 60 s run: 10 s inside at the end is settled, 9.8 s is not.
    assert settled(60.0, 50.0) == pytest.approx(50.0)
    assert settled(60.0, 50.2) is None
    # A 10 s run that is inside from 3 s has held 7 s, more than half the run: settled.
    # Half the run is the bar below 20 s (5 s here), so 5.2 s in is not.
    assert settled(10.0, 3.0) == pytest.approx(3.0)
    assert settled(10.0, 5.0) == pytest.approx(5.0)
    assert settled(10.0, 5.2) is None
    # Continuous at 20 s: half the run is the full hold there.
    assert settled(20.0, 10.0) == pytest.approx(10.0)
    assert settled(20.0, 10.2) is None
    # A run cut short (a 60 s scenario stopped at 4 s) is held to the whole 10 s.
    times = np.arange(0.0, 4.0 + 1e-9, 0.2)
    errors = np.where(times < 1.0 - 1e-9, 0.5, 0.001)[:, None]
    assert settling_time(times, errors, thr) == pytest.approx(1.0)
    assert settling_time(times, errors, thr, complete=False) is None


def test_warnings_in_metrics_are_json_and_the_line_is_short():
    result = team()
    result.diagnostics["fallback"] = ["stop"] * len(result.commands)
    result.diagnostics["terminal_ok"] = [False] * len(result.commands)
    result.states[-20:, 0] = 0.9
    metrics = compute_metrics(result)
    assert [w["kind"] for w in metrics["warnings"]] == [
        "fallbacks",
        "terminal_region",
        "not_settled",
    ]
    json.dumps(metrics["warnings"], allow_nan=False)
    line = warning_line(metrics["warnings"], limit=2)
    assert line.startswith("warnings: fallback at") and line.endswith("(+1 more)")


def test_metrics_give_the_closest_robots_and_obstacle_edge_within_the_limits_too():
    # f3 (at y = 0.5) passes 0.2 m from an obstacle's edge, outside the 0.15 m clearance,
    # and the rows are 0.5 m apart: no warning, but metrics.json still says how close
    result = team(obstacles=[[5.0, 1.0, 0.3]])
    x = result.follower_poses[: len(result.commands), 2, 0]
    clear = np.hypot(x - 5.0, 0.5) - 0.3
    result.diagnostics["min_clearance"] = list(clear)
    assert kinds(result) == []
    closest = compute_metrics(result)["closest"]
    k = int(np.argmin(clear))
    assert closest["obstacle"] == {
        "distance": pytest.approx(clear.min()),  # 0.2004 m: the closest sample to 0.2 m
        "time": pytest.approx(result.times[k]),
        "robot": "f3",
        "obstacle": 0,
        "clearance": pytest.approx(0.15),
    }
    assert closest["robots"]["distance"] == pytest.approx(0.5)
    assert closest["robots"]["pair"] in (["f1", "f2"], ["f2", "f3"])
    assert closest["robots"]["safety_radius"] == 0.3
    # a paper model's run has neither column: no entry
    result.diagnostics.pop("min_clearance")
    result.diagnostics.pop("min_separation")
    assert "closest" not in compute_metrics(result)
