"""A two-distance link whose slot stops existing holds its side instead of chattering.

Reference robots ``a`` and ``b`` drive side by side at 0.2 m/s; the gap between them widens
from 0.8 m to 1.06 m, beyond the 1.0 m that the link's two 0.5 m distances can span, and
closes again. While no slot exists the two mirror-image slots have merged on the line
through ``a`` and ``b``.
"""

import numpy as np
import pytest

from formation_mpc.core.robot import RobotSpec, arc_step
from formation_mpc.formations import DistanceDistanceModel
from formation_mpc.leaders.base import LeaderTrack
from formation_mpc.mpc import FormationMPC, MPCSettings
from formation_mpc.results.chatter import chatter_steps

ROBOT = RobotSpec()
SPEED = 0.2


def _gap(t):
    return 0.8 + 0.26 * np.exp(-(((np.asarray(t) - 12.0) / 3.0) ** 2))


def _track(c, t):
    ts = c.preview_times(t)
    a = np.column_stack([SPEED * ts, _gap(ts) / 2, 0 * ts])
    b = np.column_stack([SPEED * ts, -_gap(ts) / 2, 0 * ts])
    inputs = np.tile([SPEED, 0.0, SPEED, 0.0], (len(ts), 1))
    return LeaderTrack(times=ts, poses=np.hstack([a, b]), inputs=inputs)


def _run(steps=130, qp="dense"):
    """The follower's signed offset along the drive (its hand point ahead of a-b: > 0)."""
    c = FormationMPC(
        DistanceDistanceModel(ROBOT.d, (0.5, 0.5)), ROBOT, MPCSettings(qp=qp), compile=False
    )
    pose = np.array([[-0.4, 0.0, 0.0]])  # its slot, 0.3 m behind the pair
    ahead, commands, times = [], [], []
    for k in range(steps):
        t = 0.2 * k
        u, _ = c.step_with_track(pose, _track(c, t))
        ahead.append(pose[0, 0] + ROBOT.d * np.cos(pose[0, 2]) - SPEED * t)
        commands.append(u[0])
        times.append(t)
        pose = arc_step(pose, u, 0.2)
    return np.array(times), np.array(ahead), np.array(commands)


@pytest.mark.parametrize("qp", ["dense", "structured"])
def test_the_follower_holds_its_side_where_no_slot_exists(qp):
    # Both forms of the QP carry the term (the structured one stage by stage).
    times, ahead, commands = _run(qp=qp)
    assert _gap(times).max() > 1.05  # the slot does stop existing
    # Always behind the pair (on its side), by the margin (5 cm, 1 mm for the soft term's
    # give) while no slot exists, and back at the slot (0.3 m behind, to 1 mm) at the end.
    margin = DistanceDistanceModel.side_margin
    assert np.all(ahead < 0)
    assert np.all(ahead[_gap(times) > 1.0] < -(margin - 1e-3))
    assert ahead[-1] == pytest.approx(-0.3, abs=1e-3)
    # No sustained oscillation of the commands (the measure of metrics.json).
    limits = {"v_max": ROBOT.v_max, "v_min": ROBOT.v_min, "w_max": ROBOT.w_max}
    assert not chatter_steps(commands, limits).any()


def test_without_the_side_term_it_sits_on_the_line_and_chatters(monkeypatch):
    # What the term is for: the distances alone leave the follower crossing the line.
    monkeypatch.setattr(DistanceDistanceModel, "side_margin", 0.0)
    _, ahead, commands = _run()
    crossings = np.count_nonzero(np.diff(np.sign(ahead)) != 0)
    assert crossings >= 2
    assert np.abs(np.diff(commands[:, 0])).max() > 0.4  # v jumps by half its range


def test_a_slot_nearer_the_line_than_the_margin_is_warned_of():
    from formation_mpc.formations.feasibility import check_feasibility
    from formation_mpc.formations.graph import FormationGraph
    from formation_mpc.formations.patterns import make_pattern
    from formation_mpc.leaders import Line

    # A diamond's back slot sits s / sqrt(2) - d behind the line through its left and right
    # robots' centres (the pattern needs s > 2 d): 0.145 - 0.1 = 0.045 m at s = 0.205 m,
    # within the 5 cm the link keeps.
    graph = FormationGraph(tuple(make_pattern("diamond", 3, 0.205, ROBOT.d)))
    warnings = [
        w
        for w in check_feasibility(graph, Line(heading=0.0, speed=0.3), ROBOT, 10.0)
        if w.kind == "near_line"
    ]
    assert [w.robot for w in warnings] == ["f3"]
    assert warnings[0].value == pytest.approx(0.205 / np.sqrt(2) - ROBOT.d, abs=1e-6)
    assert "keeps it 0.05 m off that line" in warnings[0].message
    # At s = 0.5 m it sits 0.25 m behind: nothing to warn of.
    graph = FormationGraph(tuple(make_pattern("diamond", 3, 0.5, ROBOT.d)))
    assert not [
        w
        for w in check_feasibility(graph, Line(heading=0.0, speed=0.3), ROBOT, 10.0)
        if w.kind == "near_line"
    ]


