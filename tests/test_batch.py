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
    return TeamMPC(
        _graph(), RobotSpec(), MPCSettings(), av, np.array([[3.0, 2.5, 0.3]]), workers=1
    )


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


def test_the_followers_of_a_kind_take_one_call_per_step(monkeypatch):
    team = _team()
    calls = []
    original = GaussNewtonSQP.solve_steps

    def counted(self, guesses, *args, **kw):
        calls.append(len(guesses))
        return original(self, guesses, *args, **kw)

    monkeypatch.setattr(GaussNewtonSQP, "solve_steps", counted)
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
