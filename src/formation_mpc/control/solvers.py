"""One fused step function for all the followers of a link kind.

Followers of one link kind share one compiled problem, but each has its own solver: a QP
solver may keep state between calls (qpOASES, the backup of the iterations taken one by
one, does), so a shared one would make a robot's result depend on who solved before it.
The fused step (:meth:`~formation_mpc.mpc.sqp.GaussNewtonSQP.step_function`) runs the main
QP solver only, which keeps none: the same inputs give the same outputs to the last bit
whoever called it before (tested). :class:`SharedStepSQP` is a follower's own solver whose
fused step is one function per problem and iteration cap. Built once instead of once per
follower, and with one evaluation memory that stays in the caches instead of one per
follower, it takes a third less time per call in a team of 100.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from formation_mpc.mpc.fastcall import MappedFunction, NumericFunction
from formation_mpc.mpc.problem import MPCProblem
from formation_mpc.mpc.sqp import GaussNewtonSQP, IpoptSolver, make_solver

__all__ = ["SharedStepSQP", "follower_solver"]


class SharedStepSQP(GaussNewtonSQP):
    """A :class:`GaussNewtonSQP` whose fused step functions come from ``shared``.

    Args:
        problem: The problem (shared by the followers of a link kind).
        shared: The fused step functions by iteration cap (and mapped ones by cap and number
            of points), one dict per problem, filled by whichever follower asks first.
    """

    def __init__(self, problem: MPCProblem, shared: dict[Any, Any]) -> None:
        super().__init__(problem)
        self._shared = shared

    def step_function(self, max_iterations: int) -> NumericFunction:
        """The problem's fused step for this cap, built by the first follower that asks."""
        build = super().step_function
        return self._from_shared(max_iterations, lambda: build(max_iterations))

    def mapped_step_function(self, max_iterations: int, m: int) -> MappedFunction:
        """The problem's mapped fused step for this cap and ``m``, made by the first to ask."""
        build = super().mapped_step_function
        return self._from_shared(("mapped", max_iterations, m), lambda: build(max_iterations, m))

    def _from_shared(self, key: Any, build: Callable[[], Any]) -> Any:
        """``shared[key]``, built and stored first if no follower has asked for it yet."""
        if key not in self._shared:
            self._shared[key] = build()
        return self._shared[key]


def follower_solver(problem: MPCProblem, shared: dict[Any, Any]) -> GaussNewtonSQP | IpoptSolver:
    """A follower's own solver of ``problem``, the one its settings name.

    The built-in SQP solver gets its fused step through ``shared``.
    """
    solver = make_solver(problem)
    if type(solver) is GaussNewtonSQP:
        return SharedStepSQP(problem, shared)
    return solver
