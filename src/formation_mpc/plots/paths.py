"""Panel (a) of a run's figure: the paths of the robot centres and the formation itself.

The paths are those of the robots' centres (the recorded poses), not of their hand points.
Over them go a few *snapshots* of the formation: every robot as an oriented dart at that
instant, each follower joined to the robots it refers to by a thin grey link, so the pattern
the run holds can be seen and not only guessed from the paths. For teams of more than
:data:`NAMED_AT_END` robots each robot's name is written beside its final position. When the
transient (the first :data:`TRANSIENT_SHARE` of the run) is small against the whole view, an
inset zooms on it (:func:`transient_box`, :func:`draw_transient_inset`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from formation_mpc.plots.labels import fmt, follower_label
from formation_mpc.plots.series import links_of, numeric, same_leader
from formation_mpc.plots.style import (
    CAPTION,
    COMPARE,
    INK,
    LEADER,
    LEADER_PATH,
    LEADER_PATH_COMPARE,
    LINK,
    MAIN,
    OBSTACLE,
)
from formation_mpc.results.record import SimResult

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.path import Path as MarkerPath

__all__ = [
    "INSET_SPAN",
    "NAMED_AT_END",
    "PASSAGE_SHARE",
    "TRANSIENT_SHARE",
    "dart",
    "draw_obstacles",
    "draw_paths",
    "draw_transient_inset",
    "passage_box",
    "snapshot_samples",
    "transient_box",
]

#: Teams larger than this have each robot's name written beside its final position.
NAMED_AT_END = 8
#: The share of the run, from its start, taken as the transient.
TRANSIENT_SHARE = 0.2
#: The share of the run, centred on the closest approach to an obstacle, taken as the passage.
PASSAGE_SHARE = 0.1
#: The transient gets an inset when its extent is below this share of the paths' extent.
INSET_SPAN = 0.25

_DART = np.array([[1.0, 0.0], [-0.7, 0.6], [-0.35, 0.0], [-0.7, -0.6], [1.0, 0.0]])


def draw_paths(
    ax: Axes, runs: Sequence[SimResult], tags: Sequence[str], colours: dict[str, str]
) -> None:
    """Panel (a): paths of the leader and the robots' centres, snapshots, names, an inset."""
    main = runs[0]
    _draw_lines(ax, runs, tags, colours)
    draw_obstacles(ax, main)
    size = _dart_size(main)
    samples = snapshot_samples(main)
    for n, k in enumerate(samples):
        _draw_snapshot(ax, main, int(k), colours, size, gid=f"snapshot:{n}")
    _label_snapshots(ax, main, samples, size)
    if len(main.follower_names) > NAMED_AT_END:
        _name_at_end(ax, main, colours, size)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.3)
    ax.set_title("(a) Paths of the robot centres", loc="left", fontsize=11)


def draw_transient_inset(
    ax: Axes, runs: Sequence[SimResult], tags: Sequence[str], colours: dict[str, str]
) -> None:
    """An inset on the transient of panel (a), when :func:`transient_box` asks for one.

    A run whose transient needs none but whose robots squeeze past obstacles in a small part
    of the view gets its inset there instead (:func:`passage_box`), with the formation at
    the closest approach.

    Call it once the figure is laid out: the inset goes in the corner of the axes that the
    paths cross least, which depends on the axes' final shape.
    """
    main = runs[0]
    t = np.asarray(main.times, dtype=float)
    box = transient_box(main)
    if box is not None:
        t_end = t[0] + TRANSIENT_SHARE * (t[-1] - t[0])
        _draw_inset(ax, runs, tags, colours, box, 0, f"start, first {fmt(t_end)} s")
        return
    passage = passage_box(main)
    if passage is not None:
        box, k = passage
        label = f"closest to an obstacle, t = {fmt(t[k])} s"
        _draw_inset(ax, runs, tags, colours, box, k, label)


def _draw_lines(
    ax: Axes, runs: Sequence[SimResult], tags: Sequence[str], colours: dict[str, str]
) -> None:
    """The leader's path (solid black) and each follower's (its colour; dotted: comparison)."""
    main = runs[0]
    for r, (run, tag) in enumerate(zip(runs, tags, strict=True)):
        style = MAIN if r == 0 else COMPARE
        if r == 0 or not same_leader(main, run):
            lp = run.leader_poses
            ax.plot(
                lp[:, 0],
                lp[:, 1],
                **(LEADER_PATH if r == 0 else LEADER_PATH_COMPARE),
                label="virtual leader" + (f" ({tag})" if r else ""),
                gid="path:leader" if r == 0 else f"path:leader:{tag}",
                zorder=2,
            )
        for f, name in enumerate(run.follower_names):
            fp = run.follower_poses[:, f, :]
            ax.plot(
                fp[:, 0],
                fp[:, 1],
                color=colours[name],
                **style,
                label=follower_label(name) + (f" ({tag})" if len(runs) > 1 else ""),
                gid=f"path:{name}" if r == 0 else f"path:{name}:{tag}",
                zorder=3 - r,
            )


