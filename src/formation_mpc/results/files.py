"""Results on disk: ``trajectory.csv``, ``metrics.json`` and ``scenario.yaml``, written atomically.

Every file of the package (results, figures, animations) is written through one writer,
:func:`atomic_path`: the content goes to a temporary file in the destination's folder, which
then replaces the destination by a rename, so a reader never sees half a file and a crash
never leaves one. A file system that refuses the write (read-only, full, a name too long)
is an :class:`~formation_mpc.core.errors.OutputError` naming the file.

A results folder is used by one run at a time (:func:`results_folder`): the place is
checked at the door (a folder or creatable, writable, with room for the run's expected
size), locked against a second run, and cleared of temporary files a killed run left; when
the run starts writing, :meth:`ResultsFolder.clear_previous` removes the files of the
folder's previous run, so a folder's files always come from one run.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formation_mpc.core.errors import OutputError, ResultsError
from formation_mpc.results.metrics import compute_metrics
from formation_mpc.results.record import (
    POSE_DIAGNOSTICS,
    SimResult,
    TrajectoryTable,
    read_trajectory_table,
)

__all__ = [
    "MAX_POSE",
    "RUN_FILES",
    "ResultsFolder",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_output_folder",
    "expected_run_bytes",
    "load_result",
    "os_problem",
    "results_folder",
    "run_metadata",
    "write_metrics",
    "write_run",
]

#: What ``metrics.json["run"]`` must hold for :func:`load_result`.
_REQUIRED_RUN_KEYS = (
    "name",
    "model",
    "step",
    "follower_names",
    "state_names",
    "angle_states",
    "desired",
    "limits",
)
#: The files a run may leave in its folder (those of a previous run are removed).
RUN_FILES = (
    "trajectory.csv",
    "metrics.json",
    "scenario.yaml",
    "figure.png",
    "animation.gif",
    "animation.mp4",
)
_LOCK_NAME = ".lock"
#: Bytes of a figure and the JSON and YAML files, on top of the CSV's estimate.
_FIXED_BYTES = 1_000_000
#: Bytes a CSV cell takes at most (``-1.2345678901234567e+00`` and a comma).
_CELL_BYTES = 25
_POSE = ("x", "y", "theta")
_COMMAND = ("v", "w")
#: Largest magnitude (m, rad or s) of a pose or a time read back: no run goes so far (a
#: scenario's positions are within 1e6 m, robots at most 100 m/s), and values near the
#: largest float leave the figures' axes nothing to draw (their span overflows).
MAX_POSE = 1e12
#: Fields of ``metrics.json`` that must be strings when present.
_TEXT_KEYS = ("status", "reason")


# ---------------------------------------------------------------------------- writing
@contextlib.contextmanager
def atomic_path(path: str | Path, *, suffix: str | None = None) -> Iterator[Path]:
    """A temporary file name beside ``path`` that replaces ``path`` when the block succeeds.

    For writers that need a file name (Pillow, matplotlib's ``savefig``, ``ffmpeg``): write
    the whole file to the yielded path; on leaving the block it is made readable by all
    (``0o644``) and renamed onto ``path``. If the block raises, the temporary file is
    removed and ``path`` keeps its old content. Missing parent folders are created.

    Args:
        path: The destination file.
        suffix: Ending of the temporary name, for writers that pick a format by it; by
            default the destination's own suffix.

    Yields:
        The temporary path (an empty file, in the destination's folder).
    """
    dest = Path(path)
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(_where(exc, dest.parent), os_problem(exc)) from exc
    try:
        fd, name = tempfile.mkstemp(
            prefix=f".{dest.name}.",
            suffix=dest.suffix if suffix is None else suffix,
            dir=dest.parent,
        )
    except OSError as exc:  # the temporary's name means nothing to the user: name dest
        raise OutputError(str(dest), os_problem(exc)) from exc
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, 0o644)  # mkstemp makes it private; results are for sharing
        os.replace(tmp, dest)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) and not isinstance(exc, OutputError | FileNotFoundError):
            raise OutputError(str(dest), os_problem(exc)) from exc
        raise


def os_problem(exc: OSError) -> str:
    """What an :class:`OSError` says, in the words of a one-line message (no errno, no path)."""
    if exc.errno == errno.ENOSPC:
        return "no space left on the device"
    text = exc.strerror or str(exc) or type(exc).__name__
    return text[:1].lower() + text[1:]


def _where(exc: OSError, default: Path) -> str:
    """The path an :class:`OSError` names, else ``default``."""
    return str(exc.filename) if exc.filename else str(default)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically, in UTF-8, line endings as given."""
    atomic_write_bytes(path, text.encode("utf-8"))


def _jsonable(x: Any) -> Any:
    """``x`` with numpy values as Python ones and non-finite floats as ``None``."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def run_metadata(result: SimResult) -> dict[str, Any]:
    """What :func:`load_result` needs besides the CSV (``metrics.json["run"]``)."""
    return {
        "name": result.name,
        "model": result.model,
        "controller": result.controller,
        "step": result.step,
        "follower_names": result.follower_names,
        "state_names": result.state_names,
        "angle_states": result.angle_states,
        "desired": result.desired.tolist(),
        "limits": result.limits,
        "stage_weights": result.stage_weights,
        "state_followers": result.state_followers,
        "links": result.links,
        "obstacles": result.obstacles,
        "safety_radius": result.safety_radius,
        "warned_spans": result.warned_spans,
    }


def write_run(
    result: SimResult, out_dir: str | Path, scenario_yaml: str | None = None
) -> dict[str, Any]:
    """Write a run's files into ``out_dir`` and return its metrics.

    ``metrics.json``, which says whether the run completed, is written last: a folder that
    has it has the trajectory and the scenario too.

    Raises:
        OutputError: If the folder cannot be created or a file cannot be written.
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(_where(exc, out), os_problem(exc)) from exc
    metrics = compute_metrics(result)
    metrics["run"] = run_metadata(result)
    atomic_write_text(out / "trajectory.csv", result.to_csv())
    if scenario_yaml is not None:
        atomic_write_text(out / "scenario.yaml", scenario_yaml)
    write_metrics(out, metrics)
    return metrics


def write_metrics(out_dir: str | Path, metrics: dict[str, Any]) -> None:
    """Write (or rewrite) a run's ``metrics.json``, non-finite numbers as ``null``."""
    atomic_write_text(
        Path(out_dir) / "metrics.json", json.dumps(_jsonable(metrics), indent=2) + "\n"
    )


def expected_run_bytes(n_steps: int, n_columns: int) -> int:
    """A generous estimate of the bytes a run's folder takes (CSV, JSON, YAML, figure)."""
    return (n_steps + 2) * max(n_columns, 1) * _CELL_BYTES + _FIXED_BYTES


# ---------------------------------------------------------------------------- the folder
class ResultsFolder:
    """A results folder held by one run (see :func:`results_folder`).

    Attributes:
        path: The folder.
    """

    def __init__(self, path: Path, fd: int) -> None:
        self.path = path
        self._fd = fd

    def clear_previous(self, keep: tuple[str, ...] = ()) -> list[str]:
        """Remove the files a previous run left (:data:`RUN_FILES` but ``keep``); return them."""
        removed = []
        for name in RUN_FILES:
            target = self.path / name
            if name not in keep and target.is_file():
                try:
                    target.unlink()
                except OSError as exc:
                    raise OutputError(str(target), os_problem(exc)) from exc
                removed.append(name)
        return removed

    def release(self) -> None:
        """Give the folder up (the lock's pid file goes, the lock itself with the descriptor)."""
        if self._fd < 0:
            return
        with contextlib.suppress(OSError):
            (self.path / _LOCK_NAME).unlink(missing_ok=True)
        os.close(self._fd)
        self._fd = -1


@contextlib.contextmanager
def results_folder(path: str | Path, expected_bytes: int = 0) -> Iterator[ResultsFolder]:
    """Hold a results folder for one run: checked, locked, cleared of stray temporary files.

    The lock is an advisory ``flock`` on the folder itself, which the system releases when
    the process ends however it ends; the holder's pid is written to ``.lock`` in the
    folder so a second run can name it.

    Args:
        path: The folder (created with its parents if missing).
        expected_bytes: Room the run needs (see :func:`expected_run_bytes`).

    Raises:
        OutputError: If the place is a file or under one, cannot be created or written,
            lacks ``expected_bytes`` of free space, or another run holds it.
    """
    folder = check_output_folder(path, expected_bytes)
    for name in RUN_FILES[:3]:  # those a run cannot do without (a figure's failure is noted)
        if (folder / name).exists() and not (folder / name).is_file():
            raise OutputError(
                str(folder / name),
                "is in the way, not a file: the run could not write it; remove it or "
                "choose another --out",
            )
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except OSError as exc:
        raise OutputError(str(folder), os_problem(exc)) from exc
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        os.close(fd)
        if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
            raise OutputError(str(folder), os_problem(exc)) from exc
        raise OutputError(
            str(folder),
            f"another run ({_holder(folder)}) is writing into this folder; "
            "wait for it to end or choose another --out",
        ) from None
    held = ResultsFolder(folder, fd)
    try:
        atomic_write_text(folder / _LOCK_NAME, f"{os.getpid()}\n")
        _remove_stray_temporaries(folder)
        yield held
    finally:
        held.release()


def check_output_folder(path: str | Path, expected_bytes: int = 0) -> Path:
    """``path`` as a writable folder with room for ``expected_bytes``, created if missing.

    Raises:
        OutputError: Naming the path and what is wrong with it.
    """
    folder = Path(path)
    try:
        if folder.exists() and not folder.is_dir():
            raise OutputError(str(folder), "exists and is not a folder")
        for parent in folder.parents:
            if parent.exists() and not parent.is_dir():
                raise OutputError(str(folder), f"{parent} is a file, not a folder")
        created = not folder.exists()
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".formation-mpc-probe.", dir=folder)
        os.close(fd)
        os.unlink(probe)
        free = shutil.disk_usage(folder).free
    except OutputError:
        raise
    except OSError as exc:
        raise OutputError(str(folder), os_problem(exc)) from exc
    if expected_bytes > free:
        if created:
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise OutputError(
            str(folder),
            f"not enough free space: the run needs about {_size(expected_bytes)}, "
            f"{_size(free)} are free",
        )
    return folder


def _holder(folder: Path) -> str:
    """``pid N`` of the run holding ``folder``, as its lock file says."""
    try:
        pid = (folder / _LOCK_NAME).read_text(encoding="utf-8").strip()
    except OSError:
        pid = ""
    return f"pid {pid}" if pid.isdigit() else "pid unknown"


def _remove_stray_temporaries(folder: Path) -> None:
    """Remove temporary files that a killed run left (``.trajectory.csv.abc123.csv``)."""
    for name in (*RUN_FILES, _LOCK_NAME, "formation-mpc-probe"):
        for stray in folder.glob(f".{name}.*"):
            with contextlib.suppress(OSError):
                stray.unlink()


def _size(n: float) -> str:
    """Bytes for people: ``12.3 MB``."""
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1000:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} TB"


