"""Panels (b) the commands and (c) the states or errors of a run's figure.

Each ``draw_*`` function fills axes it is given; :func:`formation_mpc.plots.figure.plot_result`
lays them out (panel (a) is :mod:`formation_mpc.plots.paths`, panel (d)
:mod:`formation_mpc.plots.separation`). matplotlib is imported only inside the functions
that need its classes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from formation_mpc.plots.labels import fmt, follower_label, state_label
from formation_mpc.plots.series import step_times, time_span
from formation_mpc.plots.style import (
    CAPTION,
    COMPARE,
    DESIRED,
    INK,
    LEGEND,
    LIMITS,
    MAIN,
    SMALL,
    palette_colour,
)
from formation_mpc.results.criteria import THRESHOLDS
from formation_mpc.results.record import SimResult

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["ERROR_FLOOR", "draw_commands", "draw_errors", "draw_states"]

#: Error magnitudes below this are drawn at it on the log axes of large formations.
ERROR_FLOOR = 1e-6


def draw_commands(
    ax_v: Axes,
    ax_w: Axes,
    runs: Sequence[SimResult],
    tags: Sequence[str],
    colours: dict[str, str],
) -> None:
    """Panel (b): the commands ``v``, ``w`` of each follower as step plots, with limits."""
    main = runs[0]
    for r, (run, tag) in enumerate(zip(runs, tags, strict=True)):
        style = MAIN if r == 0 else COMPARE
        n = len(run.commands)
        if n == 0:
            continue
        t = step_times(run, n)
        for f, name in enumerate(run.follower_names):
            label = follower_label(name) + (f" ({tag})" if len(runs) > 1 else "")
            for col, ax in ((0, ax_v), (1, ax_w)):
                u = run.commands[:, f, col]
                ax.plot(
                    t,
                    np.append(u, u[-1]),
                    drawstyle="steps-post",
                    color=colours[name],
                    **style,
                    label=label,
                    zorder=3 - r,
                )
    lim = main.limits
    v_lines = [(key, lim[key]) for key in ("v_min", "v_max") if key in lim]
    w_lines = []
    if "w_max" in lim:
        w_lines = [("w_min", -abs(lim["w_max"])), ("w_max", abs(lim["w_max"]))]
    names = {
        "v_min": "$v_{min}$",
        "v_max": "$v_{max}$",
        "w_min": r"$-\omega_{max}$",
        "w_max": r"$\omega_{max}$",
    }
    for ax, lines, unit in ((ax_v, v_lines, "m/s"), (ax_w, w_lines, "rad/s")):
        _labelled_lines(
            ax,
            [(f"limit:{k}", f"{names[k]} = {fmt(y)} {unit}", y) for k, y in lines],
            LIMITS,
        )
        ax.grid(True, alpha=0.3)
    ax_v.set_ylabel("v (m/s)")
    ax_w.set_ylabel(r"$\omega$ (rad/s)")
    ax_w.set_xlabel("time (s)")
    ax_v.tick_params(labelbottom=False)
    ax_v.set_xlim(*time_span(main))
    ax_v.set_title("(b) Speed commands", loc="left", fontsize=11)


def _labelled_lines(
    ax: Axes, lines: Sequence[tuple[str, str, float]], style: Mapping[str, Any]
) -> None:
    """Draw horizontal reference lines with their labels, keeping all of them in view.

    Each label sits at the right end, above its line (below it for the lowest of several),
    on a translucent white box.
    """
    if not lines:
        return
    values = [y for _, _, y in lines]
    _headroom(ax, values, 0.12)
    lowest = min(values)
    for gid, text, y in lines:
        below = len(lines) > 1 and y == lowest and y < max(values)
        ax.axhline(y, **style, gid=gid, zorder=1.5)
        ax.annotate(
            text,
            xy=(1.0, y),
            xycoords=ax.get_yaxis_transform(),
            xytext=(-3, -2 if below else 2),
            textcoords="offset points",
            ha="right",
            va="top" if below else "bottom",
            fontsize=SMALL,
            color=style.get("color", INK),
            bbox={
                "boxstyle": "square,pad=0.1",
                "facecolor": "white",
                "edgecolor": "none",
                "alpha": 0.7,
            },
            zorder=5,
        )


def _headroom(ax: Axes, values: Sequence[float], pad: float) -> None:
    """Set the y range to the data and ``values``, widened by ``pad`` of it each side."""
    ax.relim()
    ax.autoscale_view(scalex=False)
    lo, hi = ax.get_ylim()
    lo, hi = min(lo, *values), max(hi, *values)
    margin = pad * (hi - lo if hi > lo else 1.0)
    ax.set_ylim(lo - margin, hi + margin)


def draw_errors(
    axes: Sequence[Axes],
    groups: Sequence[tuple[str, list[int]]],
    result: SimResult,
    colours: dict[str, str],
) -> None:
    """Panel (c) for large formations: every link's error magnitude against the thresholds."""
    err = np.abs(result.errors)
    owners = result.state_followers or [0] * len(result.state_names)
    for ax, (unit, idx) in zip(axes, groups, strict=True):
        for i in idx:
            name = (
                result.follower_names[owners[i]] if owners[i] < len(result.follower_names) else ""
            )
            ax.plot(
                result.times,
                np.maximum(err[:, i], ERROR_FLOOR),
                color=colours.get(name, "#777777"),
                linewidth=0.9,
                alpha=0.85,
            )
        thr = THRESHOLDS[1] if unit == "rad" else THRESHOLDS[0]
        ax.axhline(
            thr,
            **DESIRED,
            label=f"settling threshold {fmt(thr)} {unit}",
            gid=f"threshold:{unit}",
            zorder=1.5,
        )
        ax.set_yscale("log")
        ax.set_ylabel(("|angle error|" if unit == "rad" else "|distance error|") + f" ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", **LEGEND)
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title("(c) Formation errors, every link", loc="left", fontsize=11)
    units = ", ".join(unit for unit, _ in groups)
    axes[-1].set_title(
        f"errors below {ERROR_FLOOR:.0e} ({units}) drawn at {ERROR_FLOOR:.0e}",
        loc="right",
        fontsize=CAPTION,
        color=INK,
    )


