"""Bad inputs and parameters become FMI error statuses with a log message naming the variable, and the
sliding PD controller warns at initialization when the expected step breaks the force-loop bound."""

from __future__ import annotations

import json
import math
import re

import pytest
from conftest_fmu import (H, PLANT_U, STATUS_DISCARD, STATUS_ERROR, STATUS_FATAL, STATUS_WARNING,  # noqa: F401
                          FmiLog, Slave, controller_inputs, run_python)


def _fresh_instance_works(fmus, model):
    """After a failed instance was freed, the same FMU still instantiates and steps in this process."""
    s = Slave(fmus, model, name="after").instantiate().setup()
    s.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    out = s.get(s.outputs)
    s.free()
    assert all(math.isfinite(x) for x in out)


# ------------------------------------------------------------------------------------------------
# Bad input
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("model, name, value", [
    ("SubmarinePlant", "u.X", math.nan),
    ("SubmarinePlant", "u.N", math.inf),
    ("SlidingPDController", "lambda", math.nan),
    ("PDController", "q.z", -math.inf),
])
def test_non_finite_input_fails_do_step_and_is_logged(fmus, model, name, value):
    from fmpy.fmi1 import FMICallException
    log = FmiLog()
    s = Slave(fmus, model, name="bad_input", log=log).instantiate().setup()
    good = PLANT_U if model == "SubmarinePlant" else controller_inputs(0.0)
    s.set(good)
    s.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    log.clear()
    s.set({name: value})
    with pytest.raises(FMICallException) as exc:
        s.fmu.doStep(currentCommunicationPoint=H, communicationStepSize=H)
    assert exc.value.status in (STATUS_DISCARD, STATUS_ERROR), exc.value.status
    named = [m for m in log.with_status(STATUS_ERROR, STATUS_FATAL) if f"'{name}'" in m]
    assert named, log.text()
    s.free()            # terminate + freeInstance after the failed step
    _fresh_instance_works(fmus, model)


# ------------------------------------------------------------------------------------------------
# Bad parameters
#
# Each case runs in a fresh interpreter (pythonfmu 0.7.0's binary, which our FMI layer replaced, reported a
# Python exception as fmi2Fatal and freed objects twice after it: a crash after a few repetitions).
# ------------------------------------------------------------------------------------------------

BAD_PARAM_SCRIPT = r"""
import json, math, sys
from ctypes import byref
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException, calloc, free
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.logging import addLoggerProxy

ud, params, cycles = sys.argv[1], json.loads(sys.argv[2]), int(sys.argv[3])
md = read_model_description(ud)
vr = {v.name: v.valueReference for v in md.modelVariables}
outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
MSGS = []
cb = fmi2CallbackFunctions()
cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, st, cat, msg: MSGS.append(
    (int(st), cat.decode() if cat else "", msg.decode(errors="replace") if msg else "")))
cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
addLoggerProxy(byref(cb))

def slave(name):
    s = FMU2Slave(guid=md.guid, unzipDirectory=ud, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    s.instantiate(callbacks=cb, loggingOn=True)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    return s

res = {"cycles": []}
for i in range(cycles):
    c = {}
    s = slave(f"bad{i}")
    s.setReal([vr[k] for k in params], [float(x) for x in params.values()])
    try:
        s.exitInitializationMode()
        c["raised"] = None
    except FMICallException as exc:
        c["raised"] = exc.status
    try:
        s.doStep(currentCommunicationPoint=0.0, communicationStepSize=5e-5)
        c["step_status"] = 0
    except FMICallException as exc:
        c["step_status"] = exc.status
    c["logs"] = list(MSGS)
    MSGS.clear()
    s.freeInstance()
    c["freed"] = True
    g = slave(f"good{i}")
    g.exitInitializationMode()
    g.doStep(currentCommunicationPoint=0.0, communicationStepSize=5e-5)
    c["fresh_finite"] = all(math.isfinite(x) for x in g.getReal(outs))
    g.terminate()
    g.freeInstance()
    res["cycles"].append(c)
    print(json.dumps(res), flush=True)
"""

WALL_N_ZERO = {"wall.n.x": 0.0, "wall.n.y": 0.0, "wall.n.z": 0.0}
BAD_PARAMETERS = [
    ("SubmarinePlant", {"vehicle.mass": -1.0}, "vehicle.mass"),
    ("SubmarinePlant", WALL_N_ZERO, "wall.n"),
    ("SubmarinePlant", {"wall.mu_s": 0.1, "wall.mu_d": 0.3}, "wall.mu_s"),
    ("SubmarinePlant", {"current.tau": 0.0}, "current.tau"),
    ("SubmarinePlant", {"current.interval": 0.0}, "current.interval"),
    ("SubmarinePlant", {"current.interval": -1.0}, "current.interval"),
    ("SubmarinePlant", {"wall.restitution": 0.0}, "wall.restitution"),
    ("SlidingPDController", {"beta": -1.0}, "beta"),
    ("SlidingPDController", WALL_N_ZERO, "wall.n"),
    ("PDController", {"k_p": -1.0}, "k_p"),
]
_IDS = [f"{m}-{n}" for m, _, n in BAD_PARAMETERS]
_BAD_RESULTS: dict = {}


