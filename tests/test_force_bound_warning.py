"""The controller FMU's force-loop warning and the scenario's check agree (issue 13, item 4).

The FMU knows only its own parameters: with the expected_* parameters (base step, thruster lag, force
sensor period and delay; the runner sets them from the scenario's system) it evaluates the generalised
sampled force loop (docs/force_loop_bound.md, "Generalised") and warns in the words of the scenario check;
without them it keeps the closed-form bound on expected_step."""

from __future__ import annotations

import re

import pytest

from conftest_fmu import STATUS_ERROR, STATUS_FATAL, STATUS_WARNING, FmiLog, Slave  # noqa: F401
from subcontact.scenario import ScenarioError, force_bound, load_scenario, realistic_force_loop
from subcontact.runner import run_system
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REALISTIC = ROOT / "scenarios" / "realistic_setpoint.toml"


def _controller_start(scen, run, fmus):
    rs = run_system(scen, run, fmus.dir)
    ctrl = next(i for i in rs.instances if i.name == rs.roles["controller"])
    return dict(ctrl.start_values)


def _warnings(fmus, params):
    log = FmiLog()
    s = Slave(fmus, "SlidingPDController", name="bound", log=log).instantiate()
    s.setup(params)            # a warning, not an error: exitInitializationMode succeeds
    s.free()
    assert not log.with_status(STATUS_ERROR, STATUS_FATAL), log.text()
    return [m for m in log.with_status(STATUS_WARNING) if "force loop" in m or "stability bound" in m]


@pytest.mark.parametrize("run_name,unstable", [("sliding_pd", True), ("sliding_pd_retuned", False)])
def test_fmu_warning_is_the_scenario_checks_verdict(fmus, run_name, unstable):
    scen = load_scenario(REALISTIC)
    run = next(r for r in scen.runs if r.name == run_name)
    loop = realistic_force_loop(scen, run, force_bound(scen, run).G)
    assert loop.stable is not unstable
    start = _controller_start(scen, run, fmus)
    # what the runner hands the FMU is the scenario's loop
    assert start["expected_step"] == pytest.approx(loop.T_c, rel=1e-12)
    assert start["expected_plant_step"] == scen.step and start["expected_thruster_lag"] == loop.lag
    assert start["expected_sensor_period"] == pytest.approx(loop.n_s * scen.step, rel=1e-12)
    assert start["expected_sensor_delay"] == loop.sensor_delay
    warns = _warnings(fmus, start)
    if unstable:
        assert len(warns) == 1, warns
        assert loop.describe() in warns[0]                       # the scenario check's text, number for number
        assert "h < 0.000151" not in warns[0]                    # not the ideal loop's bound any more
        # and the scenario check refuses the run with that text unless allow_unstable_step
        with pytest.raises(ScenarioError) as exc:
            load_scenario(REALISTIC, overrides=["experiment.allow_unstable_step=false"])
        assert loop.describe() in str(exc.value)
    else:
        assert warns == []


def test_generalised_loop_warns_where_the_ideal_bound_would_not(fmus):
    """Loop gain G ~ 1000 1/s: the ideal Gauss-Seidel bound at h = 1 ms (h < 2/G = 2 ms) holds, but with the
    thrusters' lag and a 100 Hz force sensor the loop is unstable (G_max ~ 231 1/s for these rates)."""
    from subcontact.core.control import SlidingPDGains
    from subcontact.core.stability import sampled_force_loop
    from subcontact.core.vehicle import load_vehicle
    g = SlidingPDGains(M_hat=load_vehicle("rexrov").M_hat())
    beta = (1000.0 - 1.0 - g.gamma2 * g.mu) / (g.k_d * g.M_hat[0])     # G = 1 + gamma2 mu + beta k_d M_x
    base = {"beta": beta, "expected_step": 1e-3, "expected_algorithm": 0}
    assert _warnings(fmus, base) == []                                  # the closed-form bound: fine
    loop = {"expected_plant_step": 5e-5, "expected_thruster_lag": 0.05, "expected_sensor_period": 0.01}
    warns = _warnings(fmus, {**base, **loop})
    assert len(warns) == 1 and "unstable" in warns[0], warns
    ref = sampled_force_loop(1000.0, 5e-5, n_c=20, lag=0.05, n_s=200)
    assert not ref.stable
    nums = [float(x) for x in re.findall(r"G(?:_max)? = ([-+\d.eE]+) 1/s", warns[0])]
    assert nums[0] == pytest.approx(1000.0, rel=1e-6)
    assert nums[1] == pytest.approx(1000.0 * ref.gain_margin, rel=1e-5)
    # the same gains, sampled at 5 kHz with no lag or sensor: stable, no warning
    assert _warnings(fmus, {**base, "expected_step": 2e-4, "expected_plant_step": 5e-5}) == []


def test_sensor_period_not_a_multiple_of_the_plant_step_is_named(fmus):
    warns = _warnings(fmus, {"expected_step": 1e-3, "expected_plant_step": 5e-5, "expected_sensor_period": 1.23e-4})
    assert len(warns) == 1 and "expected_sensor_period = 0.000123 s is not an integer multiple" in warns[0], warns
