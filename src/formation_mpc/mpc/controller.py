"""``FormationMPC``: the paper's stabilising MPC as a controller with a ``step`` method.

Each step follows eq. 12-13: solve the problem from the constructed guess, apply the first
interval of the plan, then build the next guess by shifting the plan one interval and filling
the last interval with the virtual terminal controller ``u = G^-1 K z`` evaluated on the
predicted terminal state (saturated to the limits). The terminal controller only ever shapes
this guess; it never drives a robot. The very first guess is zero input.

With ``warm_start="best"`` (the default) the solver starts instead from a roll-out of the
feed-forward law ``G^-1 (F u_ref + K z)`` when that plan's merit is
``settings.start_factor`` (:data:`BEST_START_FACTOR`, 10, by default) times lower than the
eq. 13 plan's. On the paper's scenarios this
changes the closed-loop cost by at most 0.01% (measured); off them it frees the closed loop
from a poor local minimum that the eq. 13 plan can otherwise hold it in (see the tests).

Whatever the optimizer does, :meth:`FormationMPC.step` returns a finite command within the
robot's limits. When the solver raises, fails, returns non-finite numbers, delivers its plan
after ``max_solve_time``, or returns a plan that leaves the terminal region (by more than
:data:`REGION_FALLBACK_TOL`) while the constructed plan keeps it, the command comes from the
first usable of: the constructed plan of eq. 13 from the previous step, the saturated
terminal controller at the current state, and a stop (``v = 0, w = 0``).
``StepInfo.fallback`` says which.

Every step also checks the paper's stability theorem (:mod:`formation_mpc.mpc.certificate`):
the cost of the plan applied against the previous one less its stage cost over the step,
the cost of the constructed plan of eq. 13 (the proof's bound) and, when the decrease
fails, which link of the proof broke (``StepInfo.certificate``, written as the last columns
of ``trajectory.csv``). Its numbers come from the compiled functions that solve the step.

With the built-in SQP solver and no ``max_solve_time``, the choice of first guess, the
iterations and the prediction of the result run as one CasADi call
(:meth:`~formation_mpc.mpc.sqp.GaussNewtonSQP.step_function`), which makes the same
decisions on the same numbers as the calls one by one (tested to be bit-identical); the
checks above and the fallbacks then run in Python as described.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_mpc.core.errors import ConfigurationError, LeaderError
from formation_mpc.core.robot import RobotSpec, arc_step, measured_poses, measured_time
from formation_mpc.formations.base import FormationModel
from formation_mpc.leaders.base import LeaderTrack
from formation_mpc.mpc.certificate import (
    CERTIFICATE_Z_FLOOR,
    AppliedStep,
    StepCertificate,
    certify_step,
)
from formation_mpc.mpc.problem import (
    GUESS_LAWS,
    IN_REGION_TOL,
    Avoidance,
    MPCProblem,
    MPCSettings,
    check_parts,
)
from formation_mpc.mpc.sqp import GaussNewtonSQP, SolveResult, StepResult, make_solver

__all__ = [
    "BEST_START_FACTOR",
    "REGION_FALLBACK_TOL",
    "FormationMPC",
    "LeaderPreview",
    "StepInfo",
    "sample_leader",
]

#: A plan whose terminal-region values exceed this is treated as leaving the region.
REGION_FALLBACK_TOL = 1e-3

_log = logging.getLogger(__name__)

#: With warm_start="best", the roll-out replaces the eq. 13 plan as the first guess only when
#: its merit is this many times lower (a trapped eq. 13 plan is orders of magnitude worse):
#: the default of ``MPCSettings.start_factor``.
BEST_START_FACTOR = 10.0


#: Solver statuses of a solve that stopped short of convergence for want of time or iterations.
_CAPPED = frozenset(("max_iterations", "time_budget"))

#: What :meth:`FormationMPC._solve` returns: the first guess taken, the result, the outputs
#: of ``finish_fn`` when the fused step made them, the bound (the constructed plan's cost and
#: whether it ends in the region), the fault and the status.
_Solved = tuple[
    str, SolveResult | None, list[NDArray[np.float64]] | None, tuple[float, bool], str, str
]


#: The names of a step's first guess (``StepInfo.extra["warm_start"]``), by the fused
#: step's index: eq. 13's plan, the feed-forward roll-out, an escape start (a stopped
#: follower near an obstacle, see :meth:`~formation_mpc.mpc.problem.MPCProblem._escape`).
FIRST_GUESSES = ("eq13", "rollout", "escape")


def sample_leader(
    leader: LeaderPreview, times: NDArray[np.float64], n_refs: int = 1
) -> LeaderTrack:
    """``leader.sample(times)``, checked: one sample of ``n_refs`` reference robots per time.

    Raises:
        LeaderError: ``sample`` raised, or returned something else than a
            :class:`~formation_mpc.leaders.base.LeaderTrack` of one row per time.
    """
    kind = type(leader).__name__
    try:
        track = leader.sample(times)
    except Exception as exc:
        raise LeaderError(kind, f"sample() raised {type(exc).__name__}: {exc}") from exc
    if not isinstance(track, LeaderTrack):
        raise LeaderError(
            kind, f"sample() returned a {type(track).__name__}, expected a LeaderTrack"
        )
    nq = times.shape[0]
    for part, value, width in (
        ("poses", track.poses, 3 * n_refs),
        ("inputs", track.inputs, 2 * n_refs),
    ):
        if np.shape(value) != (nq, width):
            raise LeaderError(
                kind,
                f"sample() returned {part} of shape {np.shape(value)} for {nq} times, "
                f"expected ({nq}, {width})",
            )
    return track


def _solved_of(step: StepResult) -> _Solved:
    """What :meth:`FormationMPC._solve` returns, from a fused step's result (``solve_step``)."""
    rolled, _, res, finish_out, bound = step
    return FIRST_GUESSES[rolled], res, finish_out, bound, "", res.status


