"""Progress of a study: a live bar on a terminal (rich), nothing otherwise."""

from __future__ import annotations

import sys
from typing import Any, Protocol

from formation_mpc.sweeps._extra import require

__all__ = ["NoProgress", "Progress", "RichProgress", "make_progress"]


class Progress(Protocol):
    """What the runner reports to: rows done and failed, as batches finish."""

    def start(self, total: int, done: int) -> None:
        """``total`` rows in the study, ``done`` of them already in the table."""
        ...

    def advance(self, rows: int, failed: int) -> None:
        """A batch of ``rows`` rows finished, ``failed`` of them did not complete."""
        ...

    def stop(self) -> None:
        """The study finished or stopped."""
        ...


class NoProgress:
    """Reports nothing (not a terminal, or ``--quiet``)."""

    def start(self, total: int, done: int) -> None:
        """Nothing."""

    def advance(self, rows: int, failed: int) -> None:
        """Nothing."""

    def stop(self) -> None:
        """Nothing."""


class RichProgress:
    """A live bar: rows done of all, failures, rate (rows/s) and time left.

    Args:
        label: What the bar is of (the study's name).
        unit: What is counted, for the rate (``rows``; ``cells`` while they are checked).
        failed: The word for those that did not pass (``failed``; ``bad`` cells).
        transient: Clear the bar when it stops, in place of leaving it on the screen.
    """

    def __init__(
        self, label: str, *, unit: str = "rows", failed: str = "failed", transient: bool = False
    ) -> None:
        progress, console = require("rich.progress", "rich.console")
        self._rich = progress
        self._console = console.Console(stderr=True)
        self._label = label
        self._unit = unit
        self._failed_word = failed
        self._transient = transient
        self._bar: Any = None
        self._task: Any = None
        self._failed = 0

    def start(self, total: int, done: int) -> None:
        """Show the bar."""
        p = self._rich
        self._bar = p.Progress(
            p.TextColumn("[bold]{task.description}"),
            p.BarColumn(),
            p.MofNCompleteColumn(),
            p.TextColumn(f"{{task.fields[failed]}} {self._failed_word}"),
            p.TextColumn("{task.fields[rate]}"),
            p.TimeRemainingColumn(),
            console=self._console,
            transient=self._transient,
        )
        self._bar.start()
        self._task = self._bar.add_task(self._label, total=total, completed=done, failed=0, rate="")

    def advance(self, rows: int, failed: int) -> None:
        """Move the bar on by a finished batch."""
        self._failed += failed
        self._bar.advance(self._task, rows)
        speed = self._bar.tasks[0].speed
        rate = f"{speed:.1f} {self._unit}/s" if speed else ""
        self._bar.update(self._task, failed=self._failed, rate=rate)

    def stop(self) -> None:
        """Leave the final bar on the screen (or clear it, if transient)."""
        if self._bar is not None:
            self._bar.stop()


def make_progress(label: str, quiet: bool, **options: Any) -> Progress:
    """A live bar when stderr is a terminal and not ``quiet``, else nothing.

    ``options`` go to :class:`RichProgress` (``unit``, ``failed``, ``transient``).
    """
    if quiet or not sys.stderr.isatty():
        return NoProgress()
    return RichProgress(label, **options)
