"""The study table: one row per cell and controller, in Parquet, written as it goes.

Each finished batch is written at once as its own part file (``parts/<hash>.parquet``);
:func:`merge_table` gathers the parts and any earlier table into ``table.parquet``, one row
per ``(cell_id, controller)``, sorted by them. A stopped study thus keeps every batch that
finished, and a rerun skips the rows already there (:func:`finished_keys`).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from formation_mpc.core.errors import ResultsError
from formation_mpc.results.files import atomic_path
from formation_mpc.results.metrics import compute_metrics
from formation_mpc.results.record import SimResult
from formation_mpc.sweeps._extra import require

__all__ = [
    "ERROR_STATUS",
    "RESULT_COLUMNS",
    "TIMING_COLUMNS",
    "error_row",
    "finished_keys",
    "merge_table",
    "read_columns",
    "read_rows",
    "result_files",
    "result_row",
    "write_csv",
    "write_part",
]

#: Status of a row whose cell could not be run at all (retried on a rerun).
ERROR_STATUS = "error"

#: The columns after the axis columns, with their Parquet types.
RESULT_COLUMNS: tuple[tuple[str, str], ...] = (
    ("controller", "string"),
    ("status", "string"),
    ("reason", "string"),
    ("settled", "bool"),
    ("settling_time", "float64"),
    ("closed_loop_cost", "float64"),
    ("final_distance_error", "float64"),
    ("final_angle_error", "float64"),
    ("max_distance_error", "float64"),
    ("max_angle_error", "float64"),
    ("fallbacks", "int64"),
    ("solve_ms_median", "float64"),
    ("iterations_max", "int64"),
    ("min_separation", "float64"),
    ("steps", "int64"),
    ("wall_s", "float64"),
    ("cell_id", "string"),
)

#: Columns measured with a clock: the only ones that differ between two runs of a study.
TIMING_COLUMNS = ("wall_s", "solve_ms_median")

#: Columns without which a Parquet file is not a study table (rows are keyed by them).
KEY_COLUMNS = ("cell_id", "controller", "status")


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def result_row(
    result: SimResult, values: Mapping[str, Any], cell: str, controller: str, wall: float
) -> dict[str, Any]:
    """The table row of one closed-loop run.

    ``settled`` needs every follower settled; ``settling_time`` is then the last of them.
    Final and largest errors are over all followers and the whole run, distances (m) and
    angles (rad) apart.
    """
    m = compute_metrics(result)
    followers = list(m["followers"].values())
    settle = [f["settling_time"] for f in followers]
    settled = result.status == "completed" and all(s is not None for s in settle)
    errors = np.abs(np.asarray(result.errors, dtype=float))
    angle = np.asarray(result.angle_states, dtype=bool)

    def pick(rows: np.ndarray, mask: np.ndarray) -> float | None:
        return _finite(float(rows[..., mask].max())) if mask.any() and rows.size else None

    diag = result.diagnostics
    seps = [float(x) for x in diag.get("min_separation", []) if x != ""]
    return {
        **values,
        "controller": controller,
        "status": result.status,
        "reason": result.reason,
        "settled": bool(settled),
        "settling_time": max(settle) if settled else None,
        "closed_loop_cost": _finite(m["closed_loop_cost"]),
        "final_distance_error": pick(errors[-1], ~angle),
        "final_angle_error": pick(errors[-1], angle),
        "max_distance_error": pick(errors, ~angle),
        "max_angle_error": pick(errors, angle),
        "fallbacks": int(sum(m.get("fallbacks", {}).values())),
        "solve_ms_median": m.get("solve_ms", {}).get("median"),
        "iterations_max": m.get("iterations", {}).get("max"),
        "min_separation": _finite(min(seps)) if seps else None,  # inf: a lone robot
        "steps": int(m["steps"]),
        "wall_s": float(wall),
        "cell_id": cell,
    }


def error_row(values: Mapping[str, Any], cell: str, controller: str, reason: str) -> dict[str, Any]:
    """The row of a cell that could not be run (no numbers; retried on a rerun)."""
    row: dict[str, Any] = {**values}
    row.update({name: None for name, _ in RESULT_COLUMNS})
    row.update(
        controller=controller,
        status=ERROR_STATUS,
        reason=reason,
        settled=False,
        fallbacks=0,
        steps=0,
        wall_s=0.0,
        cell_id=cell,
    )
    return row


def _axis_type(pa: Any, values: Iterable[Any]) -> Any:
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return pa.bool_()
    if present and all(isinstance(v, int | float) and not isinstance(v, bool) for v in present):
        return pa.float64()
    return pa.string()


def _axis_value(v: Any, as_text: bool) -> Any:
    if as_text and v is not None and not isinstance(v, str):
        return json.dumps(v)
    return v


def _table(rows: Sequence[Mapping[str, Any]], axis_columns: Sequence[str]) -> Any:
    """A pyarrow table of rows: the axis columns, then :data:`RESULT_COLUMNS`."""
    (pa,) = require("pyarrow")
    fields, arrays = [], []
    for col in axis_columns:
        values = [r.get(col) for r in rows]
        typ = _axis_type(pa, values)
        as_text = typ == pa.string()
        fields.append(pa.field(col, typ))
        arrays.append(pa.array([_axis_value(v, as_text) for v in values], type=typ))
    for col, name in RESULT_COLUMNS:
        typ = getattr(pa, "bool_" if name == "bool" else name)()
        fields.append(pa.field(col, typ))
        arrays.append(pa.array([r.get(col) for r in rows], type=typ))
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields))


def write_part(
    parts_dir: Path, rows: Sequence[Mapping[str, Any]], axis_columns: Sequence[str]
) -> Path:
    """Write one finished batch's rows as a part file (atomically); return its path."""
    (pq,) = require("pyarrow.parquet")
    keys = sorted(f"{r['cell_id']}/{r['controller']}" for r in rows)
    name = hashlib.sha256("\n".join(keys).encode()).hexdigest()[:16]
    path = parts_dir / f"{name}.parquet"
    with atomic_path(path) as tmp:
        pq.write_table(_table(rows, axis_columns), tmp)
    return path


