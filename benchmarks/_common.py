"""Helpers shared by the benchmark scripts: machine record, timing statistics, cache policy."""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"


class TimedFormationMPC:
    """FormationMPC with ``perf_counter`` around each ``step`` call."""

    name = "mpc"

    def __init__(self, ctrl: Any) -> None:
        self.ctrl = ctrl
        self.times: list[float] = []

    def reset(self) -> None:
        self.ctrl.reset()
        self.times = []

    def step(self, t: float, poses: np.ndarray, leader: Any) -> tuple[np.ndarray, Any]:
        t0 = time.perf_counter()
        u, info = self.ctrl.step(t, poses, leader)
        self.times.append(time.perf_counter() - t0)
        return u, info


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return ""


def code_state() -> dict[str, Any]:
    """The commit the numbers were measured at, and which tracked files differed from it."""
    import subprocess

    def git(*args: str) -> str:
        try:
            return subprocess.run(
                ["git", *args], cwd=HERE.parent, capture_output=True, text=True, timeout=20
            ).stdout
        except (OSError, subprocess.SubprocessError):
            return ""

    status = git("status", "--porcelain", "--", "src").splitlines()
    return {
        "commit": git("rev-parse", "HEAD").strip(),
        "src_changes_uncommitted": [line[3:] for line in status if len(line) > 3],
    }


def machine_info(extra_versions: dict[str, str] | None = None) -> dict[str, Any]:
    """What the numbers were measured on (and when)."""
    import casadi
    import numpy

    import formation_mpc

    info: dict[str, Any] = {
        "date_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "platform": platform.platform(),
        "processor": platform.processor(),
        "cpu_model": _cpu_model(),
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "casadi": casadi.__version__,
        "numpy": numpy.__version__,
        "formation_mpc": getattr(formation_mpc, "__version__", "?"),
        "code": code_state(),
        "loadavg_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        # Thread settings are left as the environment has them; record what they were.
        "thread_env": {
            k: v
            for k, v in sorted(os.environ.items())
            if k.startswith(("OPENBLAS", "OMP_", "MKL_", "NVPL", "BLIS"))
        },
    }
    if extra_versions:
        info.update(extra_versions)
    return info


def step_stats(seconds: Sequence[float]) -> dict[str, float]:
    """Median, 95th percentile and maximum (ms) and total (s) of per-step times (s)."""
    ms = np.asarray(seconds, dtype=float) * 1e3
    if ms.size == 0:
        return {
            "median_ms": float("nan"),
            "p95_ms": float("nan"),
            "max_ms": float("nan"),
            "total_s": 0.0,
            "first_ms": float("nan"),
            "n": 0,
        }
    return {
        "median_ms": float(np.median(ms)),
        "p95_ms": float(np.percentile(ms, 95)),
        "max_ms": float(ms.max()),
        "total_s": float(ms.sum() / 1e3),
        "first_ms": float(ms[0]),
        "n": int(ms.size),
    }


def loop_record(
    result: Any, seconds: Sequence[float], step: float, statuses: Sequence[str]
) -> dict[str, Any]:
    """What every benchmark keeps of one timed closed loop.

    The per-step statistics (:func:`step_stats`), the closed-loop cost, the largest final
    formation error, how the run ended, its three slowest steps and the count of each solver
    status.
    """
    from formation_mpc.results.metrics import closed_loop_cost

    out: dict[str, Any] = dict(step_stats(seconds))
    ms = np.asarray(seconds, dtype=float) * 1e3
    vals, counts = np.unique(np.asarray(statuses, dtype=str), return_counts=True)
    out.update(
        closed_loop_cost=closed_loop_cost(result),
        final_error_max_abs=float(np.max(np.abs(result.errors[-1]))),
        run_status=result.status,
        run_reason=result.reason,
        slowest_steps=[
            {"k": int(k), "t": float(k * step), "ms": float(ms[k])}
            for k in np.argsort(ms)[::-1][:3]
        ],
        solver_status={str(v): int(c) for v, c in zip(vals, counts, strict=True)},
    )
    return out


