"""The realistic five-FMU loop (scenarios/realistic_setpoint.toml: reference and sliding PD at 1 kHz, RexROV's
thrusters, the plant at 50 us, the sensors with seeded noise at their own rates) with our FMI 3.0 FMUs on the
master, the controller on its input clock and each sensor group on its own, equals the FMI 2.0 multi-rate run
(controller, reference and sensors at step multiple 20) bit for bit; so does the mixed system (FMI 2.0 plant
and thrusters, FMI 3.0 clocked controller and sensors).

    reference --q_d, q_dot_d, lambda_d--> controller --u--> thrusters --tau--> plant
    plant --q, v, lambda--> sensors (position 20 Hz, attitude 50 Hz, DVL 10 Hz, rates 50 Hz, force 100 Hz)
          --q_m, v_m, lambda_m--> controller
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from subcontact.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
COMPONENTS = {"reference": "ReferenceGenerator", "controller": "SlidingPDController", "thrusters": "Thrusters",
              "sensors": "Sensors", "plant": "SubmarinePlant"}
MODELS = tuple(COMPONENTS.values())     # the realistic loop's FMUs
STOP = 0.25         # 5000 base steps: every group samples (the DVL 3 times), the controller 250 times


def realistic(tmp: Path, name: str, fmi3: tuple = (), stop: float = STOP, sensors: str = "") -> Path:
    """scenarios/realistic_setpoint.toml up to ``stop`` with ``fmi = 3`` for the components in ``fmi3`` and
    ``sensors`` (TOML lines) in the sensors component."""
    text = (ROOT / "scenarios" / "realistic_setpoint.toml").read_text().replace("stop = 5.0", f"stop = {stop}")
    text = text.replace("figures = true", "figures = false")
    if sensors:
        text = text.replace('name = "sensors"\n', f'name = "sensors"\n{sensors}\n')
    for comp in fmi3:
        model = COMPONENTS[comp]
        head = f'name = "{comp}"\n'
        i = text.index(head)
        j = text.index(f'fmu = "{model}"', i)
        k = text.index("\n", j)
        text = text[:k + 1] + "fmi = 3\n" + text[k + 1:]
    p = tmp / f"{name}.toml"
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def fmu_dirs(tmp_path_factory):
    """Our FMI 2.0 standalone FMUs in DIR and the FMI 3.0 builds in DIR3 (assembly's fmi3_dir)."""
    from subcontact.assembly import fmi3_dir
    from subcontact.build import build_all
    from subcontact.build_fmi3 import build_all3
    d = tmp_path_factory.mktemp("realistic") / "fmus"
    build_all(d, models=list(MODELS), kind="standalone", platforms=["linux64"])
    build_all3(fmi3_dir(d), models=list(MODELS), platforms=("x86_64-linux",))
    return d


def run_realistic(path: Path, fmu_dir: Path, run_name: str = "sliding_pd_retuned"):
    from subcontact.assembly import assemble
    scen = load_scenario(path)
    run = next(r for r in scen.runs if r.name == run_name)
    cs = assemble(scen, run, fmu_dir, warn=lambda msg: None)
    m = cs.master(warn=lambda msg: None)
    return cs, m, m.run(scen.start, scen.stop, scen.step)


def same_columns(res, ref) -> np.ndarray:
    """res's data in ref's columns: an FMI 3.0 array element 'x.tau[2]' is the FMI 2.0 scalar 'x.tau.Y'
    (the order of the elements is the FMI 2 table's)."""
    cols = {c: j for j, c in enumerate(res.columns)}
    out = np.empty_like(ref.data)
    groups: dict[str, list[str]] = {}
    for c in ref.columns:
        groups.setdefault(c.rpartition(".")[0], []).append(c)
    for j, c in enumerate(ref.columns):
        if c in cols:
            out[:, j] = res.data[:, cols[c]]
        else:
            base = c.rpartition(".")[0]
            out[:, j] = res.data[:, cols[f"{base}[{groups[base].index(c) + 1}]"]]
    return out


@pytest.mark.slow
@pytest.mark.parametrize("loop", ["compiled", "python"])
def test_fmi3_realistic_loop_with_clocked_sensors_equals_the_fmi2_multirate_run(fmu_dirs, tmp_path, loop,
                                                                                 monkeypatch):
    if loop == "python":
        monkeypatch.setenv("SUBCONTACT_COMPILED_LOOP", "0")
    import subcontact.cosim.schedule as schedule
    multiples: list[dict] = []
    build_plan = schedule.build_plan

    def spy(units, order, connections, record, mult, **kw):
        multiples.append(dict(mult))
        return build_plan(units, order, connections, record, mult, **kw)
    monkeypatch.setattr(schedule, "build_plan", spy)
    _, m2, two = run_realistic(realistic(tmp_path, "fmi2"), fmu_dirs)
    cs3, m3, three = run_realistic(realistic(tmp_path, "fmi3", tuple(COMPONENTS)), fmu_dirs)
    # the clocked units step from tick to tick: the controller every 1 ms, the sensors every 10 ms (the
    # gcd of 10, 20, 50, 100 ms)
    assert multiples[0] == {"reference": 20, "controller": 20, "sensors": 20, "thrusters": 1, "plant": 1}
    assert multiples[1] == {"reference": 20, "controller": 20, "sensors": 200, "thrusters": 1, "plant": 1}
    csm, _, mixed = run_realistic(realistic(tmp_path, "mixed", ("reference", "controller", "sensors")), fmu_dirs)
    assert m3.executor == loop
    sen = cs3.infos["sensors"]
    assert sen.fmi == 3 and sorted(sen.clocks) == sorted(f"{g}.sample" for g in
                                                          ("position", "attitude", "velocity", "rate", "force"))
    assert cs3.infos["controller"].clocks and csm.infos["plant"].fmi == 2 and csm.infos["thrusters"].fmi == 2
    steps = {i.name: i.step_multiple for i in cs3.instances}
    assert steps["sensors"] == steps["controller"] == 1 and steps["reference"] == 20   # the clocks schedule them
    assert {i.name: i.step_multiple for i in csm.instances}["sensors"] == 1
    assert len(two.data) == round(STOP / 5e-5) + 1 and np.isfinite(two.data).all()
    assert mixed.columns == two.columns
    assert np.array_equal(mixed.data, two.data)
    assert sorted(three.columns) != sorted(two.columns)         # the FMI 3 thrusters' tau is an array
    assert np.array_equal(same_columns(three, two), two.data)
    # the noise is there and each group holds between its samples
    t = two.data[:, 0]
    for col, period in (("sensors.q_m.x", 0.05), ("sensors.v_m.u", 0.1), ("sensors.lambda_m", 0.01)):
        y = two.data[:, two.columns.index(col)]
        changes = t[1:][np.diff(y) != 0]
        assert len(changes) >= 2 and np.allclose(changes / period, np.round(changes / period), atol=1e-9), col
    true_x, meas_x = (two.data[:, two.columns.index(c)] for c in ("q.x", "sensors.q_m.x"))
    assert 0.001 < np.std(meas_x - true_x) < 0.03             # sigma 1 cm, plus the hold


@pytest.mark.slow
def test_a_period_of_zero_samples_every_step_of_the_component_in_both(fmu_dirs, tmp_path):
    """force.period = 0: every step of the FMI 2.0 Sensors (1 ms); the FMI 3.0 Sensors' clock gets the
    component's step as its interval (the FMU itself refuses 0: a clock needs seconds)."""
    extra = 'parameters = { "force.period" = 0.0, "force.delay" = 2 }'
    _, _, two = run_realistic(realistic(tmp_path, "z2", stop=0.05, sensors=extra), fmu_dirs)
    cs3, _, three = run_realistic(realistic(tmp_path, "z3", ("sensors",), stop=0.05, sensors=extra), fmu_dirs)
    start = next(i for i in cs3.instances if i.name == "sensors").start_values
    assert start["force.period"] == 1e-3 and start["force.delay"] == 2
    assert three.columns == two.columns and np.array_equal(three.data, two.data)
    lam_m, lam = (two.data[:, two.columns.index(c)] for c in ("sensors.lambda_m", "lambda"))
    t = two.data[:, 0]
    changes = t[1:][np.diff(lam_m) != 0]
    assert len(changes) > 40 and np.allclose(changes / 1e-3, np.round(changes / 1e-3), atol=1e-9)
    k = np.searchsorted(t, 0.03 - 1e-12)             # two samples (2 ms) of delay, sigma 0.5 N
    assert abs(lam_m[k] - lam[k - 40]) < 3.0 and abs(lam_m[k] - lam[k]) > 0.0


@pytest.mark.slow
def test_the_fmi3_sensors_refuse_a_period_of_zero(fmu_dirs, tmp_path):
    from ctypes import c_double, c_int, c_uint

    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    from subcontact.assembly import fmi3_dir
    path = fmi3_dir(fmu_dirs) / "Sensors.fmu"
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    lines = []
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(path), unzipdir=str(tmp_path / "x")),
                  modelIdentifier="Sensors", instanceName="sen")
    s.instantiate(eventModeUsed=True, loggingOn=True,
                  logMessage=lambda env, status, cat, msg: lines.append(msg.decode()))
    s.enterInitializationMode(startTime=0.0)
    s.setFloat64([vr["rate.period"]], [0.0])
    vals, quals = (c_double * 1)(), (c_int * 1)()
    with pytest.raises(Exception, match=r"status 3 \(error\)"):
        s.getIntervalDecimal((c_uint * 1)(vr["rate.sample"]), vals, quals)
    assert any("sen: fmi3GetIntervalDecimal: 'rate.period' = 0 is the interval of the clock 'rate.sample': "
               "it must be > 0 s" in line for line in lines), lines
    with pytest.raises(Exception, match=r"status 3 \(error\)"):
        s.exitInitializationMode()
    s.freeInstance()


