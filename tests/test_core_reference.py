"""Reference profiles (issue item 8)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from subcontact.core.reference import PROFILE_KINDS, Profile, Reference, ProfileError

PROFILES = {
    "constant": Profile(kind="constant", value=1.3),
    "step": Profile(kind="step", value=1.0, amplitude=0.5, t0=0.7),
    "smooth_step": Profile(kind="smooth_step", value=1.0, amplitude=0.5, t0=0.3, duration=2.0),
    "sinusoid": Profile(kind="sinusoid", value=1.0, amplitude=0.5, period=5.0, t0=0.2, phase=0.4),
    "ramp": Profile(kind="ramp", value=-0.2, amplitude=0.8, t0=0.5, duration=1.5),
    "smooth_sinusoid": Profile(kind="smooth_sinusoid", value=0.5, amplitude=2.0, t0=0.4, duration=3.0, period=7.0,
                               phase=0.3),
}
KINKS = {"step": [0.7], "smooth_step": [], "ramp": [0.5, 2.0]}


def test_every_kind_is_covered():
    assert set(PROFILES) == set(PROFILE_KINDS)


@pytest.mark.parametrize("kind", PROFILE_KINDS)
def test_rate_is_derivative_of_value(kind):
    p = PROFILES[kind]
    eps = 1e-6
    for t in np.linspace(-1.0, 6.0, 141):
        if any(abs(t - tk) < 10 * eps for tk in KINKS.get(kind, [])):
            continue
        val, rate = p.evaluate(t)
        num = (p.evaluate(t + eps)[0] - p.evaluate(t - eps)[0]) / (2 * eps)
        assert rate == pytest.approx(num, abs=1e-7), f"{kind} at t={t}"


def test_step_values():
    p = PROFILES["step"]
    assert p.evaluate(0.69)[0] == 1.0 and p.evaluate(0.7)[0] == 1.5 and p.evaluate(3.0) == (1.5, 0.0)


def test_ramp_values():
    p = PROFILES["ramp"]
    assert p.evaluate(0.0) == (-0.2, 0.0)
    assert p.evaluate(1.25)[0] == pytest.approx(-0.2 + 0.8 * 0.5, abs=1e-15)
    assert p.evaluate(1.25)[1] == pytest.approx(0.8 / 1.5, rel=1e-15)
    assert p.evaluate(5.0) == (pytest.approx(0.6, abs=1e-15), 0.0)


def test_smooth_step_endpoints():
    p = PROFILES["smooth_step"]
    v0, r0 = p.evaluate(p.t0)
    v1, r1 = p.evaluate(p.t0 + p.duration)
    # (t0 + duration - t0) / duration may round to 1 - 2^-53: allow roundoff-level differences
    assert v0 == pytest.approx(p.value, abs=1e-12) and abs(r0) < 1e-12
    assert v1 == pytest.approx(p.value + p.amplitude, abs=1e-12) and abs(r1) < 1e-12
    # just inside the ends the rate vanishes quadratically (quintic s: s' = 30 x^2 (1-x)^2)
    dt = 1e-3
    assert abs(p.evaluate(p.t0 + dt)[1]) < 1e-4 and abs(p.evaluate(p.t0 + p.duration - dt)[1]) < 1e-4
    # and the acceleration is zero at the ends (numerical second derivative of the value)
    for te in (p.t0, p.t0 + p.duration):
        e = 1e-4
        acc = (p.evaluate(te + e)[0] - 2 * p.evaluate(te)[0] + p.evaluate(te - e)[0]) / e ** 2
        assert abs(acc) < 1e-2 * p.amplitude / p.duration ** 2 * 30
    # symmetric about the middle, half way there
    assert p.evaluate(p.t0 + p.duration / 2)[0] == pytest.approx(p.value + p.amplitude / 2, abs=1e-15)
    # monotone
    vals = [p.evaluate(t)[0] for t in np.linspace(p.t0, p.t0 + p.duration, 201)]
    assert np.all(np.diff(vals) >= 0)


def test_paper_sinusoid_peak_to_peak():
    """Sec. 4.2: depth centred at 1 m, 1 m peak to peak, 5 s period."""
    p = Profile(kind="sinusoid", value=1.0, amplitude=0.5, period=5.0)
    t = np.linspace(0.0, 5.0, 20001)
    z = np.array([p.evaluate(ti)[0] for ti in t])
    assert z.max() - z.min() == pytest.approx(1.0, abs=1e-8)
    assert z.mean() == pytest.approx(1.0, abs=1e-4)
    assert p.evaluate(1.25)[0] == pytest.approx(1.5, abs=1e-15)     # quarter period: peak
    assert p.evaluate(3.75)[0] == pytest.approx(0.5, abs=1e-15)
    assert p.evaluate(0.0) == (pytest.approx(1.0), pytest.approx(0.5 * 2 * math.pi / 5))
    np.testing.assert_allclose(p.evaluate(7.3), p.evaluate(2.3), rtol=0, atol=1e-14)   # periodic


def test_reference_evaluate():
    ref = Reference(q=(Profile(value=2.0), Profile(), PROFILES["sinusoid"], Profile(), Profile(), Profile()),
                    lam=Profile(value=170.0))
    q_d, qd_d, lam_d = ref.evaluate(1.0)
    assert q_d[0] == 2.0 and lam_d == 170.0
    assert (q_d[2], qd_d[2]) == PROFILES["sinusoid"].evaluate(1.0)
    assert qd_d[0] == 0.0


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(kind="square"), "'kind'"),
        (dict(kind="smooth_step", duration=0.0), "'duration'"),
        (dict(kind="ramp", duration=-1.0), "'duration'"),
        (dict(kind="sinusoid", period=0.0), "'period'"),
        (dict(value=float("nan")), "'value'"),
        (dict(amplitude=float("inf")), "'amplitude'"),
        (dict(t0="0"), "'t0'"),
        (dict(phase=True), "'phase'"),
    ],
)
def test_invalid_profile(kwargs, field):
    with pytest.raises(ProfileError) as exc:
        Profile(**kwargs)
    assert field in str(exc.value)


def test_reference_needs_six_profiles():
    with pytest.raises(ProfileError, match="6"):
        Reference(q=(Profile(),) * 5)
