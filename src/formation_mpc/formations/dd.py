"""The two-distance link: one follower keeps distances to two reference robots.

This is the l-l model's second follower on its own, for formations in which every follower
runs its own MPC: follower ``k`` keeps ``l_ak`` from robot ``a``'s centre to its hand point
and ``l_bk`` from robot ``b``'s centre (``a`` may be the virtual leader). With ``a`` the
leader and ``b`` the follower ``j`` these are the paper's ``l_ik`` and ``l_jk``. The motion of
``a`` and ``b`` enters as known inputs::

    z' = -G u_k + F [v_a, w_a, v_b, w_b]
    G = [[cos g_ak, d sin g_ak], [cos g_bk, d sin g_bk]],  g_xk = theta_x + psi_xk - theta_k
    F = [[cos psi_ak, 0, 0, 0], [0, 0, cos psi_bk, 0]]

``det G = d sin(g_bk - g_ak)``. Under the terminal law ``u = G^-1 K z``, ``g' + L =
z'(P - SK)z + z'SF u_refs``; the terminal region ``l~_ak cos psi_ak <= 0``,
``l~_bk cos psi_bk <= 0`` makes the last term non-positive for ``v_a, v_b >= 0``, the
analogue of the paper's eq. 27. The pattern fixes ``k`` up to a mirror image across the line
through ``a`` and ``b``.

Where ``a`` and ``b`` drift further apart than ``l_ak + l_bk`` (a tight turn can do it), no
slot exists: the two mirror slots merge on the line through ``a`` and ``b``, where ``G`` is
singular and the distances no longer say on which side the follower belongs. Left to the
distances alone, the follower then sits on the line and its speed goes bang-bang as each
plan tips it to one side or the other (measured: ``v`` between 0 and 0.55 m/s from step to
step, the hand point crossing the line four times in 1 s). So the problem keeps it
:attr:`~DistanceDistanceModel.side_margin` on its slot's side (in a team, the side of the
slot behind, :func:`~formation_mpc.formations.patterns.slot_sides`, wherever it starts;
a controller given no side records the one it starts on; see
:meth:`~formation_mpc.mpc.problem.MPCProblem.side_held`),
with a soft penalty like the avoidance terms' (weight
:attr:`~DistanceDistanceModel.side_weight`), only where the slots are about to merge or
have (:meth:`~DistanceDistanceModel.side_gate`: the refs within
:attr:`~DistanceDistanceModel.side_ramp` of the distance at which the circles touch, or
beyond it). Where no slot exists the follower holds
the nearest reachable point on its own side, to which it returns once the slot exists
again. The term is zero wherever the follower is further than the margin from the line or
the slots are well apart, so a follower that obstacles or neighbours push towards the line
of a slot that exists is left to the distances (gated so: ungated, the term fought the
avoidance terms in ``team-stress-12``'s squeezes and doubled its chatter). A slot nearer
the line than the margin is held at the margin; the feasibility check warns of one
(``near_line``). Where a plan goes onto the other side of the line (towards the mirror
image of its slot, which the distances cannot tell from it), the term acts there ungated,
ramping in over :attr:`~formation_mpc.formations.base.FormationModel.return_ramp`, and
brings the follower back across the line
(:meth:`~formation_mpc.mpc.problem.MPCProblem.side_residual`).
"""

from __future__ import annotations

import casadi as ca

from formation_mpc.formations.base import FormationModel, SymbolicParts

__all__ = ["DistanceDistanceModel"]


class DistanceDistanceModel(FormationModel):
    """Two-distance link of one follower to reference robots ``a`` and ``b``."""

    name = "l-l-link"
    n_followers = 1
    n_refs = 2
    n_region = 2
    state_names = ("l_a", "l_b")
    angle_states = (False, False)
    side_margin = 0.05
    side_weight = 10.0
    #: Over how much (m) of the refs' distance before the circles touch the term ramps in.
    side_ramp = 0.1

    def side_gate(self, leader: ca.SX, desired: ca.SX) -> ca.SX:
        """1 where no slot exists (``D`` outside ``[|l_a - l_b|, l_a + l_b]``), 0 within it.

        ``D`` is the distance between the refs' centres; the gate ramps linearly over the
        last :attr:`side_ramp` before either end, where the slots are about to merge.
        """
        ex, ey = leader[3] - leader[0], leader[4] - leader[1]
        D = ca.sqrt(ex * ex + ey * ey)
        beyond = ca.fmax(D - (desired[0] + desired[1]), ca.fabs(desired[0] - desired[1]) - D)
        ramp = self.side_ramp
        return ca.fmin(1.0, ca.fmax(0.0, (beyond + ramp) / ramp))

    def side_offset(self, leader: ca.SX, poses: ca.SX) -> ca.SX:
        """Signed distance (m) of the hand point from the line ``a -> b``, left positive."""
        d = self.d
        hx = poses[0] + d * ca.cos(poses[2])
        hy = poses[1] + d * ca.sin(poses[2])
        ex, ey = leader[3] - leader[0], leader[4] - leader[1]
        norm = ca.fmax(ca.sqrt(ex * ex + ey * ey), 1e-9)  # a and b at one point: no line
        return (ex * (hy - leader[1]) - ey * (hx - leader[0])) / norm

    def symbolic(
        self, leader: ca.SX, poses: ca.SX, leader_u: ca.SX, desired: ca.SX
    ) -> SymbolicParts:
        """See :meth:`FormationModel.symbolic`; ``leader`` stacks the poses of ``a``, ``b``."""
        d = self.d
        thk = poses[2]
        hx = poses[0] + d * ca.cos(thk)
        hy = poses[1] + d * ca.sin(thk)
        ls, psis, gammas = [], [], []
        for r in range(2):
            xr, yr, thr = leader[3 * r], leader[3 * r + 1], leader[3 * r + 2]
            dx, dy = hx - xr, hy - yr
            ls.append(ca.sqrt(dx * dx + dy * dy))
            psi = ca.atan2(dy, dx) - thr
            psis.append(psi)
            gammas.append(thr + psi - thk)
        G = ca.vertcat(
            ca.horzcat(ca.cos(gammas[0]), d * ca.sin(gammas[0])),
            ca.horzcat(ca.cos(gammas[1]), d * ca.sin(gammas[1])),
        )
        F = ca.vertcat(
            ca.horzcat(ca.cos(psis[0]), 0, 0, 0),
            ca.horzcat(0, 0, ca.cos(psis[1]), 0),
        )
        z = desired - ca.vertcat(*ls)
        region = ca.vertcat(z[0] * ca.cos(psis[0]), z[1] * ca.cos(psis[1]))
        return SymbolicParts(
            states=ca.vertcat(*ls),
            G=G,
            F=F,
            region=region,
            singularity=ca.sin(gammas[1] - gammas[0]),
        )
