"""Figures of a sweep's table (the ``[[plots]]`` of a sweep file, docs/sweeps.md).

* ``line``: a metric (y) against one varied key (x), one line per run (or per ``by`` column); with
  ``bound = true`` the sampled force-loop bound h_max (column ``h_bound``) is drawn as a vertical line.
* ``heatmap``: a metric (z) over two grid keys (x, y), the median where several rows share a cell.
* ``ecdf`` / ``histogram``: the distribution of a metric over the Monte Carlo samples, per run, with an
  optional threshold line and the fraction below it.
* ``sensitivity``: Spearman rank correlation of a metric with each varied key, per run: which parameters
  matter (|rho| near 1) and which do not (near 0).

Rows that did not complete are left out of the metric plots and counted in the title; diverged runs of a
``line`` plot are marked with crosses at the top of the axes.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

__all__ = ["draw_plots", "figure", "mathtext_problem"]


def _label(key: str) -> str:
    return key


def _groups(df, by):
    if by and by in df.columns:
        return list(df.groupby(by, sort=False))
    return [("", df)]


def figure(sweep, df, p):
    """The matplotlib figure of one [[plots]] entry (not saved)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = df[df["status"] == "completed"]
    n_bad = int((df["status"] != "completed").sum())
    fig, ax = plt.subplots(figsize=(7, 4.2))
    metric = p.column
    if metric not in df.columns:
        # e.g. a tracking metric of a system without the plant and reference roles: say so, draw nothing
        ax.text(0.5, 0.5, f"{metric}: no row of the table has this column", ha="center", va="center",
                transform=ax.transAxes)
        ax.set_axis_off()
        ax.set_title(p.title or f"{sweep.name}: {p.kind} of {metric}", fontsize=9)
        return fig
    {"line": _line, "heatmap": _heatmap, "ecdf": _distribution, "histogram": _distribution,
     "sensitivity": _sensitivity}[p.kind](fig, ax, sweep, df, ok, p, metric)
    title = p.title or f"{sweep.name}: {p.kind} of {metric}"
    if n_bad:
        title += f"\n({n_bad} of {len(df)} rows did not complete"
        title += ": marked x)" if p.kind == "line" else ": left out)"
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def _line(fig, ax, sweep, df, ok, p, metric):
    """A metric against one varied key, one line per group; rows that did not complete as crosses."""
    for j, (name, g) in enumerate(_groups(df, p.by)):
        g = g.sort_values(p.x)
        good = g[g["status"] == "completed"]
        ax.plot(good[p.x], good[metric], "o-", ms=3.5, color=f"C{j}", label=str(name) or metric)
        bad = g[g["status"] != "completed"]
        if len(bad):   # no metric to draw: a cross at the top of the axes, at its x
            ax.plot(bad[p.x], np.full(len(bad), 0.96 - 0.04 * j), "x", ms=8, mew=2, color=f"C{j}",
                    transform=ax.get_xaxis_transform(), clip_on=False,
                    label=f"{name}: " + ", ".join(f"{n} {k}" for k, n in bad["status"].value_counts().items()))
    if p.bound and "h_bound" in df.columns:
        hb = df["h_bound"].dropna()
        if len(hb):
            b = float(hb.median())
            ax.axvline(b, color="k", ls="--", lw=1.2, label=f"force-loop bound h_max = {b:.3g} s")
    ax.set_xlabel(_label(p.x))
    ax.set_ylabel(metric)
    if p.logx:
        ax.set_xscale("log")
    if p.logy:
        ax.set_yscale("log")
    if math.isfinite(p.threshold):
        ax.axhline(p.threshold, color="0.4", ls="-.", lw=1, label=f"threshold {p.threshold:g}")
    ax.grid(alpha=0.3, which="both")
    if ax.get_legend_handles_labels()[0]:     # nothing to label when no row has a finite value
        ax.legend(fontsize=7)


