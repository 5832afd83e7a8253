"""Compilation to C: cached by hash, skipped when it would not pay, optional altogether."""

import logging
import warnings

import casadi as ca
import numpy as np
import pytest

from formation_mpc.mpc import codegen


def _function(name="fmpc_test_square"):
    x = ca.SX.sym("x", 2)
    return ca.Function(name, [x], [ca.sumsqr(x)])


def test_optimisation_level_falls_with_size_and_large_sources_stay_uncompiled():
    assert codegen.optimisation_flag(10_000) == "-O2"
    assert codegen.optimisation_flag(2_000_000) == "-O1"
    assert codegen.optimisation_flag(codegen.MAX_SOURCE_BYTES) is None


def test_compiled_once_then_loaded_from_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FORMATION_MPC_CACHE", str(tmp_path))
    monkeypatch.delenv("FORMATION_MPC_NO_COMPILE", raising=False)
    if codegen._compiler() is None:
        pytest.skip("no C compiler on this machine")
    _, info = codegen.compile_functions([_function()], tag="t")
    assert info.compiled and not info.cached and info.library.startswith(str(tmp_path))
    again, info2 = codegen.compile_functions([_function()], tag="t")
    assert info2.compiled and info2.cached and info2.seconds == 0.0
    assert info2.library == info.library
    assert float(again["fmpc_test_square"]([3.0, 4.0])) == 25.0


def test_large_source_is_left_to_the_virtual_machine(tmp_path, monkeypatch, caplog):
    monkeypatch.setenv("FORMATION_MPC_CACHE", str(tmp_path))
    monkeypatch.delenv("FORMATION_MPC_NO_COMPILE", raising=False)
    monkeypatch.setattr(codegen, "MAX_SOURCE_BYTES", 100)  # any source is "large" now
    f = _function()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a deliberate choice, not a degraded mode: no warning
        with caplog.at_level(logging.INFO, logger="formation_mpc"):
            funcs, info = codegen.compile_functions([f], tag="t")
    assert not info.compiled and "virtual machine" in info.reason
    assert "not compiling t" in caplog.text
    assert funcs["fmpc_test_square"] is f
    assert list(tmp_path.iterdir()) == []


def test_switched_off_by_the_environment(monkeypatch):
    monkeypatch.setenv("FORMATION_MPC_NO_COMPILE", "1")
    f = _function()
    funcs, info = codegen.compile_functions([f], tag="t")
    assert not info.compiled and "FORMATION_MPC_NO_COMPILE" in info.reason
    assert funcs["fmpc_test_square"] is f
    assert np.isclose(float(funcs["fmpc_test_square"]([1.0, 2.0])), 5.0)
