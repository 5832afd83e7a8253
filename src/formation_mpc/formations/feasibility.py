"""Can the formation be held along the leader's path? A kinematic check before any run.

A wide formation cannot be held on a tight turn: an outer robot would need more than
``v_max``, an inner one a negative speed. :func:`check_feasibility` samples the leader's path
densely (every :data:`SAMPLE_STEP` s) and, at each sample, composes every follower's *slot*,
link by link from the leader outwards, in the steady state of the leader's current turn:
the formation held exactly and turning rigidly with the leader (speed ``v``, curvature
``kappa = w / v``; straight when ``kappa = 0``).

- The slot's hand point follows from the refs' centres and headings: an l-psi link puts it
  at ``ref_centre + R(theta_ref) [l cos psi, l sin psi]``; an l-l link where the circles
  ``(centre_a, l_a)`` and ``(centre_b, l_b)`` meet, on the side chosen at ``t = 0`` (behind,
  as :func:`~formation_mpc.formations.patterns.pattern_slots` takes it) and on the same side of the
  line from ``a`` to ``b`` afterwards.
- The robot's centre moves along its heading (it cannot slide), on a circle about the centre
  of rotation: it sits ``d`` behind the hand point along the tangent of that circle. It
  drives forwards, or backwards where its slot moves against its ref's heading (the hand
  point's velocity has a negative component along it) for part of the time: to follow a slot
  that switches between the two it must reverse or turn round. A slot that moves against its
  ref's heading all along is held facing the other way, driving forwards. The robots that
  follow it use this centre and heading.
- The speed it needs is the rigid motion's speed at its centre, ``|w| rho`` (``rho`` its
  distance from the centre of rotation; negative when backwards), exact for a steady turn.
- The turn rate it needs: for an l-psi link, the rate that holds its slot exactly, given
  how its ref actually moves (:func:`_hold_slot`: the slot's velocity is algebraic in the
  ref's motion, and the hand point's offset ``d`` leaves the heading a first-order lag
  behind it, integrated over time from the rigid heading at ``t = 0``). For an l-l link,
  the time derivative of its rigid direction of motion (the leader's ``w`` plus the
  formation's change of shape as the curvature changes). The rigid picture is the
  first-order one of a formation following a changing curvature: a robot far down a chain
  sits where the leader was some time ago, and the rigid shape extrapolates that delay
  linearly; on ``team-column-20`` it asked 1.58 rad/s of the last ten robots, where the
  closed loop commands at most 0.68 rad/s. Holding the slots exactly also shows where a
  chain amplifies heading wobbles (``d`` below the spacing): the same column warns at
  ``d = 0.1`` and ``0.3`` m, where its closed loop fails, and not at ``0.4`` and ``0.5``,
  where it settles (nor at ``0.35``, where the closed loop just fails: the check is about
  holding the slots, not about the errors of a real closed loop). Robots the rigid model
  has driving backwards, and ODEs that would need too many steps, keep the rigid rate. A
  sample next to a switch between forwards and backwards is left out
  of the turn-rate check (the switch itself is reported).

Everything else is algebraic per sample and vectorised over time (the only numerical
derivative is the rigid turn rate of l-l links, which an l-psi child then takes as its ref's
rate); the heading of an l-psi link is one small ODE per robot, so a 20-robot, 60 s check
takes less than 0.1 s here. The first time each robot breaks each limit
is reported as a :class:`FeasibilityWarning`, with every interval in which it breaks it
(``spans``): a run is judged on how soon it is back after them
(:mod:`formation_mpc.results.recovery`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.core.robot import RobotSpec
from formation_mpc.formations.dd import DistanceDistanceModel
from formation_mpc.formations.graph import LEADER, FormationGraph, Link
from formation_mpc.formations.patterns import LL_SINGULARITY, choose_side, circle_points
from formation_mpc.leaders.base import Leader

__all__ = [
    "SAMPLE_STEP",
    "FeasibilityWarning",
    "check_feasibility",
    "merge_spans",
    "warned_spans",
]

#: Default time between samples of the leader's path (s).
SAMPLE_STEP = 0.05
#: Relative slack on the limits (a slot needing exactly ``v_max`` is fine).
_SLACK = 1e-9
#: Below this curvature (1/m) the leader drives straight.
_STRAIGHT = 1e-6


@dataclass(frozen=True)
class FeasibilityWarning:
    """One robot breaking one limit, the first time it does.

    Attributes:
        time: When (s).
        robot: The follower's name.
        message: What it would need, e.g. ``"f9 would need v = 0.93 m/s > v_max = 0.8 m/s at
            t = 12.3 s"``.
        kind: ``"v_max"``, ``"v_min"``, ``"backwards"``, ``"w_max"``, ``"placement"`` (an l-l
            slot whose circles miss or touch), ``"near_line"`` (an l-l slot nearer the
            line through its refs than the link keeps its follower from it) or
            ``"turn_centre"`` (a slot that turns about the centre of rotation nearer than
            the hand point's offset ``d``, which no steady motion holds).
        value: The required value at that time (m/s or rad/s; for ``"placement"`` how far the
            circles miss, m; for ``"near_line"`` the slot's distance from the line, m; for
            ``"turn_centre"`` the slot's distance from the centre of rotation, m).
        spans: Every interval ``(start, end)`` (s, sample times) in which this robot breaks
            this limit, the first one starting at ``time``: where a run is to recover
            (:func:`warned_spans`).
    """

    time: float
    robot: str
    message: str
    kind: str = ""
    value: float = math.nan
    spans: tuple[tuple[float, float], ...] = ()

    def __str__(self) -> str:
        return self.message


def _t(value: float) -> str:
    return f"t = {value:.4g} s"


def _beyond(value: float, limit: float) -> tuple[str, str]:
    """``value`` and ``limit`` rounded (3 to 6 digits) so that they read differently."""
    for digits in range(3, 7):
        a, b = f"{value:.{digits}g}", f"{limit:.{digits}g}"
        if a != b:
            return a, b
    return a, b


def _unit(angle: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.stack([np.cos(angle), np.sin(angle)], axis=-1)


def _first(mask: NDArray[np.bool_]) -> int | None:
    hits = np.flatnonzero(mask)
    return int(hits[0]) if hits.size else None


def _warning(
    robot: str,
    t: NDArray[np.float64],
    mask: NDArray[np.bool_],
    k: int,
    values: NDArray[np.float64],
    kind: str,
    message: str,
) -> FeasibilityWarning:
    """The warning of ``robot`` first breaking a limit at sample ``k`` of ``mask``.

    Its value is ``values[k]``, its spans every run of ``mask``.
    """
    return FeasibilityWarning(float(t[k]), robot, message, kind, float(values[k]), _spans(mask, t))


def _spans(mask: NDArray[np.bool_], t: NDArray[np.float64]) -> tuple[tuple[float, float], ...]:
    """The runs of ``mask``, each as the sample times of its first and last sample."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return tuple((float(t[a]), float(t[b])) for a, b in zip(starts, ends, strict=True))


def warned_spans(warnings: list[FeasibilityWarning], gap: float = 0.0) -> list[tuple[float, float]]:
    """The intervals (s) in which any robot breaks any limit, merged, in order of time.

    Intervals less than ``gap`` seconds apart (and overlapping ones) are merged into one.
    """
    return merge_spans([s for w in warnings for s in w.spans], gap)


def merge_spans(
    spans: Iterable[tuple[float, float]] | Iterable[list[float]], gap: float = 0.0
) -> list[tuple[float, float]]:
    """Intervals ``(start, end)`` in order of time, those less than ``gap`` apart merged."""
    merged: list[tuple[float, float]] = []
    for a, b in sorted((float(a), float(b)) for a, b in spans):
        if merged and a - merged[-1][1] <= gap + 1e-9:  # sample times carry rounding
            merged[-1] = (merged[-1][0], max(merged[-1][1], b))
        else:
            merged.append((a, b))
    return merged


def _hand(
    lk: Link,
    centre: dict[str, NDArray[np.float64]],
    heading: dict[str, NDArray[np.float64]],
) -> tuple[NDArray[np.float64], Callable[..., FeasibilityWarning] | None]:
    """A link's slot (hand point) over time in the leader's frame, and a placement problem."""
    if lk.kind == "l-psi":
        (r,) = lk.refs
        l, psi = lk.desired
        return centre[r] + l * _unit(heading[r] + psi), None
    a, b = lk.refs
    left, right, sine, gap = circle_points(centre[a], centre[b], *lk.desired)
    hand = left if choose_side(left[0], right[0], 0.0) > 0 else right
    bad_mask = (gap > 1e-9) | (sine < LL_SINGULARITY)
    bad = _first(bad_mask)
    if bad is None:
        return hand, _near_line(lk, centre[a], centre[b], hand)
    miss = float(gap[bad])
    what = (
        f"its circles about {a} and {b} miss by {miss:.3g} m"
        if miss > 1e-9
        else f"its hand point is collinear with {a}'s and {b}'s centres (G singular)"
    )

    def problem(t: NDArray[np.float64]) -> FeasibilityWarning:
        message = f"{lk.follower} cannot hold its l-l link: {what} at {_t(t[bad])}"
        return _warning(lk.follower, t, bad_mask, bad, gap, "placement", message)

    return hand, problem


def _near_line(
    lk: Link, a: NDArray[np.float64], b: NDArray[np.float64], hand: NDArray[np.float64]
) -> Callable[..., FeasibilityWarning] | None:
    """A placement problem if the slot comes nearer the line through the refs than the margin.

    A two-distance link keeps its follower ``DistanceDistanceModel.side_margin`` off that
    line (the side it is on), so a slot nearer to it is held that far off instead.
    """
    margin = DistanceDistanceModel.side_margin
    ab = b - a
    norm = np.maximum(np.hypot(ab[:, 0], ab[:, 1]), 1e-12)
    off = np.abs(ab[:, 0] * (hand[:, 1] - a[:, 1]) - ab[:, 1] * (hand[:, 0] - a[:, 0])) / norm
    near_mask = off < margin
    near = _first(near_mask)
    if near is None:
        return None
    ra, rb = lk.refs

    def problem(t: NDArray[np.float64]) -> FeasibilityWarning:
        message = (
            f"{lk.follower}'s slot sits {off[near]:.3g} m from the line through {ra}'s and "
            f"{rb}'s centres at {_t(t[near])}; its l-l link keeps it {margin:g} m off that "
            "line (on its side) where its slots are about to merge, so it holds about that "
            "much off it there"
        )
        return _warning(lk.follower, t, near_mask, near, off, "near_line", message)

    return problem


def _centre(
    hand: NDArray[np.float64],
    kappa: NDArray[np.float64],
    backwards: NDArray[np.bool_],
    d: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Centre and heading (leader's frame) of a robot whose hand point sits at ``hand``.

    In the steady state of a turn of curvature ``kappa`` the formation turns rigidly about the
    centre of rotation ``(0, 1 / kappa)``, and each robot's centre moves along (forwards) or
    against (backwards) its heading: the centre sits at ``rho = sqrt(D^2 - d^2)`` from the
    centre of rotation, ``D`` the hand point's distance from it, and the hand point ``d``
    along the heading, tangent to the centre's circle. On a straight stretch every robot
    heads as the leader.
    """
    n = len(hand)
    e = np.zeros((n, 2))
    e[:, 0] = np.where(backwards, -1.0, 1.0)
    curved = np.abs(kappa) > _STRAIGHT
    if np.any(curved):
        k = kappa[curved]
        h = hand[curved]
        icr = np.column_stack([np.zeros(len(k)), 1.0 / k])
        r = h - icr
        D = np.hypot(r[:, 0], r[:, 1])
        rho = np.sqrt(np.maximum(D * D - d * d, 0.0))
        s = np.sign(k)
        back = backwards[curved]
        beta = np.where(back, 1.0, -1.0) * s * np.arctan2(d, rho)
        cb, sb = np.cos(beta), np.sin(beta)
        u = np.column_stack([cb * r[:, 0] - sb * r[:, 1], sb * r[:, 0] + cb * r[:, 1]])
        u /= np.where(D > 0, D, 1.0)[:, None]
        sign = np.where(back, -s, s)[:, None]
        e[curved] = sign * np.column_stack([-u[:, 1], u[:, 0]])
    return hand - d * e, np.arctan2(e[:, 1], e[:, 0])


def _perp(angle: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.stack([-np.sin(angle), np.cos(angle)], axis=-1)


#: World-frame motion of a robot: centre ``(n, 2)``, heading, speed along it, turn rate.
_Motion = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


#: Most RK4 sub-steps per sample in :func:`_hold_slot` (beyond, the rigid rate is used).
_MAX_SUBSTEPS = 50


def _hold_slot(
    ref: _Motion, l: float, psi: float, d: float, t: NDArray[np.float64], heading0: float
) -> _Motion | None:
    """The motion of a robot whose hand point holds an l-psi slot exactly.

    The slot ``h = c_ref + l u(theta_ref + psi)`` moves with ``h' = v_ref u(theta_ref) +
    l w_ref u_perp(theta_ref + psi)``, algebraically from the ref's motion. A hand point
    ``d`` ahead of the axle moves with ``v u(theta) + d w u_perp(theta)``, so holding the slot
    takes ``v = h' . u(theta)``, ``w = h' . u_perp(theta) / d``, and the heading obeys
    ``theta' = w`` (the zero dynamics of the hand point), integrated here with RK4 from
    ``heading0`` (the rigid-turn heading at ``t = 0``). Along a chain of such links this is
    where heading wobbles grow or decay (README: they grow when ``d < l``).

    The heading relaxes onto the slot's direction of motion at the rate ``|h'| / d``; driving
    backwards, it would run away from it (a hand point ahead of a reversing axle jackknifes),
    so robots that drive backwards are left to the rigid model. Returns ``None`` where the
    ODE cannot be integrated reliably (non-finite motion, or more than
    :data:`_MAX_SUBSTEPS` RK4 steps per sample for a tiny ``d``).
    """
    c_r, th_r, v_r, w_r = ref
    hand = c_r + l * _unit(th_r + psi)
    hdot = v_r[:, None] * _unit(th_r) + (l * w_r)[:, None] * _perp(th_r + psi)
    n = len(t)
    theta = np.empty(n)
    theta[0] = heading0
    if not np.all(np.isfinite(hdot)) or not math.isfinite(heading0):
        return None
    hx, hy = hdot[:, 0].tolist(), hdot[:, 1].tolist()
    speed = np.hypot(hdot[:, 0], hdot[:, 1])
    # RK4 steps well inside its stability limit (|h'| / d * step <= 0.5), set per sample
    need = np.maximum(speed[:-1], speed[1:]) * np.diff(t) / d / 0.5 if n > 1 else np.zeros(0)
    if need.size and float(need.max()) > _MAX_SUBSTEPS:
        return None
    subs = np.maximum(1, np.ceil(need)).astype(int).tolist()

    def rate(x: float, y: float, th: float) -> float:
        return (-x * math.sin(th) + y * math.cos(th)) / d

    th = heading0
    for k in range(n - 1):
        dt = float(t[k + 1] - t[k])
        sub = subs[k]
        h = dt / sub
        for j in range(sub):
            a0, a1 = j / sub, (j + 1) / sub
            am = 0.5 * (a0 + a1)
            x0, y0 = hx[k] + a0 * (hx[k + 1] - hx[k]), hy[k] + a0 * (hy[k + 1] - hy[k])
            xm, ym = hx[k] + am * (hx[k + 1] - hx[k]), hy[k] + am * (hy[k + 1] - hy[k])
            x1, y1 = hx[k] + a1 * (hx[k + 1] - hx[k]), hy[k] + a1 * (hy[k + 1] - hy[k])
            k1 = rate(x0, y0, th)
            k2 = rate(xm, ym, th + 0.5 * h * k1)
            k3 = rate(xm, ym, th + 0.5 * h * k2)
            k4 = rate(x1, y1, th + h * k3)
            th += h * (k1 + 2 * k2 + 2 * k3 + k4) / 6.0
        theta[k + 1] = th
    u, up = _unit(theta), _perp(theta)
    v = np.einsum("ij,ij->i", hdot, u)
    w = np.einsum("ij,ij->i", hdot, up) / d
    return hand - d * u, theta, v, w


def _near(mask: NDArray[np.bool_], width: int = 2) -> NDArray[np.bool_]:
    """Samples within ``width`` of a change of ``mask``."""
    out = np.zeros(len(mask), dtype=bool)
    for i in np.flatnonzero(mask[1:] != mask[:-1]):
        out[max(i - width + 1, 0) : i + width + 1] = True
    return out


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
        one per robot and kind, each at the first time the limit is broken and with every
        interval it is broken in; empty if the formation can be held all along.

    Raises:
        ConfigurationError: If ``duration`` is not > 0 or ``n_samples`` < 3.
    """
    if not (math.isfinite(duration) and duration > 0):
        raise ConfigurationError("duration", f"must be a finite number > 0 s, got {duration!r}")
    n = n_samples if n_samples is not None else max(3, math.ceil(duration / SAMPLE_STEP) + 1)
    if n < 3:
        raise ConfigurationError("n_samples", f"must be >= 3, got {n}")
    t = np.linspace(0.0, float(duration), int(n))
    track = leader.sample(t)
    d = robot.d
    th_lead = track.poses[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = np.where(track.inputs[:, 0] > 0, track.inputs[:, 1] / track.inputs[:, 0], 0.0)
    # poses in the leader's frame (x ahead, y to the left)
    centre: dict[str, NDArray[np.float64]] = {LEADER: np.zeros((len(t), 2))}
    heading: dict[str, NDArray[np.float64]] = {LEADER: np.zeros(len(t))}
    glitch: dict[str, NDArray[np.bool_]] = {LEADER: np.zeros(len(t), dtype=bool)}
    # world-frame motion, for the turn rates of l-psi links (see _hold_slot)
    lead_c = track.poses[:, :2]
    world: dict[str, _Motion] = {LEADER: (lead_c, th_lead, track.inputs[:, 0], track.inputs[:, 1])}
    found: dict[str, list[FeasibilityWarning]] = {}

    for name in graph.order:
        lk = graph.link(name)
        warnings = found.setdefault(name, [])
        hand, problem = _hand(lk, centre, heading)
        if problem is not None:
            warnings.append(problem(t))
        # the slot's velocity (per unit leader speed) in the formation's rigid motion
        flow = np.column_stack([1.0 - kappa * hand[:, 1], kappa * hand[:, 0]])
        ref_dir = sum(_unit(heading[r]) for r in lk.refs)
        along = np.einsum("ij,ij->i", flow, ref_dir)
        backwards = along < -_SLACK * np.hypot(flow[:, 0], flow[:, 1])
        if backwards.all():
            # A slot that moves against its ref's heading all along is held facing the
            # other way, driving forwards (as the closed loop does: on a steady circle the
            # inner robots of a wide line settle heading 145 degrees from the leader).
            backwards[:] = False
        c_rel, th_rel = _centre(hand, kappa, backwards, d)
        centre[name], heading[name] = c_rel, th_rel
        skip = _near(backwards)
        for r in lk.refs:
            skip |= glitch[r]
        glitch[name] = skip
        # required speed: the rigid motion's speed at the centre (along or against the
        # heading); turn rate: the rate of change of the direction of motion
        v_lead = track.inputs[:, 0]
        v = np.where(backwards, -v_lead, v_lead) * np.hypot(
            1.0 - kappa * c_rel[:, 1], kappa * c_rel[:, 0]
        )
        motion = np.unwrap(th_lead + th_rel - np.pi * backwards)
        w_rigid = np.gradient(motion, t, edge_order=2)
        held = None
        if lk.kind == "l-psi" and not backwards.any():
            # The turn rate that holds the slot exactly, from the ref's actual motion: the
            # rigid turn's rate of change of shape is a first-order picture of how a
            # formation follows a changing curvature, and overstates it far down a chain.
            l, psi = lk.desired
            heading0 = float(th_lead[0] + th_rel[0])
            held = _hold_slot(world[lk.refs[0]], l, psi, d, t, heading0)
        if held is not None:
            world[name] = held
            w = np.where(skip, 0.0, held[3])
        else:
            rot = np.stack([_unit(th_lead), _perp(th_lead)], axis=-1)  # columns: x, y axes
            c_world = lead_c + np.einsum("nij,nj->ni", rot, c_rel)
            world[name] = (c_world, th_lead + th_rel, v, w_rigid)
            w = np.where(skip, 0.0, w_rigid)
        speed = np.abs(v)

        over = speed > robot.v_max * (1 + _SLACK)
        k = _first(over)
        if k is not None:
            need, limit = _beyond(float(speed[k]), robot.v_max)
            message = f"{name} would need v = {need} m/s > v_max = {limit} m/s at {_t(t[k])}"
            warnings.append(_warning(name, t, over, k, speed, "v_max", message))
        if robot.v_min > 0:
            under = ~backwards & (v < robot.v_min * (1 - _SLACK))
            k = _first(under)
            if k is not None:
                need, limit = _beyond(float(v[k]), robot.v_min)
                message = f"{name} would need v = {need} m/s < v_min = {limit} m/s at {_t(t[k])}"
                warnings.append(_warning(name, t, under, k, v, "v_min", message))
        # A hand point d ahead of its axle cannot circle a point nearer than d: a slot that
        # turns about the centre of rotation closer than that cannot be held in the turn.
        with np.errstate(divide="ignore"):
            icr_y = np.where(np.abs(kappa) > _STRAIGHT, 1.0 / kappa, np.inf)
        radius = np.hypot(hand[:, 0], hand[:, 1] - icr_y)
        inside = np.isfinite(icr_y) & (radius < d * (1 - 1e-6))
        k = _first(inside)
        if k is not None:
            message = (
                f"{name} would need to circle the turn's centre {radius[k]:.3g} m away, "
                f"nearer than its hand point's offset d = {d:g} m, at {_t(t[k])}"
            )
            warnings.append(_warning(name, t, inside, k, radius, "turn_centre", message))
        k = _first(backwards)
        if k is not None:
            whose = "the leader's" if lk.refs[0] == LEADER else f"{lk.refs[0]}'s"
            if len(lk.refs) == 2:
                whose = f"{lk.refs[0]}'s and {lk.refs[1]}'s"
            message = (
                f"{name} would need to drive backwards (its slot moves against {whose} "
                f"heading; v = {v[k]:.3g} m/s) at {_t(t[k])}"
            )
            warnings.append(_warning(name, t, backwards, k, v, "backwards", message))
        fast = np.abs(w) > robot.w_max * (1 + _SLACK)
        k = _first(fast)
        if k is not None:
            need, limit = _beyond(abs(float(w[k])), robot.w_max)
            message = f"{name} would need |w| = {need} rad/s > w_max = {limit} rad/s at {_t(t[k])}"
            warnings.append(_warning(name, t, fast, k, w, "w_max", message))
    return [w for name in graph.names for w in sorted(found[name], key=lambda w: w.time)]
