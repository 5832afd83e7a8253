"""A last check on each command: keep the safety radius over the next step, if at all possible.

The MPC keeps robots apart with soft terms in its cost, which give way where they compete
with a link. :class:`SafetyFilter` is applied to the first command of each follower's plan,
after the solve, and acts only when that command is predicted to bring the robot within the
radius (plus :attr:`SafetyFilter.margin`) of another robot, or of an obstacle, during the
step; otherwise the command passes unchanged, bit for bit.

**What it predicts.** The robot's own centre along the exact arc of a candidate command,
sampled at :attr:`SafetyFilter.samples` instants inside the step and at its end. Every
other robot within reach (see :meth:`SafetyFilter.reach`) along the exact arc of the first
interval of its published plan (a robot that has published nothing yet: its measured pose,
held). The virtual leader is not a robot and is not avoided.

**What is kept.** Centre to centre at least ``safety_radius`` from every other robot, and
centre to edge at least ``safety_radius / 2`` from every obstacle (a robot is taken as a
disc of half the radius), at every sample, with :attr:`SafetyFilter.margin` to spare. Against
another robot the distance at sample ``s`` is taken to the nearest of that robot's predicted
positions up to ``s``: the command stays safe whether the other robot drives its announced
first interval, stops dead at any instant of the step, or turns on the spot.

**The projection.** When the command is not safe, the filter takes the safe command nearest
to it (distance weighted per input, each scaled by its range) among a grid of the input box
(which holds ``v = 0``) and the points between the nearest safe grid command and the MPC's
command. When no candidate is safe against the announced paths (robots that start inside
the radius, a robot that another one drives into, a jam of several robots), the others'
paths are not what they will drive (their own filters hold them back), so the filter keeps
clear of where they are now instead: the nearest command that comes no closer to any of them
than it is now, and no closer than the radius plus the margin plus one step at ``v_max``
(room for the other to approach as far), and no closer to an obstacle's edge than it is
now (or than the margin). Stopping always qualifies (a robot's centre does not move when it
turns on the spot). A step whose command is predicted to break the distance against the
announced paths is reported as a breach (:attr:`SafetyOutcome.breach`, with that distance
and whom it concerns).

**The guarantee, and its assumptions.** Over one step, and up to the sampling (between two
samples the distance can dip below the sampled one by at most ``(v_rel h)^2 / (2 r)``, with
``v_rel`` at most ``2 v_max`` and ``h`` the sample spacing: 1 mm for the shipped robots,
which the margin covers): if no breach is reported, the robot's centre keeps the radius from
every other robot that drives its published first interval or stops or turns in place, and
from every obstacle. Not covered: a robot whose command this step departs from its
published plan otherwise (it re-planned, or its own filter turned it away while moving),
measurement noise, and delays between the measurement and the command (the filter plans
from the measured poses, for the step that follows at once). Every robot filters against
every other (not only against those ahead of it in the formation's order, as the soft terms
of ``avoidance_order: priority`` do): the check is cheap, and a pair is kept apart by both.
The returned command is always within the robot's limits.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.core.robot import RobotSpec

__all__ = ["SafetyFilter", "SafetyOutcome"]


def _arc_points(
    poses: NDArray[np.float64], commands: NDArray[np.float64], times: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Centres ``(len(times), m, 2)`` of robots at ``poses`` holding ``commands`` ``(m, 2)``.

    The exact arc of :func:`~formation_mpc.core.robot.arc_step` (chord ``v t sin(a) / a``
    along the mid-arc heading, ``a = w t / 2``), for all times at once.
    """
    t = times[:, None]
    half = 0.5 * commands[None, :, 1] * t
    chord = commands[None, :, 0] * t * np.sinc(half / np.pi)
    mid = poses[None, :, 2] + half
    return np.stack(
        [poses[None, :, 0] + chord * np.cos(mid), poses[None, :, 1] + chord * np.sin(mid)],
        axis=-1,
    )


