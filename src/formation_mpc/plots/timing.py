"""Which samples of a run become frames, and how long each frame is shown.

A video (MP4, WebM) can play at any frame rate, so the speed asked for is met exactly by
choosing the stride between drawn samples and then the frame rate. A GIF stores each frame's
duration in hundredths of a second, and browsers show anything under 20 ms at 100 ms, so a
GIF's frame lasts a multiple of 10 ms of at least :data:`GIF_MIN_MS`; the stride is then
chosen among those that make ``stride * step / duration`` the requested speed, exactly when
one does (a 0.2 s step at 1x: every sample for 200 ms), else as near as the 10 ms grid
allows. Either way the plan says the speed and frame rate achieved, for the clock and the
command line to report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["GIF_MIN_MS", "MAX_FRAME_MS", "FramePlan", "frame_plan", "slowest_speedup"]

#: Shortest GIF frame (ms) that viewers show as stored.
GIF_MIN_MS = 20
#: Longest a frame is shown (ms): 10 s, a slide show rather than an animation already (a
#: GIF holds at most 655.35 s per frame, and Pillow fails beyond).
MAX_FRAME_MS = 10_000

#: How many strides beyond the natural one a GIF plan tries, looking for an exact speed.
_STRIDE_SEARCH = 12


@dataclass(frozen=True)
class FramePlan:
    """The frames of an animation and their timing.

    Attributes:
        indices: Increasing sample indices from 0 to the last sample, one per frame.
        stride: Samples between consecutive frames (the last gap may be shorter).
        fps: Frames per second achieved.
        speed: Playback speed achieved, relative to real time.
        frame_ms: Duration of a frame (ms); a multiple of 10 for GIFs.
    """

    indices: NDArray[np.int_]
    stride: int
    fps: float
    speed: float
    frame_ms: float


def _indices(n_samples: int, stride: int) -> NDArray[np.int_]:
    last = n_samples - 1
    idx = np.arange(0, last + 1, stride)
    if idx[-1] != last:
        idx = np.append(idx, last)
    return idx


def frame_plan(
    n_samples: int,
    step: float,
    *,
    fps: float = 10,
    speedup: float | None = None,
    max_frames: int = 400,
    gif: bool = True,
) -> FramePlan:
    """Plan the frames of an animation.

    Without ``speedup`` the stride is the smallest that keeps within ``max_frames`` and the
    frames play at ``fps`` (for a GIF, as near as its 10 ms grid allows); the speed follows.
    With it, the stride starts at ``speedup / (fps * step)`` (rounded, at least 1, enlarged
    to keep within ``max_frames``) and the frame rate is set so the speed is the one asked
    for: exactly for a video, and for a GIF as near as whole hundredths of a second allow.

    Args:
        n_samples: Number of samples of the run (``K + 1``).
        step: Time between samples (s).
        fps: Wanted frames per second.
        speedup: Wanted playback speed relative to real time.
        max_frames: Most frames to draw (at least 2).
        gif: Plan for a GIF (frame durations in multiples of 10 ms) rather than a video.

    Returns:
        The plan; the last sample is always a frame.
    """
    if n_samples <= 1:
        return FramePlan(np.zeros(max(n_samples, 0), dtype=int), 1, fps, 0.0, 1000.0 / fps)
    least = _least_stride(n_samples, max_frames)
    if speedup is None:
        stride = least
        ms = _gif_ms(1000.0 / fps) if gif else 1000.0 / fps
    else:
        natural = max(least, round(speedup / (fps * step)) or 1)
        stride, ms = _gif_timing(natural, step, speedup, fps) if gif else (natural, 0.0)
        if not gif:
            ms = 1000.0 * stride * step / speedup
    speed = stride * step * 1000.0 / ms
    return FramePlan(_indices(n_samples, stride), stride, 1000.0 / ms, speed, ms)


def _least_stride(n_samples: int, max_frames: int) -> int:
    """The smallest stride that keeps ``n_samples`` within ``max_frames`` frames."""
    return max(1, math.ceil((n_samples - 1) / (max_frames - 1)))


def slowest_speedup(n_samples: int, step: float, *, max_frames: int = 400) -> float:
    """The smallest ``speedup`` :func:`frame_plan` accepts for a run: frames of at most 10 s.

    A frame covers at least the stride that keeps the run within ``max_frames`` frames
    (``stride * step`` of run time); played at ``speedup``, it is shown for
    ``stride * step / speedup``, which must not exceed :data:`MAX_FRAME_MS`.

    Args:
        n_samples: Number of samples of the run (``K + 1``, at least 2).
        step: Time between samples (s).
        max_frames: Most frames to draw (at least 2).
    """
    return _least_stride(n_samples, max_frames) * step * 1000.0 / MAX_FRAME_MS


def _gif_ms(ms: float) -> float:
    """A GIF frame duration: ``ms`` on the 10 ms grid, at least :data:`GIF_MIN_MS`."""
    return float(max(GIF_MIN_MS, round(ms / 10.0) * 10))


def _gif_timing(natural: int, step: float, speedup: float, fps: float) -> tuple[int, float]:
    """The stride (from ``natural`` up) and GIF frame duration nearest the wanted speed.

    Ties go to the frame rate nearest ``fps``, then to the smaller stride. Strides whose
    frames would last beyond :data:`MAX_FRAME_MS` are not tried (but for the natural one).
    """
    best: tuple[float, float, int, float] | None = None
    for stride in range(natural, natural + _STRIDE_SEARCH):
        ms = _gif_ms(1000.0 * stride * step / speedup)
        if best is not None and ms > MAX_FRAME_MS:
            break  # longer strides last longer still
        error = abs(stride * step * 1000.0 / ms / speedup - 1.0)
        key = (round(error, 9), abs(math.log(ms * fps / 1000.0)), stride, ms)
        if best is None or key < best:
            best = key
    assert best is not None
    return best[2], best[3]
