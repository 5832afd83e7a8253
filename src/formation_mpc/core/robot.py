"""Differential-drive (unicycle) robots: kinematics, hand point, exact stepping, limits.

The pose of a robot is ``[x, y, theta]`` and its input ``[v, w]`` (paper eq. 1)::

    x' = v cos(theta),  y' = v sin(theta),  theta' = w

Every numeric function here accepts a single pose of shape ``(3,)`` or a stack of poses of
shape ``(n, 3)`` (inputs ``(2,)`` or ``(n, 2)``) and returns the same leading shape.
:func:`arc_step_sym` is the same exact step written in CasADi expressions for the optimizer.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TypeVar

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_mpc.core.errors import ConfigurationError

__all__ = [
    "RobotSpec",
    "arc_step",
    "arc_step_sym",
    "hand_point",
    "measured_poses",
    "measured_time",
    "unicycle_rhs",
    "wrap_to_pi",
]

#: Below this |w * dt / 2| the exact arc uses its Taylor series instead of sin(a)/a.
_SINC_SWITCH = 1e-4

#: A CasADi expression type: a function of one returns the same type.
_Sym = TypeVar("_Sym", ca.SX, ca.MX)


@dataclass(frozen=True)
class RobotSpec:
    """Physical parameters and input limits of a differential-drive robot.

    Attributes:
        d: Distance (m) of the hand point ahead of the wheel-axle centre; must be > 0.
        v_max: Largest forward speed (m/s); the smallest is ``v_min``.
        w_max: Largest turn rate magnitude (rad/s).
        v_min: Smallest forward speed (m/s); the paper's robots do not reverse (0).
    """

    d: float = 0.1
    v_max: float = 0.8
    w_max: float = float(np.pi / 2)
    v_min: float = 0.0

    def __post_init__(self) -> None:
        for name in ("d", "v_max", "w_max", "v_min"):
            value = getattr(self, name)
            if isinstance(value, bool | np.bool_) or not isinstance(
                value, int | float | np.integer | np.floating
            ):
                raise ConfigurationError(f"robot.{name}", f"must be a number, got {value!r}")
            if not np.isfinite(value):
                raise ConfigurationError(f"robot.{name}", f"must be a finite number, got {value!r}")
        if self.d <= 0:
            raise ConfigurationError("robot.d", f"hand-point offset must be > 0 m, got {self.d}")
        if self.v_max <= 0:
            raise ConfigurationError("robot.v_max", f"must be > 0 m/s, got {self.v_max}")
        if self.w_max <= 0:
            raise ConfigurationError("robot.w_max", f"must be > 0 rad/s, got {self.w_max}")
        if not self.v_min < self.v_max:
            raise ConfigurationError(
                "robot.v_min", f"must be below v_max={self.v_max}, got {self.v_min}"
            )

    @functools.cached_property
    def _bounds(self) -> NDArray[np.float64]:
        bounds = np.array([[self.v_min, -self.w_max], [self.v_max, self.w_max]])
        bounds.setflags(write=False)
        return bounds

    @property
    def lower(self) -> NDArray[np.float64]:
        """Lower input bound ``[v_min, -w_max]``."""
        return np.array([self.v_min, -self.w_max])

    @property
    def upper(self) -> NDArray[np.float64]:
        """Upper input bound ``[v_max, w_max]``."""
        return np.array([self.v_max, self.w_max])

    def saturate(self, u: ArrayLike) -> NDArray[np.float64]:
        """Clip inputs ``[v, w]`` (shape ``(2,)`` or ``(n, 2)``) into the box ``U``.

        Non-finite entries become 0 (a stop on that channel) before clipping (so ``v_min``
        if that is above 0), so the result is always a command a robot may be sent,
        whatever produced ``u``.
        """
        arr = np.array(u, dtype=float, order="C")  # C order: the reshape below is a view
        bad = ~np.isfinite(arr)
        if bad.any():
            arr[bad] = 0.0
        flat = arr.reshape(-1, 2)
        np.clip(flat, self._bounds[0], self._bounds[1], out=flat)
        return arr

    def contains(self, u: ArrayLike, tol: float = 0.0) -> bool:
        """Whether every input pair in ``u`` lies in ``U`` (inflated by ``tol``)."""
        flat = np.asarray(u, dtype=float).reshape(-1, 2)
        if not np.all(np.isfinite(flat)):
            return False
        return bool(
            np.all(flat[:, 0] >= self.v_min - tol)
            and np.all(flat[:, 0] <= self.v_max + tol)
            and np.all(np.abs(flat[:, 1]) <= self.w_max + tol)
        )


def measured_poses(poses: ArrayLike, n: int, field: str = "poses") -> NDArray[np.float64]:
    """``n`` measured poses as an ``(n, 3)`` array, or a :class:`ConfigurationError`.

    Accepted: shape ``(n, 3)``, or ``(3 n,)`` (poses one after another). Any other shape is
    refused, also one with the right number of values, such as the transpose ``(3, n)``:
    reshaped, it would scramble the poses. Non-finite values pass (a lost measurement is
    the controller's fallback to handle, not an argument error).
    """
    try:
        arr = np.asarray(poses, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(field, f"must be numbers, shape ({n}, 3): {exc}") from None
    if arr.shape not in ((n, 3), (3 * n,)):
        raise ConfigurationError(
            field, f"expected shape ({n}, 3) for {n} follower(s), got {arr.shape}"
        )
    return arr.reshape(n, 3)


def measured_time(t: object, field: str = "t") -> float:
    """``t`` as a finite number of seconds, or a :class:`ConfigurationError`."""
    if isinstance(t, bool):
        raise ConfigurationError(field, f"must be a time in s, got {t!r}")
    try:
        value = float(t)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ConfigurationError(field, f"must be a time in s, got {t!r}") from None
    if not np.isfinite(value):
        raise ConfigurationError(field, f"must be finite, got {value}")
    return value


def wrap_to_pi(angle: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles into ``(-pi, pi]``."""
    a = np.asarray(angle, dtype=float)
    wrapped = np.mod(a + np.pi, 2.0 * np.pi) - np.pi
    return np.where(wrapped == -np.pi, np.pi, wrapped)


def unicycle_rhs(pose: ArrayLike, u: ArrayLike) -> NDArray[np.float64]:
    """Time derivative of pose(s) under input(s) ``u`` (paper eq. 1)."""
    p = np.asarray(pose, dtype=float)
    uu = np.asarray(u, dtype=float)
    th = p[..., 2]
    v = uu[..., 0]
    w = uu[..., 1]
    return np.stack([v * np.cos(th), v * np.sin(th), w], axis=-1)


def hand_point(pose: ArrayLike, d: float) -> NDArray[np.float64]:
    """Hand point ``(x + d cos theta, y + d sin theta)`` of pose(s)."""
    p = np.asarray(pose, dtype=float)
    th = p[..., 2]
    return np.stack([p[..., 0] + d * np.cos(th), p[..., 1] + d * np.sin(th)], axis=-1)


def _sinc_half(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``sin(a)/a`` with its Taylor series near zero (no division by zero)."""
    small = np.abs(a) < _SINC_SWITCH
    safe = np.where(small, 1.0, a)
    return np.where(small, 1.0 - a * a / 6.0, np.sin(safe) / safe)


def arc_step(pose: ArrayLike, u: ArrayLike, dt: float) -> NDArray[np.float64]:
    """Exact pose(s) after holding a constant input for ``dt`` seconds.

    The robot drives a circular arc of turn ``w * dt`` (a straight line when ``w = 0``); the
    chord has length ``v * dt * sinc(w dt / 2)`` and points along the mid-arc heading. The
    returned heading is not wrapped, so headings stay continuous along a trajectory.
    """
    p = np.asarray(pose, dtype=float)
    uu = np.asarray(u, dtype=float)
    th = p[..., 2]
    v = uu[..., 0]
    w = uu[..., 1]
    half = 0.5 * w * dt
    chord = v * dt * _sinc_half(half)
    mid = th + half
    return np.stack(
        [p[..., 0] + chord * np.cos(mid), p[..., 1] + chord * np.sin(mid), th + w * dt],
        axis=-1,
    )


def arc_step_sym(pose: _Sym, u: _Sym, dt: float | _Sym) -> _Sym:
    """:func:`arc_step` for one robot in CasADi expressions (``pose`` 3x1, ``u`` 2x1).

    Both branches of the ``sin(a)/a`` switch are finite everywhere, so derivatives are
    finite at ``w = 0`` too.
    """
    th = pose[2]
    v = u[0]
    w = u[1]
    half = 0.5 * w * dt
    small = ca.fabs(half) < _SINC_SWITCH
    safe = ca.if_else(small, 1.0, half)
    sinc = ca.if_else(small, 1.0 - half * half / 6.0, ca.sin(safe) / safe)
    chord = v * dt * sinc
    mid = th + half
    return ca.vertcat(pose[0] + chord * ca.cos(mid), pose[1] + chord * ca.sin(mid), th + w * dt)