def _part_files(parts_dir: Path) -> list[Path]:
    if not parts_dir.is_dir():
        return []
    return sorted(p for p in parts_dir.glob("*.parquet") if not p.name.startswith("."))


def result_files(out_dir: Path) -> list[Path]:
    """The rows' files already in a results folder: ``table.parquet``, then the parts."""
    table = out_dir / "table.parquet"
    return [*([table] if table.is_file() else []), *_part_files(out_dir / "parts")]


def _restore(row: dict[str, Any], text_columns: set[str]) -> dict[str, Any]:
    for col in text_columns:
        v = row.get(col)
        if isinstance(v, str):
            try:
                row[col] = json.loads(v)
            except ValueError:
                pass
    return row


def _read_table(path: Path) -> Any:
    """A study table (or part) as a pyarrow table.

    Raises:
        ResultsError: The file is not a readable Parquet file, or lacks the key columns.
    """
    pa, pq = require("pyarrow", "pyarrow.parquet")
    advice = "delete it to run its rows again, or give another --out"
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        detail = " ".join(str(exc).split()) or type(exc).__name__
        raise ResultsError(
            str(path), f"not a readable Parquet table ({detail}); {advice}"
        ) from None
    missing = [c for c in KEY_COLUMNS if c not in table.column_names]
    if missing:
        raise ResultsError(
            str(path), f"not a study table (no column {', '.join(missing)}); {advice}"
        )
    return table


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of one Parquet file (axis values stored as JSON text are read back).

    Raises:
        ResultsError: The file is not a readable study table.
    """
    (pa,) = require("pyarrow")
    table = _read_table(path)
    result_names = {c for c, _ in RESULT_COLUMNS}
    text = {f.name for f in table.schema if f.name not in result_names and f.type == pa.string()}
    return [_restore(r, text) for r in table.to_pylist()]


def _all_rows(out_dir: Path) -> list[dict[str, Any]]:
    """Rows of the table, then of the parts (later ones win for the same key)."""
    table = out_dir / "table.parquet"
    rows = read_rows(table) if table.is_file() else []
    for part in _part_files(out_dir / "parts"):
        rows.extend(read_rows(part))
    return rows


def finished_keys(out_dir: Path) -> set[tuple[str, str]]:
    """``(cell_id, controller)`` of every row already written that need not run again."""
    return {
        (r["cell_id"], r["controller"])
        for r in _all_rows(out_dir)
        if r.get("status") != ERROR_STATUS
    }


def merge_table(
    out_dir: Path, axis_columns: Sequence[str], keep: set[tuple[str, str]] | None = None
) -> tuple[Path, int]:
    """Gather the parts and the earlier table into ``table.parquet``; remove the parts.

    Args:
        out_dir: The study's results folder.
        axis_columns: The study's axis columns, in order.
        keep: Only rows of these ``(cell_id, controller)`` keys (the current study's);
            ``None`` keeps all.

    Returns:
        The table's path and its number of rows.
    """
    (pq,) = require("pyarrow.parquet")
    merged: dict[tuple[str, str], dict[str, Any]] = {}
    for row in _all_rows(out_dir):
        key = (row["cell_id"], row["controller"])
        if keep is not None and key not in keep:
            continue
        old = merged.get(key)
        if old is None or old.get("status") == ERROR_STATUS or row.get("status") != ERROR_STATUS:
            merged[key] = row
    rows = [merged[k] for k in sorted(merged)]
    path = out_dir / "table.parquet"
    with atomic_path(path) as tmp:
        pq.write_table(_table(rows, axis_columns), tmp)
    for part in _part_files(out_dir / "parts"):
        part.unlink(missing_ok=True)
    parts = out_dir / "parts"
    if parts.is_dir() and not any(parts.iterdir()):
        parts.rmdir()
    return path, len(rows)


def write_csv(table_path: Path, csv_path: Path) -> Path:
    """Write the table as CSV beside it (same columns, same order)."""
    (pa_csv,) = require("pyarrow.csv")
    table = _read_table(table_path)
    with atomic_path(csv_path) as tmp:
        pa_csv.write_csv(table, tmp)
    return csv_path


def read_columns(table_path: Path) -> dict[str, np.ndarray]:
    """The table as numpy columns (what the figures read): nulls as NaN in numeric ones.

    Raises:
        ResultsError: The file is not a readable study table.
    """
    table = _read_table(table_path)
    out: dict[str, np.ndarray] = {}
    for name in table.column_names:
        col = table.column(name)
        values = col.to_pylist()
        if col.type.id in _numeric_type_ids():
            out[name] = np.array([np.nan if v is None else v for v in values], dtype=float)
        elif str(col.type) == "bool":
            out[name] = np.array([bool(v) for v in values], dtype=bool)
        else:
            out[name] = np.array(["" if v is None else v for v in values], dtype=object)
    return out


def _numeric_type_ids() -> set[int]:
    (pa,) = require("pyarrow")
    return {pa.float64().id, pa.int64().id, pa.float32().id, pa.int32().id}
