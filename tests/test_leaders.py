"""Tests of the virtual leader paths (formation_mpc.leaders.paths)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.leaders import (
    LEADER_PARAMETERS,
    Circle,
    Leader,
    Lemniscate,
    Line,
    RecordedPath,
    Sinusoid,
    Waypoints,
    make_leader,
)
from formation_mpc.scenarios import LEADER_MODELS

PAPER_CIRCLE = {"radius": 0.8, "rate": 0.5}
PAPER_SINUSOID = {"x0": math.pi / 5, "speed": 0.2, "amplitude": 1.0, "wavenumber": 1.0}
OPEN_POINTS = [(0.0, 0.0), (1.0, 0.5), (2.0, -0.3), (3.0, 1.0), (2.0, 2.0)]
SQUARE = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]


def wrap(a: np.ndarray) -> np.ndarray:
    """Angles wrapped into (-pi, pi]."""
    return np.angle(np.exp(1j * np.asarray(a)))


def write_csv(path: Path, t: np.ndarray, x: np.ndarray, y: np.ndarray, extra: bool = True) -> None:
    lines = ["t,x,y,note" if extra else "t,x,y"]
    for ti, xi, yi in zip(t, x, y, strict=True):
        row = f"{float(ti)!r},{float(xi)!r},{float(yi)!r}"
        lines.append(row + ",ignored" if extra else row)
    path.write_text("\n".join(lines) + "\n")


def circle_recording(tmp_path: Path, dt: float = 0.1, t_end: float = 20.0) -> RecordedPath:
    """The paper's circle sampled every ``dt`` on ``[0, t_end]``, written to and read from CSV."""
    t = np.arange(0.0, t_end + dt / 2, dt)
    p, _, _ = Circle(**PAPER_CIRCLE).derivatives(t)
    file = tmp_path / "circle.csv"
    write_csv(file, t, p[:, 0], p[:, 1])
    return RecordedPath.from_csv(file)


# --------------------------------------------------------------------------- the paper's paths


def test_paper_circle_is_exact() -> None:
    t = np.linspace(0.0, 100.0, 1001)
    tr = Circle(**PAPER_CIRCLE).sample(t)
    # Same floating-point operations as the formula, so agreement is to rounding (1e-12).
    np.testing.assert_allclose(tr.poses[:, 0], 0.8 * np.cos(0.5 * t), rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.poses[:, 1], 0.8 * np.sin(0.5 * t), rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.inputs[:, 0], 0.4, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.inputs[:, 1], 0.5, rtol=0, atol=1e-12)
    # Counter-clockwise: the heading leads the polar angle by pi/2 (unwrapped along t).
    # atan2 is accurate to an ulp of the angle (<= 50 rad here), so allow 1e-12 + 1e-14 * 50.
    np.testing.assert_allclose(tr.poses[:, 2], 0.5 * t + math.pi / 2, rtol=0, atol=1e-11)