@pytest.mark.slow
def test_a_group_clock_activates_its_group_only(fmu_dirs, tmp_path):
    """position.sample active: q.x can be set and q_m.x takes the new sample; the attitude group's input
    q.phi is refused (its clock is not active) and q_m.phi keeps its value; then both clocks at once."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    from subcontact.assembly import fmi3_dir
    path = fmi3_dir(fmu_dirs) / "Sensors.fmu"
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    lines: list[str] = []
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(path), unzipdir=str(tmp_path / "x")),
                  modelIdentifier="Sensors", instanceName="sen")
    s.instantiate(eventModeUsed=True, loggingOn=True,
                  logMessage=lambda env, status, cat, msg: lines.append(msg.decode()))
    s.enterInitializationMode(startTime=0.0)
    quiet = [vr[f"{k}.{c}"] for k in ("noise_std", "quantum") for c in ("q.x", "q.y", "q.z", "q.phi")]
    s.setFloat64(quiet, [0.0] * len(quiet))              # no noise, no quantum: the samples are the inputs
    s.exitInitializationMode()                           # in event mode, no clock active
    s.setClock([vr["position.sample"]], [True])
    s.setFloat64([vr["q.x"]], [2.5])
    with pytest.raises(Exception, match=r"status 3 \(error\)"):
        s.setFloat64([vr["q.phi"]], [0.3])
    assert "sen: fmi3SetFloat64: value reference 3 (q.phi) is a clocked input and its clock is not active" in lines[-1]
    s.updateDiscreteStates()
    assert s.getFloat64([vr["q_m.x"], vr["q_m.phi"]]) == [2.5, 0.0]
    s.enterStepMode()
    s.doStep(0.0, 0.05)
    s.enterEventMode()
    s.setClock([vr["position.sample"], vr["attitude.sample"]], [True, True])
    s.setFloat64([vr["q.x"], vr["q.phi"]], [2.75, 0.3])
    s.updateDiscreteStates()
    assert s.getFloat64([vr["q_m.x"], vr["q_m.phi"]]) == [2.75, 0.3]
    s.enterStepMode()
    s.terminate()
    s.freeInstance()
