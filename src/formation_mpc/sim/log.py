"""The run log: what a closed loop has recorded so far, kept whole when a run stops early."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from formation_mpc.results.record import DIAGNOSTIC_COLUMNS, POSE_DIAGNOSTICS

__all__ = ["RunLog"]


class RunLog:
    """What a closed loop has recorded so far; a run that stops early keeps all of it.

    Attributes:
        times: Sample times.
        poses: Follower poses at each sample.
        commands: Commands applied over each completed step.
        diags: Diagnostic columns, one value per completed step.
        final: The columns of ``POSE_DIAGNOSTICS`` at the final poses (set by the loop).
        status: ``"completed"``, ``"failed"`` or ``"interrupted"``.
        reason: Why the run stopped early.
    """

    def __init__(self, step: float) -> None:
        self.step = step
        self.times: list[float] = []
        self.poses: list[NDArray[np.float64]] = []
        self.commands: list[NDArray[np.float64]] = []
        self.diags: dict[str, list[Any]] = {}
        self.final: dict[str, Any] = {}
        self.status, self.reason = "completed", ""

    def sample(self, t: float, poses: NDArray[np.float64]) -> None:
        """Record the poses at the start of a step."""
        self.times.append(t)
        self.poses.append(poses.copy())

    def applied(self, command: NDArray[np.float64], row: dict[str, Any]) -> None:
        """Record a step's command and diagnostics (columns seen late are padded)."""
        n = len(self.commands)
        for key in list(self.diags) + [c for c in row if c not in self.diags]:
            self.diags.setdefault(key, [""] * n).append(row.get(key, ""))
        self.commands.append(command)

    def stopped(self, exc: BaseException, t: float) -> None:
        """Record why the run stopped early."""
        if isinstance(exc, KeyboardInterrupt):
            # raised with the signal's name by the stop requests (Ctrl-C is SIGINT)
            # (a third signal's reads "SIGTERM x3")
            name = str(exc).split(" ")[0]
            by = {"SIGINT": "the user (SIGINT)", "SIGTERM": "SIGTERM"}.get(name, "the user")
            self.status, self.reason = "interrupted", f"interrupted by {by} at t = {t:.3f} s"
        else:
            self.status = "failed"
            self.reason = f"{type(exc).__name__} at t = {t:.3f} s: {exc}"

    def close(self, poses: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Sample times and poses, the final poses last (a sample without command dropped)."""
        n = len(self.commands)
        times = [*self.times[:n], n * self.step]
        return np.asarray(times), np.asarray([*self.poses[:n], poses.copy()])

    def diagnostics(self) -> dict[str, list[Any]]:
        """Diagnostic columns, the documented ones first.

        A column of ``POSE_DIAGNOSTICS`` ends with its value at the final poses
        (:attr:`final`), where one was measured.
        """
        ordered = {c: self.diags[c] for c in DIAGNOSTIC_COLUMNS if c in self.diags}
        ordered.update({c: v for c, v in self.diags.items() if c not in ordered})
        n = len(self.commands)
        for c in POSE_DIAGNOSTICS:
            if c in ordered and c in self.final and len(ordered[c]) == n:
                ordered[c] = [*ordered[c], self.final[c]]
        return ordered
