"""Solvers for :class:`~formation_mpc.mpc.problem.MPCProblem` under an iteration cap.

:class:`GaussNewtonSQP` is the default. The cost is a sum of squares, so the Gauss-Newton
matrix ``2 J_r' J_r`` is a positive semi-definite Hessian approximation that needs no second
derivatives; a small Levenberg-Marquardt term makes it definite, since the paper's cost has no
input weight and is singular in ``u``. Each iteration solves one QP (qpOASES through CasADi)
with the input box and the linearised terminal region. The region enters the QP in elastic
form (slacks with an exact l1 penalty), so a QP whose linearisation admits no feasible point,
as at the paper's zero first guess, still yields a step; an l1 merit function with
backtracking then globalises the step. Unlike an interior-point method, active-set SQP can
put the terminal state on the region's boundary, which passes through ``z = 0``
(MODEL_NOTES).

:class:`IpoptSolver` solves the same NLP with IPOPT; with a high iteration cap it is the
reference the tests compare against.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from formation_mpc.mpc.problem import MPCProblem

__all__ = ["GaussNewtonSQP", "IpoptSolver", "SolveResult", "make_solver"]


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
        solve_time: Wall time in the solver (s).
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
        max_backtracks: Backtracking steps of the line search.
    """

    name = "sqp"

    def __init__(
        self,
        problem: MPCProblem,
        regularization: float = 1e-6,
        penalty: float = 10.0,
        tol: float = 1e-8,
        max_backtracks: int = 8,
        qp_solver: str = "qpoases",
    ) -> None:
        self.problem = problem
        self.reg = regularization
        self.penalty = penalty
        self.tol = tol
        self.max_backtracks = max_backtracks
        n, nh = problem.n_u, problem.n_h
        self._n = n
        self._nh = nh
        nx = n + nh
        H = ca.Sparsity.dense(nx, nx)
        A = ca.Sparsity.dense(max(nh, 1), nx) if nh else ca.Sparsity(0, nx)
        opts: dict = {"error_on_fail": False}
        if qp_solver == "qpoases":
            opts.update(printLevel="none", sparse=False)
        elif qp_solver == "qrqp":
            opts.update(print_iter=False, print_header=False, print_info=False)
        with _quiet_stdout():  # qpOASES prints a licence banner when it is first loaded
            self._qp = ca.conic("gn_qp", qp_solver, {"h": H, "a": A}, opts)
        self._lin = problem.linearize_fn
        self._merit_fn = problem.merit_parts_fn

    def _merit(self, u: NDArray[np.float64], p: NDArray[np.float64]) -> tuple[float, float, NDArray[np.float64]]:
        J, h = self._merit_fn(u, p)
        Jf = float(J)
        hv = np.asarray(h, dtype=float).reshape(-1)
        return Jf + self.penalty * float(np.sum(np.maximum(hv, 0.0))), Jf, hv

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
        n, nh = self._n, self._nh
        u = np.clip(np.asarray(u0, dtype=float), prob.lbu, prob.ubu)
        phi, J, h = self._merit(u, p)
        history: list[float] = []
        status = "max_iterations"
        it = 0
        reg_eye = 2.0 * self.reg * np.eye(n)
        while it < max_iterations:
            if time_budget is not None and time.perf_counter() - t0 > time_budget:
                status = "time_budget"
                break
            r, Jr, hh, Jh = self._lin(u, p)
            r = np.asarray(r).reshape(-1)
            Jr = np.asarray(Jr)
            H = np.zeros((n + nh, n + nh))
            H[:n, :n] = 2.0 * (Jr.T @ Jr) + reg_eye
            g = np.zeros(n + nh)
            g[:n] = 2.0 * (Jr.T @ r)
            lbx = np.concatenate([prob.lbu - u, np.zeros(nh)])
            ubx = np.concatenate([prob.ubu - u, np.full(nh, np.inf)])
            if nh:
                hh = np.asarray(hh).reshape(-1)
                H[n:, n:] = 2.0 * self.reg * np.eye(nh)
                g[n:] = self.penalty
                A = np.hstack([np.asarray(Jh), -np.eye(nh)])
                sol = self._qp(h=H, g=g, a=A, lba=-np.inf, uba=-hh, lbx=lbx, ubx=ubx)
            else:
                sol = self._qp(h=H, g=g, lbx=lbx, ubx=ubx)
            it += 1
            if not self._qp.stats().get("success", False):
                status = "qp_failed: " + str(self._qp.stats().get("return_status", "?"))
                break
            step = np.asarray(sol["x"]).reshape(-1)[:n]
            if not np.all(np.isfinite(step)):
                status = "qp_non_finite"
                break
            # Directional derivative of the l1 merit along the step (Nocedal & Wright 18.29).
            viol = float(np.sum(np.maximum(h, 0.0)))
            slope = float(g[:n] @ step) - self.penalty * viol
            alpha = 1.0
            accepted = False
            for _ in range(self.max_backtracks + 1):
                trial = np.clip(u + alpha * step, prob.lbu, prob.ubu)
                phi_t, J_t, h_t = self._merit(trial, p)
                if np.isfinite(phi_t) and phi_t <= phi + 1e-4 * alpha * min(slope, 0.0):
                    accepted = True
                    break
                alpha *= 0.5
            if not accepted:
                status = "converged" if np.max(np.abs(step)) < 1e-6 else "line_search_stalled"
                break
            u, phi, J, h = trial, phi_t, J_t, h_t
            history.append(phi)
            if np.max(np.abs(alpha * step)) < self.tol:
                status = "converged"
                break
        elapsed = time.perf_counter() - t0
        ok = bool(np.all(np.isfinite(u)) and np.isfinite(J)) and not status.startswith("qp_")
        return SolveResult(u=u, cost=J, h=h, iterations=it, status=status, success=ok,
                           solve_time=elapsed, history=history)


