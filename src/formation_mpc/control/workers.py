"""Persistent worker processes, each owning a fixed part of a job's state.

A :class:`WorkerPool` starts one process per part: a fresh interpreter that runs this
module's ``_main``, so nothing of the parent's state is
inherited, the parent's main script is not run again (no ``if __name__ == "__main__"``
guard is needed, unlike ``multiprocessing``'s ``spawn``), and nothing compiled is ever sent.
The worker gets one end of a local socket pair as an inherited descriptor. Each builds its
object once, from a picklable factory and its part, then answers method calls on it until
closed. A call goes to every worker at once and waits for all the answers, so the workers
run in parallel.

The processes end on every path: :meth:`WorkerPool.close` (also on leaving a ``with``
block, and when the pool is garbage-collected) asks each to stop and terminates it if it
does not within a bounded time; a worker whose parent has gone (however it ended) sees its
pipe close and stops, so nothing is registered to run at exit. A wait for a worker is
bounded in time, and a worker that dies fails the call at once. POSIX only (the pipe is
passed as a file descriptor).
"""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import time
import weakref
from collections.abc import Callable, Sequence
from multiprocessing import Pipe
from multiprocessing.connection import Connection
from typing import Any

from formation_mpc.core.errors import SolverError

__all__ = ["WorkerError", "WorkerPool"]

#: Seconds a worker may take to build its object (compiled problems come from the cache).
START_TIMEOUT = 600.0

#: Seconds a call may take before the pool gives up on it.
CALL_TIMEOUT = 600.0

#: Seconds a worker gets to stop after it is asked before it is terminated.
STOP_TIMEOUT = 5.0


#: A worker's numeric libraries run on one thread each (unless the environment says
#: otherwise): the workers are the parallelism, and idle threads that spin would take
#: their cores.
_ONE_THREAD = {v: "1" for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}

#: What a worker process runs.
_WORKER_MAIN = f"import sys; from {__name__} import _main; _main(int(sys.argv[1]))"


class WorkerError(SolverError):
    """A worker process died, did not answer in time, or could not build its object."""


def _sendable(exc: Exception) -> Exception:
    """``exc`` if it survives pickling, else a :class:`WorkerError` that says what it was."""
    try:
        pickle.loads(pickle.dumps(exc))
    except Exception:
        return WorkerError(f"{type(exc).__name__} in a worker: {exc}")
    return exc


def _unwrap(replies: list[tuple[str, Any]]) -> list[Any]:
    """The values of the replies; the first error among them raised."""
    for status, value in replies:
        if status == "error":
            raise value
    return [value for _, value in replies]


def _serve(conn: Connection) -> None:
    """A worker's loop: build the object, then answer ``(method, args)`` until told to stop."""
    try:
        factory, part = conn.recv()
        target = factory(part)
    except Exception as exc:  # reported to the parent, which raises it
        conn.send(("error", _sendable(exc)))
        return
    conn.send(("ok", None))
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            return
        if message is None:
            return
        method, args = message
        try:
            reply = ("ok", getattr(target, method)(*args))
        except Exception as exc:  # the parent raises it
            reply = ("error", _sendable(exc))
        conn.send(reply)


def _stop(procs: list[subprocess.Popen[bytes]], conns: list[Connection], timeout: float) -> None:
    """Ask every worker to stop, wait up to ``timeout`` s in all, terminate the rest."""
    for conn in conns:
        try:
            conn.send(None)
        except (OSError, ValueError):
            pass
    deadline = time.monotonic() + timeout
    for proc in procs:
        for end in (None, proc.terminate, proc.kill):
            if end is not None:
                end()
            try:
                proc.wait(max(0.1, deadline - time.monotonic()) if end is None else timeout)
                break
            except subprocess.TimeoutExpired:
                continue
    for conn in conns:
        conn.close()


