"""The worker plugin holding each Dask worker's controllers (imported only with distributed)."""

from __future__ import annotations

import signal
import threading
from typing import Any

from distributed import WorkerPlugin

from formation_mpc.sweeps.engine import ControllerCache

__all__ = ["ControllerCachePlugin"]


class ControllerCachePlugin(WorkerPlugin):
    """Gives each worker one :class:`ControllerCache`, made on the worker, never shipped.

    With ``ignore_sigint`` (the study's own local cluster) a worker ignores Ctrl-C, a
    restarted one too: the study's process handles it for them all.
    """

    def __init__(self, ignore_sigint: bool = False) -> None:
        self.cache = ControllerCache()
        self.ignore_sigint = ignore_sigint

    def setup(self, worker: Any) -> None:
        """Start the worker with an empty cache (and Ctrl-C ignored, if asked)."""
        self.cache = ControllerCache()
        if self.ignore_sigint and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)

    def teardown(self, worker: Any) -> None:
        """Drop the worker's controllers."""
        self.cache = ControllerCache()
