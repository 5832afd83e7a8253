"""Scalar measures of a closed-loop run (``metrics.json``)."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.results.certificate import certificate_summary
from formation_mpc.results.chatter import chatter_metrics
from formation_mpc.results.criteria import SETTLE_HOLD, THRESHOLDS
from formation_mpc.results.record import SimResult
from formation_mpc.results.recovery import clip_spans, recovery, recovery_summary
from formation_mpc.results.warnings import closest_approach, fallback_counts, run_warnings

__all__ = [
    "FOLLOWER_STATES",
    "closed_loop_cost",
    "compute_metrics",
    "run_recovery",
    "settling_time",
]

#: Which formation states belong to which follower, per model.
FOLLOWER_STATES: Mapping[str, tuple[tuple[int, ...], ...]] = MappingProxyType(
    {"l-psi": ((0, 1),), "l-l": ((0, 1), (2, 3))}
)


def _thresholds(angle_states: list[bool], idx: tuple[int, ...]) -> NDArray[np.float64]:
    return np.array([THRESHOLDS[1] if angle_states[i] else THRESHOLDS[0] for i in idx])


def settling_time(
    times: NDArray[np.float64],
    errors: NDArray[np.float64],
    thresholds: NDArray[np.float64],
    hold: float = SETTLE_HOLD,
    complete: bool = True,
) -> float | None:
    """First time after which every ``|error| < threshold`` up to the end.

    ``None`` if the errors are not inside at the end, or have been inside for less than
    ``hold`` seconds, or half the run if it is shorter than ``2 hold``: a formation that only
    enters the band in the last instants has not settled, and a short run is judged by a
    hold it leaves room for (a 10 s run that settles at 3 s has held 7 s). A run cut short
    (``complete`` false: failed or interrupted) is judged by the whole ``hold``: its length is
    not the one it was meant to have.
    """
    inside = np.all(np.abs(errors) < thresholds[None, :], axis=1)
    if not inside[-1]:
        return None
    outside = np.nonzero(~inside)[0]
    k = 0 if outside.size == 0 else int(outside[-1]) + 1
    needed = min(hold, 0.5 * (times[-1] - times[0])) if complete else hold
    if times[-1] - times[k] < needed:
        return None
    return round(float(times[k]), 9)  # a sample time, to the nanosecond


def compute_metrics(result: SimResult) -> dict[str, Any]:
    """Per-follower error and command statistics, solver statistics and the run's status.

    ``certificate`` is the stability theorem's check of the run
    (:func:`~formation_mpc.results.certificate.certificate_summary`; ``None`` when the
    controller wrote none). ``recovery`` says how soon the formation is back after each
    span where the feasibility check warns (:func:`run_recovery`; ``None`` when it warns of
    none).

    Raises:
        ConfigurationError: If the run has neither ``state_followers`` nor a paper model,
            so its states cannot be given to followers.
    """
    times = result.times
    out: dict[str, Any] = {
        "scenario": result.name,
        "controller": result.controller,
        "model": result.model,
        "status": result.status,
        "reason": result.reason,
        "steps": len(result.commands),
        # to the ns, as trajectory.csv's times (3 steps of 0.2 s: 0.6, not 0.6000000000000001)
        "duration": round(float(times[-1]), 9) if len(times) else 0.0,
        "thresholds": {"distance_m": THRESHOLDS[0], "angle_rad": THRESHOLDS[1]},
        "closed_loop_cost": closed_loop_cost(result),
        "followers": {},
    }
    for f, idx in enumerate(_follower_states(result)):
        out["followers"][result.follower_names[f]] = _follower_entry(result, f, idx)
    out.update(_solver_statistics(result.diagnostics))
    out.update(chatter_metrics(result))
    # the closest robots and obstacle edge of the run, within the limits or not
    if (closest := closest_approach(result)) is not None:
        out["closest"] = closest
    out["recovery"] = run_recovery(result)
    out["warnings"] = run_warnings(result)
    out["certificate"] = certificate_summary(result)
    return out


def run_recovery(result: SimResult) -> dict[str, Any] | None:
    """The run's recovery after its warned spans, over every formation state.

    ``None`` when the run has no warned spans (:attr:`SimResult.warned_spans`).
    """
    if not result.warned_spans or len(result.times) == 0:
        return None
    spans = clip_spans(result.warned_spans, float(result.times[-1]))
    if not spans:
        return None
    thr = _thresholds(result.angle_states, tuple(range(len(result.state_names))))
    return recovery_summary(recovery(result.times, result.errors, thr, spans))


def _follower_states(result: SimResult) -> tuple[tuple[int, ...], ...]:
    """For each follower, the indices of the formation states that are its own."""
    if result.state_followers:
        return tuple(
            tuple(i for i, o in enumerate(result.state_followers) if o == f)
            for f in range(len(result.follower_names))
        )
    if result.model in FOLLOWER_STATES:
        return FOLLOWER_STATES[result.model]
    raise ConfigurationError(
        "model",
        f"run {result.name!r}: {result.model!r} is not a paper model "
        f"({', '.join(FOLLOWER_STATES)}) and the run names no state_followers",
    )


def _follower_entry(result: SimResult, f: int, idx: tuple[int, ...]) -> dict[str, Any]:
    """Error statistics of follower ``f`` over its states ``idx``, and its command range."""
    times = result.times
    lim = result.limits
    names = [result.state_names[i] for i in idx]
    e = result.errors[:, list(idx)]
    thr = _thresholds(result.angle_states, idx)
    cmds = result.commands[:, f, :] if len(result.commands) else np.zeros((0, 2))
    tail = times >= times[-1] - 10.0 if len(times) else np.zeros(0, bool)
    entry: dict[str, Any] = {
        "states": names,
        "final_error": dict(zip(names, np.abs(e[-1]).tolist(), strict=True)),
        "rms_error": dict(zip(names, np.sqrt(np.mean(e**2, axis=0)).tolist(), strict=True)),
        "max_error": dict(zip(names, np.max(np.abs(e), axis=0).tolist(), strict=True)),
        "max_error_last_10s": dict(
            zip(names, np.max(np.abs(e[tail]), axis=0).tolist(), strict=True)
        ),
        "settling_time": settling_time(times, e, thr, complete=result.status == "completed"),
    }
    if len(cmds):
        entry["commands"] = {
            "v_min": float(cmds[:, 0].min()),
            "v_max": float(cmds[:, 0].max()),
            "w_min": float(cmds[:, 1].min()),
            "w_max": float(cmds[:, 1].max()),
            "limits": {"v_min": lim["v_min"], "v_max": lim["v_max"], "w_max": lim["w_max"]},
            "within_limits": bool(
                cmds[:, 0].min() >= lim["v_min"] - 1e-12
                and cmds[:, 0].max() <= lim["v_max"] + 1e-12
                and np.abs(cmds[:, 1]).max() <= lim["w_max"] + 1e-12
            ),
        }
    return entry


def _solver_statistics(diag: dict[str, list[Any]]) -> dict[str, Any]:
    """Solve times, iterations, terminal-region and status counts from the diagnostics."""
    out: dict[str, Any] = {}
    if "solve_ms" in diag and len(diag["solve_ms"]):
        ms = np.asarray(diag["solve_ms"], dtype=float)
        out["solve_ms"] = {
            "median": float(np.median(ms)),
            "p95": float(np.percentile(ms, 95)),
            "max": float(ms.max()),
            "total": float(ms.sum()),
        }
    if "iterations" in diag and len(diag["iterations"]):
        its = np.asarray(diag["iterations"], dtype=float)
        out["iterations"] = {"mean": float(its.mean()), "max": int(its.max())}
    if "terminal_ok" in diag and len(diag["terminal_ok"]):
        ok = np.asarray(diag["terminal_ok"], dtype=bool)
        out["terminal_region_held"] = {"steps": int(ok.sum()), "of": len(ok)}
    if "status" in diag and len(diag["status"]):
        vals, counts = np.unique(np.asarray(diag["status"], dtype=str), return_counts=True)
        out["solver_status"] = {str(v): int(c) for v, c in zip(vals, counts, strict=True)}
    if "fallback" in diag:
        kinds, robots = fallback_counts(str(x) for x in diag["fallback"])
        out["fallbacks"] = dict(sorted(kinds.items()))
        if robots:
            out["fallback_robots"] = dict(sorted(robots.items()))
    return out


def closed_loop_cost(result: SimResult) -> float:
    """``sum_k step * z_k' P z_k`` over the step instants (the issue's closed-loop cost)."""
    P = np.asarray(result.stage_weights, dtype=float)
    e = result.errors[: len(result.commands)]
    if result.state_followers and P.size and e.shape[1] % P.size == 0:
        P = np.tile(P, e.shape[1] // P.size)  # one weight pattern per link
    if P.shape != (e.shape[1],):
        return float("nan")
    return float(result.step * np.sum(e**2 * P[None, :]))