@pytest.mark.parametrize(
    ("gap", "distances", "gate"),
    [
        (0.80, (0.5, 0.5), 0.0),  # the slots well apart: the term is off
        (0.90, (0.5, 0.5), 0.0),  # 10 cm before the circles touch: still off
        (0.95, (0.5, 0.5), 0.5),  # ramping in
        (1.00, (0.5, 0.5), 1.0),  # touching
        (1.10, (0.5, 0.5), 1.0),  # no slot
        (0.60, (0.7, 0.2), 0.0),  # within |l_a - l_b| .. l_a + l_b
        (0.45, (0.7, 0.2), 1.0),  # one circle inside the other: no slot either
    ],
)
def test_the_side_term_acts_only_where_the_slots_merge(gap, distances, gate):
    import casadi as ca

    model = DistanceDistanceModel(ROBOT.d, distances)
    refs = ca.DM([0.0, 0.0, 0.3, 0.0, gap, -0.2])  # a's and b's poses; headings do not count
    value = float(model.side_gate(refs, ca.DM(distances)))
    assert value == pytest.approx(gate, abs=1e-12)


def _steady_track(c, t):
    """The pair 0.8 m apart, driving at 0.2 m/s: both slots exist, 0.3 m behind and ahead."""
    ts = c.preview_times(t)
    a = np.column_stack([SPEED * ts, 0 * ts + 0.4, 0 * ts])
    b = np.column_stack([SPEED * ts, 0 * ts - 0.4, 0 * ts])
    inputs = np.tile([SPEED, 0.0, SPEED, 0.0], (len(ts), 1))
    return LeaderTrack(times=ts, poses=np.hstack([a, b]), inputs=inputs)


@pytest.mark.parametrize("qp", ["dense", "structured"])
def test_a_follower_put_on_the_mirror_image_of_its_slot_returns_to_its_side(qp):
    # The two distances hold a follower at either slot. One that starts behind the pair
    # and is then put 0.3 m ahead of it (exactly at the mirror image: no distance error)
    # comes back behind, to its slot; one that starts ahead stays ahead.
    def run(start_ahead, moved_at):
        c = FormationMPC(
            DistanceDistanceModel(ROBOT.d, (0.5, 0.5)), ROBOT, MPCSettings(qp=qp), compile=False
        )
        x0 = 0.2 if start_ahead else -0.4  # centres with the hand point 0.3 m off the pair
        pose = np.array([[x0, 0.0, 0.0]])
        ahead = []
        for k in range(150):
            t = 0.2 * k
            if k == moved_at:
                pose = np.array([[SPEED * t + 0.2, 0.0, 0.0]])  # the mirror image
            u, _ = c.step_with_track(pose, _steady_track(c, t))
            pose = arc_step(pose, u, 0.2)
            ahead.append(pose[0, 0] + ROBOT.d * np.cos(pose[0, 2]) - SPEED * (t + 0.2))
        return np.array(ahead)

    moved = run(start_ahead=False, moved_at=10)
    assert moved[10] > 0.25  # it was put ahead
    assert moved[-1] == pytest.approx(-0.3, abs=1e-3)  # back at its slot behind, to 1 mm
    stays = run(start_ahead=True, moved_at=-1)
    assert stays[-1] == pytest.approx(0.3, abs=1e-3)


def _ahead_at_end(side, start_x, steps=100):
    """Where the hand point ends along the drive, against the pair (ahead of a-b: > 0)."""
    c = FormationMPC(
        DistanceDistanceModel(ROBOT.d, (0.5, 0.5)), ROBOT, MPCSettings(), compile=False, side=side
    )
    pose = np.array([[start_x, 0.0, 0.0]])
    for k in range(steps):
        u, _ = c.step_with_track(pose, _steady_track(c, 0.2 * k))
        pose = arc_step(pose, u, 0.2)
    return pose[0, 0] + ROBOT.d * np.cos(pose[0, 2]) - SPEED * 0.2 * steps


def test_a_given_side_brings_a_follower_started_at_the_mirror_image_to_its_slot():
    # a at y = +0.4, b at y = -0.4: the line a -> b points along -y, so "right" of it is
    # behind the pair. Started 0.2 m ahead of the pair (nearer the mirror image, 0.3 m
    # ahead), the follower told its side (-1, right) ends at its slot 0.3 m behind, to 1 mm;
    # told nothing (0) it keeps the side it started on, the mirror image.
    assert _ahead_at_end(-1, 0.1) == pytest.approx(-0.3, abs=1e-3)
    assert _ahead_at_end(0, 0.1) == pytest.approx(0.3, abs=1e-3)