class WorkerPool:
    """One process per part; each holds ``factory(part)`` and runs its methods.

    Args:
        factory: Picklable callable (a module-level function, or a
            :func:`functools.partial` of one) that builds a worker's object from its part.
        parts: The parts, one per worker (each a tuple of names).
        start_timeout: Seconds to wait for every worker to build its object (default
            :data:`START_TIMEOUT`).

    Raises:
        WorkerError: A worker could not build its object, died, or took too long (the
            pool is closed again).
    """

    def __init__(
        self,
        factory: Callable[[Sequence[str]], Any],
        parts: Sequence[Sequence[str]],
        start_timeout: float | None = None,
    ) -> None:
        self.parts = [tuple(p) for p in parts]
        self._procs: list[subprocess.Popen[bytes]] = []
        self._conns: list[Connection] = []
        self._closed = False
        self._pending = False  # a call submitted and not yet collected
        self._finalizer = weakref.finalize(self, _stop, self._procs, self._conns, STOP_TIMEOUT)
        self._finalizer.atexit = False  # the workers stop when their connection closes
        try:
            self._start(factory)
            _unwrap(self._receive(START_TIMEOUT if start_timeout is None else start_timeout))
        except BaseException:
            self.close()
            raise

    def _start(self, factory: Callable[[Sequence[str]], Any]) -> None:
        """Start the workers, each with one end of a pipe, and send each its factory and part."""
        env = {**_ONE_THREAD, **os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
        for part in self.parts:
            ours, theirs = Pipe(duplex=True)
            try:
                fd = theirs.fileno()
                proc = subprocess.Popen(
                    [sys.executable, "-c", _WORKER_MAIN, str(fd)], pass_fds=(fd,), env=env
                )
            finally:
                theirs.close()
            self._procs.append(proc)
            self._conns.append(ours)
            ours.send((factory, part))

    @property
    def size(self) -> int:
        """Number of workers."""
        return len(self._procs)

    @property
    def pids(self) -> list[int]:
        """The workers' process ids."""
        return [p.pid for p in self._procs]

    def call(
        self, method: str, args: Sequence[tuple[Any, ...]], timeout: float | None = None
    ) -> list[Any]:
        """Call ``method`` on every worker's object (``args[i]`` for worker ``i``) at once.

        :meth:`submit` then :meth:`collect`.

        Returns:
            The results, in the order of the parts.

        Raises:
            WorkerError: A worker died or did not answer within ``timeout`` s (default
                :data:`CALL_TIMEOUT`). The pool is then closed, as after an interrupt.
            Exception: The first exception a worker's method raised, as raised there, once
                every worker has answered (the pool stays open).
        """
        self.submit(method, args)
        return self.collect(timeout)

    def submit(self, method: str, args: Sequence[tuple[Any, ...]]) -> None:
        """Start ``method`` on every worker's object (``args[i]`` for worker ``i``).

        The workers run while the caller does something else; :meth:`collect` waits for
        their answers, and must come before the next :meth:`submit`.

        Raises:
            WorkerError: The pool is closed, a worker has died, or a call is still due (the
                pool is then closed: its answers would be taken for the next call's).
        """
        if self._closed:
            raise WorkerError("the worker pool is closed")
        if self._pending:
            self.close()
            raise WorkerError("a call was submitted before the last one was collected")
        self._pending = True
        sent = False
        try:
            for proc, conn, a in zip(self._procs, self._conns, args, strict=True):
                try:
                    conn.send((method, tuple(a)))
                except OSError as exc:  # its end of the pipe is closed: it has died
                    raise WorkerError(f"worker {proc.pid} died (its pipe closed)") from exc
            sent = True
        finally:
            if not sent:  # a worker failed, or an interrupt: replies still due are lost
                self.close()

    def collect(self, timeout: float | None = None) -> list[Any]:
        """The answers to the last :meth:`submit`, in the order of the parts.

        Raises:
            WorkerError: Nothing was submitted, or a worker died or did not answer within
                ``timeout`` s (default :data:`CALL_TIMEOUT`); the pool is then closed, as
                after an interrupt.
            Exception: The first exception a worker's method raised, as raised there, once
                every worker has answered (the pool stays open).
        """
        if self._closed:
            raise WorkerError("the worker pool is closed")
        if not self._pending:
            raise WorkerError("no call to collect")
        received = False
        try:
            replies = self._receive(CALL_TIMEOUT if timeout is None else timeout)
            received = True
        finally:
            if not received:  # a worker failed, or an interrupt: replies still due are lost
                self.close()
        self._pending = False
        return _unwrap(replies)

    def _receive(self, timeout: float) -> list[tuple[str, Any]]:
        """Every worker's next reply, waiting at most ``timeout`` s in all."""
        deadline = time.monotonic() + timeout
        replies = []
        for proc, conn in zip(self._procs, self._conns, strict=True):
            while not conn.poll(0.2):
                if proc.poll() is not None:
                    raise WorkerError(f"worker {proc.pid} died (exit code {proc.returncode})")
                if time.monotonic() > deadline:
                    raise WorkerError(f"worker {proc.pid} did not answer within {timeout:g} s")
            try:
                replies.append(conn.recv())
            except (EOFError, OSError) as exc:
                raise WorkerError(f"worker {proc.pid} died (its pipe closed)") from exc
        return replies

    @property
    def closed(self) -> bool:
        """Whether the workers have been stopped (by :meth:`close`, or after a failure)."""
        return self._closed

    def close(self) -> None:
        """Stop the workers (bounded in time); calling it again does nothing."""
        self._closed = True
        self._finalizer()

    def __enter__(self) -> WorkerPool:
        """The pool itself."""
        return self

    def __exit__(self, *exc: object) -> None:
        """:meth:`close`."""
        self.close()


def _main(fd: int) -> None:
    """A worker process: serve the parent on the pipe end ``fd`` it was given.

    An interrupt from the terminal is the parent's to handle (it then stops the workers).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with Connection(fd) as conn:
        _serve(conn)
