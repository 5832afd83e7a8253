"""NumericFunction gives what a plain CasADi call gives, and fails loudly."""

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from formation_mpc.core.errors import ConfigurationError, UsageError
from formation_mpc.leaders.base import _unwrap
from formation_mpc.mpc.fastcall import NumericFunction


def _example() -> ca.Function:
    x = ca.SX.sym("x", 3)
    M = ca.SX.sym("M", 2, 3)
    sparse = ca.SX(ca.Sparsity.triplet(3, 1, [0, 2], [0, 0]), ca.vertcat(x[0], x[2]))
    # A matrix, a scalar, a structurally sparse vector and an empty output.
    return ca.Function("ex", [x, M], [ca.diag(x[:2]) @ M, ca.sumsqr(x), sparse, ca.SX(0, 1)])


def test_numeric_function_matches_a_plain_call():
    f = _example()
    nf = NumericFunction(f)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, M = rng.normal(size=3), rng.normal(size=(2, 3))
        got = nf(x, M)
        want = [np.asarray(ca.densify(o), dtype=float) for o in f(x, M)]
        assert len(got) == len(want)
        for g, w in zip(got, want, strict=True):
            # Same arithmetic, so the results are identical, not just close.
            np.testing.assert_array_equal(g, w.reshape(g.shape))
    # Results are fresh arrays: the next call does not overwrite them.
    first = nf(np.ones(3), np.ones((2, 3)))[1].copy()
    kept = nf(np.ones(3), np.ones((2, 3)))[1]
    nf(np.zeros(3), np.zeros((2, 3)))
    np.testing.assert_array_equal(kept, first)


def test_numeric_function_reports_failure_and_wrong_arity():
    qp = ca.conic(
        "q",
        "qpoases",
        {"h": ca.Sparsity.dense(1, 1), "a": ca.Sparsity.dense(1, 1)},
        {"printLevel": "none", "error_on_fail": True},
    )
    h = ca.MX.sym("h")
    x = qp(h=h, g=1, a=1, lba=2, uba=-2, lbx=-1, ubx=1)["x"]  # lba > uba: ill-posed
    nf = NumericFunction(ca.Function("bad", [h], [x]))
    with pytest.raises(RuntimeError):
        nf(1.0)
    with pytest.raises(TypeError, match="expected 1 arguments, got 2") as info:
        nf(1.0, 2.0)
    assert isinstance(info.value, UsageError)


def _failing_qp_call() -> ca.Function:
    """A function whose QP (DAQP) fails inside it: a huge singular Hessian, unmeetable bounds."""
    qp = ca.conic(
        "q",
        "daqp",
        {"h": ca.Sparsity.dense(2, 2), "a": ca.Sparsity.dense(1, 2)},
        {"error_on_fail": True},
    )
    s = ca.MX.sym("s")
    out = qp(
        h=ca.MX(ca.DM([[1e27, 1e27], [1e27, 1e27]])) * s,
        g=ca.DM([-1e12, -1e12]),
        a=ca.DM([[1, 1]]),
        lba=1.5,
        uba=3,
        lbx=ca.DM([0, 0]),
        ubx=ca.DM([1, 0.2]),
    )
    return ca.Function("failing", [s], [out["x"]])


def test_a_failing_qp_s_inputs_go_to_the_debug_log_not_the_terminal(capsys, caplog):
    # CasADi prints the failing QP's inputs (here 15 lines, in a team's step 100 and more)
    # to sys.stderr when a call fails inside a function; the user sees a fallback instead.
    nf = NumericFunction(_failing_qp_call(), catch_prints=True)
    with caplog.at_level("DEBUG", logger="formation_mpc.mpc.fastcall"):
        with pytest.raises(RuntimeError):
            nf(1.0)
    assert capsys.readouterr().err == ""
    (record,) = caplog.records
    assert record.levelname == "DEBUG" and "Input 0 (h)" in record.getMessage()


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, st.integers(0, 30), elements=st.floats(-50, 50)))
def test_unwrap_equals_numpy(angles):
    np.testing.assert_allclose(_unwrap(angles), np.unwrap(angles), rtol=0, atol=1e-12)


def test_numeric_function_refuses_arguments_of_the_wrong_shape():
    nf = NumericFunction(_example())
    with pytest.raises(ValueError, match=r"input 1 \(i1\) must have shape \(2, 3\), got \(3, 2\)"):
        nf(np.ones(3), np.ones((3, 2)))  # a transposed matrix is not silently reordered
    with pytest.raises(
        ValueError, match=r"input 0 \(i0\) must have shape \(3, 1\), got \(2,\)"
    ) as e:
        nf(np.ones(2), np.ones((2, 3)))
    assert isinstance(e.value, ConfigurationError)
    # a column vector takes (n,), (n, 1) and (1, n); a matrix its column-major entries
    a = nf(np.arange(3.0), np.arange(6.0).reshape(2, 3))
    b = nf(np.arange(3.0).reshape(1, 3), np.arange(6.0).reshape(2, 3).reshape(-1, order="F"))
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_mapped_function_gives_each_point_what_a_call_at_it_gives():
    from formation_mpc.mpc.fastcall import MappedFunction

    f = _example()
    nf = NumericFunction(f)
    m = 4
    mapped = MappedFunction(f, m)
    rng = np.random.default_rng(1)
    xs, Ms = rng.normal(size=(m, 3)), rng.normal(size=(m, 2, 3))
    # A matrix argument is given per point as its entries in column-major order.
    points = mapped(xs, np.array([M.reshape(-1, order="F") for M in Ms]))
    assert len(points) == m
    for k in range(m):
        want = nf(xs[k], Ms[k])
        assert len(points[k]) == len(want)
        for g, w in zip(points[k], want, strict=True):
            # The map runs the same code at each point: identical, not just close.
            assert g.shape == w.shape
            np.testing.assert_array_equal(g, w)
    # One value for all points: a scalar or one point's entries.
    same = mapped(xs[0], 0.5)
    for k in range(m):
        np.testing.assert_array_equal(same[k][1], nf(xs[0], 0.5)[1])
    # Results survive the next call.
    kept = [r.copy() for r in points[2]]
    mapped(np.zeros((m, 3)), 0.0)
    for g, w in zip(points[2], kept, strict=True):
        np.testing.assert_array_equal(g, w)


def test_mapped_function_refuses_wrong_shapes_and_arity():
    from formation_mpc.mpc.fastcall import MappedFunction

    mapped = MappedFunction(_example(), 3)
    with pytest.raises(ConfigurationError, match=r"input 0 \(i0\) must have shape \(3, 3\)"):
        mapped(np.zeros((2, 3)), 0.0)
    with pytest.raises(UsageError, match="expected 2 arguments, got 1"):
        mapped(np.zeros((3, 3)))
    with pytest.raises(ConfigurationError, match="at least 1 point"):
        MappedFunction(_example(), 0)
