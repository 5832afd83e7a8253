"""The record of one closed-loop run, and its ``trajectory.csv`` form.

``trajectory.csv`` has one row per control step ``k`` at ``t = k * step``: the leader, then
each follower (pose at ``t`` and the command applied over ``[t, t + step)``), then the
formation states, then the controller's diagnostics. The last row, at ``t = duration``,
holds the final poses and leaves the command and diagnostic cells empty.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formation_mpc.core.errors import ResultsError

__all__ = ["DIAGNOSTIC_COLUMNS", "SimResult", "read_trajectory"]

#: Diagnostic columns, in order, after the formation states (MPC issue).
DIAGNOSTIC_COLUMNS = ("cost", "iterations", "status", "solve_ms", "terminal_ok")


@dataclass
class SimResult:
    """A closed-loop run, sampled at the control steps.

    With ``K`` control steps completed, arrays indexed by sample have ``K + 1`` rows (the
    last holds the final poses) and command arrays have ``K`` rows.

    Attributes:
        name: Scenario name.
        model: ``"l-psi"`` or ``"l-l"``.
        step: Control interval (s).
        times: ``(K + 1,)`` sample times (s).
        leader_poses: ``(K + 1, 3)``; ``leader_inputs``: ``(K + 1, 2)``.
        follower_names: Followers in order (``j``, then ``k``).
        follower_poses: ``(K + 1, n_followers, 3)``.
        commands: ``(K, n_followers, 2)`` commands applied over each step.
        state_names: Formation state names (``l_ij``, ``psi_ij``, ...).
        angle_states: Which formation states are angles.
        states: ``(K + 1, nz)`` measured formation states.
        desired: ``(nz,)`` desired formation states.
        limits: ``{"v_min", "v_max", "w_max", "d"}`` of the followers.
        diagnostics: Per-step diagnostic arrays of length ``K`` (``cost``, ``status``, ...).
        status: ``"completed"``, ``"failed"`` or ``"interrupted"``.
        reason: Why a run stopped early (empty when completed).
        controller: Name of the controller that produced the commands.
        stage_weights: Diagonal of ``P``, for the closed-loop cost ``sum step z'Pz``.
        state_followers: For each formation state, the index of the follower it belongs to
            (empty: the paper's models, where ``l-psi`` has one follower and ``l-l`` gives
            ``l_ij, psi_ij`` to ``j`` and ``l_ik, l_jk`` to ``k``).
        links: The team's links (for figures); empty for the paper's models.
        obstacles: Circles ``[x, y, radius]`` of the scenario.
        safety_radius: The team's safety radius, if any.
        warned_spans: The intervals ``[start, end]`` (s) in which the feasibility check
            finds a slot the robots cannot hold (what the run must recover from, see
            :mod:`formation_mpc.results.recovery`); empty when it finds none.
    """

    name: str
    model: str
    step: float
    times: NDArray[np.float64]
    leader_poses: NDArray[np.float64]
    leader_inputs: NDArray[np.float64]
    follower_names: list[str]
    follower_poses: NDArray[np.float64]
    commands: NDArray[np.float64]
    state_names: list[str]
    angle_states: list[bool]
    states: NDArray[np.float64]
    desired: NDArray[np.float64]
    limits: dict[str, float]
    diagnostics: dict[str, list[Any]] = field(default_factory=dict)
    status: str = "completed"
    reason: str = ""
    controller: str = ""
    stage_weights: list[float] = field(default_factory=list)
    state_followers: list[int] = field(default_factory=list)
    links: list[dict[str, Any]] = field(default_factory=list)
    obstacles: list[list[float]] = field(default_factory=list)
    safety_radius: float | None = None
    warned_spans: list[list[float]] = field(default_factory=list)

    @property
    def errors(self) -> NDArray[np.float64]:
        """Formation errors ``desired - actual``, ``(K + 1, nz)``."""
        return self.desired[None, :] - self.states

    # ------------------------------------------------------------------ CSV
    def columns(self) -> list[str]:
        """Column names of ``trajectory.csv``."""
        cols = ["t", "leader_x", "leader_y", "leader_theta", "leader_v", "leader_w"]
        for name in self.follower_names:
            cols += [f"{name}_{c}" for c in ("x", "y", "theta", "v", "w")]
        cols += list(self.state_names)
        cols += [c for c in DIAGNOSTIC_COLUMNS if c in self.diagnostics]
        cols += [c for c in self.diagnostics if c not in DIAGNOSTIC_COLUMNS]
        return cols

    def to_csv(self) -> str:
        """The run as ``trajectory.csv`` text."""
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(self.columns())
        diag_cols = [c for c in self.columns() if c in self.diagnostics]
        n_cmd = len(self.commands)
        for k, t in enumerate(self.times):
            row: list[Any] = [
                _time(t),
                *(_num(v) for v in self.leader_poses[k]),
                *(_num(v) for v in self.leader_inputs[k]),
            ]
            for f in range(len(self.follower_names)):
                row += [_num(v) for v in self.follower_poses[k, f]]
                row += [_num(v) for v in self.commands[k, f]] if k < n_cmd else ["", ""]
            row += [_num(v) for v in self.states[k]]
            for c in diag_cols:
                vals = self.diagnostics[c]
                row.append(_cell(vals[k]) if k < len(vals) else "")
            writer.writerow(row)
        return buf.getvalue()


def _num(x: float) -> str:
    return repr(float(x))


def _time(t: float) -> str:
    """A sample time ``k * step`` to the nanosecond: ``0.6``, not ``0.6000000000000001``."""
    return repr(round(float(t), 9))


def _cell(x: Any) -> str:
    if isinstance(x, bool | np.bool_):
        return "1" if x else "0"
    if isinstance(x, int | np.integer):
        return str(int(x))
    if isinstance(x, float | np.floating):
        return repr(float(x))
    return str(x)


def read_trajectory(path: str | Path) -> dict[str, list[str]]:
    """Read a ``trajectory.csv`` into columns of raw cell strings.

    Raises:
        ResultsError: If the file is empty (no header row).
    """
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None:
            raise ResultsError(str(path), "empty file, no header row")
        cols: dict[str, list[str]] = {h: [] for h in header}
        for row in reader:
            for h, v in zip(header, row, strict=False):
                cols[h].append(v)
    return cols
