"""A study from its file to its table: load, build the cells, skip what is done, run, merge.

The results folder holds ``table.parquet`` (and ``table.csv`` on request), ``study.json``
(what the table was computed from) and, while a study runs, ``parts/``: one Parquet file
per finished batch, merged into the table at the end, or at the start of the next run if
this one was stopped.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from formation_mpc.core.errors import OutputError, ResultsError
from formation_mpc.results.files import atomic_write_text, results_folder
from formation_mpc.scenarios import Scenario
from formation_mpc.sweeps.cells import Cell, build_cells, load_base
from formation_mpc.sweeps.engine import DaskOptions, Unit, batches, run_dask, run_serial, units_of
from formation_mpc.sweeps.progress import NoProgress, Progress
from formation_mpc.sweeps.study import Study, StudyError, load_study
from formation_mpc.sweeps.table import (
    finished_keys,
    merge_table,
    read_rows,
    result_files,
    write_csv,
    write_part,
)

__all__ = ["PreparedStudy", "StudyInterrupted", "StudyRun", "prepare_study", "run_prepared"]

#: Version of the folder's layout, written to ``study.json``.
FORMAT_VERSION = 1


@dataclass(frozen=True)
class PreparedStudy:
    """A validated study with its base scenario and every cell built."""

    study: Study
    base: Scenario
    cells: list[Cell]
    source: str

    @property
    def keys(self) -> set[tuple[str, str]]:
        """Every ``(cell_id, controller)`` of the study."""
        return {(c.id, k) for c in self.cells for k in self.study.controllers}

    def fingerprint(self) -> str:
        """A hash of what every row depends on besides its cell: the base scenario."""
        text = json.dumps(self.base.to_dict(), sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass
class StudyRun:
    """What one run of a study did.

    Attributes:
        out_dir: The results folder.
        table: ``table.parquet``.
        rows: Rows in the table.
        ran: Rows computed by this run.
        skipped: Rows already in the table, not run again.
        failed: Rows of the table whose run did not complete.
        seconds: Wall time of this run.
        batches: Tasks this run made.
        extra: Paths of further files written (``csv``).
    """

    out_dir: Path
    table: Path
    rows: int = 0
    ran: int = 0
    skipped: int = 0
    failed: int = 0
    seconds: float = 0.0
    batches: int = 0
    extra: dict[str, Path] = field(default_factory=dict)


class StudyInterrupted(KeyboardInterrupt):
    """A study stopped by Ctrl-C or SIGTERM; its message says how many rows its table holds."""


def prepare_study(path: str | Path, *, progress: Progress | None = None) -> PreparedStudy:
    """Load a study file, its base scenario, and build and validate all its cells.

    Args:
        path: The study file.
        progress: Told of the cells as they are checked, in a study of many
            (:func:`~formation_mpc.sweeps.cells.build_cells`); default nowhere.

    Raises:
        StudyError: Anything wrong with the file, its base or any cell (all listed, the
            file named as their source). A study of too many cells is refused from its
            sizes, before any cell is made.
    """
    source = str(path)
    study = load_study(path)
    try:
        base = load_base(study, Path(path).parent)
        cells = build_cells(study, base, progress=progress)
    except StudyError as exc:
        raise StudyError(exc.problems, source) from None
    return PreparedStudy(study, base, cells, source)


def _recorded(meta_path: Path) -> tuple[str | None, str | None]:
    """``(fingerprint, problem)`` of a folder's ``study.json``: what it records, or why not."""
    if not meta_path.is_file():
        return None, "missing"
    try:
        old = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        detail = " ".join(str(exc).split()) or type(exc).__name__
        return None, f"not readable ({detail})"
    fingerprint = old.get("fingerprint") if isinstance(old, dict) else None
    if not isinstance(fingerprint, str):
        return None, "records no fingerprint of the base scenario"
    return fingerprint, None


def _held(files: Sequence[Path]) -> str:
    """The rows' files of a folder in words: ``table.parquet and 2 part files``."""
    parts = sum(p.name != "table.parquet" for p in files)
    words = ["table.parquet"] if len(files) > parts else []
    if parts:
        words.append(f"{parts} part file{'s' if parts > 1 else ''} (parts/)")
    return " and ".join(words)


