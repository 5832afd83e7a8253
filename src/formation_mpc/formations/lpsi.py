"""The l-psi model (paper eq. 2-4, corrected in MODEL_NOTES).

One follower ``j`` keeps a distance ``l_ij`` and a bearing ``psi_ij`` to its leader ``i``.
"""

from __future__ import annotations

import casadi as ca

from formation_mpc.formations.base import FormationModel, SymbolicParts, bearing_error

__all__ = ["LPsiModel"]


class LPsiModel(FormationModel):
    """l-psi formation: ``z = [l_ij^d - l_ij, psi_ij^d - psi_ij]``.

    ``l_ij`` is the distance from the leader's centre to the follower's hand point and
    ``psi_ij`` its bearing in the leader's frame (``pi`` is straight behind).
    """

    name = "l-psi"
    n_followers = 1
    state_names = ("l_ij", "psi_ij")
    angle_states = (False, True)

    def symbolic(
        self, leader: ca.SX, poses: ca.SX, leader_u: ca.SX, desired: ca.SX
    ) -> SymbolicParts:
        """See :meth:`FormationModel.symbolic`."""
        d = self.d
        xi, yi, thi = leader[0], leader[1], leader[2]
        thj = poses[2]
        hx = poses[0] + d * ca.cos(thj)
        hy = poses[1] + d * ca.sin(thj)
        dx, dy = hx - xi, hy - yi
        l = ca.sqrt(dx * dx + dy * dy)
        psi = desired[1] + bearing_error(dx, dy, thi, desired[1])
        gamma = thi - thj + psi
        G = ca.vertcat(
            ca.horzcat(ca.cos(gamma), d * ca.sin(gamma)),
            ca.horzcat(-ca.sin(gamma) / l, d * ca.cos(gamma) / l),
        )
        F = ca.vertcat(ca.horzcat(ca.cos(psi), 0), ca.horzcat(-ca.sin(psi) / l, 1))
        z_l = desired[0] - l
        z_psi = desired[1] - psi
        w_i = leader_u[1]
        region = ca.vertcat(z_l * ca.cos(psi), -z_psi * ca.sin(psi), z_psi * w_i)
        return SymbolicParts(states=ca.vertcat(l, psi), G=G, F=F, region=region, singularity=d / l)
