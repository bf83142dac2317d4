"""Every metric of a run, defined once (docs/metrics.md defines each number once too).

Pure functions of recorded columns (``columns`` with ``time`` first and a 2-D ``data``, or a mapping
name -> array): no FMUs, no files. The run summary (:func:`summarize`, summary.json), the thrusters'
saturation and chattering (:func:`saturation_metrics`, :func:`chattering_metrics`), the sweep table's
row (:func:`sweep_metrics`), the instability assessment (:func:`instability`) and the contact measures
(:func:`approach_metrics`, :func:`setpoint_errors`) share one transient rule (:func:`transient_used`,
:func:`after_transient`) and one settling time (:func:`settling_time`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .fmu_glue.specs import Q_NAMES

__all__ = ["transient_used", "after_transient", "settling_time", "summarize", "thruster_summary",
           "saturation_metrics", "chattering_metrics", "time_share", "sweep_metrics", "instability", "assess",
           "UNSTABLE_FORCE_FACTOR", "approach_metrics", "setpoint_errors", "contact_metrics", "posture_metrics",
           "command_metrics", "score_metrics", "SCORE_UNITS"]

_Q = ("x", "y", "z", "phi", "theta", "psi")


def transient_used(scen, t_stop: float | None = None) -> float:
    """The transient of a run that ends at ``t_stop`` (default: the scenario's stop): the scenario's
    ``experiment.transient``, but at most half of the simulated interval, so that the metrics "after the
    transient" always have the second half of the run to work on. The interval is the one the run
    actually simulates (a ``stop`` that ends it early shortens it), not the scenario file's."""
    t_stop = scen.stop if t_stop is None else t_stop
    return min(scen.transient, 0.5 * (t_stop - scen.start))


def after_transient(col, transient: float) -> np.ndarray:
    """The samples after the transient: t >= t_0 + transient, or, with the approach-and-push supervisor
    (a ``mode`` column that reaches 1), t >= its switch to push + transient."""
    t = col["time"]
    if "mode" in col and np.any(col["mode"] == 1.0):
        return t >= t[int(np.argmax(col["mode"] == 1.0))] + transient
    return t >= t[0] + transient


def settling_time(t, e, band: float, t_from: float | None = None) -> float:
    """The first time (s, absolute) from which |e| <= band for the rest of the record, looking only at
    t >= ``t_from`` (default: the whole record, from t_0); ``t_from`` itself (t_0) if e is inside the
    band there already, nan if e is still outside the band at the end."""
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    if t_from is not None:
        sel = t >= t_from
        t, e = t[sel], e[sel]
    outside = np.nonzero(np.abs(e) > band)[0]
    if len(outside) == 0:
        return float(t[0]) if t_from is None else float(t_from)
    if outside[-1] == len(t) - 1:
        return float("nan")
    return float(t[outside[-1] + 1])


def summarize(columns, data, transient: float) -> dict:
    """Final errors, 2% settling times, max |lambda~| after the transient, RMS errors."""
    if len(data) == 0:   # a run that diverged before its first sample
        nan = float("nan")
        return {"final_error": {**{f"q.{n}": nan for n in Q_NAMES}, "lambda": nan}, "settling_time_2pct": {},
                "rms_error": {**{f"q.{n}": nan for n in Q_NAMES}, "lambda": nan}, "transient": transient,
                "max_abs_lambda_error_after_transient": nan, "max_abs_lambda_after_transient": nan}
    col = {c: data[:, i] for i, c in enumerate(columns)}
    need = [f"q.{n}" for n in Q_NAMES] + [f"q_d.{n}" for n in Q_NAMES] + ["lambda", "lambda_d"]
    missing = [c for c in need if c not in col]
    if missing:
        # a system without the plant and reference roles (e.g. an SSP without role annotations)
        return {"final_error": {}, "settling_time_2pct": {}, "rms_error": {}, "transient": transient,
                "note": f"no tracking summary: the recorded signals lack {', '.join(missing[:4])}"
                        f"{' ...' if len(missing) > 4 else ''} (components with the plant and reference roles)"}
    t = col["time"]
    after = after_transient(col, transient)
    out: dict[str, Any] = {"final_error": {}, "settling_time_2pct": {}, "rms_error": {}}
    for n in Q_NAMES:
        e = col[f"q.{n}"] - col[f"q_d.{n}"]
        out["final_error"][f"q.{n}"] = float(e[-1])
        out["rms_error"][f"q.{n}"] = float(np.sqrt(np.mean(e ** 2)))
        e0 = abs(e[0])
        if e0 > 1e-9:
            out["settling_time_2pct"][f"q.{n}"] = settling_time(t, e, 0.02 * e0)
    el = col["lambda"] - col["lambda_d"]
    out["final_error"]["lambda"] = float(el[-1])
    out["rms_error"]["lambda"] = float(np.sqrt(np.mean(el ** 2)))
    lam_scale = float(np.max(np.abs(col["lambda_d"])))
    if lam_scale > 1e-9:  # undefined (absent) when no force is commanded
        out["settling_time_2pct"]["lambda"] = settling_time(t, el, 0.02 * lam_scale)
    out["transient"] = transient
    out["max_abs_lambda_error_after_transient"] = float(np.max(np.abs(el[after]))) if after.any() else float("nan")
    out["max_abs_lambda_after_transient"] = float(np.max(np.abs(col["lambda"][after]))) if after.any() else float("nan")
    return out


def thruster_summary(columns, data, transient: float) -> dict:
    """Saturation and chattering of the thrusters when the system has a Thrusters component (the sweep's
    metric functions, docs/metrics.md): {} otherwise."""
    if len(data) < 2 or not any(c.endswith(".saturated_fraction") for c in columns):
        return {}
    col = {c: data[:, i] for i, c in enumerate(columns)}
    after = after_transient(col, transient)
    return {**saturation_metrics(col, after), **chattering_metrics(col)}


def sweep_metrics(columns, data, transient: float, tol: float = 0.01, summary: dict | None = None) -> dict:
    """The sweep table's metrics of one run's samples (``columns`` with ``time`` first). ``summary``: the
    run's :func:`summarize` result when the caller has it (the numbers ``subcontact run`` writes to
    summary.json; computed here otherwise)."""
    m: dict[str, Any] = {}
    if data is None or len(data) < 2:
        return m
    col = {c: data[:, i] for i, c in enumerate(columns)}
    after = after_transient(col, transient)
    m.update(saturation_metrics(col, after))
    if summary is None:
        with np.errstate(over="ignore", invalid="ignore"):   # the samples of a diverging run may be huge
            summary = summarize(list(columns), data, transient)
    s = summary
    if "note" in s:          # a system without the plant and reference roles: no tracking metrics
        return m
    el = col["lambda"] - col["lambda_d"]
    lam_scale = float(np.max(np.abs(col["lambda_d"])))
    with np.errstate(over="ignore", invalid="ignore"):
        m["lambda_rms_error"] = float(np.sqrt(np.mean(el[after] ** 2))) if after.any() else math.nan
    m["lambda_max_error"] = s["max_abs_lambda_error_after_transient"]
    m["lambda_final_error"] = s["final_error"]["lambda"]
    m["lambda_ok"] = bool(lam_scale > 0 and after.any() and m["lambda_max_error"] < tol * lam_scale)
    for n in ("x", "z", "theta"):
        e = col[f"q.{n}"] - col[f"q_d.{n}"]
        with np.errstate(over="ignore", invalid="ignore"):
            m[f"{n}_rms_error"] = float(np.sqrt(np.mean(e[after] ** 2))) if after.any() else math.nan
        m[f"{n}_max_error"] = float(np.max(np.abs(e[after]))) if after.any() else math.nan
        m[f"{n}_final_error"] = s["final_error"][f"q.{n}"]
    for n in ("lambda", "q.z", "q.theta"):
        v = s["settling_time_2pct"].get(n)
        key = f"settling_{n.replace('q.', '')}"
        m[key] = math.nan if v is None else (math.inf if not math.isfinite(v) else v)
    # posture kept: z and theta end within 2 % of their initial error (or 1 mm / 0.01 deg when the
    # initial error is zero) and x stays within 1 mm of the wall's reference after the transient
    ok = True
    for n, floor in (("z", 1e-3), ("theta", math.radians(0.01))):
        e = col[f"q.{n}"] - col[f"q_d.{n}"]
        band = max(0.02 * abs(e[0]), floor)
        ok = ok and abs(e[-1]) <= band
    ok = ok and (m["x_max_error"] <= 1e-3 if after.any() else False)
    m["posture_ok"] = bool(ok)
    return m


def time_share(t: np.ndarray, flag: np.ndarray) -> float:
    """Share of [t_0, t_end] during which ``flag`` holds, each sample's value held until the next one
    (the master's samples are the FMUs' outputs at t_k, held over the interval that follows)."""
    if len(t) < 2 or not t[-1] > t[0]:
        return math.nan
    dt = np.diff(t)
    return float(np.sum(dt[flag[:-1]]) / (t[-1] - t[0]))


def saturation_metrics(col: dict, after: np.ndarray) -> dict:
    """Saturation of the thrusters (docs/metrics.md) when the system has a Thrusters component (its
    recorded outputs ``<name>.saturated_fraction`` and ``<name>.f_cmd.<i>``): NaN columns otherwise.

    ``saturation_fraction``: share of the run's time with at least one thruster at a limit (the FMU's
    ``saturated_fraction`` > 0), ``saturation_fraction_after_transient`` the same after the transient,
    ``saturated_thrusters_max``: the largest share of the thrusters at a limit at once, and one
    ``thrust_max.<i>`` per thruster: max |f_cmd.i| [N] over the run."""
    sat = [c for c in col if c.endswith(".saturated_fraction")]
    nan = math.nan
    if not sat:
        return {"saturation_fraction": nan, "saturation_fraction_after_transient": nan,
                "saturated_thrusters_max": nan}
    t = col["time"]
    frac = np.max(np.vstack([col[c] for c in sat]), axis=0)      # several Thrusters components: any of them
    flag = frac > 0
    m = {"saturation_fraction": time_share(t, flag),
         "saturation_fraction_after_transient": time_share(t[after], flag[after]) if after.sum() > 1 else nan,
         "saturated_thrusters_max": float(np.max(frac))}
    prefix = sat[0][: -len("saturated_fraction")]
    for c in col:
        if c.startswith(prefix + "f_cmd."):
            m[f"thrust_max.{c[len(prefix) + len('f_cmd.'):]}"] = float(np.max(np.abs(col[c])))
    return m


def chattering_metrics(col: dict) -> dict:
    """Chattering of the thrusters (docs/realistic.md) when the system has a Thrusters component (its
    recorded outputs ``<name>.f.<i>``, the delivered thrusts): ``thrust_tv``, the total variation
    sum |f_i(t_k+1) - f_i(t_k)| per second of run (N/s), and ``thrust_reversals_per_s``, the sign reversals
    of each thrust's change per second, both from the recorded samples (so at the recording interval) and
    averaged over the thrusters; {} without thrusters."""
    sat = [c for c in col if c.endswith(".saturated_fraction")]
    if not sat:
        return {}
    prefix = sat[0][: -len("saturated_fraction")]
    names = sorted((c for c in col if c.startswith(prefix + "f.") and c[len(prefix) + 2:].isdigit()),
                   key=lambda c: int(c[len(prefix) + 2:]))
    t = col["time"]
    if not names or len(t) < 3 or not t[-1] > t[0]:
        return {"thrust_tv": math.nan, "thrust_reversals_per_s": math.nan}
    d = np.diff(np.column_stack([col[c] for c in names]), axis=0)
    T = float(t[-1] - t[0])
    return {"thrust_tv": float(np.abs(d).sum(axis=0).mean() / T),
            "thrust_reversals_per_s": float((np.sign(d[1:]) * np.sign(d[:-1]) < 0).sum(axis=0).mean() / T)}


#: a run is flagged unstable when |lambda| after the transient exceeds this many times the larger of the
#: force reference's peak and the vehicle's weight (the paper's runs stay within 1.1 x max(lambda_d))
UNSTABLE_FORCE_FACTOR = 100.0


def instability(scen, run, summary: dict, columns, data) -> str | None:
    """Why a finite run is unstable (None if it is not): the step breaks the sampled force-loop bound
    of a sliding-PD run, or the contact force blows up after the transient."""
    from .scenario import force_bound
    b = force_bound(scen, run) if scen.wall.mode != "none" else None
    if b is not None:
        if scen.step >= b.h_max:
            return f"step {scen.step:.6g} s >= the force-loop bound {b.h_max:.6g} s"
    if len(data) and "lambda" in columns and "lambda_d" in columns:
        col = {c: data[:, i] for i, c in enumerate(columns)}
        after = col["time"] >= col["time"][0] + summary.get("transient", 0.0)
        if "mode" in col:
            # the approach-and-push supervisor: the impact on a rigid wall is one sample of ~m v0 D (N) while
            # it still approaches (docs/contact.md); a blow-up is judged in push mode
            after &= col["mode"] == 1.0
        if after.any():
            scale = max(float(np.max(np.abs(col["lambda_d"]))), scen.vehicle.weight, 1.0)
            peak = float(np.max(np.abs(col["lambda"][after])))
            if peak > UNSTABLE_FORCE_FACTOR * scale:
                return (f"|lambda| reaches {peak:.3g} N after the transient, more than "
                        f"{UNSTABLE_FORCE_FACTOR:g} x {scale:.4g} N")
    return None


def assess(scen, run, summary: dict, columns, data) -> str | None:
    """``"unstable: <why>"`` for a finite run that :func:`instability` flags, None otherwise."""
    why = instability(scen, run, summary, columns, data)
    return None if why is None else f"unstable: {why}"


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
    out["settling_2pct"] = settling_time(t, lam - lam_d, band * scale, t_from=float(t[ic])) - float(t[ic])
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
    after = after_transient({k: np.asarray(col[k], dtype=float) for k in ("time", "mode") if k in col}, transient)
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


def contact_metrics(col: dict) -> dict:
    """Contact losses (docs/metrics.md): in contact at a sample when the contact force is positive
    (lambda > 0: the surface pushes the vehicle); from the first sample in contact on, ``contact_losses``
    counts the samples where contact ends (in contact at t_k, not at t_k+1) and ``time_off_surface`` is the
    time spent out of contact, each sample's state held until the next sample (s). Never in contact: no
    losses counted and ``time_off_surface`` the whole run (``first_contact`` NaN)."""
    t = np.asarray(col["time"], dtype=float)
    lam = np.asarray(col["lambda"], dtype=float)
    on = lam > 0.0
    if len(t) < 2:
        return {"contact_losses": math.nan, "time_off_surface": math.nan, "first_contact": math.nan}
    if not on.any():
        return {"contact_losses": 0, "time_off_surface": float(t[-1] - t[0]), "first_contact": math.nan}
    i0 = int(np.argmax(on))
    on_after, t_after = on[i0:], t[i0:]
    losses = int(np.count_nonzero(on_after[:-1] & ~on_after[1:]))
    off = float(np.sum(np.diff(t_after)[~on_after[:-1]])) if len(t_after) > 1 else 0.0
    return {"contact_losses": losses, "time_off_surface": off, "first_contact": float(t[i0])}


def posture_metrics(col: dict, after: np.ndarray, summary: dict) -> dict:
    """The posture's errors after the transient: ``position_rms_error``, sqrt(mean |p - p_d|^2) of the
    NED position (m), ``attitude_rms_error``, sqrt(mean |eta - eta_d|^2) of roll, pitch, yaw (rad); and
    ``settling_posture``, the last of the 2 % settling times of the coordinates that start away from their
    reference (the summary's ``settling_time_2pct.q.*``): NaN when none does, +inf when one has not settled."""
    e = np.column_stack([np.asarray(col[f"q.{n}"], dtype=float) - np.asarray(col[f"q_d.{n}"], dtype=float)
                         for n in Q_NAMES])
    with np.errstate(over="ignore", invalid="ignore"):
        pos = float(np.sqrt(np.mean(np.sum(e[after, :3] ** 2, axis=1)))) if after.any() else math.nan
        att = float(np.sqrt(np.mean(np.sum(e[after, 3:] ** 2, axis=1)))) if after.any() else math.nan
    st = [v for k, v in summary.get("settling_time_2pct", {}).items() if k.startswith("q.")]
    if not st:
        settle = math.nan
    elif any(v is None or not math.isfinite(v) for v in st):
        settle = math.inf
    else:
        settle = float(max(st))
    return {"position_rms_error": pos, "attitude_rms_error": att, "settling_posture": settle}


def command_metrics(col: dict) -> dict:
    """The controller's thrust command u (the body-frame wrench it outputs, recorded as u.X .. u.N):
    ``effort_force``, the time mean of |(u_X, u_Y, u_Z)| (N), ``effort_moment`` that of |(u_K, u_M, u_N)|
    (N.m), and the chattering, ``chattering_force`` and ``chattering_moment``: the total variation
    sum_k |u(t_k+1) - u(t_k)| (Euclidean norm of the change of each part) per second of run (N/s, N.m/s),
    from the recorded samples (so at the recording interval); each sample's value held until the next."""
    t = np.asarray(col["time"], dtype=float)
    nan = math.nan
    names = [f"u.{n}" for n in ("X", "Y", "Z", "K", "M", "N")]
    if len(t) < 2 or not t[-1] > t[0] or any(n not in col for n in names):
        return {"effort_force": nan, "effort_moment": nan, "chattering_force": nan, "chattering_moment": nan}
    U = np.column_stack([np.asarray(col[n], dtype=float) for n in names])
    T = float(t[-1] - t[0])
    dt = np.diff(t)
    d = np.diff(U, axis=0)
    with np.errstate(over="ignore", invalid="ignore"):
        return {"effort_force": float(np.sum(np.linalg.norm(U[:-1, :3], axis=1) * dt) / T),
                "effort_moment": float(np.sum(np.linalg.norm(U[:-1, 3:], axis=1) * dt) / T),
                "chattering_force": float(np.sum(np.linalg.norm(d[:, :3], axis=1)) / T),
                "chattering_moment": float(np.sum(np.linalg.norm(d[:, 3:], axis=1)) / T)}


#: the unit of every metric of a scorecard row (docs/metrics.md, docs/benchmark.md)
SCORE_UNITS = {"lambda_rms_error": "N", "lambda_max_error": "N", "lambda_final_error": "N",
               "settling_lambda": "s", "settling_posture": "s", "position_rms_error": "m",
               "attitude_rms_error": "rad", "z_rms_error": "m", "theta_rms_error": "rad", "x_max_error": "m",
               "contact_losses": "1", "time_off_surface": "s", "first_contact": "s",
               "saturation_fraction": "1", "saturation_fraction_after_transient": "1",
               "thrust_tv": "N/s", "effort_force": "N", "effort_moment": "N.m", "chattering_force": "N/s",
               "chattering_moment": "N.m/s", "diverged_at": "s"}


def score_metrics(columns, data, transient: float, summary: dict) -> dict:
    """The metrics of a scorecard row (docs/benchmark.md) besides the sweep row's (:func:`sweep_metrics`):
    contact losses, posture errors and settling, the command's effort and chattering; {} for a run with
    fewer than two samples or without the plant's and reference's signals."""
    if data is None or len(data) < 2:
        return {}
    col = {c: data[:, i] for i, c in enumerate(columns)}
    need = [f"q.{n}" for n in Q_NAMES] + [f"q_d.{n}" for n in Q_NAMES] + ["lambda", "lambda_d"]
    if any(c not in col for c in need):
        return {}
    after = after_transient(col, transient)
    out = contact_metrics(col)
    out.update(posture_metrics(col, after, summary))
    out.update(command_metrics(col))
    return out