class IpoptSolver:
    """The same NLP solved by IPOPT (CasADi ``nlpsol``), warm-started from the guess.

    Args:
        problem: The problem to solve.
        tol: IPOPT's convergence tolerance.
        options: Extra IPOPT options.
    """

    name = "ipopt"

    def __init__(self, problem: MPCProblem, tol: float = 1e-10, options: dict | None = None) -> None:
        self.problem = problem
        self.tol = tol
        self.options = dict(options or {})
        self._solvers: dict[int, ca.Function] = {}

    def _solver(self, max_iterations: int) -> ca.Function:
        if max_iterations not in self._solvers:
            ipopt = {"print_level": 0, "max_iter": int(max_iterations), "tol": self.tol,
                     "acceptable_iter": 0, "sb": "yes"}
            ipopt.update(self.options)
            self._solvers[max_iterations] = ca.nlpsol(
                "ipopt_mpc", "ipopt", self.problem.nlp,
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
        kw = {"x0": np.clip(u0, prob.lbu, prob.ubu), "p": p, "lbx": prob.lbu, "ubx": prob.ubu}
        if prob.n_h:
            kw.update(lbg=-np.inf, ubg=0.0)
        sol = S(**kw)
        stats = S.stats()
        u = np.clip(np.asarray(sol["x"]).reshape(-1), prob.lbu, prob.ubu)
        J = prob.cost(u, p)
        h = prob.region_values(u, p)
        status = str(stats.get("return_status", "?"))
        ok = bool(np.all(np.isfinite(u)) and np.isfinite(J)) and status not in (
            "Invalid_Number_Detected", "Error_In_Step_Computation", "Not_Enough_Degrees_Of_Freedom",
        )
        return SolveResult(u=u, cost=J, h=h, iterations=int(stats.get("iter_count", 0)),
                           status=status, success=ok, solve_time=time.perf_counter() - t0)


def make_solver(problem: MPCProblem) -> GaussNewtonSQP | IpoptSolver:
    """The solver named by ``problem.settings.solver``."""
    if problem.settings.solver == "ipopt":
        return IpoptSolver(problem, options={"mu_init": 1e-3, "warm_start_init_point": "yes"})
    return GaussNewtonSQP(problem)
