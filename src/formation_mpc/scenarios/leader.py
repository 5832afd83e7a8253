"""The ``leader`` section: one model per kind of path, and whether the leader keeps moving."""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Annotated, Literal, Union

import numpy as np
from numpy.typing import NDArray
from pydantic import (
    AfterValidator,
    BeforeValidator,
    Field,
    StrictBool,
    ValidationInfo,
    field_validator,
)
from scipy.optimize import minimize_scalar

from formation_mpc.leaders import Leader
from formation_mpc.leaders.paths import make_leader
from formation_mpc.scenarios.fields import (
    MAX_MAGNITUDE,
    MAX_SPEED,
    Angle,
    Coordinate,
    Point,
    Section,
    SignedLength,
    SpeedValue,
    TurnRate,
    fmt,
    magnitude_at_most,
    plain,
    sequence,
    to_number,
)

#: A sine wave's wavenumber (rad/m): shorter than 6 mm a wavelength is no path to follow.
Wavenumber = Annotated[
    float,
    BeforeValidator(to_number),
    AfterValidator(magnitude_at_most(1e3, "rad/m", "a wavelength of at least 6 mm")),
]

__all__ = [
    "LEADER_MODELS",
    "LEADER_PATHS",
    "MIN_LEADER_SPEED",
    "CircleLeader",
    "CsvLeader",
    "LeaderConfig",
    "LeaderSection",
    "LemniscateLeader",
    "LineLeader",
    "SinusoidLeader",
    "WaypointsLeader",
    "build_leader",
    "leader_of",
    "leader_speed_problem",
]


class CircleLeader(Section):
    """A leader on a circle: ``center + radius (cos(rate t + phase), sin(rate t + phase))``.

    Attributes:
        path: ``"circle"``.
        center: Centre ``[x, y]`` (m); default ``[0, 0]``.
        radius: Radius (m), > 0.
        rate: Angular rate (rad/s), not 0; positive runs counter-clockwise.
        phase: Angle at ``t = 0`` (rad); default 0.
    """

    path: Literal["circle"]
    center: Point = (0.0, 0.0)
    radius: SignedLength
    rate: TurnRate
    phase: Angle = 0.0


class SinusoidLeader(Section):
    """A leader on a sine wave: ``x = x0 + speed t``, ``y = y0 + amplitude sin(wavenumber x)``.

    The paper's leader is ``x0 = pi/5, speed = 0.2, amplitude = 1, wavenumber = 1``.

    Attributes:
        path: ``"sinusoid"``.
        x0: ``x`` at ``t = 0`` (m).
        speed: Speed along ``x`` (m/s), > 0.
        amplitude: Amplitude (m).
        wavenumber: Wavenumber (rad/m).
        y0: Offset of the wave's centre line (m); default 0.
    """

    path: Literal["sinusoid"]
    x0: Coordinate
    speed: SpeedValue
    amplitude: SignedLength
    wavenumber: Wavenumber
    y0: Coordinate = 0.0


class LineLeader(Section):
    """A leader on a straight line at constant speed.

    Attributes:
        path: ``"line"``.
        start: Position at ``t = 0`` (m); default ``[0, 0]``.
        heading: Direction of travel (rad).
        speed: Speed (m/s), > 0.
    """

    path: Literal["line"]
    start: Point = (0.0, 0.0)
    heading: Angle
    speed: SpeedValue


class LemniscateLeader(Section):
    """A leader on a figure-eight (lemniscate of Gerono).

    Attributes:
        path: ``"lemniscate"``.
        center: Centre ``[x, y]`` (m); default ``[0, 0]``.
        size: Half-width (m), > 0.
        rate: Angular rate of the parameter (rad/s), not 0.
        phase: Parameter at ``t = 0`` (rad); default 0.
    """

    path: Literal["lemniscate"]
    center: Point = (0.0, 0.0)
    size: SignedLength
    rate: TurnRate
    phase: Angle = 0.0


class WaypointsLeader(Section):
    """A leader through waypoints at constant speed (smoothed by the leader module).

    Attributes:
        path: ``"waypoints"``.
        points: At least two points ``[x, y]``; neighbours must differ.
        speed: Speed (m/s), > 0.
        closed: Whether the path returns to the first point; default false.
    """

    path: Literal["waypoints"]
    points: Annotated[tuple[Point, ...], BeforeValidator(sequence)]
    speed: SpeedValue
    closed: StrictBool = False


