"""scenarios/realistic_setpoint.toml: five FMUs at their own rates under our master (Gauss-Seidel)
equal the monolithic core loop subcontact.oracle; component steps are validated."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
T_END = 0.05


def _core_sensors(seed=1):
    """The Sensors FMU's defaults (fmu_glue/specs.SENSOR_GROUPS and SENSOR_DEFAULTS) as core sensors."""
    from subcontact.core.sensors import SensorGroup, Sensors
    from subcontact.fmu_glue.specs import SENSOR_DEFAULTS, SENSOR_GROUPS
    groups = []
    for name, chans, _u, period, _src in SENSOR_GROUPS:
        d = [SENSOR_DEFAULTS.get(c, {}) for c in chans]
        groups.append(SensorGroup(name, chans, period=period,
                                  noise_std=tuple(x.get("noise_std", (0.0,))[0] for x in d),
                                  quantum=tuple(x.get("quantum", (0.0,))[0] for x in d)))
    return Sensors(tuple(groups), seed=seed)


@pytest.mark.parametrize("run_name,ctrl_step", [("sliding_pd_retuned", 1e-3), ("sliding_pd_retuned", 1e-2),
                                                ("pd_retuned", 1e-3), ("sliding_pd", 1e-3)])
def test_realistic_scenario_on_the_master_equals_the_core_loop(fmus, run_name, ctrl_step):
    """The five FMUs (compiled with Cython, under the multi-rate master) against the monolithic core loop
    (pure Python, one process): the same core functions in the same order on the same doubles, so they agree
    to rounding; the tolerance 1e-9 (relative to max(1, |signal|)) leaves room for the different summation
    order of the master's and the loop's bookkeeping, and is far below any physical effect (a controller step
    of delay changes lambda by ~1e-1 relative). With the sensors' noise on every channel and the paper's
    saturating gains too."""
    from subcontact.core.contact import Wall
    from subcontact.core.control import PD, SlidingPD
    from subcontact.core.plant import Plant
    from subcontact.core.reference import Profile, Reference
    from subcontact.core.thrusters import Allocator, load_thrusters
    from subcontact.core.vehicle import load_vehicle
    from subcontact.cosim.master import Master
    from subcontact.oracle import run_realistic_loop
    from subcontact.runner import run_system
    from subcontact.scenario import load_scenario
    s = load_scenario(ROOT / "scenarios" / "realistic_setpoint.toml",
                      overrides=[f"system.components.0.step={ctrl_step}", f"system.components.1.step={ctrl_step}"])
    run = next(r for r in s.runs if r.name == run_name)
    rs = run_system(s, run, fmus.dir)
    n_c = round(ctrl_step / s.step)
    # the sensors step at 1 ms: every sample period (10-100 ms) is a multiple, the samples are those of 50 us
    assert {i.name: i.step_multiple for i in rs.instances} == {"reference": n_c, "controller": n_c, "thrusters": 1,
                                                              "sensors": 20, "plant": 1}
    rec = [("lambda", "plant.lambda"), ("q.z", "plant.q.z"), ("q.theta", "plant.q.theta"), ("u.Z", "controller.u.Z"),
           ("u.M", "controller.u.M"), ("tau.Z", "thrusters.tau.Z"), ("lambda_m", "sensors.lambda_m")]
    res = Master(rs.instances, rs.connections, rec, allow_unconnected=rs.allow_unconnected).run(0.0, T_END, s.step)
    veh, wall = load_vehicle("rexrov"), Wall()
    ref = Reference(q=(Profile(value=2.0), Profile(), Profile(value=1.5), Profile(), Profile(), Profile()),
                    lam=Profile(value=170.0))
    x0 = (2.0, 0.0, 1.0, 0.0, np.radians(5.0), 0.0) + (0.0,) * 6
    law = (SlidingPD if run.controller == "sliding_pd" else PD)(run.gains, wall)
    core = run_realistic_loop(Plant(veh, wall), law, ref, x0, 0.0, T_END, s.step, n_c=n_c,
                              allocator=Allocator(load_thrusters("rexrov"), "lsq"), sensors=_core_sensors())
    for col, _ in rec:
        err = float(np.abs(res[col] - core[col]).max()) / max(1.0, float(np.abs(core[col]).max()))
        assert err <= 1e-9, (col, err)
    u = res["u.Z"]
    changes = np.flatnonzero(np.diff(u) != 0.0) + 1
    # held for T_c; the sliding PD's integrators change u at every sample, the PD's u only with its (10-100 ms) sensors
    assert np.all(changes % n_c == 0)
    assert len(changes) >= (T_END / ctrl_step - 1 if run.controller == "sliding_pd" else 2), len(changes)
    assert np.std(res["lambda_m"] - res["lambda"]) > 0.1                            # the force noise is there


