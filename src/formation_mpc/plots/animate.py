"""Animations of a closed-loop run: the robots moving in the plane, as a GIF, MP4 or WebM.

Each frame shows the virtual leader (black triangle) and the followers (coloured
triangles pointing along their headings) at their centres, each follower's hand point (black
dot), the slot where that hand point should be given the *current* poses of the robots it
follows (hollow circle), the trails of the recent past, the obstacles (grey discs), each
follower's safety circle (dashed, radius ``safety_radius / 2``) and a clock.

This module plans the frames and works out the slots; :mod:`formation_mpc.plots.scene`
draws them (matplotlib through an Agg canvas only, never pyplot, so animating works headless
and in threads) and :mod:`formation_mpc.plots.encode` writes them: GIFs with Pillow, MP4s and
WebMs by piping raw frames to ``ffmpeg``; :mod:`formation_mpc.plots.timing` times them.
Either way the file goes to a temporary name in the destination folder and is renamed into
place.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.core.geometry import circle_meet
from formation_mpc.formations.graph import FormationGraph, Link
from formation_mpc.formations.patterns import slot_sides
from formation_mpc.plots.encode import (
    Progress,
    animation_format,
    find_ffmpeg,
    write_gif,
    write_video,
)
from formation_mpc.plots.labels import fmt
from formation_mpc.plots.scene import Scene
from formation_mpc.plots.series import links_of
from formation_mpc.plots.timing import MAX_FRAME_MS, frame_plan, slowest_speedup
from formation_mpc.results.files import atomic_path
from formation_mpc.results.record import SimResult

__all__ = ["Animation", "animate_result", "desired_slots", "frame_indices"]

#: Slowest frame rate (frames per second): a frame is shown for at most ``MAX_FRAME_MS``.
_MIN_FPS = 1000.0 / MAX_FRAME_MS


# ---------------------------------------------------------------------------- public API
def desired_slots(result: SimResult, k: int) -> NDArray[np.float64]:
    """Where each follower's hand point should be at sample ``k``, given the current poses.

    Each follower's slot follows from its link (``result.links``) and the poses at sample
    ``k`` of the robots it refers to (``"leader"`` or another follower):

    * ``l-psi`` with ``desired = [l, psi]``: ``ref_centre + l (cos(theta_ref + psi),
      sin(theta_ref + psi))``;
    * ``l-l`` with refs ``[a, b]`` and ``desired = [l_a, l_b]``: the intersection of the
      circles of radius ``l_a`` about ``a``'s centre and ``l_b`` about ``b``'s centre on the
      side of the line ``a -> b`` its team's controller holds it on (its slot's, see
      :func:`~formation_mpc.formations.patterns.slot_sides`), else the one nearest to the
      follower's current hand point ``centre + d (cos theta, sin theta)`` (the paper's
      l-l model); undefined when the circles do not meet.

    A run without ``links`` (written before links were recorded) gets the links of its
    model: ``l-psi`` (one follower after the leader) or ``l-l`` (``j`` by ``l-psi`` from
    the leader, ``k`` by ``l-l`` from the leader and ``j``).

    Args:
        result: The run.
        k: Sample index (negative counts from the end, as in numpy).

    Returns:
        ``(n_followers, 2)`` slot positions, in the order of ``result.follower_names``;
        rows of NaN where a slot is undefined (the circles do not meet, an unknown link
        kind or reference, a follower without a link).
    """
    n = len(result.follower_names)
    slots = np.full((n, 2), np.nan)
    if n == 0:
        return slots
    follower = np.asarray(result.follower_poses, dtype=float)[k]
    leader = np.asarray(result.leader_poses, dtype=float)[k]
    d = float(result.limits.get("d", 0.0) or 0.0)
    index = {name: i for i, name in enumerate(result.follower_names)}
    poses = {name: follower[i] for name, i in index.items()}
    poses.setdefault("leader", leader)
    hands = follower[:, :2] + d * np.column_stack([np.cos(follower[:, 2]), np.sin(follower[:, 2])])
    sides = _held_sides(result, d)
    for link in links_of(result):
        f = index.get(str(link.get("follower")))
        ref_names = [str(r) for r in link.get("refs", ())]
        refs = [poses[r] for r in ref_names if r in poses]
        desired = [float(v) for v in link.get("desired", ())]
        if f is None or len(refs) < len(ref_names):
            continue
        kind = link.get("kind")
        if kind == "l-psi" and len(refs) >= 1 and len(desired) >= 2:
            ref = refs[0]
            ang = ref[2] + desired[1]
            slots[f] = ref[:2] + desired[0] * np.array([math.cos(ang), math.sin(ang)])
        elif kind == "l-l" and len(refs) >= 2 and len(desired) >= 2:
            side = sides.get(str(link.get("follower")), 0)
            slots[f] = _circle_meet(
                refs[0][:2], desired[0], refs[1][:2], desired[1], hands[f], side
            )
    return slots


def _held_sides(result: SimResult, d: float) -> dict[str, int]:
    """A team's l-l followers and the side of their refs' line each holds (see ``slot_sides``)."""
    if result.model != "team":
        return {}
    try:
        graph = FormationGraph(
            tuple(
                Link(
                    str(lk["follower"]),
                    tuple(str(r) for r in lk["refs"]),
                    str(lk["kind"]),
                    tuple(float(v) for v in lk["desired"]),
                )
                for lk in links_of(result)
            )
        )
        return slot_sides(graph, d)
    except (ConfigurationError, KeyError, TypeError, ValueError):  # links it cannot read
        return {}


def frame_indices(
    n_samples: int,
    step: float,
    *,
    fps: float = 10,
    speedup: float | None = None,
    max_frames: int = 400,
) -> tuple[NDArray[np.int_], int]:
    """The samples drawn as frames of a video, and the stride between them.

    Without ``speedup`` the stride is the smallest that keeps the animation within
    ``max_frames`` frames; with it, ``speedup / (fps * step)`` samples (rounded, at least
    1), enlarged if needed to keep within ``max_frames``. The last sample is always drawn,
    so the final frame shows where the run ended. See
    :func:`~formation_mpc.plots.timing.frame_plan` for the timing (and GIFs).

    Returns:
        ``(indices, stride)``: increasing sample indices from 0 to ``n_samples - 1``.
    """
    plan = frame_plan(n_samples, step, fps=fps, speedup=speedup, max_frames=max_frames, gif=False)
    return plan.indices, plan.stride


@dataclass(frozen=True)
class Animation:
    """What :func:`animate_result` wrote.

    Attributes:
        path: The file written.
        format: ``"gif"``, ``"mp4"`` or ``"webm"``.
        frames: Number of distinct frames.
        fps: Frames per second achieved.
        speed: Playback speed achieved, relative to real time (the one asked for, when
            ``speedup`` was given and the format's timing allows it).
    """

    path: Path
    format: str
    frames: int
    fps: float
    speed: float


def animate_result(
    result: SimResult,
    path: str | Path,
    *,
    fps: float = 10,
    speedup: float | None = None,
    trail: float | None = None,
    dpi: int = 100,
    max_frames: int = 400,
    progress: Progress | None = None,
) -> Animation:
    """Write an animation of a run as a GIF, an MP4 or a WebM, by the extension of ``path``.

    The run is subsampled to at most ``max_frames`` frames (see
    :func:`~formation_mpc.plots.timing.frame_plan`); with ``speedup`` the frame rate is set
    so the animation plays at that speed (for a GIF, whose frames last whole hundredths of
    a second, the stride is chosen so it does exactly when it can; the speed achieved is
    returned either way). The clock in the corner tells the run time of the frame, how much
    run time each frame covers and the playback speed. The last frame is held for a
    second. The view is fixed: it covers every pose of the run, every slot and every
    obstacle, with a margin, at equal scale on both axes. Robots are drawn about their real
    size (``2 d`` long, at least 0.15 m); in a view much wider than the team they are
    enlarged to 1/50 of the view, but never beyond 0.8 of the typical distance between
    neighbours.

    Args:
        result: The run to animate (for example from
            :func:`formation_mpc.results.files.load_result`).
        path: Destination file: ``.gif``; ``.mp4`` or ``.webm`` (need ``ffmpeg`` on the
            ``PATH``).
        fps: Frames per second wanted (without ``speedup``, the rate played; GIFs round
            frame times to hundredths of a second); at least 0.1, as no frame is shown for
            longer than 10 s (:data:`~formation_mpc.plots.timing.MAX_FRAME_MS`).
        speedup: Playback speed relative to real time (``4`` plays a 40 s run in 10 s);
            by default the whole run is spread over up to ``max_frames`` frames at ``fps``.
            At least :func:`~formation_mpc.plots.timing.slowest_speedup` of the run, for
            the same 10 s bound.
        trail: Seconds of past path drawn behind each robot, fading with age; ``None``
            draws the whole path so far (its oldest part faintest), ``0`` none.
        dpi: Resolution; the picture is 8 inches wide (800 pixels at the default).
        max_frames: Most frames to draw (at least 2).
        progress: Called as ``progress(done, total)`` after each frame is drawn, for a
            progress bar.

    Returns:
        The file written, its format, frame count, and the frame rate and speed achieved.

    Raises:
        ConfigurationError: If ``fps``, ``speedup``, ``trail``, ``dpi`` or ``max_frames`` is
            out of range (its ``field`` names which), the extension of ``path`` is not
            ``.gif``, ``.mp4`` or ``.webm`` (``out``), or the run has no samples; nothing is
            written.
        RuntimeError: If an MP4 or WebM is asked for and ``ffmpeg`` is not installed, or
            ffmpeg fails.
    """
    _check_options(fps=fps, speedup=speedup, trail=trail, dpi=dpi, max_frames=max_frames)
    dest = Path(path)
    kind = animation_format(dest)
    n_samples = len(result.times)
    if n_samples == 0:
        raise ConfigurationError("result", f"run {result.name!r} has no samples to animate")
    ffmpeg = find_ffmpeg(dest) if kind != "gif" else None

    step = float(result.step) if result.step > 0 else _median_step(result.times)
    if speedup is not None and n_samples > 1:
        _check_speedup(speedup, n_samples, step, max_frames)
    plan = frame_plan(
        n_samples, step, fps=fps, speedup=speedup, max_frames=max_frames, gif=kind == "gif"
    )
    slots = np.stack([desired_slots(result, k) for k in range(n_samples)])
    scene = Scene(result, slots, trail=trail, dpi=dpi)
    scene.clock_suffix = _clock_suffix(plan.stride * step, plan.speed)
    try:
        with atomic_path(dest, suffix=f".{kind}") as tmp:
            if ffmpeg is not None:
                write_video(
                    _counted(scene, plan.indices, progress),
                    tmp,
                    ffmpeg=ffmpeg,
                    fps=plan.fps,
                    size=scene.size,
                    kind=kind,
                )
            else:
                write_gif(
                    scene.render, plan.indices, tmp, frame_ms=plan.frame_ms, progress=progress
                )
    finally:
        scene.close()
    return Animation(dest, kind, len(plan.indices), plan.fps, plan.speed)


def _counted(
    scene: Scene, indices: NDArray[np.int_], progress: Progress | None
) -> Iterator[NDArray[np.uint8]]:
    """The frames at ``indices``, reporting each to ``progress`` once drawn."""
    for n, k in enumerate(indices):
        frame = scene.render(int(k))
        if progress is not None:
            progress(n + 1, len(indices))
        yield frame


def _check_options(
    *, fps: float, speedup: float | None, trail: float | None, dpi: int, max_frames: int
) -> None:
    """Refuse options out of range, naming the option."""
    if not (fps >= _MIN_FPS and math.isfinite(fps)):
        raise ConfigurationError(
            "fps",
            f"must be a number of at least {_MIN_FPS:g} (a frame is shown for at most "
            f"{MAX_FRAME_MS / 1000:g} s), got {fps!r}",
        )
    if speedup is not None and not (speedup > 0 and math.isfinite(speedup)):
        raise ConfigurationError("speedup", f"must be a positive number, got {speedup!r}")
    if trail is not None and not trail >= 0:
        raise ConfigurationError(
            "trail", f"must be >= 0 s (or None for the whole path), got {trail!r}"
        )
    if dpi < 10:
        raise ConfigurationError("dpi", f"must be at least 10, got {dpi!r}")
    if max_frames < 2:
        raise ConfigurationError("max_frames", f"must be at least 2, got {max_frames!r}")


def _check_speedup(speedup: float, n_samples: int, step: float, max_frames: int) -> None:
    """Refuse a speedup so slow that a frame would be shown longer than :data:`MAX_FRAME_MS`."""
    slowest = slowest_speedup(n_samples, step, max_frames=max_frames)
    if speedup >= slowest * (1 - 1e-9):  # the rounded bound the message shows is allowed
        return
    covered = slowest * MAX_FRAME_MS / 1000.0  # run time of a frame at the smallest stride
    shown = covered / speedup
    raise ConfigurationError(
        "speedup",
        f"{speedup!r} would show a frame for {fmt(shown)} s, longer than the "
        f"{MAX_FRAME_MS / 1000:g} s allowed (a frame covers at least {fmt(covered)} s of this "
        f"run); allowed: {_round_up(slowest)} <= speedup < inf",
    )


def _round_up(x: float) -> str:
    """``x`` to three significant digits, rounded up (so the number shown is allowed)."""
    unit = 10.0 ** (math.floor(math.log10(x)) - 2)
    return f"{math.ceil(x / unit * (1 - 1e-12)) * unit:.3g}"


# ---------------------------------------------------------------------------- geometry
def _circle_meet(
    a: NDArray[np.float64],
    ra: float,
    b: NDArray[np.float64],
    rb: float,
    near: NDArray[np.float64],
    side: int = 0,
) -> NDArray[np.float64]:
    """The meeting point of circles ``(a, ra)`` and ``(b, rb)`` on ``side``, or nearest ``near``.

    NaN where they do not meet.
    """
    meet = circle_meet(a, b, ra, rb)
    if meet is None:
        return np.full(2, np.nan)
    p1, p2 = meet
    if side:  # the side of the line a -> b the follower holds: +1 left (p1), -1 right
        return p1 if side > 0 else p2
    near = np.asarray(near, dtype=float)
    return p1 if np.hypot(*(p1 - near)) <= np.hypot(*(p2 - near)) else p2


def _median_step(times: NDArray[np.float64]) -> float:
    """The typical time between samples (1 s when there is none to measure)."""
    dt = np.diff(np.asarray(times, dtype=float))
    dt = dt[np.isfinite(dt) & (dt > 0)]
    return float(np.median(dt)) if dt.size else 1.0


def _clock_suffix(per_frame: float, speed: float) -> str:
    """The clock's second line: run time per frame, and the playback speed."""
    return f"{fmt(per_frame)} s of run per frame\n×{fmt(speed)} real time"
