"""The Gauss-Newton QP of one SQP iteration in its sparse, stage-wise (multiple-shooting) form.

The dense path (:meth:`~formation_mpc.mpc.problem.MPCProblem.qp_fn`) condenses the
problem: the residuals are differentiated with respect to the inputs through the whole
prediction, so the QP's matrices, and the C code that forms them, grow with ``N^2`` to
``N^3``. Here the predicted states of the interval ends are QP variables as well, tied to the
inputs by the linearised dynamics of each interval:

    w = [du_0, dx_1, du_1, ..., dx_{N-1}, du_{N-1}, sigma, dx_N, s]
    dx_{k+1} = A_k dx_k + B_k du_k                (the first state is measured: dx_0 = 0)

The states are the prediction of the current inputs (the same closed-form arcs), so the
dynamics hold with no defect and eliminating ``dx`` gives back the dense QP exactly: both
paths take the same step from the same plan, up to the QP solvers' tolerances, and the SQP
around them (its line search on the inputs, its merit, its iteration cap) is the same code.
What differs is how the QP is formed and solved: each interval's residuals (its Simpson
nodes at the middle and the end, with the avoidance and input-rate terms when the problem
has them), their Jacobians and the Gauss-Newton blocks come from one small function of one
interval, evaluated over all intervals (CasADi ``map``), and the QP is solved by HPIPM's
Riccati-based interior-point method, so the work and the generated code grow linearly with
``N``.

The terminal region's slacks (the elastic, exact-l1 form of the dense path) become the last
stage's extra states ``s``, set by extra inputs ``sigma`` of the interval before (HPIPM's
stages couple only neighbouring variables): ``h + dh/dx dx_N - s <= 0``, ``s >= 0``, cost
``rho * s + reg * s^2``. With an input-rate penalty the previous input is carried as a state,
so that each interval's residuals depend on its own variables only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from formation_mpc.core.robot import arc_step_sym

if TYPE_CHECKING:
    from formation_mpc.mpc.problem import MPCProblem

__all__ = ["ShootingQP", "StageLayout"]


@dataclass(frozen=True)
class StageLayout:
    """Sizes of the stage-wise QP, in HPIPM's terms.

    Attributes:
        N: Number of intervals.
        nx: States per stage, ``N + 1`` entries (the first 0: the measured state is fixed).
        nu: Inputs per stage, ``N + 1`` entries (the last 0).
        ng: General constraints per stage (the terminal region's at the last stage).
    """

    N: int
    nx: tuple[int, ...]
    nu: tuple[int, ...]
    ng: tuple[int, ...]

    @property
    def n_w(self) -> int:
        """Number of QP variables."""
        return sum(self.nx) + sum(self.nu)

    @property
    def n_a(self) -> int:
        """Number of QP constraint rows (dynamics, then the stage's general constraints)."""
        return sum(self.nx[1:]) + sum(self.ng)

    def offsets(self) -> tuple[list[int], list[int]]:
        """Where each stage's states and inputs start in ``w``."""
        xo, uo, off = [], [], 0
        for k in range(self.N + 1):
            xo.append(off)
            off += self.nx[k]
            uo.append(off)
            off += self.nu[k]
        return xo, uo


class _Assembly:
    """Triplets ``(row, col, source index)`` of a sparse matrix, then its MX expression."""

    def __init__(self, n_rows: int, n_cols: int) -> None:
        self.n_rows, self.n_cols = n_rows, n_cols
        self.entries: dict[tuple[int, int], int] = {}

    def block(self, r0: int, c0: int, rows: int, cols: int, src0: int, keep: Any = None) -> None:
        """A ``rows x cols`` block stored column-major from ``src0`` of the source vector."""
        for j in range(cols):
            for i in range(rows):
                if keep is None or keep(i, j):
                    self.entries[(r0 + i, c0 + j)] = src0 + j * rows + i

    def diagonal(self, r0: int, c0: int, n: int, src: int, step: int = 0) -> None:
        """``n`` diagonal entries from ``src`` (every one from ``src`` when ``step`` is 0)."""
        for i in range(n):
            self.entries[(r0 + i, c0 + i)] = src + step * i

    def build(self, source: ca.MX) -> ca.MX:
        """The matrix whose entries are the named entries of ``source``."""
        keys = sorted(self.entries, key=lambda rc: (rc[1], rc[0]))
        rows = [r for r, _ in keys]
        cols = [c for _, c in keys]
        sp = ca.Sparsity.triplet(self.n_rows, self.n_cols, rows, cols)
        return ca.MX(sp, source[[self.entries[k] for k in keys]])


class ShootingQP:
    """The stage-wise Gauss-Newton QP of an :class:`~formation_mpc.mpc.problem.MPCProblem`.

    Args:
        problem: The problem (its model, robot, settings, avoidance and parameter layout).

    Attributes:
        layout: The QP's stage sizes.
        stage_fn: ``(x, u, q, reg) -> (x_next, r, A, B, H_k, g_k)``: one interval's
            prediction, residuals, dynamics Jacobians and Gauss-Newton blocks.
        terminal_fn: ``(x_N, q_N) -> (r_N, H_N, g_N, h, dh/dx)``.
        data_fn: ``(u, p, reg, rho) -> (H, g, A, lba, uba, lbx, ubx, gJ)``: the QP in the
            variables ``w``, and ``gJ``, the cost's gradient part of ``g`` (without the
            slacks' penalty), for the line search's directional derivative.
        u_index: Positions of the inputs ``du`` in ``w``.
    """

    def __init__(self, problem: MPCProblem) -> None:
        self.problem = problem
        m = problem.model
        self.nf, self.nu, self.nz, self.nr = m.n_followers, m.nu, m.nz, m.n_refs
        self.rate = np.sqrt(
            np.tile(np.asarray(problem.settings.rate_weight, dtype=float), self.nf) * problem.dt
        )
        self.has_rate = bool(np.any(self.rate > 0))
        self.n_pose = 3 * self.nf
        self.nx = self.n_pose + (self.nu if self.has_rate else 0)
        self.nh = problem.n_h
        N = problem.N
        nx_list = [0] + [self.nx] * (N - 1) + [self.nx + self.nh]
        nu_list = [self.nu] * (N - 1) + [self.nu + self.nh, 0]
        ng_list = [0] * N + [self.nh]
        self.layout = StageLayout(N, tuple(nx_list), tuple(nu_list), tuple(ng_list))
        self._build_stage()
        self._build_terminal()
        self._build_data()

    # ---------------------------------------------------------------- stages
    def _stage_params(self) -> int:
        """Length of one interval's parameter column ``q``."""
        prob = self.problem
        side = 2 if prob.has_side else 0  # the side held, and whether on the other one
        return 6 * self.nr + self.nz + 2 + 4 * prob.n_nb + 3 * prob.n_ob + side

    def _build_stage(self) -> None:
        prob, m = self.problem, self.problem.model
        dt, nf, nr, nz = prob.dt, self.nf, self.nr, self.nz
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        q = ca.SX.sym("q", self._stage_params())
        reg = ca.SX.sym("reg")
        lead_mid, lead_end = q[: 3 * nr], q[3 * nr : 6 * nr]
        off = 6 * nr
        desired = q[off : off + nz]
        w_mid, w_end = q[off + nz], q[off + nz + 1]
        off += nz + 2
        nb_mid = q[off : off + 2 * prob.n_nb]
        nb_end = q[off + 2 * prob.n_nb : off + 4 * prob.n_nb]
        obst = q[off + 4 * prob.n_nb : off + 4 * prob.n_nb + 3 * prob.n_ob]
        # The side kept, and that side where it is held (see MPCProblem.side_held).
        side, held = (q[-2], q[-1]) if prob.has_side else (None, None)
        poses = x[: self.n_pose]
        mids, ends = [], []
        for f in range(nf):
            pf, uf = poses[3 * f : 3 * f + 3], u[2 * f : 2 * f + 2]
            mids.append(arc_step_sym(pf, uf, dt / 2.0))
            ends.append(arc_step_sym(pf, uf, dt))
        mid, end = ca.vertcat(*mids), ca.vertcat(*ends)
        sqrtP = np.sqrt(np.asarray(prob.settings.P, dtype=float))
        r = [
            ca.sqrt(w_mid) * sqrtP * m.error_fn(lead_mid, mid, desired),
            ca.sqrt(w_end) * sqrtP * m.error_fn(lead_end, end, desired),
        ]
        if prob.avoidance is not None:
            r.append(self._avoid(mid, nb_mid, obst, w_mid))
            r.append(self._avoid(end, nb_end, obst, w_end))
        if side is not None:
            for lead, pk, w in ((lead_mid, mid, w_mid), (lead_end, end, w_end)):
                r.append(prob.side_residual(side, lead, pk, desired, w, held))
        x_next = end
        if self.has_rate:
            x_next = ca.vertcat(end, u)
        self.dyn_fn = ca.Function("fmpc_ms_dyn", [x, u], [x_next])
        if self.has_rate:
            r.append(ca.SX(self.rate) * (u - x[self.n_pose :]))
        res = ca.vertcat(*r)
        xu = ca.vertcat(x, u)
        Jw = ca.jacobian(res, xu)
        lm = ca.vertcat(ca.SX.zeros(self.nx), 2.0 * reg * ca.SX.ones(self.nu))
        H = 2.0 * (Jw.T @ Jw) + ca.diag(lm)
        self.stage_fn = ca.Function(
            "fmpc_ms_stage",
            [x, u, q, reg],
            [
                x_next,
                res,
                ca.densify(ca.jacobian(x_next, x)),
                ca.densify(ca.jacobian(x_next, u)),
                ca.densify(H),
                ca.densify(2.0 * (Jw.T @ res)),
            ],
        )

    def _avoid(self, poses: ca.SX, nb: ca.SX, obst: ca.SX, weight: ca.SX) -> ca.SX:
        """The problem's avoidance residuals, with the quadrature weight as a symbol."""
        av = self.problem.avoidance
        assert av is not None
        c = poses[:2]
        out = []
        scale = ca.sqrt(av.weight * weight)
        for j in range(self.problem.n_nb):
            dx, dy = c[0] - nb[2 * j], c[1] - nb[2 * j + 1]
            dist = ca.sqrt(dx * dx + dy * dy + 1e-12)
            out.append(scale * ca.fmax(0, av.safety_radius + av.margin - dist))
        for j in range(self.problem.n_ob):
            dx, dy = c[0] - obst[3 * j], c[1] - obst[3 * j + 1]
            dist = ca.sqrt(dx * dx + dy * dy + 1e-12)
            need = obst[3 * j + 2] + 0.5 * av.safety_radius + av.margin
            out.append(scale * ca.fmax(0, need - dist))
        return ca.vertcat(*out) if out else ca.SX(0, 1)

    def _build_terminal(self) -> None:
        prob, m, nr, nz = self.problem, self.problem.model, self.nr, self.nz
        x = ca.SX.sym("x", self.nx)
        q = ca.SX.sym("q", 5 * nr + nz)
        lead, lead_u, desired = q[: 3 * nr], q[3 * nr : 5 * nr], q[5 * nr :]
        poses = x[: self.n_pose]
        sqrtS = np.sqrt(0.5 * np.asarray(prob.settings.S, dtype=float))
        rN = sqrtS * m.error_fn(lead, poses, desired)
        JN = ca.jacobian(rN, x)
        h = m.region_fn(lead, poses, lead_u, desired) if self.nh else ca.SX(0, 1)
        self.terminal_fn = ca.Function(
            "fmpc_ms_terminal",
            [x, q],
            [
                rN,
                ca.densify(2.0 * (JN.T @ JN)),
                ca.densify(2.0 * (JN.T @ rN)),
                h,
                ca.densify(ca.jacobian(h, x)),
            ],
        )

    # ------------------------------------------------------------ assembly
    def _unpack(self, p: ca.MX) -> dict[str, ca.MX]:
        """The parameter vector's pieces as matrices, one column per quadrature instant."""
        prob = self.problem
        nf, nr, nz, nq = self.nf, self.nr, self.nz, 2 * prob.N + 1
        off = 3 * nf
        lead = ca.reshape(p[off : off + 3 * nr * nq], 3 * nr, nq)
        off += 3 * nr * nq
        lead_u = ca.reshape(p[off : off + 2 * nr * nq], 2 * nr, nq)
        off += 2 * nr * nq
        desired = p[off : off + nz]
        off += nz
        nb_n = 2 * prob.n_nb
        nb = ca.reshape(p[off : off + nb_n * nq], nb_n, nq) if nb_n else ca.MX(0, nq)
        off += nb_n * nq
        obst = p[off : off + 3 * prob.n_ob]
        off += 3 * prob.n_ob
        return {
            "poses0": p[: 3 * nf],
            "lead": lead,
            "lead_u": lead_u,
            "desired": desired,
            "nb": nb,
            "obst": obst,
            "u_last": p[off : off + prob.model.nu],
            "side_start": p[off + prob.model.nu] if prob.has_side else ca.MX(0, 1),
        }

    def _build_data(self) -> None:
        prob = self.problem
        N, nu = prob.N, self.nu
        u = ca.MX.sym("u", prob.n_u)
        p = ca.MX.sym("p", prob.n_p)
        reg = ca.MX.sym("reg")
        rho = ca.MX.sym("rho")
        parts = self._unpack(p)
        simpson = prob.quad_weights
        weights = ca.DM(np.vstack([simpson[1::2], simpson[2::2]]))
        Q = ca.vertcat(
            parts["lead"][:, 1::2],
            parts["lead"][:, 2::2],
            ca.repmat(parts["desired"], 1, N),
            weights,
            parts["nb"][:, 1::2],
            parts["nb"][:, 2::2],
            ca.repmat(parts["obst"], 1, N),
        )
        if prob.has_side:
            side, held = prob.side_held(parts["lead"][:, 0], parts["poses0"], parts["side_start"])
            Q = ca.vertcat(Q, ca.repmat(side, 1, N), ca.repmat(held, 1, N))
        x0 = ca.vertcat(parts["poses0"], parts["u_last"]) if self.has_rate else parts["poses0"]
        U = ca.reshape(u, nu, N)
        # The prediction of the current plan: one interval at a time (mapaccum), so that
        # the dynamics constraints of the QP hold with no defect.
        X = self.dyn_fn.mapaccum("fmpc_ms_sim", N, [0], [0])(x0, U)
        X_start = ca.horzcat(x0, X[:, : N - 1]) if N > 1 else x0
        stages = self.stage_fn.map("fmpc_ms_stages", "serial", N, [3], [])
        _, _, A_all, B_all, H_all, g_all = stages(X_start, U, Q, reg)
        q_term = ca.vertcat(parts["lead"][:, -1], parts["lead_u"][:, -1], parts["desired"])
        _, HN, gN, h, Jh = self.terminal_fn(X[:, N - 1], q_term)
        self.data_fn = self._assemble(u, p, reg, rho, (A_all, B_all, H_all, g_all, HN, gN, h, Jh))

    def _assemble(
        self,
        u: ca.MX,
        p: ca.MX,
        reg: ca.MX,
        rho: ca.MX,
        blocks: tuple[ca.MX, ...],
    ) -> ca.Function:
        """The sparse QP from the stages' blocks: a fixed placement of their entries."""
        prob, lay = self.problem, self.layout
        A_all, B_all, H_all, g_all, HN, gN, h, Jh = blocks
        N, nx, nu, nh, nw = prob.N, self.nx, self.nu, self.nh, self.nx + self.nu
        xo, uo = lay.offsets()
        n_w, n_a = lay.n_w, lay.n_a
        # Hessian: the stages' blocks (the first without its state rows and columns), the
        # terminal block and the slacks' regularisation.
        src_H = ca.vertcat(ca.vec(H_all), ca.vec(HN), 2.0 * reg)
        iH = _Assembly(n_w, n_w)
        for k in range(N):
            base = k * nw * nw
            if k == 0:  # no state in the first stage: its inputs' block only
                iH.block(uo[0] - nx, uo[0] - nx, nw, nw, base, lambda i, j: i >= nx and j >= nx)
            else:
                iH.block(xo[k], xo[k], nw, nw, base)
        iH.block(xo[N], xo[N], nx, nx, N * nw * nw)
        if nh:
            iH.diagonal(xo[N] + nx, xo[N] + nx, nh, N * nw * nw + nx * nx)
        H = iH.build(src_H)
        # Gradient: the stages' and the terminal gradients; the slacks' l1 penalty.
        zero_src = N * nw + nx
        src_g = ca.vertcat(ca.vec(g_all), gN, 0.0, rho)
        g_index = np.full(n_w, zero_src, dtype=int)
        for k in range(N):
            if k > 0:
                g_index[xo[k] : xo[k] + nx] = k * nw + np.arange(nx)
            g_index[uo[k] : uo[k] + nu] = k * nw + nx + np.arange(nu)
        g_index[xo[N] : xo[N] + nx] = N * nw + np.arange(nx)
        gJ = src_g[g_index.tolist()]
        if nh:
            g_index[xo[N] + nx : xo[N] + nx + nh] = zero_src + 1
        g = src_g[g_index.tolist()]
        # Constraints: each interval's dynamics, A dx + B du - dx_next = 0, with the slack
        # inputs copied into the slack states; then the linearised terminal region.
        src_A = ca.vertcat(ca.vec(A_all), ca.vec(B_all), ca.vec(Jh), -1.0, 1.0)
        n_AB = N * nx * nx + N * nx * nu
        minus_one, one = n_AB + nh * nx, n_AB + nh * nx + 1
        iA = _Assembly(n_a, n_w)
        row = 0
        for k in range(N):
            if k > 0:
                iA.block(row, xo[k], nx, nx, k * nx * nx)
            iA.block(row, uo[k], nx, nu, N * nx * nx + k * nx * nu)
            iA.diagonal(row, xo[k + 1], nx, minus_one)
            if k == N - 1 and nh:
                iA.diagonal(row + nx, uo[k] + nu, nh, one)
                iA.diagonal(row + nx, xo[N] + nx, nh, minus_one)
            row += lay.nx[k + 1]
        if nh:
            iA.block(row, xo[N], nh, nx, n_AB)
            iA.diagonal(row, xo[N] + nx, nh, minus_one)
        A = iA.build(src_A)
        lba = ca.vertcat(ca.DM.zeros(n_a - nh), -ca.DM.inf(nh))
        uba = ca.vertcat(ca.DM.zeros(n_a - nh), -h)
        # Bounds: the input box on du, the slacks >= 0, the rest free.
        src_b = ca.vertcat(prob.lbu - u, prob.ubu - u, -np.inf, np.inf, 0.0)
        n_u = prob.n_u
        lo_index = np.full(n_w, 2 * n_u, dtype=int)
        hi_index = np.full(n_w, 2 * n_u + 1, dtype=int)
        u_index = np.concatenate([np.arange(uo[k], uo[k] + nu) for k in range(N)])
        lo_index[u_index] = np.arange(n_u)
        hi_index[u_index] = n_u + np.arange(n_u)
        if nh:
            lo_index[xo[N] + nx : xo[N] + nx + nh] = 2 * n_u + 2
        lbx = src_b[lo_index.tolist()]
        ubx = src_b[hi_index.tolist()]
        self.u_index: NDArray[np.int64] = u_index
        self.H_sparsity, self.A_sparsity = H.sparsity(), A.sparsity()
        return ca.Function(
            "fmpc_ms_qp",
            [u, p, reg, rho],
            [H, g, A, lba, uba, lbx, ubx, gJ],
            ["u", "p", "reg", "rho"],
            ["H", "g", "A", "lba", "uba", "lbx", "ubx", "gJ"],
        )

    # ------------------------------------------------------------- solving
    def conic(self, plugin: str = "hpipm", options: dict[str, Any] | None = None) -> ca.Function:
        """A QP solver of this QP's sparsity: ``(H, g, A, lba, uba, lbx, ubx) -> w``.

        HPIPM is told the stage structure. The solver is wrapped so that its multipliers
        are always computed (CasADi's HPIPM interface writes them whether or not they are
        asked for, and crashes on an output left out inside a larger function).
        """
        # A QP the solver could not solve raises, so that the SQP retries the iteration with
        # its backup solver instead of taking an unfinished solution as the step.
        opts: dict[str, Any] = {"error_on_fail": True}
        lay = self.layout
        if plugin == "hpipm":
            opts.update(
                N=lay.N,
                nx=list(lay.nx),
                nu=list(lay.nu),
                ng=list(lay.ng),
                # Unbounded states are boxed at +-inf by the interface; a step of 1e4 (m, rad)
                # is far beyond any, and smaller boxes keep the interior point accurate
                # (measured: at 1e8 it stalled at its iteration limit on the paper's QPs).
                inf=1e4,
                # At most 30 interior-point iterations: the QPs here take 10 to 20; the few
                # that reach no 1e-10 residual are as good at 30 as at 100 (measured: the
                # same steps and closed loops), and the cap bounds their time (l-l, N = 10:
                # 95th percentile step 2.2 ms against 6.5 ms with 100).
                hpipm={
                    "mode": "robust",
                    "iter_max": 30,
                    "res_g_max": 1e-10,
                    "res_b_max": 1e-10,
                    "res_d_max": 1e-10,
                    "res_m_max": 1e-10,
                },
            )
        elif plugin == "qpoases":
            opts.update(printLevel="none", sparse=True)
        elif plugin == "qrqp":
            opts.update(print_iter=False, print_header=False, print_info=False)
        opts.update(options or {})
        solver = ca.conic(
            f"gn_ms_qp_{plugin}", plugin, {"h": self.H_sparsity, "a": self.A_sparsity}, opts
        )
        names = ("h", "g", "a", "lba", "uba", "lbx", "ubx")
        sp = {
            "h": self.H_sparsity,
            "a": self.A_sparsity,
            "g": ca.Sparsity.dense(lay.n_w, 1),
            "lbx": ca.Sparsity.dense(lay.n_w, 1),
            "ubx": ca.Sparsity.dense(lay.n_w, 1),
            "lba": ca.Sparsity.dense(lay.n_a, 1),
            "uba": ca.Sparsity.dense(lay.n_a, 1),
        }
        args = {k: ca.MX.sym(k, sp[k]) for k in names}
        zeros = ca.DM.zeros(lay.n_w)
        sol = solver(**args, x0=zeros, lam_x0=zeros, lam_a0=ca.DM.zeros(lay.n_a))
        return ca.Function(
            f"gn_ms_{plugin}",
            [args[k] for k in names],
            [sol["x"], sol["lam_a"], sol["lam_x"], sol["cost"]],
            list(names),
            ["x", "lam_a", "lam_x", "cost"],
        )

    def step(
        self, qp: ca.Function, data_fn: ca.Function, u: ca.MX, p: ca.MX, reg: float, rho: float
    ) -> tuple[ca.MX, ca.MX]:
        """The QP's input step ``du`` at ``u`` and the cost's derivative along it.

        ``qp`` is a solver made by :meth:`conic`.
        """
        H, g, A, lba, uba, lbx, ubx, gJ = data_fn(u, p, reg, rho)
        w = qp(H, g, A, lba, uba, lbx, ubx)[0]
        return w[self.u_index.tolist()], ca.dot(gJ, w)
