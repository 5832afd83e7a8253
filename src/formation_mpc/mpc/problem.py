"""The optimal control problem of the paper (eq. 9-11, 15, 21, 27), built once in CasADi.

Decision variables are the followers' inputs, piecewise constant over the ``N = T / delta``
intervals of the horizon. The followers' poses are predicted exactly (the closed-form arc
of a constant input, :func:`formation_mpc.core.robot.arc_step_sym`) and the formation error is
formed from them and the leader's previewed poses with the model's own geometry; this is the
error model ``z' = -G u + F u_i`` integrated exactly, and it also closes for the l-l model,
whose error equations alone do not (MODEL_NOTES). The stage cost ``z'Pz`` is integrated over
each interval with Simpson's rule (start, middle and end of the interval), so the cost is
written as a sum of squares ``J = ||r(u)||^2``:

    J = 1/2 z_N' S z_N + sum_k w_k z(tau_k)' P z(tau_k),   w_k: Simpson weights

and the terminal region is ``h(z_N, psi_N, w_i(t + T)) <= 0``.

The parameter vector holds everything that changes from step to step: the followers'
measured poses, the leader's poses at the ``2N + 1`` quadrature instants, the leader's input
at ``t + T`` and the desired pattern. :class:`MPCProblem` is the description; solvers
(:mod:`formation_mpc.mpc.sqp`) take it as it is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_mpc.core.errors import ConfigurationError, check_kinds
from formation_mpc.core.robot import RobotSpec, arc_step_sym
from formation_mpc.formations.base import FormationModel, check_stability_condition
from formation_mpc.mpc.codegen import CompileInfo, compile_functions
from formation_mpc.mpc.fastcall import NumericFunction
from formation_mpc.mpc.shooting import ShootingQP

__all__ = [
    "DENSE_MAX_INPUTS",
    "GUESS_LAWS",
    "IN_REGION_TOL",
    "PAPER_MAX_INTERVALS",
    "QP_FORMS",
    "MPCProblem",
    "MPCSettings",
]

#: Terminal-region values up to this count as inside (the QP's tolerance is 1e-10).
IN_REGION_TOL = 1e-6

#: Values of :attr:`MPCSettings.guess_law` (``"auto"`` resolves to one of the others).
GUESS_LAWS = ("auto", "paper", "feedforward")

#: With ``guess_law="auto"`` and ``region_penalty=None``, horizons of up to this many
#: intervals (the paper's 10) take the paper's settings, longer ones those for long horizons
#: (measured, ``benchmarks/bench_horizon.py``: at 10 intervals the paper's land on the
#: converged closed-loop cost and the long-horizon ones cost l-l 1.2% more; from 20 to 100
#: intervals the long-horizon ones land on it and the paper's miss it by up to 87%).
PAPER_MAX_INTERVALS = 10

#: The region penalty of :attr:`MPCSettings.region_penalty` up to and beyond
#: :data:`PAPER_MAX_INTERVALS`.
REGION_PENALTY_SHORT = 10.0
REGION_PENALTY_LONG = 1.0

#: Values of :attr:`MPCSettings.qp`.
QP_FORMS = ("auto", "dense", "structured")

#: With ``qp="auto"``, problems of up to this many inputs over the horizon (``N`` times two
#: per follower) use the dense QP, larger ones the structured one. Measured
#: (``benchmarks/bench_horizon.py``): the two take about as long per step at l-l's N = 15
#: to 20 (60 to 80 inputs) and l-psi's N = 30 (60); the paper's N = 10 is dense.
DENSE_MAX_INPUTS = 60


def _all_finite(x: ca.SX) -> ca.SX:
    """1 when every entry of ``x`` is finite, else 0 (NaN fails every comparison)."""
    finite = ca.fabs(x) < ca.inf
    out = finite[0]
    for k in range(1, x.numel()):
        out = ca.logic_and(out, finite[k])
    return out


def _combined(infos: list[CompileInfo]) -> CompileInfo:
    """One :class:`CompileInfo` for several libraries: compiled only if all of them are."""
    reasons = [i.reason for i in infos if i.reason]
    return CompileInfo(
        compiled=all(i.compiled for i in infos),
        cached=all(i.cached for i in infos),
        seconds=sum(i.seconds for i in infos),
        library=";".join(i.library for i in infos if i.library),
        reason="; ".join(reasons),
    )


def _items(values: object) -> list[object]:
    """The items of a sequence, or ``[values]`` for anything that is not one."""
    if isinstance(values, list | tuple | np.ndarray):
        return list(values)
    return [values]


@dataclass(frozen=True)
class MPCSettings:
    """Settings of the paper's MPC (section 5 values as defaults).

    Attributes:
        horizon: Prediction horizon ``T`` (s).
        step: Control interval ``delta`` (s); must divide ``horizon``.
        max_iterations: Optimizer iterations per step (the paper: 5).
        P: Stage weights (diagonal), one per formation state.
        S: Terminal weights (diagonal).
        K: Terminal-controller gains (diagonal).
        terminal_region: Whether the terminal-region constraint is imposed.
        solver: ``"sqp"`` (Gauss-Newton SQP, the default) or ``"ipopt"``.
        warm_start: ``"paper"``: every step starts from the constructed plan of eq. 13 (the
            previous plan shifted, the terminal law filling the last interval). ``"best"``
            (default): also roll out the feed-forward law ``G^-1 (F u_ref + K z)`` from the
            measured state and start from it when its merit (cost plus penalised
            terminal-region violation) is ``start_factor`` times lower.
        rate_weight: Weights ``(r_v, r_w)`` of a penalty on the change of each input from
            one interval to the next (the first against the last command applied),
            ``r dt (u_n - u_{n-1})^2``. The paper has none (``(0, 0)``, the default); a small
            one smooths the headings, which long chains of followers amplify.
        input_delay: Whole steps between a command and its execution on the robots. With a
            delay, :meth:`FormationMPC.step` predicts the poses at the time its command will
            act, from the commands already sent, and plans from there.
        max_solve_time: Optional per-step time budget (s).
        qp: How the SQP's Gauss-Newton QP is formed and solved: ``"dense"`` (condensed on
            the inputs, DAQP; fastest for short horizons, but its matrices and generated
            code grow with ``N^2`` to ``N^3``), ``"structured"`` (stage-wise with the
            predicted states as variables, HPIPM's Riccati-based solver; linear in ``N``,
            see :mod:`formation_mpc.mpc.shooting`) or ``"auto"`` (default): dense up to
            :data:`DENSE_MAX_INPUTS` inputs over the horizon (l-psi: 30 intervals, l-l:
            15), structured beyond. Both take the same
            steps (up to the QP solvers' tolerances); the paper's horizon (N = 10) is dense.
        guess_law: The law that fills the last interval of the constructed plan (eq. 13)
            that the next step starts from: ``"auto"`` (default): ``"paper"`` for up to
            :data:`PAPER_MAX_INTERVALS` intervals, ``"feedforward"`` beyond; ``"paper"``, the
            terminal controller
            ``G^-1 K z``; ``"feedforward"``, ``G^-1 (F u_ref + K z)``, which holds the
            pattern where the paper's law stops the robot for that interval. With the
            iteration cap and long horizons the paper's law leaves the shifted plan outside
            the terminal region, so that a ``warm_start="best"`` step restarts from the
            roll-out and the iterations never build on each other; the feed-forward tail
            keeps them building (``benchmarks/bench_horizon.py``). The terminal controller
            still never drives a robot.
        region_penalty: The SQP's l1 penalty on terminal-region violation (its merit and
            the QP's slacks); ``None`` (default): :data:`REGION_PENALTY_SHORT` (10) for up to
            :data:`PAPER_MAX_INTERVALS` intervals, :data:`REGION_PENALTY_LONG` (1) beyond.
            At long horizons a large one lets the line search
            take only short steps while the plan is far from converged (the full step's
            second-order violation of the region outweighs its decrease of the cost), so
            the capped iterations fall behind; 1 lands them on the converged closed loop
            there (``benchmarks/bench_horizon.py``). At the paper's 10 intervals 10 holds
            the region more often (l-l: 198 of 200 steps against 195 with 1).
        start_factor: With ``warm_start="best"``, how many times lower the roll-out's merit
            must be for a step to start from it, >= 1 (default 10: on the paper's scenarios
            the roll-out is then taken only where the constructed plan is trapped, and the
            closed-loop cost changes by at most 0.01%). 1 takes whichever is lower; team
            scenarios default to it (see ``docs/settings.md``).
        escape: With obstacle slots (teams' avoidance), offer a follower stopped facing
            an obstacle the turn-then-drive first guesses of
            :meth:`MPCProblem._escape` (default off; teams with obstacles default to on).
    """

    horizon: float = 2.0
    step: float = 0.2
    max_iterations: int = 5
    P: tuple[float, ...] = (0.5, 0.5)
    S: tuple[float, ...] = (1.0, 1.0)
    K: tuple[float, ...] = (0.8, 0.8)
    terminal_region: bool = True
    solver: str = "sqp"
    max_solve_time: float | None = None
    warm_start: str = "best"
    input_delay: int = 0
    rate_weight: tuple[float, float] = (0.0, 0.0)
    qp: str = "auto"
    guess_law: str = "auto"
    region_penalty: float | None = None
    start_factor: float = 10.0
    escape: bool = False

    #: Most prediction intervals a horizon may hold; more is surely a typo.
    max_intervals = 10_000
    #: Most optimizer iterations per step: each is unrolled into the step's compiled
    #: function (10**5 took 5.7 s and 290 MB to build; scenario files allow 100).
    max_iterations_limit = 1_000

    @staticmethod
    def _g(value: float) -> str:
        """A number as the messages show it (six significant digits)."""
        return format(value, ".6g")

    def __post_init__(self) -> None:
        """Check every setting the formation model does not decide (see :meth:`validate`).

        Raises:
            ConfigurationError: Naming the first bad setting as ``mpc.<key>`` (the scenario
                file's path), with the message a scenario file's reader gets.
        """
        self._check_types()
        for key, value in (("horizon", self.horizon), ("step", self.step)):
            if not (np.isfinite(value) and value > 0):
                raise ConfigurationError(f"mpc.{key}", f"must be > 0 s, got {self._g(value)}")
        ratio = self.horizon / self.step
        if not np.isfinite(ratio) or ratio > self.max_intervals:
            raise ConfigurationError(
                "mpc.step",
                f"horizon/step = {self._g(ratio)} intervals; at most {self.max_intervals}",
            )
        n = round(ratio)
        if n < 1 or abs(n * self.step - self.horizon) > 1e-9 * self.horizon:
            raise ConfigurationError(
                "mpc.step",
                f"must divide the horizon {self._g(self.horizon)} s into whole intervals, "
                f"got step {self._g(self.step)} s (horizon/step = {self._g(ratio)})",
            )
        if int(self.max_iterations) != self.max_iterations or self.max_iterations < 1:
            raise ConfigurationError(
                "mpc.max_iterations", f"must be an integer >= 1, got {self.max_iterations}"
            )
        if self.max_iterations > self.max_iterations_limit:
            raise ConfigurationError(
                "mpc.max_iterations",
                f"must be at most {self.max_iterations_limit} (each iteration is unrolled into "
                f"the step's compiled function), got {self.max_iterations}",
            )
        if int(self.input_delay) != self.input_delay or self.input_delay < 0:
            raise ConfigurationError(
                "mpc.input_delay",
                "must be a whole number of control steps >= 0 (0 = no delay), "
                f"got {self.input_delay}",
            )
        budget = self.max_solve_time
        if budget is not None and not (np.isfinite(budget) and budget > 0):
            raise ConfigurationError("mpc.max_solve_time", f"must be > 0 s, got {self._g(budget)}")
        if self.solver not in ("sqp", "ipopt"):
            raise ConfigurationError("mpc.solver", f"must be 'sqp' or 'ipopt', got {self.solver!r}")
        if self.qp not in QP_FORMS:
            raise ConfigurationError(
                "mpc.qp", f"must be one of {', '.join(QP_FORMS)}, got {self.qp!r}"
            )
        rho = self.region_penalty
        if rho is not None and not (np.isfinite(rho) and rho > 0):
            raise ConfigurationError("mpc.region_penalty", f"must be > 0, got {self._g(rho)}")
        if self.guess_law not in GUESS_LAWS:
            raise ConfigurationError(
                "mpc.guess_law",
                f"must be one of {', '.join(GUESS_LAWS)}, got {self.guess_law!r}",
            )
        factor = self.start_factor
        if not (np.isfinite(factor) and factor >= 1):
            raise ConfigurationError("mpc.start_factor", f"must be >= 1, got {self._g(factor)}")
        if self.warm_start not in ("paper", "best"):
            raise ConfigurationError(
                "mpc.warm_start", f"must be 'paper' or 'best', got {self.warm_start!r}"
            )
        self._check_weights()

    def _check_types(self) -> None:
        """Refuse a value of the wrong type, before a range check misreads it."""

        def number(value: object) -> bool:
            return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
                value, bool | np.bool_
            )

        for key in ("horizon", "step", "max_iterations", "input_delay", "start_factor"):
            value = getattr(self, key)
            if not number(value):
                raise ConfigurationError(f"mpc.{key}", f"must be a number, got {value!r}")
        for key in ("max_solve_time", "region_penalty"):
            value = getattr(self, key)
            if value is not None and not number(value):
                raise ConfigurationError(f"mpc.{key}", f"must be a number or None, got {value!r}")
        for key in ("terminal_region", "escape"):
            value = getattr(self, key)
            if not isinstance(value, bool | np.bool_):
                raise ConfigurationError(f"mpc.{key}", f"must be True or False, got {value!r}")
        for key in ("P", "S", "K", "rate_weight"):
            values = getattr(self, key)
            sequence = isinstance(values, list | tuple | np.ndarray)
            if not sequence or not all(number(v) for v in _items(values)):
                raise ConfigurationError(f"mpc.{key}", f"must be a list of numbers, got {values!r}")

    def _check_weights(self) -> None:
        for key, values in (("P", self.P), ("S", self.S), ("K", self.K)):
            for i, value in enumerate(values):
                if not (np.isfinite(value) and value > 0):
                    raise ConfigurationError(
                        f"mpc.{key}[{i}]", f"must be > 0, got {self._g(value)}"
                    )
        if len(self.rate_weight) != 2:
            raise ConfigurationError(
                "mpc.rate_weight", f"must be 2 weights [r_v, r_w], got {len(self.rate_weight)}"
            )
        for i, value in enumerate(self.rate_weight):
            if not (np.isfinite(value) and value >= 0):
                raise ConfigurationError(
                    f"mpc.rate_weight[{i}]", f"must be >= 0, got {self._g(value)}"
                )

    @property
    def long_horizon(self) -> bool:
        """Whether the horizon is longer than the paper's (:data:`PAPER_MAX_INTERVALS`)."""
        return self.n_intervals > PAPER_MAX_INTERVALS

    @property
    def guess_law_used(self) -> str:
        """:attr:`guess_law` with ``"auto"`` resolved by the horizon."""
        if self.guess_law != "auto":
            return self.guess_law
        return "feedforward" if self.long_horizon else "paper"

    @property
    def region_penalty_used(self) -> float:
        """:attr:`region_penalty` with ``None`` resolved by the horizon."""
        if self.region_penalty is not None:
            return float(self.region_penalty)
        return REGION_PENALTY_LONG if self.long_horizon else REGION_PENALTY_SHORT

    @property
    def n_intervals(self) -> int:
        """``N = horizon / step`` (validated to be a whole number)."""
        return round(self.horizon / self.step)

    def qp_form(self, nu: int) -> str:
        """The QP form :attr:`qp` resolves to for ``nu`` inputs per interval.

        Returns:
            ``"dense"`` or ``"structured"``.
        """
        if self.qp != "auto":
            return self.qp
        return "dense" if self.n_intervals * nu <= DENSE_MAX_INPUTS else "structured"

    def validate(self, nz: int) -> None:
        """Check the settings against a formation model of ``nz`` states.

        One weight per state, the stability condition ``P - (SK+KS)/2 <= 0`` and, for the
        l-l model (``nz = 4``), the terminal region's ``s1 = s3``; the rest is checked at
        construction.

        Raises:
            ConfigurationError: Naming the first bad setting (``mpc.P``, ``mpc.S``, ...).
        """
        for key, values in (("P", self.P), ("S", self.S), ("K", self.K)):
            if len(values) != nz:
                raise ConfigurationError(f"mpc.{key}", f"needs {nz} values, got {len(values)}")
        check_stability_condition(self.P, self.S, self.K)
        s1, s3 = (self.S[0], self.S[2]) if nz == 4 else (0.0, 0.0)
        if abs(s1 - s3) > 1e-12 * max(abs(s1), abs(s3)):
            raise ConfigurationError(
                "mpc.S",
                "the l-l terminal region (eq. 27) needs s1 = s3, i.e. S[0] == S[2]; "
                f"got S[0] = {self._g(self.S[0])}, S[2] = {self._g(self.S[2])}",
            )


@dataclass(frozen=True)
class Avoidance:
    """Soft collision-avoidance terms for a follower that plans alone (one robot per MPC).

    The plan's centre must stay ``safety_radius`` (plus ``margin``) from each neighbour's
    predicted centre and outside each circular obstacle (its radius plus
    ``safety_radius / 2``, plus ``margin``); violations are
    penalised in the cost at every quadrature instant with ``weight * violation^2`` (a soft
    constraint, so the problem stays feasible), and reported by the simulator.

    Attributes:
        safety_radius: Smallest allowed distance between two robots' centres (m).
        weight: Penalty weight of a violation (per m^2 s).
        n_neighbors: Neighbour slots in the problem (unused slots are parked far away).
        n_obstacles: Obstacle slots in the problem.
        margin: Extra distance (m) the plans keep beyond those clearances, so that the
            small violations a soft constraint allows stay outside the true limits.
    """

    safety_radius: float = 0.3
    weight: float = 1000.0
    n_neighbors: int = 4
    n_obstacles: int = 0
    margin: float = 0.05

    #: Where an unused neighbour or obstacle slot is parked (m).
    far = 1.0e6


def check_parts(model: object, robot: object, settings: object, avoidance: object = None) -> None:
    """That the parts of a problem are of their kinds and agree on the hand point.

    Raises:
        ConfigurationError: A part of another type, or ``robot.d`` differing from the
            model's ``d`` (the model's would be used, silently).
    """
    check_kinds(
        ("model", model, FormationModel),
        ("robot", robot, RobotSpec),
        ("settings", settings, MPCSettings),
    )
    if avoidance is not None and not isinstance(avoidance, Avoidance):
        raise ConfigurationError(
            "avoidance", f"must be an Avoidance or None, got a {type(avoidance).__name__}"
        )
    assert isinstance(model, FormationModel) and isinstance(robot, RobotSpec)
    if abs(model.d - robot.d) > 1e-12 * max(model.d, robot.d):
        raise ConfigurationError(
            "robot.d",
            f"{robot.d!r} m, but the model's hand point is {model.d!r} m from the centre; "
            "give both the same d",
        )


class MPCProblem:
    """The paper's optimal control problem for one formation model, as CasADi functions.

    Attributes:
        model: The formation model.
        robot: Limits and hand-point offset of the followers.
        settings: The MPC settings.
        N: Number of control intervals.
        n_u: Number of decision variables (``N * nu``).
        n_h: Number of terminal-region constraints (0 when disabled).
        quad_offsets: Offsets from ``t`` of the leader samples the problem needs (``2N + 1``).
        lbu, ubu: Bounds of the decision vector.
        residual_fn: ``(u, p) -> r`` with ``J = ||r||^2``.
        linearize_fn: ``(u, p) -> (r, dr/du, h, dh/du)``.
        merit_parts_fn: ``(u, p) -> (J, h)``.
        predict_fn: ``(u, p) -> (poses at nodes (3nf x N+1), z at nodes (nz x N+1))``.
        finish_fn: ``(u, p, K) -> (node poses, node errors, J, h, next guess, published,
            certificate)``: after a solve, the prediction of the plan applied, the plans of
            eq. 13 built from it (see :class:`~formation_mpc.mpc.controller.FormationMPC`)
            and ``[I, cut, cut_ff]``: the Simpson integral of the stage cost over the first
            interval and, for the next guess and the published plan, 1 when the last
            interval is not the unsaturated law.
        start_fn: ``(guess, p, K, rho) -> (roll-out, merit of guess, merit of roll-out, J of
            guess, h of guess, escaped)``: with obstacle slots, a stopped follower's
            "roll-out" may be an escape start (``escaped`` 1; see :meth:`_escape`).
        qp_form: ``"dense"`` or ``"structured"``: the form of the SQP's QP
            (:attr:`MPCSettings.qp` resolved).
        qp_fn: ``(u, p, reg, rho) -> (H, g, A, ubA, J, h)``: the Gauss-Newton QP of one SQP
            iteration in the variables ``[du, s]`` (step and terminal-region slacks);
            ``None`` in the structured form.
        shooting: The structured form's QP (:class:`~formation_mpc.mpc.shooting.ShootingQP`),
            ``None`` in the dense form.
        shooting_data_fn: Its ``data_fn``, compiled with the problem's functions.
        compile_info: Whether (and how fast) the functions were compiled to C.
    """

    #: Step lengths tried by the backtracking line search, longest first.
    alphas = tuple(0.5**k for k in range(9))
    #: Intervals of turning on the spot of the escape starts (see :meth:`_escape`).
    ESCAPE_SPINS = (1, 2, 4)
    #: A follower counts as stopped (for :meth:`_escape`) with every ``v`` of its last
    #: command within this share of the speed range of 0 (of the nearest limit, if 0 is
    #: out of range).
    ESCAPE_STOPPED = 0.01

    def __init__(
        self,
        model: FormationModel,
        robot: RobotSpec,
        settings: MPCSettings,
        compile: bool = True,
        avoidance: Avoidance | None = None,
    ) -> None:
        check_parts(model, robot, settings, avoidance)
        settings.validate(model.nz)
        self.avoidance = avoidance
        self.model = model
        self.robot = robot
        self.settings = settings
        self.N = settings.n_intervals
        self.dt = settings.horizon / self.N
        nu, nf, nz = model.nu, model.n_followers, model.nz
        self.n_u = self.N * nu
        self.n_h = model.n_region if settings.terminal_region else 0
        self.quad_offsets = np.arange(2 * self.N + 1, dtype=np.float64) * (self.dt / 2.0)
        self.lbu = np.tile(np.tile(robot.lower, nf), self.N)
        self.ubu = np.tile(np.tile(robot.upper, nf), self.N)
        nr, nq = model.n_refs, 2 * self.N + 1
        self.n_nb = avoidance.n_neighbors if avoidance else 0
        self.n_ob = avoidance.n_obstacles if avoidance else 0
        self.has_side = model.side_margin > 0
        self.n_p = (
            3 * nf + 5 * nr * nq + nz + 2 * self.n_nb * nq + 3 * self.n_ob + nu + int(self.has_side)
        )
        self.qp_form = settings.qp_form(model.nu)
        self._linearize_fn: ca.Function | None = None
        self._build()
        self.qp_fn: ca.Function | None = None
        self.shooting: ShootingQP | None = None
        self.shooting_data_fn: ca.Function | None = None
        if self.qp_form == "dense":
            self._build_sqp_functions()
        else:
            self.shooting = ShootingQP(self)
            self.shooting_data_fn = self.shooting.data_fn
        self.compile_info = CompileInfo(False, False, 0.0, "", "compilation not requested")
        if compile:
            self._compile()
        self._numeric: dict[str, NumericFunction] = {}

    @property
    def linearize_fn(self) -> ca.Function:
        """``(u, p) -> (r, dr/du, h, dh/du)``, built on first use.

        Its Jacobian of the residuals through the whole prediction grows with ``N^2``; the
        structured QP form never needs it.
        """
        if self._linearize_fn is None:
            u, p, r, h = self._linearize_parts
            self._linearize_fn = ca.Function(
                "linearize", [u, p], [r, ca.jacobian(r, u), h, ca.jacobian(h, u)]
            )
        return self._linearize_fn

    def numeric(self, name: str) -> NumericFunction:
        """The function attribute ``name`` (e.g. ``"finish_fn"``) for fast numeric calls.

        One :class:`~formation_mpc.mpc.fastcall.NumericFunction` per name and problem, made
        on first use; its results are fresh arrays, so callers may keep them.
        """
        if name not in self._numeric:
            self._numeric[name] = NumericFunction(getattr(self, name))
        return self._numeric[name]

    # ------------------------------------------------------------ parameters
    def pack(
        self,
        poses: ArrayLike,
        leader_poses: ArrayLike,
        leader_inputs: ArrayLike,
        desired: ArrayLike | None = None,
        neighbors: ArrayLike | None = None,
        obstacles: ArrayLike | None = None,
        last_command: ArrayLike | None = None,
        side_start: float = 0.0,
    ) -> NDArray[np.float64]:
        """Build the parameter vector.

        Args:
            poses: Followers' measured poses ``(n_followers, 3)``.
            leader_poses: Reference poses at ``t + quad_offsets``: ``(2N + 1, 3)`` for the
                leader, ``(2N + 1, 3 * n_refs)`` for several reference robots.
            leader_inputs: Reference inputs ``[v, w, ...]`` at the same instants,
                ``(2N + 1, 2 * n_refs)``; a single row is taken as the input at ``t + T``
                and held at every instant.
            desired: Desired pattern (default: the model's).
            neighbors: With avoidance: neighbours' predicted centres at the same instants,
                ``(2N + 1, n, 2)`` with ``n <= n_neighbors`` (missing slots parked far away).
            obstacles: With avoidance: ``(m, 3)`` rows ``x, y, radius`` (m), ``m <= n_obstacles``.
            last_command: The command applied over the last step, ``(n_followers, 2)``
                (for ``rate_weight``; default zero).
            side_start: For a model with a side-keeping term: the side of its refs' line
                the follower holds (+1 left, -1 right: its slot's, or the one it started
                on; see :meth:`side_held`), or 0 (default: the side it is on now).
        """
        des = self.model.desired if desired is None else np.asarray(desired, dtype=float)
        nr, nq = self.model.n_refs, 2 * self.N + 1
        lp = np.asarray(leader_poses, dtype=float).reshape(nq, -1)
        if lp.shape != (nq, 3 * nr):
            raise ConfigurationError(
                "leader_poses", f"expected shape {(nq, 3 * nr)}, got {lp.shape}"
            )
        parts = [
            np.asarray(poses, dtype=float).reshape(-1),
            lp.reshape(-1),
            np.broadcast_to(
                np.asarray(leader_inputs, dtype=float).reshape(-1, 2 * nr), (nq, 2 * nr)
            ).reshape(-1),
            des.reshape(-1),
        ]
        if self.n_nb:
            nb = np.full((nq, self.n_nb, 2), Avoidance.far)
            if neighbors is not None and np.size(neighbors):
                nb_arr = np.asarray(neighbors, dtype=float).reshape(nq, -1, 2)
                if nb_arr.shape[1] > self.n_nb:
                    raise ConfigurationError(
                        "neighbors", f"at most {self.n_nb}, got {nb_arr.shape[1]}"
                    )
                nb[:, : nb_arr.shape[1]] = nb_arr
            parts.append(nb.reshape(-1))
        if self.n_ob:
            ob = np.tile([Avoidance.far, Avoidance.far, 0.0], (self.n_ob, 1))
            if obstacles is not None and np.size(obstacles):
                ob_arr = np.asarray(obstacles, dtype=float).reshape(-1, 3)
                if ob_arr.shape[0] > self.n_ob:
                    raise ConfigurationError(
                        "obstacles", f"at most {self.n_ob}, got {ob_arr.shape[0]}"
                    )
                ob[: ob_arr.shape[0]] = ob_arr
            parts.append(ob.reshape(-1))
        last = np.zeros(self.model.nu) if last_command is None else last_command
        parts.append(np.asarray(last, dtype=float).reshape(self.model.nu))
        if self.has_side:
            parts.append(np.array([float(side_start)]))
        return np.concatenate(parts)

    # ---------------------------------------------------------------- build
    def _build(self) -> None:
        """The problem's CasADi functions: prediction and cost, start, finish (eq. 9-13)."""
        u = ca.SX.sym("u", self.n_u)
        p = ca.SX.sym("p", self.n_p)
        parts = self._unpack(p)
        self.quad_weights = self._simpson()
        pred = self._predict(u, parts)
        self._build_functions(u, p, parts, pred)

    def _unpack(self, p: ca.SX) -> dict[str, Any]:
        """The named pieces of the parameter vector ``p`` (see :meth:`pack`)."""
        m, N = self.model, self.N
        nf, nu, nz = m.n_followers, m.nu, m.nz
        nr, nq = m.n_refs, 2 * N + 1
        off = 3 * nf
        leader_q = [p[off + 3 * nr * k : off + 3 * nr * (k + 1)] for k in range(nq)]
        off += 3 * nr * nq
        leader_uq = [p[off + 2 * nr * k : off + 2 * nr * (k + 1)] for k in range(nq)]
        off += 2 * nr * nq
        desired = p[off : off + nz]
        off += nz
        nb_q = [p[off + 2 * self.n_nb * k : off + 2 * self.n_nb * (k + 1)] for k in range(nq)]
        off += 2 * self.n_nb * nq
        obst = p[off : off + 3 * self.n_ob]
        off += 3 * self.n_ob
        side_start = p[off + nu] if self.has_side else None
        return {
            "side_start": side_start,
            "poses0": p[: 3 * nf],
            "leader_q": leader_q,
            "leader_uq": leader_uq,
            "leader_u_T": leader_uq[-1],
            "desired": desired,
            "nb_q": nb_q,
            "obst": obst,
            "u_last": p[off : off + nu],
        }

    def _simpson(self) -> NDArray[np.float64]:
        """Simpson's weights of the ``2N + 1`` quadrature instants of the horizon."""
        N, dt = self.N, self.dt
        simpson = np.zeros(2 * N + 1)
        simpson[0::2] = 2.0 * dt / 6.0
        simpson[1::2] = 4.0 * dt / 6.0
        simpson[0] = simpson[-1] = dt / 6.0
        return simpson

    def _predict(self, u: ca.SX, parts: dict[str, Any]) -> dict[str, Any]:
        """The predicted poses and errors, the cost's residuals and the certificate's stage."""
        m, s = self.model, self.settings
        N, dt, nf, nu = self.N, self.dt, m.n_followers, m.nu
        leader_q, desired = parts["leader_q"], parts["desired"]
        simpson = self.quad_weights
        sqrtP = np.sqrt(np.asarray(s.P, dtype=float))
        sqrtS = np.sqrt(0.5 * np.asarray(s.S, dtype=float))

        def error(k: int, poses: ca.SX) -> ca.SX:
            return m.error_fn(leader_q[k], poses, desired)

        residuals = []
        avoid: list[ca.SX] = []
        poses = parts["poses0"]
        node_poses = [poses]
        z0 = error(0, poses)
        node_z = [z0]
        first_interval: list[ca.SX] = []  # z at the start, middle and end of the first interval
        residuals.append(np.sqrt(simpson[0]) * sqrtP * z0)
        # The side of the reference line the follower holds, which the plan keeps (a
        # model with mirror-image slots; see FormationModel.side_margin and side_held).
        side = held = None
        if self.has_side:
            side, held = self.side_held(leader_q[0], poses, parts["side_start"])
        for n in range(N):
            un = u[n * nu : (n + 1) * nu]
            mids, ends = [], []
            for f in range(nf):
                pf = poses[3 * f : 3 * f + 3]
                uf = un[2 * f : 2 * f + 2]
                mids.append(arc_step_sym(pf, uf, dt / 2.0))
                ends.append(arc_step_sym(pf, uf, dt))
            mid = ca.vertcat(*mids)
            poses = ca.vertcat(*ends)
            z_mid = error(2 * n + 1, mid)
            z_end = error(2 * n + 2, poses)
            if n == 0:
                first_interval = [z0, z_mid, z_end]
            residuals.append(np.sqrt(simpson[2 * n + 1]) * sqrtP * z_mid)
            residuals.append(np.sqrt(simpson[2 * n + 2]) * sqrtP * z_end)
            if self.avoidance is not None:
                for k, pk in ((2 * n + 1, mid), (2 * n + 2, poses)):
                    avoid.append(
                        self._avoidance_residuals(pk, parts["nb_q"][k], parts["obst"], simpson[k])
                    )
            if side is not None:
                for k, pk in ((2 * n + 1, mid), (2 * n + 2, poses)):
                    avoid.append(
                        self.side_residual(side, leader_q[k], pk, desired, simpson[k], held)
                    )
            node_poses.append(poses)
            node_z.append(z_end)
        residuals.append(sqrtS * node_z[-1])
        rw = np.sqrt(np.tile(np.asarray(s.rate_weight, dtype=float), nf) * dt)
        # The stage cost of the applied (first) interval by the same Simpson rule, the
        # certificate's integral of L over [t, t + delta] (with the first interval's share of
        # the rate penalty, which the shifted plan no longer carries).
        Pw = np.asarray(s.P, dtype=float)
        za, zm, zb = first_interval
        stage = (dt / 6.0) * (ca.dot(Pw * za, za) + 4.0 * ca.dot(Pw * zm, zm) + ca.dot(Pw * zb, zb))
        if np.any(rw > 0):
            prev = parts["u_last"]
            for n in range(N):
                un = u[n * nu : (n + 1) * nu]
                avoid.append(ca.SX(rw) * (un - prev))
                prev = un
            stage += ca.sumsqr(ca.SX(rw) * (u[:nu] - parts["u_last"]))
        return {
            "r": ca.vertcat(*residuals, *avoid),
            "poses": poses,
            "node_poses": node_poses,
            "node_z": node_z,
            "stage": stage,
        }

    def _rollout(self, parts: dict[str, Any], gains: ca.SX) -> list[ca.SX]:
        """The feed-forward law ``sat(G^-1 (F u_ref + K z))`` rolled out over the horizon."""
        m, N, dt, nf = self.model, self.N, self.dt, self.model.n_followers
        leader_q, leader_uq, desired = parts["leader_q"], parts["leader_uq"], parts["desired"]
        roll, pr = [], parts["poses0"]
        for n in range(N):
            k = 2 * n
            Gn = m.G_fn(leader_q[k], pr, desired)
            Fn = m.F_fn(leader_q[k], pr, desired)
            zn = m.error_fn(leader_q[k], pr, desired)
            un = ca.solve(Gn, Fn @ leader_uq[k] + gains * zn)
            un = ca.fmin(ca.fmax(un, np.tile(self.robot.lower, nf)), np.tile(self.robot.upper, nf))
            roll.append(un)
            pr = ca.vertcat(
                *[arc_step_sym(pr[3 * f : 3 * f + 3], un[2 * f : 2 * f + 2], dt) for f in range(nf)]
            )
        return roll

    def _build_functions(
        self, u: ca.SX, p: ca.SX, parts: dict[str, Any], pred: dict[str, Any]
    ) -> None:
        """The residual, merit, prediction, start and finish functions of the problem."""
        m, N, nf, nu, nz = self.model, self.N, self.model.n_followers, self.model.nu, self.model.nz
        leader_q, desired, leader_u_T = parts["leader_q"], parts["desired"], parts["leader_u_T"]
        r, poses, node_poses, node_z = pred["r"], pred["poses"], pred["node_poses"], pred["node_z"]
        zN = node_z[-1]
        if self.n_h:
            h = m.region_fn(leader_q[-1], poses, leader_u_T, desired)
        else:
            h = ca.SX(0, 1)
        J = ca.sumsqr(r)
        self.n_r = r.shape[0]
        self.residual_fn = ca.Function("residual", [u, p], [r])
        self._linearize_parts = (u, p, r, h)
        self._linearize_fn = None
        self.merit_parts_fn = ca.Function("fmpc_merit", [u, p], [J, h])
        self.predict_fn = ca.Function(
            "fmpc_predict", [u, p], [ca.horzcat(*node_poses), ca.horzcat(*node_z)]
        )
        # After a solve: prediction, cost, region and the terminal law of eq. 13 in one call.
        gains = ca.SX.sym("K", nz)
        G_T = m.G_fn(leader_q[-1], poses, desired)
        tail = ca.solve(G_T, gains * zN)
        # The same law with the reference robots' feed-forward, G^-1 (F u_ref + K z): the
        # motion that keeps the pattern, used to predict a robot for those who follow it.
        F_T = m.F_fn(leader_q[-1], poses, desired)
        tail_ff = ca.solve(G_T, F_T @ leader_u_T + gains * zN)
        sing = m.singularity_fn(leader_q[-1], poses, desired)
        # A second first guess: the feed-forward law rolled out from the measured poses
        # (see FormationMPC, warm_start="best").
        roll = self._rollout(parts, gains)
        self.rollout_fn = ca.Function("fmpc_rollout", [p, gains], [ca.vertcat(*roll)])
        # The roll-out and the merits of both candidate first guesses in one call.
        guess_sym = ca.SX.sym("guess", self.n_u)
        rho = ca.SX.sym("rho")
        roll_v = ca.vertcat(*roll)

        def merit(Jm: ca.SX, hm: ca.SX) -> ca.SX:
            return Jm + rho * ca.sum1(ca.fmax(hm, 0)) if self.n_h else Jm

        # The constructed plan's own cost and region values are the certificate's bound.
        J_guess, h_guess = self.merit_parts_fn(guess_sym, p)
        alt, m_alt = roll_v, merit(*self.merit_parts_fn(roll_v, p))
        escaped: ca.SX = ca.SX(0)
        if self.n_ob and self.settings.escape:
            alt, m_alt, escaped = self._escape(alt, m_alt, guess_sym, p, parts, merit)
        self.start_fn = ca.Function(
            "fmpc_start",
            [guess_sym, p, gains, rho],
            [alt, merit(J_guess, h_guess), m_alt, J_guess, h_guess, escaped],
        )
        #: ``p -> side``: the side of its refs' line the follower is on now (models with a
        #: side-keeping term; ``None`` otherwise), which a controller keeps as its start.
        self.side_fn: ca.Function | None = None
        if self.has_side:
            now, _ = self.side_held(leader_q[0], parts["poses0"], ca.SX(0))
            self.side_fn = ca.Function("fmpc_side", [p], [now])
        self._build_finish(u, p, gains, pred, (J, h, tail, tail_ff, sing), N, nf, nu)
        self.nlp = {"x": u, "p": p, "f": J, "g": h}

    def _escape(
        self,
        roll: ca.SX,
        m_roll: ca.SX,
        guess: ca.SX,
        p: ca.SX,
        parts: dict[str, Any],
        merit: Any,
    ) -> tuple[ca.SX, ca.SX, ca.SX]:
        """The roll-out, or for a stopped follower a turn-then-drive start, whichever is better.

        A follower that has stopped facing an obstacle (it does not reverse) sits in a
        local minimum of its problem: at ``v = 0`` its plan's centre does not move with the
        turn rate, so the Gauss-Newton steps see no way round, and the roll-out of the
        feed-forward law drives its hand point straight back at the obstacle. Such a
        follower (every ``v`` of the last command and of the first interval of eq. 13's
        plan within :attr:`ESCAPE_STOPPED` of the range from 0, and facing an obstacle, its
        centre within 60 degrees of the heading, within one interval at ``v_max`` of the
        obstacle's clearance: its radius plus ``safety_radius / 2`` plus the margin) is
        offered, besides the roll-out, the plans that turn on the spot at
        ``+-w_max`` for each of :attr:`ESCAPE_SPINS` intervals and then drive straight at
        ``v_max``; the one of lowest merit replaces the roll-out when its merit is lower.
        The choice between the result and eq. 13's plan is then made as for the roll-out
        (``warm_start: best``, ``start_factor``), and the solver starts from it (the
        step's diagnostics then name its first guess ``escape``). Built for problems with
        obstacle slots and :attr:`MPCSettings.escape`.

        A problem of several followers (the paper's joint model) spins them all together,
        when all are stopped and one of them faces an obstacle; teams plan one robot each.
        The candidates' merits are evaluated at every step (a branch is not skipped), six
        evaluations of the cost besides the solver's.

        Returns:
            The alternative first guess, its merit, and 1 where it is an escape start.
        """
        N, nf = self.N, self.model.n_followers
        lo, hi = self.robot.lower, self.robot.upper
        u_last = parts["u_last"]
        v_spin = float(np.clip(0.0, lo[0], hi[0]))
        best, m_best = roll, m_roll
        for sign in (1.0, -1.0):
            for k in self.ESCAPE_SPINS:
                if k >= N:
                    continue
                spin = np.tile([v_spin, sign * hi[1]], nf)
                drive = np.tile([hi[0], 0.0], nf)
                cand = ca.DM(np.concatenate([np.tile(spin, k), np.tile(drive, N - k)]))
                m_c = merit(*self.merit_parts_fn(cand, p))
                better = m_c < m_best
                best = ca.if_else(better, cand, best)
                m_best = ca.if_else(better, m_c, m_best)
        # Stopped, and planning to stay for the next interval: every v of the last command
        # and of the first interval of eq. 13's plan at (within a share of the range of)
        # the speed of the spin, 0 or the nearest limit.
        slow = self.ESCAPE_STOPPED * (hi[0] - lo[0])
        planned = guess[: 2 * nf]
        stopped = ca.logic_and(
            ca.mmax(ca.fabs(u_last[0::2] - v_spin)) <= slow,
            ca.mmax(ca.fabs(planned[0::2] - v_spin)) <= slow,
        )
        # ... and near an obstacle: within one interval's travel of its clearance.
        av = self.avoidance
        assert av is not None
        poses0, obst = parts["poses0"], parts["obst"]
        reach = 0.5 * av.safety_radius + av.margin + hi[0] * self.dt
        near = ca.SX(0)
        for f in range(nf):
            heading = poses0[3 * f + 2]
            for j in range(self.n_ob):
                dx = obst[3 * j] - poses0[3 * f]
                dy = obst[3 * j + 1] - poses0[3 * f + 1]
                dist = ca.sqrt(dx * dx + dy * dy)
                gap = dist - obst[3 * j + 2] - reach
                # ... and facing it: its centre within 60 degrees of the heading.
                ahead = ca.cos(heading) * dx + ca.sin(heading) * dy >= 0.5 * dist
                near = ca.logic_or(near, ca.logic_and(gap <= 0, ahead))
        use = ca.logic_and(ca.logic_and(stopped, near), m_best < m_roll)
        return ca.if_else(use, best, roll), ca.if_else(use, m_best, m_roll), use

    def _build_finish(
        self,
        u: ca.SX,
        p: ca.SX,
        gains: ca.SX,
        pred: dict[str, Any],
        values: tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX],
        N: int,
        nf: int,
        nu: int,
    ) -> None:
        """``finish_fn``: the prediction, cost, region and eq. 13's next guess in one call."""
        J, h, tail, tail_ff, sing = values
        # Eq. 13: the plan shifted by one interval, the terminal law filling the last one;
        # where G is singular or the law is not finite, the last input is held. The
        # published plan is the same with the feed-forward law (for robots that follow).
        # Both are saturated as by RobotSpec.saturate (non-finite entries 0, then clipped).
        lo, hi = np.tile(self.robot.lower, nf), np.tile(self.robot.upper, nf)
        last = u[(N - 1) * nu :]
        regular = ca.fabs(sing) >= 1e-6

        def filled(law: ca.SX) -> ca.SX:
            use = ca.logic_and(regular, _all_finite(law))
            return ca.vertcat(u[nu:], ca.if_else(use, law, last))

        def saturated(x: ca.SX) -> ca.SX:
            lb, ub = np.tile(lo, x.shape[0] // nu), np.tile(hi, x.shape[0] // nu)
            return ca.fmin(ca.fmax(ca.if_else(ca.fabs(x) < ca.inf, x, 0), lb), ub)

        # 1 when a plan's last interval is not the law itself: the law was held (singular G,
        # non-finite law) or cut by the input limits (eq. 14 asks u~ in U).
        def cut(law: ca.SX) -> ca.SX:
            law_ok = ca.logic_and(regular, _all_finite(law))
            clipped = ca.sum1(ca.fabs(ca.fmin(ca.fmax(law, lo), hi) - law) > 0) > 0
            return ca.logic_or(ca.logic_not(law_ok), clipped)

        self.finish_fn = ca.Function(
            "fmpc_finish",
            [u, p, gains],
            [
                ca.horzcat(*pred["node_poses"]),
                ca.horzcat(*pred["node_z"]),
                J,
                h,
                saturated(filled(tail)),
                saturated(filled(tail_ff)),
                ca.vertcat(pred["stage"], cut(tail), cut(tail_ff)),
            ],
        )

    def side_held(self, leader: Any, poses: Any, start: Any) -> tuple[Any, Any]:
        """The side of the reference line the follower keeps, and that side if it is held.

        The side (+1 left, -1 right) is ``start``, the parameter :meth:`pack` takes as
        ``side_start``: in a team, its slot's side
        (:func:`~formation_mpc.formations.patterns.slot_sides`, given as
        :attr:`FormationMPC.side`), else the side it started on (the controller records it
        at its first step); or where that is 0 the side it is on at the start of the horizon
        (:meth:`FormationModel.side_offset`); a follower exactly on the line (or refs at one
        point) keeps the left, so that the term always has a side to hold.

        The second value is the side where it comes from ``start``, 0 where it is only the
        side the follower is on now: :meth:`side_residual` brings a follower back from the
        other side of a held side only.
        """
        offset = self.model.side_offset(leader, poses)
        assert offset is not None
        now = ca.if_else(offset >= 0, 1.0, -1.0)
        side = ca.if_else(start > 0, 1.0, ca.if_else(start < 0, -1.0, now))
        held = ca.if_else(start == 0, 0.0, side)
        return side, held

    def side_residual(
        self, side: Any, leader: Any, poses: Any, desired: Any, weight: Any, held: Any = 0
    ) -> Any:
        """``sqrt(side_weight w) gate max(0, side_margin - side offset)`` at one instant.

        ``gate`` is the larger of the model's :meth:`~FormationModel.side_gate` and the
        return gate: 0 on a ``held`` side (see :meth:`side_held`), ramping from 0 on the
        line to 1 at :attr:`~FormationModel.return_ramp` onto the other side.
        There the two distances would hold the follower at the mirror image of its slot,
        which they cannot tell from its slot, so the term acts ungated and brings it back.
        The gate is taken at each predicted instant, so the cost is continuous in the plan
        and in the measured pose. One switched on for the whole horizon by the measured
        pose alone, once that was more than the margin over, made a follower near the margin
        whose refs' line swept to and fro across it brake and drive on alternate steps
        (``v`` 0.8, 0, 0.8, 0.54 m/s).
        """
        m = self.model
        offset = m.side_offset(leader, poses)
        gate = m.side_gate(leader, desired)
        assert offset is not None and gate is not None
        back = ca.fmin(1.0, ca.fmax(0.0, -held * offset / m.return_ramp))
        gap = ca.fmax(0.0, m.side_margin - side * offset)
        return ca.sqrt(m.side_weight * weight) * ca.fmax(gate, back) * gap

    def _avoidance_residuals(
        self, poses: ca.SX, neighbors: ca.SX, obstacles: ca.SX, weight: float
    ) -> ca.SX:
        """``sqrt(w) * max(0, clearance needed - distance)`` to neighbours and obstacles."""
        av = self.avoidance
        assert av is not None
        c = poses[:2]
        out = []
        scale = np.sqrt(av.weight * weight)
        for j in range(self.n_nb):
            dx, dy = c[0] - neighbors[2 * j], c[1] - neighbors[2 * j + 1]
            dist = ca.sqrt(dx * dx + dy * dy + 1e-12)
            out.append(scale * ca.fmax(0, av.safety_radius + av.margin - dist))
        for j in range(self.n_ob):
            dx, dy = c[0] - obstacles[3 * j], c[1] - obstacles[3 * j + 1]
            dist = ca.sqrt(dx * dx + dy * dy + 1e-12)
            need = obstacles[3 * j + 2] + 0.5 * av.safety_radius + av.margin
            out.append(scale * ca.fmax(0, need - dist))
        return ca.vertcat(*out) if out else ca.SX(0, 1)

    def _build_sqp_functions(self) -> None:
        n, nh = self.n_u, self.n_h
        u = ca.SX.sym("u", n)
        p = ca.SX.sym("p", self.n_p)
        reg = ca.SX.sym("reg")
        rho = ca.SX.sym("rho")
        r, Jr, h, Jh = self.linearize_fn(u, p)
        Huu = 2.0 * (Jr.T @ Jr) + 2.0 * reg * ca.SX.eye(n)
        H = ca.diagcat(Huu, 2.0 * reg * ca.SX.eye(nh)) if nh else Huu
        g = ca.vertcat(2.0 * (Jr.T @ r), rho * ca.SX.ones(nh, 1)) if nh else 2.0 * (Jr.T @ r)
        A = ca.horzcat(Jh, -ca.SX.eye(nh)) if nh else ca.SX(0, n)
        self.qp_fn = ca.Function(
            "fmpc_qp", [u, p, reg, rho], [ca.densify(H), g, ca.densify(A), -h, ca.sumsqr(r), h]
        )

    def _compile(self) -> None:
        """Compile the functions a step calls (one library; two for the structured form)."""
        tag = f"fmpc_{self.model.name.replace('-', '')}"
        groups: list[tuple[str, tuple[str, ...]]]
        if self.qp_form == "dense":
            groups = [
                (
                    tag,
                    (
                        "start_fn",
                        "qp_fn",
                        "merit_parts_fn",
                        "predict_fn",
                        "finish_fn",
                        "rollout_fn",
                    ),
                )
            ]
        else:
            # The iteration's functions apart from the rest, whose single-shooting
            # expressions grow linearly with N: each library is then compiled (or left to
            # the virtual machine) on its own size.
            groups = [
                (f"{tag}_ms_qp", ("shooting_data_fn", "merit_parts_fn")),
                (f"{tag}_ms_step", ("start_fn", "predict_fn", "finish_fn", "rollout_fn")),
            ]
        infos = []
        for group_tag, names in groups:
            funcs = [getattr(self, a) for a in names]
            compiled, info = compile_functions(funcs, tag=group_tag)
            for attr, f in zip(names, funcs, strict=True):
                setattr(self, attr, compiled[f.name()])
            infos.append(info)
        self.compile_info = infos[0] if len(infos) == 1 else _combined(infos)

    # ------------------------------------------------------------- helpers
    def cost(self, u: ArrayLike, p: ArrayLike) -> float:
        """The cost ``J`` (eq. 9) of a plan."""
        J, _ = self.numeric("merit_parts_fn")(u, p)
        return float(J[0])

    def region_values(self, u: ArrayLike, p: ArrayLike) -> NDArray[np.float64]:
        """Terminal-region constraint values of a plan (empty when disabled)."""
        _, h = self.numeric("merit_parts_fn")(u, p)
        return h.reshape(-1)

    def predict(
        self, u: ArrayLike, p: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Predicted follower poses ``(N + 1, n_followers, 3)`` and errors ``(N + 1, nz)``."""
        P, Z = self.numeric("predict_fn")(u, p)
        nf = self.model.n_followers
        poses = P.T.reshape(self.N + 1, nf, 3)
        return poses, Z.T
