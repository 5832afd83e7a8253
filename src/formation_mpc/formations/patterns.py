"""Named formation patterns, and where their robots sit when the formation moves straight.

:func:`make_pattern` builds the links of a named pattern (followers ``f1`` ... ``fn``, spacing
``s``); :func:`pattern_slots` composes any list of links, from the leader outwards, into the
*slots*: each follower's centre and heading when every robot heads as the leader (the steady
state of a formation moving in a straight line).

Conventions (those of :mod:`~formation_mpc.formations.lpsi` and
:mod:`~formation_mpc.formations.dd`): an l-psi link ``(l, psi)`` puts the follower's *hand
point* at ``ref_centre + R(theta_ref) [l cos psi, l sin psi]`` (``psi`` counter-clockwise from
the ref's heading, ``pi`` straight behind); an l-l link ``(l_a, l_b)`` puts it where the
circles of radius ``l_a`` about ``a``'s centre and ``l_b`` about ``b``'s centre meet. The
follower's centre is ``d`` behind its hand point along its heading.

Patterns:

- ``column``: ``f1 -> leader (s, pi)``, ``f_i -> f_{i-1} (s, pi)``: single file behind the
  leader, centres ``s + d`` apart.
- ``line`` (abreast): ``f1 -> leader (s, pi/2)`` (left), ``f2 -> leader (s, -pi/2)``
  (right), then ``f_i -> f_{i-2}`` on the same side: a row ``s`` apart sideways; each robot
  further out sits ``d`` further back (its hand point is beside the inner robot's centre).
- ``wedge``: as ``line`` with ``3 pi/4`` (left arm) and ``-3 pi/4`` (right arm): a V behind
  the leader.
- ``diamond``: ``n`` a multiple of 3; each diamond has a left (``s, 3 pi/4``) and a right
  (``s, -3 pi/4``) l-psi link to its front robot (the leader, then the previous diamond's
  back robot), and a back robot with an l-l link to ``[left, right]`` whose hand point sits
  ``s sqrt(2)`` straight behind the front robot's centre (a square of side ``s``); both
  distances are measured from that geometry, so they are consistent with it.
- ``circle-around``: ``f_k -> leader (R, pi + 2 pi (k - 1) / n)`` with
  ``R = max(s, n s / (2 pi))``: a ring about the leader, neighbours about ``s`` apart
  along the ring.

An l-l link fixes its follower only up to a mirror image across the line through its two
refs; :func:`pattern_slots` takes the intersection *behind* (the one with the smaller
projection on the common heading; on a tie, the one on the left of the line from ``a`` to
``b``), which is the one the ``diamond`` pattern intends.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.core.geometry import circle_intersections
from formation_mpc.formations.graph import LEADER, FormationGraph, Link

__all__ = [
    "PATTERN_TYPES",
    "SIDE_TIE",
    "choose_side",
    "circle_points",
    "circle_radius",
    "diamond_distance",
    "ll_problem",
    "make_pattern",
    "pattern_slots",
    "slot_sides",
]

#: Names of the patterns :func:`make_pattern` builds.
PATTERN_TYPES: tuple[str, ...] = ("column", "line", "wedge", "diamond", "circle-around")
#: Below this ``|sin|`` of the angle at the hand point between the directions to its two
#: refs, an l-l link is degenerate (the circles touch; ``G`` is singular).
LL_SINGULARITY = 1e-6


def _wrap(angle: float) -> float:
    """``angle`` in ``(-pi, pi]``."""
    a = math.remainder(angle, 2 * math.pi)
    return math.pi if a == -math.pi else a


def circle_radius(n: int, spacing: float) -> float:
    """Ring radius of ``circle-around``: ``max(spacing, n spacing / (2 pi))``."""
    return max(spacing, n * spacing / (2 * math.pi))


def diamond_distance(spacing: float, d: float) -> float:
    """Distance from a diamond's left (or right) robot's centre to its back robot's hand point.

    With the front robot's centre at the origin, heading along ``x``: the left robot's hand
    point is at ``s (cos 3pi/4, sin 3pi/4)``, its centre ``d`` behind it, and the back robot's
    hand point at ``(-s sqrt(2), 0)``.
    """
    s = spacing
    left_centre = np.array([s * math.cos(3 * math.pi / 4) - d, s * math.sin(3 * math.pi / 4)])
    back_hand = np.array([-s * math.sqrt(2.0), 0.0])
    return float(np.hypot(*(back_hand - left_centre)))


def make_pattern(type: str, n: int, spacing: float, d: float) -> list[Link]:
    """The links of a named pattern, followers ``f1`` ... ``fn`` (see the module notes).

    Args:
        type: One of :data:`PATTERN_TYPES`.
        n: Number of followers, >= 1 (a multiple of 3 for ``diamond``).
        spacing: Spacing ``s`` (m), > 0.
        d: Hand-point offset of the robots (m), > 0; it sets the diamond's back distances.

    Returns:
        The links, in the order ``f1`` ... ``fn``.

    Raises:
        ValueError: For an unknown type, a bad ``n``, ``spacing`` or ``d``; the message
            says what is allowed.
    """
    if type not in PATTERN_TYPES:
        close = difflib.get_close_matches(str(type), PATTERN_TYPES, n=1, cutoff=0.6)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ValueError(
            f"unknown pattern {type!r}{hint} (choose one of {', '.join(PATTERN_TYPES)})"
        )
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"n must be a whole number >= 1, got {n!r}")
    n = int(n)
    s, d = float(spacing), float(d)
    if not (math.isfinite(s) and s > 0):
        raise ValueError(f"spacing must be a finite number > 0 m, got {spacing!r}")
    if not (math.isfinite(d) and d > 0):
        raise ValueError(f"d must be a finite number > 0 m, got {d!r}")
    names = [f"f{i}" for i in range(1, n + 1)]
    links: list[Link] = []
    if type == "column":
        for i, name in enumerate(names):
            ref = LEADER if i == 0 else names[i - 1]
            links.append(Link(name, (ref,), "l-psi", (s, math.pi)))
    elif type in ("line", "wedge"):
        left, right = (
            (math.pi / 2, -math.pi / 2) if type == "line" else (3 * math.pi / 4, -3 * math.pi / 4)
        )
        for i, name in enumerate(names):
            ref = LEADER if i < 2 else names[i - 2]
            links.append(Link(name, (ref,), "l-psi", (s, left if i % 2 == 0 else right)))
    elif type == "diamond":
        if n % 3:
            raise ValueError(
                f"a diamond pattern groups its robots in threes (left, right, back); n must be "
                f"a multiple of 3 (3, 6, 9, ...), got {n}"
            )
        if not s > 2 * d:
            raise ValueError(
                f"a diamond needs spacing > 2 d = {2 * d:g} m (below sqrt(2) d the back robot's "
                f"two circles meet ahead of the left and right robots), got {s:g} m"
            )
        back = diamond_distance(s, d)
        front = LEADER
        for g in range(n // 3):
            a, b, c = names[3 * g : 3 * g + 3]
            links.append(Link(a, (front,), "l-psi", (s, 3 * math.pi / 4)))
            links.append(Link(b, (front,), "l-psi", (s, -3 * math.pi / 4)))
            links.append(Link(c, (a, b), "l-l", (back, back)))
            front = c
    else:  # circle-around
        radius = circle_radius(n, s)
        for k, name in enumerate(names):
            links.append(
                Link(name, (LEADER,), "l-psi", (radius, _wrap(math.pi + 2 * math.pi * k / n)))
            )
    return links


# --------------------------------------------------------------------------- geometry
def circle_points(
    ca: ArrayLike, cb: ArrayLike, la: float, lb: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Where the circles ``(ca, la)`` and ``(cb, lb)`` meet (vectorised over leading axes).

    The link's view of :func:`formation_mpc.core.geometry.circle_intersections`.

    Args:
        ca: Centre of the first circle (robot ``a``), ``(..., 2)``.
        cb: Centre of the second circle (robot ``b``), ``(..., 2)``.
        la: Radius about ``a`` (m).
        lb: Radius about ``b`` (m).

    Returns:
        ``(left, right, sine, gap)``: the point on the left of the line from ``a`` to ``b``
        and the one on its right (``(..., 2)``; where the circles do not meet, the nearest
        point on the line of centres), ``|sin|`` of the angle at that point between the
        directions to ``a`` and ``b`` (0 where they touch or do not meet), and how far they
        miss (m; ``<= 0`` where they meet).
    """
    return circle_intersections(ca, cb, la, lb)


