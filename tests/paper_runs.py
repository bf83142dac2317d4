"""The paper's two scenarios, their unilateral-wall variants and the mechanism experiments of docs/paper.md,
run once per test process through the FMUs (subcontact.run), and the numbers docs/paper.md and the README
quote, computed from them. Not a test module: tests/test_paper.py and tests/test_docs.py import it."""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "scenarios"
TRACKING_STOP = 5.0          # one period of the depth reference: the tracking numbers are over 0-5 s
FIT_FROM = 2.5               # the sinusoid fit of the depth response: the last half period

#: an added mass that is diagonal and isotropic in surge and heave (M_A_11 = M_A_33), nothing else changed
ISOTROPIC = {f"vehicle.overrides.M_A_{i}{j}": 0.0 for i in range(1, 7) for j in range(i + 1, 7)}


def _isotropic(scen_overrides: dict) -> dict:
    from subcontact.scenario import load_scenario
    flat = load_scenario(SCENARIOS / "paper_setpoint.toml").vehicle.to_flat()
    return {**ISOTROPIC, "vehicle.overrides.M_A_11": flat["M_A_33"], **scen_overrides}


@functools.cache
def run(name: str, fmu_dir: str, variant: str = "") -> dict:
    """{run name: DataFrame} of a shipped scenario (tracking ones to TRACKING_STOP) or of a variant:
    ``isotropic`` (the PD with the isotropic added mass), ``no_qdot_d`` (the reference's velocity not fed
    to the controller), ``current`` (the sliding PD in a 1 m/s current onto the wall), ``friction`` (the
    sliding PD on the wall with mu = 0.6)."""
    import subcontact
    ov: dict = {}
    scen = SCENARIOS / f"{name}.toml"
    if "tracking" in name:
        ov["experiment.stop"] = TRACKING_STOP
    if variant == "isotropic":
        ov = _isotropic({**ov, "runs": [{"name": "pd", "controller": "pd"}]})
        if "setpoint" in name:
            ov["experiment.stop"] = 1.0
    elif variant == "no_qdot_d":
        scen = no_qdot_d_scenario()
    elif variant == "current":
        ov.update({"current.velocity": [-1.0, 0.0, 0.0], "runs": [{"name": "sliding_pd", "controller": "sliding_pd"}]})
    elif variant == "friction":
        ov.update({"wall.mu_s": 0.6, "wall.mu_d": 0.6, "runs": [{"name": "sliding_pd", "controller": "sliding_pd"}]})
    elif variant:
        raise ValueError(variant)
    res = subcontact.run(scen, ov, fmu_dir=fmu_dir)
    return {r.name: r.data for r in res}


def no_qdot_d_scenario():
    """paper_tracking with the reference's q_dot_d left unconnected (the controller's q_dot_d stays 0):
    examples/paper_tracking_without_qdot_d.toml, to TRACKING_STOP."""
    import subcontact
    return subcontact.load(REPO / "examples" / "paper_tracking_without_qdot_d.toml",
                           {"experiment.stop": TRACKING_STOP})


def band_from(df, band: float) -> float:
    """The first sample time from which |lambda - lambda_d| < band holds to the end (s); nan if the last
    sample is outside the band."""
    t = df.index.to_numpy()
    bad = np.abs(df["lambda"].to_numpy() - df["lambda_d"].to_numpy()) >= band
    if bad[-1]:
        return math.nan
    return float(t[np.nonzero(bad)[0][-1] + 1]) if bad.any() else float(t[0])


def lambda_after(df, t0: float) -> tuple[float, float]:
    """(min, max) of lambda over t >= t0."""
    lam = df["lambda"][df.index >= t0]
    return float(lam.min()), float(lam.max())


def depth_fit(df, period: float = 5.0) -> tuple[float, float]:
    """(amplitude [m], lag [s]) of z(t) = c + A sin(2 pi t / period - w lag), least squares over t >= FIT_FROM."""
    t = df.index.to_numpy()
    m = t >= FIT_FROM
    w = 2.0 * math.pi / period
    A = np.column_stack([np.sin(w * t[m]), np.cos(w * t[m]), np.ones(m.sum())])
    a, b, _ = np.linalg.lstsq(A, df["q.z"].to_numpy()[m], rcond=None)[0]
    return float(math.hypot(a, b)), float(-math.atan2(b, a) / w)


def static_lambda(vehicle, theta: float, u) -> float:
    """lambda of (18) for a vehicle at rest (v = 0) pitched by theta on the wall n = (1, 0, 0), r_c = 0, under
    the body wrench u: [a^T M^-1 a]^-1 a^T M^-1 (g_v - u), with a = (R^T n, 0) = (cos theta, 0, sin theta, 0, 0, 0)
    and g_v of Fossen (2011) (4.6) for roll = 0 -- written here from the formulas, not the core's code."""
    W, B = vehicle.weight, vehicle.buoyancy
    xg, yg, zg = vehicle.r_g
    xb, yb, zb = vehicle.r_b
    s, c = math.sin(theta), math.cos(theta)
    g = np.array([(W - B) * s, 0.0, -(W - B) * c, -(yg * W - yb * B) * c,
                  (zg * W - zb * B) * s + (xg * W - xb * B) * c, -(yg * W - yb * B) * s])
    a = np.array([c, 0.0, s, 0.0, 0.0, 0.0])
    Mi = np.linalg.inv(vehicle.M_v())
    return float(a @ Mi @ (g - np.asarray(u, dtype=float)) / (a @ Mi @ a))
