"""What the followers of one synchronous team step share, computed once for all of them.

Within a step every follower needs, of the robots it follows or keeps clear of, their
predicted poses along their published plans, and, for the safety filter, the others'
centres over the step. Those depend on the robot predicted, not on who asks: a
:class:`SharedStep` computes them for all robots at once (NumPy over robots, one
:func:`~formation_mpc.core.robot.arc_step` per half interval) and hands each follower its
rows. The arithmetic is the per-robot one, element for element, so the numbers are the
same to the last bit.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from formation_mpc.control.safety import SafetyFilter
from formation_mpc.core.robot import arc_step
from formation_mpc.leaders.base import LeaderTrack

__all__ = ["SharedStep", "nearest_rows", "nearest_rows_of_many", "plan_tracks"]


def plan_tracks(
    poses: NDArray[np.float64], plans: NDArray[np.float64], dt: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Robots' predicted poses and inputs at the quadrature instants of their plans.

    Args:
        poses: Their current poses ``(m, 3)``.
        plans: Their piecewise-constant inputs ``(m, N, 2)``.
        dt: Interval length (s).

    Returns:
        Poses ``(2N + 1, m, 3)`` and inputs ``(2N + 1, m, 2)`` at ``k dt / 2`` from now;
        the input at the last instant is the last interval's.
    """
    m, N = plans.shape[0], plans.shape[1]
    out_p = np.empty((2 * N + 1, m, 3))
    out_u = np.empty((2 * N + 1, m, 2))
    p = np.asarray(poses, dtype=float).reshape(m, 3)
    out_p[0] = p
    for n in range(N):
        u = plans[:, n]
        out_p[2 * n + 1] = arc_step(p, u, dt / 2)
        p = arc_step(p, u, dt)
        out_p[2 * n + 2] = p
        out_u[2 * n] = u
        out_u[2 * n + 1] = u
    out_u[2 * N] = plans[:, -1]
    return out_p, out_u


def nearest_rows(dist: NDArray[np.float64], k: int) -> NDArray[np.intp]:
    """Positions of the ``k`` smallest of ``dist``, nearest first, ties in their order.

    The first ``k`` of a stable ``argsort``, without sorting all of a long row.
    """
    if len(dist) > 4 * k:
        kth = np.partition(dist, k - 1)[k - 1]
        if np.isfinite(kth):
            cand = np.nonzero(dist <= kth)[0]
            return cand[np.argsort(dist[cand], kind="stable")[:k]]
    return np.argsort(dist, kind="stable")[:k]


def nearest_rows_of_many(
    dist: NDArray[np.float64], valid: NDArray[np.bool_], k: int
) -> list[NDArray[np.intp]]:
    """:func:`nearest_rows` of many rows at once, each among its own candidates.

    Row ``i``'s answer is ``c[nearest_rows(dist[i, c], k)]`` with ``c`` the positions where
    ``valid[i]`` holds, to the last index: the ``k`` smallest valid entries, nearest first,
    ties in their order. Rows with a non-finite valid entry, fewer than ``k`` candidates or a
    tie at the ``k``-th smallest are answered one by one.

    Args:
        dist: Distances ``(m, c)``.
        valid: Which entries are candidates ``(m, c)``.
        k: How many of each row (at least 1).
    """
    m, c = dist.shape
    out: list[NDArray[np.intp] | None] = [None] * m
    counts = valid.sum(axis=1)
    ok = (counts >= k) & ~(valid & ~np.isfinite(dist)).any(axis=1)
    if k < c and ok.any():
        rows = np.nonzero(ok)[0]
        key = np.where(valid, dist, np.inf)
        if len(rows) < m:
            key = key[rows]
        part = np.sort(np.argpartition(key, k - 1, axis=1)[:, :k], axis=1)
        vals = np.take_along_axis(key, part, axis=1)
        unique = (key <= vals.max(axis=1)[:, None]).sum(axis=1) == k  # no tie at the k-th
        order = np.argsort(vals, axis=1, kind="stable")
        best = np.take_along_axis(part, order, axis=1)
        for j, i in enumerate(rows.tolist()):
            if unique[j]:
                out[i] = best[j]
    for i in range(m):
        if out[i] is None:
            cand = np.nonzero(valid[i])[0]
            out[i] = cand[nearest_rows(dist[i, cand], k)]
    return [np.asarray(r, dtype=np.intp) for r in out]


