"""The paper loop's four FMUs (reference, two controllers, plant) in two independent importers: libcosim (libcosimpy) and ecos (ecospy).

Closed loop reference -> sliding PD -> plant, plus the PD controller fed the same measurements and
references (its outputs unconnected), 200 steps of 5e-5 s with the paper set-point (q0.theta = 5 deg).
Both importers are Jacobi masters (one step of delay on every connection), so the plant trajectory must
also equal run_loop(..., algorithm="jacobi").
"""

from __future__ import annotations

import ctypes
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest_fmu import H, Q, THETA0, V, core_law, loop_connections, paper_core  # noqa: F401

N_STEPS = 200
INSTANCES = (("ref", "ReferenceGenerator"), ("ctrl", "SlidingPDController"), ("plant", "SubmarinePlant"),
             ("pd", "PDController"))
CONNECTIONS = loop_connections("ctrl") + loop_connections("pd", drive=False)
PLANT_OUT = [f"q.{n}" for n in Q] + [f"v.{n}" for n in V] + ["lambda"]


@pytest.fixture(scope="module")
def jacobi_reference():
    from subcontact.core.plant import Plant
    from subcontact.oracle import run_loop
    veh, wall, ref, x0 = paper_core()
    res = run_loop(Plant(veh, wall), core_law("SlidingPDController", veh, wall), ref, x0, 0.0, N_STEPS * H, H,
                   algorithm="jacobi")
    return {c: res[c][-1] for c in PLANT_OUT}


def _outputs_of(model_description_vars):
    return [v for v in model_description_vars if v.causality == "output"]


def _check(values: dict[str, dict[str, float]], reference, compare_lambda: bool):
    for inst, vals in values.items():
        bad = {k: x for k, x in vals.items() if not math.isfinite(x)}
        assert not bad, (inst, bad)
    plant = values["plant"]
    assert abs(plant["q.x"] - 2.0) <= 1e-6, plant["q.x"]            # on the wall
    names = [f"q.{n}" for n in Q] + [f"v.{n}" for n in V] + (["lambda"] if compare_lambda else [])
    got = np.array([plant[c] for c in names])
    ref = np.array([reference[c] for c in names])
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-15)
    # the loop really acts: the controllers command large thrusts, the contact force is near 170 N
    assert abs(values["ctrl"]["u.Z"]) > 1e3 and abs(values["pd"]["u.Z"]) > 1e3
    assert 100.0 < plant["lambda"] < 250.0


def test_libcosim_closed_loop(fmus, jacobi_reference):
    from libcosimpy.CosimEnums import CosimExecutionState, CosimVariableCausality
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    step_ns = int(round(H * 1e9))
    assert step_ns * 1e-9 == H
    ex = CosimExecution.from_step_size(step_size=step_ns)
    idx, vr, outs = {}, {}, {}
    for name, model in INSTANCES:
        idx[name] = ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmus.path[model]), instance_name=name))
        assert idx[name] >= 0, name
        variables = ex.slave_variables(idx[name])
        vr[name] = {v.name.decode(): v.reference for v in variables}
        outs[name] = [v.name.decode() for v in variables
                      if v.causality == CosimVariableCausality.OUTPUT.value]
        assert set(outs[name]) == {v.name for v in _outputs_of(fmus.unzip(model)[1].modelVariables)}, name
    for src, dst in CONNECTIONS:
        si, sv = src.split(".", 1)
        di, dv = dst.split(".", 1)
        # returns the C status: 0 success, -1 failure
        assert ex.connect_real_variables(idx[si], vr[si][sv], idx[di], vr[di][dv]) == 0, (src, dst)
    assert ex.real_initial_value(idx["plant"], vr["plant"]["q0.theta"], THETA0)
    last = CosimObserver.create_last_value()
    ex.add_observer(last)
    assert ex.step(N_STEPS)
    assert ex.status().current_time == N_STEPS * step_ns
    assert ex.status().state != CosimExecutionState.ERROR.value
    values = {name: dict(zip(outs[name], last.last_real_values(idx[name], [vr[name][o] for o in outs[name]])))
              for name, _ in INSTANCES}
    # libcosim transfers connections before doStep, so lambda is observed as produced with the input
    # held over the last step: exactly run_loop's lambda at t_200
    _check(values, jacobi_reference, compare_lambda=True)


def _preload_tbb():
    lib = Path(sys.prefix) / "lib" / "libtbb.so.12"
    assert lib.is_file(), f"{lib} missing (the tbb wheel provides it)"
    ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)


def test_ecos_closed_loop(fmus, jacobi_reference):
    _preload_tbb()
    from ecospy import EcosSimulation, EcosSimulationStructure
    from ecospy.lib import EcosLib

    EcosLib.set_log_level("warn")
    ss = EcosSimulationStructure()
    for name, model in INSTANCES:
        ss.add_model(name, str(fmus.path[model]))
    for src, dst in CONNECTIONS:
        ss.make_real_connection(src.replace(".", "::", 1), dst.replace(".", "::", 1))
    ss.add_parameter_set("init", {"plant::q0.theta": THETA0})
    sim = EcosSimulation(structure=ss, step_size=H)
    try:
        assert sim.init(parameter_set="init")
        assert sim.get_real("plant::q.theta") == pytest.approx(THETA0, abs=1e-15)
        sim.step(N_STEPS)
        assert sim.get_time() == pytest.approx(N_STEPS * H, rel=1e-9)
        values = {}
        for name, model in INSTANCES:
            values[name] = {v.name: sim.get_real(f"{name}::{v.name}")
                            for v in _outputs_of(fmus.unzip(model)[1].modelVariables)}
    finally:
        sim.terminate()
    # ecos transfers after doStep: the observed lambda already uses the new input, so compare q and v only
    _check(values, jacobi_reference, compare_lambda=False)