def test_paper_sinusoid_is_exact() -> None:
    t = np.linspace(0.0, 100.0, 1001)
    leader = Sinusoid(**PAPER_SINUSOID)
    p, dp, ddp = leader.derivatives(t)
    # 0.2 * t versus t / 5 and the rounding of pi/5 differ by a few ulp of x (<= 21): 1e-12.
    np.testing.assert_allclose(p[:, 0], t / 5 + math.pi / 5, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p[:, 1], np.sin(t / 5 + math.pi / 5), rtol=0, atol=1e-12)
    np.testing.assert_allclose(dp[:, 0], 0.2, rtol=0, atol=1e-15)
    np.testing.assert_allclose(dp[:, 1], np.cos(t / 5 + math.pi / 5) / 5, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ddp[:, 1], -np.sin(t / 5 + math.pi / 5) / 25, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(ddp[:, 0], 0.0)


def test_clockwise_circle_turns_right() -> None:
    tr = Circle(center=(1.0, -2.0), radius=2.0, rate=-0.25, phase=1.0).sample([0.0, 3.0])
    np.testing.assert_allclose(tr.inputs[:, 0], 0.5, rtol=0, atol=1e-15)
    np.testing.assert_allclose(tr.inputs[:, 1], -0.25, rtol=0, atol=1e-15)
    np.testing.assert_allclose(tr.poses[0, :2], [1 + 2 * math.cos(1), -2 + 2 * math.sin(1)])


# --------------------------------------------------------------------------- finite differences

# Every leader is checked against central differences of its sampled positions and headings.
# Step H = 1e-4 s. Central-difference truncation error is H^2/6 max|f'''|; for the paths below
# (speeds <= 2, curvatures <= ~5, their rates of change <= ~50) |p'''| and |theta'''| stay
# below ~100, so truncation <= 1e-8 * 100 / 6 < 2e-7. Rounding: positions carry ~eps * |p|
# (|p| <= 10) and headings ~eps, divided by 2H: < 1e-11. Tolerances: 1e-6 on v (m/s) and on
# theta (rad), 1e-5 on w (rad/s). A wrong factor, sign or time scaling would miss by O(0.1).
# Splines are only C2: w is continuous but dw/dt jumps by up to J at knots, where the
# central difference of theta errs by up to H J / 4 (exactly that at a knot). J is given per
# case below: 0 for analytic paths, 1.0 s^-2 for the spline paths (measured 0.69 and 0.89).
H = 1e-4
# For w from positions alone (heading of the chord p(t+h)-p(t-h), then differenced again),
# rounding grows like eps |p| / (v h^2), so a larger step H2 = 1e-3 is used: rounding
# <= 2e-16 * 10 / (0.1 * 1e-6) = 2e-8, truncation <= 1e-6 * 100 / 6 < 2e-5; tolerance 5e-5,
# plus H2 J / 2 for the kinks (the differenced chords span 4 H2; measured 0.34 H2 J).
H2 = 1e-3
TOL_V = 1e-6
TOL_THETA = 1e-6
TOL_W = 1e-5
TOL_W_POS = 5e-5


def leader_cases() -> list[tuple[str, Leader, tuple[float, float], float]]:
    """(id, leader, time window, J) for the finite-difference checks (J: see above)."""
    open_wp = Waypoints(OPEN_POINTS, speed=0.3)
    closed_wp = Waypoints(SQUARE, speed=0.5, closed=True)
    return [
        ("circle", Circle(**PAPER_CIRCLE), (0.0, 30.0), 0.0),
        ("circle-cw", Circle(center=(1, 2), radius=1.5, rate=-0.7, phase=0.3), (-5.0, 20.0), 0.0),
        ("sinusoid", Sinusoid(**PAPER_SINUSOID), (0.0, 60.0), 0.0),
        (
            "sinusoid-steep",
            Sinusoid(x0=-1, speed=0.5, amplitude=0.7, wavenumber=2.5, y0=1),
            (0, 20),
            0.0,
        ),
        ("line", Line(start=(1, -1), heading=2.0, speed=1.2), (-3.0, 10.0), 0.0),
        (
            "lemniscate",
            Lemniscate(center=(0.5, 0), size=2.0, rate=0.3, phase=0.2),
            (0.0, 40.0),
            0.0,
        ),
        ("lemniscate-cw", Lemniscate(size=1.0, rate=-1.0), (0.0, 15.0), 0.0),
        # Windows cross the ends of the open path (straight extensions) and several laps of
        # the closed one.
        ("waypoints-open", open_wp, (-3.0, open_wp.duration + 3.0), 1.0),
        ("waypoints-closed", closed_wp, (-1.0, 2.5 * closed_wp.duration), 1.0),
        ("waypoints-2pt", Waypoints([(0, 0), (3, 4)], speed=2.0), (-1.0, 4.0), 0.0),
    ]


CASES = leader_cases()


@pytest.mark.parametrize(
    ("leader", "window", "kink"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_inputs_match_finite_differences(
    leader: Leader, window: tuple[float, float], kink: float
) -> None:
    t = np.linspace(*window, 1501)
    mid, lo, hi = leader.sample(t), leader.sample(t - H), leader.sample(t + H)
    pos = lambda tr: tr.poses[:, :2]  # noqa: E731
    chord = pos(hi) - pos(lo)

    v_fd = np.hypot(chord[:, 0], chord[:, 1]) / (2 * H)
    assert np.max(np.abs(v_fd - mid.inputs[:, 0])) < TOL_V

    # theta is the direction of motion.
    heading_fd = np.arctan2(chord[:, 1], chord[:, 0])
    assert np.max(np.abs(wrap(mid.poses[:, 2] - heading_fd))) < TOL_THETA
    # and is unwrapped along the samples (no jumps of ~2 pi between neighbours).
    assert np.max(np.abs(np.diff(mid.poses[:, 2]))) < 1.0

    w_fd = wrap(hi.poses[:, 2] - lo.poses[:, 2]) / (2 * H)
    assert np.max(np.abs(w_fd - mid.inputs[:, 1])) < TOL_W + H * kink / 4

    # w from positions only (independent of the analytic dp): heading of chords, differenced.
    p = [leader.derivatives(t + k * H2)[0] for k in (-2, 0, 2)]
    head_lo = np.arctan2(*(p[1] - p[0]).T[::-1])
    head_hi = np.arctan2(*(p[2] - p[1]).T[::-1])
    w_pos = wrap(head_hi - head_lo) / (2 * H2)
    assert np.max(np.abs(w_pos - mid.inputs[:, 1])) < TOL_W_POS + H2 * kink / 2


@settings(max_examples=40, deadline=None)
@given(
    kind=st.sampled_from([Circle, Lemniscate]),
    cx=st.floats(-5, 5),
    cy=st.floats(-5, 5),
    size=st.floats(0.1, 5),
    rate=st.floats(0.05, 2) | st.floats(-2, -0.05),
    phase=st.floats(-10, 10),
    t0=st.floats(-50, 50),
)
def test_periodic_paths_match_finite_differences(
    kind: type[Circle] | type[Lemniscate],
    cx: float,
    cy: float,
    size: float,
    rate: float,
    phase: float,
    t0: float,
) -> None:
    radius_key = "radius" if kind is Circle else "size"
    leader = kind(center=(cx, cy), rate=rate, phase=phase, **{radius_key: size})
    # Step scaled to the time scale 1/|rate| so errors relative to v and |rate| do not depend
    # on the parameters: truncation (rate h)^2/6 * C with C <= 8 (lemniscate) gives 1.3e-8,
    # rounding eps (|c| + size) / (v h) <= 2e-16 * 12 / (0.066 * 1e-4) < 4e-10 relative.
    # Relative tolerance 1e-6.
    h = 1e-4 / abs(rate)
    t = t0 + np.linspace(0.0, 2 * math.pi / abs(rate), 97)
    mid, lo, hi = leader.sample(t), leader.sample(t - h), leader.sample(t + h)
    chord = hi.poses[:, :2] - lo.poses[:, :2]
    v = mid.inputs[:, 0]
    assert np.max(np.abs(np.hypot(*chord.T) / (2 * h) - v) / v) < 1e-6
    w_fd = wrap(hi.poses[:, 2] - lo.poses[:, 2]) / (2 * h)
    assert np.max(np.abs(w_fd - mid.inputs[:, 1])) < 1e-6 * abs(rate) * 8
    assert np.max(np.abs(wrap(mid.poses[:, 2] - np.arctan2(chord[:, 1], chord[:, 0])))) < 1e-6


def test_lemniscate_shape_and_min_speed() -> None:
    leader = Lemniscate(center=(1.0, 2.0), size=2.0, rate=0.5)
    t = np.linspace(0, 4 * math.pi, 4001)  # one lap
    p, _, _ = leader.derivatives(t)
    u = 0.5 * t
    np.testing.assert_allclose(p[:, 0], 1 + 2 * np.sin(u), rtol=0, atol=1e-12)
    np.testing.assert_allclose(p[:, 1], 2 + 2 * np.sin(u) * np.cos(u), rtol=0, atol=1e-12)
    # Documented lower bound size |rate| sqrt(7)/4 = 0.6614..., attained at cos(u)^2 = 3/8;
    # the grid (step 1e-3 in u) misses the minimum by O(1e-6) at most.
    bound = 2 * 0.5 * math.sqrt(7) / 4
    assert bound - 1e-12 <= leader.min_speed(0, 4 * math.pi, 4001) < bound + 1e-5


@pytest.mark.parametrize("leader", [c[1] for c in CASES], ids=[c[0] for c in CASES])
@pytest.mark.parametrize("n", [0, 1, 7])
def test_derivatives_are_vectorised(leader: Leader, n: int) -> None:
    t = np.linspace(-1.0, 5.0, n)
    out = leader.derivatives(t)
    for arr in out:
        assert arr.shape == (n, 2)
        assert arr.dtype == np.float64
    if n:
        one = [leader.derivatives(t[i : i + 1]) for i in range(n)]
        for k in range(3):
            np.testing.assert_allclose(np.vstack([o[k] for o in one]), out[k], rtol=0, atol=1e-13)
        st_ = leader.state(float(t[-1]))
        np.testing.assert_allclose(st_.pose[:2], out[0][-1], rtol=0, atol=1e-13)


def test_leaders_are_frozen_and_hashable() -> None:
    leader = Circle(**PAPER_CIRCLE)
    with pytest.raises(dataclasses.FrozenInstanceError):
        leader.radius = 2.0  # type: ignore[misc]
    assert hash(leader) == hash(Circle(center=[0, 0], radius=0.8, rate=0.5))
    assert Waypoints(SQUARE, 1.0, closed=True) == Waypoints(np.array(SQUARE), 1.0, True)
    hash(Waypoints(SQUARE, 1.0))


# --------------------------------------------------------------------------- waypoints


def test_waypoints_pass_through_points() -> None:
    leader = Waypoints(OPEN_POINTS, speed=0.3)
    pts = np.array(OPEN_POINTS)
    # The spline interpolates its knots exactly up to rounding, and each knot time comes from
    # the arc-length table inverted by Newton to ~4 eps * length: error ~1e-15, tolerance 1e-12.
    p, _, _ = leader.derivatives(leader.knot_times)
    np.testing.assert_allclose(p, pts, rtol=0, atol=1e-12)
    assert leader.knot_times[0] == 0.0
    assert np.all(np.diff(leader.knot_times) > 0)
    # Independently of knot_times: the closest approach to each point, where
    # (p - q) . p' = 0, found by root bracketing around the nearest dense sample (xtol 1e-13 s
    # at speed 0.3, plus rounding of p), is zero to 1e-10.
    tt = np.linspace(-1.0, leader.duration + 1.0, 2001)
    dense, _, _ = leader.derivatives(tt)
    for q in pts:
        k = int(np.argmin(np.hypot(*(dense - q).T)))

        def g(s: float, q: np.ndarray = q) -> float:
            p, dp, _ = leader.derivatives([s])
            return float(np.dot(p[0] - q, dp[0]))

        t_star = brentq(g, tt[k - 1], tt[k + 1], xtol=1e-13)
        assert np.hypot(*(leader.derivatives([t_star])[0][0] - q)) < 1e-10


def test_waypoints_constant_speed() -> None:
    speed = 0.3
    leader = Waypoints(OPEN_POINTS, speed=speed)
    t = np.linspace(0.0, leader.duration, 20001)
    p, _, _ = leader.derivatives(t)
    # Arc length measured by the dense polyline must equal speed * t. A chord of a curve of
    # curvature k is shorter than its arc by k^2 ds^3 / 24; with ds = speed * dt < 3e-4 and
    # k < 5 the accumulated shortfall over length 5.7 is < 5.7 * 25 * 9e-8 / 24 < 1.5e-7.
    # Tolerance 1e-6 (m); a parameter-speed path (no reparametrisation) misses by ~1e-2.
    seg = np.hypot(*np.diff(p, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    assert np.max(np.abs(cum - speed * t)) < 1e-6
    assert abs(cum[-1] - leader.length) < 1e-6
    # Local speed by central differences (H = 1e-4): relative chord shortfall
    # k^2 (speed H)^2 / 6 < 4e-9 plus rounding eps |p| / H < 1e-11; tolerance 1e-8 (m/s).
    tt = np.linspace(-2.0, leader.duration + 2.0, 3001)
    chord = leader.derivatives(tt + H)[0] - leader.derivatives(tt - H)[0]
    assert np.max(np.abs(np.hypot(*chord.T) / (2 * H) - speed)) < 1e-8


@settings(max_examples=25, deadline=None)
@given(
    steps=st.lists(st.tuples(st.floats(0.5, 2.0), st.floats(-1.0, 1.0)), min_size=1, max_size=6),
    speed=st.floats(0.05, 3.0),
)
def test_waypoints_random_monotone_paths(steps: list[tuple[float, float]], speed: float) -> None:
    # Points advancing in x by 0.5..2 with |dy| <= 1: no cusps, curvature moderate.
    pts = np.vstack([[0.0, 0.0], np.cumsum(np.array(steps), axis=0)])
    leader = Waypoints(pts, speed=speed)
    p, dp, _ = leader.derivatives(leader.knot_times)
    np.testing.assert_allclose(p, pts, rtol=0, atol=1e-12)  # see test_waypoints_pass_through
    np.testing.assert_allclose(np.hypot(*dp.T), speed, rtol=1e-12)
    # Arc length by a 4001-point polyline: shortfall sum k^2 ds^3 / 24 with ds <= L / 4000,
    # L <= 6 * 2.3; for k <= ~5 that is < 1e-6 * L. Tolerance 1e-5 relative.
    t = np.linspace(0.0, leader.duration, 4001)
    q, _, _ = leader.derivatives(t)
    poly = np.sum(np.hypot(*np.diff(q, axis=0).T))
    assert abs(poly - leader.length) < 1e-5 * leader.length


def test_open_waypoints_continue_straight() -> None:
    leader = Waypoints(OPEN_POINTS, speed=0.3)
    end = leader.duration
    p_end, dp_end, _ = leader.derivatives([end])
    tau = np.array([0.5, 2.0, 10.0])
    p, dp, ddp = leader.derivatives(end + tau)
    np.testing.assert_allclose(p, p_end + tau[:, None] * dp_end, rtol=0, atol=1e-12)
    np.testing.assert_allclose(dp, np.repeat(dp_end, 3, axis=0), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(ddp, 0.0)
    # Natural end conditions: zero curvature at the end, so w is continuous across the join
    # (|w| just inside is O(speed * k' * ds) ~ 1e-6 for a step of 1e-5 s).
    tr = leader.sample([end - 1e-5, end, end + 1e-5])
    assert np.max(np.abs(tr.inputs[:, 1])) < 1e-5
    p0, dp0, _ = leader.derivatives([0.0])
    pb, _, _ = leader.derivatives([-4.0])
    np.testing.assert_allclose(pb, p0 - 4.0 * dp0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p0[0], OPEN_POINTS[0], rtol=0, atol=1e-15)


def test_closed_waypoints_loop() -> None:
    leader = Waypoints(SQUARE, speed=0.5, closed=True)
    assert leader.knot_times.size == 4
    t = np.linspace(0.0, leader.duration, 301)
    a, b = leader.sample(t), leader.sample(t + 3 * leader.duration)
    # Periodicity is exact up to the rounding of t mod period (~1e-15 * 3 periods): 1e-10.
    np.testing.assert_allclose(b.poses[:, :2], a.poses[:, :2], rtol=0, atol=1e-10)
    np.testing.assert_allclose(wrap(b.poses[:, 2] - a.poses[:, 2]), 0.0, rtol=0, atol=1e-10)
    np.testing.assert_allclose(b.inputs, a.inputs, rtol=0, atol=1e-9)
    # One lap of a counter-clockwise loop turns the heading by +2 pi.
    assert abs(a.poses[-1, 2] - a.poses[0, 2] - 2 * math.pi) < 1e-9
    # Repeating the first point at the end describes the same loop.
    again = Waypoints([*SQUARE, SQUARE[0]], speed=0.5, closed=True)
    np.testing.assert_allclose(again.derivatives(t)[0], a.poses[:, :2], rtol=0, atol=1e-12)


def test_two_waypoints_are_a_straight_line() -> None:
    leader = Waypoints([(1.0, 1.0), (4.0, 5.0)], speed=2.0)
    t = np.linspace(-1.0, 4.0, 11)
    tr = leader.sample(t)
    expected = np.array([1.0, 1.0]) + 2.0 * t[:, None] * np.array([0.6, 0.8])
    np.testing.assert_allclose(tr.poses[:, :2], expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.inputs[:, 1], 0.0, rtol=0, atol=1e-12)
    assert leader.length == pytest.approx(5.0, abs=1e-12)


# --------------------------------------------------------------------------- recorded path


def test_recorded_circle_reproduces_circle(tmp_path: Path) -> None:
    recorded = circle_recording(tmp_path, dt=0.1, t_end=20.0)
    circle = Circle(**PAPER_CIRCLE)
    t = np.linspace(0.0, 20.0, 4001)  # mostly between samples, both ends included
    a, b = recorded.sample(t), circle.sample(t)
    # Cubic-spline error with step h = 0.1 and |p''''| = 0.8 * 0.5^4 = 0.05 away from the
    # ends: position 5/384 h^4 |p''''| = 6.5e-8, velocity ~h^3 |p''''| / 24 = 2e-6,
    # acceleration ~3/8 h^2 |p''''| = 2e-4, so theta (velocity error / v, v = 0.4) 5e-6 and
    # w (acceleration error / v) 5e-4. Measured: 1.3e-8, 1.4e-8, theta 1.0e-6, w 1.0e-4.
    # Not-a-knot end conditions are about 20x worse within a few samples of each end
    # (measured: position 1.4e-7, v 4.3e-7, theta 2.2e-5, w 8.8e-4).
    inner = (t >= 1.0) & (t <= 19.0)
    pos_err = np.max(np.abs(a.poses[:, :2] - b.poses[:, :2]), axis=1)
    theta_err = np.abs(wrap(a.poses[:, 2] - b.poses[:, 2]))
    v_err = np.abs(a.inputs[:, 0] - b.inputs[:, 0])
    w_err = np.abs(a.inputs[:, 1] - b.inputs[:, 1])
    assert pos_err[inner].max() < 1e-7 and pos_err.max() < 1e-6
    assert v_err[inner].max() < 2e-6 and v_err.max() < 5e-6
    assert theta_err[inner].max() < 5e-6 and theta_err.max() < 1e-4
    assert w_err[inner].max() < 5e-4 and w_err.max() < 5e-3
    # At the samples themselves the spline interpolates (rounding of %r round-trips exactly).
    p, _, _ = recorded.derivatives(np.array(recorded.t))
    np.testing.assert_allclose(p, circle.derivatives(np.array(recorded.t))[0], rtol=0, atol=1e-15)


def test_recorded_path_inputs_match_finite_differences(tmp_path: Path) -> None:
    recorded = circle_recording(tmp_path)
    # Inside the recorded range only: the acceleration (and w) jumps to zero at the ends.
    t = np.linspace(H, 20.0 - H, 801)
    mid, lo, hi = recorded.sample(t), recorded.sample(t - H), recorded.sample(t + H)
    chord = hi.poses[:, :2] - lo.poses[:, :2]
    # Same bounds as test_inputs_match_finite_differences: the spline's third derivative is
    # piecewise constant and ~|p'''| = 0.1, so its jumps at knots add at most H * 0.1 / 2.
    assert np.max(np.abs(np.hypot(*chord.T) / (2 * H) - mid.inputs[:, 0])) < TOL_V
    assert np.max(np.abs(wrap(mid.poses[:, 2] - np.arctan2(chord[:, 1], chord[:, 0])))) < TOL_THETA
    w_fd = wrap(hi.poses[:, 2] - lo.poses[:, 2]) / (2 * H)
    assert np.max(np.abs(w_fd - mid.inputs[:, 1])) < TOL_W


def test_recorded_path_extrapolates_straight(tmp_path: Path) -> None:
    recorded = circle_recording(tmp_path)
    for edge, sign in ((recorded.t[-1], 1.0), (recorded.t[0], -1.0)):
        p_e, dp_e, _ = recorded.derivatives([edge])
        tau = sign * np.array([0.1, 1.0, 5.0])
        p, dp, ddp = recorded.derivatives(edge + tau)
        np.testing.assert_allclose(p, p_e + tau[:, None] * dp_e, rtol=0, atol=1e-12)
        np.testing.assert_allclose(dp, np.repeat(dp_e, 3, axis=0), rtol=0, atol=0)
        np.testing.assert_array_equal(ddp, 0.0)


def test_recorded_path_from_arrays_equals_csv(tmp_path: Path) -> None:
    recorded = circle_recording(tmp_path)
    direct = RecordedPath(np.array(recorded.t), np.array(recorded.x), list(recorded.y))
    assert direct == recorded
    assert "samples" in repr(direct)


def test_csv_missing_column_names_file_and_column(tmp_path: Path) -> None:
    file = tmp_path / "no_y.csv"
    file.write_text("t,x,z\n0,0,0\n1,1,1\n2,2,2\n3,3,3\n")
    with pytest.raises(ValueError, match=r"no_y\.csv: missing column 'y'") as info:
        RecordedPath.from_csv(file)
    assert info.value.field == "leader.file"


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("t,x,y\n0,0,0\n1,1,1\n2,2,2\n", r"leader\.t: needs at least 4 samples, got 3"),
        (
            "t,x,y\n0,0,0\n1,1,1\n1,2,2\n3,3,3\n",
            r"line 4, column 't': 1 s does not come after 1 s \(line 3\); the times must increase",
        ),
        ("t,x,y\n0,0,0\n1,1,1\n2,oops,2\n3,3,3\n", r"line 4, column 'x': not a number: 'oops'"),
        # named by its line, as a cell of text is (it said "at index 1")
        ("t,x,y\n0,0,0\n1,1,nan\n2,2,2\n3,3,3\n", r"line 3, column 'y': must be finite, got 'nan'"),
        ("", r"is empty"),
        ("t,x,x,y\n0,0,0,0\n", r"column 'x' repeated"),
    ],
)
def test_csv_bad_contents(tmp_path: Path, text: str, pattern: str) -> None:
    file = tmp_path / "bad.csv"
    file.write_text(text)
    with pytest.raises(ValueError, match=r"bad\.csv: .*" + pattern):
        RecordedPath.from_csv(file)


def test_csv_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"leader\.file: .*nowhere\.csv: cannot be read"):
        RecordedPath.from_csv(tmp_path / "nowhere.csv")


# --------------------------------------------------------------------------- bad parameters

BAD = [
    (Circle, {"radius": -1, "rate": 0.5}, "radius", "must be > 0 m, got -1"),
    (Circle, {"radius": 0, "rate": 0.5}, "radius", "must be > 0"),
    (Circle, {"radius": 1, "rate": 0}, "rate", "must not be 0"),
    (Circle, {"radius": 1, "rate": 1, "center": (0, 1, 2)}, "center", "pair"),
    (Circle, {"radius": 1, "rate": 1, "center": (0, math.nan)}, r"center\[1\]", "finite"),
    (Circle, {"radius": 1, "rate": 1, "phase": math.inf}, "phase", "finite"),
    (Circle, {"radius": "1", "rate": 1}, "radius", "number"),
    (Circle, {"radius": True, "rate": 1}, "radius", "number"),
    (Sinusoid, {**PAPER_SINUSOID, "speed": 0}, "speed", "must be > 0"),
    (Sinusoid, {**PAPER_SINUSOID, "speed": -0.2}, "speed", "must be > 0"),
    (Sinusoid, {**PAPER_SINUSOID, "amplitude": math.nan}, "amplitude", "finite"),
    (Sinusoid, {**PAPER_SINUSOID, "wavenumber": None}, "wavenumber", "number"),
    (Sinusoid, {**PAPER_SINUSOID, "y0": math.inf}, "y0", "finite"),
    (Line, {"heading": 0, "speed": 0}, "speed", "must be > 0"),
    (Line, {"heading": math.nan, "speed": 1}, "heading", "finite"),
    (Line, {"heading": 0, "speed": 1, "start": 3}, "start", "pair"),
    (Lemniscate, {"size": -2, "rate": 1}, "size", "must be > 0"),
    (Lemniscate, {"size": 2, "rate": 0.0}, "rate", "must not be 0"),
    (Waypoints, {"points": [(0, 0), (1, 1)], "speed": 0}, "speed", "must be > 0"),
    (Waypoints, {"points": [(0, 0)], "speed": 1}, "points", "at least 2"),
    (Waypoints, {"points": [(0, 0), (1, 1), (1, 1)], "speed": 1}, r"points\[2\]", "repeats points"),
    (Waypoints, {"points": [(0, 0), (1, math.inf)], "speed": 1}, r"points\[1\]\[1\]", "finite"),
    (Waypoints, {"points": [(0, 0), (1,)], "speed": 1}, r"points\[1\]", "pair"),
    (Waypoints, {"points": "abc", "speed": 1}, "points", "list"),
    (Waypoints, {"points": [(0, 0), (1, 0)], "speed": 1, "closed": True}, "points", "3 distinct"),
    (Waypoints, {"points": [(0, 0), (1, 0), (0, 0)], "speed": 1}, "points", "cusp"),
    # Back and forth along one line: the speed passes through zero between the grid's
    # nodes, and the heading flipped by pi in one step.
    (Waypoints, {"points": [(0, 0), (1, 0), (0, 0), (1, 0)], "speed": 1}, "points", "cusp"),
    (Waypoints, {"points": SQUARE, "speed": 1, "closed": "yes"}, "closed", "true or false"),
    (RecordedPath, {"t": [0, 1, 2, 3], "x": [0, 1, 2], "y": [0, 1, 2, 3]}, "x", "has 3 values"),
    (RecordedPath, {"t": [0, 1, 2], "x": [0, 1, 2], "y": [0, 1, 2]}, "t", "at least 4"),
    (RecordedPath, {"t": [0, 2, 1, 3], "x": [0] * 4, "y": [0] * 4}, "t", "strictly increasing"),
    (RecordedPath, {"t": [0, 1, 2, 3], "x": [0] * 4, "y": [[0]] * 4}, "y", "1-D"),
]


@pytest.mark.parametrize(
    ("cls", "kwargs", "name", "problem"),
    BAD,
    ids=[f"{b[0].__name__}-{b[2]}-{i}" for i, b in enumerate(BAD)],
)
def test_bad_parameters_name_the_parameter(
    cls: type[Leader], kwargs: dict[str, object], name: str, problem: str
) -> None:
    with pytest.raises(ValueError, match=rf"^leader\.{name}: .*{problem}") as info:
        cls(**kwargs)
    assert isinstance(info.value, ConfigurationError)


# --------------------------------------------------------------------------- factory


def test_make_leader_builds_each_kind(tmp_path: Path) -> None:
    specs = {
        "circle": (
            {"center": [0, 0], "radius": 0.8, "rate": 0.5, "phase": 0},
            Circle(**PAPER_CIRCLE),
        ),
        "sinusoid": (dict(PAPER_SINUSOID), Sinusoid(**PAPER_SINUSOID)),
        "line": ({"heading": 1.0, "speed": 0.5}, Line(heading=1.0, speed=0.5)),
        "lemniscate": ({"size": 1, "rate": -0.2}, Lemniscate(size=1.0, rate=-0.2)),
        "waypoints": (
            {"points": [list(p) for p in SQUARE], "speed": 0.4, "closed": True},
            Waypoints(SQUARE, 0.4, closed=True),
        ),
    }
    assert set(specs) | {"csv"} == set(LEADER_PARAMETERS)
    for kind, (spec, expected) in specs.items():
        built = make_leader({"path": kind, **spec})
        assert type(built) is type(expected)
        assert built == expected
    recorded = circle_recording(tmp_path)
    assert make_leader({"path": "csv", "file": str(tmp_path / "circle.csv")}) == recorded
    assert make_leader({"path": "csv", "file": "circle.csv"}, base_dir=tmp_path) == recorded


def test_leader_parameters_match_dataclass_fields() -> None:
    classes = {"circle": Circle, "sinusoid": Sinusoid, "line": Line, "lemniscate": Lemniscate}
    classes["waypoints"] = Waypoints
    for kind, cls in classes.items():
        required, optional = LEADER_PARAMETERS[kind]
        init = [f for f in dataclasses.fields(cls) if f.init]
        no_default = {
            f.name
            for f in init
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        }
        assert set(required) == no_default, kind
        assert set(optional) == {f.name for f in init} - no_default, kind
    assert LEADER_PARAMETERS["csv"] == (("file",), ())
    with pytest.raises(TypeError):
        LEADER_PARAMETERS["spiral"] = ((), ())  # type: ignore[index]


@pytest.mark.parametrize(
    ("spec", "pattern"),
    [
        (
            {"path": "spiral", "radius": 1},
            r"^leader\.path: unknown path 'spiral'; allowed: "
            r"circle, sinusoid, line, lemniscate, waypoints, csv$",
        ),
        ({"radius": 1, "rate": 1}, r"^leader\.path: required"),
        ({"path": "circle", "radius": 1}, r"^leader\.rate: required for path 'circle'"),
        ({"path": "circle", "radius": 1, "rate": 1, "speed": 2}, r"^leader\.speed: unknown key"),
        ({"path": "circle", "radius": -1, "rate": 1}, r"^leader\.radius: must be > 0 m, got -1$"),
        ({"path": "csv", "file": 3}, r"^leader\.file: must be a file path"),
        ({"path": "csv"}, r"^leader\.file: required for path 'csv'"),
    ],
)
def test_make_leader_errors(spec: dict[str, object], pattern: str) -> None:
    with pytest.raises(ValueError, match=pattern):
        make_leader(spec)


def test_make_leader_rejects_non_mapping() -> None:
    with pytest.raises(ValueError, match=r"^leader: must be a mapping"):
        make_leader([("path", "circle")])  # type: ignore[arg-type]


def test_sampling_no_times_gives_an_empty_track():
    from formation_mpc.leaders import Circle

    track = Circle(radius=0.8, rate=0.5).sample([])
    assert track.poses.shape == (0, 3) and track.inputs.shape == (0, 2) and track.times.size == 0


def test_scenario_leader_sections_take_the_leaders_parameters() -> None:
    # the file's leader sections and make_leader agree on every key and on which are required
    assert set(LEADER_MODELS) == set(LEADER_PARAMETERS)
    for path, (required, optional) in LEADER_PARAMETERS.items():
        fields = {k: f for k, f in LEADER_MODELS[path].model_fields.items() if k != "path"}
        assert set(fields) == {*required, *optional}, path
        assert {k for k, f in fields.items() if f.is_required()} == set(required), path
