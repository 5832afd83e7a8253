"""The MPC against independent routes: a second solver, the error model, the warm start."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.core.robot import RobotSpec
from formation_mpc.formations import LPsiModel
from formation_mpc.leaders.paths import Circle
from formation_mpc.mpc import FormationMPC, GaussNewtonSQP, IpoptSolver, MPCSettings
from formation_mpc.scenarios import load_scenario
from formation_mpc.scenarios.building import build_controller, build_model


def problem_at_start(name, **overrides):
    sc = load_scenario(name)
    ctrl = build_controller(sc, **overrides)
    leader = sc.build_leader()
    track = leader.sample(ctrl.preview_times(0.0))
    p = ctrl.problem.pack(sc.initial_poses, track.poses, track.inputs)
    return sc, ctrl, p


# The problem is non-convex; on figures 5 and 8 the two solvers reach different local minima
# from the zero guess, so the agreement check uses the scenarios where the minimum is shared.
@pytest.mark.parametrize("name", ["paper-fig2", "paper-fig3", "paper-fig7", "paper-fig9"])
def test_sqp_and_ipopt_agree_on_the_optimal_first_command(name):
    _, ctrl, p = problem_at_start(name)
    prob = ctrl.problem
    a = GaussNewtonSQP(prob, tol=1e-12).solve(np.zeros(prob.n_u), p, 300)
    b = IpoptSolver(prob, tol=1e-12).solve(np.zeros(prob.n_u), p, 3000)
    assert b.status == "Solve_Succeeded"
    nu = ctrl.model.nu
    # IPOPT's tol 1e-12 and SQP's step tolerance leave the first command determined to ~1e-7;
    # 1e-5 is a margin of 100 over the differences measured (<= 2e-8).
    assert np.max(np.abs(a.u[:nu] - b.u[:nu])) < 1e-5
    assert a.cost == pytest.approx(b.cost, rel=1e-7)
    assert np.all(a.h <= 1e-8) and np.all(b.h <= 1e-7)


def rk4_lpsi_error_model(model, z0, phi0, plan, leader, t0, dt, substeps=200):
    """Integrate the l-psi error model z' = -G u + F u_i, phi' = w_i - w_j on its own states.

    This route never forms a follower pose: it is independent of the prediction in
    MPCProblem, which goes through the robots' kinematics.
    """
    ld, psid = model.desired
    d = model.d

    def f(t, x, u):
        z1, z2, phi = x
        l, psi = ld - z1, psid - z2
        g = phi + psi
        G = np.array([[np.cos(g), d * np.sin(g)], [-np.sin(g) / l, d * np.cos(g) / l]])
        F = np.array([[np.cos(psi), 0.0], [-np.sin(psi) / l, 1.0]])
        ui = leader.state(t).input
        return np.array([*(-G @ u + F @ ui), ui[1] - u[1]])

    x = np.array([*z0, phi0], dtype=float)
    out = [x[:2].copy()]
    h = dt / substeps
    t = t0
    for u in plan:
        for _ in range(substeps):
            k1 = f(t, x, u)
            k2 = f(t + h / 2, x + h / 2 * k1, u)
            k3 = f(t + h / 2, x + h / 2 * k2, u)
            k4 = f(t + h, x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += h
        out.append(x[:2].copy())
    return np.array(out)


def test_prediction_equals_error_model_integration(rng):
    sc, ctrl, p = problem_at_start("paper-fig2")
    prob = ctrl.problem
    leader = sc.build_leader()
    plan = rng.uniform(prob.lbu, prob.ubu).reshape(prob.N, 2)
    _, Z = prob.predict(plan.ravel(), p)
    lp = leader.state(0.0).pose
    z0 = ctrl.model.error(lp, sc.initial_poses)
    phi0 = lp[2] - sc.initial_poses[0, 2]
    Z2 = rk4_lpsi_error_model(ctrl.model, z0, phi0, plan, leader, 0.0, prob.dt)
    # RK4 with 200 substeps of 1 ms: local error ~ h^5 * |f^(5)|, far below 1e-9 overall.
    assert np.max(np.abs(Z - Z2)) < 1e-8


def test_integrated_stage_cost_matches_fine_quadrature(rng):
    sc, ctrl, p = problem_at_start("paper-fig7")
    prob = ctrl.problem
    leader = sc.build_leader()
    model = ctrl.model
    plan = rng.uniform(prob.lbu, prob.ubu)
    # Fine reference: trapezoid over 2000 samples per interval with exact arcs.
    from formation_mpc.core.robot import arc_step

    n_sub = 2000
    poses = sc.initial_poses.copy()
    total = 0.0
    Pm = np.diag(ctrl.settings.P)
    for k, u in enumerate(plan.reshape(prob.N, 2, 2)):
        taus = np.linspace(0, prob.dt, n_sub + 1)
        vals = []
        for tau in taus:
            z = model.error(leader.state(k * prob.dt + tau).pose, arc_step(poses, u, tau))
            vals.append(z @ Pm @ z)
        total += np.trapezoid(vals, taus)
        poses = arc_step(poses, u, prob.dt)
    zN = model.error(leader.state(prob.N * prob.dt).pose, poses)
    total += 0.5 * zN @ np.diag(ctrl.settings.S) @ zN
    # Simpson per 0.2 s interval: error ~ dt^5/2880 * |(z'Pz)''''| per interval; measured
    # relative differences are ~1e-5. The trapezoid reference itself is good to ~1e-8.
    assert prob.cost(plan, p) == pytest.approx(total, rel=1e-3)


def test_first_guess_is_zero_and_warm_start_is_eq13():
    sc, ctrl, _ = problem_at_start("paper-fig2", warm_start="paper")
    leader = sc.build_leader()
    assert np.all(ctrl.guess == 0.0)
    received = []
    inner = ctrl.solver

    class Spy:
        def solve(self, u0, p, max_iterations, time_budget=None):
            received.append(np.array(u0))
            return inner.solve(u0, p, max_iterations, time_budget)

    ctrl.solver = Spy()
    _, info = ctrl.step(0.0, sc.initial_poses, leader)
    assert np.all(received[0] == 0.0)
    assert info.iterations >= 1
    plan = info.plan
    # Eq. 13: shift by one interval, fill the last with the saturated terminal law at the
    # predicted terminal state (leader at t + T).
    tail = ctrl.model.terminal_control(
        leader.state(ctrl.settings.horizon).pose, info.predicted_poses[-1], ctrl.settings.K
    )
    expected = np.concatenate([plan[1:], ctrl.robot.saturate(tail)[None]], axis=0)
    # The shifted part is copied exactly; the tail is the same formula evaluated by compiled
    # code (LU of G) and by numpy here, equal to rounding (inputs are O(1)).
    assert np.array_equal(ctrl.guess[:-1], expected[:-1])
    assert np.allclose(ctrl.guess[-1], expected[-1], rtol=0, atol=1e-12)
    expected = ctrl.guess
    ctrl.step(0.2, sc.initial_poses, leader)
    assert np.array_equal(received[1], expected.ravel())


def test_terminal_region_constraint_is_active_exactly_when_enabled():
    # From this start, found by a search over a few poses, the unconstrained optimum ends outside
    # the region (h up to 0.029; measured);
    # constrained, it ends inside (l~ cos(psi) <= 0 etc.).
    model = LPsiModel(0.1, [0.5, np.pi])
    robot = RobotSpec()
    leader = Circle(radius=0.8, rate=0.5)
    poses = np.array([[0.5, -0.5, np.pi]])
    results = {}
    for enabled in (True, False):
        ctrl = FormationMPC(model, robot, MPCSettings(terminal_region=enabled))
        assert ctrl.problem.n_h == (3 if enabled else 0)
        tr = leader.sample(ctrl.preview_times(0.0))
        p = ctrl.problem.pack(poses, tr.poses, tr.inputs)
        res = GaussNewtonSQP(ctrl.problem, tol=1e-12).solve(np.zeros(ctrl.problem.n_u), p, 300)
        h = FormationMPC(model, robot, MPCSettings(terminal_region=True)).problem.region_values(
            res.u, p
        )
        results[enabled] = (res, h)
    res_on, h_on = results[True]
    res_off, h_off = results[False]
    assert np.max(h_off) > 1e-3  # the region binds: without it the plan leaves it
    assert np.max(h_on) <= 1e-8
    assert res_on.cost > res_off.cost  # the constraint costs something


def test_step_must_divide_horizon():
    with pytest.raises(ConfigurationError, match=r"mpc\.step"):
        FormationMPC(LPsiModel(0.1, [0.5, np.pi]), RobotSpec(), MPCSettings(horizon=2.0, step=0.3))


@given(
    x=st.floats(-2, 2),
    y=st.floats(-2, 2),
    th=st.floats(-np.pi, np.pi),
    t=st.floats(0, 20),
    it=st.integers(1, 5),
    region=st.booleans(),
)
@settings(max_examples=25, deadline=None)
def test_commands_stay_in_U_for_random_states(x, y, th, t, it, region):
    sc = load_scenario("paper-fig2")
    model = build_model(sc)
    ctrl = FormationMPC(
        model, sc.robot_spec(), MPCSettings(max_iterations=it, terminal_region=region)
    )
    u, _ = ctrl.step(t, np.array([[x, y, th]]), sc.build_leader())
    assert sc.robot_spec().contains(u)
    assert np.all(np.isfinite(ctrl.guess))
    assert sc.robot_spec().contains(ctrl.guess)


def test_uncompiled_problem_gives_the_same_plan():
    # The C code is generated from the same expressions; both routes agree to rounding.
    _, ctrl, p = problem_at_start("paper-fig2")
    from formation_mpc.mpc.problem import MPCProblem

    plain = MPCProblem(ctrl.model, ctrl.robot, ctrl.settings, compile=False)
    assert not plain.compile_info.compiled
    a = GaussNewtonSQP(ctrl.problem).solve(np.zeros(plain.n_u), p, 5)
    b = GaussNewtonSQP(plain).solve(np.zeros(plain.n_u), p, 5)
    assert a.iterations == b.iterations
    assert np.allclose(a.u, b.u, rtol=0, atol=1e-9)


def test_best_warm_start_escapes_the_trap_of_the_eq13_plan():
    # Off the paper's leaders, the eq. 13 plan can hold the closed loop in a poor local
    # minimum: a straight leader, pattern (0.5 m, 3 pi/4), this start. Measured: with the
    # paper's warm start the plan's cost stays at 0.357 and |l~| at 0.008 m for good; the
    # roll-out of the feed-forward law (taken when 10 times better) frees it.
    from formation_mpc.leaders import Line
    from formation_mpc.sim import closed_loop

    leader = Line(start=(0.0, 0.0), heading=0.0, speed=0.3)
    model = LPsiModel(0.1, [0.5, 3 * np.pi / 4])
    tails = {}
    for ws in ("paper", "best"):
        ctrl = FormationMPC(model, RobotSpec(), MPCSettings(warm_start=ws))
        res = closed_loop(
            model=model,
            robot=RobotSpec(),
            leader=leader,
            initial_poses=[[-0.5, -0.1, 0.0]],
            duration=40.0,
            step=0.2,
            controller=ctrl,
        )
        tails[ws] = np.abs(res.errors[res.times > 30.0]).max()
    assert tails["paper"] > 1e-3  # the trap is real (documented in README)
    assert tails["best"] < 1e-6


class _ByParts:
    """The built-in solver behind a wrapper: the controller then solves by parts."""

    def __init__(self, inner):
        self.inner, self.penalty, self.calls = inner, inner.penalty, 0

    def solve(self, *args, **kwargs):
        self.calls += 1
        return self.inner.solve(*args, **kwargs)


class _Counted:
    """Counts the fused steps that returned (a fused step that raises is not counted)."""

    def __init__(self, solver):
        self.inner, self.calls = solver.solve_step, 0

    def __call__(self, *args, **kwargs):
        out = self.inner(*args, **kwargs)
        self.calls += 1
        return out


@pytest.mark.parametrize("name", ["paper-fig2", "paper-fig7", "paper-fig9"])
def test_fused_step_equals_the_step_by_parts(name):
    from formation_mpc.scenarios.simulation import simulate

    sc = load_scenario(name)
    fused = build_controller(sc, "mpc")
    parts = build_controller(sc, "mpc")
    parts.solver = _ByParts(parts.solver)
    counted = _Counted(fused.solver)
    fused.solver.solve_step = counted
    a, b = simulate(sc, fused, duration=20.0), simulate(sc, parts, duration=20.0)
    assert counted.calls == 100 and parts.solver.calls == 100  # every step, each its way
    # The same compiled functions make the same decisions on the same numbers: equal, not
    # merely close.
    np.testing.assert_array_equal(a.follower_poses, b.follower_poses)
    keys = ("status", "iterations", "cost", "fallback", "stage_integral", "decrease_margin")
    keys += ("decrease_tolerance", "bound_cost", "bound_in_region", "bound_saturated")
    keys += ("solver_improved", "certified", "uncertified_cause")
    for key in keys:
        assert list(a.diagnostics[key]) == list(b.diagnostics[key]), key


def test_a_replaced_solve_is_called_step_by_step():
    sc = load_scenario("paper-fig2")
    ctrl = build_controller(sc, "mpc")
    calls = []
    inner = ctrl.solver.solve

    def solve(*args, **kwargs):
        calls.append(1)
        return inner(*args, **kwargs)

    ctrl.solver.solve = solve
    ctrl.step(0.0, np.asarray(sc.initial_poses, dtype=float), sc.build_leader())
    assert calls == [1]


@pytest.mark.parametrize("error", [RuntimeError, ValueError])
def test_a_failed_fused_step_leaves_no_trace(error):
    # When the fused call raises (a QP solver failing inside it), the step is taken by
    # parts; the command and the diagnostics are then those of a controller that never
    # tried the fused call, so the failed attempt changed no state.
    sc = load_scenario("paper-fig2")
    ctrl = build_controller(sc, "mpc")
    ref = build_controller(sc, "mpc")
    ref.solver = _ByParts(ref.solver)

    def raising(*args, **kwargs):
        raise error("QP solver failed")

    ctrl.solver.solve_step = raising
    leader = sc.build_leader()
    poses = np.asarray(sc.initial_poses, dtype=float)
    for k in range(3):
        u, info = ctrl.step(0.2 * k, poses, leader)
        u_ref, info_ref = ref.step(0.2 * k, poses, leader)
        np.testing.assert_array_equal(u, u_ref)
        assert info.status == info_ref.status and info.fallback == ""


def test_line_search_takes_the_longest_step_that_passes_the_armijo_test():
    """The iteration's step length, against the test computed here from the same numbers.

    From the zero guess of figs. 2, 5 and 7 the SQP iterates; at each iteration the QP's
    step is recomputed (``qp_fn`` and the QP solver), the l1 merit at every trial length
    evaluated with ``merit_parts_fn``, and the longest length passing the Armijo test (0
    when none does) must be the one the compiled iteration took, exactly. Some iterations
    must backtrack, or the check would not reach the chain of shorter steps.
    """
    taken = []
    for name in ("paper-fig2", "paper-fig5", "paper-fig7"):
        _, ctrl, p = problem_at_start(name)
        prob, s = ctrl.problem, ctrl.solver
        assert isinstance(s, GaussNewtonSQP) and prob.qp_fn is not None
        n, nh = prob.n_u, prob.n_h
        lbu, ubu = np.asarray(prob.lbu).ravel(), np.asarray(prob.ubu).ravel()
        qp = s._make_qp(s.qp_solver)
        u = np.zeros(n)
        for _ in range(10):
            H, g, A, ubA, J, h = (np.asarray(x) for x in prob.qp_fn(u, p, s.reg, s.penalty))
            lbx = np.concatenate([lbu - u, np.zeros(nh)])
            ubx = np.concatenate([ubu - u, np.full(nh, np.inf)])
            sol = qp(h=H, g=g, a=A, lba=-np.inf, uba=ubA, lbx=lbx, ubx=ubx)["x"]
            du = np.asarray(sol).ravel()[:n]
            viol = float(np.sum(np.maximum(h, 0)))
            phi = float(J.item()) + s.penalty * viol
            slope = min(float(g.ravel()[:n] @ du) - s.penalty * viol, 0.0)
            expected = 0.0
            for a in prob.alphas:
                trial = np.clip(u + a * du, lbu, ubu)
                Ja, ha = (np.asarray(x) for x in prob.merit_parts_fn(trial, p))
                merit = float(Ja.item()) + s.penalty * float(np.sum(np.maximum(ha, 0)))
                if merit <= phi + 1e-4 * a * slope:
                    expected = a
                    break
            u_next, alpha = (np.asarray(x).ravel() for x in s._iterate(u, p)[:2])
            assert alpha[0] == expected, (name, len(taken))
            taken.append(expected)
            if expected == 0.0:
                break
            u = u_next
    assert any(0.0 < a < 1.0 for a in taken), taken  # the chain was reached
