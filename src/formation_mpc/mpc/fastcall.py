"""Numeric evaluation of CasADi functions on preallocated NumPy buffers.

Calling a CasADi ``Function`` from Python with NumPy arguments converts every argument to a
``DM`` and every result back, and that conversion, not the arithmetic, dominates a problem of
this size: measured on the l-psi problem, the compiled cost function takes 37 us per call
through ``f(u, p)`` and 1.3 us through its buffer. :class:`NumericFunction` binds NumPy
arrays to the inputs and outputs of a function once (CasADi's ``Function.buffer``) and then
only copies numbers in and out. Each instance holds its own evaluation memory, so solvers
that keep state between calls (qpOASES) are not shared between instances.

When a QP solver fails inside a call, CasADi prints the failing call's inputs (whole
matrices, a hundred lines or more) to Python's ``sys.stderr``. A function built with
``catch_prints=True`` (the solvers' iterations and steps, which hold the QP) keeps that
text out of the terminal in a process of one thread (a live progress bar's refresh thread,
or a transport's, would write into the catch): it goes to the log at DEBUG (``--debug``
shows the main process's), and a call that succeeds passes anything printed on to
``sys.stderr``. It costs
about a microsecond a call, which the other functions do not pay.
"""

from __future__ import annotations

import io
import logging
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_mpc.core.errors import ConfigurationError, SolverError, UsageError

__all__ = ["MappedFunction", "NumericFunction"]

_log = logging.getLogger(__name__)


def _evaluate(
    name: str, trigger: Callable[[], None], ret: Callable[[], int], sink: io.StringIO | None
) -> int:
    """Run one evaluation; its return code. See the module notes for what it prints.

    ``sink`` is the caller's own buffer (empty between calls), or ``None``: no catching.
    """
    if sink is None or threading.active_count() > 1:
        # sys.stderr is the process's: while it is swapped, what another thread writes (a
        # progress bar's refresh) would land here, late or lost. With threads, no catch.
        trigger()
        return ret()
    saved = sys.stderr
    sys.stderr = sink
    flag = -1  # until the evaluation returns: raising is failing
    try:
        trigger()
        flag = ret()
    finally:
        if sys.stderr is sink:
            sys.stderr = saved
        if sink.tell():
            text = sink.getvalue()
            sink.seek(0)
            sink.truncate()
            if flag:
                _log.debug("%s failed; CasADi printed:\n%s", name, text)
            else:
                saved.write(text)
    return flag


def _dense(f: ca.Function) -> ca.Function:
    """``f`` itself if all its inputs and outputs are dense, else a densifying wrapper."""
    dense = all(f.sparsity_in(i).is_dense() for i in range(f.n_in())) and all(
        f.sparsity_out(i).is_dense() for i in range(f.n_out())
    )
    if dense:
        return f
    ins = [ca.MX.sym(f.name_in(i), f.size1_in(i), f.size2_in(i)) for i in range(f.n_in())]
    outs = f.call(ins)
    return ca.Function(
        f"{f.name()}_dense",
        ins,
        [ca.densify(o) for o in outs],
        f.name_in(),
        f.name_out(),
    )


class NumericFunction:
    """A CasADi function evaluated on NumPy arrays without ``DM`` conversions.

    Results come back as new arrays: an output of shape ``(n, 1)`` or ``(1, 1)`` as a 1-D
    array of length ``n``, a matrix as a 2-D array of its shape.

    Args:
        function: The function (compiled or not).
    """

    def __init__(self, function: ca.Function, *, catch_prints: bool = False) -> None:
        self.function = function
        f = _dense(function)
        self._f = f
        self._buffer, self._trigger = f.buffer()
        #: What CasADi prints in a call, with ``catch_prints`` (see :func:`_evaluate`).
        self._sink = io.StringIO() if catch_prints else None
        self._ins = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self._outs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        self._shapes = [(f.size1_out(i), f.size2_out(i)) for i in range(f.n_out())]
        self._in_shapes = [(f.size1_in(i), f.size2_in(i)) for i in range(f.n_in())]
        # ``a.data`` is the array's memoryview; the binding takes the size from it.
        for i, a in enumerate(self._ins):
            self._buffer.set_arg(i, a.data)  # type: ignore[call-arg]
        for i, a in enumerate(self._outs):
            self._buffer.set_res(i, a.data)  # type: ignore[call-arg]

    @property
    def name(self) -> str:
        """Name of the wrapped function."""
        return str(self.function.name())

    def __call__(self, *args: ArrayLike | float) -> list[NDArray[np.float64]]:
        """Evaluate at ``args``, one per input.

        An input of shape ``(r, c)`` takes a scalar (broadcast), a 2-D array of that shape, or
        a 1-D array of its ``r * c`` entries in column-major order (a vector: of its ``r``
        entries); anything else is refused, as a plain CasADi call refuses it.

        Raises:
            UsageError: The wrong number of arguments (a ``TypeError``).
            ConfigurationError: An argument of the wrong shape (a ``ValueError``).
            SolverError: The evaluation failed (its return code; a ``RuntimeError``).
        """
        if len(args) != len(self._ins):
            raise UsageError(f"{self.name}: expected {len(self._ins)} arguments, got {len(args)}")
        for i, (dst, a) in enumerate(zip(self._ins, args, strict=True)):
            r, c = self._in_shapes[i]
            arr = np.asarray(a, dtype=float)
            shape = arr.shape
            if shape in ((), (r * c,), (r, c)) or (c == 1 and shape == (1, r)):
                dst[:] = arr.reshape(-1, order="F") if arr.ndim == 2 else arr
            else:
                raise ConfigurationError(
                    self.name,
                    f"input {i} ({self._f.name_in(i)}) must have shape {(r, c)}, got {shape}",
                )
        flag = _evaluate(self.name, self._trigger, self._buffer.ret, self._sink)
        if flag:
            raise SolverError(f"{self.name}: evaluation failed (return code {flag})")
        out: list[NDArray[np.float64]] = []
        for a, (r, c) in zip(self._outs, self._shapes, strict=True):
            out.append(a.copy() if c == 1 else a.reshape(c, r).T.copy())
        return out

    def stats(self) -> dict[str, Any]:
        """Statistics of the last evaluation (as ``Function.stats``)."""
        return dict(self._buffer.stats())


