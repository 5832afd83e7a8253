"""The virtual leader's interface: a path in time with its heading and inputs.

A leader is a smooth planar path ``p(t) = (x(t), y(t))``. Its heading, speed and turn rate
follow from the analytic derivatives (MODEL_NOTES, issue 2)::

    theta = atan2(y', x'),  v = |p'|,  w = (x' y'' - y' x'') / v^2
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Leader", "LeaderState", "LeaderTrack"]


@dataclass(frozen=True)
class LeaderState:
    """The leader at one instant: pose ``(x, y, theta)`` and input ``(v, w)``."""

    t: float
    x: float
    y: float
    theta: float
    v: float
    w: float

    @property
    def pose(self) -> NDArray[np.float64]:
        """``[x, y, theta]``."""
        return np.array([self.x, self.y, self.theta])

    @property
    def input(self) -> NDArray[np.float64]:
        """``[v, w]``."""
        return np.array([self.v, self.w])


def _unwrap(angles: NDArray[np.float64]) -> NDArray[np.float64]:
    """``numpy.unwrap`` of a 1-D array of angles (period ``2 pi``), with less overhead.

    Returns ``angles`` itself when no jump reaches ``pi`` (the usual case over a horizon).
    """
    if angles.shape[0] < 2:
        return angles
    jumps = angles[1:] - angles[:-1]
    if np.abs(jumps).max() < np.pi:  # nothing to unwrap (numpy would add zeros)
        return angles
    wrapped = np.mod(jumps + np.pi, 2.0 * np.pi) - np.pi
    wrapped[(wrapped == -np.pi) & (jumps > 0)] = np.pi
    correction = wrapped - jumps
    correction[np.abs(jumps) < np.pi] = 0.0
    out = angles.copy()
    out[1:] += np.cumsum(correction)
    return out


@dataclass(frozen=True)
class LeaderTrack:
    """The leader sampled at several instants.

    Attributes:
        times: Sample times, shape ``(n,)``.
        poses: ``(n, 3)`` rows ``[x, y, theta]``; ``theta`` is unwrapped along the samples.
        inputs: ``(n, 2)`` rows ``[v, w]``.
    """

    times: NDArray[np.float64]
    poses: NDArray[np.float64]
    inputs: NDArray[np.float64]


class Leader(ABC):
    """A virtual leader: a path given as a function of time.

    Subclasses implement :meth:`derivatives`; everything else follows from it.
    """

    @abstractmethod
    def derivatives(
        self, t: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Position, velocity and acceleration at times ``t`` (each ``(n, 2)``)."""

    def sample(self, times: ArrayLike) -> LeaderTrack:
        """Poses and inputs at the given times (heading unwrapped along ``times``)."""
        t = np.atleast_1d(np.asarray(times, dtype=float))
        if t.size == 0:
            return LeaderTrack(times=t, poses=np.empty((0, 3)), inputs=np.empty((0, 2)))
        p, dp, ddp = self.derivatives(t)
        dx, dy = dp[:, 0], dp[:, 1]
        speed2 = dx * dx + dy * dy
        inputs = np.empty((t.shape[0], 2))
        np.sqrt(speed2, out=inputs[:, 0])
        moving = speed2 > 0
        if speed2.min() > 0:
            inputs[:, 1] = (dx * ddp[:, 1] - dy * ddp[:, 0]) / speed2
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                inputs[:, 1] = np.where(moving, (dx * ddp[:, 1] - dy * ddp[:, 0]) / speed2, 0.0)
        poses = np.empty((t.shape[0], 3))
        poses[:, :2] = p
        poses[:, 2] = _unwrap(np.arctan2(dy, dx))
        return LeaderTrack(times=t, poses=poses, inputs=inputs)

    def state(self, t: float) -> LeaderState:
        """The leader at time ``t``."""
        tr = self.sample([t])
        x, y, th = tr.poses[0]
        v, w = tr.inputs[0]
        return LeaderState(float(t), float(x), float(y), float(th), float(v), float(w))

    def min_speed(self, t0: float, t1: float, n: int = 2001) -> float:
        """Smallest speed on ``[t0, t1]`` over ``n`` evenly spaced samples."""
        return float(np.min(self.sample(np.linspace(t0, t1, n)).inputs[:, 0]))