class SharedStep:
    """The numbers of one team step that every follower reads: tracks, distances, arcs.

    Each is computed on first use, for all robots at once.

    Args:
        t: Current time (s).
        poses: Measured poses of every follower ``(n, 3)``, rows in ``names`` order.
        plans: Published plans ``(N, 2)`` by name (a robot without one has no track, and
            is held at its measured pose by the safety filter).
        names: The followers, in row order.
        dt: Interval length of the plans (s).
    """

    def __init__(
        self,
        t: float,
        poses: NDArray[np.float64],
        plans: Mapping[str, NDArray[np.float64]],
        names: Sequence[str],
        dt: float,
    ) -> None:
        self.t = t
        self.poses = poses
        self.plans = plans
        self.names = names
        self.dt = dt
        self._rows: dict[str, int] = {}
        self._track_poses: NDArray[np.float64] | None = None
        self._track_inputs: NDArray[np.float64] | None = None
        self._times: NDArray[np.float64] | None = None
        self._dist: dict[int, NDArray[np.float64]] = {}
        self._arcs: NDArray[np.float64] | None = None
        self._block: tuple[tuple[int, ...], NDArray[np.float64]] | None = None

    def _build_tracks(self) -> None:
        """Every published plan's track, in one pass over the intervals."""
        have = [(j, n) for j, n in enumerate(self.names) if n in self.plans]
        rows = [j for j, _ in have]
        plans = [np.asarray(self.plans[n], dtype=float) for _, n in have]
        N = plans[0].shape[0] if plans else 0
        stacked = np.stack(plans) if plans else np.zeros((0, N, 2))
        self._track_poses, self._track_inputs = plan_tracks(self.poses[rows], stacked, self.dt)
        self._rows = {n: k for k, (_, n) in enumerate(have)}
        self._times = self.t + np.arange(2 * N + 1) * self.dt / 2

    def track(self, name: str) -> LeaderTrack:
        """``name``'s predicted poses and inputs along its published plan.

        Raises:
            KeyError: ``name`` published no plan here.
        """
        if self._track_poses is None:
            self._build_tracks()
        assert self._track_poses is not None and self._track_inputs is not None
        assert self._times is not None
        k = self._rows[name]
        return LeaderTrack(
            times=self._times, poses=self._track_poses[:, k], inputs=self._track_inputs[:, k]
        )

    def centres(self, names: Sequence[str]) -> NDArray[np.float64]:
        """Predicted centres of these robots along their tracks, ``(2N + 1, m, 2)``."""
        if self._track_poses is None:
            self._build_tracks()
        assert self._track_poses is not None
        return self._track_poses[:, [self._rows[n] for n in names], :2]

    def distances(self, row: int) -> NDArray[np.float64]:
        """Centre distances from the robot in ``row`` to every robot, ``(n,)``."""
        d = self._dist.get(row)
        if d is None:
            self.measure([row])
            d = self._dist[row]
        return d

    def measure(self, rows: Sequence[int]) -> None:
        """Compute :meth:`distances` of these rows at once (those not computed yet)."""
        todo = [r for r in rows if r not in self._dist]
        if not todo:
            return
        p, q = self.poses, self.poses[todo]
        block = np.hypot(p[None, :, 0] - q[:, None, 0], p[None, :, 1] - q[:, None, 1])
        self._dist.update(zip(todo, block, strict=True))
        self._block = (tuple(todo), block)

    def distance_rows(self, rows: Sequence[int]) -> NDArray[np.float64]:
        """:meth:`distances` of these rows, as one array ``(len(rows), n)`` (do not modify).

        The array :meth:`measure` computed when it computed just these rows, else a copy.
        """
        key = tuple(rows)
        if self._block is not None and self._block[0] == key:
            return self._block[1]
        self.measure(rows)
        n = len(self.poses)
        return np.array([self._dist[r] for r in key]).reshape(len(key), n)

    def arcs(self, sf: SafetyFilter) -> NDArray[np.float64]:
        """Every robot's centres over the step, ``(S + 1, n, 2)`` (:meth:`SafetyFilter.predict`).

        Along the first interval of its published plan; held where none arrived.
        """
        if self._arcs is None:
            held = np.zeros(2)
            first = np.array(
                [self.plans[n][0] if n in self.plans else held for n in self.names]
            ).reshape(-1, 2)
            self._arcs = sf.predict(self.poses, first)
        return self._arcs
