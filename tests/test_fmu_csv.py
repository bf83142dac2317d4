"""Each FMU simulated on its own with fmpy.simulate_fmu from an input CSV matches a reference CSV
computed here from the core objects directly (no FMU): the plant stepped by core.plant.Plant, the
controllers evaluated by the core control laws, the reference generator by core.reference.

fmpy's co-simulation loop: inputs of t_k are applied, doStep(t_k, h), outputs sampled at t_{k+1}.
So the plant row at t_k holds x_k and lambda(x_k, u); a (sampled, held) controller row at t_{k+1} holds
the output it computed at t_k, and its row at t_0 the output of t_0.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest_fmu import (CONTROLLERS, FC, H, PLANT_U, Q, U, V, controller_inputs, core_law,  # noqa: F401
                          rel_err)

N_STEPS = 400
TOL = 1e-9


def _write_csv(path, names, rows):
    rows = np.asarray(rows, dtype=float)
    assert rows.shape[1] == len(names)
    np.savetxt(path, rows, delimiter=",", header=",".join(names), comments="", fmt="%.17g")
    return path


def _read_csv(path):
    from fmpy.util import read_csv
    return read_csv(str(path))


def _simulate(fmus, model, outputs, input_csv=None, start_values=None):
    from fmpy import simulate_fmu
    kw = {}
    if input_csv is not None:
        kw["input"] = _read_csv(input_csv)
    return simulate_fmu(str(fmus.path[model]), start_time=0.0, stop_time=N_STEPS * H, step_size=H,
                        output_interval=H, output=outputs, start_values=start_values or {},
                        fmi_type="CoSimulation", **kw)


def _compare(result, ref_csv, outputs):
    ref = _read_csv(ref_csv)
    assert len(result) == len(ref) == N_STEPS + 1
    np.testing.assert_allclose(result["time"], ref["time"], rtol=0, atol=1e-12)
    errs = {c: rel_err(result[c], ref[c]) for c in outputs}
    bad = {c: e for c, e in errs.items() if not e <= TOL}
    assert not bad, bad
    return ref


def _times():
    return [k * H for k in range(N_STEPS + 1)]


# ------------------------------------------------------------------------------------------------

PLANT_OUTPUTS = ([f"q.{n}" for n in Q] + [f"v.{n}" for n in V] + [f"q_dot.{n}" for n in Q]
                 + ["lambda", "varphi"] + [f"F_c.{c}" for c in FC])


def test_plant_matches_core_plant(fmus, tmp_path):
    from subcontact.core.contact import Wall
    from subcontact.core.kinematics import q_dot_from_v
    from subcontact.core.plant import Plant
    from subcontact.core.vehicle import load_vehicle

    names = [f"u.{n}" for n in U]
    u = tuple(PLANT_U[n] for n in names)
    inp = _write_csv(tmp_path / "SubmarinePlant_in.csv", ["time"] + names, [(t,) + u for t in _times()])

    plant = Plant(load_vehicle("rexrov"), Wall())
    x = (2.0, 0.0, 1.0, 0.0, 0.0, 0.0) + (0.0,) * 6          # the FMU's default q0, v0
    rows = []
    for k, t in enumerate(_times()):
        q, v = x[:6], x[6:]
        lam = plant.contact_force(x, u)
        rows.append((t,) + q + v + tuple(q_dot_from_v(q, v)) + (lam, plant.constraint_error(x)[0])
                    + tuple(plant.contact_wrench_inertial(x, lam)))
        if k < N_STEPS:
            x = plant.step(x, u, H)
    ref_csv = _write_csv(tmp_path / "SubmarinePlant_ref.csv", ["time"] + PLANT_OUTPUTS, rows)

    res = _simulate(fmus, "SubmarinePlant", PLANT_OUTPUTS, input_csv=inp)
    ref = _compare(res, ref_csv, PLANT_OUTPUTS)
    assert np.ptp(ref["v.w"]) > 1e-4 and np.ptp(ref["q.theta"]) > 1e-7     # the input moves the vehicle
    assert np.max(np.abs(ref["q.x"] - 2.0)) < 1e-9


# ------------------------------------------------------------------------------------------------

CONTROLLER_INPUTS = ([f"q.{n}" for n in Q] + [f"v.{n}" for n in V] + ["lambda"] + [f"q_d.{n}" for n in Q]
                     + [f"q_dot_d.{n}" for n in Q] + ["lambda_d"])
CONTROLLER_OUTPUTS = [f"u.{n}" for n in U] + [f"S_qp.{n}" for n in Q] + ["S_qF"]


@pytest.mark.parametrize("model", CONTROLLERS)
def test_controller_matches_core_law(fmus, tmp_path, model):
    from subcontact.core.contact import Wall
    from subcontact.core.control import Measurement
    from subcontact.core.vehicle import load_vehicle

    rows_in = [[t] + [controller_inputs(t)[n] for n in CONTROLLER_INPUTS] for t in _times()]
    inp = _write_csv(tmp_path / f"{model}_in.csv", ["time"] + CONTROLLER_INPUTS, rows_in)
    signals = _read_csv(inp)           # exactly the values fmpy will apply

    veh = load_vehicle("rexrov")
    law = core_law(model, veh, Wall())
    state = law.initial_state()
    outs = []
    for k, t in enumerate(_times()):
        s = {n: float(signals[n][k]) for n in CONTROLLER_INPUTS}
        meas = Measurement(tuple(s[f"q.{n}"] for n in Q), tuple(s[f"v.{n}"] for n in V), s["lambda"])
        out, state = law.output(state, t, meas, tuple(s[f"q_d.{n}"] for n in Q),
                                tuple(s[f"q_dot_d.{n}"] for n in Q), s["lambda_d"])
        outs.append(tuple(out.u) + tuple(out.S_qp) + (out.S_qF,))
    held = [outs[0]] + outs[:-1]       # row t_{k+1}: the output computed at t_k
    ref_csv = _write_csv(tmp_path / f"{model}_ref.csv", ["time"] + CONTROLLER_OUTPUTS,
                         [(t,) + o for t, o in zip(_times(), held)])

    res = _simulate(fmus, model, CONTROLLER_OUTPUTS, input_csv=inp)
    ref = _compare(res, ref_csv, CONTROLLER_OUTPUTS)
    assert np.ptp(ref["u.X"]) > 1.0 and np.ptp(ref["u.Z"]) > 1.0


# ------------------------------------------------------------------------------------------------

REF_OUTPUTS = [f"q_d.{n}" for n in Q] + [f"q_dot_d.{n}" for n in Q] + ["lambda_d"]
# one profile of each kind; discontinuities placed between communication points
PROFILES = {
    "x": dict(kind="sinusoid", value=2.0, amplitude=0.1, period=0.004, phase=0.3, t0=0.0005),
    "y": dict(kind="constant", value=0.25),
    "z": dict(kind="smooth_step", value=1.0, amplitude=0.5, t0=0.0013, duration=0.006),
    "theta": dict(kind="step", value=0.0, amplitude=0.1, t0=0.00512),
    "psi": dict(kind="ramp", value=0.1, amplitude=-0.2, t0=0.00231, duration=0.0101),
    "lambda": dict(kind="ramp", value=0.0, amplitude=170.0, t0=0.001, duration=0.008),
}


def test_reference_generator_matches_core_reference(fmus, tmp_path):
    from subcontact.core.reference import Profile, Reference
    from subcontact.fmu_glue.specs import PROFILE_CODES

    start = {}
    for ch, p in PROFILES.items():
        for key, val in p.items():
            start[f"ref.{ch}.{key}"] = PROFILE_CODES[val] if key == "kind" else val
    prof = {ch: Profile(**PROFILES.get(ch, {})) for ch in Q + ("lambda",)}
    reference = Reference(q=tuple(prof[ch] for ch in Q), lam=prof["lambda"])
    rows = []
    for t in _times():
        q_d, qd_d, lam_d = reference.evaluate(t)
        rows.append((t,) + tuple(q_d) + tuple(qd_d) + (lam_d,))
    ref_csv = _write_csv(tmp_path / "ReferenceGenerator_ref.csv", ["time"] + REF_OUTPUTS, rows)

    res = _simulate(fmus, "ReferenceGenerator", REF_OUTPUTS, start_values=start)
    ref = _compare(res, ref_csv, REF_OUTPUTS)
    for c in ("q_d.x", "q_d.z", "q_d.theta", "q_d.psi", "lambda_d", "q_dot_d.x", "q_dot_d.z"):
        assert np.ptp(ref[c]) > 0.0, c
    assert math.isclose(ref["q_d.y"][-1], 0.25)