def _heatmap(fig, ax, sweep, df, ok, p, metric):
    """A metric over two grid keys, the median where several rows share a cell."""
    pv = ok.pivot_table(index=p.y, columns=p.x, values=p.z, aggfunc="median")
    im = ax.imshow(pv.values, origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(len(pv.columns)), [f"{v:.3g}" for v in pv.columns], fontsize=7)
    ax.set_yticks(range(len(pv.index)), [f"{v:.3g}" for v in pv.index], fontsize=7)
    vals = pv.values.astype(float)
    fin = vals[np.isfinite(vals)]
    mid = 0.5 * (fin.min() + fin.max()) if fin.size else 0.0
    for i in range(pv.shape[0]):
        for j in range(pv.shape[1]):
            v = vals[i, j]
            text = (f"{v:.4g}" if np.isfinite(v) else
                    "not reached" if v == np.inf else "n/a" if np.isnan(v) else f"{v}")
            ax.text(j, i, text, ha="center", va="center", fontsize=7,
                    color="w" if np.isfinite(v) and v < mid else "k")
    fig.colorbar(im, ax=ax, label=p.z)
    ax.set_xlabel(p.x)
    ax.set_ylabel(p.y)


def _distribution(fig, ax, sweep, df, ok, p, metric):
    """The ECDF or histogram of a metric over the completed rows, per group."""
    for j, (name, g) in enumerate(_groups(ok, p.by)):
        v = np.sort(g[metric].to_numpy(dtype=float))
        v = v[np.isfinite(v)]
        if not len(v):
            continue
        lab = str(name) or metric
        if math.isfinite(p.threshold):
            lab += f": {100 * np.mean(v < p.threshold):.1f} % below {p.threshold:g}"
        if p.kind == "ecdf":
            ax.step(v, np.arange(1, len(v) + 1) / len(v), where="post", color=f"C{j}", label=lab)
            ax.set_ylabel("fraction of runs")
        else:
            bins = np.geomspace(v[v > 0].min(), v.max(), 30) if p.logx and (v > 0).any() else 30
            ax.hist(v, bins=bins, alpha=0.6, color=f"C{j}", label=lab)
            ax.set_ylabel("runs")
    if math.isfinite(p.threshold):
        ax.axvline(p.threshold, color="k", ls="--", lw=1)
    if p.logx:
        ax.set_xscale("log")
    ax.set_xlabel(metric)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:     # nothing to label when no row has a finite value
        ax.legend(fontsize=7)


def _sensitivity(fig, ax, sweep, df, ok, p, metric):
    """Spearman rank correlation of a metric with each varied key, per group."""
    from scipy.stats import spearmanr
    keys = [k for k in sweep.varied if k in df.columns]
    groups = _groups(ok, p.by)
    w = 0.8 / max(len(groups), 1)
    for j, (name, g) in enumerate(groups):
        rho = []
        for k in keys:
            x, y = g[k].to_numpy(float), g[metric].to_numpy(float)
            m = np.isfinite(x) & np.isfinite(y)
            r = spearmanr(x[m], y[m]).statistic if m.sum() > 2 and np.ptp(x[m]) > 0 and np.ptp(y[m]) > 0 else np.nan
            rho.append(r)
        ax.barh(np.arange(len(keys)) + j * w, rho, height=w, color=f"C{j}", label=str(name) or metric)
    ax.set_yticks(np.arange(len(keys)) + 0.4 - w / 2, [k.replace("vehicle.overrides.", "") for k in keys],
                  fontsize=7)
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlim(-1, 1)
    ax.set_xlabel(f"Spearman rank correlation with {metric}")
    ax.grid(alpha=0.3, axis="x")
    if ax.get_legend_handles_labels()[0]:     # nothing to label when no row has a finite value
        ax.legend(fontsize=7)


def mathtext_problem(text: str) -> str | None:
    """Why matplotlib cannot lay out ``text`` as a title (its $...$ mathtext), or None."""
    if "$" not in text:
        return None
    from matplotlib import cbook
    if not cbook.is_math_text(text):
        return None
    from matplotlib.font_manager import FontProperties
    from matplotlib.mathtext import MathTextParser
    try:
        MathTextParser("path").parse(text, 72, FontProperties())
    except ValueError as exc:
        return " ".join(str(exc).split())[:300]
    return None


def draw_plots(sweep, df, out: Path) -> list[Path]:
    """Draw the sweep's [[plots]] of its table into ``out`` (plot<i>_<kind>_<metric>.png)."""
    from ..results import save_figure_atomic
    written = []
    for i, p in enumerate(sweep.plots):
        metric = p.column.replace(".", "_")
        name = f"plot{i + 1}_{p.kind}_{metric}.png"
        fig = figure(sweep, df, p)
        save_figure_atomic(fig, Path(out) / name)
        written.append(Path(out) / name)
    return written
