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
    e = _errors(t, [(4.0, 12.0), (15.0, 21.0)])
    (x,) = recovery(t, e, THR, [(5.0, 10.0)])
    assert x["back_at"] == 21.0 and x["recovered"] is True
    # ... unless the next span starts first: then inside up to it is back
    x, _ = recovery(t, e, THR, [(5.0, 10.0), (15.0, 20.0)])
    assert x["back_at"] == 12.0 and x["after"] == pytest.approx(2.0)
    # ... even for a single sample just before it (the hold ends where the next span begins)
    e = _errors(t, [(4.0, 19.8)])
    x, _ = recovery(t, e, THR, [(5.0, 10.0), (20.0, 25.0)])
    assert x["back_at"] == 19.8 and x["recovered"] is True


def test_never_back_and_a_span_to_the_end() -> None:
    t = np.round(np.arange(0.0, 40.0 + 1e-9, 0.2), 9)
    e = _errors(t, [(3.0, 41.0)])
    never, to_end = recovery(t, e, THR, [(5.0, 10.0), (30.0, 40.0)])
    assert never["back_at"] is None and never["recovered"] is False  # 20 s to the next span
    assert to_end["recovered"] is None and to_end["reason"] == "to the end"
    assert recovery_summary([to_end])["recovered"] is None


def test_the_end_of_the_run_does_not_cut_the_hold_short() -> None:
    t = np.round(np.arange(0.0, 60.0 + 1e-9, 0.2), 9)
    # inside again only at the last sample: not back, and 50 s was room enough to see it
    (x,) = recovery(t, _errors(t, [(2.0, 59.9)]), THR, [(5.0, 10.0)])
    assert x["back_at"] is None and x["after"] is None and x["recovered"] is False
    # back 3 s after the span, 2 s before the run's end: no 10 s hold fits, too soon to say
    t = np.round(np.arange(0.0, 40.0 + 1e-9, 0.2), 9)
    (x,) = recovery(t, _errors(t, [(30.0, 38.0)]), THR, [(30.0, 35.0)])
    assert x["back_at"] is None and x["recovered"] is None and x["reason"] == "too short"


def test_spans_the_run_cannot_judge() -> None:
    t = np.round(np.arange(0.0, 40.0 + 1e-9, 0.2), 9)
    # not back, and the run ends 5 s after the span
    (x,) = recovery(t, _errors(t, [(30.0, 41.0)]), THR, [(30.0, 35.0)])
    assert x["back_at"] is None and x["recovered"] is None and x["reason"] == "too short"
    # not back before a next span that starts 5 s after
    x, y = recovery(t, _errors(t, [(2.0, 22.0)]), THR, [(5.0, 10.0), (15.0, 18.0)])
    assert x["recovered"] is None and x["reason"] == "too short"
    assert y["back_at"] == 22.0 and y["recovered"] is True  # 4 s after 18 s, held to 32 s
    # warned while still closing on the slots from the start: judged by settling instead
    (z,) = recovery(t, _errors(t, [(0.0, 20.0)]), THR, [(0.05, 3.0)])
    assert z["recovered"] is None and z["reason"] == "approach"
    summary = recovery_summary([x, y, z])
    assert summary["judged"] == 1 and summary["recovered"] is True
    assert summary["worst_after"] == pytest.approx(4.0)


def test_clipped_spans_keep_only_what_began_before_the_end() -> None:
    assert clip_spans([[5.0, 10.0], [20.0, 25.0]], 20.0) == [[5.0, 10.0]]
    assert clip_spans([[5.0, 10.0], [18.0, 25.0]], 20.0) == [[5.0, 10.0], [18.0, 20.0]]
    t = np.round(np.arange(0.0, 20.0 + 1e-9, 0.2), 9)
    e = _errors(t, [(4.0, 12.0)])
    # a span at the very end must not make the one before it "not last"
    alone = recovery(t, e, THR, clip_spans([[5.0, 10.0]], 20.0))
    assert recovery(t, e, THR, clip_spans([[5.0, 10.0], [20.0, 25.0]], 20.0)) == alone
    assert alone[0]["recovered"] is None  # back at 12 s, but a 10 s hold does not fit


def _result(
    warned: list[list[float]], outside: list[tuple[float, float]], duration: float = 60.0
) -> SimResult:
    t = np.round(np.arange(0.0, duration + 1e-9, 0.2), 9)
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
    assert "not recovered within 15 s after the one warned span judged;" in w["message"]
    assert "back 20.0 s after it" in w["message"]
    write_run(late, tmp_path)
    assert load_result(tmp_path).warned_spans == [[5.0, 10.0]]
    assert json.loads((tmp_path / "metrics.json").read_text())["run"]["warned_spans"] == [
        [5.0, 10.0]
    ]

    soon = compute_metrics(_result([[5.0, 10.0]], [(4.0, 16.0)]))
    assert soon["recovery"]["recovered"] is True
    assert not [w for w in soon["warnings"] if w["kind"] == "not_recovered"]
    assert "back within 15 s after 1 warned span (6.0 s)" in summary_line(soon)
    assert not soon["warnings"]
    assert compute_metrics(_result([], [(4.0, 16.0)]))["recovery"] is None


def test_summary_line_names_the_worst_chatter_up_to_the_warning() -> None:
    res = _result([], [], duration=180.0)
    res.commands[10:13, 0, 0] = [0.8, 0.0, 0.8]  # steps 10 to 12 reverse: 1 a minute
    line = summary_line(compute_metrics(res))
    assert "chatter 1.0 steps/min (j)" in line and "WARNING" not in line
    res.commands[50:53, 0, 0] = [0.8, 0.0, 0.8]  # 2 a minute: the warning says it, once
    line = summary_line(compute_metrics(res))
    assert "chatter 2.0" not in line and "WARNING commands chatter" in line
    assert "j 2.0" in line
    assert "chatter 0" in summary_line(compute_metrics(_result([], [])))


