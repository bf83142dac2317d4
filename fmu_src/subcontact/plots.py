"""Figures of a results directory, and the overlay of several (``subcontact compare``).

The two paper scenarios get the paper's numbers: ``paper_setpoint`` Figures 1-5, ``paper_tracking``
Figures 6-10 (files ``fig<N>_<what>.png``). Any other scenario gets the same five figures without a
paper number (``fig_<what>.png``), titled with its own name.

Each figure shows what the paper's caption says, at a scale where it can be seen: a command or a
force spike thousands of times larger than the regulated value (the PD's 17.8 kN impact and 275 kN
heave command in the set-point case) would flatten everything else, so the panels that carry the
regulation are scaled to the references and to the values after the transient, and each peak that
falls outside is written on the panel (value and time); the full-scale transient has a panel of its own.

Line convention of the paper: continuous line sliding PD, dotted line PD, dashed line the reference.
Angles are shown in degrees (labelled); everything else in SI units.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .results import ResultsReadError, read_results

__all__ = ["plot_results", "load_results", "make_figures", "PAPER_FIGURES", "compare_figure", "focus_ylim",
           "ResultsReadError"]


#: scenario name -> number of its first figure in the paper
PAPER_FIGURES = {"paper_setpoint": 1, "paper_tracking": 6}

_DEG = 180 / math.pi
_PLANAR_Q = (("q.x", "x [m]", 1.0), ("q.z", "z [m]", 1.0), ("q.theta", "theta [deg]", _DEG))
_PLANAR_V = (("v.u", "surge velocity u [m/s]", 1.0), ("v.w", "heave velocity w [m/s]", 1.0),
             ("v.q", "pitch rate q [deg/s]", _DEG))
_PLANAR_U = (("u.X", "thrust X [N]", 1.0), ("u.Z", "thrust Z [N]", 1.0), ("u.M", "pitch moment M [N m]", 1.0))


def load_results(results_dir: Path):
    """(metadata, runs) of a results directory; runs: [{"spec": run table, "cols": {column: array}}];
    ResultsReadError when a file is damaged, truncated or names a file outside the directory
    (:func:`subcontact.results.read_results`), or lacks what the figures need."""
    from .core.textfile import clip
    results_dir = Path(results_dir)
    meta, _, tables = read_results(results_dir, require_summary=False)
    if not isinstance(meta["scenario"].get("reference"), dict):
        raise ResultsReadError(f"{results_dir / 'metadata.json'}: scenario.reference is missing")
    runs = []
    for t in tables:
        for k in ("controller", "label"):
            if not isinstance(t.spec.get(k), str):
                raise ResultsReadError(f"{results_dir / 'metadata.json'}: run {t.name}: '{k}' is not a string "
                                       f"({clip(repr(t.spec.get(k)), 60)})")
        runs.append({"spec": t.spec, "cols": {c: t.data[:, i] for i, c in enumerate(t.columns)}})
    return meta, runs


def _style(spec):
    ours = {"sliding_pd": dict(ls="-", color="C0"), "pd": dict(ls=":", color="C3", lw=1.8)}
    return ours.get(spec["controller"]) or dict(ls=spec.get("style") or "--")   # a user's controller


#: the style of a second, third ... run of the same controller (the first keeps the paper's convention)
_MORE: dict[str, tuple[dict[str, Any], ...]] = {
    "sliding_pd": (dict(ls="-.", color="C2"), dict(ls=(0, (5, 1, 1, 1, 1, 1)), color="C4")),
    "pd": (dict(ls=(0, (1, 1)), color="C1", lw=2.2), dict(ls=(0, (3, 1, 1, 1)), color="C5", lw=1.8))}


def _styles(specs) -> list[dict]:
    """One style per run, all different: the paper's convention for the first run of each controller
    (continuous sliding PD, dotted PD), another colour and dash pattern for each further one."""
    out: list[dict] = []
    seen: dict[str, int] = {}
    for spec in specs:
        base = _style(spec)
        n = seen.get(spec["controller"], 0)
        seen[spec["controller"]] = n + 1
        if n:
            more = _MORE.get(spec["controller"], ())
            base = dict(more[n - 1]) if n - 1 < len(more) else dict(base, color=f"C{(n + 5) % 10}")
        out.append(base)
    return out


def _eng(x: float, unit: str) -> str:
    a = abs(x)
    for k, p in ((1e6, "M"), (1e3, "k")):
        if a >= k:
            return f"{x / k:.3g} {p}{unit}"
    return f"{x:.3g} {unit}"


def focus_ylim(ax, curves, refs=(), t_from: float = -math.inf, include_zero: bool = False, unit: str = "",
               pad: float = 0.25, min_ratio: float = 4.0, max_notes: int = 6, focus=None):
    """Scale ``ax`` to what is regulated, not to the largest spike.

    The y-limits cover every reference value (``refs``: arrays) and every curve's values at t >= t_from
    (``curves``: (label, t, y)), padded by ``pad`` of that range (and 0 if ``include_zero``). Each curve
    whose values anywhere leave these limits gets a note on the panel: its peak, the time of the peak,
    "off scale" (more than ``max_notes`` such notes: one line saying how many curves and how far).
    When the whole curves span less than ``min_ratio`` times these limits, nothing is hidden: the limits
    cover everything. ``focus``: the labels of the curves that set the scale (None: all); the others
    (e.g. unstable runs beside stable ones) get their notes whatever their span. Returns the limits.
    """
    vals = [np.asarray(r, float) for r in refs]
    for label, t, y in curves:
        if focus is not None and label not in focus:
            continue
        y = np.asarray(y, float)
        vals.append(y[np.asarray(t) >= t_from])
    vals = [v[np.isfinite(v)] for v in vals if v.size]
    vals = [v for v in vals if v.size]
    if not vals:
        return ax.get_ylim()
    lo = min(float(v.min()) for v in vals)
    hi = max(float(v.max()) for v in vals)
    if include_zero:
        lo, hi = min(lo, 0.0), max(hi, 0.0)
    span = max(hi - lo, 0.05 * max(abs(lo), abs(hi)), 1e-12)
    lim = (lo - pad * span, hi + pad * span)
    finite = [np.asarray(y, float) for _, _, y in curves] + vals
    every = np.concatenate([v[np.isfinite(v)] for v in finite])
    if every.size and (every.max() - every.min()) < min_ratio * (lim[1] - lim[0]):
        lo, hi = min(lim[0], float(every.min())), max(lim[1], float(every.max()))
        span = hi - lo
        lim = (lo - 0.05 * span, hi + 0.05 * span)
    ax.set_ylim(*lim)
    notes = []
    for label, t, y in curves:
        y = np.asarray(y, float)
        ok = np.isfinite(y)
        if not ok.any():
            continue
        t, y = np.asarray(t)[ok], y[ok]
        i_hi, i_lo = int(np.argmax(y)), int(np.argmin(y))
        for i, out in ((i_hi, y[i_hi] > lim[1]), (i_lo, y[i_lo] < lim[0])):
            if out:
                notes.append(f"{label}: peak {_eng(float(y[i]), unit)} at t = {float(t[i]):.3g} s (off scale)")
    if len(notes) > max_notes:      # many curves (a comparison): one summary line instead of a wall of text
        n_curves = len({n.rsplit(": peak", 1)[0] for n in notes})
        peaks = [float(y[np.isfinite(y)].max()) for _, _, y in curves if np.isfinite(np.asarray(y, float)).any()]
        lows = [float(y[np.isfinite(y)].min()) for _, _, y in curves if np.isfinite(np.asarray(y, float)).any()]
        parts = []
        if max(peaks) > lim[1]:
            parts.append(f"up to {_eng(max(peaks), unit)}")
        if min(lows) < lim[0]:
            parts.append(f"down to {_eng(min(lows), unit)}")
        notes = [f"{n_curves} curves leave the scale ({', '.join(parts)})"]
    if notes:
        ax.text(0.99, 0.97, "\n".join(notes), transform=ax.transAxes, ha="right", va="top", fontsize=6.5,
                bbox=dict(boxstyle="round", fc="white", ec="0.7", alpha=0.85))
    return lim


class _Figures:
    """The figures of one results directory, drawn one by one (:func:`make_figures`): the runs, their
    styles, the reference run's columns, the transient window and which runs set the panels' scale."""

    def __init__(self, meta: dict, runs: list):
        sc = meta["scenario"]
        first = PAPER_FIGURES.get(sc["name"])
        title = str(sc.get("description") or sc["name"])[:500]
        transient = float(meta.get("transient_used", sc.get("outputs", {}).get("transient", 0.5)))
        ref = runs[0]["cols"]
        t0 = float(ref["time"][0])
        after = ""
        if "mode" in ref and np.any(np.asarray(ref["mode"]) == 1.0):
            # the approach-and-push supervisor: the windows start at its switch to push (as the summary's)
            t0 = float(ref["time"][int(np.argmax(np.asarray(ref["mode"]) == 1.0))])
            after = " after the switch to push"
        t_ss = t0 + transient
        out: list[tuple[str, Any]] = []
        for r, st in zip(runs, _styles([r["spec"] for r in runs])):
            r["style_kw"] = st
        # runs that did not complete (unstable, diverged) or whose contact force swings after the transient
        # (standard deviation) by more than the force reference and 10 x the calmest run's do not set the scale
        # of a panel when others regulate: their extent is written on the panel (focus_ylim's notes)
        swing = {}
        for r in runs:
            c = r["cols"]
            y = np.asarray(c["lambda"], float)[np.asarray(c["time"]) >= t_ss]
            y = y[np.isfinite(y)]
            swing[r["spec"]["label"]] = float(np.std(y)) if y.size else math.inf
        calmest = min(swing.values()) if swing else math.inf
        lam_ref = max(float(np.max(np.abs(ref["lambda_d"]))), 1.0)
        calm = [r["spec"]["label"] for r in runs if r.get("status", "completed") == "completed"
                and not (swing[r["spec"]["label"]] > 10.0 * calmest and swing[r["spec"]["label"]] > lam_ref)]
        focus = set(calm) if 0 < len(calm) < len(runs) else None
        for r in runs:
            if focus is not None and r["spec"]["label"] not in focus:
                r["style_kw"] = dict(r["style_kw"], alpha=0.4, lw=0.8)     # drawn, but behind the regulated runs
        self.runs, self.ref, self.focus, self.t0, self.t_ss, self.after = runs, ref, focus, t0, t_ss, after
        self.sc, self.first, self.title, self.out = sc, first, title, out

    def done(self, fig, k, stem, caption):
        sc, first, title, out = self.sc, self.first, self.title, self.out
        head = f"Figure {first + k} ({sc['name']})" if first else sc["name"]
        fig.suptitle(f"{head}: {caption}\n{title}", fontsize=9)
        fig.tight_layout()
        out.append((f"fig{first + k}_{stem}" if first else f"fig_{stem}", fig))

    def lines(self, ax, col, k=1.0, t_from=None, ref_col=None, full_scale=False):
        runs, ref, focus = self.runs, self.ref, self.focus
        for r in runs:
            c = r["cols"]
            m = slice(None) if t_from is None else c["time"] >= t_from
            ax.plot(c["time"][m], k * c[col][m], label=r["spec"]["label"], **r["style_kw"])
        if ref_col:
            m = slice(None) if t_from is None else ref["time"] >= t_from
            ax.plot(ref["time"][m], k * ref[ref_col][m], "k--", lw=1, label="reference")
        if focus is not None and not full_scale:
            m = [slice(None) if t_from is None else r["cols"]["time"] >= t_from for r in runs]
            refs = [k * ref[ref_col]] if ref_col else []
            focus_ylim(ax, [(r["spec"]["label"], r["cols"]["time"][mm], k * r["cols"][col][mm]) for r, mm in zip(runs, m)],
                       refs=refs, focus=focus)

    def q_v(self, plt) -> None:
        """Fig 1/6: q and v over the whole run."""
        runs, ref, focus, t0, t_ss, after = self.runs, self.ref, self.focus, self.t0, self.t_ss, self.after
        lines, done = self.lines, self.done
        # Fig 1/6: q and v over the whole run
        fig, axes = plt.subplots(2, 3, figsize=(11, 5.5), sharex=True)
        for ax, (c, lab, k) in zip(axes[0], _PLANAR_Q):
            lines(ax, c, k, ref_col=c.replace("q.", "q_d."))
            ax.set_ylabel(lab)
        for ax, (c, lab, k) in zip(axes[1], _PLANAR_V):
            lines(ax, c, k)
            ax.set_ylabel(lab)
            ax.set_xlabel("time [s]")
        axes[0][0].legend(fontsize=8)
        done(fig, 0, "q_v", "generalized coordinates q and body velocities v")


    def u(self, plt) -> None:
        """Fig 2/7: the inputs, whole run and after the transient."""
        runs, ref, focus, t0, t_ss, after = self.runs, self.ref, self.focus, self.t0, self.t_ss, self.after
        lines, done = self.lines, self.done
        # Fig 2/7: inputs; top row full scale, bottom row after the transient (the steady state)
        fig, axes = plt.subplots(2, 3, figsize=(11, 5.5))
        for j, (c, lab, k) in enumerate(_PLANAR_U):
            lines(axes[0][j], c, k, full_scale=True)
            axes[0][j].set_ylabel(lab)
            axes[0][j].set_title("whole run, full scale", fontsize=8)
            lines(axes[1][j], c, k, t_from=t_ss)
            axes[1][j].set_ylabel(lab)
            axes[1][j].set_title(f"after the transient (t >= {t_ss:.3g} s)", fontsize=8)
            axes[1][j].set_xlabel("time [s]")
        axes[0][0].legend(fontsize=8)
        done(fig, 1, "u", "control inputs u")


    def lam(self, plt) -> None:
        """Fig 3/8: the contact force."""
        runs, ref, focus, t0, t_ss, after = self.runs, self.ref, self.focus, self.t0, self.t_ss, self.after
        lines, done = self.lines, self.done
        # Fig 3/8: contact force. (a) whole run at the scale of the regulation, (b) first 20 ms: the impact
        # transient of the sliding PD, (c) first second at full scale (the paper's window, with the PD spike)
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), gridspec_kw=dict(width_ratios=(2.2, 1, 1)))
        lam_curves = [(r["spec"]["label"], r["cols"]["time"], r["cols"]["lambda"]) for r in runs]
        for ax, (window, name) in zip(axes, ((None, "whole run, scale of the regulation"),
                                             (0.02, "first 20 ms" + after), (1.0, "first second" + after + ", full scale"))):
            for r in runs:
                c = r["cols"]
                m = slice(None) if window is None else (c["time"] >= t0) & (c["time"] <= t0 + window)
                ax.plot(c["time"][m], c["lambda"][m], label=r["spec"]["label"], **r["style_kw"])
            m = slice(None) if window is None else (ref["time"] >= t0) & (ref["time"] <= t0 + window)
            ax.plot(ref["time"][m], ref["lambda_d"][m], "k--", lw=1, label=r"$\lambda_d$")
            ax.set_xlabel("time [s]")
            ax.set_title(name, fontsize=9)
        axes[0].set_ylabel(r"contact force $\lambda$ [N]")
        focus_ylim(axes[0], lam_curves, refs=[ref["lambda_d"]], t_from=t_ss, include_zero=True, unit="N", focus=focus)
        early = [(lab, t[(t >= t0) & (t <= t0 + 0.02)], y[(t >= t0) & (t <= t0 + 0.02)]) for lab, t, y in lam_curves]
        lam_max = float(np.max(np.abs(ref["lambda_d"])))
        focus_ylim(axes[1], early, refs=[ref["lambda_d"], [-0.3 * lam_max, 1.3 * lam_max]], t_from=math.inf,
                   include_zero=True, unit="N", pad=0.1)
        axes[0].legend(fontsize=8, loc="lower right")
        done(fig, 2, "lambda", r"contact force magnitude $\lambda$")


    def errors(self, plt) -> None:
        """Fig 4/9: the errors."""
        runs, ref, focus, t0, t_ss, after = self.runs, self.ref, self.focus, self.t0, self.t_ss, self.after
        lines, done = self.lines, self.done
        # Fig 4/9: errors; top row whole run (force error at the scale of lambda_d), bottom row after the transient
        fig, axes = plt.subplots(2, 4, figsize=(13, 5.5))
        for row, t_from in ((0, None), (1, t_ss)):
            for ax, (c, lab, k) in zip(axes[row], _PLANAR_Q):
                for r in runs:
                    cc = r["cols"]
                    m = slice(None) if t_from is None else cc["time"] >= t_from
                    ax.plot(cc["time"][m], k * (cc[c] - cc[c.replace("q.", "q_d.")])[m], label=r["spec"]["label"],
                            **r["style_kw"])
                ax.set_ylabel("error " + lab)
                if focus is not None:
                    shown = [(r, slice(None) if t_from is None else r["cols"]["time"] >= t_from) for r in runs]
                    focus_ylim(ax, [(r["spec"]["label"], r["cols"]["time"][m],
                                     k * (r["cols"][c] - r["cols"][c.replace("q.", "q_d.")])[m]) for r, m in shown],
                               include_zero=True, focus=focus)
            ax = axes[row][3]
            for r in runs:
                cc = r["cols"]
                m = slice(None) if t_from is None else cc["time"] >= t_from
                ax.plot(cc["time"][m], (cc["lambda"] - cc["lambda_d"])[m], label=r["spec"]["label"], **r["style_kw"])
            ax.set_ylabel(r"error $\tilde\lambda$ [N]")
            for ax in axes[row]:
                ax.set_title("whole run" if t_from is None else f"after the transient (t >= {t_ss:.3g} s)", fontsize=8)
                if row:
                    ax.set_xlabel("time [s]")
        err_curves = [(r["spec"]["label"], r["cols"]["time"], r["cols"]["lambda"] - r["cols"]["lambda_d"]) for r in runs]
        focus_ylim(axes[0][3], err_curves, refs=[-ref["lambda_d"]], t_from=t_ss, include_zero=True, unit="N", focus=focus)
        if focus is not None:
            focus_ylim(axes[1][3], [(lab, t[t >= t_ss], y[t >= t_ss]) for lab, t, y in err_curves], include_zero=True,
                       unit="N", focus=focus)
        axes[0][0].legend(fontsize=8)
        done(fig, 3, "errors", r"errors $\tilde q = q - q_d$, $\tilde\lambda = \lambda - \lambda_d$")


    def manifolds(self, plt) -> None:
        """Fig 5/10: S_qp and S_qF of the sliding PD."""
        runs, ref, focus, t0, t_ss, after = self.runs, self.ref, self.focus, self.t0, self.t_ss, self.after
        lines, done = self.lines, self.done
        # Fig 5/10: S_qp and S_qF of the sliding PD
        with_s = [r for r in runs if "S_qF" in r["cols"] and "S_qp.x" in r["cols"]]   # optional outputs
        sl = [r for r in with_s if r["spec"]["controller"] == "sliding_pd"] or with_s
        if not sl:
            return
        fig, axes = plt.subplots(1, 2, figsize=(11, 3.6))
        for r in sl:
            for c, lab in (("S_qp.x", "x"), ("S_qp.z", "z"), ("S_qp.theta", "theta")):
                axes[0].plot(r["cols"]["time"], r["cols"][c], label=f"S_qp.{lab} ({r['spec']['label']})")
            axes[1].plot(r["cols"]["time"], r["cols"]["S_qF"], label=f"S_qF ({r['spec']['label']})", **r["style_kw"])
        axes[0].set_ylabel("S_qp [m/s, rad/s]")
        axes[1].set_ylabel("S_qF [N s]")
        for ax in axes:
            ax.set_xlabel("time [s]")
            ax.legend(fontsize=8)
        done(fig, 4, "S", "extended position and force manifolds S_qp, S_qF")


def make_figures(meta: dict, runs: list) -> list:
    """The five figures of one results directory: [(file stem, figure)], not yet saved."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f = _Figures(meta, runs)
    for draw in (f.q_v, f.u, f.lam, f.errors, f.manifolds):
        draw(plt)
    return f.out


