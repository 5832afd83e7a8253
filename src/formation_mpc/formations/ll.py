"""The l-l model (paper eq. 5-7, corrected in MODEL_NOTES).

Follower ``j`` keeps ``l_ij`` and ``psi_ij`` to the leader ``i``; follower ``k`` keeps
``l_ik`` to the leader and ``l_jk`` to ``j``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.formations.base import FormationModel, SymbolicParts, bearing_error

__all__ = ["LLModel", "l_jk_outside", "l_jk_range"]


def l_jk_range(l_ij: float, l_ik: float, d: float) -> tuple[float, float]:
    """The values of ``l_jk`` some placement of the robots gives, ``(lo, hi)`` (m).

    ``j``'s centre is its hand point less ``d`` along its heading, so as that heading turns
    it lies ``|l_ij - d|`` to ``l_ij + d`` from the leader; ``k``'s hand point, ``l_ik``
    from the leader, is then ``lo`` to ``hi`` from ``j``'s centre.
    """
    near, far = abs(l_ij - d), l_ij + d
    return max(0.0, l_ik - far, near - l_ik), l_ik + far


def l_jk_outside(l_ij: float, l_ik: float, l_jk: float, d: float) -> tuple[float, float] | None:
    """:func:`l_jk_range` if ``l_jk`` lies outside it (with a rounding slack), else None."""
    lo, hi = l_jk_range(l_ij, l_ik, d)
    slack = 1e-12 * (l_ij + l_ik + l_jk + d)
    return None if lo - slack <= l_jk <= hi + slack else (lo, hi)


class LLModel(FormationModel):
    """l-l formation: ``z = [l_ij, psi_ij, l_ik, l_jk]^d - [l_ij, psi_ij, l_ik, l_jk]``.

    ``l_ij``, ``l_ik`` run from the leader's centre to the followers' hand points; ``l_jk``
    from ``j``'s centre to ``k``'s hand point. ``psi_ik`` and ``psi_jk`` are not error states;
    they follow from the poses. Inputs are ``u_jk = [v_j, w_j, v_k, w_k]``.
    """

    name = "l-l"
    n_followers = 2
    state_names = ("l_ij", "psi_ij", "l_ik", "l_jk")
    angle_states = (False, True, False, False)

    def _check_desired(self, desired: NDArray[np.float64], d: float) -> None:
        """Refuse an ``l_jk`` that no placement gives (:func:`l_jk_outside`)."""
        l_ij, _, l_ik, l_jk = (float(v) for v in desired)
        if (out := l_jk_outside(l_ij, l_ik, l_jk, d)) is not None:
            lo, hi = out
            raise ConfigurationError(
                "desired",
                f"no placement of the robots gives l_jk = {l_jk:g} m with l_ij = {l_ij:g} m, "
                f"l_ik = {l_ik:g} m and d = {d:g} m; allowed: {lo:.4g} <= l_jk <= {hi:.4g} m",
            )

    def symbolic(
        self, leader: ca.SX, poses: ca.SX, leader_u: ca.SX, desired: ca.SX
    ) -> SymbolicParts:
        """See :meth:`FormationModel.symbolic`."""
        d = self.d
        xi, yi, thi = leader[0], leader[1], leader[2]
        xj, yj, thj = poses[0], poses[1], poses[2]
        xk, yk, thk = poses[3], poses[4], poses[5]
        hjx, hjy = xj + d * ca.cos(thj), yj + d * ca.sin(thj)
        hkx, hky = xk + d * ca.cos(thk), yk + d * ca.sin(thk)
        # leader -> j's hand point
        dx, dy = hjx - xi, hjy - yi
        l_ij = ca.sqrt(dx * dx + dy * dy)
        psi_ij = desired[1] + bearing_error(dx, dy, thi, desired[1])
        # leader -> k's hand point
        ex, ey = hkx - xi, hky - yi
        l_ik = ca.sqrt(ex * ex + ey * ey)
        psi_ik = ca.atan2(ey, ex) - thi
        # j's centre -> k's hand point
        fx, fy = hkx - xj, hky - yj
        l_jk = ca.sqrt(fx * fx + fy * fy)
        psi_jk = ca.atan2(fy, fx) - thj
        g_ij = thi - thj + psi_ij
        g_ik = thi - thk + psi_ik
        g_jk = thj - thk + psi_jk
        G = ca.vertcat(
            ca.horzcat(ca.cos(g_ij), d * ca.sin(g_ij), 0, 0),
            ca.horzcat(-ca.sin(g_ij) / l_ij, d * ca.cos(g_ij) / l_ij, 0, 0),
            ca.horzcat(0, 0, ca.cos(g_ik), d * ca.sin(g_ik)),
            ca.horzcat(-ca.cos(psi_jk), 0, ca.cos(g_jk), d * ca.sin(g_jk)),
        )
        F = ca.vertcat(
            ca.horzcat(ca.cos(psi_ij), 0),
            ca.horzcat(-ca.sin(psi_ij) / l_ij, 1),
            ca.horzcat(ca.cos(psi_ik), 0),
            ca.horzcat(0, 0),
        )
        z = desired - ca.vertcat(l_ij, psi_ij, l_ik, l_jk)
        w_i = leader_u[1]
        region = ca.vertcat(
            z[0] * ca.cos(psi_ij) + z[2] * ca.cos(psi_ik),
            -z[1] * ca.sin(psi_ij),
            z[1] * w_i,
        )
        return SymbolicParts(
            states=ca.vertcat(l_ij, psi_ij, l_ik, l_jk),
            G=G,
            F=F,
            region=region,
            singularity=ca.sin(g_jk - g_ik) / l_ij,
        )