# ---------------------------------------------------------------------------- reading
def load_result(results_dir: str | Path) -> SimResult:
    """Read a run written by :func:`write_run` back into a :class:`SimResult`.

    The trajectory's numbers are checked as they are read: every cell the run is rebuilt
    from is a number (or empty), the times are finite and increasing, and every pose is a
    finite number within :data:`MAX_POSE` (no run goes farther; a value near the largest
    float leaves the figures nothing to draw).

    Raises:
        FileNotFoundError: If ``trajectory.csv`` or ``metrics.json`` is missing.
        ResultsError: If one of them cannot be read (permissions, an I/O error) or is not
            what :func:`write_run` writes (not JSON or not UTF-8, no ``run`` section, a
            field of the wrong type, no data rows, a missing or repeated column, a row of
            the wrong length, a file cut short, a cell that is not a number, a pose that is
            not finite); its ``path`` names the file or folder and its message the line and
            column.
    """
    folder = Path(results_dir)
    if not folder.exists():
        raise FileNotFoundError(f"{folder}: no such folder")
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: a file, not a results folder")
    csv_path, json_path = folder / "trajectory.csv", folder / "metrics.json"
    for f in (csv_path, json_path):
        if not f.is_file():
            raise FileNotFoundError(
                f"{folder}: no {f.name} (is this a results folder written by 'formation-mpc run'?)"
            )
    try:
        metrics = _read_metrics(json_path)
    except OSError as exc:  # unreadable (permissions, an I/O error): refused like corrupt
        raise ResultsError(str(json_path), os_problem(exc)) from exc
    run: dict[str, Any] = metrics["run"]
    try:
        table = read_trajectory_table(csv_path)
    except OSError as exc:
        raise ResultsError(str(csv_path), os_problem(exc)) from exc
    if table.cut_short:
        raise ResultsError(
            str(csv_path),
            "cut short: its last row is incomplete (was the run stopped while writing?)",
        )
    if not table.lines:
        raise ResultsError(str(csv_path), "no data rows")
    missing = [c for c in _needed_columns(run) if c not in table.columns]
    if missing:
        raise ResultsError(str(csv_path), f"no column {', '.join(missing)}")
    values = _checked_numbers(csv_path, table, run)
    try:
        return _result_from(run, metrics, table.columns, values)
    except (TypeError, ValueError, KeyError, IndexError, AttributeError) as exc:
        raise ResultsError(
            str(folder), f"not a run written by 'formation-mpc run' ({exc})"
        ) from exc


