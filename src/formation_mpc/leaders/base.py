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
        p, dp, ddp = self.derivatives(t)
        speed2 = dp[:, 0] ** 2 + dp[:, 1] ** 2
        v = np.sqrt(speed2)
        with np.errstate(divide="ignore", invalid="ignore"):
            w = np.where(speed2 > 0, (dp[:, 0] * ddp[:, 1] - dp[:, 1] * ddp[:, 0]) / speed2, 0.0)
        theta = np.unwrap(np.arctan2(dp[:, 1], dp[:, 0]))
        poses = np.column_stack([p[:, 0], p[:, 1], theta])
        return LeaderTrack(times=t, poses=poses, inputs=np.column_stack([v, w]))

    def state(self, t: float) -> LeaderState:
        """The leader at time ``t``."""
        tr = self.sample([t])
        x, y, th = tr.poses[0]
        v, w = tr.inputs[0]
        return LeaderState(float(t), float(x), float(y), float(th), float(v), float(w))

    def min_speed(self, t0: float, t1: float, n: int = 2001) -> float:
        """Smallest speed on ``[t0, t1]`` over ``n`` evenly spaced samples."""
        return float(np.min(self.sample(np.linspace(t0, t1, n)).inputs[:, 0]))
