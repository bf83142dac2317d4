"""The FMI 3.0 standalone FMUs in a native C host (tests/native/host3.c, no Python in it): the paper loop with
the clocked sliding-PD controller equals the FMI 2.0 paper loop run by tests/native/host.c bit for bit; the
five-FMU realistic loop with the clocked controller and the five clocked sensor groups equals the master's run
bit for bit; misuse answers fmi3Error with a log line while the host lives on."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmi3_builds import (NATIVE, ROOT, build_fmi2_standalone, build_fmi3, compile_host3, misuse_refusals,
                         write_plan3)
from subcontact.registry import ROLES

sys.path.insert(0, str(NATIVE))
from plan import compile_host, write_plan  # noqa: E402  (tests/native/plan.py: the FMI 2 host's plan)

pytestmark = pytest.mark.slow   # builds the FMI 2 and FMI 3 FMUs and compiles the C hosts
SCENARIO = ROOT / "scenarios" / "paper_setpoint.toml"
STOP = 0.1           # s: 2000 steps of 50 us
LOOP = tuple(ROLES)     # the paper loop's FMUs: the plant, the three controllers, the reference generator
REALISTIC = ROOT / "scenarios" / "realistic_setpoint.toml"
MODELS = (*LOOP, "Thrusters", "Sensors")      # and the realistic loop's


@pytest.fixture(scope="module")
def builds(tmp_path_factory):
    """FMI 2.0 standalone builds in D2, FMI 3.0 builds in D3 = assembly.fmi3_dir(D2) (where a scenario's
    ``fmi = 3`` components are taken from)."""
    from subcontact.assembly import fmi3_dir
    d2 = tmp_path_factory.mktemp("fmi2") / "fmus"
    d3 = fmi3_dir(d2)
    d2.mkdir()
    d3.mkdir()
    build_fmi2_standalone(d2, MODELS)
    build_fmi3(d3, MODELS)
    return d2, d3


@pytest.fixture(scope="module")
def host3(tmp_path_factory):
    return compile_host3(tmp_path_factory.mktemp("host3"))


@pytest.fixture(scope="module")
def host2(tmp_path_factory):
    return compile_host(tmp_path_factory.mktemp("host2"))


def _loop(builds, stop: float = STOP, run_name: str = "sliding_pd", fmi: int = 2, scenario: Path = SCENARIO):
    """The paper loop of the scenario as the project assembles it (FMI 2 FMUs); fmi=3: the same instances,
    connections and records on the FMI 3 FMUs of the same names."""
    from dataclasses import replace

    from subcontact.runner import closed_loop
    from subcontact.scenario import load_scenario
    from subcontact.timegrid import whole_steps
    scen = load_scenario(scenario)
    run = next(r for r in scen.runs if r.name == run_name)
    instances, con, record = closed_loop(scen, run, Path(builds[0]))
    if fmi == 3:
        instances = [replace(i, fmu=Path(builds[1]) / Path(i.fmu).name, start_values=dict(i.start_values))
                     for i in instances]
    return scen, instances, con, record, whole_steps(scen.start, stop, scen.step)


def _env():
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON") and k != "LD_PRELOAD"}
    return env


def _run(exe, *args):
    return subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True, timeout=600, env=_env())


@pytest.mark.parametrize("scenario, run_name, stop", [("paper_setpoint", "sliding_pd", STOP),
                                                       ("paper_setpoint", "pd", 0.02),
                                                       ("approach_and_push", "approach_push", 0.02)])
def test_paper_loop_fmi3_clocked_equals_fmi2_bit_for_bit(builds, host2, host3, tmp_path, scenario, run_name, stop):
    """Each controller clocked at the loop's step (expected_step = h) against its FMI 2.0 run in host.c."""
    path = ROOT / "scenarios" / f"{scenario}.toml"
    scen, inst2, con, record, n = _loop(builds, stop, run_name, scenario=path)
    write_plan(tmp_path / "plan2.txt", inst2, con, record, scen.start, scen.step, n, tmp_path / "u2", scen.algorithm)
    r2 = _run(host2, "run", tmp_path / "plan2.txt", tmp_path / "out2.csv")
    assert r2.returncode == 0, r2.stderr[-2000:]
    _, inst3, con3, record3, _ = _loop(builds, stop, run_name, fmi=3, scenario=path)
    write_plan3(tmp_path / "plan3.txt", inst3, con3, record3, scen.start, scen.step, n, tmp_path / "u3")
    r3 = _run(host3, "run", tmp_path / "plan3.txt", tmp_path / "out3.csv")
    assert r3.returncode == 0, r3.stderr[-2000:]
    a = np.loadtxt(tmp_path / "out2.csv", delimiter=",", ndmin=2)
    b = np.loadtxt(tmp_path / "out3.csv", delimiter=",", ndmin=2)
    assert a.shape == b.shape == (n + 1, len(record) + 1)
    # the loop did something: the contact force rose from 0 towards the paper's set point
    cols = [c for c, _ in record]
    u = a[:, 1 + cols.index(next(c for c in cols if c.endswith("u.X")))]
    assert np.ptp(u) > 1.0                    # the controller's output moved
    assert np.array_equal(a, b), f"max |diff| {np.max(np.abs(a - b))}"