def dart(heading: float) -> MarkerPath:
    """An arrowhead marker pointing along ``heading`` (rad, from the x axis).

    An equilateral triangle reads the same turned by 120 degrees, so it cannot show a
    heading; this dart (long tip, notched tail) can.
    """
    from matplotlib.path import Path as MarkerPath

    c, s = math.cos(heading), math.sin(heading)
    return MarkerPath(_DART @ np.array([[c, s], [-s, c]]))


def draw_obstacles(ax: Axes, result: SimResult) -> None:
    """Obstacles of the run as grey discs in panel (a)."""
    from matplotlib.patches import Circle

    for x, y, r in result.obstacles:
        ax.add_patch(Circle((x, y), r, **OBSTACLE, zorder=1, gid="obstacle"))


# ---------------------------------------------------------------------------- snapshots
def snapshot_samples(result: SimResult) -> NDArray[np.int_]:
    """The samples shown as formation snapshots: the start, one in between, the end.

    The one in between is where the leader is farthest from both its start and its end
    position (on a circle, the far side), so the three snapshots overlap as little as the
    path allows; a run of fewer than three samples shows each sample once.
    """
    n = len(result.times)
    if n <= 3:
        return np.arange(n, dtype=int)
    xy = np.asarray(result.leader_poses, dtype=float)[:, :2]
    far = np.minimum(np.hypot(*(xy - xy[0]).T), np.hypot(*(xy - xy[-1]).T))
    inner = far[1:-1]
    mid = 1 + int(np.argmax(inner)) if np.ptp(inner) > 1e-9 else (n - 1) // 2
    return np.array([0, mid, n - 1], dtype=int)


def _dart_size(result: SimResult) -> float:
    """Length (m) of a snapshot's dart, within 0.9 of the typical spacing.

    1/18 of the view, and at least twice ``d`` where that is at most a tenth of the view.
    """
    pts = _all_points(result)
    span = float(max(np.ptp(pts[:, 0]), np.ptp(pts[:, 1]), 1e-3))
    d = float(result.limits.get("d", 0.1) or 0.1)
    size = max(span / 18.0, min(2.0 * d, span / 10.0))
    final = np.vstack([result.follower_poses[-1, :, :2], result.leader_poses[-1:, :2]])
    if len(final) >= 2:
        gap = np.linalg.norm(final[:, None, :] - final[None, :, :], axis=-1)
        gap[np.diag_indices(len(final))] = np.inf
        size = min(size, 0.9 * float(np.median(gap.min(axis=1))))
    return max(size, span / 200.0)


