"""Concrete virtual leaders: analytic curves, splines through waypoints, recorded paths.

Every leader gives its position and its first two time derivatives in closed form (or from a
spline's own polynomial pieces), so heading, speed and turn rate come from
:class:`~formation_mpc.leaders.base.Leader` without finite differences. All
:meth:`derivatives` methods are vectorised: times of shape ``(n,)`` give three float arrays of
shape ``(n, 2)``.

:func:`make_leader` builds a leader from a plain mapping such as a scenario file's ``leader``
section, and :data:`LEADER_PARAMETERS` lists which keys each kind of path takes.
"""

from __future__ import annotations

import csv
import math
import numbers
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline, PPoly

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.leaders.base import Leader

__all__ = [
    "LEADER_PARAMETERS",
    "Circle",
    "Lemniscate",
    "Line",
    "RecordedPath",
    "Sinusoid",
    "Waypoints",
    "make_leader",
]

Derivatives = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


# --------------------------------------------------------------------------- validation


def _error(name: str, problem: str) -> ConfigurationError:
    return ConfigurationError(f"leader.{name}", problem)


def _real(name: str, value: Any) -> float:
    """``value`` as a finite float, or a ``ConfigurationError`` naming ``leader.<name>``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _error(name, f"must be a number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise _error(name, f"must be finite, got {out}")
    return out


def _positive(name: str, value: Any, unit: str) -> float:
    """``value`` as a finite float > 0; the message names the unit."""
    out = _real(name, value)
    if out <= 0:
        raise _error(name, f"must be > 0 {unit}, got {out:g}")
    return out


def _nonzero(name: str, value: Any) -> float:
    out = _real(name, value)
    if out == 0:
        raise _error(name, "must not be 0 (its sign sets the direction of travel)")
    return out


def _pair(name: str, value: Any) -> tuple[float, float]:
    """``value`` as a finite ``(x, y)`` pair."""
    if isinstance(value, str | bytes):
        raise _error(name, f"must be a pair [x, y] of numbers, got {value!r}")
    try:
        items = list(value)
    except TypeError:
        raise _error(name, f"must be a pair [x, y] of numbers, got {value!r}") from None
    if len(items) != 2:
        raise _error(name, f"must be a pair [x, y] of numbers, got {len(items)} values")
    x, y = (_real(f"{name}[{i}]", v) for i, v in enumerate(items))
    return (x, y)


def _times(t: ArrayLike) -> NDArray[np.float64]:
    return np.asarray(t, dtype=float).reshape(-1)


def _stack(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """Columns ``x`` and ``y`` side by side (both 1-D arrays of the same length)."""
    out = np.empty((len(x), 2))
    out[:, 0] = x
    out[:, 1] = y
    return out


# --------------------------------------------------------------------------- analytic paths


@dataclass(frozen=True, kw_only=True)
class Circle(Leader):
    """A circle travelled at constant angular rate.

    ``x = cx + radius cos(rate t + phase)``, ``y = cy + radius sin(rate t + phase)``, so the
    speed is ``radius |rate|`` and the turn rate is ``rate`` (negative ``rate`` runs
    clockwise). The paper's circle is ``Circle(radius=0.8, rate=0.5)`` (``v = 0.4``,
    ``w = 0.5``).

    Attributes:
        center: Centre ``(cx, cy)``.
        radius: Radius, ``> 0``.
        rate: Angular rate in rad/s, nonzero; its sign is the direction of travel.
        phase: Polar angle of the leader at ``t = 0``.
    """

    center: tuple[float, float] = (0.0, 0.0)
    radius: float
    rate: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _pair("center", self.center))
        object.__setattr__(self, "radius", _positive("radius", self.radius, "m"))
        object.__setattr__(self, "rate", _nonzero("rate", self.rate))
        object.__setattr__(self, "phase", _real("phase", self.phase))

    def derivatives(self, t: ArrayLike) -> Derivatives:
        """Position, velocity and acceleration at times ``t`` (each ``(n, 2)``)."""
        ang = self.rate * _times(t) + self.phase
        c, s = np.cos(ang), np.sin(ang)
        r, k = self.radius, self.rate
        p = _stack(self.center[0] + r * c, self.center[1] + r * s)
        dp = _stack(-r * k * s, r * k * c)
        ddp = _stack(-r * k * k * c, -r * k * k * s)
        return p, dp, ddp


@dataclass(frozen=True)
class Sinusoid(Leader):
    """A sine wave advancing at constant speed along ``x``.

    ``x = x0 + speed t``, ``y = y0 + amplitude sin(wavenumber x)``. ``speed`` is the
    ``x``-velocity; the path speed is ``speed sqrt(1 + (amplitude wavenumber
    cos(wavenumber x))^2)``. The paper's sinusoid ``x = t/5 + pi/5``,
    ``y = sin(t/5 + pi/5)`` is ``Sinusoid(x0=pi/5, speed=0.2, amplitude=1, wavenumber=1)``.

    Attributes:
        x0: ``x`` at ``t = 0``.
        speed: ``dx/dt``, ``> 0``.
        amplitude: Amplitude of the wave in ``y``.
        wavenumber: Angular wavenumber in rad per unit of ``x``.
        y0: Centre line of the wave.
    """

    x0: float
    speed: float
    amplitude: float
    wavenumber: float
    y0: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "x0", _real("x0", self.x0))
        object.__setattr__(self, "speed", _positive("speed", self.speed, "m/s"))
        object.__setattr__(self, "amplitude", _real("amplitude", self.amplitude))
        object.__setattr__(self, "wavenumber", _real("wavenumber", self.wavenumber))
        object.__setattr__(self, "y0", _real("y0", self.y0))

    def derivatives(self, t: ArrayLike) -> Derivatives:
        """Position, velocity and acceleration at times ``t`` (each ``(n, 2)``)."""
        tt = _times(t)
        a, k, v = self.amplitude, self.wavenumber, self.speed
        x = self.x0 + v * tt
        s, c = np.sin(k * x), np.cos(k * x)
        zeros = np.zeros_like(tt)
        p = _stack(x, self.y0 + a * s)
        dp = _stack(np.full_like(tt, v), a * k * v * c)
        ddp = _stack(zeros, -a * k * k * v * v * s)
        return p, dp, ddp


@dataclass(frozen=True, kw_only=True)
class Line(Leader):
    """A straight line at constant speed: ``p = start + speed t (cos heading, sin heading)``.

    Attributes:
        start: Position at ``t = 0``.
        heading: Direction of travel in rad.
        speed: Speed, ``> 0``.
    """

    start: tuple[float, float] = (0.0, 0.0)
    heading: float
    speed: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _pair("start", self.start))
        object.__setattr__(self, "heading", _real("heading", self.heading))
        object.__setattr__(self, "speed", _positive("speed", self.speed, "m/s"))

    def derivatives(self, t: ArrayLike) -> Derivatives:
        """Position, velocity and acceleration at times ``t`` (each ``(n, 2)``)."""
        tt = _times(t)
        ux, uy = math.cos(self.heading), math.sin(self.heading)
        d = self.speed * tt
        p = _stack(self.start[0] + d * ux, self.start[1] + d * uy)
        dp = _stack(np.full_like(tt, self.speed * ux), np.full_like(tt, self.speed * uy))
        ddp = np.zeros((tt.size, 2))
        return p, dp, ddp


@dataclass(frozen=True, kw_only=True)
class Lemniscate(Leader):
    """A figure eight (lemniscate of Gerono) travelled at constant parameter rate.

    With ``u = rate t + phase``: ``x = cx + size sin(u)``, ``y = cy + size sin(u) cos(u)``.
    The path is ``2 size`` wide and ``size`` tall, one lap takes ``2 pi / |rate|``, and the
    speed ``size |rate| sqrt(cos(u)^2 + cos(2u)^2)`` never drops below
    ``size |rate| sqrt(7) / 4``.

    Attributes:
        center: Crossing point ``(cx, cy)``.
        size: Half-width, ``> 0``.
        rate: Parameter rate in rad/s, nonzero; its sign is the direction of travel.
        phase: Parameter ``u`` at ``t = 0``.
    """

    center: tuple[float, float] = (0.0, 0.0)
    size: float
    rate: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _pair("center", self.center))
        object.__setattr__(self, "size", _positive("size", self.size, "m"))
        object.__setattr__(self, "rate", _nonzero("rate", self.rate))
        object.__setattr__(self, "phase", _real("phase", self.phase))

    def derivatives(self, t: ArrayLike) -> Derivatives:
        """Position, velocity and acceleration at times ``t`` (each ``(n, 2)``)."""
        u = self.rate * _times(t) + self.phase
        a, k = self.size, self.rate
        s1, c1 = np.sin(u), np.cos(u)
        s2, c2 = np.sin(2 * u), np.cos(2 * u)
        # y = a sin(u) cos(u) = (a/2) sin(2u).
        p = _stack(self.center[0] + a * s1, self.center[1] + 0.5 * a * s2)
        dp = _stack(a * k * c1, a * k * c2)
        ddp = _stack(-a * k * k * s1, -2 * a * k * k * s2)
        return p, dp, ddp


# --------------------------------------------------------------------------- waypoints

# Arc length is integrated with an 8-point Gauss-Legendre rule on each of _SUBDIV
# sub-intervals of every spline piece; |P'| is smooth inside a piece, so the table of
# arc lengths is accurate to rounding for any reasonable set of points.
_SUBDIV = 16
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
# In the chord-length parameter |P'| is about 1; a spline that slows below this has a
# cusp or near-reversal, where the arc-length parametrisation has unbounded curvature.
_MIN_PARAM_SPEED = 1e-3


@dataclass(frozen=True)
class Waypoints(Leader):
    """A smooth (C2) spline through waypoints, followed at constant speed.

    The curve is a cubic spline ``P(u)`` in the cumulative chord length ``u``: periodic when
    ``closed``, otherwise natural (zero curvature at both ends); through two points it is the
    straight segment. It is re-parametrised by arc length ``s`` (arc length integrated
    numerically, then inverted by Newton's method to rounding accuracy) and followed with
    ``s = speed t``, so ``|p'(t)| = speed``, ``p' = speed P_s`` and ``p'' = speed^2 P_ss``.

    The first waypoint is reached at ``t = 0`` and the others at :attr:`knot_times`. A
    closed path loops forever (period ``length / speed``, returning from the last waypoint
    to the first). An open path continues straight along its final tangent at the same speed
    after ``t = length / speed``, and likewise is extended straight back along its initial
    tangent for ``t < 0``; the natural end conditions make these joins C2 (the turn rate is
    zero at the ends).

    Attributes:
        points: Waypoints ``(x, y)``, at least 2 (3 distinct ones if ``closed``), no two
            consecutive ones equal. For a closed path a final point equal to the first one
            is accepted and dropped.
        speed: Speed along the path, ``> 0``.
        closed: Whether the path returns to its first point and loops.
    """

    points: tuple[tuple[float, float], ...]
    speed: float
    closed: bool = False
    _spline: CubicSpline = field(init=False, repr=False, compare=False)
    _d1: PPoly = field(init=False, repr=False, compare=False)
    _d2: PPoly = field(init=False, repr=False, compare=False)
    _u_grid: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _s_grid: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _s_knots: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.closed, bool | np.bool_):
            raise _error("closed", f"must be true or false, got {self.closed!r}")
        object.__setattr__(self, "closed", bool(self.closed))
        object.__setattr__(self, "speed", _positive("speed", self.speed, "m/s"))
        pts = self._validated_points()
        object.__setattr__(self, "points", tuple((float(x), float(y)) for x, y in pts))

        if self.closed and len(pts) > 1 and np.array_equal(pts[0], pts[-1]):
            pts = pts[:-1]
        if self.closed and len(np.unique(pts, axis=0)) < 3:
            raise _error("points", "a closed path needs at least 3 distinct points")
        knots = np.vstack([pts, pts[:1]]) if self.closed else pts
        chord = np.hypot(*np.diff(knots, axis=0).T)
        bad = np.flatnonzero(chord == 0)
        if bad.size:
            i = int(bad[0])
            j = (i + 1) % len(pts)
            raise _error(f"points[{j}]", f"repeats points[{i}]; neighbouring points must differ")
        u = np.concatenate([[0.0], np.cumsum(chord)])
        spline = CubicSpline(u, knots, bc_type="periodic" if self.closed else "natural", axis=0)
        d1, d2 = spline.derivative(1), spline.derivative(2)
        object.__setattr__(self, "_spline", spline)
        object.__setattr__(self, "_d1", d1)
        object.__setattr__(self, "_d2", d2)

        # Fine grid in u and the arc length at its nodes.
        frac = np.linspace(0.0, 1.0, _SUBDIV + 1)[:-1]
        u_grid = np.concatenate(
            [(u[:-1, None] + frac[None, :] * np.diff(u)[:, None]).ravel(), u[-1:]]
        )
        lo, hi = u_grid[:-1], u_grid[1:]
        half = 0.5 * (hi - lo)
        nodes = (lo + half)[:, None] + half[:, None] * _GL_X[None, :]
        param_speed = self._param_speed(nodes)
        ds = half * (param_speed @ _GL_W)
        s_grid = np.concatenate([[0.0], np.cumsum(ds)])
        slowest = min(float(param_speed.min()), float(self._param_speed(u_grid).min()))
        # A reversal between grid nodes (the tangent turning by more than a right angle from
        # one node to the next, a sixteenth of a chord apart) is a cusp the speeds at the
        # nodes can miss: a path back and forth along one line passes through zero speed.
        tangents = d1(u_grid)
        reverses = bool(np.any(np.sum(tangents[:-1] * tangents[1:], axis=1) < 0.0))
        if slowest < _MIN_PARAM_SPEED or reverses:
            raise _error(
                "points",
                "the spline through these points (nearly) stops and turns back, which makes "
                "a cusp; spread the points more evenly or remove back-tracking ones",
            )
        object.__setattr__(self, "_u_grid", u_grid)
        object.__setattr__(self, "_s_grid", s_grid)
        object.__setattr__(self, "_s_knots", s_grid[::_SUBDIV][: len(pts)].copy())

    def _validated_points(self) -> NDArray[np.float64]:
        value = self.points
        if isinstance(value, str | bytes):
            raise _error("points", f"must be a list of [x, y] pairs, got {value!r}")
        try:
            items = list(value)
        except TypeError:
            raise _error("points", f"must be a list of [x, y] pairs, got {value!r}") from None
        if len(items) < 2:
            raise _error("points", f"needs at least 2 points, got {len(items)}")
        return np.array([_pair(f"points[{i}]", p) for i, p in enumerate(items)], dtype=float)

    def _param_speed(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        d: NDArray[np.float64] = self._d1(u)
        return np.hypot(d[..., 0], d[..., 1])

    @property
    def length(self) -> float:
        """Arc length of the path from the first point to the last (or once round)."""
        return float(self._s_grid[-1])

    @property
    def duration(self) -> float:
        """Time to travel :attr:`length` (the period of a closed path)."""
        return self.length / self.speed

    @property
    def knot_times(self) -> NDArray[np.float64]:
        """Times at which the leader passes each of :attr:`points` (first lap)."""
        return self._s_knots / self.speed

    def _u_of_s(self, s: NDArray[np.float64]) -> NDArray[np.float64]:
        """Spline parameter at arc lengths ``s`` in ``[0, length]``."""
        ug, sg = self._u_grid, self._s_grid
        i = np.clip(np.searchsorted(sg, s, side="right") - 1, 0, sg.size - 2)
        ua, ub, sa, sb = ug[i], ug[i + 1], sg[i], sg[i + 1]
        u = ua + (s - sa) / (sb - sa) * (ub - ua)
        tol = 4 * np.finfo(float).eps * max(self.length, 1.0)
        for _ in range(10):
            half = 0.5 * (u - ua)
            nodes = (ua + half)[:, None] + half[:, None] * _GL_X[None, :]
            residual = sa + half * (self._param_speed(nodes) @ _GL_W) - s
            u = np.clip(u - residual / self._param_speed(u), ua, ub)
            if residual.size == 0 or np.max(np.abs(residual)) <= tol:
                break
        return u

    def derivatives(self, t: ArrayLike) -> Derivatives:
        """Position, velocity and acceleration at times ``t`` (each ``(n, 2)``)."""
        s = self.speed * _times(t)
        length = self.length
        s_in = np.mod(s, length) if self.closed else np.clip(s, 0.0, length)
        u = self._u_of_s(s_in)
        p = self._spline(u)
        d1, d2 = self._d1(u), self._d2(u)
        g = np.hypot(d1[:, 0], d1[:, 1])[:, None]
        tangent = d1 / g
        # Curvature vector P_ss: the part of P'' normal to the tangent, over |P'|^2.
        p_ss = (d2 - tangent * np.sum(tangent * d2, axis=1, keepdims=True)) / g**2
        dp = self.speed * tangent
        ddp = self.speed**2 * p_ss
        if not self.closed:
            outside = s != s_in
            p[outside] += (s - s_in)[outside, None] * tangent[outside]
            ddp[outside] = 0.0
        return p, dp, ddp


# --------------------------------------------------------------------------- recorded path


@dataclass(frozen=True, repr=False)
class RecordedPath(Leader):
    """A path recorded as timed positions, interpolated by a C2 cubic spline in time.

    ``x(t)`` and ``y(t)`` are not-a-knot cubic splines through the samples, so velocity and
    acceleration are the spline's own derivatives. Outside ``[t[0], t[-1]]`` the leader moves
    in a straight line with the velocity it had at the nearer end (the acceleration, and so
    the turn rate, drops to zero there).

    Attributes:
        t: Sample times, strictly increasing, at least 4.
        x: ``x`` at each time.
        y: ``y`` at each time.
    """

    t: tuple[float, ...]
    x: tuple[float, ...]
    y: tuple[float, ...]
    _spline: CubicSpline = field(init=False, repr=False, compare=False)
    _d1: PPoly = field(init=False, repr=False, compare=False)
    _d2: PPoly = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        cols = {}
        for name in ("t", "x", "y"):
            try:
                arr = np.asarray(getattr(self, name), dtype=float)
            except (TypeError, ValueError):
                raise _error(name, "must be a list of numbers") from None
            if arr.ndim != 1:
                raise _error(name, f"must be a 1-D list of numbers, got shape {arr.shape}")
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise _error(name, f"must be finite, got {arr[bad[0]]} at index {bad[0]}")
            cols[name] = arr
        t = cols["t"]
        if t.size < 4:
            raise _error("t", f"needs at least 4 samples, got {t.size}")
        for name in ("x", "y"):
            if cols[name].size != t.size:
                raise _error(name, f"has {cols[name].size} values but t has {t.size}")
        steps = np.diff(t)
        if np.any(steps <= 0):
            i = int(np.flatnonzero(steps <= 0)[0])
            raise _error(
                "t",
                f"must be strictly increasing, got t[{i}]={t[i]:g} then t[{i + 1}]={t[i + 1]:g}",
            )
        for name, arr in cols.items():
            object.__setattr__(self, name, tuple(arr.tolist()))
        spline = CubicSpline(t, np.column_stack([cols["x"], cols["y"]]), bc_type="not-a-knot")
        object.__setattr__(self, "_spline", spline)
        object.__setattr__(self, "_d1", spline.derivative(1))
        object.__setattr__(self, "_d2", spline.derivative(2))

    def __repr__(self) -> str:
        return f"RecordedPath(<{len(self.t)} samples, t in [{self.t[0]:g}, {self.t[-1]:g}]>)"

    @classmethod
    def from_csv(cls, path: str | os.PathLike[str]) -> RecordedPath:
        """Read a recorded path from a CSV file with header columns ``t``, ``x``, ``y``.

        Other columns are ignored, as are blank lines.

        Args:
            path: The CSV file.

        Returns:
            The path through the file's samples.

        Raises:
            ConfigurationError: (a ``ValueError``) naming the file and the problem: it cannot
                be read, a column is missing or repeated, a value is not a number, or the
                samples are ones :class:`RecordedPath` rejects.
        """
        where = os.fspath(path)
        if os.path.isdir(path):
            raise ConfigurationError("leader.file", f"{where}: is a folder, expected a CSV file")
        try:
            # utf-8-sig: a byte-order mark (spreadsheets write one) is not part of the header
            with open(path, newline="", encoding="utf-8-sig") as fh:
                rows = [
                    (n, r)
                    for n, r in enumerate(csv.reader(fh), start=1)
                    if any(c.strip() for c in r)
                ]
        except (OSError, UnicodeDecodeError) as err:
            raise ConfigurationError("leader.file", f"{where}: cannot be read: {err}") from err
        if not rows:
            raise ConfigurationError("leader.file", f"{where}: is empty, expected a header t,x,y")
        header = [c.strip() for c in rows[0][1]]
        index = {}
        for name in ("t", "x", "y"):
            count = header.count(name)
            if count == 0:
                raise ConfigurationError(
                    "leader.file", f"{where}: missing column {name!r} (header is {header})"
                )
            if count > 1:
                raise ConfigurationError("leader.file", f"{where}: column {name!r} repeated")
            index[name] = header.index(name)
        data: dict[str, list[float]] = {"t": [], "x": [], "y": []}
        for lineno, row in rows[1:]:
            for name, col in index.items():
                cell = row[col].strip() if col < len(row) else ""
                try:
                    value = float(cell)
                except ValueError:
                    raise ConfigurationError(
                        "leader.file",
                        f"{where}: line {lineno}, column {name!r}: not a number: {cell!r}",
                    ) from None
                if not math.isfinite(value):  # named by its line, as a cell of text is
                    raise ConfigurationError(
                        "leader.file",
                        f"{where}: line {lineno}, column {name!r}: must be finite, got {cell!r}",
                    )
                data[name].append(value)
        lines = [lineno for lineno, _ in rows[1:]]
        t = data["t"]
        for k in range(1, len(t)):
            if not t[k] > t[k - 1]:  # named by its line too, not only as "t"
                raise ConfigurationError(
                    "leader.file",
                    f"{where}: line {lines[k]}, column 't': {t[k]:g} s does not come after "
                    f"{t[k - 1]:g} s (line {lines[k - 1]}); the times must increase",
                )
        try:
            return cls(t=tuple(data["t"]), x=tuple(data["x"]), y=tuple(data["y"]))
        except ConfigurationError as err:
            raise ConfigurationError("leader.file", f"{where}: {err}") from err

    def derivatives(self, t: ArrayLike) -> Derivatives:
        """Position, velocity and acceleration at times ``t`` (each ``(n, 2)``)."""
        tt = _times(t)
        tc = np.clip(tt, self.t[0], self.t[-1])
        p = self._spline(tc)
        dp = self._d1(tc)
        ddp = self._d2(tc)
        outside = tt != tc
        p[outside] += (tt - tc)[outside, None] * dp[outside]
        ddp[outside] = 0.0
        return p, dp, ddp


# --------------------------------------------------------------------------- factory

LEADER_PARAMETERS: Mapping[str, tuple[tuple[str, ...], tuple[str, ...]]] = MappingProxyType(
    {
        "circle": (("radius", "rate"), ("center", "phase")),
        "sinusoid": (("x0", "speed", "amplitude", "wavenumber"), ("y0",)),
        "line": (("heading", "speed"), ("start",)),
        "lemniscate": (("size", "rate"), ("center", "phase")),
        "waypoints": (("points", "speed"), ("closed",)),
        "csv": (("file",), ()),
    }
)
"""Path name -> ``(required keys, optional keys)`` of its spec (besides ``"path"``)."""

_CLASSES: Mapping[str, type[Leader]] = MappingProxyType(
    {
        "circle": Circle,
        "sinusoid": Sinusoid,
        "line": Line,
        "lemniscate": Lemniscate,
        "waypoints": Waypoints,
    }
)


def make_leader(
    spec: Mapping[str, Any], *, base_dir: str | os.PathLike[str] | None = None
) -> Leader:
    """Build a leader from a plain mapping, e.g. a scenario's ``leader`` section.

    ``spec["path"]`` picks the kind (a key of :data:`LEADER_PARAMETERS`); the other keys are
    the dataclass fields of that kind, for example
    ``{"path": "circle", "center": [0, 0], "radius": 0.8, "rate": 0.5}``. For ``"csv"`` the
    only key is ``"file"``, read by :meth:`RecordedPath.from_csv`.

    Args:
        spec: The mapping.
        base_dir: Directory a relative ``"file"`` is taken from (default: the working
            directory).

    Returns:
        The leader.

    Raises:
        ConfigurationError: (a ``ValueError``) naming ``leader.<key>`` for an unknown
            path, an unknown or missing key, or an invalid value.
    """
    if not isinstance(spec, Mapping):
        raise ConfigurationError("leader", f"must be a mapping, got {type(spec).__name__}")
    allowed = ", ".join(LEADER_PARAMETERS)
    if "path" not in spec:
        raise _error("path", f"required; one of {allowed}")
    kind = spec["path"]
    if not isinstance(kind, str) or kind not in LEADER_PARAMETERS:
        raise _error("path", f"unknown path {kind!r}; allowed: {allowed}")
    required, optional = LEADER_PARAMETERS[kind]
    keys = [k for k in spec if k != "path"]
    for key in keys:
        if key not in required and key not in optional:
            raise _error(
                str(key),
                f"unknown key for path {kind!r}; allowed: {', '.join(required + optional)}",
            )
    for key in required:
        if key not in spec:
            raise _error(key, f"required for path {kind!r}")
    if kind == "csv":
        file = spec["file"]
        if not isinstance(file, str | os.PathLike):
            raise _error("file", f"must be a file path, got {file!r}")
        where = Path(file)
        if base_dir is not None and not where.is_absolute():
            where = Path(base_dir) / where
        return RecordedPath.from_csv(where)
    return _CLASSES[kind](**{k: spec[k] for k in keys})
