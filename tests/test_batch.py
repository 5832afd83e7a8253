"""Several controllers stepped in one mapped call give what their steps one by one give."""

import numpy as np
import pytest

import formation_mpc.control.team as team_module
from formation_mpc.control.team import TeamMPC
from formation_mpc.core.errors import ConfigurationError
from formation_mpc.core.robot import RobotSpec, arc_step
from formation_mpc.formations.graph import FormationGraph, Link
from formation_mpc.leaders import Circle
from formation_mpc.mpc import Avoidance, MPCSettings
from formation_mpc.mpc.batch import step_many
from formation_mpc.mpc.sqp import GaussNewtonSQP


def _graph():
    """Five l-psi followers in a wedge and two l-l followers: two kinds, each shared."""
    links = [
        Link("a", ("leader",), "l-psi", (0.5, 3 * np.pi / 4)),
        Link("b", ("leader",), "l-psi", (0.5, -3 * np.pi / 4)),
        Link("c", ("a",), "l-psi", (0.5, 3 * np.pi / 4)),
        Link("d", ("b",), "l-psi", (0.5, -3 * np.pi / 4)),
        Link("e", ("c", "d"), "l-l", (0.9, 0.9)),
        Link("f", ("a", "b"), "l-l", (0.6, 0.6)),
        Link("g", ("e",), "l-psi", (0.4, np.pi)),
    ]
    return FormationGraph(tuple(links))


INITIAL = np.array(
    [
        [3.6, -0.4, 1.5],
        [4.4, -0.4, 1.6],
        [3.3, -0.9, 1.5],
        [4.7, -0.8, 1.6],
        [4.0, -1.2, 1.57],
        [4.0, -0.7, 1.57],
        [4.05, -1.6, 1.57],
    ]
)


def _team():
    av = Avoidance(safety_radius=0.3, n_neighbors=3, n_obstacles=1)
    return TeamMPC(_graph(), RobotSpec(), MPCSettings(), av, np.array([[3.0, 2.5, 0.3]]), workers=1)


def _one_by_one(controllers, poses, tracks, neighbors=None, obstacles=None):
    """step_many's contract, the plain way: each controller's own step_with_track."""
    neighbors = [None] * len(controllers) if neighbors is None else neighbors
    return [
        c.step_with_track(x, tr, neighbors=nb, obstacles=obstacles)
        for c, x, tr, nb in zip(controllers, poses, tracks, neighbors, strict=True)
    ]


def _run(team, steps=10, nan_at=None):
    """Every follower's command, cost, plan, status, certificate and next guess per step."""
    leader = Circle(radius=4.0, rate=0.1)
    poses = INITIAL.copy()
    out = []
    for k in range(steps):
        measured = poses.copy()
        if nan_at is not None and k == nan_at:
            measured[2, 0] = np.nan  # one follower's measurement fails for a step
        u, info = team.step(0.2 * k, measured, leader)
        rows = []
        for n in team.names:
            i = info.per_robot[n]
            rows.append(
                (
                    i.cost,
                    i.plan.copy(),
                    i.iterations,
                    i.status,
                    i.fallback,
                    i.extra["warm_start"],
                    i.certificate.as_row(),
                    team.controllers[n].guess,
                )
            )
        out.append((u.copy(), rows))
        poses = arc_step(poses, np.nan_to_num(u), 0.2)
    return out


def _assert_same(a, b):
    for (ua, ra), (ub, rb) in zip(a, b, strict=True):
        assert np.array_equal(ua, ub)
        for x, y in zip(ra, rb, strict=True):
            assert np.array_equal(x[0], y[0], equal_nan=True)  # cost
            assert np.array_equal(x[1], y[1], equal_nan=True)  # plan
            assert x[2:6] == y[2:6]
            assert x[6].keys() == y[6].keys()  # the certificate, NaN where undefined
            for key, value in x[6].items():
                assert value == y[6][key] or (value != value and y[6][key] != y[6][key])
            assert np.array_equal(x[7], y[7], equal_nan=True)  # next guess


