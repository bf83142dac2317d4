"""scenarios/approach_and_push.toml through the FMUs (ApproachPushController, SubmarinePlant, ReferenceGenerator).

Independent expectations: the paper's force target (170 N within 2 %, held), the commanded approach speed
at the impact (v_contact, plus the velocity loop's lag), a plastic impact (the rigid unilateral constraint with the stabilisation (17):
no rebound off the wall), the posture reached (z 1.5 m, theta 0), one switch and a bumpless one (output step
at the switch far below the approach's own largest step and below 1 N); and the FMU against the
monolithic core loop with the same supervisor (the shell adds nothing).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "scenarios" / "approach_and_push.toml"


def _cols(r):
    df = r.data
    c = {"time": df.index.to_numpy()}
    c.update({k: df[k].to_numpy() for k in df.columns})
    return c


@pytest.fixture(scope="module")
def result(fmus):
    import subcontact
    return subcontact.run(SCENARIO, fmu_dir=fmus.dir)["approach_push"]


def test_scenario_reaches_170_N_within_2_percent_and_holds(result):
    from subcontact.metrics import approach_metrics
    c = _cols(result)
    m = approach_metrics(c)
    assert m["contact"]
    # the approach: 0.5 m at <= 0.1 m/s, slowing to 2 cm/s; the velocity loop (time constant 1/k_d_app =
    # 0.25 s) lags the falling speed command a little: the impact is between v_contact and 0.05 m/s (the
    # speed below which Stonefish takes an impact as plastic)
    assert 5.0 < m["t_contact"] < 7.0
    assert 0.02 <= m["v_impact"] < 0.05
    # plastic: the contact point does not leave the wall again
    after = c["time"] >= m["t_contact"]
    assert np.max(c["varphi"][after]) < 1e-6
    assert np.all(c["lambda"] >= 0.0)
    # one switch, to push, within a few ms of the contact (n_on = 20 samples = 1 ms above 20 N)
    mode = c["mode"]
    assert set(np.unique(mode)) == {0.0, 1.0}
    assert np.count_nonzero(np.diff(mode)) == 1
    assert 0.0 < m["detection_delay"] < 0.01
    # the force: within 2 % of 170 N within 0.5 s of the contact, and held to the end
    assert m["settling_2pct"] < 0.5
    assert m["max_abs_lambda_error_last_s"] < 0.02 * 170.0
    assert abs(m["lambda_error_end"]) < 0.1
    # the task along the wall, against friction (mu = 0.3): depth 1.5 m, pitch 0
    assert abs(m["error_end.z"]) < 1e-3
    assert abs(m["error_end.theta"]) < 0.01
    assert m["max_abs_error_last_s.y"] < 1e-3


def test_fmu_equals_the_core_loop(fmus):
    """A start 3 mm off the wall moving at 2 cm/s (the contact within 0.2 s): the co-simulation, every sample,
    against subcontact.oracle with core.supervisor.ApproachPush."""
    import subcontact
    from subcontact.core.plant import Plant
    from subcontact.core.supervisor import ApproachPush
    from subcontact.oracle import run_loop
    over = {"initial.position": [2.003, 0.0, 1.0], "initial.velocity": [-0.02, 0.0, 0.0, 0.0, 0.0, 0.0],
            "experiment.stop": 0.3, "experiment.decimation": 1}
    scen = subcontact.load(SCENARIO, over)
    res = subcontact.run(scen, fmu_dir=fmus.dir)["approach_push"]
    c = _cols(res)
    run = scen.runs[0]
    core = run_loop(Plant(scen.vehicle, scen.wall), ApproachPush(run.gains, scen.wall), scen.reference,
                    tuple(scen.q0) + tuple(scen.v0), scen.start, 0.3, scen.step)
    assert np.any(c["mode"] == 1.0)                      # it switched within the horizon
    # bumpless, sample by sample: the output step at the switch is below 1 N (N m) and far below the
    # approach's own largest step (the impact stops the vehicle: its damping term jumps)
    from subcontact.metrics import approach_metrics
    m = approach_metrics(c)
    assert m["du_switch"] < 1.0
    assert m["du_switch"] < 0.01 * m["du_approach_max"]
    assert m["du_after_switch"] < 10.0                  # the force blend (t_force) moves it on
    for col in ("q.x", "q.z", "q.theta", "v.u", "lambda", "u.X", "u.Z", "u.M", "S_qF"):
        np.testing.assert_allclose(c[col], core[col], rtol=1e-9, atol=1e-9, err_msg=col)
    assert math.isclose(c["time"][-1], 0.3)


def test_impact_spike_in_approach_mode_is_not_flagged_unstable():
    """runner.assess flags |lambda| > 100 x max(lambda_d, weight) after the transient; the rigid wall's
    impact sample (~m v0 D = 2.6 MN at 2.7 cm/s) happens in approach mode and is no blow-up. The same spike
    in push mode is."""
    from subcontact import runner
    from subcontact.scenario import load_scenario
    scen = load_scenario(SCENARIO)
    run = scen.runs[0]
    cols = ["time", "lambda", "lambda_d", "mode"]
    t = np.arange(0.0, 10.0, 0.01)
    lam = np.where(t > 6.0, 170.0, 0.0)
    mode = np.where(t > 6.0, 1.0, 0.0)
    lam[int(5.95 / 0.01)] = 2.6e6
    data = np.column_stack([t, lam, np.full_like(t, 170.0), mode])
    summary = {"transient": 5.0}
    assert runner.assess(scen, run, summary, cols, data) is None
    mode2 = mode.copy()
    mode2[int(5.95 / 0.01)] = 1.0
    verdict = runner.assess(scen, run, summary, cols, np.column_stack([t, lam, np.full_like(t, 170.0), mode2]))
    assert verdict is not None and verdict.startswith("unstable")


def test_summary_counts_the_transient_from_the_switch(result):
    """summary.json of a supervisor run: 'after the transient' starts outputs.transient = 1 s after the first
    push sample (docs/metrics.md), so the largest force error there is the regulation's, not the approach's
    170 N; the plant's own unstable-run check does not fire (status completed)."""
    s = result.summary
    assert s["status"] == "completed"
    assert s["transient"] == 1.0
    assert s["max_abs_lambda_error_after_transient"] < 0.02 * 170.0
    assert abs(s["max_abs_lambda_after_transient"] - 170.0) < 0.02 * 170.0