def _check_folder(prepared: PreparedStudy, out_dir: Path) -> dict[str, Any]:
    """Refuse a folder whose rows came from another base scenario, or cannot be told to.

    Rows already in the folder are reused only when its ``study.json`` says they were
    computed from this base scenario (and duration). Nothing is written here.

    Returns:
        What ``study.json`` is to record (:func:`_write_meta`).

    Raises:
        StudyError: The folder's rows are of another base scenario or duration.
        ResultsError: The folder holds rows but its ``study.json`` is missing or unreadable.
    """
    meta_path = out_dir / "study.json"
    meta = {
        "format": FORMAT_VERSION,
        "study": prepared.study.name,
        "source": prepared.source,
        "base": prepared.base.name,
        "fingerprint": prepared.fingerprint(),
        "axes": prepared.study.axis_columns(),
        "controllers": list(prepared.study.controllers),
    }
    fingerprint, problem = _recorded(meta_path)
    held = result_files(out_dir)
    if held and problem is not None:
        raise ResultsError(
            str(meta_path),
            f"{problem}, but {out_dir} holds rows of an earlier run ({_held(held)}); study.json "
            "records what they were computed from, so they cannot be reused without it: "
            "restore it, or delete the folder (or give another --out) to start afresh",
        )
    if fingerprint not in (None, meta["fingerprint"]):
        raise StudyError(
            [
                (
                    "base",
                    f"{out_dir} holds a table of another base scenario or duration; "
                    "give another --out, or remove that folder",
                )
            ],
            prepared.source,
        )
    return meta


def _write_meta(out_dir: Path, meta: dict[str, Any]) -> None:
    """Record what the folder's table is computed from (``study.json``)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out_dir / "study.json", json.dumps(meta, indent=2) + "\n")


def run_prepared(
    prepared: PreparedStudy,
    out_dir: Path,
    *,
    dask: DaskOptions | None = None,
    batch_size: int | None = None,
    csv: bool = False,
    progress: Progress | None = None,
    echo: Callable[[str], None] = print,
    on_batch: Callable[[Sequence[Unit], list[dict[str, Any]]], None] | None = None,
) -> StudyRun:
    """Run the cells not yet in the table and merge the table.

    Args:
        prepared: The study (:func:`prepare_study`).
        out_dir: Its results folder.
        dask: Run on Dask (a local cluster or a scheduler); ``None``: serially here.
        batch_size: Units per task, in place of the estimate from ``batch_seconds``.
        csv: Also write ``table.csv``.
        progress: Where to report progress (default: nowhere).
        echo: Where to print notes (the dashboard's address).
        on_batch: Called after each batch is written (rows included).

    Returns:
        What the run did. Stopped by ``KeyboardInterrupt``, it merges the batches that
        finished, then re-raises.

    Raises:
        StudyError: The folder holds rows of another base scenario or duration.
        OutputError: The folder cannot be written, or another study or run is writing
            into it (an advisory lock, as a run's).
        ResultsError: The folder holds rows that cannot be reused: its ``study.json`` is
            missing or unreadable, or a table or part file is not a readable table. Nothing
            in the folder is changed then.
    """
    if (out_dir / "trajectory.csv").exists() and not (out_dir / "study.json").exists():
        raise OutputError(
            str(out_dir), "holds a run's results (trajectory.csv); choose another --out"
        )
    with results_folder(out_dir):  # one study, or run, writes into a folder at a time
        return _run_held(prepared, out_dir, dask, batch_size, csv, progress, echo, on_batch)


def _run_held(
    prepared: PreparedStudy,
    out_dir: Path,
    dask: DaskOptions | None,
    batch_size: int | None,
    csv: bool,
    progress: Progress | None,
    echo: Callable[[str], None],
    on_batch: Callable[[Sequence[Unit], list[dict[str, Any]]], None] | None,
) -> StudyRun:
    """The body of :func:`run_prepared` once the folder is held."""
    t0 = time.perf_counter()
    meta = _check_folder(prepared, out_dir)
    study = prepared.study
    columns = study.axis_columns()
    done = finished_keys(out_dir) & prepared.keys  # every earlier file read before writing
    _write_meta(out_dir, meta)
    pending = [
        u
        for u in units_of(prepared.cells, study.controllers)
        if (u.cell_id, u.controller) not in done
    ]
    spread = 1 if dask is None else 2 * (dask.workers or os.cpu_count() or 1)
    groups = batches(
        pending, target_seconds=study.batch_seconds, size=batch_size, min_batches=spread
    )
    report = progress or NoProgress()
    run = StudyRun(out_dir=out_dir, table=out_dir / "table.parquet", batches=len(groups))
    run.skipped = len(done)

    def finished(group: Sequence[Unit], rows: list[dict[str, Any]]) -> None:
        write_part(out_dir / "parts", rows, columns)
        run.ran += len(rows)
        report.advance(len(rows), sum(r["status"] != "completed" for r in rows))
        if on_batch is not None:
            on_batch(group, rows)

    report.start(len(prepared.keys), len(done))
    interrupted = False
    try:
        if not groups:
            pass
        elif dask is None:
            run_serial(groups, finished)
        else:
            run_dask(groups, finished, dask, echo=echo)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        report.stop()
        run.table, run.rows = merge_table(out_dir, columns, keep=prepared.keys)
    if interrupted:  # what was kept, for the closing line
        raise StudyInterrupted(f"{run.rows} of {len(prepared.keys)} rows are in {run.table}")
    run.failed = sum(r["status"] != "completed" for r in read_rows(run.table))
    if csv:
        run.extra["csv"] = write_csv(run.table, out_dir / "table.csv")
    run.seconds = time.perf_counter() - t0
    return run
