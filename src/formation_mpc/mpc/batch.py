"""Several controllers' steps at once, their fused steps in one call.

The followers of one link kind in a team share one problem and one fused step function
(:mod:`formation_mpc.control.solvers`). Stepped one by one, the Python around each call of
that function (arguments in, sixteen results out) costs about a quarter of the call.
:func:`step_many` packs every controller's parameters, evaluates the fused steps of all the
controllers that share one in a single call of it mapped over them
(:meth:`~formation_mpc.mpc.sqp.GaussNewtonSQP.solve_steps`), and then runs each
controller's checks and fallbacks exactly as :meth:`FormationMPC.step_with_track` does.

The results are those of :meth:`FormationMPC.step_with_track` called on each controller in
turn, to the last bit (tested): the map runs the same code at each point, the fused step
keeps no state between points (its QP solver is one that keeps none), and no controller's
step reads another's state. A controller whose step the mapped call cannot take (a solver
without a fused step or with a replaced one, a time budget, a QP solver that keeps state,
parameters that are not finite, or a QP solver that raised anywhere in the call, which then
costs the call once more) takes it by itself, which retries and reports as a step by itself
does.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.leaders.base import LeaderTrack
from formation_mpc.mpc.controller import FormationMPC, StepInfo, _Solved, _solved_of
from formation_mpc.mpc.fastcall import NumericFunction
from formation_mpc.mpc.sqp import STATELESS_QP_SOLVERS, GaussNewtonSQP

__all__ = ["step_many"]


def step_many(
    controllers: Sequence[FormationMPC],
    poses: Sequence[NDArray[np.float64]],
    tracks: Sequence[LeaderTrack],
    neighbors: Sequence[NDArray[np.float64] | None] | None = None,
    obstacles: NDArray[np.float64] | None = None,
) -> list[tuple[NDArray[np.float64], StepInfo]]:
    """:meth:`FormationMPC.step_with_track` of each controller, in one call where they share.

    Controllers share a call when their solvers have the same fused step function: a
    team's followers of one link kind
    (:func:`~formation_mpc.control.solvers.follower_solver`), or controllers given one
    solver object, whose QP solver keeps no state (DAQP, the default, or HPIPM). The others
    step by themselves.

    Args:
        controllers: The controllers (each at most once).
        poses: Each one's measured follower poses, ``(n_followers, 3)``.
        tracks: Each one's reference robot(s) at its :meth:`~FormationMPC.preview_times`.
        neighbors: Each one's neighbours' predicted centres (``None``: none), as
            ``step_with_track`` takes them; default none for all.
        obstacles: The obstacles, the same for all.

    Returns:
        Each controller's command and diagnostics, in the order given. A controller's
        ``solve_ms`` is its own share: its packing and checks, and its part of the call
        (the call's time over the controllers in it).

    Every controller's arguments are packed before any of them steps, so an argument that
    does not fit leaves all of them unstepped.

    Raises:
        ConfigurationError: The lists differ in length, a controller appears twice, or
            the arguments of one controller
            do not fit its problem (as ``step_with_track``).
    """
    n = len(controllers)
    nbs: Sequence[NDArray[np.float64] | None] = [None] * n if neighbors is None else neighbors
    if not len(poses) == len(tracks) == len(nbs) == n:
        raise ConfigurationError(
            "step_many",
            f"{n} controllers, {len(poses)} poses, {len(tracks)} tracks and {len(nbs)} "
            "neighbour sets: one of each per controller",
        )
    if len({id(c) for c in controllers}) != n:
        raise ConfigurationError("controllers", "a controller appears more than once")
    own_ms = np.zeros(n)
    packed = []
    for k, (c, x, track, nb) in enumerate(zip(controllers, poses, tracks, nbs, strict=True)):
        t0 = time.perf_counter()
        packed.append(c._pack(c._ahead(x), track, nb, obstacles))
        own_ms[k] = (time.perf_counter() - t0) * 1e3
    solved: list[_Solved | None] = [None] * n
    # By the fused step function itself (kept, so that its id is not reused meanwhile).
    groups: dict[int, tuple[NumericFunction, list[int]]] = {}
    for k, (c, p) in enumerate(zip(controllers, packed, strict=True)):
        if _batchable(c) and bool(np.isfinite(p).all()):
            assert isinstance(c.solver, GaussNewtonSQP)
            step = c.solver.step_function(c.settings.max_iterations)
            groups.setdefault(id(step), (step, []))[1].append(k)
    for _, rows in groups.values():
        if len(rows) < 2:
            continue  # by itself: the same call without the map
        first = controllers[rows[0]]
        assert isinstance(first.solver, GaussNewtonSQP)
        t0 = time.perf_counter()
        try:
            results = first.solver.solve_steps(
                [controllers[k]._guess for k in rows],
                [packed[k] for k in rows],
                [controllers[k]._K for k in rows],
                first.settings.max_iterations,
                [controllers[k].settings.warm_start == "best" for k in rows],
                [controllers[k].settings.start_factor for k in rows],
            )
        except Exception:  # each then takes its step by itself, which retries and reports
            results = None
        share = (time.perf_counter() - t0) * 1e3 / len(rows)
        own_ms[rows] += share
        if results is None:
            continue
        for k, result in zip(rows, results, strict=True):
            solved[k] = _solved_of(result)
    out = []
    for k, c in enumerate(controllers):
        t0 = time.perf_counter()
        s = solved[k]
        if s is None:
            s = c._solve(c._guess, packed[k])
        command, info = c._conclude(packed[k], s, t0, 0.0)
        info.solve_ms = own_ms[k] + (time.perf_counter() - t0) * 1e3
        out.append((command, info))
    return out


def _batchable(c: FormationMPC) -> bool:
    """Whether ``c``'s step may be taken in a mapped call: its fused step, unreplaced.

    The fused step applies (:meth:`FormationMPC._fused_applies`), no instance or subclass
    replaces how it is evaluated (a replaced ``solve_step`` is called by itself), and the
    QP solver keeps no state between calls (:data:`~formation_mpc.mpc.sqp.STATELESS_QP_SOLVERS`).
    """
    solver = c.solver
    if not c._fused_applies() or not isinstance(solver, GaussNewtonSQP):
        return False
    own = vars(solver)
    if any(name in own for name in ("solve_step", "solve_steps", "step_function")):
        return False
    kind = type(solver)
    return (
        kind.solve_step is GaussNewtonSQP.solve_step
        and kind.solve_steps is GaussNewtonSQP.solve_steps
        and solver.qp_solver in STATELESS_QP_SOLVERS
    )
