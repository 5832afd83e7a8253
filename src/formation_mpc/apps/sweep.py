"""Run a study (``formation-mpc sweep STUDY.yaml``): its table, then its figures.

Exit status of the command: 0 when every row completed, 1 when some cells failed to run
(their rows are written, with the reason), 2 for a bad study (every problem listed, one a
line), a results folder whose rows cannot be reused (its ``study.json`` missing or
unreadable, a table that is not one) or a missing ``sweep`` extra, 130 when interrupted
(the finished batches are kept).
"""

from __future__ import annotations

import argparse
import sys
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from formation_mpc.core.addresses import dotted_host_problem
from formation_mpc.core.errors import OutputError, ResultsError
from formation_mpc.plots.study import plot_heatmaps, plot_region, plot_share
from formation_mpc.sweeps import (
    DaskOptions,
    MissingSweepExtraError,
    PreparedStudy,
    ShareEstimate,
    StudyError,
    prepare_study,
    read_columns,
    run_prepared,
    share_estimate,
)
from formation_mpc.sweeps.progress import NoProgress, Progress, make_progress
from formation_mpc.sweeps.runner import StudyInterrupted
from formation_mpc.sweeps.study import START_COLUMNS

__all__ = ["StudySummary", "add_sweep_parser", "run_study", "study_figures"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130

#: At most this many heat-map figures (pairs of axes) per study.
MAX_HEATMAPS = 3


@dataclass
class StudySummary:
    """What :func:`run_study` did.

    Attributes:
        study: The study's name.
        out_dir: Its results folder.
        table: ``table.parquet``.
        rows: Rows in the table (cells x controllers).
        ran: Rows computed by this run; the others were in the table already.
        skipped: Rows already in the table.
        failed: Rows whose run did not complete.
        seconds: Wall time.
        shares: The settled share of each controller, with its 95% interval.
        files: Further files written (``table.csv``, figures), by name.
    """

    study: str
    out_dir: Path
    table: Path
    rows: int
    ran: int
    skipped: int
    failed: int
    seconds: float
    shares: list[ShareEstimate] = field(default_factory=list)
    files: dict[str, Path] = field(default_factory=dict)

    @property
    def exit_code(self) -> int:
        """0 when every row completed, else 1."""
        return EXIT_FAILED if self.failed else EXIT_OK

    def lines(self) -> list[str]:
        """What the command prints."""
        out = [
            f"{self.study}: {self.rows} rows ({self.ran} run now, {self.skipped} already done, "
            f"{self.failed} failed) in {self.seconds:.1f} s",
        ]
        for e in self.shares:
            out.append(
                f"  {e.controller}: {e.k}/{e.n} settle ({e.share:.3f}; "
                f"{e.confidence:.0%} interval {e.low:.3f}-{e.high:.3f})"
            )
        out.append(f"wrote {self.table}")
        out.extend(f"wrote {p}" for p in self.files.values())
        return out


def _numeric_axes(columns: dict[str, Any], axes: Sequence[str]) -> list[str]:
    out = []
    for name in axes:
        values = columns.get(name)
        if values is None or name in START_COLUMNS or values.dtype.kind != "f":
            continue
        if len(set(values.tolist())) > 1:
            out.append(name)
    return out


def study_figures(
    prepared: PreparedStudy, table: Path, shares: Sequence[ShareEstimate]
) -> dict[str, Path]:
    """Draw the study's figures from its table; return them by name.

    The region of attraction when the study has a start axis (or sampled start); the
    settled shares with their intervals when it samples; heat maps over pairs of the other
    numeric axes that vary (up to :data:`MAX_HEATMAPS`).
    """
    columns = read_columns(table)
    if not len(columns.get("controller", ())):
        return {}
    out_dir = table.parent
    study = prepared.study
    files: dict[str, Path] = {}
    if all(c in columns for c in START_COLUMNS[:2]):
        files["region"] = out_dir / "region.png"
        plot_region(columns, files["region"], title=f"{study.name}: region of attraction")
    if study.samples is not None and shares:
        files["share"] = out_dir / "share.png"
        plot_share(list(shares), files["share"], title=f"{study.name}: settled share")
    axes = _numeric_axes(columns, study.axis_columns())
    pairs = [(a, b) for i, a in enumerate(axes) for b in axes[i + 1 :]][:MAX_HEATMAPS]
    for x, y in pairs:
        name = f"heatmap_{x}_{y}".replace(".", "-").replace("[", "").replace("]", "")
        files[name] = out_dir / f"{name}.png"
        plot_heatmaps(columns, x, y, files[name], title=f"{study.name}: {x} x {y}")
    return files


def _shares(table: Path, controllers: Sequence[str]) -> list[ShareEstimate]:
    columns = read_columns(table)
    out = []
    for name in controllers:
        mask = columns["controller"] == name
        if mask.any():
            out.append(share_estimate(name, columns["settled"][mask].tolist()))
    return out


class _Announce(NoProgress):
    """Says once how many cells are being checked (where no live bar can be shown)."""

    def __init__(self, echo: Callable[[str], None]) -> None:
        self._echo = echo

    def start(self, total: int, done: int) -> None:
        """One line: the number of cells."""
        self._echo(f"checking {total} cells before running any")


def _checking_progress(quiet: bool, echo: Callable[[str], None]) -> Progress:
    """What reports a large study's checking of its cells.

    A bar on a terminal (cleared when done), else one line; nothing when ``quiet``.
    """
    if quiet:
        return NoProgress()
    if not sys.stderr.isatty():
        return _Announce(echo)
    try:
        return make_progress("checking cells", quiet, unit="cells", failed="bad", transient=True)
    except MissingSweepExtraError:  # said when the study runs, after its own problems
        return _Announce(echo)


def run_study(
    path: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    serial: bool = False,
    csv: bool = False,
    out: str | Path | None = None,
    quiet: bool = False,
    plot: bool = True,
    batch_size: int | None = None,
    echo: Callable[[str], None] = print,
    on_batch: Callable[..., None] | None = None,
) -> StudySummary:
    """Run a study file and write its table (and figures) to ``results/<study>/``.

    Args:
        path: The study file.
        scheduler: Address of a running Dask scheduler; default a local cluster.
        workers: Workers of the local cluster (default: one per core).
        serial: Run in a plain loop in this process, without Dask.
        csv: Also write ``table.csv``.
        out: Results folder, in place of ``results/<study>``.
        quiet: No progress bar and no dashboard line.
        plot: Draw the figures.
        batch_size: Cells per task, in place of the estimate from ``batch_seconds``.
        echo: Where notes are printed.
        on_batch: Called as ``on_batch(units, rows)`` after each batch is written.

    Returns:
        The summary.

    Raises:
        StudyError: A bad study (nothing is run).
        ResultsError: The results folder holds rows that cannot be reused (nothing is run
            and nothing in it changed).
        MissingSweepExtraError: The ``sweep`` extra is not installed.
        KeyboardInterrupt: Stopped; the batches that finished are in the table.
    """
    prepared = prepare_study(path, progress=_checking_progress(quiet, echo))
    name = prepared.study.name
    if not quiet:
        kinds = ", ".join(prepared.study.controllers)
        echo(f"{name}: {len(prepared.cells)} cells x {kinds}, all valid")
    out_dir = Path(out) if out is not None else Path("results") / name
    dask = None if serial else DaskOptions(scheduler=scheduler, workers=workers)
    run = run_prepared(
        prepared,
        out_dir,
        dask=dask,
        batch_size=batch_size,
        csv=csv,
        progress=make_progress(name, quiet),
        echo=(lambda s: None) if quiet else echo,
        on_batch=on_batch,
    )
    shares = _shares(run.table, prepared.study.controllers)
    files = dict(run.extra)
    if plot:
        files.update(study_figures(prepared, run.table, shares))
    return StudySummary(
        study=name,
        out_dir=out_dir,
        table=run.table,
        rows=run.rows,
        ran=run.ran,
        skipped=run.skipped,
        failed=run.failed,
        seconds=run.seconds,
        shares=shares,
        files=files,
    )


#: Protocols of a Dask scheduler's address (``tcp://`` when none is given).
_DASK_PROTOCOLS = ("tcp", "tls", "ws", "wss", "ucx", "inproc")


def scheduler_problem(address: str) -> str:
    """What is wrong with the form of a Dask scheduler's address, or ``""``.

    ``[PROTOCOL://]HOST:PORT`` (``inproc://`` takes any name); an IP address must be one.
    Whether a scheduler answers there is found when the study connects.
    """
    proto, sep, rest = address.partition("://")
    if not sep:
        proto, rest = "tcp", address
    if proto not in _DASK_PROTOCOLS:
        return f"unknown protocol {proto!r}; one of {', '.join(_DASK_PROTOCOLS)}"
    if proto == "inproc":
        return ""
    host, colon, port = rest.rpartition(":")
    if not colon or not host or not port.isdigit() or not 0 < int(port) <= 65535:
        return f"expected [tcp://]HOST:PORT such as tcp://127.0.0.1:8786, got {address!r}"
    return dotted_host_problem(host) or ""


def _usage_problem(args: argparse.Namespace) -> str:
    """An option that cannot apply, or whose value is malformed (``"--option: why"``)."""
    if args.workers is not None and args.workers < 1:
        return "--workers: must be >= 1"
    if args.batch_size is not None and args.batch_size < 1:
        return "--batch-size: must be >= 1"
    if args.serial and (args.scheduler is not None or args.workers is not None):
        given = "--scheduler" if args.scheduler is not None else "--workers"
        return f"{given}: applies to a run on Dask; --serial runs in this process"
    if args.scheduler is not None and (problem := scheduler_problem(args.scheduler)):
        return f"--scheduler: {problem}"
    return ""


def _cmd_sweep(args: argparse.Namespace) -> int:
    if problem := _usage_problem(args):
        print(f"error: {problem}", file=sys.stderr)
        return EXIT_USAGE
    try:
        summary = run_study(
            args.study,
            scheduler=args.scheduler,
            workers=args.workers,
            serial=args.serial,
            csv=args.csv,
            out=args.out,
            quiet=args.quiet,
            plot=args.plot,
            batch_size=args.batch_size,
        )
    except StudyError as exc:
        if getattr(args, "debug", False):  # the traceback too; the status stays 2
            traceback.print_exc(file=sys.stderr)
        for line in str(exc).splitlines():
            print(f"error: {line}", file=sys.stderr)
        return EXIT_USAGE
    except ResultsError as exc:
        if getattr(args, "debug", False):
            traceback.print_exc(file=sys.stderr)
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except MissingSweepExtraError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OutputError as exc:  # the folder cannot take the study (as for run: status 1)
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt as exc:
        kept = str(exc) if isinstance(exc, StudyInterrupted) else "the finished batches are kept"
        print(f"interrupted: {kept}; rerun to go on", file=sys.stderr)
        return EXIT_INTERRUPTED
    for line in summary.lines():
        print(line)
    if summary.failed:
        print(
            f"{summary.failed} row(s) did not complete: see the status and reason columns",
            file=sys.stderr,
        )
    return summary.exit_code


def add_sweep_parser(subparsers: Any, common_parent: argparse.ArgumentParser) -> Any:
    """Register ``formation-mpc sweep STUDY.yaml [options]``; return its parser."""
    s = subparsers.add_parser(
        "sweep",
        parents=[common_parent],
        help="run a study: many closed loops over a grid of scenario values (on Dask)",
        description="Run every cell of a study file and write results/<study>/table.parquet.",
    )
    s.add_argument("study", metavar="STUDY.yaml", help="the study file")
    s.add_argument("--scheduler", metavar="ADDR", help="address of a running Dask scheduler")
    s.add_argument(
        "--workers", type=int, metavar="N", help="local cluster's workers (default: one per core)"
    )
    s.add_argument("--serial", action="store_true", help="a plain loop here, without Dask")
    s.add_argument("--batch-size", type=int, metavar="N", help="cells per task (default: ~1 s)")
    s.add_argument("--csv", action="store_true", help="also write table.csv")
    s.add_argument("--out", metavar="DIR", help="results folder (default results/<study>)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument(
        "--plot",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="draw the figures (default: yes)",
    )
    s.set_defaults(func=_cmd_sweep)
    return s
