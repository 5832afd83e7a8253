"""Faults forced on the controller: every command stays finite and in U, fallbacks recorded."""

import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formation_mpc.control import FeedbackLinearization
from formation_mpc.core.errors import ConfigurationError
from formation_mpc.core.robot import RobotSpec, arc_step
from formation_mpc.formations import LLModel, LPsiModel
from formation_mpc.leaders import Circle
from formation_mpc.mpc import FormationMPC, MPCSettings
from formation_mpc.results.metrics import compute_metrics
from formation_mpc.sim import closed_loop

ROBOT = RobotSpec()
LEADER = Circle(radius=0.8, rate=0.5)
START = np.array([[1.0, -0.8, np.pi / 2]])


def controller(**kw):
    return FormationMPC(LPsiModel(0.1, [0.5, np.pi]), ROBOT, MPCSettings(**kw))


class Faulty:
    """Wraps the real solver; from call number `after` on, misbehaves as told."""

    def __init__(self, inner, mode, after=1):
        self.inner, self.mode, self.after, self.calls = inner, mode, after, 0

    def solve(self, u0, p, max_iterations, time_budget=None):
        self.calls += 1
        res = self.inner.solve(u0, p, max_iterations, time_budget)
        if self.calls <= self.after:
            return res
        if self.mode == "raise":
            raise RuntimeError("optimizer crashed")
        if self.mode == "nan":
            res.u = np.full_like(res.u, np.nan)
            res.cost = float("nan")
            return res
        if self.mode == "slow":
            time.sleep(0.02)
            res.solve_time = 0.02
            return res
        if self.mode == "leave_region":
            # A plan that drives straight at full speed: its terminal state is far outside.
            res.u = np.tile([0.8, 0.0], len(res.u) // 2)
            res.h = np.array([1.0, 0.0, 0.0])
            return res
        raise AssertionError(self.mode)


def run_steps(ctrl, n=3, poses=START):
    """A short closed loop (exact plant), checking every command."""
    out = []
    for k in range(n):
        u, info = ctrl.step(0.2 * k, poses, LEADER)
        assert np.all(np.isfinite(u)) and ROBOT.contains(u)
        out.append(info)
        poses = arc_step(poses, u, 0.2)
    return out


@pytest.mark.parametrize(("mode", "budget"), [("raise", None), ("nan", None), ("slow", 0.01)])
def test_fault_after_a_good_step_uses_previous_plan(mode, budget):
    ctrl = controller(max_solve_time=budget)
    ctrl.solver = Faulty(ctrl.solver, mode, after=1)
    infos = run_steps(ctrl, 3)
    assert infos[0].fallback == ""
    assert [i.fallback for i in infos[1:]] == ["previous_plan", "previous_plan"]
    # The fallback applies the first interval of the constructed plan (eq. 13).
    assert np.allclose(infos[1].plan[:-1], infos[0].plan[1:])


def test_fault_at_the_first_step_stops():
    # No previous plan: the terminal controller never drives a robot, so the robot stops.
    ctrl = controller()
    ctrl.solver = Faulty(ctrl.solver, "raise", after=0)
    u, info = ctrl.step(0.0, START, LEADER)
    assert info.fallback == "stop"
    assert "solver raised RuntimeError" in info.status
    assert np.array_equal(u, [[0.0, 0.0]])


@pytest.mark.parametrize("mode", ["raise", "lost_pose"])
def test_previous_plan_serves_n_minus_1_steps_then_stop(mode):
    # After j fallbacks in a row the previous plan starts with interval j + 1 of the last
    # optimised plan; from j = N - 1 on it would hold only the terminal law's intervals.
    ctrl = controller()
    N = ctrl.problem.N
    poses = np.array([[-2.0, 2.0, 0.0]])  # far off: the last optimised plan drives at speed
    u, info = ctrl.step(0.0, poses, LEADER)
    assert info.fallback == ""
    optimised = info.plan.copy()
    if mode == "raise":
        ctrl.solver = Faulty(ctrl.solver, "raise", after=0)
    fallbacks, sent = [], []
    for k in range(1, N + 3):
        poses = arc_step(poses, u, 0.2)
        measured = np.full((1, 3), np.nan) if mode == "lost_pose" else poses
        u, info = ctrl.step(0.2 * k, measured, LEADER)
        fallbacks.append(info.fallback)
        sent.append(u.copy())
    assert fallbacks == ["previous_plan"] * (N - 1) + ["stop"] * 3
    for j in range(1, N):  # the j-th fallback applies interval j of the optimised plan
        assert np.allclose(sent[j - 1], optimised[j])
    assert np.any(sent[N - 2] != 0.0)  # still driving on the plan, then stopped
    assert all(np.array_equal(s, [[0.0, 0.0]]) for s in sent[N - 1 :])


def test_a_good_step_renews_the_previous_plan():
    # Fallbacks in a row are counted from the last optimised plan: one good step in between
    # gives the previous plan its N - 1 steps again.
    ctrl = controller()
    ctrl.step(0.0, START, LEADER)
    faulty = Faulty(ctrl.solver, "raise", after=0)
    good = ctrl.solver
    pattern = ["raise"] * (ctrl.problem.N - 2) + ["good"] + ["raise"] * (ctrl.problem.N - 1)
    out = []
    for k, what in enumerate(pattern, start=1):
        ctrl.solver = faulty if what == "raise" else good
        _, info = ctrl.step(0.2 * k, START, LEADER)
        out.append(info.fallback)
    assert "stop" not in out
    assert out.count("previous_plan") == len(pattern) - 1


def test_real_time_budget_too_small():
    ctrl = controller(max_solve_time=1e-7)
    infos = run_steps(ctrl, 3)
    assert all(i.iterations == 0 for i in infos)
    assert all("time_budget" in i.status for i in infos)
    assert [i.fallback for i in infos] == ["stop"] * 3  # no plan was ever optimised


def test_plan_leaving_the_region_is_replaced_by_the_constructed_plan():
    # The paper's terminal law gives u = 0 at z = 0, so the constructed plan of eq. 13
    # usually leaves the terminal region once the formation holds (see README). To exercise
    # the rule, hand the controller a guess that keeps the region (the solved plan itself)
    # and a solver whose plan leaves it.
    ctrl = controller()
    poses = START
    for k in range(20):
        u, _ = ctrl.step(0.2 * k, poses, LEADER)
        poses = arc_step(poses, u, 0.2)
    t = 20 * 0.2
    tr = LEADER.sample(ctrl.preview_times(t))
    p = ctrl.problem.pack(poses, tr.poses, tr.inputs)
    good = ctrl.solver.solve(ctrl._guess, p, 50)
    assert np.all(good.h <= 1e-6)
    ctrl._guess = good.u.copy()
    ctrl.solver = Faulty(ctrl.solver, "leave_region", after=0)
    u, info = ctrl.step(t, poses, LEADER)
    assert info.fallback == "previous_plan"
    assert info.status.startswith("terminal_region")
    assert info.terminal_ok
    assert np.allclose(u, good.u[:2])


def test_unreachable_region_keeps_best_effort_plan():
    # 10 m away: no plan of 2 s at 0.8 m/s reaches the region; nothing to fall back to that
    # keeps it either, so the optimizer's plan is applied and terminal_ok reports the miss.
    far = np.array([[10.0, -10.0, 0.0]])
    infos = run_steps(controller(), 3, far)
    assert not any(i.terminal_ok for i in infos)
    assert all(i.fallback == "" for i in infos[1:])


@pytest.mark.parametrize("sep", [1e-3, 1e-9, 0.0])
def test_tiny_separation_never_gives_nan(sep):
    lp = LEADER.state(0.0).pose
    hand = lp[:2] + sep * np.array([1.0, 0.0])
    for model in (
        LPsiModel(0.1, [0.5, np.pi]),
        LLModel(0.1, [0.5, 3 * np.pi / 4, 0.5, 0.5 * np.sqrt(2)]),
    ):
        poses = np.array([[hand[0] - 0.1, hand[1], 0.0], [0.3, -0.9, 1.0]])[: model.n_followers]
        ctrl = FormationMPC(
            model, ROBOT, MPCSettings(P=(0.5,) * model.nz, S=(1.0,) * model.nz, K=(0.8,) * model.nz)
        )
        for k in range(3):
            u, info = ctrl.step(0.2 * k, poses, LEADER)
            assert np.all(np.isfinite(u)) and ROBOT.contains(u)
            assert np.all(np.isfinite(ctrl.guess))
            assert np.all(np.isfinite(info.predicted_poses))


def test_non_finite_measurement():
    ctrl = controller()
    run_steps(ctrl, 1)
    u, info = ctrl.step(0.2, np.array([[np.nan, 0.0, 0.0]]), LEADER)
    assert ROBOT.contains(u)
    assert info.fallback == "previous_plan"
    assert info.status.startswith("non_finite_input")


def test_fallbacks_are_counted_in_metrics():
    ctrl = controller()
    ctrl.solver = Faulty(ctrl.solver, "raise", after=5)
    res = closed_loop(
        model=ctrl.model,
        robot=ROBOT,
        leader=LEADER,
        initial_poses=START,
        duration=2.0,
        step=0.2,
        controller=ctrl,
        stage_weights=[0.5, 0.5],
    )
    m = compute_metrics(res)
    assert m["fallbacks"] == {"previous_plan": 5}
    assert res.status == "completed"


@given(
    x=st.floats(-3, 3),
    y=st.floats(-3, 3),
    th=st.floats(-10, 10),
    t=st.floats(0, 30),
    n=st.sampled_from([2, 5, 10]),
    step=st.sampled_from([0.1, 0.2, 0.5]),
    it=st.integers(1, 8),
    region=st.booleans(),
    v_max=st.floats(0.05, 2.0),
    w_max=st.floats(0.05, 4.0),
    d=st.floats(0.01, 0.5),
    p=st.floats(0.01, 1.0),
    ratio=st.floats(1.0, 10.0),
)
@settings(max_examples=30, deadline=None)
def test_commands_in_U_for_random_states_and_settings(
    x, y, th, t, n, step, it, region, v_max, w_max, d, p, ratio
):
    robot = RobotSpec(d=d, v_max=v_max, w_max=w_max)
    # S*K = ratio * P keeps the stability condition P <= S K.
    s = MPCSettings(
        horizon=n * step,
        step=step,
        max_iterations=it,
        P=(p, p),
        S=(1.0, 1.0),
        K=(ratio * p, ratio * p),
        terminal_region=region,
    )
    ctrl = FormationMPC(LPsiModel(d, [0.5, np.pi]), robot, s, compile=False)
    for k in range(2):
        u, _ = ctrl.step(t + k * step, np.array([[x, y, th]]), LEADER)
        assert np.all(np.isfinite(u)) and robot.contains(u)


def test_previous_plan_fallback_is_eq13s_plan_even_when_the_roll_out_was_chosen():
    # The straight-leader trap of tests/test_mpc.py: from step 8 on the solver starts from
    # the roll-out (measured). A failing solver then falls back to eq. 13's constructed plan,
    # as documented, not to the roll-out it was started from.
    from formation_mpc.leaders import Line

    leader = Line(start=(0.0, 0.0), heading=0.0, speed=0.3)
    ctrl = FormationMPC(LPsiModel(0.1, [0.5, 3 * np.pi / 4]), ROBOT, MPCSettings())
    poses = np.array([[-0.5, -0.1, 0.0]])
    for k in range(9):
        u, info = ctrl.step(0.2 * k, poses, leader)
        poses = arc_step(poses, u, 0.2)
    constructed = ctrl.guess
    ctrl.solver = Faulty(ctrl.solver, "nan", after=0)
    u, info = ctrl.step(0.2 * 9, poses, leader)
    assert info.extra["warm_start"] == "rollout"
    assert info.fallback == "previous_plan"
    np.testing.assert_array_equal(info.plan, constructed)
    np.testing.assert_array_equal(u, ROBOT.saturate(constructed[0]))


@pytest.mark.parametrize("K", [[0.8], [0.8, 0.0], [0.8, np.inf]])
def test_baseline_refuses_gains_it_cannot_use(K):
    with pytest.raises(ConfigurationError) as err:
        FeedbackLinearization(LPsiModel(0.1, [0.5, np.pi]), ROBOT, K)
    assert err.value.field == "mpc.K"


def test_no_plan_ever_optimised_stays_a_stop():
    # With every solve failing from the first step, the shifted "previous plan" is only
    # the stop's zeros: it was reported as previous_plan for N - 2 steps after the stop.
    ctrl = controller(max_solve_time=1e-9)
    fallbacks = [i.fallback for i in run_steps(ctrl, 14)]
    assert fallbacks == ["stop"] * 14
