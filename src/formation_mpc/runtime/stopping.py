"""SIGINT and SIGTERM in a node process: one stop request that lets the node save its work.

A launch's nodes are stopped by the launcher (SIGTERM, by pid) or, from a terminal, all at
once by Ctrl-C (SIGINT to the whole process group). Either way a node must end the way it
ends normally: the plant stops its loop and still hands its log over, marked
``interrupted``; the recorder goes on waiting for that log and writes the results folder;
the other nodes leave their loops; and every node writes its statistics.

:class:`StopSignals` makes both signals one request. The first one calls ``on_stop`` and,
while :attr:`StopSignals.raising` is set, raises :class:`KeyboardInterrupt` (raising is
cleared then: it happens once); otherwise it is only noted for the node to poll
(:attr:`StopSignals.requested`). A second signal is only counted; a third raises
:class:`KeyboardInterrupt` wherever the node is, so a node that hangs can still be stopped.
"""

from __future__ import annotations

import signal
from collections.abc import Callable
from types import FrameType

from formation_mpc.core.signals import CaughtSignals

__all__ = ["StopSignals"]


class StopSignals(CaughtSignals):
    """SIGINT and SIGTERM as one stop request (a context manager; main thread only).

    Args:
        on_stop: Called at the first signal (say, to close a mailbox a loop waits on).
        raising: Whether the first signal raises :class:`KeyboardInterrupt`.

    Attributes:
        signals: The signals received, first first.
        raising: Whether the next first signal raises (cleared once it has).
    """

    def __init__(self, on_stop: Callable[[], None] | None = None, *, raising: bool = False):
        super().__init__()
        self.on_stop = on_stop
        self.raising = raising

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        super()._on_signal(signum, _frame)  # counts it; the third raises
        name = signal.Signals(signum).name
        if len(self.signals) > 1:
            return
        if self.on_stop is not None:
            self.on_stop()
        if self.raising:
            self.raising = False
            raise KeyboardInterrupt(name)
