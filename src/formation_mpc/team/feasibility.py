"""Can the formation be held along the leader's path? A kinematic check before any run.

A wide formation cannot be held on a tight turn: an outer robot would need more than
``v_max``, an inner one a negative speed. :func:`check_feasibility` samples the leader's path
densely and composes every follower's *slot* along it, link by link from the leader
outwards, as if each robot held its link exactly:

- the slot's hand point follows from the refs' centre poses: an l-psi link puts it at
  ``ref_centre + R(theta_ref) [l cos psi, l sin psi]``; an l-l link where the circles
  ``(centre_a, l_a)`` and ``(centre_b, l_b)`` meet, on the side chosen at ``t = 0`` (behind,
  as :func:`~formation_mpc.team.patterns.pattern_slots` takes it) and kept on the same side
  of the line from ``a`` to ``b`` afterwards;
- the robot drives along its hand point's velocity (finite differences): forwards, or, where
  that velocity points against its ref's heading, backwards; its heading ``theta`` is that
  direction and its centre ``hand - d (cos theta, sin theta)``, and the robots that follow
  it use this centre and heading;
- the speed it needs is ``|hand velocity|`` (negative when backwards; in a steady turn the
  exact speed is slightly lower, so this errs on the safe side), its turn rate the rate at
  which the hand velocity's direction turns.

The first time each robot breaks each limit is reported as a :class:`FeasibilityWarning`.
Everything is vectorised over time: a 50-robot, 60 s check takes milliseconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from formation_mpc.leaders.base import Leader
from formation_mpc.robot import RobotSpec
from formation_mpc.team.graph import LEADER, FormationGraph
from formation_mpc.team.patterns import LL_SINGULARITY, choose_side, circle_points

__all__ = ["SAMPLE_STEP", "FeasibilityWarning", "check_feasibility"]

#: Default time between samples of the leader's path (s).
SAMPLE_STEP = 0.05
#: Relative slack on the limits (a slot needing exactly ``v_max`` is fine).
_SLACK = 1e-9
#: Speeds below this (m/s) count as standing still: the heading is then the ref's.
_STILL = 1e-9


@dataclass(frozen=True)
class FeasibilityWarning:
    """One robot breaking one limit, the first time it does.

    Attributes:
        time: When (s).
        robot: The follower's name.
        message: What it would need, e.g. ``"f9 would need v = 0.93 m/s > v_max = 0.8 m/s at
            t = 12.3 s"``.
        kind: ``"v_max"``, ``"v_min"``, ``"backwards"``, ``"w_max"`` or ``"placement"`` (an l-l
            slot whose circles miss or touch).
        value: The required value at that time (m/s or rad/s; for ``"placement"`` how far the
            circles miss, m).
    """

    time: float
    robot: str
    message: str
    kind: str = ""
    value: float = math.nan

    def __str__(self) -> str:
        return self.message


def _t(value: float) -> str:
    return f"t = {value:.4g} s"


def _unit(angle: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.stack([np.cos(angle), np.sin(angle)], axis=-1)


def _first(mask: NDArray[np.bool_]) -> int | None:
    hits = np.flatnonzero(mask)
    return int(hits[0]) if hits.size else None


def check_feasibility(
    graph: FormationGraph,
    leader: Leader,
    robot: RobotSpec,
    duration: float,
    n_samples: int | None = None,
) -> list[FeasibilityWarning]:
    """Where the formation's slots need more than the robots can do (see the module notes).

    Args:
        graph: The formation graph.
        leader: The virtual leader.
        robot: Limits (``v_min``, ``v_max``, ``w_max``) and hand-point offset ``d``.
        duration: The time span checked, ``[0, duration]`` (s), > 0.
        n_samples: Number of samples; default one every :data:`SAMPLE_STEP` seconds.

    Returns:
        The warnings, robot by robot in the order of the links, at most
        one per robot and kind, each at the first time the limit is broken; empty if the
        formation can be held all along.

    Raises:
        ValueError: If ``duration`` is not > 0 or ``n_samples`` < 3.
    """
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a finite number > 0 s, got {duration!r}")
    n = n_samples if n_samples is not None else max(3, math.ceil(duration / SAMPLE_STEP) + 1)
    if n < 3:
        raise ValueError(f"n_samples must be >= 3, got {n}")
    t = np.linspace(0.0, float(duration), int(n))
    track = leader.sample(t)
    d = robot.d
    centre: dict[str, NDArray[np.float64]] = {LEADER: track.poses[:, :2]}
    heading: dict[str, NDArray[np.float64]] = {LEADER: track.poses[:, 2]}
    rate: dict[str, NDArray[np.float64]] = {LEADER: track.inputs[:, 1]}
    found: dict[str, list[FeasibilityWarning]] = {}

    for name in graph.order:
        lk = graph.link(name)
        warnings = found.setdefault(name, [])
        if lk.kind == "l-psi":
            l, psi = lk.desired
            hand = centre[lk.refs[0]] + l * _unit(heading[lk.refs[0]] + psi)
        else:
            a, b = lk.refs
            left, right, sine, gap = circle_points(centre[a], centre[b], *lk.desired)
            side = choose_side(left[0], right[0], float(heading[a][0]))
            hand = left if side > 0 else right
            bad = _first((gap > 1e-9) | (sine < LL_SINGULARITY))
            if bad is not None:
                miss = float(gap[bad])
                what = (
                    f"its circles about {a} and {b} miss by {miss:.3g} m"
                    if miss > 1e-9
                    else f"its hand point is collinear with {a}'s and {b}'s centres"
                )
                warnings.append(
                    FeasibilityWarning(
                        float(t[bad]),
                        name,
                        f"{name} cannot hold its l-l link: {what} at {_t(t[bad])}",
                        "placement",
                        miss,
                    )
                )
        velocity = np.gradient(hand, t, axis=0)
        speed = np.hypot(velocity[:, 0], velocity[:, 1])
        ref_dir = sum(_unit(heading[r]) for r in lk.refs)
        along = np.einsum("ij,ij->i", velocity, ref_dir)
        backwards = along < -_SLACK * np.maximum(speed, 1.0)
        still = speed <= _STILL
        ref_heading = heading[lk.refs[0]]
        direction = np.where(backwards[:, None], -velocity, velocity)
        raw = np.where(still, ref_heading, np.arctan2(direction[:, 1], direction[:, 0]))
        theta = np.unwrap(raw)
        accel = np.gradient(velocity, t, axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            turn = (velocity[:, 0] * accel[:, 1] - velocity[:, 1] * accel[:, 0]) / speed**2
        turn = np.where(still, rate[lk.refs[0]], turn)
        centre[name] = hand - d * _unit(theta)
        heading[name] = theta
        rate[name] = turn

        k = _first(~backwards & (speed > robot.v_max * (1 + _SLACK)))
        if k is not None:
            warnings.append(
                FeasibilityWarning(
                    float(t[k]),
                    name,
                    f"{name} would need v = {speed[k]:.3g} m/s > v_max = {robot.v_max:.3g} m/s "
                    f"at {_t(t[k])}",
                    "v_max",
                    float(speed[k]),
                )
            )
        if robot.v_min > 0:
            k = _first(~backwards & (speed < robot.v_min * (1 - _SLACK)))
            if k is not None:
                warnings.append(
                    FeasibilityWarning(
                        float(t[k]),
                        name,
                        f"{name} would need v = {speed[k]:.3g} m/s < v_min = "
                        f"{robot.v_min:.3g} m/s at {_t(t[k])}",
                        "v_min",
                        float(speed[k]),
                    )
                )
        k = _first(backwards)
        if k is not None:
            whose = "the leader's" if lk.refs[0] == LEADER else f"{lk.refs[0]}'s"
            if len(lk.refs) == 2:
                whose = f"{lk.refs[0]}'s and {lk.refs[1]}'s"
            warnings.append(
                FeasibilityWarning(
                    float(t[k]),
                    name,
                    f"{name} would need to drive backwards (its slot moves against {whose} "
                    f"heading, at {speed[k]:.3g} m/s) at {_t(t[k])}",
                    "backwards",
                    -float(speed[k]),
                )
            )
        k = _first(np.abs(turn) > robot.w_max * (1 + _SLACK))
        if k is not None:
            warnings.append(
                FeasibilityWarning(
                    float(t[k]),
                    name,
                    f"{name} would need |w| = {abs(turn[k]):.3g} rad/s > w_max = "
                    f"{robot.w_max:.3g} rad/s at {_t(t[k])}",
                    "w_max",
                    float(turn[k]),
                )
            )
    return [w for name in graph.names for w in sorted(found[name], key=lambda w: w.time)]
