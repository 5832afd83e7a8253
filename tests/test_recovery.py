"""Recovery after the feasibility check's warned spans (``metrics.json``'s ``recovery``)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from formation_mpc.apps.run import summary_line
from formation_mpc.core.robot import RobotSpec
from formation_mpc.formations.feasibility import FeasibilityWarning, check_feasibility, warned_spans
from formation_mpc.formations.graph import FormationGraph
from formation_mpc.formations.patterns import make_pattern
from formation_mpc.leaders.paths import make_leader
from formation_mpc.results import compute_metrics, load_result, write_run
from formation_mpc.results.criteria import RECOVERY_WITHIN, THRESHOLDS
from formation_mpc.results.record import SimResult
from formation_mpc.results.recovery import clip_spans, recovery, recovery_summary
from formation_mpc.scenarios import load_scenario

ROBOT = RobotSpec(d=0.1, v_max=0.8, w_max=math.pi / 2)
LEMNISCATE = {"path": "lemniscate", "center": [0, 0], "size": 4.0, "rate": 0.05, "phase": 0}
THR = np.array([THRESHOLDS[0], THRESHOLDS[1]])


def _errors(t: np.ndarray, outside: list[tuple[float, float]]) -> np.ndarray:
    """Errors of one l-psi link: 0.1 m off during the ``outside`` intervals, 0 elsewhere."""
    e = np.zeros((len(t), 2))
    for a, b in outside:
        e[(t >= a) & (t < b), 0] = 0.1
    return e


def test_every_interval_a_limit_is_broken_is_a_span_of_its_warning() -> None:
    # A wedge of eight behind the lemniscate: its last robot's slot moves backwards in two
    # separate turns within 60 s.
    graph = FormationGraph(tuple(make_pattern("wedge", 8, 0.58, ROBOT.d)))
    leader = make_leader(LEMNISCATE)
    warnings = check_feasibility(graph, leader, ROBOT, 60.0)
    (back,) = [w for w in warnings if w.kind == "backwards"]
    assert back.robot == "f8"
    assert len(back.spans) == 2
    assert back.spans[0][0] == back.time
    (a0, b0), (a1, b1) = back.spans
    assert a0 < b0 < a1 < b1 <= 60.0
    assert warned_spans(warnings) == sorted({s for w in warnings for s in w.spans})


def test_warned_spans_merge_overlapping_and_close_intervals() -> None:
    ws = [
        FeasibilityWarning(1.0, "a", "", "w_max", 2.0, ((1.0, 3.0), (10.0, 11.0))),
        FeasibilityWarning(2.0, "b", "", "v_max", 1.0, ((2.0, 4.0), (11.5, 12.0))),
    ]
    assert warned_spans(ws) == [(1.0, 4.0), (10.0, 11.0), (11.5, 12.0)]
    assert warned_spans(ws, gap=1.0) == [(1.0, 4.0), (10.0, 12.0)]
    assert warned_spans([]) == []


def test_recovery_times_after_each_span() -> None:
    t = np.round(np.arange(0.0, 80.0 + 1e-9, 0.2), 9)
    # warned 5-10 s (back at 14 s, 4 s after), and 30-35 s (back at 55 s, 20 s after)
    e = _errors(t, [(4.0, 14.0), (29.0, 55.0)])
    out = recovery(t, e, THR, [(5.0, 10.0), (30.0, 35.0)])
    assert [x["back_at"] for x in out] == [14.0, 55.0]
    assert [x["after"] for x in out] == [pytest.approx(4.0), pytest.approx(20.0)]
    assert [x["recovered"] for x in out] == [True, False]
    summary = recovery_summary(out)
    assert summary["recovered"] is False
    assert summary["worst_after"] == pytest.approx(20.0)
    assert summary["within_s"] == RECOVERY_WITHIN


def test_back_only_counts_when_it_stays_back() -> None:
    t = np.round(np.arange(0.0, 60.0 + 1e-9, 0.2), 9)
    # inside for 3 s at 12-15 s, out again, back for good at 21 s: back at 21 s, not 12 s
    e = _errors(t, [(0.0, 12.0), (15.0, 21.0)])
    (x,) = recovery(t, e, THR, [(5.0, 10.0)])
    assert x["back_at"] == 21.0 and x["recovered"] is True
    # ... unless the next span starts first: then inside up to it is back
    x, _ = recovery(t, e, THR, [(5.0, 10.0), (15.0, 20.0)])
    assert x["back_at"] == 12.0 and x["after"] == pytest.approx(2.0)


def test_never_back_and_a_span_to_the_end() -> None:
    t = np.round(np.arange(0.0, 40.0 + 1e-9, 0.2), 9)
    e = _errors(t, [(0.0, 41.0)])
    never, to_end = recovery(t, e, THR, [(5.0, 10.0), (30.0, 40.0)])
    assert never["back_at"] is None and never["recovered"] is False
    assert to_end["recovered"] is None  # nothing to judge
    assert recovery_summary([to_end])["recovered"] is None


def test_spans_the_run_cannot_judge() -> None:
    t = np.round(np.arange(0.0, 40.0 + 1e-9, 0.2), 9)
    # back 3 s after the span, but only 2 s before the run ends: not yet held 10 s
    (x,) = recovery(t, _errors(t, [(30.0, 38.0)]), THR, [(30.0, 35.0)])
    assert x["back_at"] == 38.0 and x["recovered"] is None
    # not back, but the run ends 5 s after the span: too soon to say
    (x,) = recovery(t, _errors(t, [(30.0, 41.0)]), THR, [(30.0, 35.0)])
    assert x["back_at"] is None and x["recovered"] is None
    # not back before a next span that starts 5 s after: cannot tell either
    x, y = recovery(t, _errors(t, [(0.0, 22.0)]), THR, [(5.0, 10.0), (15.0, 18.0)])
    assert x["recovered"] is None
    assert y["back_at"] == 22.0 and y["recovered"] is True  # 4 s after 18 s, held to 32 s


def _result(warned: list[list[float]], outside: list[tuple[float, float]]) -> SimResult:
    t = np.round(np.arange(0.0, 60.0 + 1e-9, 0.2), 9)
    k = len(t) - 1
    desired = np.array([0.5, math.pi])
    return SimResult(
        name="constructed",
        model="l-psi",
        step=0.2,
        times=t,
        leader_poses=np.zeros((k + 1, 3)),
        leader_inputs=np.zeros((k + 1, 2)),
        follower_names=["j"],
        follower_poses=np.zeros((k + 1, 1, 3)),
        commands=np.full((k, 1, 2), 0.3),
        state_names=["l_ij", "psi_ij"],
        angle_states=[False, True],
        states=desired[None, :] - _errors(t, outside),
        desired=desired,
        limits={"v_min": 0.0, "v_max": 0.8, "w_max": math.pi / 2, "d": 0.1},
        warned_spans=warned,
    )


def test_metrics_warn_of_a_late_recovery_and_the_record_keeps_the_spans(tmp_path) -> None:
    late = _result([[5.0, 10.0]], [(4.0, 30.0)])
    m = compute_metrics(late)
    assert m["recovery"]["recovered"] is False
    assert m["recovery"]["spans"][0]["after"] == pytest.approx(20.0)
    (w,) = [w for w in m["warnings"] if w["kind"] == "not_recovered"]
    assert w["spans"] == [[5.0, 10.0]]
    assert "not recovered within 15 s of 1 of 1 warned span(s)" in w["message"]
    assert "back 20.0 s after it" in w["message"]
    write_run(late, tmp_path)
    assert load_result(tmp_path).warned_spans == [[5.0, 10.0]]
    assert json.loads((tmp_path / "metrics.json").read_text())["run"]["warned_spans"] == [
        [5.0, 10.0]
    ]

    soon = compute_metrics(_result([[5.0, 10.0]], [(4.0, 16.0)]))
    assert soon["recovery"]["recovered"] is True
    assert not [w for w in soon["warnings"] if w["kind"] == "not_recovered"]
    assert "back within 15 s of 1 warned span(s) (worst 6.0 s)" in summary_line(soon)
    assert compute_metrics(_result([], [(4.0, 16.0)]))["recovery"] is None


def test_summary_line_names_the_worst_chatter() -> None:
    res = _result([], [])
    res.commands[10:20, 0, 0] = np.where(np.arange(10) % 2, 0.0, 0.8)  # bang-bang in v
    line = summary_line(compute_metrics(res))
    # steps 10 to 19 each reverse (into and out of 0.3 m/s at either end): 10 in a minute
    assert "chatter 10.0 steps/min (j)" in line
    assert "chatter 0" in summary_line(compute_metrics(_result([], [])))


def test_a_team_scenario_carries_its_warned_spans() -> None:
    sc = load_scenario("team-wedge-10").replace(
        **{"leader": LEMNISCATE, "pattern.n": 8, "pattern.spacing": 0.58}
    )
    spans = sc.warned_spans()
    expected = warned_spans(sc.feasibility_warnings(), gap=1.0)
    assert spans == [[a, b] for a, b in expected] and len(spans) >= 2
    assert load_scenario("team-wedge-10").warned_spans() == []  # feasible
    assert load_scenario("paper-fig2").warned_spans() == []  # not a team


def test_a_shorter_run_keeps_the_spans_it_reached() -> None:
    sc = load_scenario("team-wedge-10").replace(
        **{"leader": LEMNISCATE, "pattern.n": 8, "pattern.spacing": 0.58}
    )
    (a, b), *_ = sc.warned_spans()
    assert clip_spans([[a, b], [b + 20.0, b + 25.0]], b - 1.0) == [[a, b - 1.0]]
    assert clip_spans([[a, b]], a - 0.5) == []
    from formation_mpc.scenarios.simulation import simulate

    res = simulate(sc, "mpc", duration=round(a + 1.0, 1))  # stops inside the first span
    assert res.warned_spans == [[a, pytest.approx(res.times[-1])]]
    assert compute_metrics(res)["recovery"]["spans"][0]["recovered"] is None
