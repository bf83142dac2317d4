"""Sensors FMU: the built FMU under fmpy."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from conftest_fmu import STATUS_ERROR, FmiLog, Slave  # noqa: F401
from subcontact.fmu_glue.specs import SENSOR_GROUPS, measured_name

CHANNELS = [c for _g, cs, *_ in SENSOR_GROUPS for c in cs]
OUTS = [measured_name(c) for c in CHANNELS]
IDEAL = {**{f"{g}.period": 0.0 for g, *_ in SENSOR_GROUPS}, **{f"{g}.delay": 0 for g, *_ in SENSOR_GROUPS},
         **{f"{k}.{c}": 0.0 for c in CHANNELS for k in ("noise_std", "bias", "quantum")}}
H = 5e-5


def _inputs(k):
    rng = np.random.default_rng(k)
    return dict(zip(CHANNELS, (rng.normal(size=len(CHANNELS)) * 10.0 ** rng.integers(-4, 4, len(CHANNELS))).tolist()))


def _run(s, k0, n, h=H):
    rows, ins = [], []
    for k in range(k0, k0 + n):
        x = _inputs(k)
        s.set(x)
        ins.append([x[c] for c in CHANNELS])
        rows.append(s.get(OUTS))
        s.fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
    return np.array(rows), np.array(ins)


@pytest.fixture
def sen(fmus):
    s = Slave(fmus, "Sensors", name="sen").instantiate()
    yield s
    s.free()


def test_ideal_sensors_are_a_direct_connection_bit_for_bit(sen):
    sen.setup(IDEAL)
    y, x = _run(sen, 0, 200)
    assert np.array_equal(y, x)


def test_defaults_rates_noise_and_delay(sen):
    """Defaults: force group 100 Hz with sigma 0.5 N; with a 2-sample delay set, the measured lambda is the
    input of two samples (200 steps) before plus noise of the parameter's std."""
    sen.setup({"force.delay": 2, "seed": 4})
    n = 6000                      # 0.3 s at 50 us: 30 force samples
    ys, xs = [], []
    for k in range(n):
        x = {c: 0.0 for c in CHANNELS}
        x["lambda"] = 100.0 + float(k // 200)   # a staircase per force sample
        sen.set(x)
        xs.append(x["lambda"])
        ys.append(sen.get(["lambda_m", "q_m.z"]))
        sen.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
    y = np.array(ys)[:, 0]
    xs = np.array(xs)
    # held for 200 steps (0.01 s / 50 us)
    assert np.all(y[::200][:, None] == y.reshape(-1, 200))
    err = y[::200][2:] - xs[::200][:-2]
    assert np.all(np.abs(err) < 5 * 0.5) and np.std(err) > 0.2   # noise of the right size, delayed by 2 samples


def test_state_rollback_replays_identically(sen):
    sen.setup({"noise_std.q.x": 0.1, "noise_std.v.u": 0.01, "position.period": 1e-3, "velocity.delay": 3})
    _run(sen, 0, 50)
    st = sen.fmu.getFMUstate()
    a, _ = _run(sen, 50, 300)
    sen.fmu.setFMUstate(st)
    b, _ = _run(sen, 50, 300)
    data = sen.fmu.serializeFMUstate(st)
    sen.fmu.freeFMUstate(st)
    st2 = sen.fmu.deSerializeFMUstate(data)
    sen.fmu.setFMUstate(st2)
    c, _ = _run(sen, 50, 300)
    sen.fmu.freeFMUstate(st2)
    assert np.array_equal(a, b) and np.array_equal(a, c)
    assert np.std(a[:, 0] - np.array([_inputs(k)["q.x"] for k in range(50, 350)])) > 0.01


def test_period_not_a_multiple_of_the_step_is_named(fmus):
    log = FmiLog()
    s = Slave(fmus, "Sensors", name="badp", log=log).instantiate()
    try:
        s.setup({"velocity.period": 0.0015})
        with pytest.raises(FMICallException):
            s.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
        text = "\n".join(log.with_status(STATUS_ERROR))
        assert "'velocity.period' = 0.0015 s is not an integer multiple of the communication step 0.001 s" in text
    finally:
        s.free()


def test_bad_parameter_is_named(fmus):
    log = FmiLog()
    s = Slave(fmus, "Sensors", name="bad", log=log).instantiate()
    try:
        # FMI 2.0: an invalid parameter makes fmi2ExitInitializationMode return fmi2Error, with the reason logged
        with pytest.raises(FMICallException) as exc:
            s.setup({"noise_std.lambda": -1.0})
        assert exc.value.status == STATUS_ERROR
        assert "'noise_std.lambda' must be a finite number >= 0, got -1" in "\n".join(log.with_status(STATUS_ERROR))
    finally:
        s.free()


def testmeasured_name_noise_std_and_delay_match_the_parameters_on_every_group(sen):
    """Every channel group (position/depth, attitude, velocity, rate, force) with its default noise (the
    cited SENSOR_DEFAULTS) and a delay of its own: at the sample instants, y_j - x_{j-d} has mean ~0 and the
    std of the parameter (sqrt(sigma^2 + q^2/12) with a quantum q, Sheppard); the wrong delay would give a
    mean of one staircase step (10 sigma)."""
    from subcontact.fmu_glue.specs import SENSOR_DEFAULTS
    h, n_samp = 1e-3, 2000
    starts = {v.name: float(v.start) for v in sen.md.modelVariables if v.causality == "parameter"}
    periods = {"position": 2e-3, "attitude": 1e-3, "velocity": 3e-3, "rate": 1e-3, "force": 2e-3}
    delays = {"position": 1, "attitude": 2, "velocity": 3, "rate": 0, "force": 2}
    params = {f"{g}.period": p for g, p in periods.items()}
    params.update({f"{g}.delay": d for g, d in delays.items()})
    params["seed"] = 11
    sen.setup(params)
    sigma = {c: starts[f"noise_std.{c}"] for c in CHANNELS}
    quantum = {c: starts[f"quantum.{c}"] for c in CHANNELS}
    for c, d in SENSOR_DEFAULTS.items():     # the FMU's defaults are the cited values
        assert sigma[c] == d.get("noise_std", (0.0,))[0] and quantum[c] == d.get("quantum", (0.0,))[0], c
    assert all(sigma[c] > 0.0 for c in CHANNELS)
    group_of = {c: g for g, cs, *_ in SENSOR_GROUPS for c in cs}
    steps = {g: round(p / h) for g, p in periods.items()}
    n = n_samp * max(steps.values())
    rise = {c: 10.0 * sigma[c] for c in CHANNELS}            # staircase step per sample of the channel's group
    ys = np.empty((n, len(CHANNELS)))
    for k in range(n):
        x = {c: 1.234567 + rise[c] * (k // steps[group_of[c]]) for c in CHANNELS}
        sen.set(x)
        ys[k] = sen.get(OUTS)
        sen.fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
    for j, c in enumerate(CHANNELS):
        g = group_of[c]
        N, d = steps[g], delays[g]
        y = ys[::N, j]                                       # one value per sample instant
        assert np.all(ys[:, j].reshape(-1, N) == y[:, None]), c     # held between samples
        m = np.arange(len(y))
        err = y[d:] - (1.234567 + rise[c] * m[:-d or None])
        want = np.hypot(sigma[c], quantum[c] / np.sqrt(12.0))
        assert abs(np.mean(err)) < 5.0 * want / np.sqrt(len(err)), (c, np.mean(err), want)
        assert abs(np.std(err) / want - 1.0) < 0.08, (c, np.std(err), want)