def plot_results(results_dir: Path) -> list[Path]:
    """Draw the five figures of a results directory into it, each written atomically; returns the files
    written. ResultsReadError when its files are damaged (a missing column, a label that is not valid
    mathtext)."""
    from .core.textfile import clip
    from .results import save_figure_atomic
    results_dir = Path(results_dir)
    meta, runs = load_results(results_dir)
    try:        # each run's status (summary.json), so that unstable runs do not set the panels' scale
        statuses = json.loads((results_dir / "summary.json").read_text())
        for r in runs:
            st = statuses.get(r["spec"]["name"], {}).get("status")
            if isinstance(st, str):
                r["status"] = st
    except (OSError, ValueError, AttributeError):
        pass
    written = []
    try:
        for stem, fig in make_figures(meta, runs):
            p = results_dir / f"{stem}.png"
            save_figure_atomic(fig, p)
            written.append(p)
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise ResultsReadError(f"damaged results: {clip(type(exc).__name__ + ': ' + str(exc))}") from None
    return written


# ------------------------------------------------------------------------------------------------
# subcontact compare: overlay runs of several results directories

def _run_labels(metas: list[dict], dirs: list[Path]) -> list[str]:
    """One label per results directory from its metadata: the scenario name, then the --set overrides;
    the directory's name where two labels would be the same."""
    labels = []
    for meta in metas:
        sc = meta["scenario"]
        ov = sc.get("overrides") or []
        labels.append(sc["name"] + (f" [{', '.join(ov)}]" if ov else ""))
    if len(set(labels)) < len(labels):
        labels = [f"{lab} ({d.name})" for lab, d in zip(labels, dirs)]
    return labels