#: What :meth:`FormationMPC._store_finish` returns.
_Finished = tuple[NDArray[np.float64], NDArray[np.float64], float, NDArray[np.float64], float, bool]


class LeaderPreview(Protocol):
    """Anything that can tell the leader's poses and inputs at given times."""

    def sample(self, times: ArrayLike) -> LeaderTrack:
        """Leader poses and inputs at ``times``."""
        ...


@dataclass(repr=False)
class StepInfo:
    """Diagnostics of one :meth:`FormationMPC.step`.

    Attributes:
        cost: Cost ``J`` (eq. 9) of the plan applied.
        iterations: Optimizer iterations.
        status: Solver status.
        solve_ms: Wall time spent in ``step`` (ms); stepped with others in one call
            (:func:`~formation_mpc.mpc.batch.step_many`), its own work and its share of
            the call.
        terminal_ok: Whether the predicted terminal state lies in the terminal region.
        predicted_poses: Predicted follower poses at the interval ends, ``(N + 1, nf, 3)``.
        predicted_errors: Predicted formation errors at the interval ends, ``(N + 1, nz)``.
        plan: The optimised inputs, ``(N, nf, 2)``.
        fallback: Which fallback produced the command: ``""`` when the optimizer's plan did,
            else ``"previous_plan"`` (the constructed plan of eq. 13 from the previous step,
            while it still starts with an interval the optimizer made: for at most ``N - 1``
            steps in a row) or ``"stop"`` (``v = 0, w = 0``), tried in that order.
        extra: Other per-step facts (the first guess used).
        certificate: The stability theorem checked at this step (``None``: not checked).
    """

    cost: float
    iterations: int
    status: str
    solve_ms: float
    terminal_ok: bool
    predicted_poses: NDArray[np.float64]
    predicted_errors: NDArray[np.float64]
    plan: NDArray[np.float64]
    fallback: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    certificate: StepCertificate | None = None

    def __repr__(self) -> str:
        """The scalar diagnostics and the arrays' shapes (not their contents)."""
        shapes = ", ".join(
            f"{name}=<{'x'.join(map(str, getattr(self, name).shape))} array>"
            for name in ("predicted_poses", "predicted_errors", "plan")
        )
        return (
            f"StepInfo(cost={self.cost:.6g}, iterations={self.iterations}, "
            f"status={self.status!r}, solve_ms={self.solve_ms:.3f}, "
            f"terminal_ok={self.terminal_ok}, fallback={self.fallback!r}, {shapes})"
        )

    def as_row(self) -> dict[str, Any]:
        """The scalar diagnostics written to ``trajectory.csv`` (the certificate's last)."""
        row: dict[str, Any] = {
            "cost": self.cost,
            "iterations": self.iterations,
            "status": self.status,
            "solve_ms": self.solve_ms,
            "terminal_ok": self.terminal_ok,
            "fallback": self.fallback,
        }
        if self.certificate is not None:
            row.update(self.certificate.as_row())
        return row


