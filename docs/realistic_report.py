"""Regenerate the numbers and figures of docs/realistic.md from the FMU co-simulation itself.

    python docs/realistic_report.py run      # the co-simulations (subcontact.run: FMUs under our master), -> build/realistic/
    python docs/realistic_report.py report   # the table (markdown, stdout) and the figures docs/img/realistic_*.png

Cases (every one is built FMUs co-simulated by our master through the Python API ``subcontact.run``):

* ``realistic_1k``: scenarios/realistic_setpoint.toml as shipped: ReferenceGenerator and controller at 1 kHz,
  Thrusters (RexROV, lsq, 8 x 2000 N, T = 0.05 s) and the plant at 50 us, Sensors (published rates and noise,
  seed 1) stepped at 1 ms; runs sliding_pd, sliding_pd_retuned, pd, pd_retuned;
* ``realistic_100``: the same with the reference and the controller at 100 Hz (their ``step`` = 1e-2);
* ``realistic_1k_seed2``, ``realistic_1k_seed3``: the 1 kHz case with the sensors' noise seeds 2 and 3 (the
  spread of the metrics over noise realisations);
* ``ideal``: scenarios/paper_setpoint.toml (the paper's loop: reference, controller and plant FMUs at 50 us,
  exact measurement and actuation), runs sliding_pd and pd with the paper's gains.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "build" / "realistic"
REALISTIC = ROOT / "scenarios" / "realistic_setpoint.toml"
IDEAL = ROOT / "scenarios" / "paper_setpoint.toml"
LAMBDA_D, Z_D = 170.0, 1.5
#: [[system.components]] indices in realistic_setpoint.toml
_REF, _CTRL, _SENS = 0, 1, 3

CASES = {
    "realistic_1k": (REALISTIC, {}),
    "realistic_100": (REALISTIC, {f"system.components.{_REF}.step": 1e-2, f"system.components.{_CTRL}.step": 1e-2}),
    "realistic_1k_seed2": (REALISTIC, {f"system.components.{_SENS}.parameters.seed": 2}),
    "realistic_1k_seed3": (REALISTIC, {f"system.components.{_SENS}.parameters.seed": 3}),
    "ideal": (IDEAL, {}),
}


def run_cases(names=None):
    import subcontact
    for name, (path, overrides) in CASES.items():
        if names and name not in names:
            continue
        res = subcontact.run(path, overrides=overrides, out=OUT / name, quiet=True)
        for r, rr in res.runs.items():
            perf = rr.summary.get("performance", {})
            print(f"{name}/{r}: {rr.summary.get('status')}, {perf.get('us_per_step', float('nan')):.1f} us per base step",
                  flush=True)


def load_case(name):
    import subcontact
    return subcontact.load_results(OUT / name)


def metrics(df) -> dict:
    """Metrics of one run (a DataFrame indexed by time, 1 ms rows)."""
    t = df.index.to_numpy()
    late = t >= 2.0
    lam = df["lambda"].to_numpy()
    z = df["q.z"].to_numpy()
    th = df["q.theta"].to_numpy()
    m = {"force_rms_2_5": float(np.sqrt(np.mean((lam[late] - LAMBDA_D) ** 2))),
         "force_max_2_5": float(np.abs(lam[late] - LAMBDA_D).max()),
         "z_err_5": float(abs(z[-1] - Z_D)),
         "z_rms_2_5": float(np.sqrt(np.mean((z[late] - Z_D) ** 2))),
         "theta_rms_2_5_deg": float(np.degrees(np.sqrt(np.mean(th[late] ** 2)))),
         "u_peak_Z": float(np.abs(df["u.Z"].to_numpy()).max())}
    if "thrusters.saturated_fraction" in df:
        from subcontact.metrics import chattering_metrics
        sat = df["thrusters.saturated_fraction"].to_numpy()
        m["saturated_time"] = float(np.mean(sat > 0.0))
        # chattering: total variation of each thruster's thrust per second (N/s) and sign reversals of its
        # change per second, both from the 1 ms samples, averaged over the eight thrusters (the metric
        # function of `subcontact run` and the sweeps)
        col = {c: df[c].to_numpy() for c in df.columns if c.startswith("thrusters.")}
        col["time"] = t
        m.update(chattering_metrics(col))
    return m


def bound_text(path, overrides, run_name) -> str:
    from subcontact.api import load
    from subcontact.scenario import force_bound, realistic_force_loop
    scen = load(path, overrides)
    run = next(r for r in scen.runs if r.name == run_name)
    if run.controller != "sliding_pd":
        return "(no force loop)"
    b = force_bound(scen, run)
    loop = realistic_force_loop(scen, run, b.G)
    if loop is None:
        return f"G = {b.G:.5g}, h < 2/G = {b.h_max * 1e6:.0f} µs: stable"
    per = math.lcm(loop.n_c, loop.n_s) * loop.h
    return (f"G = {b.G:.5g}, ρ = {loop.rho:.3g} per {per * 1e3:.0f} ms ({'stable' if loop.stable else 'unstable'}), "
            f"G_max = {b.G * loop.gain_margin:.4g}")


def report():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    res = {name: load_case(name) for name in CASES}
    label = {"sliding_pd": ("sliding PD", "paper"), "sliding_pd_retuned": ("sliding PD", "retuned"),
             "pd": ("PD", "paper"), "pd_retuned": ("PD", "retuned")}
    print("| controller | gains | loop | force-loop bound | force error RMS (N) | max (N) | z error at 5 s (mm) | "
          "z RMS (mm) | θ RMS (deg) | thrusters saturated (time) | thrust TV (kN/s per thruster) | reversals per s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for run in ("sliding_pd", "sliding_pd_retuned", "pd", "pd_retuned"):
        kind, tuning = label[run]
        if tuning == "paper":
            rows.append((kind, tuning, "ideal 20 kHz (paper loop)", "ideal", run))
        rows.append((kind, tuning, "1 kHz + thrusters + sensors", "realistic_1k", run))
        rows.append((kind, tuning, "100 Hz + thrusters + sensors", "realistic_100", run))
    for kind, tuning, loop, case, run in rows:
        rr = res[case].runs[run]
        m = metrics(rr.data)
        path, ov = CASES[case]
        status = rr.summary.get("status", "")
        sat = f"{100 * m['saturated_time']:.0f} %" if "saturated_time" in m else "–"
        tv = f"{m['thrust_tv'] / 1e3:.2f}" if "thrust_tv" in m else "–"
        rv = f"{m['thrust_reversals_per_s']:.0f}" if "thrust_reversals_per_s" in m else "–"
        note = "" if status == "completed" else f" ({status})"
        print(f"| {kind} | {tuning} | {loop}{note} | {bound_text(path, ov, run)} | {m['force_rms_2_5']:.1f} | "
              f"{m['force_max_2_5']:.1f} | {1e3 * m['z_err_5']:.1f} | {1e3 * m['z_rms_2_5']:.1f} | "
              f"{m['theta_rms_2_5_deg']:.2f} | {sat} | {tv} | {rv} |")
    # the noise seeds: spread of the retuned runs' metrics at 1 kHz
    print()
    print("| run (1 kHz) | seed | force error RMS (N) | max (N) | z RMS (mm) | θ RMS (deg) | saturated | thrust TV (kN/s) | reversals per s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for run in ("sliding_pd_retuned", "pd_retuned"):
        for seed, case in ((1, "realistic_1k"), (2, "realistic_1k_seed2"), (3, "realistic_1k_seed3")):
            m = metrics(res[case].runs[run].data)
            print(f"| {' '.join(label[run])} | {seed} | {m['force_rms_2_5']:.2f} | {m['force_max_2_5']:.2f} | "
                  f"{1e3 * m['z_rms_2_5']:.2f} | {m['theta_rms_2_5_deg']:.3f} | {100 * m['saturated_time']:.1f} % | "
                  f"{m['thrust_tv'] / 1e3:.3f} | {m['thrust_reversals_per_s']:.1f} |")
    figures(res, plt)


#: the regulated-scale panel shows lambda from this time on (after the retuned runs' transient)
T_REGULATED = 2.0


def figures(res, plt):
    """realistic_sliding_pd.png, realistic_pd.png: per controller, the paper's gains (left) and the retuned
    ones (right); each loop its own style. Row 1: lambda over the whole run (-500..1000 N, the off-scale
    extent written on the panel); row 2: lambda after T_REGULATED at the scale of the retuned runs'
    regulation, the same on both sides, so the few-newton result is visible and the paper gains' swings are
    seen to leave it; rows 3-4: depth and pitch."""
    img = ROOT / "docs" / "img"
    img.mkdir(parents=True, exist_ok=True)
    styles = {"ideal": dict(color="k", ls="-"), "realistic_1k": dict(color="C0", ls="-"),
              "realistic_100": dict(color="C3", ls="--")}
    labels = {"ideal": "ideal loop (FMUs at 20 kHz, paper gains)",
              "realistic_1k": "1 kHz + thrusters + sensors (FMUs)",
              "realistic_100": "100 Hz + thrusters + sensors (FMUs)"}
    for kind, runs in (("sliding_pd", ("sliding_pd", "sliding_pd_retuned")), ("pd", ("pd", "pd_retuned"))):
        # the regulated scale: the retuned runs' lambda after T_REGULATED, with a 20 % margin
        late = np.concatenate([res[c].runs[runs[1]].data["lambda"].to_numpy()[
            res[c].runs[runs[1]].data.index.to_numpy() >= T_REGULATED] for c in ("realistic_1k", "realistic_100")])
        lo, hi = min(late.min(), LAMBDA_D), max(late.max(), LAMBDA_D)
        pad = max(0.2 * (hi - lo), 1.0)
        fig, ax = plt.subplots(4, 2, figsize=(11, 10), sharex=True)
        for j, run in enumerate(runs):
            for case in ("ideal", "realistic_1k", "realistic_100"):
                d = res[case].runs[kind if case == "ideal" else run].data
                t = d.index.to_numpy()
                st = dict(styles[case], lw=0.8)
                ax[0, j].plot(t, d["lambda"], label=labels[case], **st)
                ax[1, j].plot(t[t >= T_REGULATED], d["lambda"].to_numpy()[t >= T_REGULATED], **st)
                ax[2, j].plot(t, d["q.z"], **st)
                ax[3, j].plot(t, np.degrees(d["q.theta"]), **st)
            for r in (0, 1):
                ax[r, j].axhline(LAMBDA_D, color="gray", ls=":")
            ax[0, j].set_ylim(-500, 1000)
            ax[1, j].set_ylim(lo - pad, hi + pad)
            swing = [res[c].runs[run].data["lambda"] for c in ("realistic_1k", "realistic_100")]
            ext = (min(float(x.min()) for x in swing), max(float(x.max()) for x in swing))
            if ext[0] < -500 or ext[1] > 1000:
                ax[0, j].text(0.02, 0.04, f"realistic loops off scale: {ext[0] / 1e3:.1f} .. {ext[1] / 1e3:.1f} kN",
                              transform=ax[0, j].transAxes, fontsize=8)
            ax[0, j].set_title(f"{kind.replace('_', ' ')}, {'retuned' if 'retuned' in run else 'paper'} gains")
            ax[0, j].set_ylabel("lambda (N)")
            ax[1, j].set_ylabel(f"lambda (N), t >= {T_REGULATED:g} s")
            ax[2, j].set_ylabel("z (m)")
            ax[3, j].set_ylabel("theta (deg)")
            ax[3, j].set_xlabel("time (s)")
            ax[0, j].legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(img / f"realistic_{kind}.png", dpi=110)
        plt.close(fig)
    # the thrusters: the eight thrusts of each run at 1 kHz (saturation at +-2000 N, chattering)
    fig, ax = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    for a, run in zip(ax.flat, ("sliding_pd", "sliding_pd_retuned", "pd", "pd_retuned")):
        d = res["realistic_1k"].runs[run].data
        t = d.index.to_numpy()
        for i in range(8):
            a.plot(t, d[f"thrusters.f.{i}"], lw=0.6)
        a.axhline(2000.0, color="gray", ls=":")
        a.axhline(-2000.0, color="gray", ls=":")
        a.set_title(f"{run.replace('_', ' ')}: thrust f_0..f_7 (1 kHz)", fontsize=9)
        a.set_ylabel("thrust (N)")
    for a in ax[1]:
        a.set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(img / "realistic_thrusters.png", dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    if sys.argv[1:2] == ["run"]:
        run_cases(sys.argv[2:])
    elif sys.argv[1:] == ["report"]:
        report()
    else:
        print(__doc__)
        sys.exit(2)
