"""200 instantiate/free cycles of each FMU in one process: no error, no memory growth.

Runs in a fresh interpreter (one process for all our FMUs), so that the measurement is not disturbed
by the rest of the test session and the session is not disturbed by 800 instances.
"""

from __future__ import annotations

import json

import pytest
from conftest_fmu import MODELS, run_python  # noqa: F401

CYCLES, EARLY = 200, 20
MAX_GROWTH_MB = 20.0

LIFECYCLE_SCRIPT = r"""
import json, math, sys, time
from ctypes import byref
import psutil
from fmpy import read_model_description
from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.logging import addLoggerProxy

dirs, cycles, early = json.loads(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
BAD = []
cb = fmi2CallbackFunctions()
cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, st, cat, msg: BAD.append(
    (int(st), msg.decode(errors="replace") if msg else "")) if st >= 2 else None)
cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
addLoggerProxy(byref(cb))
proc = psutil.Process()
out = {"models": {}, "sys_path_before": len(sys.path)}
for model, ud in dirs.items():
    md = read_model_description(ud)
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    r = {"errors": []}
    t = time.perf_counter()
    for i in range(cycles):
        try:
            s = FMU2Slave(guid=md.guid, unzipDirectory=ud, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName=f"{model}_{i}")
            s.instantiate(callbacks=cb, loggingOn=True)
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            s.exitInitializationMode()
            s.doStep(currentCommunicationPoint=0.0, communicationStepSize=5e-5)
            if not all(math.isfinite(x) for x in s.getReal(outs)):
                r["errors"].append(f"cycle {i}: non-finite output")
            s.terminate()
            s.freeInstance()
        except Exception as exc:
            r["errors"].append(f"cycle {i}: {exc!r}")
            break
        if i + 1 == early:
            r["rss_early"] = proc.memory_info().rss
    r["rss_end"] = proc.memory_info().rss
    r["seconds"] = time.perf_counter() - t
    out["models"][model] = r
out["fmi_errors"] = BAD
out["sys_path_after"] = len(sys.path)
print(json.dumps(out), flush=True)
"""


@pytest.fixture(scope="module")
def lifecycle(fmus):
    dirs = {m: fmus.unzip(m)[0] for m in MODELS}
    proc, res = run_python(LIFECYCLE_SCRIPT, json.dumps(dirs), CYCLES, EARLY, timeout=600)
    assert proc.returncode == 0 and res is not None, proc.stderr[-3000:]
    return res


def test_cycles_without_error(lifecycle):
    for model, r in lifecycle["models"].items():
        assert r["errors"] == [], (model, r["errors"][:3])
    assert lifecycle["fmi_errors"] == [], lifecycle["fmi_errors"][:3]


@pytest.mark.parametrize("model", MODELS)
def test_no_memory_growth(lifecycle, model):
    r = lifecycle["models"][model]
    growth = (r["rss_end"] - r["rss_early"]) / 1e6
    assert growth <= MAX_GROWTH_MB, f"{model}: RSS grew {growth:.1f} MB from cycle {EARLY} to {CYCLES}"


def test_cycles_take_reasonable_time(lifecycle):
    total = sum(r["seconds"] for r in lifecycle["models"].values())
    per = {m: round(r["seconds"], 2) for m, r in lifecycle["models"].items()}
    assert total < 60.0, f"{CYCLES} cycles of our FMUs took {total:.1f} s: {per}"


def test_instantiation_does_not_grow_sys_path(lifecycle):
    grown = lifecycle["sys_path_after"] - lifecycle["sys_path_before"]
    assert grown <= len(MODELS), f"sys.path grew by {grown} entries over {CYCLES * len(MODELS)} instances"
