"""Closing the gaps between obstacles that no plan can pass, for the soft avoidance terms.

Two circular obstacles closer, edge to edge, than a robot's plan may pass (its clearance on
both sides) form a wall with a pocket in it: between them the two soft penalties balance,
and a follower whose link pulls it towards the far side is drawn into the gap and held
there, facing a wall it cannot cross (the robots do not reverse), while the formation
drives on. Measured on formations drawn at random through obstacle fields, such a robot
stayed caught until the end of the run, 6 and 11 m from its slot.

:func:`bridge_gaps` fills each such gap with circles along the segment between the two
centres, their radii running from one obstacle's to the other's, so that the pair acts as
one convex-like obstacle that the plans go around. Only the MPC's soft terms see the
fillers; the safety filter and every report keep to the obstacles as given.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["bridge_gaps"]


def bridge_gaps(obstacles: ArrayLike, passage: float, spacing: float = 0.5) -> NDArray[np.float64]:
    """The obstacles, followed by filler circles in every gap narrower than ``passage``.

    Args:
        obstacles: ``(m, 3)`` rows ``x, y, radius`` (m).
        passage: Width (m) a plan needs between two obstacles' edges; pairs with a smaller
            gap (overlapping ones included) are bridged, unless one contains the other.
        spacing: Distance between fillers, as a fraction of the smaller radius of the pair
            grown by half the passage (the clearance a plan keeps from each edge): the
            boundary the plans see dips between two fillers by about ``spacing^2 / 8`` of
            that radius (3% at 0.5), and a tiny obstacle does not call for hundreds of
            fillers.

    Returns:
        ``(m + k, 3)``: the obstacles unchanged, then the ``k`` fillers, pair by pair in the
        order of the obstacles.
    """
    ob = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    parts = [ob]
    for i in range(len(ob)):
        for j in range(i + 1, len(ob)):
            (xi, yi, ri), (xj, yj, rj) = ob[i], ob[j]
            dist = float(np.hypot(xj - xi, yj - yi))
            small = min(ri, rj)
            if dist - ri - rj >= passage or dist <= abs(ri - rj) or small <= 0:
                continue
            k = int(np.ceil(dist / (spacing * (small + 0.5 * passage)))) - 1
            if k < 1:
                continue
            f = np.arange(1, k + 1) / (k + 1)
            parts.append(
                np.column_stack([xi + f * (xj - xi), yi + f * (yj - yi), ri + f * (rj - ri)])
            )
    return np.vstack(parts)