def test_paper_loop_controller_at_a_slower_clock_holds_its_outputs(builds, host3, tmp_path):
    """The controller's clock at 4 h (expected_step = 2e-4): its output u changes only every 4th step."""
    scen, inst3, con3, record3, n = _loop(builds, stop=0.01, fmi=3)
    ctrl = next(i for i in inst3 if Path(i.fmu).name == "SlidingPDController.fmu")
    ctrl.start_values["expected_step"] = 4 * scen.step
    record3 = list(record3) + [("u.X", f"{ctrl.name}.u.X")]
    write_plan3(tmp_path / "plan3.txt", inst3, con3, record3, scen.start, scen.step, n, tmp_path / "u3")
    r3 = _run(host3, "run", tmp_path / "plan3.txt", tmp_path / "out3.csv")
    assert r3.returncode == 0, r3.stderr[-2000:]
    b = np.loadtxt(tmp_path / "out3.csv", delimiter=",", ndmin=2)
    u = b[:, -1]
    changes = np.nonzero(np.diff(u))[0] + 1          # the rows where u took a new value
    assert len(changes) > 10
    assert set(changes % 4) == {0}, changes[:20]


def test_misuse_is_fmi3_error_with_a_log_line_and_the_host_lives(builds, host3, tmp_path):
    scen, inst3, con3, record3, n = _loop(builds, stop=0.001, fmi=3)
    write_plan3(tmp_path / "plan3.txt", inst3, con3, record3, scen.start, scen.step, n, tmp_path / "u3")
    r = _run(host3, "misuse", tmp_path / "plan3.txt")
    assert r.returncode == 0, r.stderr[-2000:]
    bad = misuse_refusals(r.stdout)
    rows = [ln.split("\t") for ln in r.stdout.splitlines()]
    for fmu, case, _status, _n_err, last in bad:
        assert fmu in last, (fmu, case, last)                      # naming the instance
    for fmu, case, status, n_err, last in [row for row in rows if row[1].startswith("ok:")]:
        assert status == "0" and n_err == "0", (fmu, case, status, last)
    clocked = [row for row in bad if "clock" in row[1].lower()]
    assert any("set it in event mode" in row[4] or "not active" in row[4] for row in clocked)
    assert any("nValues" in row[4] for row in bad)


