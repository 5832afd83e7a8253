"""Figures of a closed-loop run: the paper's three panels and the solver's statistics.

matplotlib is imported inside the functions, never at module import, and only through
:class:`matplotlib.figure.Figure` with an Agg canvas: nothing global (pyplot's figure
manager, the backend, ``rcParams``) is touched, so the figures work headless and in threads.

Every figure function returns the :class:`~matplotlib.figure.Figure`; when given a ``path``
it also writes it there atomically, as PNG, PDF or SVG by the extension (see
:func:`save_figure`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.plots.events import draw_events
from formation_mpc.plots.labels import fmt, follower_label, run_tags, state_label, suptitle
from formation_mpc.plots.panels import draw_commands, draw_errors, draw_states
from formation_mpc.plots.paths import dart, draw_paths, draw_transient_inset, snapshot_samples
from formation_mpc.plots.separation import draw_separation, separation_rows
from formation_mpc.plots.series import numeric, state_groups, step_times, time_span
from formation_mpc.plots.style import (
    COMPARE,
    FAILED,
    INK,
    LEADER_PATH,
    LIMITS,
    LINK,
    MAIN,
    SMALL,
    palette_colour,
    robot_colours,
)
from formation_mpc.plots.warned import WARNED, WARNED_LABEL, draw_warned_spans
from formation_mpc.results.files import atomic_path
from formation_mpc.results.record import SimResult
from formation_mpc.results.warnings import run_warnings, warning_line

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


__all__ = [
    "DPI",
    "FIGURE_FORMATS",
    "MANY_FOLLOWERS",
    "figure_format",
    "follower_colours",
    "plot_result",
    "plot_solver_stats",
    "save_figure",
    "state_label",
]

#: Resolution of saved PNGs (dots per inch).
DPI = 120

#: Formats a figure can be written in (the destination's extension chooses).
FIGURE_FORMATS = ("png", "pdf", "svg")

#: Above this many followers the figure shows error magnitudes and one legend entry.
MANY_FOLLOWERS = 4


def plot_result(
    result: SimResult,
    path: str | Path | None = None,
    *,
    title: str | None = None,
    compare: SimResult | None = None,
    events: Sequence[Mapping[str, Any]] | None = None,
) -> Figure:
    """Draw the paper's three panels of one run (four for a team), optionally against another.

    The figure is one row of panels above a shared legend, one line style per meaning: the
    virtual leader solid black, each robot solid in its own colour, a comparison run (the
    baseline) dotted in the same colours, desired values dashed grey, limits dotted grey
    and bounds the run must keep (safety radius, obstacle edge) red.

    (a) the x-y paths of the robot centres, with snapshots of the formation at the start,
    one instant in between and the end (each robot an oriented dart, each follower joined
    to its refs by a grey link; see :mod:`formation_mpc.plots.paths`), each robot's name
    beside its end in large teams, and an inset on the transient when it is small against
    the whole path; (b) the commands ``v`` (top) and ``w`` (bottom) of each follower as step
    plots held over each control interval, with the limits; (c) the formation states grouped
    by unit, each against its desired value (for more than :data:`MANY_FOLLOWERS` followers,
    every link's error magnitude on a log axis, its floor stated); (d), for teams only, the
    smallest distance between two robots against the safety radius and, with obstacles, the
    smallest clearance to an obstacle.

    Args:
        result: The run to draw.
        path: If given, write the figure there (PNG, PDF or SVG by its extension; see
            :func:`save_figure`).
        title: First line of the figure title; by default the scenario name, model,
            controller and hand-point offset ``d``. A run that did not complete adds a red
            line with its status and reason, a run with warnings
            (:func:`~formation_mpc.results.warnings.run_warnings`) a red line naming them.
        compare: A second run of the same scenario (for example a baseline controller),
            drawn in the same colours with thinner dotted lines; the shared legend and the
            title name both controllers.
        events: Events of the run (mappings with ``t``, ``node`` and ``kind``, as a
            launch's ``metrics.json["events"]``), each a dashed vertical mark on the time
            panels, named on the top one of each column (see
            :mod:`formation_mpc.plots.events`).

    Returns:
        The figure (Agg canvas attached; nothing is registered with pyplot).

    Raises:
        ConfigurationError: If ``path`` has an extension other than ``.png``, ``.pdf`` or
            ``.svg``, or a run has no samples (``result``; checked before anything is
            drawn).
    """
    if path is not None:
        figure_format(path)
    runs = [result] if compare is None else [result, compare]
    for run in runs:
        if len(run.times) == 0:
            raise ConfigurationError("result", f"run {run.name!r} has no samples to draw")
    tags = run_tags(runs)
    colours = follower_colours(result, compare)
    groups = state_groups(result)
    rows = separation_rows(result)
    fig = _new_figure((18.0 if rows else 14.0, 5.6))
    ax_xy, ax_v, ax_w, state_axes, sep_axes = _panel_axes(fig, len(groups), len(rows))
    many = len(result.follower_names) > MANY_FOLLOWERS
    draw_commands(ax_v, ax_w, runs, tags, colours)
    if many:
        draw_errors(state_axes, groups, result, colours)
    else:
        draw_states(state_axes, groups, runs, tags)
    if rows:
        draw_separation(sep_axes, rows, result)
    if result.warned_spans:
        draw_warned_spans([ax_v, ax_w, *state_axes, *sep_axes], result.warned_spans)
    if events:
        tops = [ax_v, state_axes[0], *sep_axes[:1]]
        draw_events([ax_v, ax_w, *state_axes, *sep_axes], events, tops)
    _shared_legend(fig, colours, tags if compare is not None else [], result)
    draw_paths(ax_xy, runs, tags, colours)
    _title(fig, result, compare, title)
    engine = fig.get_layout_engine()
    if engine is not None:
        engine.execute(fig)  # the inset's corner depends on panel (a)'s final shape
    draw_transient_inset(ax_xy, runs, tags, colours)
    if path is not None:
        save_figure(fig, path)
    return fig


def follower_colours(result: SimResult, compare: SimResult | None = None) -> dict[str, str]:
    """A distinct colour for every follower of the run (and of ``compare``), by name."""
    names = list(
        dict.fromkeys([*result.follower_names, *(compare.follower_names if compare else [])])
    )
    return dict(zip(names, robot_colours(len(names)), strict=True))


def _title(fig: Figure, result: SimResult, compare: SimResult | None, title: str | None) -> None:
    """The figure title, and under it the run's warnings as one red line."""
    from matplotlib.layout_engine import ConstrainedLayoutEngine

    text, props = suptitle(result, compare, title)
    head = fig.suptitle(text, **props)
    found = run_warnings(result)
    if not found:
        return
    line = warning_line(found)
    height = fig.get_size_inches()[1] * 72.0
    engine = fig.get_layout_engine()
    if isinstance(engine, ConstrainedLayoutEngine):  # room for the line under the title
        engine.set(rect=(0.0, 0.0, 1.0, 1.0 - 16.0 / height))
    box = head.get_window_extent(renderer=fig.canvas.get_renderer())  # type: ignore[attr-defined]
    bottom = fig.transFigure.inverted().transform((0.0, box.y0))[1]
    fig.text(
        0.5,
        bottom - 2.0 / height,
        line,
        ha="center",
        va="top",
        fontsize=10,
        color=FAILED,
        gid="warnings",
    )


def _panel_axes(
    fig: Figure, n_groups: int, n_sep: int
) -> tuple[Axes, Axes, Axes, list[Axes], list[Axes]]:
    """The axes of the panels: paths; ``v`` over ``w``; one per state group; separation."""
    ratios = (1.1, 1.0, 1.0, 0.85) if n_sep else (1.1, 1.0, 1.0)
    outer = fig.add_gridspec(1, len(ratios), width_ratios=ratios)
    ax_xy = fig.add_subplot(outer[0, 0])
    cmd_grid = outer[0, 1].subgridspec(2, 1)
    ax_v = fig.add_subplot(cmd_grid[0, 0])
    ax_w = fig.add_subplot(cmd_grid[1, 0], sharex=ax_v)
    state_grid = outer[0, 2].subgridspec(n_groups, 1)
    state_axes = [fig.add_subplot(state_grid[0, 0], sharex=ax_v)]
    for row in range(1, n_groups):
        state_axes.append(fig.add_subplot(state_grid[row, 0], sharex=ax_v))
    sep_axes: list[Axes] = []
    if n_sep:
        sep_grid = outer[0, 3].subgridspec(n_sep, 1)
        for row in range(n_sep):
            sep_axes.append(fig.add_subplot(sep_grid[row, 0], sharex=ax_v))
    return ax_xy, ax_v, ax_w, state_axes, sep_axes


def _shared_legend(
    fig: Figure, colours: dict[str, str], tags: list[str], result: SimResult
) -> None:
    """The legend below the panels: every robot by name, the snapshots, and the line styles.

    ``tags`` names the main and the comparison run; empty when there is no comparison.
    """
    from matplotlib.artist import Artist
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    dart_marker: dict[str, Any] = {"marker": dart(0.0), "markeredgecolor": "#1a1a1a"}
    handles: list[Artist] = [Line2D([], [], **LEADER_PATH, label="virtual leader")]
    short = len(colours) <= MANY_FOLLOWERS
    handles += [
        Line2D([], [], color=colours[name], **MAIN, label=follower_label(name) if short else name)
        for name in colours
    ]
    times = ", ".join(fmt(result.times[int(k)]) for k in snapshot_samples(result))
    handles.append(
        Line2D(
            [],
            [],
            **LINK,
            **dart_marker,
            markerfacecolor="white",
            markeredgewidth=0.8,
            markersize=10,
            label=f"formation at t = {times} s, links grey",
        )
    )
    handles += [
        Line2D([], [], color=INK, **style, label=tag)
        for style, tag in zip((MAIN, COMPARE), tags, strict=False)
    ]
    if result.warned_spans:
        handles.append(Patch(label=WARNED_LABEL, **WARNED))
    ncol = min(len(handles), 12)
    fig.legend(
        handles=handles,
        loc="outside lower center",
        ncol=ncol,
        frameon=False,
        fontsize=9,
        handlelength=2.6,
        columnspacing=1.6,
    )


def plot_solver_stats(result: SimResult, path: str | Path | None = None) -> Figure:
    """Draw the optimizer's solve time and iteration count at each control step.

    Uses ``result.diagnostics["solve_ms"]`` and ``result.diagnostics["iterations"]``; a
    missing one of the two is left out. The solve-time axis shows the control interval as a
    dotted line when it is within reach of the measured times (the real-time budget).

    Args:
        result: A run whose diagnostics hold ``solve_ms`` and/or ``iterations``.
        path: If given, write the figure there (PNG, PDF or SVG; see :func:`save_figure`).

    Returns:
        The figure: one axis per statistic, sharing the time axis.

    Raises:
        ConfigurationError: If the run recorded neither statistic (for example a baseline
            controller, which solves nothing, or a run with no completed step).
    """
    series = _solver_series(result)
    fig = _new_figure((8.0, 1.2 + 2.2 * len(series)))
    axes: list[Axes] = []
    for row, (key, ylabel, values) in enumerate(series):
        ax = fig.add_subplot(len(series), 1, row + 1, sharex=axes[0] if axes else None)
        axes.append(ax)
        _draw_statistic(ax, result, key, values)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if row < len(series) - 1:
            ax.tick_params(labelbottom=False)
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_xlim(*time_span(result))
    name = result.controller or "controller"
    text, props = suptitle(result, None, f"{result.name}: {name}, solver statistics per step")
    fig.suptitle(text, **props)
    if path is not None:
        save_figure(fig, path)
    return fig


def _solver_series(result: SimResult) -> list[tuple[str, str, NDArray[np.float64]]]:
    """``(key, axis label, values)`` of each solver statistic the run recorded."""
    series = []
    stats = (("solve_ms", "solve time (ms)"), ("iterations", "iterations per step"))
    for key, ylabel in stats:
        values = numeric(result.diagnostics.get(key, ()))
        if values.size and np.isfinite(values).any():
            series.append((key, ylabel, values))
    if not series:
        who = f" by controller {result.controller!r}" if result.controller else ""
        raise ConfigurationError(
            "result",
            f"run {result.name!r} has no solver statistics{who}: diagnostics "
            f"{sorted(result.diagnostics)} hold neither 'solve_ms' nor 'iterations' "
            "with a numeric value",
        )
    return series


def _draw_statistic(ax: Axes, result: SimResult, key: str, values: NDArray[np.float64]) -> None:
    """One statistic per step, its median and maximum, and the real-time budget of solve times."""
    from matplotlib.ticker import MaxNLocator

    finite = values[np.isfinite(values)]
    ax.plot(
        step_times(result, len(values)),
        np.append(values, values[-1]),
        drawstyle="steps-post",
        color=palette_colour(0),
        linewidth=1.2,
        gid=key,
    )
    top = float(np.max(finite))
    if key == "solve_ms":
        unit = " ms"
        budget = 1000.0 * float(result.step)
        over = int(np.sum(finite > budget))
        note = f"; control interval {budget:.4g} ms"
        if budget <= 1.5 * top:
            ax.axhline(budget, **LIMITS, gid="budget", zorder=1.5)
            note += f" (dotted), exceeded at {over} of {finite.size} steps"
    else:
        unit, note = "", ""
        locator = ax.yaxis.get_major_locator()
        if isinstance(locator, MaxNLocator):  # the default AutoLocator is one
            locator.set_params(integer=True)
    ax.set_ylim(0.0, max(ax.get_ylim()[1], 1.08 * top))
    ax.set_title(
        f"median {np.median(finite):.3g}{unit}, max {top:.3g}{unit}{note}",
        loc="right",
        fontsize=SMALL,
        color=INK,
    )


def figure_format(path: str | Path) -> str:
    """The format a figure is written in, from the extension of ``path``.

    Raises:
        ConfigurationError: On ``out`` if the extension is not one of
            :data:`FIGURE_FORMATS`.
    """
    suffix = Path(path).suffix.lower()
    if suffix.lstrip(".") not in FIGURE_FORMATS:
        given = f"unsupported format {suffix}" if suffix else f"no extension in {str(path)!r}"
        choices = ", ".join(f".{f}" for f in FIGURE_FORMATS)
        raise ConfigurationError("out", f"{given}; choose one of {choices}")
    return suffix.lstrip(".")


def save_figure(fig: Figure, path: str | Path, *, dpi: int = DPI) -> Path:
    """Write ``fig`` at ``path`` atomically, as PNG, PDF or SVG by the extension.

    The image goes to a temporary file in the same folder, which then replaces ``path``
    (:func:`formation_mpc.results.files.atomic_path`), so a reader never sees a half-written
    file. Missing parent folders are created.

    Args:
        fig: The figure to write.
        path: Destination file, ending in ``.png``, ``.pdf`` or ``.svg``.
        dpi: Resolution in dots per inch (of a PNG, and of any raster part of the others).

    Returns:
        The destination path.

    Raises:
        ConfigurationError: On ``out`` for any other extension (nothing is written).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fmt_name = figure_format(path)
    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    with atomic_path(path, suffix=".tmp") as tmp:
        fig.savefig(tmp, format=fmt_name, dpi=dpi)
    return Path(path)


def _new_figure(size: tuple[float, float]) -> Figure:
    """A constrained-layout figure with its own Agg canvas (pyplot is never involved)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig
