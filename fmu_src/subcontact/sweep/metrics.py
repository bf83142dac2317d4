"""The metrics of a sweep's row, from one run's samples (definitions: docs/metrics.md)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["metrics", "saturation_metrics", "chattering_metrics", "time_share"]


def metrics(columns, data, transient: float, tol: float = 0.01, summary: dict | None = None) -> dict:
    """The row metrics of one run's samples (``columns`` with ``time`` first). ``summary``: the run's
    :func:`subcontact.runner.summarize` result when the caller has it (the numbers ``subcontact run``
    writes to summary.json; computed here otherwise)."""
    from ..runner import summarize
    m = {}
    if data is None or len(data) < 2:
        return m
    col = {c: data[:, i] for i, c in enumerate(columns)}
    t = col["time"]
    after = t >= t[0] + transient
    if "mode" in col and np.any(col["mode"] == 1.0):
        # the approach-and-push supervisor: the transient counts from its switch to push, as in the summary
        after = t >= t[int(np.argmax(col["mode"] == 1.0))] + transient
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