def _dart_polygon(pose: NDArray[np.float64], size: float) -> NDArray[np.float64]:
    """The dart of a robot at ``pose``, ``size`` long, in data coordinates."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return (0.5 * size * _DART) @ np.array([[c, s], [-s, c]]) + pose[:2]


def _draw_snapshot(
    ax: Axes, result: SimResult, k: int, colours: dict[str, str], size: float, *, gid: str
) -> None:
    """The formation at sample ``k``: darts for the robots, grey links to their refs."""
    from matplotlib.collections import LineCollection, PolyCollection

    poses = {name: result.follower_poses[k, f] for f, name in enumerate(result.follower_names)}
    poses["leader"] = result.leader_poses[k]
    segments = []
    for link in links_of(result):
        me = poses.get(str(link.get("follower")))
        for ref in link.get("refs", ()):
            other = poses.get(str(ref))
            if me is not None and other is not None:
                segments.append([me[:2], other[:2]])
    ax.add_collection(LineCollection(segments, **LINK, zorder=3.5, gid=f"{gid}:links"))
    names = ["leader", *result.follower_names]
    polys = [_dart_polygon(np.asarray(poses[n], dtype=float), size) for n in names]
    faces = [LEADER, *(colours[n] for n in result.follower_names)]
    ax.add_collection(
        PolyCollection(
            polys, facecolors=faces, edgecolors="#1a1a1a", linewidths=0.7, zorder=4.5, gid=gid
        )
    )


def _label_offset(
    at: NDArray[np.float64], pts: NDArray[np.float64], size: float
) -> NDArray[np.float64]:
    """Where a snapshot's time label goes from the leader's dart at ``at``.

    Outward from the paths' centre, as far as it takes (1.4 to 8 dart sizes) for the label's
    anchor and the next dart size beyond it to keep half a dart size from every path point:
    at a fixed 1.4 sizes a label could sit on a follower's path beside the leader's.
    """
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    away = at - centre
    norm = float(np.hypot(*away))
    outward = away / norm if norm > 1e-9 else np.array([0.0, 1.0])
    for r in np.arange(1.4, 8.0001, 0.3):
        probes = at[None, :] + np.array([r, r + 1.0])[:, None] * size * outward[None, :]
        gap = float(np.min(np.linalg.norm(pts[None, :, :] - probes[:, None, :], axis=-1)))
        if gap >= 0.5 * size:
            return np.asarray(r * size * outward, dtype=float)
    return np.asarray(1.4 * size * outward, dtype=float)


def _label_snapshots(ax: Axes, result: SimResult, samples: NDArray[np.int_], size: float) -> None:
    """Write each snapshot's time beside the leader's dart, outward and clear of the paths."""
    from matplotlib.patheffects import withStroke

    pts = _all_points(result)
    if len(pts) > 4000:  # enough to tell where the paths run
        pts = pts[:: int(np.ceil(len(pts) / 4000))]
    for k in samples:
        at = np.asarray(result.leader_poses[int(k), :2], dtype=float)
        offset = _label_offset(at, pts, size)
        ax.annotate(
            f"t = {fmt(result.times[int(k)])} s",
            xy=tuple(at),
            xytext=tuple(at + offset),
            ha="left" if offset[0] >= 0 else "right",
            va="bottom" if offset[1] >= 0 else "top",
            fontsize=CAPTION,
            color=INK,
            zorder=6,
            gid="snapshot-time",
            path_effects=[withStroke(linewidth=2.2, foreground="white")],
        )
        # Room for the label in the view (twice its offset: the text's own extent).
        ax.update_datalim([tuple(at + 2.0 * offset)])
    ax.autoscale_view()


def _name_at_end(ax: Axes, result: SimResult, colours: dict[str, str], size: float) -> None:
    """Each robot's name beside its final position, in its colour, on a white halo."""
    from matplotlib.patheffects import withStroke

    halo = [withStroke(linewidth=2.2, foreground="white")]
    for f, name in enumerate(result.follower_names):
        x, y, th = (float(v) for v in result.follower_poses[-1, f])
        ax.annotate(
            name,
            xy=(x, y),
            xytext=(x - 0.9 * size * math.sin(th), y + 0.9 * size * math.cos(th)),
            ha="center",
            va="center",
            fontsize=7,
            color=colours[name],
            fontweight="bold",
            zorder=6,
            gid=f"name:{name}",
            path_effects=halo,
        )


# ---------------------------------------------------------------------------- the inset
def _all_points(result: SimResult) -> NDArray[np.float64]:
    """Every centre of the run, the leader's included, as ``(m, 2)``."""
    fp = np.asarray(result.follower_poses, dtype=float)[..., :2].reshape(-1, 2)
    pts = np.vstack([np.asarray(result.leader_poses, dtype=float)[:, :2], fp])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    return pts if len(pts) else np.zeros((1, 2))


def transient_box(result: SimResult) -> tuple[float, float, float, float] | None:
    """The region of the transient, if it deserves an inset: ``(x0, x1, y0, y1)`` or None.

    The transient is every centre (leader and followers) during the first
    :data:`TRANSIENT_SHARE` of the run. It gets an inset when its larger side is less than
    :data:`INSET_SPAN` of the larger side of all the paths, that is when it would fill less
    than a quarter of panel (a)'s width or height.
    """
    t = np.asarray(result.times, dtype=float)
    if len(t) < 3:
        return None
    return _window_box(result, t <= t[0] + TRANSIENT_SHARE * (t[-1] - t[0]))