def _read_metrics(path: Path) -> dict[str, Any]:
    """``metrics.json``, checked to hold a ``run`` section with what a run needs."""
    try:
        parsed = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ResultsError(str(path), f"not JSON ({exc})") from exc
    metrics: dict[str, Any] = parsed if isinstance(parsed, dict) else {}
    run = metrics.get("run")
    if not isinstance(run, dict):
        raise ResultsError(str(path), "no 'run' section (written before runs were recorded?)")
    missing = [k for k in _REQUIRED_RUN_KEYS if k not in run]
    if missing:
        raise ResultsError(str(path), f"run section: missing {', '.join(missing)}")
    if not run["follower_names"]:
        raise ResultsError(str(path), "run section: no follower_names")
    problem = _run_section_problem(run)
    if problem:
        raise ResultsError(str(path), f"run section: {problem}")
    for key in _TEXT_KEYS:
        if key in metrics and not isinstance(metrics[key], str):
            raise ResultsError(str(path), f"{key}: expected a string, got {_shown(metrics[key])}")
    return metrics


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _shown(value: Any) -> str:
    got = json.dumps(value)
    return got if len(got) <= 40 else got[:37] + "..."


def _run_section_problem(run: dict[str, Any]) -> str:
    """What in ``metrics.json``'s ``run`` section is not as :func:`write_run` writes it."""
    names, states = run["follower_names"], run["state_names"]
    checks: list[tuple[str, bool, str]] = [
        ("name", isinstance(run["name"], str), "a string"),
        ("model", isinstance(run["model"], str), "a string"),
        ("step", _is_number(run["step"]) and run["step"] > 0, "a number > 0"),
        (
            "follower_names",
            isinstance(names, list) and all(isinstance(n, str) for n in names),
            "a list of names",
        ),
        (
            "state_names",
            isinstance(states, list) and all(isinstance(n, str) for n in states),
            "a list of names",
        ),
    ]
    for key, ok, expected in checks:
        if not ok:
            return f"{key}: expected {expected}, got {_shown(run[key])}"
    n = len(states)
    angles, desired, limits = run["angle_states"], run["desired"], run["limits"]
    if not (
        isinstance(angles, list) and len(angles) == n and all(isinstance(a, bool) for a in angles)
    ):
        return f"angle_states: expected {n} true/false values, got {_shown(angles)}"
    if not (isinstance(desired, list) and len(desired) == n and all(map(_is_number, desired))):
        return f"desired: expected {n} numbers, got {_shown(desired)}"
    if not (
        isinstance(limits, dict)
        and all(_is_number(limits.get(k)) for k in ("v_min", "v_max", "w_max", "d"))
    ):
        return f"limits: expected numbers v_min, v_max, w_max and d, got {_shown(limits)}"
    optional: list[tuple[str, Any, str]] = [
        (
            "links",
            lambda v: isinstance(v, list) and all(isinstance(x, dict) for x in v),
            "a list of links",
        ),
        (
            "obstacles",
            lambda v: (
                isinstance(v, list)
                and all(isinstance(o, list) and len(o) == 3 and all(map(_is_number, o)) for o in v)
            ),
            "a list of [x, y, radius]",
        ),
        ("stage_weights", lambda v: isinstance(v, list) and all(map(_is_number, v)), "numbers"),
        (
            "state_followers",
            lambda v: (
                isinstance(v, list)
                and all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in v)
            ),
            "a list of follower indices",
        ),
        ("safety_radius", lambda v: v is None or _is_number(v), "a number or null"),
        (
            "warned_spans",
            lambda v: (
                isinstance(v, list)
                and all(isinstance(w, list) and len(w) == 2 and all(map(_is_number, w)) for w in v)
            ),
            "a list of [start, end]",
        ),
    ]
    for key, ok_fn, expected in optional:
        if key in run and not ok_fn(run[key]):
            return f"{key}: expected {expected}, got {_shown(run[key])}"
    return ""


def _needed_columns(run: dict[str, Any]) -> list[str]:
    """The columns of ``trajectory.csv`` that :func:`load_result` reads."""
    needed = ["t", *(f"leader_{c}" for c in (*_POSE, *_COMMAND))]
    needed += [f"{n}_{c}" for n in run["follower_names"] for c in (*_POSE, *_COMMAND)]
    return needed + [str(s) for s in run["state_names"]]


def _checked_numbers(
    path: Path, table: TrajectoryTable, run: dict[str, Any]
) -> dict[str, NDArray[np.float64]]:
    """The columns a run is rebuilt from as floats (empty cells NaN), checked.

    Every cell must be a number or empty; the times and poses (:func:`_bounded_columns`)
    must be finite and within :data:`MAX_POSE`, the times increasing.

    Raises:
        ResultsError: Naming the earliest line with a problem, e.g.
            ``line 4: j_x is not finite (nan)``.
    """
    bounded = _bounded_columns(run)
    values: dict[str, NDArray[np.float64]] = {}
    problems: list[tuple[int, int, str]] = []  # (row, column's place, what is wrong)
    for place, name in enumerate(_needed_columns(run)):
        cells = table.columns[name]
        column = np.full(len(cells), np.nan)
        for i, cell in enumerate(cells):
            if cell == "" and name not in bounded:
                continue
            try:
                column[i] = float(cell)
            except ValueError:
                what = "empty" if cell == "" else f"not a number ({cell!r})"
                problems.append((i, place, f"{name} is {what}"))
                break
        else:
            if name in bounded:
                bad = np.flatnonzero(~(np.abs(column) <= MAX_POSE))
                if bad.size:
                    i = int(bad[0])
                    problems.append((i, place, _bound_problem(name, cells[i], bounded[name])))
        values[name] = column
    if problems:
        row, _, what = min(problems)
        raise ResultsError(str(path), f"line {table.lines[row]}: {what}")
    back = np.flatnonzero(np.diff(values["t"]) <= 0)
    if back.size:
        k, t = int(back[0]) + 1, table.columns["t"]
        raise ResultsError(
            str(path),
            f"line {table.lines[k]}: t is {t[k]}, not after the {t[k - 1]} of line "
            f"{table.lines[k - 1]} (the times must increase)",
        )
    return values


