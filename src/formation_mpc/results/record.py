"""The record of one closed-loop run, and its ``trajectory.csv`` form.

``trajectory.csv`` has one row per control step ``k`` at ``t = k * step``: the leader, then
each follower (pose at ``t`` and the command applied over ``[t, t + step)``), then the
formation states, then the controller's diagnostics. The last row, at the end of the run's
whole steps (``t = duration`` on the step grid; see :func:`formation_mpc.sim.loop.run_steps`),
holds the final poses and leaves the command and diagnostic cells empty, except those
measured on the poses (:data:`POSE_DIAGNOSTICS`), which it gives at the final poses.
"""

from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from numpy.typing import NDArray

from formation_mpc.core.errors import ResultsError

__all__ = [
    "DIAGNOSTIC_COLUMNS",
    "POSE_DIAGNOSTICS",
    "SimResult",
    "TrajectoryTable",
    "read_trajectory",
    "read_trajectory_table",
]

#: Diagnostic columns, in order, after the formation states (MPC issue).
DIAGNOSTIC_COLUMNS = ("cost", "iterations", "status", "solve_ms", "terminal_ok")

#: Diagnostics measured on the true poses, not made by a step: they have a value at every
#: sample, the final poses included (``K + 1``), where the others have one per step (``K``).
POSE_DIAGNOSTICS = ("min_separation", "min_clearance")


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
        diagnostics: Per-step diagnostic arrays of length ``K`` (``cost``, ``status``, ...);
            those of :data:`POSE_DIAGNOSTICS`, ``K + 1`` (the final poses' last).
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
    def obstacle_clearance(self) -> float:
        """Distance (m) a centre must keep from an obstacle's edge: half the safety radius.

        A robot counts as a disc of that radius (the plans and the safety filter keep it);
        0, the edge itself, without a safety radius.
        """
        return 0.5 * float(self.safety_radius) if self.safety_radius is not None else 0.0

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


@dataclass(frozen=True)
class TrajectoryTable:
    """The cells of a ``trajectory.csv``, by column, and where each row is in the file.

    Attributes:
        columns: Each column's raw cell strings, in the header's order; one cell per row,
            but for the columns a last row cut short leaves without one.
        lines: The line of the file each row starts on (the header is line 1).
        cut_short: Whether the file ends in the middle of a row (its last row has fewer
            values than the header, or its last line has no end): what a write stopped
            midway leaves.
    """

    columns: dict[str, list[str]]
    lines: list[int]
    cut_short: bool


def read_trajectory(path: str | Path) -> dict[str, list[str]]:
    """Read a ``trajectory.csv`` into columns of raw cell strings.

    A last row cut short is kept as far as it goes (see :func:`read_trajectory_table`).

    Raises:
        ResultsError: As :func:`read_trajectory_table`.
    """
    return read_trajectory_table(path).columns


def read_trajectory_table(path: str | Path) -> TrajectoryTable:
    """Read a ``trajectory.csv``: its columns, each row's line, and whether it is cut short.

    Blank lines are skipped. A last row with fewer values than the header is what a write
    stopped midway leaves: its cells go to the first columns and ``cut_short`` says so, for
    the caller to refuse or accept.

    Raises:
        ResultsError: Naming the file, if it is not UTF-8 text, is empty (no header row),
            names a column twice, or has a row (other than a last one cut short) with
            another number of values than the header.
    """
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            columns, lines, short = _read_rows(path, fh)
    except UnicodeDecodeError:
        raise ResultsError(str(path), _not_utf8(Path(path))) from None
    unended = bool(lines) and not _ends_a_line(Path(path))  # cut within its last line
    return TrajectoryTable(columns, lines, cut_short=short or unended)


def _ends_a_line(path: Path) -> bool:
    """Whether the file's last byte ends a line (or the file is empty)."""
    with open(path, "rb") as fh:
        fh.seek(0, os.SEEK_END)
        size = fh.tell()
        fh.seek(max(size - 1, 0))
        return fh.read(1) in (b"\n", b"")


def _read_rows(path: str | Path, fh: TextIO) -> tuple[dict[str, list[str]], list[int], bool]:
    """The columns and row lines of a ``trajectory.csv``; whether its last row is short."""
    reader = csv.reader(fh)
    try:
        return _rows_of(path, reader)
    except csv.Error as exc:
        raise ResultsError(str(path), f"line {reader.line_num}: not CSV ({exc})") from None


def _rows_of(path: str | Path, reader: Any) -> tuple[dict[str, list[str]], list[int], bool]:
    """:func:`_read_rows` of a ``csv.reader``."""
    header = next(reader, None)
    if header is None:
        raise ResultsError(str(path), "empty file, no header row")
    _check_header(path, header)
    cols: dict[str, list[str]] = {h: [] for h in header}
    lines: list[int] = []
    short: tuple[int, int] | None = None  # (line, values) of a row short of the header
    start = reader.line_num + 1  # the line the next row starts on
    for row in reader:
        if row:
            if short is not None:  # a short row that is not the last one
                raise ResultsError(str(path), _width_problem(*short, len(header)))
            if len(row) > len(header):
                raise ResultsError(str(path), _width_problem(start, len(row), len(header)))
            if len(row) < len(header):
                short = (start, len(row))
            lines.append(start)
            for h, v in zip(header, row, strict=False):
                cols[h].append(v)
        start = reader.line_num + 1
    return cols, lines, short is not None


def _not_utf8(path: Path) -> str:
    """Where a file stops being UTF-8: ``not UTF-8 text (byte 0xff at line 13, offset 4004)``."""
    data = path.read_bytes()
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        return f"not UTF-8 text (byte 0x{data[exc.start]:02x} at line {line}, offset {exc.start})"
    return "not UTF-8 text"


def _check_header(path: str | Path, header: list[str]) -> None:
    """Refuse a header that names a column twice (the second would hide the first)."""
    seen: dict[str, int] = {}
    for name in header:
        seen[name] = seen.get(name, 0) + 1
    twice = [name for name, n in seen.items() if n > 1]
    if twice:
        name = twice[0]
        times = "twice" if seen[name] == 2 else f"{seen[name]} times"
        raise ResultsError(str(path), f"column {name or '(unnamed)'} appears {times}")


def _width_problem(line: int, values: int, header: int) -> str:
    """``line 4 has 12 values, the header 37``."""
    return f"line {line} has {values} value{'s' if values != 1 else ''}, the header {header}"
