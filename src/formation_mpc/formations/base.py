"""The shared machinery of a leader-following formation model.

A model is written once, in CasADi expressions of the leader's pose, the followers' poses,
the inputs and the desired pattern. The same expressions become CasADi functions that the
optimizer embeds symbolically and that the simulator and the tests call numerically, so the
controller and its checks can never drift apart.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_mpc.core.errors import ConfigurationError, SingularGeometryError

__all__ = ["FormationModel", "SymbolicParts", "check_stability_condition"]


@dataclass(frozen=True)
class SymbolicParts:
    """The expressions a concrete model defines (all CasADi SX).

    Attributes:
        states: Formation states (``l``, ``psi``, ...), bearings wrapped near their desired
            value.
        G: Input matrix of the followers (``nz x nu``).
        F: Input matrix of the leader (``nz x 2``).
        region: Terminal-region constraint values ``h``; the region is ``h <= 0``.
        singularity: A scalar that is zero where ``G`` is singular (its determinant up to
            a positive factor), used to refuse the terminal law there.
    """

    states: ca.SX
    G: ca.SX
    F: ca.SX
    region: ca.SX
    singularity: ca.SX


def bearing_error(dx: ca.SX, dy: ca.SX, theta: ca.SX, desired: ca.SX) -> ca.SX:
    """``psi - psi_d`` wrapped into ``(-pi, pi]`` for the vector ``(dx, dy)``.

    The bearing is seen from a robot of heading ``theta``; one smooth ``atan2`` with no
    branch near the desired value.
    """
    rot = theta + desired
    c = ca.cos(rot)
    s = ca.sin(rot)
    return ca.atan2(-s * dx + c * dy, c * dx + s * dy)


def check_stability_condition(
    P: ArrayLike, S: ArrayLike, K: ArrayLike, tol: float = 1e-12
) -> NDArray[np.float64]:
    """Check the paper's matrix condition ``P - (S K + K S) / 2 <= 0`` (eq. 18, 24).

    Args:
        P: Stage weight (diagonal given as a vector, or a square matrix).
        S: Terminal weight, same form.
        K: Terminal-controller gains, same form.
        tol: Largest eigenvalue still accepted as zero.

    Returns:
        The eigenvalues of ``P - (S K + K S) / 2``, all ``<= tol``.

    Raises:
        ConfigurationError: If a weight is not positive or the matrix has a positive
            eigenvalue; the message names the eigenvalue and what to change.
    """
    mats = {}
    for name, value in (("P", P), ("S", S), ("K", K)):
        arr = np.asarray(value, dtype=float)
        mat = np.diag(arr) if arr.ndim == 1 else arr
        if mat.ndim != 2 or mat.shape[0] != mat.shape[1]:
            raise ConfigurationError(
                f"mpc.{name}", f"must be a vector or square matrix, got shape {arr.shape}"
            )
        if not np.all(np.isfinite(mat)):
            raise ConfigurationError(f"mpc.{name}", "must contain finite numbers only")
        sym = 0.5 * (mat + mat.T)
        if np.min(np.linalg.eigvalsh(sym)) <= 0:
            raise ConfigurationError(
                f"mpc.{name}", f"must be positive definite, got {arr.tolist()}"
            )
        mats[name] = mat
    shapes = {m.shape for m in mats.values()}
    if len(shapes) != 1:
        raise ConfigurationError("mpc", f"P, S and K must have one size, got {sorted(shapes)}")
    Pm, Sm, Km = mats["P"], mats["S"], mats["K"]
    M = Pm - 0.5 * (Sm @ Km + Km @ Sm)
    eig, vec = np.linalg.eigh(0.5 * (M + M.T))
    if eig[-1] > tol:
        worst = int(np.argmax(np.abs(vec[:, -1])))
        raise ConfigurationError(
            "mpc.P",
            f"stability condition P - (SK+KS)/2 <= 0 fails: eigenvalue {eig[-1]:.4g} > 0, "
            f"mostly along state {worst}; lower P[{worst}] or raise S[{worst}]*K[{worst}] "
            f"(diagonal case: need P_i <= S_i*K_i)",
        )
    return eig


class FormationModel(ABC):
    """A leader-following formation model (l-psi or l-l).

    Poses are passed as arrays: the leader's ``(3,)``, the followers' ``(n_followers, 3)``;
    inputs as ``(2,)`` for the leader and ``(n_followers, 2)`` (or flat ``(nu,)``) for the
    followers. Symbolic functions take flat column vectors in the same order.

    Attributes:
        name: ``"l-psi"`` or ``"l-l"``.
        d: Hand-point offset of the followers (m).
        desired: Desired formation states, in the order of :attr:`state_names`.
    """

    name: str = ""
    n_followers: int = 0
    #: Robots the followers keep their pattern to (1: the leader; 2 for a two-distance link).
    n_refs: int = 1
    #: Number of terminal-region constraints.
    n_region: int = 3
    state_names: tuple[str, ...] = ()
    #: Which formation states are angles (rad); the others are distances (m).
    angle_states: tuple[bool, ...] = ()
    #: A model whose pattern holds two mirror-image slots (a two-distance link) keeps its
    #: follower this far (m) on its slot's side of the reference line (see
    #: :meth:`side_offset`, ``MPCProblem.side_held``); 0: no such term.
    side_margin: float = 0.0
    #: The weight of that term (per m^2 s).
    side_weight: float = 0.0
    #: Over how much (m) onto the other side of the line the term's return gate ramps from
    #: 0 to 1 (``MPCProblem.side_residual``).
    return_ramp: float = 0.1

    def side_gate(self, leader: ca.SX, desired: ca.SX) -> ca.SX:
        """Where the side-keeping term acts, from 0 (not at all) to 1 (fully; the default)."""
        return ca.SX(1.0)

    def side_offset(self, leader: ca.SX, poses: ca.SX) -> ca.SX | None:
        """Signed offset (m) of the follower from the line its mirror-image slots share.

        ``None`` for a model with one slot (the default). A model with :attr:`side_margin`
        returns it for the problem's side-keeping term.
        """
        return None

    def __init__(self, d: float, desired: ArrayLike) -> None:
        """Check ``d`` and the desired pattern, and build the model's functions.

        Raises:
            ConfigurationError: ``d`` is not > 0; ``desired`` has the wrong size, a value
                that is not finite, or a separation (a distance state) that is not > 0; or
                no placement of the robots gives the pattern (l-l: an ``l_jk`` out of
                :func:`~formation_mpc.formations.ll.l_jk_range`).
        """
        if isinstance(d, bool) or not isinstance(d, int | float | np.number):
            raise ConfigurationError("robot.d", f"hand-point offset must be a number, got {d!r}")
        if not (np.isfinite(d) and d > 0):
            raise ConfigurationError("robot.d", f"hand-point offset must be > 0 m, got {d}")
        try:
            des = np.asarray(desired, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ConfigurationError(
                "desired",
                f"{self.name} needs {self.nz} numbers {self.state_names}, got {desired!r}",
            ) from None
        if des.shape != (self.nz,):
            raise ConfigurationError(
                "formation", f"{self.name} needs {self.nz} desired values {self.state_names}"
            )
        for state, value, is_angle in zip(self.state_names, des, self.angle_states, strict=True):
            if not np.isfinite(value):
                raise ConfigurationError("desired", f"{state} must be finite, got {value}")
            if not is_angle and value <= 0:
                raise ConfigurationError(
                    "desired", f"{state} is a separation and must be > 0 m, got {value:g}"
                )
        self._check_desired(des, float(d))
        self.d = float(d)
        self.desired = des
        self._build_functions()

    def _check_desired(self, desired: NDArray[np.float64], d: float) -> None:
        """Refuse a pattern no placement of the robots gives (a model's own rule; none here).

        Raises:
            ConfigurationError: The pattern cannot be held.
        """
        del desired, d  # the base model accepts every pattern its value checks pass

    # ----------------------------------------------------------------- sizes
    @property
    def nz(self) -> int:
        """Number of formation error states."""
        return len(self.state_names)

    @property
    def nu(self) -> int:
        """Number of follower inputs (two per follower)."""
        return 2 * self.n_followers

    # ---------------------------------------------------------- definitions
    @abstractmethod
    def symbolic(
        self, leader: ca.SX, poses: ca.SX, leader_u: ca.SX, desired: ca.SX
    ) -> SymbolicParts:
        """The model's expressions.

        Args:
            leader: Leader pose (3x1).
            poses: Followers' poses stacked (3 n_followers x 1).
            leader_u: Leader input ``[v_i, w_i]`` (used by the terminal region).
            desired: Desired formation states (nz x 1).
        """

    def _build_functions(self) -> None:
        leader = ca.SX.sym("leader", 3 * self.n_refs)
        poses = ca.SX.sym("poses", 3 * self.n_followers)
        leader_u = ca.SX.sym("leader_u", 2 * self.n_refs)
        desired = ca.SX.sym("desired", self.nz)
        u = ca.SX.sym("u", self.nu)
        parts = self.symbolic(leader, poses, leader_u, desired)
        z = desired - parts.states
        zdot = -parts.G @ u + parts.F @ leader_u
        geo = [leader, poses, desired]
        self.states_fn = ca.Function(
            "states", geo, [parts.states], ["leader", "poses", "desired"], ["s"]
        )
        self.error_fn = ca.Function("error", geo, [z], ["leader", "poses", "desired"], ["z"])
        self.G_fn = ca.Function("G", [leader, poses, desired], [parts.G])
        self.F_fn = ca.Function("F", [leader, poses, desired], [parts.F])
        self.zdot_fn = ca.Function(
            "zdot",
            [leader, poses, u, leader_u, desired],
            [zdot],
            ["leader", "poses", "u", "leader_u", "desired"],
            ["zdot"],
        )
        self.region_fn = ca.Function(
            "region",
            [leader, poses, leader_u, desired],
            [parts.region],
            ["leader", "poses", "leader_u", "desired"],
            ["h"],
        )
        self.singularity_fn = ca.Function(
            "singularity", [leader, poses, desired], [parts.singularity]
        )

    # -------------------------------------------------------- numeric access
    def _args(
        self, leader: ArrayLike, poses: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        lp = np.asarray(leader, dtype=float).reshape(3 * self.n_refs)
        fp = np.asarray(poses, dtype=float).reshape(3 * self.n_followers)
        return lp, fp

    def states(self, leader: ArrayLike, poses: ArrayLike) -> NDArray[np.float64]:
        """Formation states (``l_ij, psi_ij, ...``) measured from the poses."""
        lp, fp = self._args(leader, poses)
        return np.asarray(self.states_fn(lp, fp, self.desired)).reshape(-1)

    def error(self, leader: ArrayLike, poses: ArrayLike) -> NDArray[np.float64]:
        """Formation error ``z = desired - actual`` (eq. 2, 5)."""
        lp, fp = self._args(leader, poses)
        return np.asarray(self.error_fn(lp, fp, self.desired)).reshape(-1)

    def G(self, leader: ArrayLike, poses: ArrayLike) -> NDArray[np.float64]:
        """Followers' input matrix ``G`` at the given poses."""
        lp, fp = self._args(leader, poses)
        return np.asarray(self.G_fn(lp, fp, self.desired))

    def F(self, leader: ArrayLike, poses: ArrayLike) -> NDArray[np.float64]:
        """Leader's input matrix ``F`` at the given poses."""
        lp, fp = self._args(leader, poses)
        return np.asarray(self.F_fn(lp, fp, self.desired))

    def zdot(
        self, leader: ArrayLike, poses: ArrayLike, u: ArrayLike, leader_u: ArrayLike
    ) -> NDArray[np.float64]:
        """Error dynamics ``z' = -G u + F u_i`` (eq. 3, 6)."""
        lp, fp = self._args(leader, poses)
        uu = np.asarray(u, dtype=float).reshape(self.nu)
        ui = np.asarray(leader_u, dtype=float).reshape(2 * self.n_refs)
        return np.asarray(self.zdot_fn(lp, fp, uu, ui, self.desired)).reshape(-1)

    def terminal_region(
        self, leader: ArrayLike, poses: ArrayLike, leader_u: ArrayLike
    ) -> NDArray[np.float64]:
        """Terminal-region constraint values ``h`` (eq. 21, 27); inside means ``h <= 0``."""
        lp, fp = self._args(leader, poses)
        ui = np.asarray(leader_u, dtype=float).reshape(2 * self.n_refs)
        return np.asarray(self.region_fn(lp, fp, ui, self.desired)).reshape(-1)

    def in_terminal_region(
        self, leader: ArrayLike, poses: ArrayLike, leader_u: ArrayLike, tol: float = 1e-9
    ) -> bool:
        """Whether the state lies in the terminal region (within ``tol``)."""
        return bool(np.all(self.terminal_region(leader, poses, leader_u) <= tol))

    def terminal_control(
        self, leader: ArrayLike, poses: ArrayLike, K: ArrayLike, min_singularity: float = 1e-6
    ) -> NDArray[np.float64]:
        """The virtual terminal controller ``u = G^-1 K z`` (eq. 16, 22), unsaturated.

        Returns:
            Follower inputs, shape ``(n_followers, 2)``.

        Raises:
            SingularGeometryError: Where ``G`` is singular or nearly so.
        """
        lp, fp = self._args(leader, poses)
        sing = float(self.singularity_fn(lp, fp, self.desired))
        if not np.isfinite(sing) or abs(sing) < min_singularity:
            raise SingularGeometryError(
                f"{self.name}: G is singular at this state (indicator {sing:.3g}); "
                "the terminal controller u = G^-1 K z is undefined here"
            )
        Gm = self.G(lp, fp)
        Km = np.asarray(K, dtype=float)
        Km = np.diag(Km) if Km.ndim == 1 else Km
        z = self.error(lp, fp)
        u = np.asarray(np.linalg.solve(Gm, Km @ z), dtype=np.float64)
        if not np.all(np.isfinite(u)):
            raise SingularGeometryError(f"{self.name}: terminal controller gave non-finite input")
        return u.reshape(self.n_followers, 2)