def _bounded_columns(run: dict[str, Any]) -> dict[str, str]:
    """The time and pose columns, which must be finite and within :data:`MAX_POSE`: units."""
    units = {"x": "m", "y": "m", "theta": "rad"}
    bounded = {"t": "s"}
    for who in ("leader", *(str(n) for n in run["follower_names"])):
        bounded.update({f"{who}_{c}": units[c] for c in _POSE})
    return bounded


def _bound_problem(name: str, cell: str, unit: str) -> str:
    """Why a time or pose cell is refused: ``j_x is not finite (nan)``."""
    if not math.isfinite(float(cell)):
        return f"{name} is not finite ({cell})"
    limit = f"{MAX_POSE:.0e}".replace("e+", "e")
    return f"{name} is {cell} {unit}, beyond the ±{limit} {unit} no run reaches"


def _diagnostics(
    columns: dict[str, list[str]], known: set[str], n_cmd: int
) -> dict[str, list[Any]]:
    """The diagnostic columns: numbers where every cell is one, else the raw strings."""
    diagnostics: dict[str, list[Any]] = {}
    for c, cells in columns.items():
        if c in known:
            continue
        raw = cells[:n_cmd]
        if c in POSE_DIAGNOSTICS and len(cells) > n_cmd and cells[n_cmd] != "":
            raw = cells[: n_cmd + 1]  # also measured at the final poses
        try:
            diagnostics[c] = [float(v) for v in raw]
        except ValueError:
            diagnostics[c] = list(raw)
    return diagnostics