def summarize_runs(runs: list[dict[str, float]], keys: Sequence[str]) -> dict[str, Any]:
    """Median over runs of each key, with the spread (min, max) of the per-run values."""
    out: dict[str, Any] = {}
    for k in keys:
        vals = np.asarray([r[k] for r in runs], dtype=float)
        med = float(np.median(vals))
        out[k] = med
        out[f"{k}_runs"] = vals.tolist()
        if k.endswith("_ms") or k.endswith("_s"):
            out[f"{k}_spread_pct"] = (
                float(100.0 * (vals.max() - vals.min()) / med) if med > 0 else float("nan")
            )
    return out


@contextlib.contextmanager
def compile_cache(use_user_cache: bool) -> Iterator[str]:
    """Point formation_mpc's compile cache at a fresh folder (default) or leave it alone.

    A fresh folder makes the first construction of each problem pay for code generation and
    the C compiler, so the one-off compile time is measured rather than read from a cache.
    """
    if use_user_cache:
        yield os.environ.get("FORMATION_MPC_CACHE", "(user cache)")
        return
    old = os.environ.get("FORMATION_MPC_CACHE")
    folder = tempfile.mkdtemp(prefix="fmpc-bench-cache-")
    os.environ["FORMATION_MPC_CACHE"] = folder
    try:
        yield folder
    finally:
        if old is None:
            os.environ.pop("FORMATION_MPC_CACHE", None)
        else:
            os.environ["FORMATION_MPC_CACHE"] = old
        shutil.rmtree(folder, ignore_errors=True)


def write_json(path: Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` as indented JSON (atomically), creating the folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(payload, indent=2, default=_jsonable) + "\n")
    os.replace(tmp, path)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def fmt(x: float | None, sig: int = 4) -> str:
    """A number for Markdown tables (``sig`` significant digits; ``-`` for missing)."""
    if x is None or not np.isfinite(x):
        return "-"
    return f"{x:.{sig}g}"


#: The documented leaders the team studies drive behind (``team_*_study.py``).
TEAM_LEADERS: dict[str, dict[str, Any]] = {
    "circle": {"path": "circle", "center": [0, 0], "radius": 4.0, "rate": 0.1, "phase": 0},
    "sinusoid": {
        "path": "sinusoid",
        "x0": -5.0,
        "speed": 0.25,
        "amplitude": 1.0,
        "wavenumber": 0.4,
    },
    "lemniscate": {"path": "lemniscate", "center": [0, 0], "size": 4.0, "rate": 0.05, "phase": 0},
    "line": {"path": "line", "start": [-6, 0], "heading": 0, "speed": 0.3},
}

#: The ``mpc`` section of the team studies' scenarios (the paper's weights).
TEAM_MPC: dict[str, Any] = {
    "horizon": 2.0,
    "step": 0.2,
    "P": [0.5, 0.5],
    "S": [1, 1],
    "K": [0.8, 0.8],
}


def team_doc(
    name: str,
    pattern: str,
    n: int,
    leader: str,
    duration: float,
    spacing: float = 0.5,
    offset: tuple[float, float] = (-0.5, 0.0),
    obstacles: Sequence[tuple[tuple[float, float], float]] = (),
    **pattern_extra: Any,
) -> dict[str, Any]:
    """A team scenario as a document: a named pattern behind one of :data:`TEAM_LEADERS`.

    ``d = 0.1``, safety radius 0.3 m; ``obstacles`` as ``((x, y), radius)``; the rest of
    ``pattern_extra`` goes into the pattern (``jitter``, ``seed``).
    """
    doc: dict[str, Any] = {
        "name": name,
        "model": "team",
        "duration": duration,
        "robot": {"d": 0.1, "v_max": 0.8, "w_max": "pi/2"},
        "leader": TEAM_LEADERS[leader],
        "pattern": {
            "type": pattern,
            "n": n,
            "spacing": spacing,
            "start_offset": list(offset),
            **pattern_extra,
        },
        "safety_radius": 0.3,
        "mpc": TEAM_MPC,
    }
    if obstacles:
        doc["obstacles"] = [{"center": list(c), "radius": r} for c, r in obstacles]
    return doc