#: most lines one compare figure draws (a sweep of hundreds of runs is a table's job, not an overlay's)
COMPARE_MAX_LINES = 40


def _short_key(key: str) -> str:
    for prefix in ("experiment.", "vehicle.overrides."):
        if key.startswith(prefix):
            return key[len(prefix):]
    return key


def _sweep_units(state: dict) -> dict:
    """The units of a sweep's recorded columns: sweep.json's ``units``, or (a sweep.json without them)
    the units our built FMUs declare for their outputs in their modelDescriptions."""
    units = state.get("units")
    if isinstance(units, dict):
        return {str(k): str(v) for k, v in units.items()}
    from .build import FMUS
    from .cosim.system import InvalidSystem, model_info
    from .fmustore import default_fmu_dir
    out: dict = {"time": "s"}
    for d in FMUS:
        path = default_fmu_dir() / f"{d.model}.fmu"
        if not path.is_file():
            continue
        try:
            info = model_info(path)
        except InvalidSystem:
            continue
        for v in info.md.modelVariables:
            if v.causality == "output":
                out.setdefault(v.name, info.unit_of(v.name) or "")
    return out


def load_sweep_series(d: Path):
    """The runs of a sweep's output directory (``subcontact sweep`` with ``[outputs] timeseries = true``)
    as compare entries: [(metadata-like dict, [{"spec", "cols"}])], one per row with a time series,
    labelled by the row's varied values. Every series is on the sweep's shared time grid."""
    import pandas as pd
    d = Path(d)
    try:
        state = json.loads((d / "sweep.json").read_text())
        table = pd.read_parquet(d / "table.parquet")
    except (OSError, ValueError) as exc:
        raise ValueError(f"{d}: cannot read the sweep's table: {exc}") from None
    ts = d / "timeseries"
    if not ts.is_dir():
        raise ValueError(f"{d}: a sweep without time series; run it with [outputs] timeseries = true "
                         f"(docs/sweeps.md) to compare its runs")
    varied = [k for k in state.get("varied", []) if k in table.columns]
    run_names = list(dict.fromkeys(table["run"]))
    styles = ("-", "--", ":", "-.")
    entries = []
    for point, g in table.sort_values(["point", "run"]).groupby("point", sort=True):
        row0 = g.iloc[0]
        vals = ", ".join(f"{_short_key(k)}={row0[k]:.4g}" if isinstance(row0[k], float) else f"{_short_key(k)}={row0[k]}"
                         for k in varied)
        rs = []
        for row in g.to_dict("records"):
            f = ts / f"{row['hash']}.parquet"
            if not f.is_file():
                continue
            df = pd.read_parquet(f)
            status = "" if row.get("status") == "completed" else f" ({row.get('status')})"
            spec = {"name": row["run"], "label": f"{row['run']}{status}", "controller": "",
                    "style": styles[run_names.index(row["run"]) % len(styles)],
                    "diverged": row.get("status") in ("diverged", "failed", "unstable")}
            rs.append({"spec": spec, "cols": {c: df[c].to_numpy() for c in df.columns}})
        if rs:
            meta = {"scenario": {"name": f"{state.get('name', d.name)}: {vals}", "overrides": []},
                    "transient_used": float(state.get("transient", 0.0)), "units": _sweep_units(state)}
            entries.append((meta, rs))
    if not entries:
        raise ValueError(f"{d}: no time series in {ts}")
    return entries