class CsvLeader(Section):
    """A recorded leader path read from a CSV file.

    Attributes:
        path: ``"csv"``.
        file: The CSV file; a relative path is taken from the scenario file's folder and
            stored resolved (absolute) when the scenario is loaded from a file.
    """

    path: Literal["csv"]
    file: str

    @field_validator("file")
    @classmethod
    def _resolve(cls, value: str, info: ValidationInfo) -> str:
        if not value.strip():
            raise ValueError("expected a file name, got an empty string")
        file = Path(value).expanduser()
        base = (info.context or {}).get("base_dir")
        if not file.is_absolute() and base is not None:
            file = Path(base) / file
        if file.is_dir():
            raise ValueError(f"{file} is a folder, expected a CSV file")
        if not file.is_file():
            where = "" if base is None else " (relative paths start at the scenario's folder)"
            raise ValueError(f"no such file: {file}{where}")
        return str(file.resolve()) if base is not None else str(file)


LeaderConfig = Annotated[
    Union[  # noqa: UP007 - a discriminated union needs the Union form here
        CircleLeader, SinusoidLeader, LineLeader, LemniscateLeader, WaypointsLeader, CsvLeader
    ],
    Field(discriminator="path"),
]
#: The leader section's model for each ``leader.path``.
LEADER_MODELS: Mapping[str, type[Section]] = MappingProxyType(
    {
        "circle": CircleLeader,
        "sinusoid": SinusoidLeader,
        "line": LineLeader,
        "lemniscate": LemniscateLeader,
        "waypoints": WaypointsLeader,
        "csv": CsvLeader,
    }
)
#: Leader paths a scenario may name.
LEADER_PATHS: tuple[str, ...] = tuple(LEADER_MODELS)
#: Any one of the leader section models.
LeaderSection = (
    CircleLeader | SinusoidLeader | LineLeader | LemniscateLeader | WaypointsLeader | CsvLeader
)


def build_leader(section: Section) -> Leader:
    """The leader of a validated leader section (:func:`~formation_mpc.leaders.make_leader`)."""
    return make_leader(plain(section.model_dump()))


def leader_of(section: object) -> Leader | None:
    """The leader of a validated leader section, or None if the section was refused."""
    return build_leader(section) if isinstance(section, Section) else None


#: Slowest the leader may move (m/s); the terminal region assumes ``v_i > 0``.
MIN_LEADER_SPEED = 1e-6


_SPEED_SAMPLES_PER_SECOND = 50
_MIN_SPEED_SAMPLES = 2001
_MAX_SPEED_SAMPLES = 20_001
_MAX_REFINED = 16


def _speeds(leader: Leader, t: NDArray[np.float64]) -> NDArray[np.float64]:
    with np.errstate(all="ignore"):
        _, dp, _ = leader.derivatives(t)
        return np.asarray(np.hypot(dp[:, 0], dp[:, 1]), dtype=float)