class FormationMPC:
    """The paper's MPC for one formation model (l-psi: one follower; l-l: both followers).

    Build it once; call :meth:`step` every ``settings.step`` seconds.

    Args:
        model: Formation model (carries the desired pattern and ``d``).
        robot: Followers' limits.
        settings: MPC settings.
        solver: Optional solver object with the ``solve`` interface of
            :mod:`formation_mpc.mpc.sqp` (default: the one ``settings.solver`` names).
        compile: Compile the problem's functions to C (cached on disk); ``False`` runs them
            in CasADi's virtual machine (same results, slower, no compiler needed).
        avoidance: Soft collision-avoidance terms (one-follower models only); neighbours
            and obstacles are then passed to :meth:`step_with_track`.
        problem: A problem built for another controller of the same model kind and
            settings, to share (the desired pattern is a parameter, so robots of one kind
            share one compiled problem); ``compile`` and ``avoidance`` are then ignored.
        guess_law: Overrides ``settings.guess_law``, the law that fills the last interval
            of the constructed plan (eq. 13): ``"auto"`` (by the horizon, see
            :class:`MPCSettings`), ``"paper"``, the terminal controller
            ``G^-1 K z``; ``"feedforward"``, ``G^-1 (F u_ref + K z)`` (the published plan's),
            which holds ``z = 0`` where the paper's law stops the robot and lets the leader
            carry the state out of the terminal region. The paper's algorithm is
            ``"paper"``.
        side: For a model with mirror-image slots (a team's l-l link, whose two distances
            are met on either side of its refs' line): the side its slot is on, +1 left,
            -1 right (:func:`~formation_mpc.formations.patterns.slot_sides`), or 0
            (default): the side the follower is on at its first step.

    Raises:
        ConfigurationError: ``guess_law`` is neither, a shared ``problem`` does not fit,
            a part is not of its type, or ``robot.d`` differs from the model's ``d``.
    """

    name = "mpc"

    def __init__(
        self,
        model: FormationModel,
        robot: RobotSpec,
        settings: MPCSettings,
        solver: Any = None,
        compile: bool = True,
        avoidance: Avoidance | None = None,
        problem: MPCProblem | None = None,
        guess_law: str | None = None,
        side: int = 0,
    ) -> None:
        check_parts(model, robot, settings, avoidance)
        if side not in (-1, 0, 1):
            raise ConfigurationError("side", f"must be -1, 0 or 1, got {side!r}")
        #: For a model with mirror-image slots (a team's l-l link): the side of its refs'
        #: line the follower holds, +1 left, -1 right, or 0 (default): the side it is on at
        #: its first step (see ``MPCProblem.side_held``).
        self.side = side
        if guess_law is not None and guess_law != settings.guess_law:
            if guess_law not in GUESS_LAWS:
                raise ConfigurationError(
                    "guess_law", f"must be one of {', '.join(GUESS_LAWS)}, got {guess_law!r}"
                )
            settings = dataclasses.replace(settings, guess_law=guess_law)  # they say which
        #: The law in use (``settings.guess_law`` with ``"auto"`` resolved).
        self.guess_law = settings.guess_law_used
        self.model = model
        self.robot = robot
        self.settings = settings
        if problem is None:
            problem = MPCProblem(model, robot, settings, compile=compile, avoidance=avoidance)
        elif (problem.model.name, problem.model.nz) != (model.name, model.nz) or (
            # The guess law shapes only the controller's next first guess, not the problem.
            dataclasses.replace(problem.settings, guess_law=settings.guess_law) != settings
        ):
            raise ConfigurationError(
                "problem", "a shared problem must have this model's kind and settings"
            )
        self.problem = problem
        self.solver = solver if solver is not None else make_solver(self.problem)
        if isinstance(self.solver, GaussNewtonSQP):  # build the fused step now, not in step 1
            self.solver.step_function(settings.max_iterations)
        self._K = np.asarray(settings.K, dtype=float)
        self._warm_up()
        #: Absolute floor of the decrease test: the cost of errors of CERTIFICATE_Z_FLOOR in
        #: every state over the horizon.
        self.certificate_atol = (
            settings.horizon * float(np.sum(settings.P)) * CERTIFICATE_Z_FLOOR**2
        )
        self.reset()

    def _warm_up(self) -> None:
        """Evaluate the fused step once on a made-up problem, its result discarded.

        The first evaluation of a function pays once for its memory and for loading its
        code (measured at N = 10: 1.5 to 7 ms against 0.2 to 0.8 ms for the same call
        again); done here, that cost is part of the construction (about 5 ms more, also for
        a controller that shares its problem), not of the first control step. The solver
        keeps no state between calls, so nothing else changes.
        """
        solver = self.solver
        if not self._fused_applies():
            return  # as _solve_fused: such a solver is called step by step
        assert isinstance(solver, GaussNewtonSQP)
        prob, nf, nr = self.problem, self.model.n_followers, self.model.n_refs
        offsets = prob.quad_offsets
        # A reference robot driving along x at 0.1 m/s, the followers behind it.
        ref = np.column_stack([0.1 * offsets, np.zeros_like(offsets), np.zeros_like(offsets)])
        refs = np.hstack([ref - [0.5 * r, 0.0, 0.0] for r in range(nr)])
        inputs = np.tile([0.1, 0.0], (offsets.size, nr))
        poses = np.array([[-0.5 * (f + 1) - 0.5 * nr, 0.2 * (-1) ** f, 0.0] for f in range(nf)])
        try:
            p = prob.pack(poses, refs, inputs, desired=self.model.desired)
            solver.solve_step(
                np.zeros(prob.n_u),
                p,
                self._K,
                self.settings.max_iterations,
                self.settings.warm_start == "best",
                self.settings.start_factor,
            )
        except Exception:  # a warm-up only: the first step reports any real fault
            _log.debug("the controller's warm-up evaluation failed", exc_info=True)

    def reset(self) -> None:
        """Forget the warm start: the next guess is zero input (the paper's first guess)."""
        self._guess = np.zeros(self.problem.n_u)
        self._has_previous = False
        #: Steps in a row whose command came from a fallback (see _previous_plan_left).
        self._fallback_run = 0
        self._side_start = float(self.side)
        #: The plan applied at the last step, ``(N, nf, 2)`` (zeros before the first step).
        self.last_plan = np.zeros((self.problem.N, self.model.n_followers, 2))
        #: That plan shifted by one interval, the last filled with the feed-forward law
        #: ``G^-1 (F u_ref + K z)`` at the predicted terminal state: what the robot is
        #: expected to do next, for robots that follow it.
        self.published = np.zeros((self.problem.N, self.model.n_followers, 2))
        self.last_result: SolveResult | None = None
        #: The step before, for the next step's certificate (``None`` before the first).
        self._applied: AppliedStep | None = None
        #: Whether the guess's last interval is not the unsaturated terminal law.
        self._guess_cut = False
        nf = self.model.n_followers
        self._in_flight = deque(np.zeros((nf, 2)) for _ in range(int(self.settings.input_delay)))

    @property
    def guess(self) -> NDArray[np.float64]:
        """The constructed guess (eq. 13) the next :meth:`step` starts from, ``(N, nf, 2)``."""
        return self._guess.reshape(self.problem.N, self.model.n_followers, 2).copy()

    def preview_times(self, t: float) -> NDArray[np.float64]:
        """Times at which :meth:`step` needs the leader: the quadrature instants of the horizon.

        The horizon is ``[t, t + T]``; with ``input_delay`` steps it begins when the command
        of this step takes effect, ``input_delay`` steps after ``t``.
        """
        delay = int(self.settings.input_delay) * self.problem.dt
        return t + delay + self.problem.quad_offsets

    def step(
        self, t: float, poses: ArrayLike, leader: LeaderPreview
    ) -> tuple[NDArray[np.float64], StepInfo]:
        """One control step.

        Args:
            t: Current time (s).
            poses: Measured follower poses, ``(n_followers, 3)``.
            leader: Leader preview (a :class:`~formation_mpc.leaders.Leader`, or any object
                with ``sample(times) -> LeaderTrack``).

        Returns:
            The commands ``(n_followers, 2)``, within the robot's limits, and diagnostics.

        Raises:
            ConfigurationError: ``poses`` does not hold ``n_followers`` poses.
            LeaderError: ``leader.sample`` raised, or returned the wrong number of samples.
        """
        t_start = time.perf_counter()
        t = measured_time(t)
        track = self._preview(leader, self.preview_times(t))
        return self.step_with_track(poses, track, t_start)  # which checks the poses

    def _preview(self, leader: LeaderPreview, times: NDArray[np.float64]) -> LeaderTrack:
        """The leader sampled at ``times``; a :class:`LeaderError` unless one sample per time."""
        return sample_leader(leader, times, self.model.n_refs)

    def step_with_track(
        self,
        poses: ArrayLike,
        track: LeaderTrack,
        t_start: float | None = None,
        neighbors: NDArray[np.float64] | None = None,
        obstacles: NDArray[np.float64] | None = None,
    ) -> tuple[NDArray[np.float64], StepInfo]:
        """:meth:`step` with the leader already sampled at :meth:`preview_times`.

        Args:
            poses: Measured follower poses, ``(n_followers, 3)``.
            track: The reference robot(s) at :meth:`preview_times` (for several reference
                robots, their poses and inputs side by side in each row).
            t_start: When the step began (for ``solve_ms``).
            neighbors: With avoidance: neighbours' predicted centres, ``(2N + 1, n, 2)``.
            obstacles: With avoidance: obstacles ``(m, 3)`` as ``x, y, radius``.

        Raises:
            ConfigurationError: ``poses`` is not ``n_followers`` poses, or the track or the
                neighbours do not have the problem's number of instants.
        """
        t_start = time.perf_counter() if t_start is None else t_start
        p = self._pack(self._ahead(poses), track, neighbors, obstacles)
        return self._conclude(p, self._solve(self._guess, p), t_start)

    def _ahead(self, poses: ArrayLike) -> NDArray[np.float64]:
        """The measured poses checked, and where the commands in flight take them.

        With ``input_delay``, the commands already sent act before this step's does: the
        plan starts from the poses they lead to (exactly, on the unicycle model).
        """
        ahead = measured_poses(poses, self.model.n_followers)
        for cmd in self._in_flight:
            ahead = arc_step(ahead, cmd, self.problem.dt)
        return ahead

    def _pack(
        self,
        poses: NDArray[np.float64],
        track: LeaderTrack,
        neighbors: NDArray[np.float64] | None,
        obstacles: NDArray[np.float64] | None,
    ) -> NDArray[np.float64]:
        """The problem's parameters at this step (see :meth:`step_with_track`)."""
        p = self.problem.pack(
            poses,
            track.poses,
            track.inputs,
            desired=self.model.desired,
            neighbors=neighbors,
            obstacles=obstacles,
            last_command=self.last_plan[0],
            side_start=self._side_start,
        )
        if self._side_start == 0.0 and self.problem.has_side and np.all(np.isfinite(p)):
            # No side given (self.side): the side of its refs' line the follower starts on,
            # held from now on (see MPCProblem.side_held).
            self._side_start = float(self.problem.numeric("side_fn")(p)[0][0])
        return p

    def _conclude(
        self,
        p: NDArray[np.float64],
        solved: _Solved,
        t_start: float,
        solve_ms: float | None = None,
    ) -> tuple[NDArray[np.float64], StepInfo]:
        """The step's command and diagnostics from its solve (the checks and fallbacks).

        ``solved`` is what :meth:`_solve` returns for ``p``; ``solve_ms`` (default: the
        time since ``t_start``) goes into the diagnostics.
        """
        prob = self.problem
        nf = self.model.n_followers
        constructed = self._guess  # eq. 13's plan for this step (the fallback's first choice)
        bound_cut = self._guess_cut
        start, res, finish_out, bound, fault, status = solved
        self.last_result = res
        plan: NDArray[np.float64] | None = None
        fallback = ""
        if res is not None:
            budget = self.settings.max_solve_time
            if not res.success or not np.isfinite(res.u).all():
                fault = "solver_failed"
            elif budget is not None and res.solve_time > budget:
                fault = "time_budget"
            elif self._outside_region(res.h, REGION_FALLBACK_TOL) and self._previous_plan_left():
                # The optimised plan clearly leaves the terminal region: prefer the
                # constructed plan of eq. 13 if that one keeps it. (Small violations of an
                # unconverged plan are left alone: replaying old plans for them was seen to
                # lock a follower into a 3-step cycle.) The bound says whether it keeps it.
                if bound[1]:
                    fault = "terminal_region"
            if not fault:
                plan = res.u.reshape(prob.N, nf, 2)
        if plan is None:
            plan, fallback = self._fallback_plan(constructed)
            finished = self._finish(plan, p)
        elif finish_out is not None:  # the fused step already finished the optimised plan
            finished = self._store_finish(finish_out)
        else:
            finished = self._finish(plan, p)
        self.last_plan = self.robot.saturate(plan)
        command = self.last_plan[0].copy()
        if self._in_flight:  # sent now, it acts input_delay steps from now
            self._in_flight.popleft()
            self._in_flight.append(command.copy())
        # Whether an optimised plan was ever applied: the previous plan after a stop with
        # none before it is only zeros, and not "previous_plan".
        self._has_previous = self._has_previous or not fallback
        self._fallback_run = self._fallback_run + 1 if fallback else 0
        if finished is None:  # even the prediction failed (non-finite state): hold the plan
            pred_poses = np.full((prob.N + 1, nf, 3), np.nan)
            pred_err = np.full((prob.N + 1, self.model.nz), np.nan)
            cost, h = float("nan"), np.full(prob.n_h, np.nan)
            self._guess = np.concatenate([plan[1:], plan[-1:]], axis=0).reshape(-1)
            stage, self._guess_cut = float("nan"), True
        else:
            pred_poses, pred_err, cost, h, stage, self._guess_cut = finished
        terminal_ok = bool(not self._outside_region(h)) if h.size else True
        certificate = self._certify(cost, stage, bound, bound_cut, fallback, terminal_ok, res)
        info = StepInfo(
            cost=cost,
            iterations=0 if res is None else res.iterations,
            status=status if not fault or status == fault else f"{fault}: {status}",
            solve_ms=(time.perf_counter() - t_start) * 1e3 if solve_ms is None else solve_ms,
            terminal_ok=terminal_ok,
            predicted_poses=pred_poses,
            predicted_errors=pred_err,
            plan=plan,
            fallback=fallback,
            extra={"warm_start": start},
            certificate=certificate,
        )
        return command, info

    def _solve(self, constructed: NDArray[np.float64], p: NDArray[np.float64]) -> _Solved:
        """Solve from the first guess: (start, result, finish outputs, bound, fault, status).

        The bound is the constructed plan's cost and whether it ends in the terminal region
        (every value at most ``IN_REGION_TOL``; the fallback to that plan, and the
        certificate, go by it); the finish outputs are ``None`` unless the fused step
        produced them.
        """
        if (fused := self._solve_fused(p)) is not None:
            return fused
        bound = self._bound_of(constructed, p)
        if not np.all(np.isfinite(p)):
            status = "non-finite measurement or leader state"
            return "eq13", None, None, bound, "non_finite_input", status
        guess, start = self._first_guess(p)
        try:
            res = self.solver.solve(
                guess, p, self.settings.max_iterations, self.settings.max_solve_time
            )
        except Exception as exc:  # any solver fault falls back; the robot gets a command
            return (
                start,
                None,
                None,
                bound,
                "solver_error",
                f"solver raised {type(exc).__name__}: {exc}",
            )
        return start, res, None, bound, "", res.status

    def _bound_of(self, plan: NDArray[np.float64], p: NDArray[np.float64]) -> tuple[float, bool]:
        """Cost of ``plan`` and whether it ends in the region (NaN, no: parameters not finite).

        The fused step computes the same in its one call.
        """
        if not np.all(np.isfinite(p)):
            return float("nan"), False
        J, h = self.problem.numeric("merit_parts_fn")(plan, p)
        return float(J[0]), bool(np.sum(h <= IN_REGION_TOL) == h.size)

    def _certify(
        self,
        cost: float,
        stage: float,
        bound: tuple[float, bool],
        bound_cut: bool,
        fallback: str,
        terminal_ok: bool,
        res: SolveResult | None,
    ) -> StepCertificate:
        """This step's certificate; remembers what the next step's needs."""
        certificate = certify_step(
            self._applied, cost, stage, *bound, bound_cut, fallback, self.certificate_atol
        )
        capped = res is not None and res.status in _CAPPED
        self._applied = AppliedStep(cost, stage, terminal_ok, capped)
        return certificate

    def _solve_fused(self, p: NDArray[np.float64]) -> _Solved | None:
        """First guess, solve and finish in one call, when the solver offers it.

        Used with the built-in SQP solver (its own ``solve``, not a replacement) and no
        ``max_solve_time`` (the budget is checked between iterations, so that path runs
        them one by one). Returns ``None`` when it does not apply or the call raised: the
        step is then taken by parts, which retries with the backup QP solver and reports
        any fault. The call changes no state of the controller.
        """
        solver = self.solver
        if not self._fused_applies() or not np.all(np.isfinite(p)):
            return None
        assert isinstance(solver, GaussNewtonSQP)
        try:
            step = solver.solve_step(
                self._guess,
                p,
                self._K,
                self.settings.max_iterations,
                self.settings.warm_start == "best",
                self.settings.start_factor,
            )
        except Exception:  # the step by parts then retries and reports it
            return None
        return _solved_of(step)

    def _fused_applies(self) -> bool:
        """Whether a step may be taken by the solver's fused step (see :meth:`_solve_fused`)."""
        solver = self.solver
        if not isinstance(solver, GaussNewtonSQP) or self.settings.max_solve_time is not None:
            return False
        # A subclass or an instance that replaces solve() gets it called, step by step.
        return type(solver).solve is GaussNewtonSQP.solve and "solve" not in vars(solver)

    def _first_guess(self, p: NDArray[np.float64]) -> tuple[NDArray[np.float64], str]:
        """The plan the solver starts from: eq. 13's, or the feed-forward roll-out if better."""
        guess = self._guess
        if self.settings.warm_start != "best" or not np.all(np.isfinite(p)):
            return guess, "eq13"
        rho = getattr(self.solver, "penalty", 10.0)
        roll, mg, mr, _, _, esc = self.problem.numeric("start_fn")(guess, p, self._K, rho)
        if not np.all(np.isfinite(roll)):
            return guess, "eq13"
        m_guess, m_roll = float(mg[0]), float(mr[0])
        if np.isfinite(m_roll) and not (m_guess <= self.settings.start_factor * m_roll):
            return roll, FIRST_GUESSES[1 + int(esc[0])]
        return guess, "eq13"

    @staticmethod
    def _outside_region(h: NDArray[np.float64], tol: float = IN_REGION_TOL) -> bool:
        return bool(h.size) and not bool((h <= tol).all())

    def _previous_plan_left(self) -> bool:
        """Whether the previous plan still has an interval the optimizer made to apply.

        After ``j`` steps in a row whose command came from a fallback, the constructed plan
        of eq. 13 starts with interval ``j + 1`` of the last optimised plan; from ``j = N -
        1`` on it would only hold the terminal law's intervals, evaluated on predicted
        states, which never drive a robot.
        """
        return self._has_previous and self._fallback_run < self.problem.N - 1

    def _fallback_plan(self, guess: NDArray[np.float64]) -> tuple[NDArray[np.float64], str]:
        """The documented order: the previous plan while it has optimised intervals, stop."""
        prob, nf = self.problem, self.model.n_followers
        if self._previous_plan_left() and np.all(np.isfinite(guess)):
            return guess.reshape(prob.N, nf, 2).copy(), "previous_plan"
        return np.zeros((prob.N, nf, 2)), "stop"

    def _finish(self, plan: NDArray[np.float64], p: NDArray[np.float64]) -> _Finished | None:
        """Predict the applied plan and store the next guess (eq. 13)."""
        prob = self.problem
        if not np.all(np.isfinite(p)):
            return None
        return self._store_finish(prob.numeric("finish_fn")(plan.reshape(-1), p, self._K))

    def _store_finish(self, outputs: list[NDArray[np.float64]]) -> _Finished:
        """Keep the next guess and the published plan of ``finish_fn``'s outputs.

        Returns:
            Predicted poses and errors, cost and region values of the plan, the stage
            integral of its first interval, and whether the next guess's last interval is
            not the unsaturated terminal law.
        """
        prob, nf = self.problem, self.model.n_followers
        node_poses, node_z, J, h, nxt, published, cert = outputs
        feedforward = self.guess_law == "feedforward"
        self._guess = published if feedforward else nxt
        self.published = published.reshape(prob.N, nf, 2)
        pred_poses = node_poses.T.reshape(prob.N + 1, nf, 3)
        pred_err = node_z.T
        cut = bool(cert[2] if feedforward else cert[1])
        return pred_poses, pred_err, float(J[0]), h, float(cert[0]), cut
