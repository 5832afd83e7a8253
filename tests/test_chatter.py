"""The chatter measure: sustained bang-bang oscillation of the commands, per minute of run."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from formation_mpc.results.chatter import chatter_per_minute, chatter_steps, reversals

LIMITS = {"v_min": 0.0, "v_max": 0.8, "w_max": np.pi / 2, "d": 0.1}
GOLDEN = Path(__file__).resolve().parent / "golden" / "data"


def _times(k: int, step: float = 0.2) -> np.ndarray:
    return np.arange(k + 1) * step


def test_bang_bang_turn_rate_counts_every_step_inside_the_oscillation():
    # 60 s at 0.2 s: smooth for 10 s, then w bangs between its limits for 10 s.
    k = 300
    cmds = np.zeros((k, 1, 2))
    cmds[:, 0, 0] = 0.4
    cmds[50:100, 0, 1] = np.where(np.arange(50) % 2, np.pi / 2, -np.pi / 2)
    flags = chatter_steps(cmds, LIMITS)
    # Every step strictly inside the 50 alternating steps reverses, the two ends do not
    # (the jump into step 50 is from 0, a quarter of the range is 0.785: -pi/2 is a jump).
    assert flags[:, 0].sum() == 50
    assert chatter_per_minute(cmds, _times(k), LIMITS, ["a"]) == {"a": 50.0}


def test_bang_bang_speed_counts_too_and_a_step_counts_once():
    k = 60
    cmds = np.zeros((k, 2, 2))
    alt = np.arange(k) % 2 == 1
    cmds[:, 0, 0] = np.where(alt, 0.8, 0.0)  # v between 0 and v_max
    cmds[:, 1, 0] = np.where(alt, 0.8, 0.0)  # the same, with w banging in step
    cmds[:, 1, 1] = np.where(alt, 1.5, -1.5)
    out = chatter_per_minute(cmds, _times(k), LIMITS, ["v_only", "both"])
    assert out["v_only"] == out["both"] == pytest.approx((k - 2) / (k * 0.2 / 60))


def test_smooth_commands_score_zero():
    t = _times(600)
    cmds = np.zeros((600, 3, 2))
    cmds[:, :, 0] = 0.4 + 0.3 * np.sin(0.5 * t[:-1])[:, None]
    cmds[:, :, 1] = 1.5 * np.sin(2.0 * t[:-1])[:, None]  # fast, but each step moves < 0.6
    assert set(chatter_per_minute(cmds, t, LIMITS).values()) == {0.0}


def test_kinks_and_short_runs_are_not_an_oscillation():
    w = np.zeros(40)
    w[5] = 1.5  # one spike: one reversal (at 5; 4 and 6 are not)
    w[20:22] = [1.5, -1.5]  # two alternating steps: a run of two reversals
    assert reversals(w, 0.25 * np.pi).sum() == 3
    cmds = np.stack([np.full(40, 0.5), w], axis=-1)[:, None, :]
    assert chatter_steps(cmds, LIMITS).sum() == 0
    w[22] = 1.5  # now three in a row: 21, 22 reverse, and 20 (up from 0, then down)
    assert reversals(w, 0.25 * np.pi)[20:23].all()
    cmds = np.stack([np.full(40, 0.5), w], axis=-1)[:, None, :]
    assert chatter_steps(cmds, LIMITS)[:, 0].tolist().count(True) == 3


def test_small_alternation_is_not_chatter():
    # Alternating by less than a quarter of the range is a wobble, not bang-bang.
    k = 100
    cmds = np.zeros((k, 1, 2))
    cmds[:, 0, 1] = np.where(np.arange(k) % 2, 0.35, -0.35)  # jumps 0.7 < pi/4
    assert chatter_per_minute(cmds, _times(k), LIMITS)["0"] == 0.0


def test_empty_and_one_step_runs_score_zero():
    assert chatter_per_minute(np.zeros((0, 2, 2)), [0.0], LIMITS, ["a", "b"]) == {
        "a": 0.0,
        "b": 0.0,
    }
    assert chatter_per_minute(np.zeros((1, 1, 2)), [0.0, 0.2], LIMITS) == {"0": 0.0}


@pytest.mark.parametrize("name", [f"paper-fig{i}" for i in range(2, 10)])
def test_the_paper_scenarios_do_not_chatter(name):
    rows = list(csv.DictReader((GOLDEN / name / "trajectory.csv").open()))
    metrics = json.loads((GOLDEN / name / "metrics.json").read_text())
    names = list(metrics["followers"])
    cmds = np.array([[[float(r[f"{f}_v"]), float(r[f"{f}_w"])] for f in names] for r in rows[:-1]])
    times = [float(r["t"]) for r in rows]
    assert set(chatter_per_minute(cmds, times, LIMITS, names).values()) == {0.0}


def test_teams_default_to_the_rate_penalty():
    from formation_mpc.scenarios import load_scenario
    from formation_mpc.scenarios.team import DEFAULT_TEAM_RATE_WEIGHT, DEFAULT_TEAM_START_FACTOR
    from formation_mpc.scenarios.team_checks import team_mpc

    # A paper scenario's mpc section gives no rate_weight (team-wedge-10 gives its own).
    wedge = load_scenario("paper-fig2")
    assert "rate_weight" not in wedge.mpc.model_fields_set
    data = {"model": "team", "safety_radius": 0.3, "obstacles": ()}
    filled = team_mpc(wedge.mpc, data)
    assert filled.rate_weight == DEFAULT_TEAM_RATE_WEIGHT == (0.1, 0.05)
    assert filled.settings().rate_weight == DEFAULT_TEAM_RATE_WEIGHT
    # ... and to steps that start from the better of the shifted plan and the roll-out.
    assert filled.start_factor == DEFAULT_TEAM_START_FACTOR == 1.0
    assert filled.settings().start_factor == 1.0
    assert wedge.mpc.settings().start_factor == 10.0  # the paper's scenarios keep 10
    # without avoidance too (on the paper's cost, 57 of 72 such teams chattered)
    no_avoidance = team_mpc(wedge.mpc, {**data, "safety_radius": None})
    assert no_avoidance.rate_weight == DEFAULT_TEAM_RATE_WEIGHT
    assert no_avoidance.start_factor == DEFAULT_TEAM_START_FACTOR
    assert not no_avoidance.escape  # the escape starts only with obstacles
    obstacles_only = {**data, "safety_radius": None, "obstacles": ({"center": [0, 0]},)}
    assert team_mpc(wedge.mpc, obstacles_only).rate_weight == DEFAULT_TEAM_RATE_WEIGHT
    assert team_mpc(wedge.mpc, {**data, "model": "l-psi"}) is wedge.mpc  # the paper's cost
    given = wedge.mpc.model_copy(update={"rate_weight": (0.0, 0.0)})
    kept = team_mpc(given, data)
    assert kept.rate_weight == (0.0, 0.0)  # a value given is kept, even zero
    assert kept.start_factor == DEFAULT_TEAM_START_FACTOR  # the other one filled in
    both = given.model_copy(update={"start_factor": 10.0})
    assert team_mpc(both, data) is both


def test_a_team_without_avoidance_does_not_chatter_on_the_teams_default():
    from formation_mpc.results.metrics import compute_metrics
    from formation_mpc.scenarios import scenario_from_dict
    from formation_mpc.scenarios.building import build_team_controller
    from formation_mpc.scenarios.simulation import simulate

    # The simplest team a user writes: a wedge of three behind a line leader, started 1 m
    # behind its slots, no safety radius and no obstacles. On the paper's cost its turn
    # rates swing between the limits while it closes on the slots (measured 8, 8 and 6
    # steps a minute); the teams' default penalty on input changes smooths them to 0.
    doc = {
        "name": "wedge3-plain",
        "model": "team",
        "duration": 30.0,
        "robot": {"d": 0.1, "v_max": 0.8, "w_max": "pi/2"},
        "leader": {"path": "line", "start": [0, 0], "heading": 0, "speed": 0.3},
        "pattern": {"type": "wedge", "n": 3, "spacing": 0.5},
        "mpc": {"horizon": 2.0, "step": 0.2, "P": [0.5, 0.5], "S": [1, 1], "K": [0.8, 0.8]},
    }
    results = {}
    for label, extra in (("default", {}), ("paper", {"rate_weight": [0, 0], "start_factor": 10})):
        sc = scenario_from_dict({**doc, "mpc": {**doc["mpc"], **extra}})
        results[label] = compute_metrics(simulate(sc, build_team_controller(sc)))
    assert results["paper"]["chatter_max"] > 1.0  # the bound the issue sets: 1 a minute
    assert results["default"]["chatter_max"] == 0.0
    settled = [f["settling_time"] for f in results["default"]["followers"].values()]
    assert all(t is not None and t < 15.0 for t in settled), settled