@pytest.mark.slow
@pytest.mark.parametrize("run_name", ["sliding_pd_retuned", "pd"])
def test_realistic_loop_with_clocks_in_host3_is_the_masters_run(builds, host3, tmp_path, run_name):
    """scenarios/realistic_setpoint.toml (reference at step multiple 20, controller on its 1 kHz clock, the five
    sensor groups on their clocks at 10-100 Hz with seeded noise, thrusters and plant at 50 us, Gauss-Seidel)
    on the FMI 3.0 FMUs in host3 equals the master's FMI 3.0 run and its FMI 2.0 multi-rate run bit for bit."""
    from dataclasses import replace

    from subcontact.cosim.master import Master
    from subcontact.runner import run_system
    from subcontact.scenario import load_scenario
    from subcontact.timegrid import whole_steps
    from test_master_fmi3_realistic import COMPONENTS, realistic, run_realistic, same_columns
    stop = 0.12                                         # 2400 base steps: the DVL samples twice
    scen = load_scenario(realistic(tmp_path, "r2", stop=stop))
    run = next(r for r in scen.runs if r.name == run_name)
    rs = run_system(scen, run, builds[0])
    instances, con, record = list(rs.instances), list(rs.connections), list(rs.record)
    master = Master(instances, con, record, algorithm=scen.algorithm, allow_unconnected=rs.allow_unconnected)
    order = master.check()
    want2 = master.run(scen.start, stop, scen.step)
    cs3, _, three = run_realistic(realistic(tmp_path, "r3", tuple(COMPONENTS), stop=stop), builds[0], run_name)
    assert list(cs3.order) == order
    # the same instances on the FMI 3.0 builds: the clocked ones at the base step (their clocks schedule them)
    inst3 = []
    for i in sorted(instances, key=lambda i: order.index(i.name)):
        fmu = Path(builds[1]) / Path(i.fmu).name
        clocked = bool(cs3.infos[i.name].clocks)
        inst3.append(replace(i, fmu=fmu, start_values=dict(i.start_values),
                             step_multiple=1 if clocked else i.step_multiple))
    assert {i.name: i.step_multiple for i in inst3} == {"reference": 20, "controller": 1, "sensors": 1,
                                                        "thrusters": 1, "plant": 1}
    n = whole_steps(scen.start, stop, scen.step)
    write_plan3(tmp_path / "plan3.txt", inst3, con, record, scen.start, scen.step, n, tmp_path / "u3")
    plan = (tmp_path / "plan3.txt").read_text()
    assert "\nclocks " in plan and "\nwclocks " in plan and "\nmult " in plan
    r3 = _run(host3, "run", tmp_path / "plan3.txt", tmp_path / "out3.csv")
    assert r3.returncode == 0, r3.stderr[-2000:]
    got = np.loadtxt(tmp_path / "out3.csv", delimiter=",", ndmin=2)
    assert got.shape == want2.data.shape == (n + 1, 1 + len(record))
    assert np.array_equal(got, want2.data), np.max(np.abs(got - want2.data))
    assert np.array_equal(got, same_columns(three, want2))
    cols = want2.columns
    i_q, i_m = cols.index("q.x"), cols.index("sensors.q_m.x")
    assert np.any(got[:, i_m] != got[:, i_q])            # noise
    assert len(np.unique(got[:, i_m])) == 3              # 20 Hz: samples at 0, 0.05 and 0.1 s


def test_sensors_misuse_is_fmi3_error_with_a_log_line_and_the_host_lives(builds, host3, tmp_path):
    """The clocked Sensors (five group clocks; host3 activates the first, position.sample): wrong states, a
    clocked input (q.x) set in step mode or with its clock inactive, ... are fmi3Error with one log line."""
    from dataclasses import replace
    _, inst3, _, _, n = _loop(builds, stop=0.001, fmi=3)
    sensors = replace(inst3[0], name="sensors", fmu=Path(builds[1]) / "Sensors.fmu", start_values={},
                      step_multiple=1)
    write_plan3(tmp_path / "plan3.txt", [sensors], [], [], 0.0, 5e-5, n, tmp_path / "u3")
    r = _run(host3, "misuse", tmp_path / "plan3.txt")
    assert r.returncode == 0, r.stderr[-2000:]
    rows = [ln.split("\t") for ln in r.stdout.splitlines()]
    assert rows[-1][:2] == ["sensors", "alive"]
    bad = [row for row in rows if row[1] != "alive" and not row[1].startswith("ok:")]
    assert len(bad) >= 20 and all(row[2] == "3" and row[3] == "1" and "sensors" in row[4] for row in bad), bad
    by_case = {row[1]: row[4] for row in rows}
    assert "value reference 0 (q.x) is a clocked input: set it in event mode" in \
        by_case["setFloat64 clocked input in StepMode"]
    assert "(q.x) is a clocked input and its clock is not active" in by_case["setFloat64 clocked input, clock inactive"]