def choose_side(left: ArrayLike, right: ArrayLike, heading: float) -> int:
    """``+1`` (left) or ``-1`` (right): the point further behind along ``heading``.

    On a tie (within ``1e-9`` m) the left point is taken.
    """
    e = np.array([math.cos(heading), math.sin(heading)])
    behind_left = float(np.dot(np.asarray(left, dtype=float), e))
    behind_right = float(np.dot(np.asarray(right, dtype=float), e))
    return -1 if behind_right < behind_left - 1e-9 else 1


def _graph(links: Sequence[Link] | FormationGraph) -> FormationGraph:
    return links if isinstance(links, FormationGraph) else FormationGraph(tuple(links))


def ll_problem(lk: Link, ca: ArrayLike, cb: ArrayLike) -> str:
    """Why an l-l link cannot be placed with its refs' centres at ``ca``, ``cb`` ("" if it can).

    The refs' centres are those of the steady state (every robot heading as the leader).
    """
    ca = np.asarray(ca, dtype=float)
    cb = np.asarray(cb, dtype=float)
    la, lb = lk.desired
    a, b = lk.refs
    D = float(np.hypot(*(cb - ca)))
    scale = max(la, lb, D)
    shown = f"l = [{la:.6g}, {lb:.6g}] m"
    where = "in the steady state (every robot heading as the leader)"
    if D <= 1e-12 * scale:
        return (
            f"{a} and {b} sit on top of each other {where}, so the two distances fix nothing "
            f"of {lk.follower}'s place; link {lk.follower} to two robots that stand apart"
        )
    _, _, sine, gap = circle_points(ca, cb, la, lb)
    if float(gap) > 1e-12 * scale:
        return (
            f"no place for {lk.follower}: {a} and {b} stand {D:.6g} m apart {where}, and "
            f"{shown} from their centres cannot meet; allowed: |l_a - l_b| <= {D:.6g} m <= "
            f"l_a + l_b"
        )
    if float(sine) < LL_SINGULARITY:
        return (
            f"degenerate link: the two circles touch, so {lk.follower}'s hand point is "
            f"collinear with {a}'s and {b}'s centres {where}: G is singular and the distances "
            f"cannot steer {lk.follower} sideways; change {shown} so that "
            f"|l_a - l_b| < {D:.6g} m < l_a + l_b"
        )
    return ""