def _result_from(
    run: dict[str, Any],
    metrics: dict[str, Any],
    columns: dict[str, list[str]],
    values: dict[str, NDArray[np.float64]],
) -> SimResult:
    """Rebuild the run from ``metrics.json``'s ``run`` section and the CSV's columns.

    ``values`` holds the needed columns as numbers (:func:`_checked_numbers`), ``columns``
    every column's cells (the diagnostics are read from them).
    """
    names = [str(n) for n in run["follower_names"]]
    state_names = [str(s) for s in run["state_names"]]
    times = values["t"]
    n_cmd = int(np.sum([v != "" for v in columns[f"{names[0]}_v"]]))

    def block(prefix: str, parts: tuple[str, ...], rows: int | None = None) -> NDArray[np.float64]:
        return np.column_stack([values[f"{prefix}_{c}"][:rows] for c in parts])

    known = {"t", *(f"leader_{c}" for c in (*_POSE, *_COMMAND)), *state_names}
    known |= {f"{n}_{c}" for n in names for c in (*_POSE, *_COMMAND)}
    return SimResult(
        name=run["name"],
        model=run["model"],
        step=float(run["step"]),
        times=times,
        leader_poses=block("leader", _POSE),
        leader_inputs=block("leader", _COMMAND),
        follower_names=names,
        follower_poses=np.stack([block(n, _POSE) for n in names], axis=1),
        commands=np.stack([block(n, _COMMAND, n_cmd) for n in names], axis=1),
        state_names=state_names,
        angle_states=list(run["angle_states"]),
        states=np.column_stack([values[s] for s in state_names]),
        desired=np.asarray(run["desired"]),
        limits=dict(run["limits"]),
        diagnostics=_diagnostics(columns, known, n_cmd),
        status=metrics.get("status", "completed"),
        reason=metrics.get("reason", ""),
        controller=run.get("controller", ""),
        stage_weights=list(run.get("stage_weights", [])),
        state_followers=list(run.get("state_followers", [])),
        links=list(run.get("links", [])),
        obstacles=[list(o) for o in run.get("obstacles", [])],
        safety_radius=run.get("safety_radius"),
        warned_spans=[[float(a), float(b)] for a, b in run.get("warned_spans", [])],
    )
