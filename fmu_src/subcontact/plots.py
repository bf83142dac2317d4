"""Figures of a results directory, in the layout of the paper's Figures 1-5 (set-point) / 6-10 (tracking).

Line convention of the paper: continuous line sliding PD, dotted line PD, dashed line the reference.
Angles are shown in degrees (labelled); everything else in SI units.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

__all__ = ["plot_results", "load_results", "ResultsReadError"]


class ResultsReadError(ValueError):
    """A results directory's metadata.json or CSV cannot be read as ours: the message says which and why."""


#: metadata.json is a few tens of kB; a CSV of 4 GiB is the scenario limit but plotting reads it whole
_META_LIMIT = 64 << 20

_PLANAR_Q = (("q.x", "x [m]", 1.0), ("q.z", "z [m]", 1.0), ("q.theta", "theta [deg]", 180 / math.pi))
_PLANAR_V = (("v.u", "surge velocity u [m/s]", 1.0), ("v.w", "heave velocity w [m/s]", 1.0),
             ("v.q", "pitch rate q [deg/s]", 180 / math.pi))
_PLANAR_U = (("u.X", "thrust X [N]", 1.0), ("u.Z", "thrust Z [N]", 1.0), ("u.M", "pitch moment M [N m]", 1.0))


def load_results(results_dir: Path):
    """(metadata, runs) of a results directory; ResultsReadError when a file is damaged."""
    from .core.textfile import InputFileError, clip, read_bounded
    results_dir = Path(results_dir)
    try:
        meta = json.loads(read_bounded(results_dir / "metadata.json", _META_LIMIT))
        specs = meta["scenario"]["runs"]
        if not isinstance(specs, list) or not specs:
            raise TypeError("scenario.runs is not a list of runs")
        sc = meta["scenario"]
        if not isinstance(sc.get("reference"), dict) or not isinstance(sc.get("name"), str):
            raise TypeError("scenario.reference or scenario.name is missing")
    except InputFileError as exc:
        raise ResultsReadError(f"metadata.json {exc}") from None
    except (ValueError, KeyError, TypeError, AttributeError, RecursionError) as exc:
        raise ResultsReadError(f"metadata.json is damaged: {clip(type(exc).__name__ + ': ' + str(exc))}") from None
    runs = []
    for r in specs:
        try:
            name = r["name"]
            if not isinstance(name, str) or "/" in name or name.startswith("."):
                raise TypeError(f"bad run name {clip(repr(name), 60)}")
            for k in ("controller", "label"):
                if not isinstance(r.get(k), str):
                    raise TypeError(f"run {name}: '{k}' is not a string")
            path = results_dir / f"{name}.csv"
            with open(path) as fh:
                header = fh.readline(1 << 16).strip().split(",")
            data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
            if data.shape[1] != len(header):
                raise ValueError(f"{path.name}: {data.shape[1]} columns but {len(header)} names in the header")
        except (ValueError, KeyError, TypeError, IndexError, UnicodeDecodeError) as exc:
            raise ResultsReadError(f"{clip(type(exc).__name__ + ': ' + str(exc))}") from None
        except OSError as exc:
            raise ResultsReadError(f"{exc.filename or ''}: {exc.strerror or exc}") from None
        runs.append({"spec": r, "cols": {c: data[:, i] for i, c in enumerate(header)}})
    return meta, runs


def _style(spec):
    return {"sliding_pd": dict(ls="-", color="C0"), "pd": dict(ls=":", color="C3", lw=1.8)}[spec["controller"]]


def plot_results(results_dir: Path) -> list[Path]:
    """Draw the figures of a results directory (each written atomically); ResultsReadError when its files
    are damaged (a missing column, a controller we do not know)."""
    try:
        return _plot_results(results_dir)
    except (KeyError, IndexError, TypeError) as exc:
        from .core.textfile import clip
        raise ResultsReadError(f"damaged results: {clip(type(exc).__name__ + ': ' + str(exc))}") from None


def _plot_results(results_dir: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results_dir = Path(results_dir)
    meta, runs = load_results(results_dir)
    sc = meta["scenario"]
    tracking = any(p["kind"] != "constant" for ch, p in sc["reference"].items() if ch != "lambda")
    first = 6 if tracking else 1
    title = str(sc.get("description") or sc["name"])[:500]
    written = []

    def save(fig, n, stem):
        from .results import atomic_write
        fig.suptitle(f"Figure {n} ({sc['name']}): {title}", fontsize=9)
        p = results_dir / f"fig{n}_{stem}.png"
        try:
            fig.tight_layout()
            atomic_write(p, lambda fh: fig.savefig(fh, dpi=150, format="png"), mode="wb")
        except (ValueError, KeyError, TypeError) as exc:   # e.g. a label that is not valid mathtext
            raise ResultsReadError(f"cannot draw {p.name}: {type(exc).__name__}: {exc}") from None
        finally:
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
    sl = [r for r in runs if r["spec"]["controller"] == "sliding_pd"] or runs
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