def test_the_side_must_be_minus_one_zero_or_one():
    from formation_mpc.core.errors import ConfigurationError

    with pytest.raises(ConfigurationError, match="side"):
        FormationMPC(
            DistanceDistanceModel(ROBOT.d, (0.5, 0.5)), ROBOT, MPCSettings(), compile=False, side=2
        )


def test_slot_sides_are_those_of_the_slots_behind():
    from formation_mpc.formations.graph import FormationGraph
    from formation_mpc.formations.patterns import make_pattern, pattern_slots, slot_sides

    graph = FormationGraph(tuple(make_pattern("diamond", 6, 0.5, ROBOT.d)))
    sides = slot_sides(graph, ROBOT.d)
    assert set(sides) == {lk.follower for lk in graph.links if lk.kind == "l-l"} == {"f3", "f6"}
    slots = dict(zip(graph.names, pattern_slots(graph, (0.0, 0.0, 0.0), ROBOT.d), strict=True))
    for name, side in sides.items():
        a, b = (slots[r][:2] for r in graph.link(name).refs)
        hand = slots[name][:2] + np.array([ROBOT.d, 0.0])
        cross = (b - a)[0] * (hand - a)[1] - (b - a)[1] * (hand - a)[0]
        assert np.sign(cross) == side
        assert hand[0] < min(a[0], b[0])  # the slot behind its refs


def test_a_jittered_diamond_ends_in_the_slot_behind_not_its_mirror_image(tmp_path):
    # Jitter of 0.3 m starts f3 (the back robot) ahead of the line between f1 and f2 with
    # this seed; it used to keep that side and settle in the mirror image of its slot,
    # 0.3 m behind the leader in front of f1 and f2, "settled" by its two distances.
    from formation_mpc.scenarios import load_scenario
    from formation_mpc.scenarios.building import build_team_controller
    from formation_mpc.scenarios.simulation import simulate

    path = tmp_path / "jitter.yaml"
    path.write_text(
        "name: jitter\nmodel: team\nduration: 20\n"
        "robot: {d: 0.1, v_max: 0.8, w_max: pi/2}\n"
        "leader: {path: line, start: [0, 0], heading: 0, speed: 0.25}\n"
        "pattern: {type: diamond, n: 3, spacing: 0.6, start_offset: [-1, 0], jitter: 0.3, "
        "seed: 2}\nsafety_radius: 0.3\n"
        "mpc: {horizon: 2.0, step: 0.2, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8]}\n"
    )
    sc = load_scenario(path)
    f1, f2, f3 = sc.initial_poses[:3]
    assert f3[0] > min(f1[0], f2[0])  # f3 starts ahead of its refs' line
    res = simulate(sc, build_team_controller(sc))
    end = res.follower_poses[-1]
    lead = res.leader_poses[-1]
    # In the leader's frame (heading 0) the slot is 0.95 m behind it, on its axis; the mirror
    # image 0.3 m behind. 1 cm: the settling threshold of metrics.json is 2 cm.
    assert end[2, 0] - lead[0] == pytest.approx(-0.949, abs=0.01)
    assert end[2, 1] - lead[1] == pytest.approx(0.0, abs=0.01)


def test_refs_one_behind_the_other_leave_the_side_to_the_start(tmp_path):
    # The leader and a 1 m behind it: the two intersections of c's circles lie beside the
    # line, as far back as each other, so neither is "behind". c and e, started on either
    # side, keep their sides (not both pushed to the one the order of refs names, where they
    # met 0.011 m apart).
    from formation_mpc.formations.graph import FormationGraph, Link
    from formation_mpc.formations.patterns import slot_sides
    from formation_mpc.scenarios import load_scenario
    from formation_mpc.scenarios.building import build_team_controller
    from formation_mpc.scenarios.simulation import simulate

    graph = FormationGraph(
        (
            Link("a", ("leader",), "l-psi", (1.0, np.pi)),
            Link("c", ("leader", "a"), "l-l", (0.6, 0.6)),
            Link("e", ("a", "leader"), "l-l", (0.6, 0.6)),
        )
    )
    assert slot_sides(graph, ROBOT.d) == {}
    path = tmp_path / "column-refs.yaml"
    path.write_text(
        "name: column-refs\nmodel: team\nduration: 10\n"
        "robot: {d: 0.1, v_max: 0.8, w_max: pi/2}\n"
        "leader: {path: line, start: [0, 0], heading: 0, speed: 0.2}\n"
        "followers:\n"
        "  - {name: a, pose: [-1.1, 0, 0], leader: leader, l: 1.0, psi: pi}\n"
        "  - {name: c, pose: [-0.6, 0.5, 0], leaders: [leader, a], l: [0.6, 0.6]}\n"
        "  - {name: e, pose: [-0.6, -0.5, 0], leaders: [a, leader], l: [0.6, 0.6]}\n"
        "mpc: {horizon: 2.0, step: 0.2, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8]}\n"
    )
    sc = load_scenario(path)
    res = simulate(sc, build_team_controller(sc))
    c, e = (res.follower_names.index(n) for n in ("c", "e"))
    end = res.follower_poses[-1]
    # Each on its own side of the line (its centre ends 0.24 m off it), and never near the
    # other (the safety filter's 0.3 m is not asked for here: no safety_radius).
    assert end[c, 1] > 0.2 and end[e, 1] < -0.2
    gaps = np.linalg.norm(res.follower_poses[:, c, :2] - res.follower_poses[:, e, :2], axis=1)
    assert gaps.min() > 0.3


