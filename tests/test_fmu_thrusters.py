"""Thrusters FMU: the built FMU under fmpy against the core and independent solutions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from scipy.optimize import lsq_linear

from conftest_fmu import STATUS_ERROR, FmiLog, Slave  # noqa: F401
from subcontact.core.thrusters import load_thrusters

U = ("X", "Y", "Z", "K", "M", "N")
H = 1e-3


def _run(s, u, n, k0=0, h=H):
    names = [f"tau.{c}" for c in U] + [f"f.{i}" for i in range(8)] + [f"f_cmd.{i}" for i in range(8)] \
        + [f"residual.{c}" for c in U] + ["saturated_fraction"]
    s.set({f"u.{c}": x for c, x in zip(U, u)})
    rows = []
    for k in range(k0, k0 + n):
        rows.append(s.get(names))
        s.fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)   # raises on an error status
    rows.append(s.get(names))
    return np.array(rows)


@pytest.fixture
def thr(fmus):
    s = Slave(fmus, "Thrusters", name="thr").instantiate()
    yield s
    s.free()


def test_unsaturated_step_response_and_steady_state(thr):
    """Default RexROV, lsq: f_i(t_k) = f_cmd,i (1 - exp(-t_k / 0.05)) and tau -> u to 1e-9."""
    thr.setup({})
    u = np.array([1000.0, -500.0, -3000.0, 200.0, -400.0, 500.0])
    rows = _run(thr, u, 1000)
    t = np.arange(1001) * H
    f_cmd = rows[0, 14:22]
    B = load_thrusters("rexrov").matrix()
    assert np.abs(B @ f_cmd - u).max() < 1e-9
    expected = f_cmd[None, :] * (1.0 - np.exp(-t / 0.05))[:, None]
    assert np.abs(rows[:, 6:14] - expected).max() < 1e-9
    assert np.abs(rows[-1, 0:6] - u).max() < 1e-9 * 3000 + 3000 * math.exp(-1.0 / 0.05)
    assert np.all(rows[:, 28] == 0.0)


def test_saturated_command_within_limits_and_residual_is_scipy(thr):
    thr.setup({})
    rex = load_thrusters("rexrov")
    B, lo, hi = rex.matrix(), np.array(rex.f_min), np.array(rex.f_max)
    rng = np.random.default_rng(7)
    for j in range(5):
        u = rng.normal(size=6) * 6000.0
        rows = _run(thr, u, 3, k0=3 * j)
        f_cmd, res = rows[-1, 14:22], rows[-1, 22:28]
        assert np.all(np.abs(f_cmd) <= 2000.0 + 1e-9)
        ref = lsq_linear(B, u, bounds=(lo, hi), method="bvls", tol=1e-15)
        assert np.abs(res - (u - B @ ref.x)).max() < 1e-6
        assert rows[-1, 28] > 0.0
        assert np.all(np.abs(rows[:, 6:14]) <= 2000.0 + 1e-9)   # the lagged thrust stays within limits too


def test_pinv_clip_leaks_pitch(thr):
    thr.setup({"allocation": 0, "steady_start": 1})
    rows = _run(thr, (1.5 * 5533.25, 0, 0, 0, 0, 0), 2)
    assert rows[0, 0] == pytest.approx(5471, abs=1) and rows[0, 4] == pytest.approx(365, abs=1)
    assert rows[-1, 4] == pytest.approx(365, abs=1)          # steady start: no transient


def test_state_rollback_replays_identically(thr):
    thr.setup({})
    _run(thr, (3000.0, 0, 9000.0, 0, 100.0, 0), 10)
    st = thr.fmu.getFMUstate()
    a = _run(thr, (6000.0, 4000.0, 9000.0, 0, 100.0, 3000.0), 20, k0=10)
    thr.fmu.setFMUstate(st)
    b = _run(thr, (6000.0, 4000.0, 9000.0, 0, 100.0, 3000.0), 20, k0=10)
    thr.fmu.freeFMUstate(st)
    assert np.array_equal(a, b)


def test_bad_parameter_is_named(fmus):
    log = FmiLog()
    s = Slave(fmus, "Thrusters", name="bad", log=log).instantiate()
    try:
        # FMI 2.0: an invalid parameter makes fmi2ExitInitializationMode return fmi2Error, with the reason logged
        with pytest.raises(FMICallException) as exc:
            s.setup({"thruster3.f_min": 5.0})
        assert exc.value.status == STATUS_ERROR
        text = "\n".join(log.with_status(STATUS_ERROR))
        assert "'thruster3.f_min' must be a finite number <= 0 N, got 5" in text
        with pytest.raises(FMICallException):
            s.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
        assert math.isnan(s.get(['tau.X'])[0])
    finally:
        s.free()