def test_component_step_must_be_a_multiple_of_the_base_step(tmp_path):
    from subcontact.scenario import ScenarioError, load_scenario
    text = (ROOT / "scenarios" / "realistic_setpoint.toml").read_text().replace(
        'step = 1e-3             # 1 kHz', 'step = 1.03e-3          # 1 kHz')
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ScenarioError, match=r"system.components\[1\].step.*1.03e-3|system.components\[1\].step.*0.00103"):
        load_scenario(p)


def test_paper_gains_are_refused_without_allow_unstable_step(tmp_path):
    """The generalised bound refuses the paper's sliding PD at 1 kHz with thrusters and a 100 Hz force sensor."""
    from subcontact.scenario import ScenarioError, load_scenario
    text = (ROOT / "scenarios" / "realistic_setpoint.toml").read_text().replace(
        "allow_unstable_step = true", "allow_unstable_step = false")
    p = tmp_path / "strict.toml"
    p.write_text(text)
    with pytest.raises(ScenarioError, match=r"run 'sliding_pd': the sampled force loop .* is unstable: .*G_max = 230"):
        load_scenario(p)


@pytest.mark.parametrize("ctrl_step,algorithm", [(1e-3, "gauss-seidel"), (1e-2, "gauss-seidel"), (1e-3, "jacobi")])
def test_lean_schedule_gives_the_full_schedules_numbers_bit_for_bit(fmus, ctrl_step, algorithm, monkeypatch):
    """The Python loop's lean schedule (master.lean_phases: reads nobody takes and writes of unchanged values
    skipped) records exactly what the full schedule records, for every run of the realistic scenario, with
    every output of every component recorded (decimation 20 and 7: recorded steps off the 1 ms grid too)."""
    from subcontact.cosim.master import Master
    from subcontact.runner import run_system
    from subcontact.scenario import load_scenario
    s = load_scenario(ROOT / "scenarios" / "realistic_setpoint.toml",
                      overrides=[f"system.components.0.step={ctrl_step}", f"system.components.1.step={ctrl_step}",
                                 f'experiment.algorithm="{algorithm}"'])
    monkeypatch.setenv("SUBCONTACT_PYTHON_LOOP", "1")        # the lean schedule is the Python loop's
    plans = []
    full_plan = Master._plan

    def keep_plan(self, *a):
        plans.append(full_plan(self, *a))
        return plans[-1]

    for run in s.runs:
        rs = run_system(s, run, fmus.dir)
        for dec in (20, 7):
            out = {}
            for lean in (True, False):
                m = Master(rs.instances, rs.connections, rs.record, algorithm=s.algorithm, warn=lambda _m: None,
                           allow_unconnected=rs.allow_unconnected)
                m.lean = lean
                m._plan = keep_plan.__get__(m)
                out[lean] = m.run(0.0, 0.06, s.step, decimation=dec).data
                assert m.executor == "python"
            assert out[True].shape == out[False].shape and out[True].shape[1] > 40
            assert np.array_equal(out[True], out[False]), (run.name, dec)
    # and it is leaner: per period, fewer getReal/setReal calls than the full schedule (the deferred reads
    # run only at recorded steps)
    p = plans[0]
    n_full = sum(len(seq) for seq, _ in p.phases)
    n_lean = sum(len(seq) for seq, _ in p.lean)
    assert n_lean < 0.75 * n_full, (n_lean, n_full)