def passage_box(result: SimResult) -> tuple[tuple[float, float, float, float], int] | None:
    """The region where the robots pass closest to an obstacle, if it deserves an inset.

    The window is :data:`PASSAGE_SHARE` of the run centred on the sample of smallest
    ``min_clearance`` (the few seconds in which the formation squeezes past); the rule is
    that of :func:`transient_box`.

    Returns:
        The region ``(x0, x1, y0, y1)`` and the sample of closest approach, or None (no
        obstacles, no clearance recorded, or a region that is large enough as it is).
    """
    clear = numeric(result.diagnostics.get("min_clearance", ()))
    t = np.asarray(result.times, dtype=float)
    if not result.obstacles or len(t) < 3 or not np.isfinite(clear).any():
        return None
    k = int(np.nanargmin(np.where(np.isfinite(clear), clear, np.nan)))
    half = 0.5 * PASSAGE_SHARE * (t[-1] - t[0])
    box = _window_box(result, np.abs(t - t[k]) <= half)
    return None if box is None else (box, k)


def _window_box(
    result: SimResult, window: NDArray[np.bool_]
) -> tuple[float, float, float, float] | None:
    """The square region around every centre in ``window``, if small against all paths."""
    fp = np.asarray(result.follower_poses, dtype=float)[window][..., :2].reshape(-1, 2)
    pts = np.vstack([np.asarray(result.leader_poses, dtype=float)[window, :2], fp])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    every = _all_points(result)
    whole = float(max(np.ptp(every[:, 0]), np.ptp(every[:, 1])))
    if len(pts) == 0 or whole <= 0:
        return None
    part = float(max(np.ptp(pts[:, 0]), np.ptp(pts[:, 1])))
    if part >= INSET_SPAN * whole:
        return None
    (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
    half = 0.5 * max(part, 0.02 * whole) * 1.15
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    return cx - half, cx + half, cy - half, cy + half


def _inset_corner(
    ax: Axes, result: SimResult, box: tuple[float, float, float, float]
) -> tuple[float, float, float, float]:
    """Where the inset goes, in axes fractions: the largest corner square no path crosses.

    Sizes from 0.48 down to 0.3 of the axes are tried in each corner; failing a clear one,
    the 0.4 square crossed by the fewest points. A corner holding the transient itself is
    never taken.
    """
    pts = _all_points(result)
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    u = (pts[:, 0] - x0) / (x1 - x0)
    v = (pts[:, 1] - y0) / (y1 - y0)
    bu = ((box[0] + box[1]) / 2 - x0) / (x1 - x0)
    bv = ((box[2] + box[3]) / 2 - y0) / (y1 - y0)

    def squares(w: float) -> list[tuple[float, float, float, float]]:
        lo, hi = 0.02, 0.98 - w
        return [(hi, hi, w, w), (lo, hi, w, w), (hi, lo, w, w), (lo, lo, w, w)]

    def crowd(c: tuple[float, float, float, float]) -> float:
        m = 0.02  # keep a little clear of the paths
        inside = (u >= c[0] - m) & (u <= c[0] + c[2] + m) & (v >= c[1] - m) & (v <= c[1] + c[3] + m)
        holds_box = c[0] <= bu <= c[0] + c[2] and c[1] <= bv <= c[1] + c[3]
        return float(np.sum(inside)) + (1e9 if holds_box else 0.0)

    for w in (0.48, 0.42, 0.38, 0.34, 0.3):
        clear = [c for c in squares(w) if crowd(c) == 0]
        if clear:
            return clear[0]
    return min(squares(0.4), key=crowd)


def _draw_inset(
    ax: Axes,
    runs: Sequence[SimResult],
    tags: Sequence[str],
    colours: dict[str, str],
    box: tuple[float, float, float, float],
    k: int,
    label: str,
) -> None:
    """An inset zoomed on ``box``, with the paths and the formation at sample ``k``."""
    main = runs[0]
    ax.apply_aspect()
    inset = ax.inset_axes(_inset_corner(ax, main, box))
    inset.set_gid("inset")
    _draw_lines(inset, runs, tags, colours)
    draw_obstacles(inset, main)
    size = min(0.06 * (box[1] - box[0]), _dart_size(main))
    _draw_snapshot(inset, main, k, colours, size, gid="inset-snapshot")
    inset.set_xlim(box[0], box[1])
    inset.set_ylim(box[2], box[3])
    inset.set_aspect("equal", adjustable="box")
    inset.tick_params(labelsize=7, length=2, pad=1)
    inset.grid(True, alpha=0.3)
    inset.text(
        0.03,
        0.97,
        label,
        transform=inset.transAxes,
        ha="left",
        va="top",
        fontsize=7,
        color=INK,
        bbox={"boxstyle": "square,pad=0.15", "facecolor": "white", "edgecolor": "none"},
        zorder=7,
    )
    ax.indicate_inset_zoom(inset, edgecolor="#777777", alpha=0.8)
