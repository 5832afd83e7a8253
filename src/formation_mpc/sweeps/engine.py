"""Running a study's cells: a plain loop, or tasks on Dask workers.

The unit of work is one cell with one controller. Units are grouped into batches of about
:attr:`~formation_mpc.sweeps.study.Study.batch_seconds` each (estimated from the cells'
numbers of control steps), one task per batch. What travels to a worker is plain data (the
cell's scenario dict); each worker builds its controllers itself and keeps them in a
:class:`ControllerCache`, keyed by everything that shapes the problem, so that cells that
differ only in where the robots start, where the leader goes or how long the run is reuse
one compiled controller. Compiled CasADi functions never leave the process that built them.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import json
import logging
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from formation_mpc.scenarios import validate_scenario
from formation_mpc.scenarios.building import build_controller, build_team_controller
from formation_mpc.scenarios.simulation import simulate
from formation_mpc.sweeps._extra import require
from formation_mpc.sweeps.cells import Cell
from formation_mpc.sweeps.table import error_row, result_row

__all__ = [
    "PLUGIN_NAME",
    "ControllerCache",
    "Unit",
    "batches",
    "controller_key",
    "estimate_seconds",
    "run_batch",
    "run_dask",
    "run_serial",
    "units_of",
]

#: Name the worker plugin holding the controller cache is registered under.
PLUGIN_NAME = "formation-mpc-controllers"

#: Estimated wall time (s) of one control step per follower, by controller (measured on
#: paper-fig2, all costs of a step included).
STEP_SECONDS = {"mpc": 1.2e-3, "fl": 1.2e-3}
#: Estimated wall time (s) of a cell besides its steps (validation, metrics, the row).
CELL_SECONDS = 8e-3

#: Scenario keys that never shape a controller (they set the run around it).
_RUN_KEYS = ("name", "description", "duration", "leader", "disturbances")


@dataclass(frozen=True)
class Unit:
    """One cell run with one controller: what a task carries (plain data only)."""

    cell_id: str
    controller: str
    values: dict[str, Any]
    scenario: dict[str, Any]
    steps: int


def units_of(cells: Sequence[Cell], controllers: Sequence[str]) -> list[Unit]:
    """Every cell with every controller, in cell order."""
    return [Unit(c.id, kind, c.values, c.scenario, c.steps) for c in cells for kind in controllers]


def estimate_seconds(unit: Unit) -> float:
    """A rough wall time of one unit, from its steps and followers."""
    followers = max(1, len(unit.scenario.get("followers") or [None]))
    return CELL_SECONDS + unit.steps * followers * STEP_SECONDS.get(unit.controller, 1.2e-3)


def batches(
    units: Sequence[Unit],
    *,
    target_seconds: float = 1.0,
    size: int | None = None,
    min_batches: int = 1,
) -> list[list[Unit]]:
    """Group units into tasks of about ``target_seconds`` each (or ``size`` units each).

    Without ``size``, a study too small for ``min_batches`` tasks of ``target_seconds`` is
    cut into ``min_batches`` smaller ones (so that every worker gets some). Units that
    share a controller are kept together, so a task builds few problems.
    """
    ordered = sorted(units, key=lambda u: (controller_key(u.scenario, u.controller), u.cell_id))
    if not size and ordered and min_batches > 1:
        total = sum(estimate_seconds(u) for u in ordered)
        target_seconds = min(target_seconds, total / min_batches)
    out: list[list[Unit]] = []
    current: list[Unit] = []
    spent = 0.0
    for unit in ordered:
        current.append(unit)
        spent += estimate_seconds(unit)
        full = len(current) >= size if size else spent >= target_seconds * (1 - 1e-9)
        if full:
            out.append(current)
            current, spent = [], 0.0
    if current:
        out.append(current)
    return out


def controller_key(scenario: dict[str, Any], kind: str) -> str:
    """What determines a cell's controller: the scenario less its run and start poses."""
    doc = {k: v for k, v in scenario.items() if k not in _RUN_KEYS}
    followers = doc.get("followers")
    if isinstance(followers, list):
        doc["followers"] = [{k: v for k, v in f.items() if k != "pose"} for f in followers]
    pattern = doc.get("pattern")
    if isinstance(pattern, dict):  # where the pattern's robots start shapes no controller
        doc["pattern"] = {k: v for k, v in pattern.items() if k not in ("start_offset", "jitter")}
    text = json.dumps({"controller": kind, "scenario": doc}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass
class ControllerCache:
    """Controllers built in this process, by :func:`controller_key`; each reset per run.

    Attributes:
        built: How many controllers were built.
        reused: How many runs reused one.
    """

    limit: int = 64
    built: int = 0
    reused: int = 0
    _items: dict[str, Any] = field(default_factory=dict)

    def get(self, scenario: Any, doc: dict[str, Any], kind: str) -> Any:
        """The controller for this scenario, built on first use."""
        key = controller_key(doc, kind)
        ctrl = self._items.pop(key, None)
        if ctrl is None:
            if getattr(scenario, "is_team", False):
                # One process per team: the study already keeps every core busy with cells.
                ctrl = build_team_controller(scenario, kind, workers=1)
            else:
                ctrl = build_controller(scenario, kind)
            self.built += 1
            while len(self._items) >= self.limit:
                self._items.pop(next(iter(self._items)))
        else:
            self.reused += 1
        self._items[key] = ctrl  # most recently used last
        return ctrl


def run_unit(unit: Unit, cache: ControllerCache) -> dict[str, Any]:
    """Run one unit; a cell that cannot run gives an error row, not an exception.

    Raises:
        KeyboardInterrupt: The run was interrupted (its row is not written).
    """
    t0 = time.perf_counter()
    try:
        scenario = validate_scenario(unit.scenario, source=f"cell {unit.cell_id}")
        ctrl = cache.get(scenario, unit.scenario, unit.controller)
        result = simulate(scenario, ctrl)
    except Exception as exc:  # reported in the row; the study goes on
        return error_row(unit.values, unit.cell_id, unit.controller, f"{type(exc).__name__}: {exc}")
    if result.status == "interrupted":
        raise KeyboardInterrupt(result.reason)
    return result_row(result, unit.values, unit.cell_id, unit.controller, time.perf_counter() - t0)


def run_batch(units: Sequence[Unit], cache: ControllerCache | None = None) -> list[dict[str, Any]]:
    """Run a batch of units; on a Dask worker, with the worker's controller cache."""
    if cache is None:
        cache = _worker_cache()
    return [run_unit(u, cache) for u in units]


def _worker_cache() -> ControllerCache:
    """The controller cache of the Dask worker this runs on (a fresh one elsewhere)."""
    (distributed,) = require("distributed")
    try:
        worker = distributed.get_worker()
    except ValueError:
        return ControllerCache()
    plugin = worker.plugins.get(PLUGIN_NAME)
    if plugin is None:
        return ControllerCache()
    cache: ControllerCache = plugin.cache
    return cache


Rows = list[dict[str, Any]]


def run_serial(
    groups: Sequence[Sequence[Unit]], on_batch: Callable[[Sequence[Unit], Rows], None]
) -> None:
    """Run the batches one after the other in this process (the reference engine)."""
    cache = ControllerCache()
    for group in groups:
        on_batch(group, run_batch(group, cache))


@dataclass(frozen=True)
class DaskOptions:
    """Where to run: an existing scheduler's address, or a local cluster of ``workers``."""

    scheduler: str | None = None
    workers: int | None = None


def run_dask(
    groups: Sequence[Sequence[Unit]],
    on_batch: Callable[[Sequence[Unit], Rows], None],
    options: DaskOptions,
    echo: Callable[[str], None] = print,
) -> None:
    """Run the batches as Dask tasks and hand each finished batch's rows to ``on_batch``.

    A local cluster (``n_workers`` processes of one thread) is started unless
    ``options.scheduler`` names one; its dashboard address is echoed. A batch whose task
    fails (a worker lost) gives error rows, which a rerun retries.
    """
    distributed, _ = require("distributed", "dask")
    from formation_mpc.sweeps._worker import ControllerCachePlugin

    with _client(distributed, options) as client:
        served = importlib.util.find_spec("bokeh") is not None
        note = "" if served else " (not served without bokeh: pip install bokeh)"
        echo(f"dashboard: {client.dashboard_link}{note}")
        local = not options.scheduler  # a cluster of the study's own
        client.register_plugin(ControllerCachePlugin(ignore_sigint=local), name=PLUGIN_NAME)
        futures = {client.submit(run_batch, list(group), pure=False): group for group in groups}
        try:
            for future in distributed.as_completed(futures):
                group = futures[future]
                try:
                    rows = future.result()
                except KeyboardInterrupt:
                    raise
                except Exception as exc:  # the task itself failed (a worker died)
                    reason = f"task failed: {type(exc).__name__}: {exc}"
                    rows = [error_row(u.values, u.cell_id, u.controller, reason) for u in group]
                on_batch(group, rows)
        finally:
            client.cancel(list(futures))


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored for the block (in the main thread; elsewhere nothing changes)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class _client:
    """A Dask client on ``options.scheduler``, or on a local cluster it starts and stops."""

    def __init__(self, distributed: Any, options: DaskOptions) -> None:
        self._distributed = distributed
        self._options = options
        self._cluster: Any = None
        self._client: Any = None

    def __enter__(self) -> Any:
        # The command line logs at INFO; Dask's own INFO lines (workers, keys) would drown
        # the progress, so they are held back to warnings while the study runs.
        self._logger = logging.getLogger("distributed")
        self._level = self._logger.level
        self._logger.setLevel(max(self._level, logging.WARNING))
        d, opts = self._distributed, self._options
        if opts.scheduler:
            self._client = d.Client(opts.scheduler)
        else:
            n = opts.workers or os.cpu_count() or 1
            # The worker processes start with Ctrl-C ignored (an ignored signal stays so in
            # a child): a Ctrl-C reaches the whole process group, and this process stops the
            # study and its cluster; in the workers it only printed tracebacks.
            with _sigint_ignored():
                self._cluster = d.LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=":0",
                )
            self._client = d.Client(self._cluster)
        return self._client

    def __exit__(self, *exc: object) -> None:
        try:
            if self._client is not None:
                self._client.close()
            if self._cluster is not None:
                self._cluster.close()
        finally:
            self._logger.setLevel(self._level)
