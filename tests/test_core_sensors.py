"""Sensors: sampling, hold, delay, noise, bias, quantisation, reproducible state."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from subcontact.core.sensors import SensorError, SensorGroup, Sensors, SensorState

H = 1e-3


def _run(sensors, xs, h=H, state=None):
    st = sensors.initial_state() if state is None else state
    ys = []
    for x in xs:
        ys.append(sensors.measure(st, x))
        sensors.advance(st, x, h)
    return np.array(ys), st


def _signal(n, m=2):
    rng = np.random.default_rng(8)
    return [tuple(rng.normal(size=m) * 10.0 ** rng.integers(-3, 4, size=m)) for _ in range(n)]


def test_ideal_sensor_is_the_identity_bit_for_bit():
    s = Sensors((SensorGroup("a", ("x", "y")), SensorGroup("b", ("z",), period=H)), seed=3)
    xs = [x + (float(-x[0]),) for x in _signal(500)] + [(-0.0, 0.0, -0.0)]
    ys, _ = _run(s, xs)
    assert np.array_equal(ys, np.array(xs))
    assert all(math.copysign(1, a) == math.copysign(1, b) for a, b in zip(ys[-1], xs[-1]))  # even -0.0


@pytest.mark.parametrize("period_steps, delay", [(1, 0), (1, 4), (5, 0), (5, 3), (20, 1)])
def test_sample_hold_and_delay(period_steps, delay):
    """y(t_k) = x(t_{j - d}) sampled at t_j = j N h, held: a ramp x = k shows the staircase exactly."""
    s = Sensors((SensorGroup("a", ("x",), period=period_steps * H, delay=delay),))
    n = 400
    ys, _ = _run(s, [(float(k),) for k in range(n)])
    j = np.arange(n) // period_steps
    expected = np.maximum(j - delay, 0) * period_steps
    assert np.array_equal(ys[:, 0], expected.astype(float))


def test_noise_std_bias_and_delay_measured():
    """Measured over 40 000 samples: std within 2 % of sigma, mean within 4 sigma/sqrt(n) of the bias, and the
    delay read off the cross-correlation with the input is the parameter."""
    sigma, bias, d, N = 0.5, 3.0, 3, 2
    s = Sensors((SensorGroup("f", ("lambda",), period=N * H, delay=d, noise_std=(sigma,), bias=(bias,)),), seed=11)
    n = 80_000
    rng = np.random.default_rng(12)
    # a white-ish input held per sample, so that the cross-correlation has one sharp peak
    x = np.repeat(rng.normal(size=n // N) * 20.0, N)
    ys, _ = _run(s, [(v,) for v in x])
    y = ys[::N, 0]
    xs = x[::N]
    err = y[d:] - xs[:-d]
    assert np.std(err) == pytest.approx(sigma, rel=0.02)
    assert abs(np.mean(err) - bias) < 4 * sigma / math.sqrt(err.size)
    lags = range(0, 8)
    corr = [np.corrcoef(y[k:], xs[:len(xs) - k])[0, 1] for k in lags]
    assert int(np.argmax(corr)) == d
    print(f"\n[sensors] measured std {np.std(err):.4f} (sigma {sigma}), mean {np.mean(err):.4f} (bias {bias}), "
          f"delay {int(np.argmax(corr))} samples (parameter {d})")


def test_quantisation_mid_tread():
    s = Sensors((SensorGroup("p", ("z",), quantum=(0.002,)),))
    xs = [(v,) for v in np.linspace(-0.01, 0.01, 1001)]
    ys, _ = _run(s, xs)
    q = ys[:, 0] / 0.002
    assert np.allclose(q, np.round(q), atol=1e-9)
    assert np.abs(ys[:, 0] - np.array(xs)[:, 0]).max() <= 0.001 + 1e-15


def test_state_roundtrip_replays_the_same_noise():
    g = (SensorGroup("a", ("x", "y"), period=3 * H, delay=2, noise_std=(1.0, 0.1)),
         SensorGroup("b", ("z",), noise_std=(0.3,)))
    s = Sensors(g, seed=5)
    xs = [x + (1.0,) for x in _signal(300)]
    _, st = _run(s, xs[:100])
    saved = json.dumps(st.to_dict())
    a, _ = _run(s, xs[100:], state=st)
    b, _ = _run(Sensors(g, seed=5), xs[100:], state=SensorState.from_dict(json.loads(saved)))  # a fresh object
    assert np.array_equal(a, b)
    # another seed: other noise
    c, _ = _run(Sensors(g, seed=6), xs)
    d, _ = _run(Sensors(g, seed=5), xs)
    assert not np.array_equal(c, d) and np.array_equal(d[100:], a)


def test_setting_inputs_twice_at_an_instant_keeps_the_noise():
    s = Sensors((SensorGroup("a", ("x",), noise_std=(1.0,)),), seed=2)
    st = s.initial_state()
    y1 = s.measure(st, (1.0,))[0]
    y2 = s.measure(st, (2.0,))[0]
    assert y2 - y1 == 1.0


def test_bad_parameters():
    with pytest.raises(SensorError, match=r"'force\.delay' must be an integer from 0 to 255 \(samples\), got -1"):
        SensorGroup("force", ("lambda",), delay=-1)
    with pytest.raises(SensorError, match=r"'noise_std\.lambda' must be a finite number >= 0, got -1"):
        SensorGroup("force", ("lambda",), noise_std=(-1.0,))
    g = SensorGroup("velocity", ("u",), period=0.1)
    with pytest.raises(SensorError, match=r"'period' = 0.1 s is not an integer multiple of the communication step 0.0003"):
        g.steps_per_sample(3e-4)
    assert g.steps_per_sample(5e-5) == 2000