def draw_states(
    axes: Sequence[Axes],
    groups: Sequence[tuple[str, list[int]]],
    runs: Sequence[SimResult],
    tags: Sequence[str],
) -> None:
    """Panel (c): formation states grouped by unit, each against its desired value."""
    main = runs[0]
    for ax, (unit, idx) in zip(axes, groups, strict=True):
        colours = {i: palette_colour(n) for n, i in enumerate(idx)}
        for r, (run, tag) in enumerate(zip(runs, tags, strict=True)):
            style = MAIN if r == 0 else COMPARE
            for i in idx:
                name = main.state_names[i]
                if name not in run.state_names:
                    continue
                j = run.state_names.index(name)
                ax.plot(
                    run.times,
                    run.states[:, j],
                    color=colours[i],
                    **style,
                    # only the main run's lines name the states in the legend
                    label=state_label(name) if r == 0 else f"_{name} ({tag})",
                    zorder=3 - r,
                )
        # One dashed line per distinct desired value (l_ij^d = l_ik^d share one line).
        shared: list[tuple[float, list[int]]] = []
        for i in idx:
            y = float(main.desired[i])
            for value, members in shared:
                if math.isclose(value, y, rel_tol=1e-9, abs_tol=1e-9):
                    members.append(i)
                    break
            else:
                shared.append((y, [i]))
        for y, members in shared:
            labels = [state_label(main.state_names[i], desired=True) for i in members]
            # More than two share it (a team's links): the first and last, and how many.
            names = (
                " = ".join(labels)
                if len(labels) <= 2
                else f"{labels[0]} ... {labels[-1]} ({len(labels)})"
            )
            ax.axhline(
                y,
                **DESIRED,
                label=f"{names} = {fmt(y)} {unit}",
                gid="desired:" + ",".join(main.state_names[i] for i in members),
                zorder=1.5,
            )
        _headroom(ax, [y for y, _ in shared], 0.1)
        ax.set_ylabel(("angle" if unit == "rad" else "distance") + f" ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", ncol=1 if len(idx) + len(shared) <= 2 else 2, **LEGEND)
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title("(c) Formation states", loc="left", fontsize=11)