class MappedFunction:
    """A CasADi function evaluated at ``m`` points in one call, on NumPy buffers.

    CasADi's serial ``map`` evaluates the same code at each point in turn, so a point's
    results are those of a call of the function at its arguments, to the last bit (tested);
    what one call saves is the Python around each call (about a quarter of the call's time
    for the fused step of a team's follower) and the caches it cools.

    Args:
        function: The function (compiled or not; as :class:`NumericFunction`, it must keep
            no state between evaluations, since every point shares the evaluation memory).
        m: Number of points.
    """

    def __init__(self, function: ca.Function, m: int, *, catch_prints: bool = False) -> None:
        if m < 1:
            raise ConfigurationError("m", f"at least 1 point, got {m}")
        f = _dense(function)
        self.function = function
        self.m = m
        self._f = f.map(m, "serial")
        self._buffer, self._trigger = self._f.buffer()
        self._sink = io.StringIO() if catch_prints else None  # see NumericFunction
        # Point k's block of a mapped argument or result is row k: the map lays the points'
        # matrices side by side, which in column-major order is one block after another.
        self._ins = [np.zeros((m, f.nnz_in(i))) for i in range(f.n_in())]
        self._outs = [np.zeros((m, f.nnz_out(i))) for i in range(f.n_out())]
        self._shapes = [(f.size1_out(i), f.size2_out(i)) for i in range(f.n_out())]
        for i, a in enumerate(self._ins):
            self._buffer.set_arg(i, a.reshape(-1).data)  # type: ignore[call-arg]
        for i, a in enumerate(self._outs):
            self._buffer.set_res(i, a.reshape(-1).data)  # type: ignore[call-arg]

    @property
    def name(self) -> str:
        """Name of the function mapped."""
        return str(self.function.name())

    def __call__(self, *args: ArrayLike | float) -> list[list[NDArray[np.float64]]]:
        """Evaluate at ``m`` points; each argument gives every point's value of one input.

        An argument is ``(m, k)``, row ``j`` point ``j``'s value of an input with ``k``
        entries (column-major for a matrix), or one value for all points: a scalar or a
        ``(k,)`` array.

        Returns:
            Per point, its results as :class:`NumericFunction` returns them (a vector as a
            view of one fresh array per result, which later calls do not change).

        Raises:
            UsageError: The wrong number of arguments.
            ConfigurationError: An argument of the wrong shape.
            SolverError: The evaluation failed (its return code).
        """
        if len(args) != len(self._ins):
            raise UsageError(f"{self.name}: expected {len(self._ins)} arguments, got {len(args)}")
        for i, (dst, a) in enumerate(zip(self._ins, args, strict=True)):
            arr = np.asarray(a, dtype=float)
            if arr.shape in ((), (dst.shape[1],), dst.shape):
                dst[:] = arr
            else:
                raise ConfigurationError(
                    self.name,
                    f"input {i} ({self._f.name_in(i)}) must have shape {dst.shape} "
                    f"or {(dst.shape[1],)}, got {arr.shape}",
                )
        flag = _evaluate(self.name, self._trigger, self._buffer.ret, self._sink)
        if flag:
            raise SolverError(f"{self.name}: evaluation failed (return code {flag})")
        per_output = [
            _points(a.copy(), r, c) for a, (r, c) in zip(self._outs, self._shapes, strict=True)
        ]
        return [list(point) for point in zip(*per_output, strict=True)]


def _points(block: NDArray[np.float64], r: int, c: int) -> Sequence[NDArray[np.float64]]:
    """Each point's result of shape ``(r, c)`` from its row of ``block``, as NumericFunction's."""
    if c == 1:
        return list(block)
    return [row.reshape(c, r).T.copy() for row in block]