@pytest.mark.parametrize("nan_at", [None, 4])
def test_a_team_s_mapped_steps_are_its_steps_one_by_one(monkeypatch, nan_at):
    mapped = _run(_team(), nan_at=nan_at)
    monkeypatch.setattr(team_module, "step_many", _one_by_one)
    plain = _run(_team(), nan_at=nan_at)
    _assert_same(mapped, plain)
    if nan_at is not None:  # the follower whose measurement failed took a fallback
        assert mapped[nan_at][1][2][4] != ""


def test_a_mapped_call_that_raises_leaves_each_step_to_itself(monkeypatch):
    plain = _run(_team(), steps=4)
    calls = []

    def failing(self, *args, **kw):
        calls.append(len(args[0]))
        raise RuntimeError("a QP solver failed")

    monkeypatch.setattr(GaussNewtonSQP, "solve_steps", failing)
    _assert_same(_run(_team(), steps=4), plain)
    assert calls and all(m >= 2 for m in calls)  # the map was tried, with both kinds


def _count_mapped_calls(monkeypatch):
    """The number of controllers in each mapped call from now on (a list that grows)."""
    calls = []
    original = GaussNewtonSQP.solve_steps

    def counted(self, guesses, *args, **kw):
        calls.append(len(guesses))
        return original(self, guesses, *args, **kw)

    monkeypatch.setattr(GaussNewtonSQP, "solve_steps", counted)
    return calls


def test_the_followers_of_a_kind_take_one_call_per_step(monkeypatch):
    team = _team()
    calls = _count_mapped_calls(monkeypatch)
    team.step(0.0, INITIAL, Circle(radius=4.0, rate=0.1))
    assert sorted(calls) == [2, 5]  # l-l: e, f; l-psi: a, b, c, d, g


def test_step_many_refuses_mismatched_lists_and_repeats():
    team = _team()
    a = team.controllers["a"]
    track = Circle(radius=4.0, rate=0.1).sample(a.preview_times(0.0))
    with pytest.raises(ConfigurationError, match="one of each per controller"):
        step_many([a], [INITIAL[:1], INITIAL[1:2]], [track])
    with pytest.raises(ConfigurationError, match="more than once"):
        step_many([a, a], [INITIAL[:1]] * 2, [track] * 2)


def _controllers(kind):
    """Controllers of one model that step_many may group, with what may differ in a group."""
    import dataclasses

    from formation_mpc.control.solvers import follower_solver
    from formation_mpc.formations import DistanceDistanceModel, LPsiModel
    from formation_mpc.mpc import FormationMPC, MPCProblem

    robot = RobotSpec()
    if kind == "l-l":
        settings, model = MPCSettings(), lambda: DistanceDistanceModel(robot.d, (0.9, 0.9))
    else:
        settings = {
            "l-psi": MPCSettings(),
            "no-region": MPCSettings(terminal_region=False),
            "structured": MPCSettings(qp="structured", horizon=3.0),
        }[kind]
        model = lambda: LPsiModel(robot.d, (0.5, 3 * np.pi / 4))  # noqa: E731
    prob = MPCProblem(model(), robot, settings, compile=False)
    shared: dict = {}
    out = [
        FormationMPC(
            model(),
            robot,
            settings,
            solver=follower_solver(prob, shared),
            problem=prob,
            guess_law=law,
        )
        for law in ("paper", "feedforward", "paper")
    ]
    # Two controllers given one solver object, one with other gains and first guesses (so
    # a problem of its own settings).
    one = GaussNewtonSQP(prob)
    other = dataclasses.replace(settings, K=(0.5, 0.9), warm_start="paper")
    out += [FormationMPC(model(), robot, other, solver=one, compile=False)]
    out += [FormationMPC(model(), robot, settings, solver=one, problem=prob)]
    # And one that takes the roll-out whenever it is better (the teams' start_factor).
    eager = dataclasses.replace(settings, start_factor=1.0)
    out += [FormationMPC(model(), robot, eager, solver=one, compile=False)]
    # A time budget: the step by parts.
    budget = dataclasses.replace(settings, max_solve_time=0.5)
    out += [FormationMPC(model(), robot, budget, compile=False)]
    return out


