"""Solvers for :class:`~formation_mpc.mpc.problem.MPCProblem` under an iteration cap.

:class:`GaussNewtonSQP` is the default. The cost is a sum of squares, so the Gauss-Newton
matrix ``2 J_r' J_r`` is a positive semi-definite Hessian approximation that needs no second
derivatives; a small Levenberg-Marquardt term makes it definite, since the paper's cost has no
input weight and is singular in ``u``. Each iteration solves one dense QP (DAQP through
CasADi; qpOASES retries a QP DAQP cannot solve) with the input box and the linearised
terminal region. Measured on these problems, DAQP solves the QP in half (l-psi) to a third
(l-l) of qpOASES's time, to the same solution. The region enters the QP in elastic
form (slacks with an exact l1 penalty), so a QP whose linearisation admits no feasible point,
as at the paper's zero first guess, still yields a step; an l1 merit function with
backtracking then globalises the step. Unlike an interior-point method, active-set SQP can
put the terminal state on the region's boundary, which passes through ``z = 0``
(MODEL_NOTES).

The QP comes in one of two forms (:attr:`MPCSettings.qp
<formation_mpc.mpc.problem.MPCSettings>`): dense, condensed on the inputs and solved by
DAQP, for short horizons; or structured (:mod:`formation_mpc.mpc.shooting`), the predicted
states as variables, solved by HPIPM (qpOASES, in its sparse form, retries a QP HPIPM cannot
solve), for long ones. The states there are the prediction of the current plan, so
both forms take the same step, and the line search, merit and iteration cap around it are
the same code.

:class:`IpoptSolver` solves the same NLP with IPOPT; with a high iteration cap it is the
reference the tests compare against.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from formation_mpc.mpc.fastcall import MappedFunction, NumericFunction
from formation_mpc.mpc.problem import IN_REGION_TOL, MPCProblem

__all__ = [
    "STATELESS_QP_SOLVERS",
    "STEP_STATUSES",
    "GaussNewtonSQP",
    "IpoptSolver",
    "SolveResult",
    "make_solver",
]

_log = logging.getLogger(__name__)

#: The cost of a plan and whether it ends in the terminal region (the certificate's bound).
Bound = tuple[float, bool]

#: QP plugins that keep no state between calls: with them, a step's result does not depend
#: on what the solver solved before (needed to solve several problems in one call).
STATELESS_QP_SOLVERS = frozenset(("daqp", "hpipm"))

#: Solver statuses by the index :meth:`GaussNewtonSQP.step_function` returns.
STEP_STATUSES = ("max_iterations", "converged", "line_search_stalled", "qp_non_finite")


@dataclass
class SolveResult:
    """What a solver returns.

    Attributes:
        u: The plan (decision vector), within the input bounds.
        cost: Cost ``J`` of the plan.
        h: Terminal-region values of the plan (``<= 0`` inside).
        iterations: Iterations spent.
        status: ``"converged"``, ``"max_iterations"``, ``"time_budget"`` or a solver message.
        success: Whether the plan is usable (finite, and the solver did not fail).
        solve_time: Wall time in the solver (s); of a call for several problems
            (:meth:`GaussNewtonSQP.solve_steps`), this one's share of it.
        history: Merit value after each iteration.
    """

    u: NDArray[np.float64]
    cost: float
    h: NDArray[np.float64]
    iterations: int
    status: str
    success: bool
    solve_time: float
    history: list[float] = field(default_factory=list)


#: What :meth:`GaussNewtonSQP.solve_step` returns: which first guess was taken (an index into
#: :data:`~formation_mpc.mpc.controller.FIRST_GUESSES`: eq. 13's plan, the roll-out, an
#: escape start), the first guess, the result, the outputs of ``finish_fn`` on it, and the
#: bound.
StepResult = tuple[int, NDArray[np.float64], SolveResult, list[NDArray[np.float64]], Bound]


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence the process's standard output (file descriptor 1) for the block."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError, AttributeError):
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None).fflush(None)
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


class GaussNewtonSQP:
    """Gauss-Newton SQP with elastic terminal constraints and an l1 merit line search.

    Args:
        problem: The problem to solve.
        regularization: Levenberg-Marquardt term added to the Gauss-Newton Hessian.
        penalty: l1 penalty on terminal-region violation (merit and QP slacks).
        tol: Step size (inf-norm) below which the iteration stops as converged.
        qp_solver: CasADi QP plugin of the iterations (default: DAQP for the dense QP,
            HPIPM for the structured one; see :attr:`MPCProblem.qp_form
            <formation_mpc.mpc.problem.MPCProblem>`).
        backup_qp_solver: Plugin that retries an iteration whose QP the first one could not
            solve (an active-set solver can fail on a degenerate working set, as qpOASES
            was seen to under noise; the other then solves the same QP). Default: qpOASES
            (its sparse form for the structured QP; CasADi's ``qrqp`` was seen to return a
            wrong step there while reporting success).

    Each iteration is one CasADi function (QP data, QP, line search and update) evaluated on
    NumPy buffers. The line search tries the step lengths ``problem.alphas`` longest first
    (the full step first), each only when the one before failed.
    """

    name = "sqp"

    def __init__(
        self,
        problem: MPCProblem,
        regularization: float = 1e-6,
        penalty: float = 10.0,
        tol: float = 1e-8,
        qp_solver: str | None = None,
        backup_qp_solver: str | None = "",
    ) -> None:
        structured = problem.qp_form == "structured"
        if qp_solver is None:
            qp_solver = "hpipm" if structured else "daqp"
        if backup_qp_solver == "":
            backup_qp_solver = "qpoases"
        self.problem = problem
        self.reg = regularization
        self.penalty = penalty
        #: The QP plugin of the iterations.
        self.qp_solver = qp_solver
        self.tol = tol
        self._n = problem.n_u
        self._nh = problem.n_h
        with _quiet_stdout():  # qpOASES prints a licence banner when its memory is set up
            self._iteration = NumericFunction(
                self._build_iteration(self._make_qp(qp_solver)), catch_prints=True
            )
            self._backup = (
                NumericFunction(
                    self._build_iteration(self._make_qp(backup_qp_solver)), catch_prints=True
                )
                if backup_qp_solver
                else None
            )
        self._called: set[str] = set()
        self._step_functions: dict[int, NumericFunction] = {}
        self._mapped: dict[tuple[int, int], MappedFunction] = {}
        self._iteration_estimate = 0.0
        #: How many iterations the backup QP solver has had to redo.
        self.backup_calls = 0

    def _make_qp(self, plugin: str) -> ca.Function:
        if self.problem.shooting is not None:  # the structured form
            with _quiet_stdout():
                return self.problem.shooting.conic(plugin)
        nx, nh = self._n + self._nh, self._nh
        H = ca.Sparsity.dense(nx, nx)
        A = ca.Sparsity.dense(nh, nx) if nh else ca.Sparsity(0, nx)
        opts: dict[str, Any] = {"error_on_fail": True}
        if plugin == "qpoases":
            opts.update(printLevel="none", sparse=False)
        elif plugin == "daqp":
            # DAQP's default primal tolerance (1e-6) would show up in the terminal-region
            # values of a converged plan; the QPs here are small enough for a tight one.
            opts.update(daqp={"primal_tol": 1e-10})
        elif plugin == "qrqp":
            opts.update(print_iter=False, print_header=False, print_info=False)
        with _quiet_stdout():  # qpOASES prints a licence banner when it is first loaded
            return ca.conic(f"gn_qp_{plugin}", plugin, {"h": H, "a": A}, opts)

    def _build_iteration(self, qp: ca.Function) -> ca.Function:
        """One SQP iteration as a single CasADi function (QP, line search and update)."""
        prob = self.problem
        n, nh = self._n, self._nh
        u = ca.MX.sym("u", n)
        p = ca.MX.sym("p", prob.n_p)
        if prob.shooting is not None:  # the structured form: the same step, formed by stages
            assert prob.shooting_data_fn is not None
            du, g_du = prob.shooting.step(qp, prob.shooting_data_fn, u, p, self.reg, self.penalty)
            J, h = prob.merit_parts_fn(u, p)
        else:
            assert prob.qp_fn is not None
            H, g, A, ubA, J, h = prob.qp_fn(u, p, self.reg, self.penalty)
            lbx = ca.vertcat(prob.lbu - u, ca.DM.zeros(nh))
            ubx = ca.vertcat(prob.ubu - u, ca.DM.inf(nh))
            args: dict[str, ca.MX | ca.DM | float] = {"h": H, "g": g, "lbx": lbx, "ubx": ubx}
            if nh:
                args.update(a=A, lba=-ca.inf, uba=ubA)
            du = qp(**args)["x"][:n]
            g_du = ca.dot(g[:n], du)
        viol = ca.sum1(ca.fmax(h, 0)) if nh else ca.MX(0)
        phi = J + self.penalty * viol
        # Armijo test on the l1 merit; its directional derivative along the step is
        # g'du - rho * violation (Nocedal & Wright, eq. 18.29).
        slope = ca.fmin(g_du - self.penalty * viol, 0)
        # Backtracking: the step lengths are tried longest first, each only when the one
        # before failed the Armijo test (a chain of conditionals; about half the
        # iterations of a team's transient backtrack, mostly one or two halvings).
        alpha, J_new, v_new = self._line_search(0, [u, du, p, phi, slope, J, viol])
        u_new = ca.fmin(ca.fmax(u + alpha * du, prob.lbu), prob.ubu)
        return ca.Function(
            f"fmpc_sqp_iteration_{qp.name()}",
            [u, p],
            [u_new, alpha, ca.mmax(ca.fabs(du)), J_new, v_new],
            ["u", "p"],
            ["u_next", "alpha", "step_inf", "J", "viol"],
        )

    def _line_search(self, k: int, args: list[ca.MX]) -> list[ca.MX]:
        """``(alpha, J, viol)`` of the first of ``problem.alphas[k:]`` that passes the test.

        ``args`` are ``[u, du, p, phi, slope, J, viol]`` (the iterate, the step, the
        parameters, the merit, its slope along the step and the merit's parts at ``u``).
        The trial point of ``alpha`` is ``clip(u + alpha du)``, accepted on the Armijo test
        of the l1 merit; when none passes, ``(0, J, viol)``: the iterate stays.
        """
        prob = self.problem
        u, du, p, phi, slope, J, viol = args
        if k == len(prob.alphas):
            return [ca.MX(0), J, viol]
        a_k = prob.alphas[k]
        J_k, h_k = prob.merit_parts_fn(ca.fmin(ca.fmax(u + a_k * du, prob.lbu), prob.ubu), p)
        v_k = ca.sum1(ca.fmax(h_k, 0)) if self._nh else ca.MX(0)
        ok = J_k + self.penalty * v_k <= phi + 1e-4 * a_k * slope
        ins = [*args, J_k, v_k]
        syms = [ca.MX.sym(f"a{i}", a.sparsity()) for i, a in enumerate(ins)]
        accept = ca.Function(f"fmpc_ls_accept{k}", syms, [a_k, syms[7], syms[8]])
        shorter = ca.Function(f"fmpc_ls_after{k}", syms, self._line_search(k + 1, syms[:7]))
        return list(ca.Function.if_else(f"fmpc_ls{k}", accept, shorter)(ok, *ins))

    def _iterate(self, u: NDArray[np.float64], p: NDArray[np.float64]) -> list[NDArray[np.float64]]:
        """One iteration with the main QP solver, retried with the backup on failure."""
        try:
            out = self._call(self._iteration, u, p)
        except RuntimeError:
            if self._backup is None:
                raise
            self.backup_calls += 1
            out = self._call(self._backup, u, p)
        return out

    def _call(
        self, f: NumericFunction, u: NDArray[np.float64], p: NDArray[np.float64]
    ) -> list[NDArray[np.float64]]:
        if f.name in self._called:
            return f(u, p)
        self._called.add(f.name)
        with _quiet_stdout():  # qpOASES prints a licence banner on its first solve
            return f(u, p)

    def step_function(self, max_iterations: int) -> NumericFunction:
        """A whole control step's numerics as one function (made once per iteration cap).

        ``(guess, p, K, best, factor) -> (rolled, first guess, u, iterations, status, J, h,
        history, bound, node poses, node errors, J applied, h applied, next guess, published,
        certificate)``: the choice
        of first guess (the roll-out when ``best`` is 1 and its merit is ``factor`` times
        lower, as :meth:`FormationMPC._first_guess`), then :meth:`solve` with the main QP
        solver only (no time budget), then the problem's ``finish_fn`` on the result.
        ``rolled`` is 1 for the roll-out (2 for an escape start, see
        :meth:`~formation_mpc.mpc.problem.MPCProblem._escape`), ``status`` an index into
        :data:`STEP_STATUSES`,
        ``history`` the merit after each accepted iteration (NaN after the last), ``bound``
        the cost of ``guess`` (the constructed plan) and 1 when it ends in the terminal
        region (values up to :data:`~formation_mpc.mpc.problem.IN_REGION_TOL`): the
        stability certificate's bound (:mod:`formation_mpc.mpc.certificate`). It makes
        the same decisions on the same numbers as those methods; an iteration whose QP
        solver raises makes the whole call raise (the caller then takes the step by parts,
        with the backup solver).
        """
        if max_iterations in self._step_functions:
            return self._step_functions[max_iterations]
        prob = self.problem
        n = prob.n_u
        iteration = self._iteration.function
        guess = ca.MX.sym("guess", n)
        p = ca.MX.sym("p", prob.n_p)
        gains = ca.MX.sym("K", prob.model.nz)
        best = ca.MX.sym("best")
        factor = ca.MX.sym("factor")
        roll, m_guess, m_roll, J_guess, h_guess, escaped = prob.start_fn(
            guess, p, gains, self.penalty
        )
        finite_roll = ca.logic_and(ca.sum1(ca.fabs(roll) < ca.inf) == n, ca.fabs(m_roll) < ca.inf)
        use_roll = ca.logic_and(
            ca.logic_and(best, finite_roll), ca.logic_not(m_guess <= factor * m_roll)
        )
        start = ca.if_else(use_roll, roll, guess)

        # One iteration on the state [u, done, iterations, status], as solve() does it.
        st = ca.MX.sym("state", n + 3)
        ps = ca.MX.sym("p", prob.n_p)
        u, it = st[:n], st[n + 1]
        u_next, a, step, J, viol = iteration(u, ps)
        bad = ca.logic_not(ca.fabs(step) < ca.inf)
        zero = a == 0
        small = a * step < self.tol
        stop = ca.logic_or(bad, zero)
        status = ca.if_else(
            bad, 3, ca.if_else(zero, ca.if_else(step < 1e-6, 1, 2), ca.if_else(small, 1, 0))
        )
        run = ca.Function(
            "fmpc_step_iterate",
            [st, ps],
            [
                ca.vertcat(ca.if_else(stop, u, u_next), ca.logic_or(stop, small), it + 1, status),
                ca.if_else(stop, np.nan, J + self.penalty * viol),
            ],
        )
        skip = ca.Function("fmpc_step_skip", [st, ps], [st, ca.MX(np.nan)])
        maybe = ca.Function.if_else("fmpc_step_maybe", skip, run)
        state = ca.vertcat(ca.fmin(ca.fmax(start, prob.lbu), prob.ubu), 0, 0, 0)
        history = []
        for _ in range(max_iterations):
            state, merit = maybe(state[n], state, p)
            history.append(merit)
        u_out = state[:n]
        J_out, h_out = prob.merit_parts_fn(u_out, p)
        finish = prob.finish_fn(u_out, p, gains)
        f = ca.Function(
            f"fmpc_step_{max_iterations}",
            [guess, p, gains, best, factor],
            [
                use_roll * (1 + escaped),
                start,
                u_out,
                state[n + 1],
                state[n + 2],
                J_out,
                h_out,
                ca.vertcat(*history) if history else ca.MX(0, 1),
                ca.vertcat(J_guess, ca.sum1(h_guess <= IN_REGION_TOL) == prob.n_h),
                *finish,
            ],
        )
        self._step_functions[max_iterations] = NumericFunction(f, catch_prints=True)
        return self._step_functions[max_iterations]

    def solve_step(
        self,
        guess: NDArray[np.float64],
        p: NDArray[np.float64],
        gains: NDArray[np.float64],
        max_iterations: int,
        best: bool,
        factor: float,
    ) -> StepResult:
        """:meth:`step_function` evaluated.

        Returns:
            Whether the roll-out was chosen, the first guess, the result, the outputs of the
            problem's ``finish_fn`` on it, and the cost of ``guess`` (the constructed plan)
            with whether it ends in the terminal region. The result's ``solve_time`` covers
            the whole call (first guess and finish included).

        Raises:
            RuntimeError: A QP solver raised; nothing was decided.
        """
        t0 = time.perf_counter()
        out = self.step_function(max_iterations)(guess, p, gains, float(best), factor)
        return self._step_result(out, time.perf_counter() - t0)

    def mapped_step_function(self, max_iterations: int, m: int) -> MappedFunction:
        """:meth:`step_function` at ``m`` points in one call (made once per cap and ``m``)."""
        key = (max_iterations, m)
        if key not in self._mapped:
            self._mapped[key] = MappedFunction(
                self.step_function(max_iterations).function, m, catch_prints=True
            )
        return self._mapped[key]

    def solve_steps(
        self,
        guesses: Sequence[NDArray[np.float64]],
        ps: Sequence[NDArray[np.float64]],
        gains: Sequence[NDArray[np.float64]],
        max_iterations: int,
        best: Sequence[bool],
        factor: float | Sequence[float],
    ) -> list[StepResult]:
        """:meth:`solve_step` of several problems, in one call of the mapped step function.

        ``best`` and ``factor`` are per problem (``factor`` may be one for all).

        Every problem's result is the one :meth:`solve_step` returns for it, to the last bit
        (the same code runs at each point), provided the QP solver keeps no state between
        calls (:data:`STATELESS_QP_SOLVERS`; qpOASES warm-starts from its last QP); its
        ``solve_time`` is its share of the call.

        Raises:
            RuntimeError: A QP solver raised at some point; nothing was decided.
        """
        m = len(ps)
        t0 = time.perf_counter()
        points = self.mapped_step_function(max_iterations, m)(
            np.asarray(guesses, dtype=float).reshape(m, -1),
            np.asarray(ps, dtype=float).reshape(m, -1),
            np.asarray(gains, dtype=float).reshape(m, -1),
            np.asarray(best, dtype=float).reshape(m, 1),
            np.broadcast_to(np.asarray(factor, dtype=float), (m,)).reshape(m, 1),
        )
        share = (time.perf_counter() - t0) / m
        return [self._step_result(out, share) for out in points]

    @staticmethod
    def _step_result(out: list[NDArray[np.float64]], solve_time: float) -> StepResult:
        """What :meth:`solve_step` returns, from the step function's results."""
        use_roll, start, u, it, code, J, h, history = out[:8]
        status = STEP_STATUSES[int(code[0])]
        hist = [float(v) for v in history if v == v]  # NaN (v != v): no iteration
        J_out = float(J[0])
        failed = status.startswith("qp_") and not hist
        ok = bool(np.all(np.isfinite(u)) and np.isfinite(J_out)) and not failed
        res = SolveResult(
            u=u,
            cost=J_out,
            h=h,
            iterations=int(it[0]),
            status=status,
            success=ok,
            solve_time=solve_time,
            history=hist,
        )
        bound = out[8]
        return int(use_roll[0]), start, res, out[9:], (float(bound[0]), bool(bound[1]))

    def solve(
        self,
        u0: NDArray[np.float64],
        p: NDArray[np.float64],
        max_iterations: int,
        time_budget: float | None = None,
    ) -> SolveResult:
        """Improve the plan ``u0`` for parameters ``p`` in at most ``max_iterations`` QPs."""
        t0 = time.perf_counter()
        prob = self.problem
        u = np.clip(np.asarray(u0, dtype=float).reshape(-1), prob.lbu, prob.ubu)
        pd = np.asarray(p, dtype=float).reshape(-1)
        history: list[float] = []
        status = "max_iterations"
        it = 0
        while it < max_iterations:
            # Stop when the next iteration would not finish within the budget (its length
            # estimated from the iterations seen so far).
            if time_budget is not None:
                if time.perf_counter() - t0 + self._iteration_estimate > time_budget:
                    status = "time_budget"
                    break
            t_it = time.perf_counter()
            try:
                u_next, alpha, step_inf, J, viol = self._iterate(u, pd)
            except RuntimeError as exc:  # the QP solver(s) gave up on this linearisation
                # One status for all such failures (metrics.json counts statuses); CasADi's
                # message, with its source paths, goes to the log.
                _log.debug("the QP solvers failed: %s", exc)
                status = "qp_failed"
                break
            self._iteration_estimate = max(
                0.8 * self._iteration_estimate, time.perf_counter() - t_it
            )
            it += 1
            a, s = float(alpha[0]), float(step_inf[0])
            if not np.isfinite(s):
                status = "qp_non_finite"
                break
            if a == 0.0:
                status = "converged" if s < 1e-6 else "line_search_stalled"
                break
            u = u_next
            history.append(float(J[0]) + self.penalty * float(viol[0]))
            if a * s < self.tol:
                status = "converged"
                break
        u_arr = u
        Jf, h = prob.numeric("merit_parts_fn")(u, pd)
        J_out = float(Jf[0])
        # A failed QP after accepted iterations still leaves an improved, usable plan.
        failed = status.startswith("qp_") and not history
        ok = bool(np.all(np.isfinite(u_arr)) and np.isfinite(J_out)) and not failed
        return SolveResult(
            u=u_arr,
            cost=J_out,
            h=h,
            iterations=it,
            status=status,
            success=ok,
            solve_time=time.perf_counter() - t0,
            history=history,
        )


class IpoptSolver:
    """The same NLP solved by IPOPT (CasADi ``nlpsol``), warm-started from the guess.

    Args:
        problem: The problem to solve.
        tol: IPOPT's convergence tolerance.
        options: Extra IPOPT options.
    """

    name = "ipopt"

    def __init__(
        self, problem: MPCProblem, tol: float = 1e-10, options: dict[str, Any] | None = None
    ) -> None:
        self.problem = problem
        self.tol = tol
        self.options = dict(options or {})
        self._solvers: dict[int, ca.Function] = {}

    def _solver(self, max_iterations: int) -> ca.Function:
        if max_iterations not in self._solvers:
            ipopt: dict[str, Any] = {
                "print_level": 0,
                "max_iter": int(max_iterations),
                "tol": self.tol,
                "acceptable_iter": 0,
                "sb": "yes",
            }
            ipopt.update(self.options)
            self._solvers[max_iterations] = ca.nlpsol(
                "ipopt_mpc",
                "ipopt",
                self.problem.nlp,
                {"ipopt": ipopt, "print_time": False, "error_on_fail": False},
            )
        return self._solvers[max_iterations]

    def solve(
        self,
        u0: NDArray[np.float64],
        p: NDArray[np.float64],
        max_iterations: int,
        time_budget: float | None = None,
    ) -> SolveResult:
        """Solve from ``u0`` with at most ``max_iterations`` IPOPT iterations."""
        prob = self.problem
        t0 = time.perf_counter()
        S = self._solver(max_iterations)
        kw: dict[str, NDArray[np.float64] | float] = {
            "x0": np.clip(u0, prob.lbu, prob.ubu),
            "p": p,
            "lbx": prob.lbu,
            "ubx": prob.ubu,
        }
        if prob.n_h:
            kw.update(lbg=-np.inf, ubg=0.0)
        sol = S(**kw)
        stats = S.stats()
        u = np.clip(np.asarray(sol["x"]).reshape(-1), prob.lbu, prob.ubu)
        J = prob.cost(u, p)
        h = prob.region_values(u, p)
        status = str(stats.get("return_status", "?"))
        ok = bool(np.all(np.isfinite(u)) and np.isfinite(J)) and status not in (
            "Invalid_Number_Detected",
            "Error_In_Step_Computation",
            "Not_Enough_Degrees_Of_Freedom",
        )
        return SolveResult(
            u=u,
            cost=J,
            h=h,
            iterations=int(stats.get("iter_count", 0)),
            status=status,
            success=ok,
            solve_time=time.perf_counter() - t0,
        )


def make_solver(problem: MPCProblem) -> GaussNewtonSQP | IpoptSolver:
    """The solver named by ``problem.settings.solver``."""
    if problem.settings.solver == "ipopt":
        return IpoptSolver(problem, options={"mu_init": 1e-3, "warm_start_init_point": "yes"})
    return GaussNewtonSQP(problem, penalty=problem.settings.region_penalty_used)
