"""Panel (d) of a team's figure: how close the robots came to each other and to obstacles.

The record's ``min_separation`` (smallest distance between two robots' centres) is drawn
against the safety radius (red), and, when the run has obstacles, ``min_clearance``
(smallest distance from a centre to an obstacle's edge) against the clearance required (red,
half the safety radius; the edge, at 0, without one). The
smallest value of each is marked and written out. The paper's models (one or two followers,
no avoidance) have no such panel.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from formation_mpc.plots.labels import fmt
from formation_mpc.plots.series import numeric
from formation_mpc.plots.style import INK, LEGEND, SEPARATION, SMALL
from formation_mpc.results.record import SimResult

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["PAPER_MODELS", "draw_separation", "separation_rows"]

#: Models without a separation panel.
PAPER_MODELS = ("l-psi", "l-l")


def _series(result: SimResult, key: str) -> NDArray[np.float64]:
    values = numeric(result.diagnostics.get(key, ()))
    return np.where(np.isfinite(values), values, np.nan)


def separation_rows(result: SimResult) -> list[str]:
    """Which rows panel (d) has: ``"separation"`` and/or ``"clearance"`` (none: no panel).

    A team run has the separation row when it recorded ``min_separation`` for two robots or
    more, and the clearance row when it has obstacles and recorded ``min_clearance``.
    """
    if result.model in PAPER_MODELS:
        return []
    rows = []
    if len(result.follower_names) >= 2 and np.isfinite(_series(result, "min_separation")).any():
        rows.append("separation")
    if result.obstacles and np.isfinite(_series(result, "min_clearance")).any():
        rows.append("clearance")
    return rows


def draw_separation(axes: list[Axes], rows: list[str], result: SimResult) -> None:
    """Fill panel (d): one axis per row of :func:`separation_rows`."""
    for ax, row in zip(axes, rows, strict=True):
        if row == "separation":
            radius = result.safety_radius
            bound = None if radius is None else (float(radius), f"safety radius {fmt(radius)} m")
            _draw_row(ax, result, "min_separation", "closest two robots", "separation (m)", bound)
        else:
            # The clearance the plans and the filter keep (and a run is warned of), else the
            # edge itself.
            need = (0.0, "obstacle edge")
            if result.safety_radius is not None:
                clearance = result.obstacle_clearance
                need = (clearance, f"required {fmt(clearance)} m (radius / 2)")
            _draw_row(
                ax,
                result,
                "min_clearance",
                "closest robot to an obstacle",
                "obstacle clearance (m)",
                need,
            )
        ax.grid(True, alpha=0.3)
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title("(d) Separation", loc="left", fontsize=11)


def _draw_row(
    ax: Axes,
    result: SimResult,
    key: str,
    label: str,
    ylabel: str,
    bound: tuple[float, str] | None,
) -> None:
    """One measure over time (held over each step), its bound in red, its minimum marked."""
    values = _series(result, key)
    t = np.asarray(result.times[: len(values)], dtype=float)
    ax.plot(t, values, color=INK, linewidth=1.3, drawstyle="steps-post", label=label, gid=key)
    if bound is not None:
        ax.axhline(bound[0], **SEPARATION, label=bound[1], gid=f"bound:{key}", zorder=1.5)
    finite = np.isfinite(values)
    if finite.any():
        k = int(np.nanargmin(values))
        ax.plot(t[k], values[k], marker="v", color=INK, markersize=6, linestyle="none")
        # Text to the right of the marker in the first half of the run, else to its left,
        # so that it stays inside the axes.
        right = len(t) > 0 and t[k] <= 0.5 * (float(t[0]) + float(t[-1]))
        ax.annotate(
            f"min {values[k]:.3f} m at {t[k]:.1f} s",
            xy=(t[k], values[k]),
            xytext=(6 if right else -6, 5),
            textcoords="offset points",
            ha="left" if right else "right",
            va="bottom",
            fontsize=SMALL,
            color=INK,
            # readable where it lies over the curve
            bbox={
                "boxstyle": "round,pad=0.15",
                "facecolor": "white",
                "edgecolor": "none",
                "alpha": 0.85,
            },
        )
        lo = min(float(np.nanmin(values)), bound[0] if bound else np.inf)
        hi = float(np.nanmax(values))
        pad = 0.1 * max(hi - lo, 0.05)
        ax.set_ylim(min(lo - 2 * pad, 0.0 if lo >= 0 else lo - 2 * pad), hi + pad)
    ax.set_ylabel(ylabel)
    ax.legend(loc="best", **LEGEND)