def pattern_slots(
    links: Sequence[Link] | FormationGraph, leader_pose: ArrayLike, d: float
) -> NDArray[np.float64]:
    """Slot poses of the followers when every robot heads as the leader.

    The links are composed from the leader outwards (each follower after the robots it
    follows); see the module notes for the geometry and the side an l-l link takes.

    Args:
        links: The links (or a :class:`~formation_mpc.team.FormationGraph`).
        leader_pose: The leader's pose ``[x, y, theta]``.
        d: Hand-point offset (m).

    Returns:
        ``(n, 3)`` rows ``[x, y, theta]`` of the followers' centres, in the order of the
        links.

    Raises:
        ConfigurationError: If the graph is invalid, or an l-l link cannot be placed (its
            circles miss or touch, or its two refs coincide); the field is
            ``followers.<name>.l``.
    """
    graph = _graph(links)
    x0, y0, th = (float(v) for v in np.asarray(leader_pose, dtype=float).reshape(3))
    e = np.array([math.cos(th), math.sin(th)])
    centres: dict[str, NDArray[np.float64]] = {LEADER: np.array([x0, y0])}
    for name in graph.order:
        lk = graph.link(name)
        if lk.kind == "l-psi":
            l, psi = lk.desired
            hand = centres[lk.refs[0]] + l * np.array([math.cos(th + psi), math.sin(th + psi)])
        else:
            ca, cb = centres[lk.refs[0]], centres[lk.refs[1]]
            why = ll_problem(lk, ca, cb)
            if why:
                raise ConfigurationError(f"followers.{name}.l", why)
            left, right, _, _ = circle_points(ca, cb, *lk.desired)
            hand = left if choose_side(left, right, th) > 0 else right
        centres[name] = hand - d * e
    return np.array([[*centres[n], th] for n in graph.names], dtype=float).reshape(-1, 3)


#: :func:`slot_sides` prefers no side where the two intersections' distances back differ by
#: at most this share of their distance apart.
SIDE_TIE = 0.1


def slot_sides(links: Sequence[Link] | FormationGraph, d: float) -> dict[str, int]:
    """The side of its refs' line each l-l link's slot is on: ``+1`` left, ``-1`` right.

    The side :func:`pattern_slots` places the follower on (the intersection behind), seen
    along the line from ref ``a``'s centre to ref ``b``'s. A follower whose two distances are
    met on either side keeps this one (see
    :attr:`~formation_mpc.mpc.controller.FormationMPC.side`), so that one started nearer the
    mirror image of its slot still goes to its slot.

    Args:
        links: The links (or a :class:`~formation_mpc.team.FormationGraph`).
        d: Hand-point offset (m).

    Only where "behind" tells the two intersections apart: where they are about as far
    back as each other (refs one behind the other along the heading: their distance along
    it within a tenth of their distance apart), which one is the slot is the user's choice,
    and the follower keeps the side it starts on.

    Returns:
        The l-l links' followers and their sides; empty when the slots cannot be placed
        (:func:`pattern_slots` raises), and without a follower whose two intersections are
        about as far back.
    """
    graph = _graph(links)
    try:
        slots = pattern_slots(graph, (0.0, 0.0, 0.0), d)
    except ConfigurationError:
        return {}
    centres = {LEADER: np.zeros(2)} | {n: slots[i, :2] for i, n in enumerate(graph.names)}
    sides: dict[str, int] = {}
    for name in graph.names:
        lk = graph.link(name)
        if lk.kind != "l-l":
            continue
        a, b = centres[lk.refs[0]], centres[lk.refs[1]]
        left, right, _, _ = circle_points(a, b, *lk.desired)
        if abs(left[0] - right[0]) <= SIDE_TIE * float(np.hypot(*(left - right))):
            continue  # neither is behind (or they are one point): no side to prefer
        sides[name] = choose_side(left, right, 0.0)  # pattern_slots' choice, heading along +x
    return sides