def test_a_team_scenario_carries_its_warned_spans() -> None:
    sc = load_scenario("team-wedge-10").replace(
        **{"leader": LEMNISCATE, "pattern.n": 8, "pattern.spacing": 0.58}
    )
    spans = sc.warned_spans()
    # the last robot's two backward stretches (see the first test), within the run
    back = [w for w in sc.feasibility_warnings() if w.kind == "backwards"]
    assert len(spans) == 2 and len(back) == 1
    for (a, b), (wa, wb) in zip(spans, back[0].spans, strict=True):
        assert a <= wa and wb <= b  # merged spans cover every warning's own
    assert 0.0 <= spans[0][0] < spans[0][1] < spans[1][0] < spans[1][1] <= sc.duration
    assert all(x == round(x, 9) for span in spans for x in span)
    assert sc.warned_spans(duration=spans[1][0] - 1.0) == [spans[0]]  # a shorter check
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


def test_an_older_results_folder_without_spans_loads(tmp_path) -> None:
    write_run(_result([[5.0, 10.0]], [(4.0, 30.0)]), tmp_path)
    path = tmp_path / "metrics.json"
    doc = json.loads(path.read_text())
    del doc["run"]["warned_spans"]  # written before runs kept their spans
    path.write_text(json.dumps(doc))
    old = load_result(tmp_path)
    assert old.warned_spans == []
    m = compute_metrics(old)
    assert m["recovery"] is None
    assert "recovery" not in summary_line(m) and "warned span" not in summary_line(m)


def test_the_rule_at_its_boundaries() -> None:
    t = np.round(np.arange(0.0, 60.0 + 1e-9, 0.2), 9)
    # back exactly 15 s after the span's end is in time
    (x,) = recovery(t, _errors(t, [(4.0, 25.0)]), THR, [(5.0, 10.0)])
    assert x["after"] == pytest.approx(15.0) and x["recovered"] is True
    (x,) = recovery(t, _errors(t, [(4.0, 25.2)]), THR, [(5.0, 10.0)])
    assert x["recovered"] is False
    # a last span 20 s before the run's end, not back: a hold begun in time might not fit
    (x,) = recovery(t, _errors(t, [(4.0, 61.0)]), THR, [(30.0, 40.0)])
    assert x["recovered"] is None and x["reason"] == "too short"
    # 25 s is room enough to tell
    (x,) = recovery(t, _errors(t, [(4.0, 61.0)]), THR, [(30.0, 35.0)])
    assert x["recovered"] is False
    # never inside at all is not an approach: it is not back
    (x,) = recovery(t, _errors(t, [(0.0, 61.0)]), THR, [(5.0, 10.0)])
    assert x["recovered"] is False
    # spans out of order or overlapping are put in order and merged first
    e = _errors(t, [(4.0, 24.0)])
    merged = recovery(t, e, THR, [(5.0, 14.0)])
    assert recovery(t, e, THR, [(9.0, 14.0), (5.0, 10.0)]) == merged
    assert merged[0]["back_at"] == 24.0
    # a judged span never back leaves no "worst" return time
    never, back = recovery(
        t, _errors(t, [(4.0, 30.0), (30.0, 33.0)]), THR, [(5.0, 10.0), (31.0, 32.0)]
    )
    assert never["recovered"] is False and back["recovered"] is True
    assert recovery_summary([never, back])["worst_after"] is None


def test_a_follower_off_at_the_end_is_not_settled_warned_or_not() -> None:
    def warned_kinds(warned, outside):
        return [w["kind"] for w in compute_metrics(_result(warned, outside))["warnings"]]

    # back after the span, then off again for good at 30 s, with no warning there
    assert "not_settled" in warned_kinds([[5.0, 10.0]], [(4.0, 16.0), (30.0, 61.0)])
    # off at the end, 10 s after a span: the recovery cannot tell, the settling can
    late = warned_kinds([[5.0, 10.0], [45.0, 50.0]], [(4.0, 16.0), (45.0, 61.0)])
    assert "not_settled" in late and "not_recovered" not in late
    # back in time and settled: neither
    assert warned_kinds([[5.0, 10.0]], [(4.0, 16.0)]) == []


def test_the_summary_line_says_what_was_not_judged() -> None:
    m = compute_metrics(_result([[5.0, 10.0], [52.0, 56.0]], [(4.0, 16.0), (52.0, 61.0)]))
    assert "back within 15 s after 1 of 2 warned spans (6.0 s); 1 not judged: too short" in (
        summary_line(m)
    )
    m = compute_metrics(_result([[0.0, 2.0]], [(0.0, 20.0)]))
    assert "recovery not judged: 1 warned span, approach" in summary_line(m)


def test_a_run_longer_than_its_scenario_is_checked_over_its_own_time() -> None:
    from formation_mpc.scenarios.simulation import simulate

    sc = load_scenario("team-wedge-10").replace(
        **{"leader": LEMNISCATE, "pattern.n": 8, "pattern.spacing": 0.58, "duration": 10.0}
    )
    assert sc.warned_spans() == []  # the first backward stretch starts at 15.6 s
    res = simulate(sc, "mpc", duration=18.0)
    assert res.warned_spans and res.warned_spans[0][0] == pytest.approx(15.6)
    assert res.warned_spans[0][1] == pytest.approx(18.0)  # cut at the run's end
