"""The five FMUs (plant, sensors, sliding PD at 1 kHz, thrusters, reference) stepped at their own rates by a
minimal hand-written multi-rate loop over fmpy equal the monolithic core loop subcontact.oracle
(the semantics its docstring states) number for number: the FMUs' sampling, hold, noise, allocation and lag
are the core's."""

from __future__ import annotations

import numpy as np
from conftest_fmu import Q, THETA0, U, V, Slave, paper_core  # noqa: F401

H = 5e-5
N_C = 20            # controller every 20 base steps: 1 kHz
T_END = 0.06


def _fmu_loop(fmus):
    plant = Slave(fmus, "SubmarinePlant", name="plant").instantiate().setup({"q0.theta": THETA0})
    sens = Slave(fmus, "Sensors", name="sens").instantiate().setup({})
    ctrl = Slave(fmus, "SlidingPDController", name="ctrl").instantiate().setup({"expected_step": N_C * H})
    thr = Slave(fmus, "Thrusters", name="thr").instantiate().setup({})
    ref = Slave(fmus, "ReferenceGenerator", name="ref").instantiate().setup({})
    tau_n = [f"tau.{c}" for c in U]
    meas_in = [f"q.{n}" for n in Q] + [f"v.{n}" for n in V] + ["lambda"]
    meas_out = [f"q_m.{n}" for n in Q] + [f"v_m.{n}" for n in V] + ["lambda_m"]
    ref_n = [f"q_d.{n}" for n in Q] + [f"q_dot_d.{n}" for n in Q] + ["lambda_d"]
    rows = []
    n = int(round(T_END / H))
    try:
        for k in range(n + 1):
            t = k * H
            tau = thr.get(tau_n)                                   # 1. thrust state at t_k
            plant.set(dict(zip([f"u.{c}" for c in U], tau)))       # 2. plant input, outputs at t_k
            x = plant.get(meas_in)
            sens.set(dict(zip(meas_in, x)))                        # 3. measurements
            y = sens.get(meas_out)
            if k % N_C == 0:                                       # 4. the controller's sample
                r = ref.get(ref_n)
                ctrl.set(dict(zip(meas_in, y)))
                ctrl.set(dict(zip(ref_n, r)))
                u = ctrl.get([f"u.{c}" for c in U])
                thr.set(dict(zip([f"u.{c}" for c in U], u)))      # 5. held by the thrusters
            rows.append([t] + x + [y[-1]] + u + tau)
            if k == n:
                break
            plant.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H)
            sens.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H)
            thr.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H)
            if k % N_C == 0:
                ctrl.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=N_C * H)
                ref.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=N_C * H)
    finally:
        for s in (plant, sens, ctrl, thr, ref):
            s.free()
    return np.array(rows)


def test_five_fmus_at_their_rates_equal_the_core_loop(fmus):
    from subcontact.core.control import SlidingPD, SlidingPDGains
    from subcontact.core.plant import Plant
    from subcontact.core.sensors import SensorGroup, Sensors
    from subcontact.core.thrusters import Allocator, load_thrusters
    from subcontact.fmu_glue.specs import SENSOR_DEFAULTS, SENSOR_GROUPS
    from subcontact.oracle import run_realistic_loop

    veh, wall, reference, x0 = paper_core()
    groups = []
    for name, chans, _u, period, _s in SENSOR_GROUPS:     # the FMU's defaults (seed 1)
        d = [SENSOR_DEFAULTS.get(c, {}) for c in chans]
        groups.append(SensorGroup(name, chans, period=period,
                                  noise_std=tuple(x.get("noise_std", (0.0,))[0] for x in d),
                                  quantum=tuple(x.get("quantum", (0.0,))[0] for x in d)))
    core = run_realistic_loop(Plant(veh, wall), SlidingPD(SlidingPDGains(M_hat=veh.M_hat()), wall), reference,
                              x0, 0.0, T_END, H, n_c=N_C, allocator=Allocator(load_thrusters("rexrov"), "lsq"),
                              sensors=Sensors(tuple(groups), seed=1))
    fmu = _fmu_loop(fmus)
    cols = (["time"] + [f"q.{n}" for n in Q] + [f"v.{n}" for n in V] + ["lambda", "lambda_m"]
            + [f"u.{c}" for c in U] + [f"tau.{c}" for c in U])
    assert fmu.shape == (core.data.shape[0], len(cols))
    worst = {}
    for j, c in enumerate(cols):
        ref_col = core[c]
        scale = max(1.0, float(np.abs(ref_col).max()))
        worst[c] = float(np.abs(fmu[:, j] - ref_col).max()) / scale
    bad = {c: e for c, e in worst.items() if not e <= 1e-9}
    assert not bad, bad
    # the loop did something: the thrusters saturate and the measured force is noisy and held
    assert np.ptp(core["lambda"]) > 100.0 and core["saturated_fraction"].max() > 0.0
    lam_m = core["lambda_m"]
    assert np.all(lam_m[1:200] == lam_m[0]) and lam_m[200] != lam_m[0]   # 100 Hz: held for 200 base steps
