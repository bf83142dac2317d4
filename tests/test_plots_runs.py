"""Figures of a scenario with several runs of one controller (realistic_setpoint: paper and retuned gains):
each run its own style, and the stable runs' result at a visible scale beside unstable kN swings (their
extent written on the panel). And the run summary's thruster metrics, from the sweep's metric functions."""

from __future__ import annotations

import math

import numpy as np

from subcontact.plots import make_figures
from subcontact.runner import thruster_summary

Q = ("x", "y", "z", "phi", "theta", "psi")
V = ("u", "v", "w", "p", "q", "r")
U = ("X", "Y", "Z", "K", "M", "N")


def _run(name, controller, label, stable, t):
    rng = np.random.default_rng(len(name))
    cols = {"time": t, "lambda_d": np.full_like(t, 170.0)}
    lam = 170.0 + (6.0 * rng.standard_normal(t.size) if stable else 5000.0 * np.sin(40.0 * t) * np.minimum(t, 1.0))
    cols["lambda"] = lam
    for n in Q:
        cols[f"q.{n}"] = 0.01 * np.exp(-t) + (0.0 if stable else 0.5 * np.sin(30 * t))
        cols[f"q_d.{n}"] = np.zeros_like(t)
    for n in V:
        cols[f"v.{n}"] = -0.01 * np.exp(-t) + (0.0 if stable else 3.0 * np.cos(30 * t))
    for n in U:
        cols[f"u.{n}"] = 100.0 * np.exp(-t) + (0.0 if stable else 2e4 * np.sin(40 * t))
    cols["S_qF"] = np.zeros_like(t)
    for n in Q:
        cols[f"S_qp.{n}"] = np.zeros_like(t)
    return {"spec": {"name": name, "controller": controller, "label": label},
            "cols": cols, "status": "completed" if stable else "unstable: |lambda| reaches 5 kN"}


def _figures():
    t = np.linspace(0.0, 5.0, 2001)
    runs = [_run("sliding_pd", "sliding_pd", "sliding PD", False, t),
            _run("sliding_pd_retuned", "sliding_pd", "sliding PD, retuned", True, t),
            _run("pd", "pd", "PD", False, t), _run("pd_retuned", "pd", "PD, retuned", True, t)]
    meta = {"scenario": {"name": "realistic_setpoint", "description": "test", "reference": {}, "runs": []},
            "transient_used": 0.5}
    return dict(make_figures(meta, runs))


def test_each_run_has_its_own_style():
    """Before: solid blue for both sliding PDs, dotted red for both PDs."""
    checked = 0
    for stem, fig in _figures().items():
        styles = {}
        for line in fig.axes[0].get_lines():
            lab = line.get_label()
            if not lab.startswith("_") and lab not in ("reference", r"$\lambda_d$"):
                styles[lab] = (line.get_color(), line.get_linestyle())
        if len(styles) == 4:
            checked += 1
            assert len(set(styles.values())) == 4, (stem, styles)
    assert checked >= 4


def test_stable_runs_set_the_scale_and_unstable_extent_is_written():
    """The unstable runs' 5 kN swings do not set the force panel's scale: the stable runs' 170 +- 6 N are
    visible, and each unstable run's peak is written on the panel."""
    figs = _figures()
    ax = figs["fig_lambda"].axes[0]
    lo, hi = ax.get_ylim()
    assert hi - lo < 1000.0 and hi > 170.0 + 6.0 and lo < 170.0 - 6.0, (lo, hi)
    notes = " ".join(t.get_text() for t in ax.texts)
    assert "sliding PD: peak" in notes and "PD: peak" in notes and "off scale" in notes, notes
    # the errors after the transient: the stable runs' force error (~6 N) at its own scale
    err = figs["fig_errors"].axes[7]
    lo, hi = err.get_ylim()
    assert hi - lo < 200.0, (lo, hi)


def test_run_summary_has_the_thrusters_saturation_and_chattering():
    """Recomputed here from the samples by hand: time share with a thruster at a limit (each sample held
    until the next) and the mean total variation of the delivered thrusts per second."""
    t = np.arange(0.0, 1.0 + 1e-12, 1e-3)
    rng = np.random.default_rng(3)
    sat = (np.sin(7 * t) > 0.5).astype(float) * 0.25
    f = rng.normal(size=(t.size, 8)) * 100.0
    columns = ["time", "thrusters.saturated_fraction"] + [f"thrusters.f.{i}" for i in range(8)] + \
              [f"thrusters.f_cmd.{i}" for i in range(8)]
    data = np.column_stack([t, sat, f, f])
    m = thruster_summary(columns, data, 0.5)
    dt = np.diff(t)
    assert math.isclose(m["saturation_fraction"], float(np.sum(dt[sat[:-1] > 0]) / (t[-1] - t[0])), rel_tol=1e-12)
    tv = np.mean([np.sum(np.abs(np.diff(f[:, i]))) for i in range(8)]) / (t[-1] - t[0])
    assert math.isclose(m["thrust_tv"], tv, rel_tol=1e-12)
    assert m["saturated_thrusters_max"] == 0.25
    assert thruster_summary(["time", "lambda"], np.column_stack([t, t]), 0.5) == {}
