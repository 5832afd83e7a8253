"""The stability certificate of a run as a figure: the cost against the theorem's bound.

Drawn from the run's diagnostic columns alone
(:func:`~formation_mpc.results.certificate.certificate_series`), so a results folder read
back draws the same figure. matplotlib is imported inside the function, through
:class:`~matplotlib.figure.Figure` with an Agg canvas (no pyplot, no global state).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.plots.style import FAILED, FOLLOWER_COLOURS, INK, LEGEND, SMALL
from formation_mpc.results.certificate import (
    CERTIFICATE_CAUSES,
    CertificateSeries,
    certificate_series,
    certificate_summary,
    failed_steps,
)
from formation_mpc.results.files import atomic_path
from formation_mpc.results.record import SimResult

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["CAUSE_MARKERS", "plot_certificate"]

#: Marker, colour and legend text of each cause of a failed step.
CAUSE_MARKERS: dict[str, tuple[str, str, str]] = {
    "fallback": ("X", "#000000", "fallback plan applied"),
    "iteration_cap": ("v", "#EE7733", "iteration cap (solver short of the bound)"),
    "no_invariance": ("o", FAILED, "no invariance (eq. 13 plan left the region)"),
    "assumptions": ("s", "#AA3377", "assumptions (terminal condition failed)"),
}

_DPI = 120
#: Costs below this are drawn at it on the log axis (a settled run's costs reach 1e-31).
_FLOOR = 1e-32


def _positive(x: np.ndarray) -> np.ndarray:
    """``x`` with values at or below the log axis's floor raised to it (NaN kept)."""
    return np.where(np.isnan(x), np.nan, np.maximum(x, _FLOOR))


def _cost_panel(ax: Axes, s: CertificateSeries) -> None:
    ax.plot(
        s.times,
        _positive(s.cost),
        color=FOLLOWER_COLOURS[0],
        lw=1.6,
        marker="o" if len(s.times) == 1 else None,  # a line of one point is not drawn
        label="J(k), applied plan",
    )
    ax.plot(
        s.times,
        _positive(s.theorem_bound),
        color=INK,
        lw=1.1,
        ls=(0, (6, 3)),
        label="theorem's bound J(k-1) - I(k-1)",
    )
    ax.plot(
        s.times,
        _positive(s.bound_cost),
        color=FOLLOWER_COLOURS[2],
        lw=1.1,
        ls=":",
        label="J~(k), eq. 13 plan (the proof's candidate)",
    )
    for cause in CERTIFICATE_CAUSES:
        ks = list(failed_steps(s, cause))
        if not ks:
            continue
        marker, colour, text = CAUSE_MARKERS[cause]
        ax.scatter(
            s.times[ks],
            _positive(s.cost[ks]),
            marker=marker,
            s=26,
            facecolors="none" if marker in "os" else colour,
            edgecolors=colour,
            linewidths=1.1,
            zorder=3,
            label=f"failed: {text} ({len(ks)})",
        )
    ax.set_yscale("log")
    _hold_empty_log_axis(ax, s.cost, "no step of the run has a cost")
    ax.set_ylabel("cost J (-)")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(loc="center right", **LEGEND)


def _hold_empty_log_axis(ax: Axes, values: np.ndarray, note: str) -> None:
    """Give a log axis without one finite value (a run of one step) limits, and say why.

    Without data the axis keeps matplotlib's default ``(0, 1)``, which a log scale cannot
    draw ("Data cannot be log-scaled"); it gets the decades from the floor to 1 instead,
    and ``note`` at its top.
    """
    if np.isfinite(values).any():
        return
    ax.set_ylim(_FLOOR, 1.0)
    ax.text(0.5, 0.92, note, transform=ax.transAxes, ha="center", va="top", color=INK)


def _margin_panel(ax: Axes, s: CertificateSeries) -> None:
    size = np.abs(s.margin)
    checked = np.array([c is not None for c in s.certified], dtype=bool)  # bool when empty
    up = checked & (s.margin > 0)
    down = checked & ~(s.margin > 0)
    bad = np.array([c is False for c in s.certified], dtype=bool)
    ax.plot(s.times, _positive(s.tolerance), color=FAILED, lw=0.9, ls="--", label="tolerance")
    ax.scatter(
        s.times[down],
        _positive(size[down]),
        s=8,
        color=FOLLOWER_COLOURS[0],
        label="margin <= 0: decrease held (size shown)",
    )
    ax.scatter(
        s.times[up & ~bad],
        _positive(size[up & ~bad]),
        s=10,
        marker="^",
        color=FOLLOWER_COLOURS[2],
        label="margin > 0, within tolerance",
    )
    ax.scatter(
        s.times[bad], _positive(size[bad]), s=16, marker="x", color=FAILED, label="not certified"
    )
    ax.set_yscale("log")
    _hold_empty_log_axis(
        ax, size, "no step checked: the decrease is checked from the second step on"
    )
    ax.set_ylabel("|J(k) - J(k-1) + I(k-1)| (-)")
    ax.set_xlabel("time t (s)")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(loc="center right", **LEGEND)


def plot_certificate(result: SimResult, path: str | Path | None = None) -> Figure:
    """The run's stability certificate: ``J(k)`` against the bounds, failed steps by cause.

    Top: the cost of the applied plan ``J(k)``, the theorem's bound
    ``J(k-1) - I(k-1)`` it must not exceed and the cost ``J~(k)`` of the plan eq. 13
    constructed (the proof's candidate: the optimum is at most that when it is feasible), on
    a log axis, with each step whose decrease failed marked by its cause. Bottom:
    the size of the decrease margin ``J(k) - J(k-1) + I(k-1)`` on a log axis, by its sign,
    with the tolerance a positive margin must stay within.

    Args:
        result: A run of the MPC (in memory or read back).
        path: Where to write the PNG (atomically); ``None``: only return the figure.

    Raises:
        ConfigurationError: The run holds no certificate (another controller), or has no
            samples (``result``).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if len(result.times) == 0:
        raise ConfigurationError("result", f"run {result.name!r} has no samples to draw")
    series = certificate_series(result)
    summary = certificate_summary(result)
    if series is None or summary is None:
        why = "only the MPC writes one"
        if result.model == "team":
            why = (
                "it is written for the paper's models, one MPC behind its leader; in a team "
                "each robot plans against its neighbours' plans, which change from step to "
                "step, so the theorem's bound does not hold"
            )
        raise ConfigurationError(
            "certificate",
            f"run {result.name!r} ({result.controller or 'unknown controller'}) holds no "
            f"stability certificate: {why}",
        )
    fig = Figure(figsize=(8.0, 6.4), layout="constrained")
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    _cost_panel(top, series)
    _margin_panel(bottom, series)
    fig.suptitle(_title(result, summary), fontsize=SMALL + 2)
    if path is not None:
        with atomic_path(path, suffix=".tmp") as tmp:
            fig.savefig(tmp, format="png", dpi=_DPI)
    return fig


def _title(result: SimResult, summary: dict[str, Any]) -> str:
    share = summary["share"]
    text = f"{result.name}: stability certificate, {summary['certified']}/{summary['checked']}"
    text += " steps certified" + (f" ({100 * share:.1f}%)" if share is not None else "")
    if result.status != "completed":
        text += f" [{result.status}]"
    return text