def _state(c, u, i):
    r = c.last_result
    return [
        u,
        i.cost,
        i.plan,
        i.iterations,
        i.status,
        i.fallback,
        i.extra["warm_start"],
        i.certificate.as_row(),
        i.terminal_ok,
        i.predicted_poses,
        i.predicted_errors,
        c.guess,
        c.published,
        c.last_plan,
        None if r is None else (r.u, r.h, r.history),
    ]


def _equal(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray | float) or isinstance(b, np.ndarray | float):
        return np.shape(a) == np.shape(b) and np.array_equal(a, b, equal_nan=True)
    return a == b


@pytest.mark.parametrize("kind", ["l-psi", "no-region", "structured", "l-l"])
def test_step_many_is_each_step_by_itself_whatever_the_controllers_differ_in(kind, monkeypatch):
    from formation_mpc.leaders.base import LeaderTrack

    mapped, plain = _controllers(kind), _controllers(kind)
    leader = Circle(radius=4.0, rate=0.1)
    calls = _count_mapped_calls(monkeypatch)
    nf = mapped[0].model.n_followers
    poses = [np.tile([3.6 + 0.2 * k, -0.4 - 0.1 * k, 1.5], (nf, 1)) for k in range(len(mapped))]
    for j in range(len(poses)):
        poses[j][:, 1] -= 0.5 * np.arange(nf)
    for step in range(8):
        t = 0.2 * step
        measured = [x.copy() for x in poses]
        if step == 2:
            measured[1][0, 0] = np.nan  # not finite: by itself, a fallback
        if step == 4:
            measured[0][0, 0] = 1e200  # a QP fails inside the mapped call: all by themselves
        tracks = []
        for c in mapped:
            first = leader.sample(c.preview_times(t))
            if c.model.n_refs == 1:
                tracks.append(first)
            else:  # the second reference robot behind the leader's path
                second = leader.sample(c.preview_times(t - 1.0))
                tracks.append(
                    LeaderTrack(
                        times=first.times,
                        poses=np.hstack([first.poses, second.poses]),
                        inputs=np.hstack([first.inputs, second.inputs]),
                    )
                )
        got = step_many(mapped, measured, tracks)
        want = [c.step_with_track(x, tr) for c, x, tr in zip(plain, measured, tracks, strict=True)]
        for c_m, c_p, (u_m, i_m), (u_p, i_p) in zip(mapped, plain, got, want, strict=True):
            assert _equal(_state(c_m, u_m, i_m), _state(c_p, u_p, i_p))
        poses = [arc_step(x, np.nan_to_num(u), 0.2) for x, (u, _) in zip(poses, got, strict=True)]
    # Two mapped calls a step: the three followers sharing a fused step, and the three
    # sharing a solver; at step 2 the one whose measurement is not finite stepped by itself
    # (a call of 2). The controller with a budget never joined one.
    assert calls == [3, 3] * 2 + [2, 3] + [3, 3] * 5


def test_a_qp_solver_that_keeps_state_is_not_mapped(monkeypatch):
    from formation_mpc.formations import LPsiModel
    from formation_mpc.mpc import FormationMPC, MPCProblem

    robot, settings = RobotSpec(), MPCSettings()
    model = LPsiModel(robot.d, (0.5, 3 * np.pi / 4))
    prob = MPCProblem(model, robot, settings, compile=False)
    one = GaussNewtonSQP(prob, qp_solver="qpoases")  # qpOASES warm-starts from its last QP
    cs = [FormationMPC(model, robot, settings, solver=one, problem=prob) for _ in range(3)]

    def refused(self, *args, **kw):
        raise AssertionError("mapped a QP solver that keeps state")

    monkeypatch.setattr(GaussNewtonSQP, "solve_steps", refused)
    track = Circle(radius=4.0, rate=0.1).sample(cs[0].preview_times(0.0))
    out = step_many(cs, [np.array([[3.6, -0.4, 1.5]])] * 3, [track] * 3)
    assert all(np.isfinite(u).all() for u, _ in out)