@pytest.mark.parametrize("side", [-1, 1])
def test_the_cost_is_continuous_in_the_pose_across_the_refs_line(side):
    # The term that brings a follower back from the other side ramps in, instant by
    # instant, past the line. A gate switched on for the whole horizon by the measured
    # pose alone, once that was 5 cm over, made the cost of one plan jump by about
    # 10 * 2 s * (0.1 m)^2 = 0.2 there, and a follower near it brake and drive on
    # alternate steps. Here the refs' slots exist (the side gate is 0), the plan is held
    # fixed, and the follower's hand point is moved across the line in 0.1 mm steps, from
    # 0.05 m on its own side to 0.15 m on the other.
    from formation_mpc.mpc.problem import MPCProblem

    problem = MPCProblem(
        DistanceDistanceModel(ROBOT.d, (0.5, 0.5)), ROBOT, MPCSettings(), compile=False
    )
    c = FormationMPC(problem.model, ROBOT, MPCSettings(), compile=False, problem=problem)
    track = _steady_track(c, 0.0)
    plan = np.tile([SPEED, 0.0], problem.N)
    # The hand point's offset along the drive: > 0 ahead of the pair, the held side's other.
    offsets = -side * np.arange(-0.05, 0.15, 1e-4)
    costs = []
    for h in offsets:
        pose = np.array([[h - ROBOT.d, 0.0, 0.0]])
        p = problem.pack(pose, track.poses, track.inputs, side_start=float(side))
        costs.append(problem.cost(plan, p))
    jumps = np.abs(np.diff(costs))
    # No step of the cost above 5e-3 per 0.1 mm (a slope of 50 per metre): the steepest,
    # where the ramp reaches 1 at 0.1 m over, measured 1.5e-3; the old gate's step, 0.197
    # at 0.05 m, fails it 40 times over.
    assert jumps.max() < 5e-3
    # And the term acts: on the other side the cost rises well above that on its own.
    assert costs[-1] > costs[0] + 0.1


def test_a_back_robot_that_its_refs_line_sweeps_across_does_not_chatter(tmp_path):
    # A diamond of three drawn at random (benchmarks/team_chatter_study.py, --random 24
    # --seed 1, its seventh team), started 1 m behind its slots: the back robot f3, catching
    # up, drove across its refs' line while that line moved on. Near 5 cm over, the old
    # gate switched on and off from step to step, and f3's speed went 0.8, 0, 0.8, 0.54 m/s
    # at 16.2 to 16.6 s (3 chatter steps in the 60 s run; 6 a minute in these 30 s, with
    # the two obstacles that come later left out). Now none.
    from formation_mpc.results.metrics import compute_metrics
    from formation_mpc.scenarios import load_scenario
    from formation_mpc.scenarios.building import build_team_controller
    from formation_mpc.scenarios.simulation import simulate

    path = tmp_path / "diamond.yaml"
    path.write_text(
        "name: diamond\nmodel: team\nduration: 30\n"
        "robot: {d: 0.1, v_max: 0.8, w_max: pi/2}\n"
        "leader: {path: sinusoid, x0: -5.0, amplitude: 1.0, wavenumber: 0.4, speed: 0.25}\n"
        "pattern: {type: diamond, n: 3, spacing: 0.51, start_offset: [-1.01, -0.23]}\n"
        "safety_radius: 0.3\nobstacles:\n"
        "  - {center: [-1.95, -0.83], radius: 0.29}\n"
        "  - {center: [0.54, -0.61], radius: 0.3}\n"
        "mpc: {horizon: 2.0, step: 0.2, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8]}\n"
    )
    sc = load_scenario(path)
    res = simulate(sc, build_team_controller(sc))
    metrics = compute_metrics(res)
    assert metrics["chatter"]["f3"] == 0.0
