"""A study's cells: every combination of its axes, each a validated scenario.

A cell is one point of the study: one value per axis column. Its scenario is the base
scenario with the cell's values set by :meth:`~formation_mpc.scenarios.Scenario.replace`;
the start axis sets ``followers[i].pose`` from a pose relative to the leader at ``t = 0``.
Every cell is built and validated before anything runs (:func:`build_cells`), and all the
bad ones are reported together.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from formation_mpc.core.errors import ScenarioError
from formation_mpc.scenarios import Scenario, load_scenario
from formation_mpc.sim.loop import run_steps
from formation_mpc.sweeps.progress import NoProgress, Progress
from formation_mpc.sweeps.study import (
    START_AXIS,
    START_COLUMNS,
    START_SAMPLE_KEYS,
    Samples,
    StartAxis,
    Study,
    StudyError,
)

__all__ = [
    "PROGRESS_EVERY",
    "PROGRESS_MIN_CELLS",
    "Cell",
    "build_cells",
    "cell_id",
    "grid_points",
    "load_base",
    "relative_to_world",
    "sample_points",
    "world_to_relative",
]


#: Studies of at least this many cells report their checking to the progress given (each
#: cell's scenario is validated in full, about 2 ms, so 1000 cells take a few seconds).
PROGRESS_MIN_CELLS = 1000
#: Cells checked between two progress reports.
PROGRESS_EVERY = 250


@dataclass(frozen=True)
class Cell:
    """One cell of a study.

    Attributes:
        id: A stable hash of :attr:`values` (16 hex digits).
        values: The axis columns' values (``start_x``, ``start_y``, ``start_theta`` for the
            start axis).
        scenario: The cell's scenario as plain data (:meth:`Scenario.to_dict`), to be
            validated again where it runs.
        steps: Its number of control steps.
    """

    id: str
    values: dict[str, Any]
    scenario: dict[str, Any]
    steps: int


def cell_id(values: Mapping[str, Any]) -> str:
    """A stable hash of a cell's values: the same values give the same id everywhere."""
    text = json.dumps(dict(values), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def relative_to_world(leader_pose: Sequence[float], rel: Sequence[float]) -> list[float]:
    """The pose ``rel = (x, y, theta)`` given in the leader's frame, in the world frame."""
    lx, ly, lth = (float(v) for v in leader_pose)
    x, y, th = (float(v) for v in rel)
    c, s = math.cos(lth), math.sin(lth)
    return [lx + c * x - s * y, ly + s * x + c * y, lth + th]


def world_to_relative(leader_pose: Sequence[float], pose: Sequence[float]) -> list[float]:
    """The inverse of :func:`relative_to_world`: a world pose in the leader's frame."""
    lx, ly, lth = (float(v) for v in leader_pose)
    x, y, th = (float(v) for v in pose)
    c, s = math.cos(lth), math.sin(lth)
    dx, dy = x - lx, y - ly
    return [c * dx + s * dy, -s * dx + c * dy, th - lth]


def grid_points(study: Study) -> list[dict[str, Any]]:
    """Every combination of the grid's axes (the last axis varying fastest)."""
    columns: list[str] = []
    lists: list[list[Any]] = []
    for key, spec in study.axes.items():
        if key == START_AXIS:
            assert isinstance(spec, StartAxis)
            rel = spec.relative
            columns.extend(START_COLUMNS)
            lists.extend([rel.x.expand(), rel.y.expand(), rel.theta.expand()])
        else:
            columns.append(key)
            lists.append(spec.expand())  # type: ignore[union-attr]
    return [dict(zip(columns, combo, strict=True)) for combo in itertools.product(*lists)]


def sample_points(samples: Samples | None) -> list[dict[str, float]]:
    """The sampled points, seeded: the same study draws the same points.

    ``random`` draws each coordinate uniformly in ``[low, high)``; ``lhs`` splits each
    axis into ``n`` equal strata, puts one point in each (uniformly inside it) and pairs
    the axes' strata by independent random permutations.
    """
    if samples is None:
        return []
    rng = np.random.default_rng(samples.seed)
    n = samples.n
    columns = [START_SAMPLE_KEYS.get(k, k) for k in samples.axes]
    draws: list[np.ndarray] = []
    for bounds in samples.axes.values():
        if samples.method == "lhs":
            unit = (rng.permutation(n) + rng.uniform(size=n)) / n
        else:
            unit = rng.uniform(size=n)
        draws.append(bounds.low + unit * (bounds.high - bounds.low))
    return [{c: float(d[i]) for c, d in zip(columns, draws, strict=True)} for i in range(n)]


def load_base(study: Study, study_dir: str | Path | None) -> Scenario:
    """The base scenario (a file beside the study, else a registered name or a path).

    The study's ``duration`` replaces the scenario's.

    Raises:
        StudyError: The base cannot be loaded, or the duration does not fit it.
    """
    candidate = Path(study_dir or ".") / study.base
    ref: str | Path = candidate if candidate.is_file() else study.base
    try:
        base = load_scenario(ref)
        if study.duration is not None:
            base = base.replace({"duration": study.duration})
    except ScenarioError as exc:
        raise StudyError([("base", line) for line in str(exc).splitlines()]) from None
    except (FileNotFoundError, OSError) as exc:
        raise StudyError([("base", f"cannot load {study.base!r}: {exc}")]) from None
    return base


def _start_index(base: Scenario, follower: str | None) -> tuple[int, list[tuple[str, str]]]:
    if base.pattern is not None or not base.followers:
        return 0, [("axes.start", "the base scenario's followers have no start poses to set")]
    names = [f.name for f in base.followers]
    if follower is None:
        return 0, []
    if follower not in names:
        return 0, [("axes.start.follower", f"no follower {follower!r}; choose one of {names}")]
    return names.index(follower), []


def _describe(values: Mapping[str, Any]) -> str:
    parts = []
    for k, v in values.items():
        text = format(v, ".6g") if isinstance(v, float) else repr(v)
        parts.append(f"{k}: {text}")
    return "{" + ", ".join(parts) + "}"


def _changes(
    values: Mapping[str, Any], start_index: int, leader_pose: Sequence[float] | None
) -> dict[str, Any]:
    """The dotted-path changes of one cell (the start axis turned into a world pose)."""
    changes = {k: v for k, v in values.items() if k not in START_COLUMNS}
    if leader_pose is not None and any(c in values for c in START_COLUMNS):
        rel = [float(values.get(c, 0.0)) for c in START_COLUMNS]
        changes[f"followers[{start_index}].pose"] = relative_to_world(leader_pose, rel)
    return changes


def _leader_pose(scenario: Scenario, memo: dict[str, list[float]]) -> list[float]:
    key = json.dumps(scenario.leader_spec(), sort_keys=True, default=str)
    if key not in memo:
        with np.errstate(all="ignore"):
            memo[key] = [float(v) for v in scenario.build_leader().state(0.0).pose]
    return memo[key]


def _path_problems(study: Study, base: Scenario) -> list[tuple[str, str]]:
    """Axes whose path the scenario does not have (found once, not in every cell)."""
    probes: dict[str, tuple[str, Any]] = {}
    for key, spec in study.axes.items():
        if key != START_AXIS and not isinstance(spec, StartAxis):
            probes[key] = (f"axes.{key!r}", spec.expand()[0])
    for key, bounds in (study.samples.axes if study.samples else {}).items():
        if key not in START_SAMPLE_KEYS:
            probes[key] = (f"samples.axes.{key!r}", bounds.low)
    out: list[tuple[str, str]] = []
    for path, (field, value) in probes.items():
        try:
            base.replace({path: value})
        except ScenarioError as exc:
            out.extend(
                (field, f"{f}: {m}")
                for f, m in exc.problems
                if "unknown key" in m or "cannot set" in m
            )
    return out


def build_cells(study: Study, base: Scenario, *, progress: Progress | None = None) -> list[Cell]:
    """Build and validate every cell of the study, before any runs.

    Grid points are crossed with the sampled points. A relative start pose is placed
    relative to the leader of the cell's own scenario (other axes may change the leader).

    Args:
        study: The validated study.
        base: Its base scenario (:func:`load_base`).
        progress: Told of the cells as they are checked (``advance(cells, bad)``), when
            there are at least :data:`PROGRESS_MIN_CELLS`; default nowhere.

    Raises:
        StudyError: Listing every bad cell as ``cell {values}: field: problem``.
    """
    if base.is_team and set(study.controllers) - {"mpc"}:
        raise StudyError([("controllers", "team scenarios run with the mpc controller only")])
    grid = grid_points(study)
    samples = sample_points(study.samples) or [{}]
    has_start = START_AXIS in study.axes or any(
        k in START_SAMPLE_KEYS for k in (study.samples.axes if study.samples else {})
    )
    start_index, problems = _start_index(base, study.start_follower()) if has_start else (0, [])
    problems.extend(_path_problems(study, base))
    if problems:
        raise StudyError(problems)
    memo: dict[str, list[float]] = {}
    leader_columns = [c for c in study.axis_columns() if c.startswith("leader")]
    # The base's leader, unless an axis moves it: then each cell's own (memoised).
    base_pose = _leader_pose(base, memo) if has_start and not leader_columns else None
    total = len(grid) * len(samples)
    report = progress if progress is not None and total >= PROGRESS_MIN_CELLS else NoProgress()
    cells: list[Cell] = []
    seen: set[str] = set()
    bad: list[tuple[str, str]] = []
    bad_now = 0  # bad cells since the last report
    report.start(total, 0)
    try:
        for i, (g, s) in enumerate(itertools.product(grid, samples), 1):
            values = {**g, **s}
            try:
                leader_pose = base_pose
                if has_start and leader_columns:
                    touched = {k: values[k] for k in leader_columns}
                    leader_pose = _leader_pose(base.replace(touched), memo)
                scenario = base.replace(_changes(values, start_index, leader_pose))
            except ScenarioError as exc:
                bad.extend((f"cell {_describe(values)}", f"{f}: {m}") for f, m in exc.problems)
                bad_now += 1
            else:
                cid = cell_id(values)
                if cid not in seen:
                    seen.add(cid)
                    steps = run_steps(scenario.duration, scenario.mpc.step)
                    cells.append(Cell(cid, values, scenario.to_dict(), steps))
            if i % PROGRESS_EVERY == 0 or i == total:
                report.advance((i - 1) % PROGRESS_EVERY + 1, bad_now)
                bad_now = 0
    finally:
        report.stop()
    if bad:
        raise StudyError(bad)
    return cells
