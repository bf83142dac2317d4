"""The run summary as a table for the terminal (:func:`format_summary`) and the runs that did not complete
(:func:`run_failures`, :func:`failed_runs`), from summary.json's entries."""

from __future__ import annotations

import math

from .cosim.outcome import Status

__all__ = ["format_summary", "run_failures", "failed_runs", "stored_status", "settling_text"]


def stored_status(summary: dict) -> Status:
    """The Status of a run from its summary.json entry, whose ``status`` is the text
    :func:`subcontact.resultset.status_text` wrote (its first word; no entry: completed)."""
    text = str(summary.get("status", "completed"))
    word = text.split(":", 1)[0].split(" ", 1)[0]
    try:
        return Status(word)
    except ValueError:
        return Status.FAILED


def run_failures(summaries: dict) -> list[str]:
    """'name: status' of every run that did not complete normally."""
    return [f"{n}: {s['status']}" for n, s in summaries.items() if stored_status(s) is not Status.COMPLETED]


def failed_runs(summaries: dict) -> list[str]:
    """'name: status' of every run that failed (an FMU error; exit 1 whatever allow_unstable_step says)."""
    return [f"{n}: {s['status']}" for n, s in summaries.items() if stored_status(s) is Status.FAILED]


def settling_text(x) -> str:
    """A settling time for the table: "n/a" where it is undefined (no initial error to settle from, key
    absent), "not settled" where the error was still outside the band at the end (nan), docs/metrics.md."""
    if x is None:
        return "n/a"
    if isinstance(x, float) and not math.isfinite(x):
        return "not settled"
    return f"{x:.4g}"


def _n(x, fmt) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def format_summary(summaries: dict, statuses: dict | None = None) -> str:
    """The summary table; a run that did not complete normally is marked (status column, and a
    '!' after its name) and its values are the last finite ones. ``statuses``: {run: Status} when the
    caller has them (otherwise read from the summaries' text, as summary.json holds it)."""
    def status_of(name, s):
        return statuses[name] if statuses is not None and name in statuses else stored_status(s)
    rows: list[tuple[str, ...]] = [
        ("run", "status", "lambda err end [N]", "max|lambda err| after transient [N]", "t_s lambda 2% [s]",
         "z err end [m]", "theta err end [deg]", "t_s z 2% [s]", "RMS z err [m]", "us/step")]
    thr = any("thrusters" in s for s in summaries.values())
    if thr:      # saturation and chattering of the thrusters (the sweep's metrics)
        rows[0] = rows[0][:-1] + ("saturated [% time]", "thrust TV [kN/s]", rows[0][-1])

    def thr_cells(s):
        if not thr:
            return ()
        m = s.get("thrusters", {})
        sat = m.get("saturation_fraction")
        tv = m.get("thrust_tv")
        return (_n(None if sat is None else 100.0 * sat, ".3g"), _n(None if tv is None else tv / 1e3, ".3g"))
    for name, s in summaries.items():
        if "note" in s:
            rows.append((name,) + ("-",) * (len(rows[0]) - 2 - 2 * thr) + thr_cells(s)
                        + (_n(s.get('performance', {}).get('us_per_step'), ".1f"),))
            continue
        st = status_of(name, s)
        ok = st is Status.COMPLETED
        rows.append((
            name if ok else f"{name}!",
            st.value if ok else st.value.upper(),
            _n(s['final_error']['lambda'], ".4g"),
            _n(s['max_abs_lambda_error_after_transient'], ".4g"),
            settling_text(s['settling_time_2pct'].get('lambda')),
            _n(s['final_error']['q.z'], ".3g"),
            _n(math.degrees(s['final_error']['q.theta']) if s['final_error']['q.theta'] is not None else None, ".3g"),
            settling_text(s['settling_time_2pct'].get('q.z')),
            _n(s['rms_error']['q.z'], ".3g"),
            *thr_cells(s),
            _n(s.get('performance', {}).get('us_per_step'), ".1f"),
        ))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    table = "\n".join("  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in rows)
    # a divergence's reason was printed when the FMU logged it, and summary.json keeps it: not again here
    bad = [f"{n}: {s['status'].split(' s: ', 1)[0]} s (reason: the FMU's message above; summary.json)"
           if status_of(n, s) is Status.DIVERGED else f"{n}: {s['status']}"
           for n, s in summaries.items() if status_of(n, s) is not Status.COMPLETED]
    return table + "".join(f"\n! {b}" for b in bad)
