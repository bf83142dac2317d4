"""Measures of contact runs (issue 14): the approach-and-push metrics and the set-point error table.

Pure functions of recorded columns (a results CSV read into arrays, or a DataFrame's columns): no FMUs,
no files. ``docs/contact_report.py`` and the tests call them; docs/contact.md defines each number.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["approach_metrics", "setpoint_errors", "settling_after"]

_Q = ("x", "y", "z", "phi", "theta", "psi")


def settling_after(t, e, band: float, t_from: float) -> float:
    """First time after t_from from which |e| <= band for the rest of the record, minus t_from (s);
    nan if the error is still outside the band at the end."""
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    sel = t >= t_from
    ts, es = t[sel], e[sel]
    outside = np.flatnonzero(np.abs(es) > band)
    if len(outside) == 0:
        return 0.0
    if outside[-1] == len(ts) - 1:
        return float("nan")
    return float(ts[outside[-1] + 1] - t_from)


def approach_metrics(col, m_eff: float | None = None, band: float = 0.02) -> dict:
    """Metrics of an approach-and-push run from its columns (a mapping name -> array): time, varphi,
    lambda, lambda_d, q.*, q_d.*, u.*, mode.

    * contact: the first sample with varphi <= 0; impact speed: -varphi_dot before it, from the two samples
      before the contact (m/s);
    * peak force: the largest sampled lambda (N), and the impulse m_eff v_impact (N s) if m_eff is given
      (a plastic impact: the momentum along the normal is removed);
    * switch: the first sample in mode 1 (push); the output step at the switch, max_i |u_i(t_s) - u_i(t_s - h)|,
      and the largest per-sample step over the 50 samples after it, both against the largest per-sample step
      of the approach (after its first 0.1 s);
    * settling: time after the contact from which |lambda - lambda_d| <= band |lambda_d| for good (s);
    * approach drift: q at the contact minus q at the start (m, deg), the posture the approach PD holds;
    * posture errors: q - q_d at the end, and the largest |q - q_d| over the last second (m, deg).
    """
    t = np.asarray(col["time"], dtype=float)
    phi = np.asarray(col["varphi"], dtype=float)
    lam = np.asarray(col["lambda"], dtype=float)
    lam_d = np.asarray(col["lambda_d"], dtype=float)
    mode = np.asarray(col["mode"], dtype=float)
    out: dict = {}
    touching = np.flatnonzero(phi <= 0.0)
    if len(touching) == 0:
        out["contact"] = False
        return out
    ic = int(touching[0])
    out["contact"] = True
    out["t_contact"] = float(t[ic])
    out["v_impact"] = float(-(phi[ic - 1] - phi[ic - 2]) / (t[ic - 1] - t[ic - 2])) if ic >= 2 else float("nan")
    out["peak_lambda"] = float(lam.max())
    for q in ("y", "z", "theta"):      # how far the approach's posture PD let the held posture drift
        k = 180.0 / math.pi if q == "theta" else 1.0
        x = np.asarray(col[f"q.{q}"], dtype=float)
        out[f"approach_drift.{q}"] = float((x[ic] - x[0]) * k)
    if m_eff is not None:
        out["impulse"] = float(m_eff * out["v_impact"])
    pushing = np.flatnonzero(mode == 1.0)
    if len(pushing):
        isw = int(pushing[0])
        out["t_switch"] = float(t[isw])
        out["detection_delay"] = float(t[isw] - t[ic])
        out["lambda_at_switch"] = float(lam[isw])
        U = np.column_stack([col[f"u.{c}"] for c in ("X", "Y", "Z", "K", "M", "N")])
        du = np.abs(np.diff(U, axis=0))
        out["du_switch"] = float(du[isw - 1].max())
        out["du_after_switch"] = float(du[isw:isw + 50].max())
        i0 = int(np.searchsorted(t, t[0] + 0.1))
        out["du_approach_max"] = float(du[i0:isw - 1].max()) if isw - 1 > i0 else float("nan")
    scale = float(np.max(np.abs(lam_d)))
    out["settling_2pct"] = settling_after(t, lam - lam_d, band * scale, float(t[ic]))
    out["lambda_error_end"] = float(lam[-1] - lam_d[-1])
    last = t >= t[-1] - 1.0
    out["max_abs_lambda_error_last_s"] = float(np.max(np.abs(lam[last] - lam_d[last])))
    for q in _Q:
        e = np.asarray(col[f"q.{q}"], dtype=float) - np.asarray(col[f"q_d.{q}"], dtype=float)
        k = 180.0 / math.pi if q in ("phi", "theta", "psi") else 1.0
        out[f"error_end.{q}"] = float(e[-1] * k)
        out[f"max_abs_error_last_s.{q}"] = float(np.max(np.abs(e[last])) * k)
    return out


def setpoint_errors(col, transient: float = 0.5) -> dict:
    """Errors of a set-point run (the paper's Sec. 4.1 task): final q - q_d (m, deg) and lambda - lambda_d
    (N), the largest |lambda~| after the transient, the RMS of z~ and the largest |y~| (lateral drift)."""
    t = np.asarray(col["time"], dtype=float)
    after = t >= t[0] + transient
    el = np.asarray(col["lambda"], dtype=float) - np.asarray(col["lambda_d"], dtype=float)
    out = {"lambda_error_end": float(el[-1]), "max_abs_lambda_error_after": float(np.max(np.abs(el[after])))}
    for q in _Q:
        e = np.asarray(col[f"q.{q}"], dtype=float) - np.asarray(col[f"q_d.{q}"], dtype=float)
        k = 180.0 / math.pi if q in ("phi", "theta", "psi") else 1.0
        out[f"error_end.{q}"] = float(e[-1] * k)
        out[f"max_abs_error_after.{q}"] = float(np.max(np.abs(e[after])) * k)
    ez = np.asarray(col["q.z"], dtype=float) - np.asarray(col["q_d.z"], dtype=float)
    out["rms_error.z"] = float(np.sqrt(np.mean(ez ** 2)))
    return out
