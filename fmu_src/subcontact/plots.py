"""Figures of a results directory, in the layout of the paper's Figures 1-5 (set-point) / 6-10 (tracking).

Line convention of the paper: continuous line sliding PD, dotted line PD, dashed line the reference.
Angles are shown in degrees (labelled); everything else in SI units.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

__all__ = ["plot_results", "load_results"]

_PLANAR_Q = (("q.x", "x [m]", 1.0), ("q.z", "z [m]", 1.0), ("q.theta", "theta [deg]", 180 / math.pi))
_PLANAR_V = (("v.u", "surge velocity u [m/s]", 1.0), ("v.w", "heave velocity w [m/s]", 1.0),
             ("v.q", "pitch rate q [deg/s]", 180 / math.pi))
_PLANAR_U = (("u.X", "thrust X [N]", 1.0), ("u.Z", "thrust Z [N]", 1.0), ("u.M", "pitch moment M [N m]", 1.0))


def load_results(results_dir: Path):
    results_dir = Path(results_dir)
    meta = json.loads((results_dir / "metadata.json").read_text())
    runs = []
    for r in meta["scenario"]["runs"]:
        path = results_dir / f"{r['name']}.csv"
        with open(path) as fh:
            header = fh.readline().strip().split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        runs.append({"spec": r, "cols": {c: data[:, i] for i, c in enumerate(header)}})
    return meta, runs


def _style(spec):
    ours = {"sliding_pd": dict(ls="-", color="C0"), "pd": dict(ls=":", color="C3", lw=1.8)}
    return ours.get(spec["controller"]) or dict(ls=spec.get("style") or "--")   # a user's controller


def plot_results(results_dir: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results_dir = Path(results_dir)
    meta, runs = load_results(results_dir)
    sc = meta["scenario"]
    tracking = any(p["kind"] != "constant" for ch, p in sc["reference"].items() if ch != "lambda")
    first = 6 if tracking else 1
    title = sc.get("description") or sc["name"]
    written = []

    def save(fig, n, stem):
        fig.suptitle(f"Figure {n} ({sc['name']}): {title}", fontsize=9)
        fig.tight_layout()
        p = results_dir / f"fig{n}_{stem}.png"
        fig.savefig(p, dpi=150)
        plt.close(fig)
        written.append(p)

    ref = runs[0]["cols"]

    # Fig 1/6: q and v
    fig, axes = plt.subplots(2, 3, figsize=(11, 5.5), sharex=True)
    for ax, (c, lab, k) in zip(axes[0], _PLANAR_Q):
        for r in runs:
            ax.plot(r["cols"]["time"], k * r["cols"][c], label=r["spec"]["label"], **_style(r["spec"]))
        ax.plot(ref["time"], k * ref[c.replace("q.", "q_d.")], "k--", lw=1, label="reference")
        ax.set_ylabel(lab)
    for ax, (c, lab, k) in zip(axes[1], _PLANAR_V):
        for r in runs:
            ax.plot(r["cols"]["time"], k * r["cols"][c], label=r["spec"]["label"], **_style(r["spec"]))
        ax.set_ylabel(lab)
        ax.set_xlabel("time [s]")
    axes[0][0].legend(fontsize=8)
    save(fig, first, "q_v")

    # Fig 2/7: inputs
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.2))
    for ax, (c, lab, k) in zip(axes, _PLANAR_U):
        for r in runs:
            ax.plot(r["cols"]["time"], k * r["cols"][c], label=r["spec"]["label"], **_style(r["spec"]))
        ax.set_ylabel(lab)
        ax.set_xlabel("time [s]")
    axes[0].legend(fontsize=8)
    save(fig, first + 1, "u")

    # Fig 3/8: lambda over the first second (as the paper shows it) and a zoom on the first 20 ms
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6))
    for ax, window in zip(axes, (1.0, 0.02)):
        for r in runs:
            t = r["cols"]["time"]
            m = slice(None) if window is None else t <= t[0] + window
            ax.plot(t[m], r["cols"]["lambda"][m], label=r["spec"]["label"], **_style(r["spec"]))
        t = ref["time"]
        m = slice(None) if window is None else t <= t[0] + window
        ax.plot(t[m], ref["lambda_d"][m], "k--", lw=1, label=r"$\lambda_d$")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(r"contact force $\lambda$ [N]")
        ax.set_title("first second" if window == 1.0 else "first 20 ms", fontsize=9)
    lam_d = np.abs(ref["lambda_d"]).max()
    if lam_d > 0:
        axes[1].set_ylim(-0.5 * lam_d, 2.0 * lam_d)
    axes[0].legend(fontsize=8)
    save(fig, first + 2, "lambda")

    # Fig 4/9: errors
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.2))
    for ax, (c, lab, k) in zip(axes, _PLANAR_Q):
        for r in runs:
            e = r["cols"][c] - r["cols"][c.replace("q.", "q_d.")]
            ax.plot(r["cols"]["time"], k * e, label=r["spec"]["label"], **_style(r["spec"]))
        ax.set_ylabel("error " + lab)
        ax.set_xlabel("time [s]")
    for r in runs:
        axes[3].plot(r["cols"]["time"], r["cols"]["lambda"] - r["cols"]["lambda_d"], label=r["spec"]["label"],
                     **_style(r["spec"]))
    axes[3].set_ylabel("lambda error [N]")
    axes[3].set_xlabel("time [s]")
    if lam_d > 0:
        axes[3].set_ylim(-1.5 * lam_d, 1.5 * lam_d)
    axes[0].legend(fontsize=8)
    save(fig, first + 3, "errors")

    # Fig 5/10: S_qp and S_qF of the sliding PD
    with_s = [r for r in runs if "S_qF" in r["cols"] and "S_qp.x" in r["cols"]]   # optional outputs
    sl = [r for r in with_s if r["spec"]["controller"] == "sliding_pd"] or with_s
    if not sl:
        return written
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.4))
    for r in sl:
        for c, lab in (("S_qp.x", "x"), ("S_qp.z", "z"), ("S_qp.theta", "theta")):
            axes[0].plot(r["cols"]["time"], r["cols"][c], label=f"S_qp.{lab} ({r['spec']['label']})")
        axes[1].plot(r["cols"]["time"], r["cols"]["S_qF"], label=f"S_qF ({r['spec']['label']})", **_style(r["spec"]))
    axes[0].set_ylabel("S_qp [m/s, rad/s]")
    axes[1].set_ylabel("S_qF [N s]")
    for ax in axes:
        ax.set_xlabel("time [s]")
        ax.legend(fontsize=8)
    save(fig, first + 4, "S")
    return written
