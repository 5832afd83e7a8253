"""The ``mpc`` section: horizon, step, weights and the optimizer's options.

The section parses the file's numbers and choices; :class:`~formation_mpc.mpc.MPCSettings`
checks their values, once, for files and for code alike.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, get_args

from pydantic import AfterValidator, BeforeValidator, StrictBool, model_validator

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.mpc import MPCSettings
from formation_mpc.scenarios.fields import (
    CostWeight,
    Count,
    Number,
    PositiveWeight,
    Section,
    StepDelay,
    at_most,
    fmt,
    problem_error,
    sequence,
    within,
)

__all__ = [
    "MAX_HORIZON_INTERVALS",
    "MAX_ITERATIONS",
    "MAX_STRUCTURED_INTERVALS",
    "SOLVERS",
    "MpcConfig",
]

#: Most optimizer iterations per step: each one is unrolled into the step's compiled
#: function, so the build time grows with it (the paper's scenarios use 5).
MAX_ITERATIONS = 100
#: Most control intervals in the horizon (``horizon / step``) with ``qp: dense``: the dense
#: problem's size, its build time and its memory grow faster than the intervals (measured for
#: an l-l problem: 50 intervals build in about 45 s and take 1.2 GB; 100 take 80 s and 4 GB).
MAX_HORIZON_INTERVALS = 50
#: Most control intervals with ``qp: auto`` or ``structured`` (``auto`` is structured beyond
#: 60 inputs over the horizon, so beyond 30 intervals for any formation): the structured
#: problem grows linearly (measured for l-l at 100 intervals: 40 to 80 s to compile the first
#: time, cached after, then about 10 ms a step).
MAX_STRUCTURED_INTERVALS = 100

#: Values of ``mpc.solver``.
Solver = Literal["sqp", "ipopt"]
#: Optimizers ``mpc.solver`` may name.
SOLVERS: tuple[str, ...] = get_args(Solver)
#: Values of ``mpc.warm_start``.
WarmStart = Literal["best", "paper"]

#: Values of ``mpc.guess_law`` (see :attr:`MPCSettings.guess_law`).
GuessLaw = Literal["auto", "paper", "feedforward"]
#: Values of ``mpc.qp`` (see :attr:`MPCSettings.qp`).
QpForm = Literal["auto", "dense", "structured"]


class MpcConfig(Section):
    """The predictive controller (``mpc``).

    Attributes:
        horizon: Prediction horizon ``T`` (s), > 0, at most
            :data:`MAX_STRUCTURED_INTERVALS` steps (:data:`MAX_HORIZON_INTERVALS` with
            ``qp: dense``).
        step: Control interval ``delta`` (s), > 0, dividing ``horizon``.
        max_iterations: Optimizer iterations per control step, ``1 ..``
            :data:`MAX_ITERATIONS`; default 5.
        P: Stage weights (diagonal of ``P``), one per formation state, > 0.
        S: Terminal weights (diagonal of ``S``), > 0.
        K: Terminal-controller gains (diagonal of ``K``), > 0; ``P - (SK+KS)/2 <= 0``.
        terminal_region: Whether to impose the terminal region; default true.
        max_solve_time: Wall-clock limit per solve (s), > 0; default none.
        solver: ``"sqp"`` (default) or ``"ipopt"``.
        warm_start: ``"best"`` (default) or ``"paper"`` (see :class:`MPCSettings`).
        input_delay: Whole steps between a command and its execution that the MPC predicts
            through, >= 0; default 0.
        rate_weight: ``[r_v, r_w]`` weights of the input-rate penalty, 0 to 1e6; default
            ``[0, 0]`` (the paper's cost), for teams ``[0.1, 0.05]``.
        qp: The SQP's QP form: ``"auto"`` (default: dense up to
            :data:`~formation_mpc.mpc.problem.DENSE_MAX_INPUTS` inputs over the horizon,
            structured beyond), ``"dense"`` or ``"structured"`` (see :attr:`MPCSettings.qp`).
        guess_law: The law filling the last interval of the next step's first guess:
            ``"auto"`` (default: ``"paper"``, eq. 13's terminal controller, up to 10
            intervals; ``"feedforward"`` beyond), ``"paper"`` or ``"feedforward"`` (see
            :attr:`MPCSettings.guess_law`).
        region_penalty: The SQP's l1 penalty on terminal-region violation, > 0 and at most
            1e6; default
            none: 10 up to 10 intervals, 1 beyond (see :attr:`MPCSettings.region_penalty`).
        start_factor: How many times lower the roll-out's merit must be for a step to start
            from it (``warm_start: best``), >= 1; default 10, for teams 1 (see
            :attr:`MPCSettings.start_factor`).
        escape: Offer a follower stopped facing an obstacle first guesses that turn on
            the spot before they drive (see :attr:`MPCSettings.escape`); default off, for
            teams with obstacles on.
    """

    horizon: Number
    step: Number
    max_iterations: Annotated[
        Count,
        AfterValidator(
            at_most(MAX_ITERATIONS, "", "each iteration is unrolled into the solver's function")
        ),
    ] = 5
    P: Annotated[tuple[CostWeight, ...], BeforeValidator(sequence)]
    S: Annotated[tuple[CostWeight, ...], BeforeValidator(sequence)]
    K: Annotated[tuple[CostWeight, ...], BeforeValidator(sequence)]
    terminal_region: StrictBool = True
    max_solve_time: Number | None = None
    solver: Solver = "sqp"
    warm_start: WarmStart = "best"
    input_delay: StepDelay = 0
    rate_weight: Annotated[tuple[CostWeight, CostWeight], BeforeValidator(sequence)] = (0.0, 0.0)
    qp: QpForm = "auto"
    guess_law: GuessLaw = "auto"
    region_penalty: PositiveWeight | None = None
    start_factor: Number = 10.0
    escape: StrictBool = False

    @model_validator(mode="after")
    def _settings_build(self) -> MpcConfig:
        dense = self.qp == "dense"
        cap = MAX_HORIZON_INTERVALS if dense else MAX_STRUCTURED_INTERVALS
        if self.step > 0 and self.horizon > 0 and not (self.horizon / self.step <= cap + 0.5):
            why = (
                "with qp: dense (its build time and memory grow faster than the intervals: "
                "100 take minutes and gigabytes)"
                if dense
                else f"(with qp: dense at most {MAX_HORIZON_INTERVALS})"
            )
            raise problem_error(
                [
                    (
                        "horizon",
                        f"horizon / step = {fmt(self.horizon / self.step)} intervals; at most "
                        f"{cap} intervals {why}",
                    )
                ]
            )
        try:
            self.settings()
        except ConfigurationError as exc:
            raise problem_error([(within("mpc", exc.field), exc.problem)]) from None
        return self

    def settings(self, **overrides: Any) -> MPCSettings:
        """The :class:`~formation_mpc.mpc.MPCSettings` of this section, with overrides.

        The settings check their own values (ranges, ``step`` dividing ``horizon``); the
        weights' number and the stability condition depend on the model and are checked by
        :meth:`MPCSettings.validate` once it is known.
        """
        values: dict[str, Any] = {
            "horizon": self.horizon,
            "step": self.step,
            "max_iterations": self.max_iterations,
            "P": self.P,
            "S": self.S,
            "K": self.K,
            "terminal_region": self.terminal_region,
            "solver": self.solver,
            "max_solve_time": self.max_solve_time,
            "warm_start": self.warm_start,
            "input_delay": self.input_delay,
            "rate_weight": self.rate_weight,
            "qp": self.qp,
            "guess_law": self.guess_law,
            "region_penalty": self.region_penalty,
            "start_factor": self.start_factor,
            "escape": self.escape,
        }
        values.update(overrides)
        return MPCSettings(**values)

    @property
    def intervals(self) -> int:
        """Number of control intervals in the horizon (``horizon / step``)."""
        return round(self.horizon / self.step)