def compare_figure(dirs, signals=("lambda", "q.z"), runs=None):
    """A figure with one panel per signal, one line per (results directory, run).

    ``dirs``: results directories of ``subcontact run`` and/or output directories of ``subcontact
    sweep`` with time series (one line per row, labelled by its varied values; a sweep's series share
    its time grid, docs/sweeps.md). ``signals``: column names of the results (e.g. ``lambda``,
    ``q.z``, ``u.Z``; angles in degrees); ``runs``: run names to keep (default all). Returns (figure,
    {panel signal: [line labels]}). Raises ValueError naming the directory or signal that is wrong.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dirs = [Path(d) for d in dirs]
    loaded, where = [], []
    for d in dirs:
        if (d / "sweep.json").is_file():
            for e in load_sweep_series(d):
                loaded.append(e)
                where.append(d)
            continue
        if not (d / "metadata.json").is_file():
            raise ValueError(f"{d}: not a results directory (no metadata.json) nor a sweep's (no sweep.json)")
        try:
            loaded.append(load_results(d))
        except (OSError, ValueError, KeyError) as exc:
            raise ValueError(f"{d}: cannot read the results: {exc}") from None
        where.append(d)
    units: dict = {}                     # each column's unit, as the FMUs that recorded it declare it
    for m, _ in loaded:
        units.update({k: v for k, v in m.get("units", {}).items() if v})
    for s in signals:
        for d, (_, rs) in zip(where, loaded):
            for r in rs:
                if s not in r["cols"]:
                    raise ValueError(f"--signals {s!r}: no such column in {d}/{r['spec']['name']}; "
                                     f"columns: {', '.join(list(r['cols'])[1:])}")
    if runs and not any(r["spec"]["name"] in runs for _, rs in loaded for r in rs):
        raise ValueError(f"--runs {','.join(runs)}: no such run in the results directories; runs: "
                         f"{', '.join(sorted({r['spec']['name'] for _, rs in loaded for r in rs}))}")
    n_lines = sum(1 for _, rs in loaded for r in rs if not runs or r["spec"]["name"] in runs)
    if n_lines > COMPARE_MAX_LINES:
        raise ValueError(f"{n_lines} lines to overlay, more than {COMPARE_MAX_LINES}: select runs with --runs "
                         f"or compare fewer directories (a large sweep is read from its table)")
    labels = _run_labels([m for m, _ in loaded], where)
    fig, axes = plt.subplots(len(signals), 1, figsize=(9, 2.6 * len(signals) + 0.6), sharex=True, squeeze=False)
    drawn = {s: [] for s in signals}
    t_ss = max(float(r["cols"]["time"][0]) + float(m.get("transient_used", 0.0)) for m, rs in loaded for r in rs[:1])
    for ax, s in zip(axes[:, 0], signals):
        unit = units.get(s, "")
        k = _DEG if unit.startswith("rad") else 1.0
        unit = unit.replace("rad", "deg") if k != 1.0 else unit
        curves = []
        for j, (lab, (_, rs)) in enumerate(zip(labels, loaded)):
            for r in rs:
                if runs and r["spec"]["name"] not in runs:
                    continue
                name = f"{lab} / {r['spec']['label']}"
                ls = _style(r["spec"]).get("ls", "-")
                color = plt.get_cmap("tab20")(j % 20) if len(loaded) > 10 else f"C{j % 10}"
                ax.plot(r["cols"]["time"], k * r["cols"][s], ls=ls, color=color, label=name)
                drawn[s].append(name)
                if not r["spec"].get("diverged"):   # a diverged run's km and MN do not set the scale
                    curves.append((name, r["cols"]["time"], k * r["cols"][s]))
        # scaled to the values after the transient; the peaks outside are written on the panel
        focus_ylim(ax, curves, t_from=t_ss, unit=unit, pad=0.15)
        ax.set_ylabel(f"{s} [{unit}]" if unit else s)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("time [s]")
    n_dirs = len(dict.fromkeys(where))
    fig.suptitle(f"{sum(len(v) for v in drawn.values()) // max(1, len(signals))} runs from {n_dirs} "
                 f"director{'y' if n_dirs == 1 else 'ies'}", fontsize=9)
    fig.tight_layout()
    return fig, drawn