@dataclass(frozen=True)
class SafetyOutcome:
    """What the filter did to one robot's command at one step (only where it acted).

    Attributes:
        command: The command sent, ``(2,)``, within the robot's limits.
        requested: The MPC's command, ``(2,)``.
        distance: Smallest predicted distance over the step of the command sent: centre to
            centre for a robot, centre to edge for an obstacle (m).
        closest: Whom ``distance`` concerns: another robot's name, or ``obstacle <i>``
            (0-based, in the scenario's order).
        required: The distance that had to be kept from ``closest`` (m).
        breach: Whether the command sent is predicted to come closer than ``required`` to
            ``closest`` (against the announced paths): the radius may be broken.
    """

    command: NDArray[np.float64]
    requested: NDArray[np.float64]
    distance: float
    closest: str
    required: float
    breach: bool

    def describe(self, robot: str) -> str:
        """One line for a log or a table: ``f3~f5 0.226 m (keep 0.300 m)``."""
        return f"{robot}~{self.closest} {self.distance:.3f} m (keep {self.required:.3f} m)"


@dataclass(frozen=True)
class SafetyFilter:
    """Projects a command onto the commands that keep clear over the next step.

    Args:
        robot: Limits of the robots (all alike).
        safety_radius: Smallest distance between two robots' centres (m), >= 0; obstacles
            are kept ``safety_radius / 2`` from a robot's centre.
        step: Length of the step the command is held (s), > 0.
        obstacles: Circular obstacles ``(m, 3)`` as ``x, y, radius``.
        margin: Distance (m) kept beyond those, >= 0; the filter acts only when the
            command would come closer than the required distance plus this.
        samples: Instants per step at which the arcs are compared (evenly spaced, the last
            at the step's end), >= 1.
        grid: Levels of ``v`` and of ``w`` of the candidate grid (each >= 2).
        weights: Weights of ``v`` and ``w`` in the distance to the MPC's command (each
            change scaled by its input's range).

    Raises:
        ConfigurationError: On a value out of range, naming it.
    """

    robot: RobotSpec
    safety_radius: float
    step: float
    obstacles: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    margin: float = 0.02
    samples: int = 8
    grid: tuple[int, int] = (9, 17)
    weights: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        """Check the values and fix the obstacles' shape."""
        checks = (
            ("safety_radius", self.safety_radius >= 0),
            ("step", self.step > 0),
            ("margin", self.margin >= 0),
            ("samples", self.samples >= 1),
            ("grid", len(self.grid) == 2 and min(self.grid) >= 2),
            ("weights", len(self.weights) == 2 and min(self.weights) > 0),
        )
        for name, ok in checks:
            if not ok:
                raise ConfigurationError(f"safety.{name}", f"out of range: {getattr(self, name)}")
        obst = np.asarray(self.obstacles, dtype=float).reshape(-1, 3)
        object.__setattr__(self, "obstacles", obst)

    @functools.cached_property
    def fractions(self) -> NDArray[np.float64]:
        """The sample instants as fractions of the step, ``0`` first, ``1`` last."""
        return np.linspace(0.0, 1.0, self.samples + 1)

    def reach(self) -> float:
        """Centre distance beyond which another robot cannot matter within one step (m)."""
        return self.safety_radius + self.margin + 2.0 * self.robot.v_max * self.step + 1e-9

    def predict(self, poses: ArrayLike, commands: ArrayLike) -> NDArray[np.float64]:
        """Centres of robots holding ``commands`` at the sample instants, ``(S + 1, m, 2)``.

        Args:
            poses: Their poses ``(m, 3)``.
            commands: Their commands ``(m, 2)`` over the step (zeros: held still).
        """
        p = np.asarray(poses, dtype=float).reshape(-1, 3)
        u = np.asarray(commands, dtype=float).reshape(-1, 2)
        return _arc_points(p, u, self.fractions * self.step)

    def filter(
        self,
        pose: ArrayLike,
        command: ArrayLike,
        others: ArrayLike | None = None,
        names: Sequence[str] = (),
    ) -> tuple[NDArray[np.float64], SafetyOutcome | None]:
        """The command to send, and what was done (``None``: the command passed unchanged).

        Args:
            pose: The robot's measured pose ``(3,)``.
            command: The MPC's command ``(2,)``.
            others: Other robots' predicted centres ``(S + 1, m, 2)`` (see :meth:`predict`),
                or ``None``.
            names: Their names, for the outcome.

        Returns:
            The command, within the limits, and the outcome where the filter acted.
        """
        p = np.asarray(pose, dtype=float).reshape(3)
        u = self.robot.saturate(np.asarray(command, dtype=float).reshape(2))
        nb = self._relevant(p, others)
        obst = self._relevant_obstacles(p)
        if nb is None and obst is None:
            return u, None
        slack, which = self._slack(p, u[None, :], nb, obst)
        if slack[0] >= self.margin:
            return u, None
        cands = self._candidates(u)
        full, _ = self._slack(p, cands, nb, obst)
        chosen = self._nearest_safe(p, u, cands, full, nb, obst, held=False)
        if chosen is None:
            # Nothing is safe against the announced paths: in a jam the others are held by
            # their own filters, so keep clear of where they are, or separate from there.
            held, _ = self._slack(p, cands, nb, obst, held=True)
            chosen = self._nearest_safe(p, u, cands, held, nb, obst, held=True)
            if chosen is None:
                chosen = cands[int(np.argmax(held))]
        chosen = self._free_turn(p, u, self.robot.saturate(chosen), nb, obst, int(which[0]))
        final, which = self._slack(p, chosen[None, :], nb, obst)
        outcome = self._outcome(
            chosen, u, float(final[0]), int(which[0]), bool(final[0] < 0), nb, obst, names
        )
        return chosen, outcome

    def passes(
        self,
        poses: ArrayLike,
        commands: ArrayLike,
        others: NDArray[np.float64],
        near: Sequence[Sequence[int]],
    ) -> NDArray[np.bool_]:
        """Which of many robots' commands :meth:`filter` would pass unchanged, all at once.

        The same test on the same numbers (each robot's arc against the arcs of the robots
        near it, and against the obstacles near it), so a robot marked ``True`` gets
        ``robot.saturate(command)`` and no outcome from :meth:`filter`, to the last bit. A
        robot with a non-finite number anywhere is marked ``False`` (ask :meth:`filter`).

        Args:
            poses: The robots' poses ``(n, 3)``.
            commands: Their MPC commands ``(n, 2)``.
            others: Predicted centres ``(S + 1, m, 2)`` of every robot that may be near
                (see :meth:`predict`).
            near: Per robot, the indices into ``others`` of those within :meth:`reach`.
        """
        p = np.asarray(poses, dtype=float).reshape(-1, 3)
        u = self.robot.saturate(np.asarray(commands, dtype=float).reshape(-1, 2))
        n, S = len(p), self.samples
        own = _arc_points(p, u, self.fractions[1:] * self.step)  # (S, n, 2)
        slack = np.full(n, np.inf)
        finite = np.isfinite(p).all(axis=1)
        width = max((len(x) for x in near), default=0)
        if self.safety_radius > 0 and width:
            q = np.asarray(others, dtype=float).reshape(S + 1, -1, 2)
            idx = np.full((n, width), q.shape[1])  # the padding: a robot at infinity
            for i, x in enumerate(near):
                idx[i, : len(x)] = x
            padded = np.concatenate([q, np.full((S + 1, 1, 2), np.inf)], axis=1)[:, idx]
            real = idx < q.shape[1]
            finite &= np.where(real[None, :, :, None], np.isfinite(padded), True).all(
                axis=(0, 2, 3)
            )
            d = np.linalg.norm(own[:, None, :, None, :] - padded[None], axis=-1)  # (S, S+1, n, w)
            later = np.arange(S + 1)[None, :] > (np.arange(S)[:, None] + 1)
            d = np.where(later[:, :, None, None], np.inf, d)
            slack = np.minimum(slack, (d.min(axis=(0, 1)) - self.safety_radius).min(axis=1))
        ob = self.obstacles
        if len(ob):
            gap = np.hypot(ob[None, :, 0] - p[:, None, 0], ob[None, :, 1] - p[:, None, 1])
            gap = gap - ob[None, :, 2] - self.safety_radius / 2
            relevant = gap <= self.margin + self.robot.v_max * self.step + 1e-9
            d = np.linalg.norm(own[:, :, None, :] - ob[None, None, :, :2], axis=-1)
            clear = d - ob[None, None, :, 2] - self.safety_radius / 2  # (S, n, k)
            clear = np.where(relevant[None], clear, np.inf)
            slack = np.minimum(slack, clear.min(axis=(0, 2)))
        return finite & np.isfinite(u).all(axis=1) & (slack >= self.margin)

    # ------------------------------------------------------------------ internals
    #: Steps of turning on the spot at ``w_max`` that :meth:`_free_turn` looks ahead.
    FREE_TURN_STEPS = 4

    def _free_turn(
        self,
        p: NDArray[np.float64],
        u: NDArray[np.float64],
        chosen: NDArray[np.float64],
        nb: tuple[NDArray[np.float64], NDArray[np.intp]] | None,
        obst: NDArray[np.intp] | None,
        blocker: int,
    ) -> NDArray[np.float64]:
        """For a robot stopped against its plan, the turn on the spot that frees its way.

        ``blocker`` is what the asked command comes too near, as :meth:`_slack` indexes it.

        Where the filter stops a robot (``v = 0``) that its MPC asks to drive, the turn
        rate the MPC asked for is often one that keeps it facing what blocks it (its plan
        does not see the filter), and it stays stopped step after step: beside an
        obstacle it stood still for the rest of a 30 s run, 8.3 m from its slot. At
        ``v = 0`` its centre does not move whatever its turn rate, so every turn rate is as
        safe as the one chosen. This one picks the turn rate nearest the asked one after
        which driving straight at the asked speed is safe (one step's turn), else the
        direction of the fewest steps at ``w_max`` (up to :data:`FREE_TURN_STEPS`) after
        which it is; else it keeps ``chosen``. Only a robot that an obstacle blocks: one
        that another robot blocks keeps ``chosen`` (a head-on pair turned so came within
        0.289 m of each other, each re-planning from a heading its published plan did not
        foresee), as do robots whose ``v_min`` is above 0 (a turn on the spot moves nothing
        only at ``v = 0``) and robots not stopped.
        """
        lo, hi = self.robot.lower, self.robot.upper
        if lo[0] != 0.0 or chosen[0] > 0.0 or u[0] <= 0.0 or obst is None:
            return chosen
        if nb is not None and blocker < len(nb[1]):
            return chosen  # blocked by a robot, whose next plan a turn here would upset
        drive = np.array([[u[0], 0.0]])

        def free_after(heading: float) -> bool:
            q = np.array([p[0], p[1], heading])
            slack, _ = self._slack(q, drive, nb, obst)
            return bool(slack[0] >= self.margin)

        rates = np.linspace(lo[1], hi[1], self.grid[1])
        ok = [w for w in rates if free_after(p[2] + w * self.step)]
        if ok:
            w = min(ok, key=lambda r: abs(r - u[1]))
            return np.array([0.0, float(w)])
        for k in range(2, self.FREE_TURN_STEPS + 1):
            for w in sorted((hi[1], lo[1]), key=lambda r: abs(r - u[1])):
                if free_after(p[2] + w * self.step * k):
                    return np.array([0.0, float(w)])
        return chosen

    def _nearest_safe(
        self,
        p: NDArray[np.float64],
        u: NDArray[np.float64],
        cands: NDArray[np.float64],
        slack: NDArray[np.float64],
        nb: tuple[NDArray[np.float64], NDArray[np.intp]] | None,
        obst: NDArray[np.intp] | None,
        held: bool,
    ) -> NDArray[np.float64] | None:
        """The safe candidate nearest to ``u``, moved towards ``u`` while it stays safe."""
        safe = slack >= self.margin
        if not safe.any():
            return None
        best = cands[np.argmin(np.where(safe, self._distance(cands, u), np.inf))]
        line = best + np.linspace(0.0, 1.0, 17)[:, None] * (u - best)
        line_slack, _ = self._slack(p, line, nb, obst, held)
        ok = line_slack >= self.margin
        return np.asarray(line[np.argmin(np.where(ok, self._distance(line, u), np.inf))])

    def _relevant(
        self, p: NDArray[np.float64], others: ArrayLike | None
    ) -> tuple[NDArray[np.float64], NDArray[np.intp]] | None:
        """The other robots within reach, with their indices in ``others``."""
        if others is None or self.safety_radius <= 0:
            return None
        q = np.asarray(others, dtype=float)
        if q.size == 0:
            return None
        q = q.reshape(self.samples + 1, -1, 2)
        near = np.nonzero(np.hypot(*(q[0] - p[:2]).T) <= self.reach())[0]
        if near.size == 0:
            return None
        return q[:, near], near

    def _relevant_obstacles(self, p: NDArray[np.float64]) -> NDArray[np.intp] | None:
        """Indices of the obstacles within reach."""
        ob = self.obstacles
        if len(ob) == 0:
            return None
        gap = np.hypot(*(ob[:, :2] - p[:2]).T) - ob[:, 2] - self.safety_radius / 2
        near = np.nonzero(gap <= self.margin + self.robot.v_max * self.step + 1e-9)[0]
        return near if near.size else None

    def _candidates(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """The grid of the input box, the command itself, and the command with ``v = 0``."""
        lo, hi = self.robot.lower, self.robot.upper
        vs = np.linspace(lo[0], hi[0], self.grid[0])
        ws = np.linspace(lo[1], hi[1], self.grid[1])
        grid = np.stack(np.meshgrid(vs, ws, indexing="ij"), axis=-1).reshape(-1, 2)
        extra = np.array([u, [lo[0], u[1]], [u[0], 0.0], [lo[0], 0.0]])
        return np.vstack([extra, grid])

    def _distance(self, cands: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Weighted squared distance of candidates to ``u``, each input scaled by its range."""
        span = self.robot.upper - self.robot.lower
        scaled = (cands - u[None, :]) / span[None, :]
        return np.asarray((scaled**2) @ np.asarray(self.weights, dtype=float))

    def _slack(
        self,
        p: NDArray[np.float64],
        cands: NDArray[np.float64],
        nb: tuple[NDArray[np.float64], NDArray[np.intp]] | None,
        obst: NDArray[np.intp] | None,
        held: bool = False,
    ) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
        """Per candidate, the smallest predicted distance beyond the required one, and whose.

        ``which`` indexes the relevant robots first, then the relevant obstacles. With
        ``held``, the other robots stay where they are over the step, and the distance
        required from each (and from each obstacle) is no more than the robot's distance
        now: stopping is then always safe, and a robot that approaches another stops
        ``v_max step`` short of the radius (plus the margin), room for the other one to
        approach as far.
        """
        starts = np.broadcast_to(p, (len(cands), 3))
        own = _arc_points(starts, cands, self.fractions[1:] * self.step)
        parts = []  # (c, k) slack per constraint
        if nb is not None:
            q = nb[0][:1] if held else nb[0]  # (S + 1, m, 2), or (1, m, 2) held
            # own[i] against the other's positions at samples 0 .. i + 1 (a robot that may
            # stop at any instant): the nearest of them.
            d = np.linalg.norm(own[:, :, None, None, :] - q[None, None, :, :, :], axis=-1)
            S = self.samples
            later = np.arange(len(q))[None, :] > (np.arange(S)[:, None] + 1)
            d = np.where(later[:, None, :, None], np.inf, d)  # (S, c, len(q), m)
            if held:
                now = np.hypot(*(q[0] - p[:2]).T)
                room = self.safety_radius + self.margin + self.robot.v_max * self.step
                parts.append(d.min(axis=(0, 2)) - np.minimum(now, room) + self.margin)
            else:
                parts.append(d.min(axis=(0, 2)) - self.safety_radius)
        if obst is not None:
            ob = self.obstacles[obst]
            d = np.linalg.norm(own[:, :, None, :] - ob[None, None, :, :2], axis=-1)
            clear = d - ob[None, None, :, 2] - self.safety_radius / 2
            if held:
                now = np.hypot(*(ob[:, :2] - p[:2]).T) - ob[:, 2] - self.safety_radius / 2
                clear = clear - np.minimum(now, self.margin) + self.margin
            parts.append(clear.min(axis=0))
        slack = np.hstack(parts)
        return slack.min(axis=1), np.argmin(slack, axis=1)

    def _outcome(
        self,
        chosen: NDArray[np.float64],
        requested: NDArray[np.float64],
        slack: float,
        which: int,
        breach: bool,
        nb: tuple[NDArray[np.float64], NDArray[np.intp]] | None,
        obst: NDArray[np.intp] | None,
        names: Sequence[str],
    ) -> SafetyOutcome:
        """The record of an intervention; ``which`` as returned by :meth:`_slack`."""
        n_nb = 0 if nb is None else len(nb[1])
        if which < n_nb and nb is not None:
            i = int(nb[1][which])
            closest = names[i] if i < len(names) else str(i)
            required = self.safety_radius
        else:
            j = which - n_nb
            closest = f"obstacle {int(obst[j]) if obst is not None else j}"
            required = self.safety_radius / 2
        return SafetyOutcome(
            command=chosen,
            requested=requested,
            distance=slack + required,
            closest=closest,
            required=required,
            breach=breach,
        )
