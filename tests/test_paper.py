"""docs/paper.md against the runs: the unilateral-wall variants of the paper's scenarios run, their physics
claims hold (the wall never pulls, the sliding PD's runs are the bilateral ones after t0), each difference
from the paper has the mechanism the doc gives (lambda(t0) and the PD's push from (18) written out here, the
PD's force gone with an isotropic added mass, the depth lag from a reference without q_dot_d against the
linear heave model), and every number the doc quotes is what the runs measure, with its rounding."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import paper_runs as pr

pytestmark = pytest.mark.slow   # the paper's runs at full length

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "paper.md").read_text()


@pytest.fixture(scope="module")
def F(fmus):
    return str(fmus)


@pytest.fixture(scope="module")
def rexrov():
    from subcontact.scenario import load_scenario
    return load_scenario(pr.SCENARIOS / "paper_setpoint.toml").vehicle


def quoted(text: str):
    """The doc shows this measured value (as written, e.g. '17 826 N', '−66.03 N')."""
    assert text in DOC, f"docs/paper.md does not say {text!r}: the measurement changed or the doc is wrong"


def _n(x: float, fmt: str) -> str:
    """A number as the doc writes it: thin thousands separator as a space, minus sign U+2212."""
    s = format(x, fmt).replace(",", " ")
    return s.replace("-", "−")


# ---------------------------------------------------------------------------------------------------
# the unilateral variants

def test_the_unilateral_scenarios_are_the_paper_ones_on_a_wall_that_only_pushes():
    from subcontact.scenario import load_scenario
    for name in ("paper_setpoint", "paper_tracking"):
        b = load_scenario(pr.SCENARIOS / f"{name}.toml")
        u = load_scenario(pr.SCENARIOS / f"{name}_unilateral.toml")
        assert (b.wall.mode, u.wall.mode) == ("bilateral", "unilateral")
        assert u.resolved()["experiment"] == b.resolved()["experiment"]
        for key in ("vehicle", "initial", "reference", "outputs"):
            assert u.resolved()[key] == b.resolved()[key], key
        assert [r.gains for r in u.runs] == [r.gains for r in b.runs]
    text = (pr.SCENARIOS / "README.md").read_text()
    assert "paper_setpoint_unilateral.toml" in text and "paper_tracking_unilateral.toml" in text


@pytest.mark.parametrize("name", ["paper_setpoint", "paper_tracking"])
def test_on_the_unilateral_wall_lambda_is_never_negative(F, name):
    uni = pr.run(f"{name}_unilateral", F)
    bil = pr.run(name, F)
    for run in ("sliding_pd", "pd"):
        assert (uni[run]["lambda"] >= 0.0).all(), run
        assert bil[run]["lambda"].min() < -60.0          # where the bilateral wall pulled
    # the sliding PD presses from its first step: the contact never opens, its run is the bilateral one
    a, b = bil["sliding_pd"], uni["sliding_pd"]
    assert a["lambda"].iloc[0] == pytest.approx(-66.03, abs=0.01) and b["lambda"].iloc[0] == 0.0
    assert a.iloc[1:].equals(b.iloc[1:])
    # the PD leaves the wall where it was pulled (varphi = x - 2 > 0), and comes back to it
    gap = uni["pd"]["q.x"].max() - 2.0
    assert gap > 5e-4 and bil["pd"]["q.x"].max() - 2.0 < 1e-9
    quoted(f"{gap * 1e3:.2f} mm")


# ---------------------------------------------------------------------------------------------------
# 1. lambda(t0)

def test_lambda_t0_is_the_constraint_force_of_the_initial_state(F, rexrov):
    lam0 = pr.static_lambda(rexrov, math.radians(5.0), np.zeros(6))
    for name in ("paper_setpoint", "paper_tracking"):
        for run, df in pr.run(name, F).items():
            assert df["lambda"].iloc[0] == pytest.approx(lam0, abs=1e-9), (name, run)
    quoted(f"{_n(lam0, '.2f')} N")
    quoted(f"B − W = {rexrov.buoyancy - rexrov.weight:.1f} N")
    # an isotropic, diagonal added mass: no coupling, no initial force
    assert pr.run("paper_setpoint", F, "isotropic")["pd"]["lambda"].iloc[0] == pytest.approx(0.0, abs=1e-9)


def test_the_sliding_pd_enters_the_one_percent_band_when_the_doc_says(F):
    df = pr.run("paper_setpoint", F)["sliding_pd"]
    t = pr.band_from(df, 1.7)
    assert t == pytest.approx(0.067)
    at = abs(df["lambda"].loc[t - 1e-3] - 170.0)
    quoted(f"from\n  {t * 1e3:.0f} ms on ({at:.3f} N at {(t - 1e-3) * 1e3:.0f} ms)")
    quoted(f"λ = {df['lambda'].iloc[1]:.1f} N at 1 ms")


# ---------------------------------------------------------------------------------------------------
# 2. the PD's force

def test_the_pds_push_is_equation_18_with_its_thrust(F, rexrov):
    df = pr.run("paper_setpoint", F)["pd"]
    for k in range(1, 21):
        row = df.iloc[k]
        est = pr.static_lambda(rexrov, row["q.theta"], [row[f"u.{c}"] for c in "XYZKMN"])
        assert row["lambda"] == pytest.approx(est, rel=4e-3), k
    row = df.iloc[1]
    quoted(f"{_n(pr.static_lambda(rexrov, row['q.theta'], [row[f'u.{c}'] for c in 'XYZKMN']), ',.0f')} N at 1 ms "
           f"against **{_n(df['lambda'].max(), ',.0f')} N**")
    u0 = df.iloc[0]
    quoted(f"u_Z = {u0['u.Z'] / 1e3:.1f} kN and u_X = {_n(u0['u.X'] / 1e3, '.1f')} kN")
    assert df["lambda"].idxmax() == pytest.approx(1e-3)
    quoted(f"**{_n(df['lambda'].min(), ',.0f')} N** at\n{df['lambda'].idxmin():.3f} s")
    quoted(f"|λ| ≤ {max(abs(x) for x in pr.lambda_after(df, 2.0)):.4f} N after 2 s")


def test_an_isotropic_added_mass_takes_the_pds_force_away(F):
    sp, iso_s = pr.run("paper_setpoint", F)["pd"], pr.run("paper_setpoint", F, "isotropic")["pd"]
    tr, iso_t = pr.run("paper_tracking", F)["pd"], pr.run("paper_tracking", F, "isotropic")["pd"]
    assert iso_s["lambda"].max() < 0.03 * sp["lambda"].max() and iso_s["lambda"].min() > -1e-9
    lo, hi = pr.lambda_after(tr, 0.5)
    ilo, ihi = pr.lambda_after(iso_t, 0.5)
    assert lo < -70.0 and hi > 80.0 and max(abs(ilo), abs(ihi)) < 3.0
    quoted(f"| tracking, 0.5–5 s | {_n(lo, '.1f')} … +{hi:.1f} N | {_n(ilo, '.5f')} … {ihi:.2f} N |")
    quoted(f"| set-point, peak | {_n(sp['lambda'].max(), ',.0f')} N | {iso_s['lambda'].max():.1f} N")
    slo, _ = pr.lambda_after(sp, 0.5)
    quoted(f"| set-point, after 0.5 s | {_n(slo, '.1f')} … 0 N | 0 … {pr.lambda_after(iso_s, 0.5)[1]:.2f} N |")
    ulo, uhi = pr.lambda_after(pr.run("paper_tracking_unilateral", F)["pd"], 0.5)
    assert ulo == 0.0 and uhi == pytest.approx(hi, rel=1e-6)
    quoted(f"λ is 0 … {uhi:.1f} N over 0.5–5 s")


# ---------------------------------------------------------------------------------------------------
# 3. the depth lag

def _linear_heave(rexrov, with_qdot_d: bool):
    """The PD on the linear heave model: (lag [s], amplitude [m]) without q_dot_d, else the error amplitude."""
    from subcontact.scenario import load_scenario
    g = load_scenario(pr.SCENARIOS / "paper_tracking.toml").runs[1].gains
    M = rexrov.M_v()[2, 2]
    D = -rexrov.to_flat()["D_lin.heave"]
    Kp, Kd = g.k_p * g.M_hat[2], g.k_d * g.M_hat[2]
    w, A = 2.0 * math.pi / 5.0, 0.5
    den = complex(Kp - M * w * w, (Kd + D) * w)
    if with_qdot_d:
        return A * abs(complex(M * w * w, -D * w)) / abs(den)
    return math.atan2(den.imag, den.real) / w, A * Kp / abs(den)


def test_with_q_dot_d_the_depth_tracks_without_lag(F, rexrov):
    res = pr.run("paper_tracking", F)
    amp, lag = pr.depth_fit(res["sliding_pd"])
    err = (res["sliding_pd"]["q.z"] - res["sliding_pd"]["q_d.z"]).abs()
    late = err[err.index >= pr.FIT_FROM].max()
    assert abs(lag) < 1e-3 and abs(amp - 0.5) < 1e-3 and late < 1e-3
    quoted(f"A = {amp:.5f} m and a lag of {_n(lag * 1e3, '.2f')} ms")
    quoted(f"|z − z_d| ≤ {late * 1e3:.2f} mm ({err[err.index >= 1.0].max() * 1e3:.2f} mm over 1–5 s")
    pd = res["pd"]
    pd_err = (pd["q.z"] - pd["q_d.z"]).abs()[pd.index >= pr.FIT_FROM].max()
    predicted = _linear_heave(rexrov, True)
    assert 1.0 < pd_err / predicted < 1.1          # the quadratic drag adds to the linear model's error
    quoted(f"predicts {predicted * 1e3:.1f} mm; measured {pd_err * 1e3:.2f} mm")
    quoted(f"with a lag of {pr.depth_fit(pd)[1] * 1e3:.2f} ms")


def test_without_q_dot_d_the_depth_lags_as_the_linear_model_says(F, rexrov):
    with_, without = pr.run("paper_tracking", F), pr.run("paper_tracking", F, "no_qdot_d")
    lag_model, amp_model = _linear_heave(rexrov, False)
    rows = {}
    for run in ("sliding_pd", "pd"):
        rows[run] = (pr.depth_fit(with_[run]), pr.depth_fit(without[run]))
        assert rows[run][1][1] > 0.15 and rows[run][1][0] < 0.495     # a lag of ~0.2 s, a smaller swing
    (amp, lag) = rows["pd"][1]
    assert lag == pytest.approx(lag_model, abs=5e-3) and amp == pytest.approx(amp_model, abs=1e-3)
    quoted(f"predicts a lag of\n{lag_model * 1e3:.1f} ms and an amplitude of {amp_model:.4f} m: "
           f"measured {lag * 1e3:.1f} ms and {amp:.5f} m")
    for run, label in (("sliding_pd", "sliding PD"), ("pd", "PD")):
        (a1, l1), (a2, l2) = rows[run]
        quoted(f"| {label}: amplitude, lag | {a1:.5f} m, {_n(l1 * 1e3, '.2f' if run == 'pd' else '.2f')} ms | "
               f"{a2:.5f} m, {l2 * 1e3:.1f} ms |")
    # the sliding PD's force loop does not care: lambda as with q_dot_d
    assert max(abs(x - 170.0) for x in pr.lambda_after(without["sliding_pd"], 0.5)) < 0.05


def test_the_paper_doc_is_linked():
    assert "docs/paper.md" in (ROOT / "README.md").read_text()
    assert "paper.md" in (ROOT / "docs" / "physics.md").read_text()