def _bad_parameter_run(fmus, model, params, cycles=1):
    key = (model, json.dumps(params, sort_keys=True), cycles)
    if key not in _BAD_RESULTS:
        ud, _ = fmus.unzip(model)
        _BAD_RESULTS[key] = run_python(BAD_PARAM_SCRIPT, ud, json.dumps(params), cycles)
    return _BAD_RESULTS[key]


@pytest.mark.parametrize("model, params, name", BAD_PARAMETERS, ids=_IDS)
def test_bad_parameter_fails_initialization(fmus, model, params, name):
    proc, res = _bad_parameter_run(fmus, model, params)
    assert proc.returncode == 0 and res is not None, proc.stderr[-3000:]
    (c,) = res["cycles"]
    # FMI 2.0: an invalid parameter makes exitInitializationMode return fmi2Error (our FMI layer; pythonfmu
    # 0.7.0's binary ignored the slave's status there), with a log line naming it; doStep is refused after it
    assert c["raised"] == STATUS_ERROR, c
    errors = [m for st, _, m in c["logs"] if st == STATUS_ERROR]
    assert any("invalid parameter" in m for m in errors), c["logs"]
    assert c["step_status"] == STATUS_ERROR, c
    assert c["freed"] and c["fresh_finite"], c


@pytest.mark.parametrize("model, params, name", BAD_PARAMETERS, ids=_IDS)
def test_bad_parameter_log_names_the_parameter(fmus, model, params, name):
    proc, res = _bad_parameter_run(fmus, model, params)
    assert res is not None, proc.stderr[-3000:]
    errors = [m for st, _, m in res["cycles"][0]["logs"] if st in (STATUS_ERROR, STATUS_FATAL)]
    pattern = re.compile(r"'" + re.escape(name) + r"(\.[xyz])?'")
    assert any(pattern.search(m) for m in errors), errors


def test_repeated_bad_parameter_keeps_process_usable(fmus):
    """pythonfmu 0.7.0's binary freed the slave's Python objects twice after an exception + freeInstance (a
    crash after 2-3 cycles); with our FMI layer failed instances are freed and fresh ones work, cycle after
    cycle (tests/test_native_host.py does 1000 in a C host)."""
    cycles = 6
    proc, res = _bad_parameter_run(fmus, "SlidingPDController", {"beta": -1.0}, cycles)
    done = len(res["cycles"]) if res else 0
    assert proc.returncode == 0 and done == cycles, (
        f"returncode {proc.returncode} after {done}/{cycles} cycles: {proc.stderr.strip()[-600:]}")
    assert all(c["fresh_finite"] for c in res["cycles"])


# ------------------------------------------------------------------------------------------------
# Stability-bound warning
# ------------------------------------------------------------------------------------------------

def _bound_G():
    """Loop gain of the paper wall from the gains alone: G = 1 + gamma2 mu + beta k_d M_hat_x
    (docs/force_loop_bound.md), computed here independently of core/stability.py."""
    from subcontact.core.control import SlidingPDGains
    from subcontact.core.vehicle import load_vehicle
    g = SlidingPDGains(M_hat=load_vehicle("rexrov").M_hat())
    return 1.0 + g.gamma2 * g.mu + g.beta * g.k_d * g.M_hat[0]


def _numbers(text):
    return [float(x) for x in re.findall(r"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?", text)]


def _init_controller(fmus, params):
    log = FmiLog()
    s = Slave(fmus, "SlidingPDController", name="bound", log=log).instantiate()
    s.setup(params)       # exitInitializationMode must succeed: a warning, not an error
    return s, log


def test_expected_step_beyond_bound_warns(fmus):
    G = _bound_G()
    jacobi, gauss_seidel = 1.0 / G, 2.0 / G
    assert 7.5e-5 < jacobi < 7.7e-5 and 1.5e-4 < gauss_seidel < 1.52e-4
    s, log = _init_controller(fmus, {"expected_step": 1e-3})
    s.free()
    warnings = [m for m in log.with_status(STATUS_WARNING) if "stability bound" in m]
    assert len(warnings) == 1, log.text()
    nums = _numbers(warnings[0])
    for bound in (jacobi, gauss_seidel):
        assert any(abs(x - bound) <= 1e-5 * bound for x in nums), (bound, warnings[0])
    assert "expected_step" in warnings[0]
    assert not log.with_status(STATUS_ERROR, STATUS_FATAL), log.text()


def test_expected_step_within_bound_does_not_warn(fmus):
    s, log = _init_controller(fmus, {"expected_step": 5e-5})
    for k in range(3):
        s.set(controller_inputs(k * H))
        s.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
    s.free()
    assert not [m for _, _, m in log.messages if "stability bound" in m], log.text()
    assert not log.with_status(STATUS_WARNING, STATUS_ERROR, STATUS_FATAL), log.text()


def test_actual_step_beyond_bound_warns_at_first_do_step(fmus):
    """expected_step left at 5e-5 but the importer steps with 1e-3 s: warned once, at the first doStep."""
    s, log = _init_controller(fmus, {})
    assert not [m for _, _, m in log.messages if "stability bound" in m], log.text()
    for k in range(3):
        s.set(controller_inputs(k * 1e-3))
        s.fmu.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
    s.free()
    warnings = [m for m in log.with_status(STATUS_WARNING) if "stability bound" in m]
    assert len(warnings) == 1, log.text()
    assert any(abs(x - 1.0 / _bound_G()) <= 1e-5 / _bound_G() for x in _numbers(warnings[0]))
