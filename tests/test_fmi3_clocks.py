"""The sliding-PD controller's input clock through fmpy's FMU3Slave (ctypes calls, no master of ours): the
interval is the parameter expected_step, read with fmi3GetIntervalDecimal (Changed in initialization mode,
Unchanged after it), the importer cannot set it; the outputs change only in fmi3UpdateDiscreteStates of an
activation and equal the core law's sample; logging categories (logEvents) and logging off. Each for the
standalone FMU and for the Python FMU's FMI 3 build."""

from __future__ import annotations

import ctypes

import pytest
from fmpy.fmi1 import FMICallException

from fmi3_builds import build_fmi3

H = 5e-5


@pytest.fixture(scope="module", params=["standalone", pytest.param("python", marks=pytest.mark.slow)])
def ctrl(request, tmp_path_factory):
    """The standalone FMI 3 controller, and its Python FMI 3 build (the same clock on our FMI 3 layer for Python
    slaves, subcontact.python_fmi3)."""
    d = tmp_path_factory.mktemp("fmi3c")
    if request.param == "python":
        from subcontact.build import FMUS
        from subcontact.python_fmi3 import build_python3
        return build_python3(next(f for f in FMUS if f.model == "SlidingPDController"), d)
    return build_fmi3(d, ("SlidingPDController",))["SlidingPDController"]


class Log:
    def __init__(self):
        self.rows = []

    def __call__(self, env, status, category, message):
        self.rows.append((status, category.decode(), message.decode()))


def _slave(path, tmp_path, log, event_mode=True):
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(path), unzipdir=str(tmp_path / "x")),
                  modelIdentifier="SlidingPDController", instanceName="ctrl")
    s.instantiate(loggingOn=True, eventModeUsed=event_mode, logMessage=log)
    return s, vr


def _interval(s, vr):
    vrs = (ctypes.c_uint32 * 1)(vr["sample"])
    T = (ctypes.c_double * 1)()
    q = (ctypes.c_int * 1)()
    s.getIntervalDecimal(vrs, T, q)
    return T[0], q[0]


def _inputs(t):
    return {"q": [2.0 + t, 0.0, 1.0, 0.0, 0.05, 0.0], "v": [0.1, 0.0, 0.0, 0.0, 0.0, 0.0], "lambda": [10.0 + 1e4 * t],
            "q_d": [2.5, 0.0, 1.0, 0.0, 0.0, 0.0], "q_dot_d": [0.0] * 6, "lambda_d": [170.0]}


def _tick(s, vr, t):
    s.setClock([vr["sample"]], [True])
    for name, vals in _inputs(t).items():
        s.setFloat64([vr[name]], vals)
    s.updateDiscreteStates()
    return s.getFloat64([vr["u"]], nValues=6)


def test_interval_from_expected_step_and_outputs_only_at_activations(ctrl, tmp_path):
    log = Log()
    s, vr = _slave(ctrl, tmp_path, log)
    s.enterInitializationMode(startTime=0.0)
    s.setFloat64([vr["expected_step"]], [3 * H])
    assert _interval(s, vr) == (3 * H, 2)                    # fmi3IntervalChanged in initialization mode
    s.exitInitializationMode()
    assert _interval(s, vr) == (3 * H, 1)                    # fmi3IntervalUnchanged after it
    with pytest.raises(FMICallException) as err:
        s.setIntervalDecimal((ctypes.c_uint32 * 1)(vr["sample"]), (ctypes.c_double * 1)(1e-3))
    assert err.value.status == 3 and "expected_step" in log.rows[-1][2]
    us, t = [], 0.0
    for k in range(12):
        t = k * H
        if k % 3 == 0:
            if k:
                s.enterEventMode()
            us.append(_tick(s, vr, t))
            s.enterStepMode()
        else:   # between activations: the clocked inputs cannot be set, the outputs hold
            before = len(log.rows)
            with pytest.raises(FMICallException) as err:
                s.setFloat64([vr["lambda"]], [1e6])
            assert err.value.status == 3 and len(log.rows) == before + 1 and "clocked input" in log.rows[-1][2]
            assert s.getFloat64([vr["u"]], nValues=6) == us[-1]
        s.doStep(t, H)
        assert s.getFloat64([vr["u"]], nValues=6) == us[-1]  # fmi3DoStep never changes a clocked output
    assert len(us) == 4 and len({tuple(u) for u in us}) == 4  # each activation a new sample
    s.terminate()
    s.freeInstance()


def test_samples_equal_the_core_law_sampled_at_the_ticks(ctrl, tmp_path):
    """The controller's u at each activation = the core sliding-PD law (core/control.py, no FMI layer) sampled
    at the same instants with the same inputs: the clock commits one sample per activation, none in between."""
    from conftest_fmu import core_law, paper_core
    from subcontact.core.control import Measurement
    veh, wall = paper_core()[:2]
    law = core_law("SlidingPDController", veh, wall)
    state = law.initial_state()
    log = Log()
    s, vr = _slave(ctrl, tmp_path, log)
    s.enterInitializationMode(startTime=0.0)
    s.setFloat64([vr["expected_step"]], [2 * H])
    s.exitInitializationMode()
    got, want = [], []
    for k in range(0, 10, 2):
        t = k * H
        if k:
            s.enterEventMode()
        got.append(_tick(s, vr, t))
        s.enterStepMode()
        s.doStep(t, H)
        s.doStep(t + H, H)
        x = _inputs(t)
        out, state = law.output(state, t, Measurement(tuple(x["q"]), tuple(x["v"]), x["lambda"][0]),
                                tuple(x["q_d"]), tuple(x["q_dot_d"]), x["lambda_d"][0])
        want.append(list(out.u))
    assert got == want        # the same kernel, sampled at the same instants: the same numbers
    s.terminate()
    s.freeInstance()


def test_clocked_fmu_refuses_an_importer_without_event_mode(ctrl, tmp_path):
    log = Log()
    with pytest.raises(Exception, match="Failed to instantiate"):   # fmpy's words for a NULL instance
        _slave(ctrl, tmp_path, log, event_mode=False)
    assert len(log.rows) == 1 and log.rows[0][0] == 3 and "eventModeUsed" in log.rows[0][2]


def test_log_categories_and_logging_off(ctrl, tmp_path):
    log = Log()
    s, vr = _slave(ctrl, tmp_path, log)
    s.setDebugLogging(True, ["logEvents"])
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    log.rows.clear()
    _tick(s, vr, 0.0)
    assert log.rows and all(r[1] == "logEvents" and r[0] == 0 for r in log.rows)
    assert any("sample at t = 0" in r[2] for r in log.rows)
    s.enterStepMode()
    s.setDebugLogging(False, [])
    log.rows.clear()
    with pytest.raises(FMICallException) as err:
        s.updateDiscreteStates()          # wrong state, but logging is off: no callback at all
    assert err.value.status == 3 and log.rows == []
    with pytest.raises(FMICallException) as err:
        s.setDebugLogging(True, ["logNoSuchThing"])
    assert err.value.status == 3 and "logNoSuchThing" in log.rows[-1][2]
    s.terminate()
    s.freeInstance()