def _sampled(
    leader: Leader, t0: float, t1: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``(t, p, dp)``: times, positions and velocities of the leader on ``[t0, t1]``.

    At least :data:`_SPEED_SAMPLES_PER_SECOND` samples a second (at least
    :data:`_MIN_SPEED_SAMPLES`, at most :data:`_MAX_SPEED_SAMPLES`).
    """
    span = t1 - t0
    n = int(min(_MAX_SPEED_SAMPLES, max(_MIN_SPEED_SAMPLES, _SPEED_SAMPLES_PER_SECOND * span + 1)))
    t = np.linspace(t0, t1, n)
    with np.errstate(all="ignore"):
        p, dp, _ = leader.derivatives(t)
    return t, p, dp


def _slowest(
    leader: Leader, samples: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]
) -> tuple[float, float, bool]:
    """``(time, speed, finite)``: the first moment of ``samples`` the leader (nearly) stops.

    From the samples (:func:`_sampled`) it refines, with a bounded scalar search, the slowest
    sample and every interval where the velocity turns by 90 degrees or more (a stop between
    two samples), so that a recorded path halting between samples is not missed. Gives the
    first moment with speed <= :data:`MIN_LEADER_SPEED`, else the slowest one found;
    ``finite`` is False (with the first such time) if the speed is not a finite number.
    """
    t, _, dp = samples
    n = len(t)
    with np.errstate(all="ignore"):
        speed = np.hypot(dp[:, 0], dp[:, 1])
        turned = np.flatnonzero(np.sum(dp[:-1] * dp[1:], axis=1) <= 0)
    bad = np.flatnonzero(~np.isfinite(speed))
    if bad.size:
        return float(t[bad[0]]), float(speed[bad[0]]), False
    slow = np.flatnonzero(speed <= MIN_LEADER_SPEED)
    k_min = int(np.argmin(speed))
    best_t, best_v = float(t[k_min]), float(speed[k_min])
    candidates = sorted({k_min, *turned[:_MAX_REFINED].tolist()})
    if slow.size:
        candidates = [k for k in candidates if k < slow[0]]
        best_t, best_v = float(t[slow[0]]), float(speed[slow[0]])
    if not candidates:
        return best_t, best_v, True

    def speed_at(x: float) -> float:
        return float(_speeds(leader, np.array([x]))[0])

    for k in candidates:
        lo, hi = float(t[max(k - 1, 0)]), float(t[min(k + 2, n - 1)])
        if not hi > lo:
            continue
        with np.errstate(all="ignore"):
            found = minimize_scalar(
                speed_at, bounds=(lo, hi), method="bounded", options={"xatol": 1e-10 * (1 + hi)}
            )
        if math.isfinite(found.fun) and found.fun <= MIN_LEADER_SPEED:
            return float(found.x), float(found.fun), True
        if math.isfinite(found.fun) and found.fun < best_v:
            best_t, best_v = float(found.x), float(found.fun)
    return best_t, best_v, True


def _out_of_bounds(
    samples: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
) -> tuple[float, str] | None:
    """``(time, what)``: the first of ``samples`` (:func:`_sampled`) beyond the bounds at the door.

    Positions within :data:`~formation_mpc.scenarios.fields.MAX_MAGNITUDE` and speeds within
    :data:`~formation_mpc.scenarios.fields.MAX_SPEED`.
    """
    t, p, dp = samples
    with np.errstate(all="ignore"):
        speed = np.hypot(dp[:, 0], dp[:, 1])
    far = np.flatnonzero(np.any(np.abs(p) > MAX_MAGNITUDE, axis=1))
    fast = np.flatnonzero(speed > MAX_SPEED)
    if far.size and (not fast.size or far[0] <= fast[0]):
        k = int(far[0])
        return float(t[k]), (
            f"leader position ({p[k, 0]:.3g}, {p[k, 1]:.3g}) m leaves "
            f"[{-MAX_MAGNITUDE:g}, {MAX_MAGNITUDE:g}] m"
        )
    if fast.size:
        k = int(fast[0])
        return float(t[k]), (
            f"leader speed {speed[k]:.3g} m/s is over {MAX_SPEED:g} m/s (as robot.v_max)"
        )
    return None


def leader_speed_problem(section: LeaderSection, duration: float, horizon: float) -> str | None:
    """Why the leader stops, speeds or strays beyond bounds in the run, or None if not.

    Refused: a speed that is not finite, at most :data:`MIN_LEADER_SPEED`, or over
    :data:`~formation_mpc.scenarios.fields.MAX_SPEED`, or a position beyond
    :data:`~formation_mpc.scenarios.fields.MAX_MAGNITUDE` (the bounds the other leaders'
    numbers are held to at the door; a recording is held to them through its spline).

    Args:
        section: The validated leader section.
        duration: The run's length (s).
        horizon: The MPC's horizon (s): the controller previews one horizon past the end.
    """
    leader = build_leader(section)
    t1 = min(duration + horizon, sys.float_info.max)
    samples = _sampled(leader, 0.0, t1)  # one sampling for both checks
    when, speed, finite = _slowest(leader, samples)
    window = (
        f"for t in [0, {fmt(t1)}] s (the {fmt(duration)} s run plus one "
        f"{fmt(horizon)} s horizon of preview)"
    )
    if not finite:
        return (
            f"leader speed is not a finite number at t = {when:.4g} s (got {speed}); "
            f"allowed: a finite speed > {MIN_LEADER_SPEED:g} m/s {window}"
        )
    beyond = _out_of_bounds(samples)
    if beyond is not None:
        hint = ""
        if isinstance(section, CsvLeader):
            hint = (
                f"; the spline through the recording {section.file} gives that near "
                f"t = {beyond[0]:.4g} s: a sample far off, or samples that jump faster than "
                "they are spaced"
            )
        return f"{beyond[1]} at t = {beyond[0]:.4g} s {window}{hint}"
    if speed <= MIN_LEADER_SPEED:
        hint = ""
        if isinstance(section, CsvLeader):
            hint = (
                f"; the spline through the recording {section.file} slows to that near "
                f"t = {when:.4g} s: the recording stands still there, or its speed changes "
                "faster than its samples resolve (the spline overshoots between them)"
            )
        return (
            f"leader speed drops to {speed:.3g} m/s at t = {when:.4g} s; the paper's terminal "
            f"region assumes v_i > 0 (lower bounded); allowed: speed > {MIN_LEADER_SPEED:g} m/s "
            f"{window}{hint}"
        )
    return None
