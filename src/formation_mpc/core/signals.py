"""SIGINT and SIGTERM caught while a block runs, for a command or a node to stop cleanly.

:class:`CaughtSignals` installs one handler for both signals on entering its block (in the
main thread; elsewhere signals cannot be caught, and it does nothing) and restores the
previous handlers on leaving it; nested blocks of one object install once. Its subclasses
say what a signal does (:meth:`CaughtSignals._on_signal`): the commands'
:class:`~formation_mpc.apps.run.StopRequests` and the nodes'
:class:`~formation_mpc.runtime.stopping.StopSignals`.
"""

from __future__ import annotations

import signal
import threading
from types import FrameType, TracebackType
from typing import Any, Self

__all__ = ["FORCE_AFTER", "CaughtSignals"]

#: The signal that stops at once, wherever the program is (the third).
FORCE_AFTER = 3


class CaughtSignals:
    """SIGINT and SIGTERM, counted in :attr:`signals` while the block runs.

    Attributes:
        signals: The signals received, first first.
    """

    def __init__(self) -> None:
        self.signals: list[int] = []
        self._previous: dict[int, Any] = {}
        self._depth = 0

    def __enter__(self) -> Self:
        self._depth += 1
        if self._depth == 1 and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous[sig] = signal.signal(sig, self._on_signal)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._depth -= 1
        if self._depth > 0:
            return
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    @property
    def requested(self) -> bool:
        """Whether a stop was asked for."""
        return bool(self.signals)

    @property
    def signal_name(self) -> str:
        """The first signal's name (``SIGTERM``), or ``""``."""
        return signal.Signals(self.signals[0]).name if self.signals else ""

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        """Count the signal; the third raises :class:`KeyboardInterrupt` (subclasses add)."""
        self.signals.append(signum)
        if len(self.signals) >= FORCE_AFTER:  # the user insists: stop where we are
            raise KeyboardInterrupt(f"{signal.Signals(signum).name} x{len(self.signals)}")
