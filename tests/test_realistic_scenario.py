"""scenarios/realistic_setpoint.toml (issue 13): five FMUs at their own rates under our master (Gauss-Seidel)
equal the monolithic core loop subcontact.realistic_loop; component steps are validated."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from conftest_fmu import fmus  # noqa: F401

ROOT = Path(__file__).resolve().parent.parent
T_END = 0.05


def test_realistic_scenario_on_the_master_equals_the_core_loop(fmus):
    from subcontact.core.control import SlidingPD
    from subcontact.core.thrusters import Allocator, load_thrusters
    from subcontact.cosim.master import Master
    from subcontact.realistic_loop import run_realistic_loop
    from subcontact.runner import run_system
    from subcontact.scenario import load_scenario
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        import realistic_report as rr
    finally:
        sys.path.pop(0)
    s = load_scenario(ROOT / "scenarios" / "realistic_setpoint.toml")
    run = next(r for r in s.runs if r.name == "sliding_pd_retuned")
    rs = run_system(s, run, fmus.dir)
    assert {i.name: i.step_multiple for i in rs.instances} == {"reference": 20, "controller": 20, "thrusters": 1,
                                                              "sensors": 1, "plant": 1}
    rec = [("lambda", "plant.lambda"), ("q.z", "plant.q.z"), ("q.theta", "plant.q.theta"), ("u.Z", "controller.u.Z"),
           ("u.M", "controller.u.M"), ("tau.Z", "thrusters.tau.Z"), ("lambda_m", "sensors.lambda_m")]
    res = Master(rs.instances, rs.connections, rec).run(0.0, T_END, s.step)
    veh, wall, plant, ref, x0 = rr._objects()
    core = run_realistic_loop(plant, SlidingPD(run.gains, wall), ref, x0, 0.0, T_END, s.step, n_c=20,
                              allocator=Allocator(load_thrusters("rexrov"), "lsq"), sensors=rr.sensors())
    for col, _ in rec:
        err = float(np.abs(res[col] - core[col]).max()) / max(1.0, float(np.abs(core[col]).max()))
        assert err <= 1e-9, (col, err)
    u = res["u.Z"]
    changes = np.flatnonzero(np.diff(u) != 0.0) + 1
    assert len(changes) > 10 and np.all(changes % 20 == 0)      # the controller's output held for 1 ms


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
    with pytest.raises(ScenarioError, match=r"run 'sliding_pd': the sampled force loop is unstable .*G_max = 230"):
        load_scenario(p)
