"""Regenerate the numbers and figures of docs/realistic.md (issue 13 item 4).

    python docs/realistic_report.py run      # the runs (core loops, no FMUs; several minutes), -> build/realistic/
    python docs/realistic_report.py report   # table (markdown) and figures docs/img/realistic_*.png

The paper's set-point task on RexROV (scenarios/paper_setpoint.toml: z 1 -> 1.5 m, theta 5 -> 0 deg,
lambda_d = 170 N) with RexROV's thrusters (lsq allocation, 8 x 2000 N, T = 0.05 s), the Sensors FMU's
default sensors (position 20 Hz with 2 mm depth quantum, attitude and rates 50 Hz, DVL 10 Hz, force
100 Hz with sigma 0.5 N, seed 1), the controller at 1 kHz or 100 Hz, the plant at 50 us; the loop of
subcontact.realistic_loop (the multi-rate semantics of docs/multirate.md). The ideal loop is the paper's
(controller and plant at 50 us, exact measurement and actuation: subcontact.loop).
"""

from __future__ import annotations

import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "build" / "realistic"
H = 5e-5
T_END = 5.0

#: retuned gains (docs/realistic.md, "How the gains were retuned")
RETUNED_SPD = dict(k_d=5.0, sigma=1.25, beta=(5.0 - 1.0 - 1e-3) / (5.0 * 2642.66))
RETUNED_PD = dict(k_p=6.25, k_d=5.0)


def _objects():
    from subcontact.core.contact import Wall
    from subcontact.core.plant import Plant
    from subcontact.core.reference import Profile, Reference
    from subcontact.core.vehicle import load_vehicle
    veh = load_vehicle("rexrov")
    wall = Wall()
    ref = Reference(q=(Profile(value=2.0), Profile(), Profile(value=1.5), Profile(), Profile(), Profile()),
                    lam=Profile(value=170.0))
    x0 = (2.0, 0.0, 1.0, 0.0, math.radians(5.0), 0.0) + (0.0,) * 6
    return veh, wall, Plant(veh, wall), ref, x0


def sensors():
    """The Sensors FMU's defaults (fmu_glue/specs.SENSOR_GROUPS and SENSOR_DEFAULTS)."""
    from subcontact.core.sensors import SensorGroup, Sensors
    from subcontact.fmu_glue.specs import SENSOR_DEFAULTS, SENSOR_GROUPS
    groups = []
    for name, chans, _u, period, _src in SENSOR_GROUPS:
        d = [SENSOR_DEFAULTS.get(c, {}) for c in chans]
        groups.append(SensorGroup(name, chans, period=period,
                                  noise_std=tuple(x.get("noise_std", (0.0,))[0] for x in d),
                                  quantum=tuple(x.get("quantum", (0.0,))[0] for x in d)))
    return Sensors(tuple(groups), seed=1)


def controller(kind: str, tuning: str, veh, wall):
    from subcontact.core.control import PD, PDGains, SlidingPD, SlidingPDGains
    if kind == "sliding_pd":
        g = SlidingPDGains(M_hat=veh.M_hat())
        return SlidingPD(replace(g, **RETUNED_SPD) if tuning == "retuned" else g, wall)
    g = PDGains(M_hat=veh.M_hat())
    return PD(replace(g, **RETUNED_PD) if tuning == "retuned" else g, wall)


RUNS = [(kind, tuning, rate) for kind in ("sliding_pd", "pd") for tuning in ("paper", "retuned")
        for rate in (1000, 100)] + [("sliding_pd", "paper", "ideal"), ("pd", "paper", "ideal")]


def one_run(spec):
    from subcontact.core.thrusters import Allocator, load_thrusters
    from subcontact.loop import run_loop
    from subcontact.realistic_loop import run_realistic_loop
    kind, tuning, rate = spec
    veh, wall, plant, ref, x0 = _objects()
    ctrl = controller(kind, tuning, veh, wall)
    name = f"{kind}_{tuning}_{rate}"
    try:
        if rate == "ideal":
            r = run_loop(plant, ctrl, ref, x0, 0.0, T_END, H)
            cols = {c: r[c][::20] for c in ("time", "lambda", "q.z", "q.theta", "q.x", "S_qF")}
            cols.update({f"u.{c}": r[f"u.{c}"][::20] for c in "XYZKMN"})
        else:
            n_c = int(round(1.0 / (rate * H)))
            r = run_realistic_loop(plant, ctrl, ref, x0, 0.0, T_END, H, n_c=n_c,
                                   allocator=Allocator(load_thrusters("rexrov"), "lsq"), sensors=sensors(),
                                   decimation=20)
            cols = {c: r[c] for c in r.columns}
        status = "ok"
    except (FloatingPointError, OverflowError, ValueError) as exc:
        cols, status = {}, f"diverged: {exc}"
    OUT.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(OUT / f"{name}.npz", **{k.replace(".", "__"): v for k, v in cols.items()})
    (OUT / f"{name}.json").write_text(json.dumps({"status": status}))
    return name, status


def metrics(d):
    t = d["time"]
    late = t >= 2.0
    lam = d["lambda"]
    m = {"force_rms_2_5": float(np.sqrt(np.mean((lam[late] - 170.0) ** 2))),
         "force_max_2_5": float(np.abs(lam[late] - 170.0).max()),
         "force_peak": float(np.abs(lam - 170.0).max()),
         "z_err_5": float(abs(d["q__z"][-1] - 1.5) if "q__z" in d else abs(d["q.z"][-1] - 1.5)),
         }
    th = d["q__theta"]
    m["theta_err_5_deg"] = float(abs(math.degrees(th[-1])))
    m["theta_rms_2_5_deg"] = float(np.degrees(np.sqrt(np.mean(th[late] ** 2))))
    m["z_rms_2_5"] = float(np.sqrt(np.mean((d["q__z"][late] - 1.5) ** 2)))
    if "saturated_fraction" in d:
        sat = d["saturated_fraction"]
        m["saturated_time"] = float(np.mean(sat > 0.0))
        f = np.column_stack([d[f"f__{i}"] for i in range(8)])
        dt = t[1] - t[0]
        m["thrust_tv"] = float(np.abs(np.diff(f, axis=0)).sum(axis=0).mean() / (t[-1] - t[0]))   # N/s per thruster
        df = np.diff(f, axis=0)
        rev = (np.sign(df[1:]) * np.sign(df[:-1]) < 0).sum(axis=0).mean() / (t[-1] - t[0])
        m["thrust_reversals_per_s"] = float(rev)
        m["u_peak_Z"] = float(np.abs(d["u__Z"]).max())
        del dt
    else:
        m["u_peak_Z"] = float(np.abs(d["u__Z"]).max())
    return m


def report():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from subcontact.core.stability import force_loop_gain, sampled_force_loop
    veh, wall, _p, _r, x0 = _objects()
    rows = []
    data = {}
    for spec in RUNS:
        name = "_".join(map(str, spec))
        status = json.loads((OUT / f"{name}.json").read_text())["status"]
        d = dict(np.load(OUT / f"{name}.npz"))
        data[spec] = (status, d)
        m = metrics(d) if status == "ok" else {}
        kind, tuning, rate = spec
        bound = ""
        if kind == "sliding_pd":
            G = force_loop_gain(controller(kind, tuning, veh, wall).gains, veh, wall, x0[:6])
            if rate == "ideal":
                b = sampled_force_loop(G, H)
            else:
                b = sampled_force_loop(G, H, n_c=int(round(1.0 / (rate * H))), lag=0.05, n_s=200)
            bound = f"G = {G:.4g}, rho = {b.rho:.3g}, G_max = {G * b.gain_margin:.4g}"
        rows.append((spec, status, m, bound))
    print("| controller | gains | loop | bound (force loop) | force error RMS 2-5 s (N) | max 2-5 s (N) | "
          "z error 5 s (mm) | theta RMS 2-5 s (deg) | saturated time | thrust TV (kN/s) | reversals/s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for (kind, tuning, rate), status, m, bound in rows:
        loop = "ideal 20 kHz" if rate == "ideal" else f"{rate} Hz, thrusters, sensors"
        if status != "ok":
            print(f"| {kind} | {tuning} | {loop} | {bound} | {status} | | | | | | |")
            continue
        sat = f"{100 * m['saturated_time']:.0f} %" if "saturated_time" in m else "-"
        tv = f"{m['thrust_tv'] / 1e3:.1f}" if "thrust_tv" in m else "-"
        rv = f"{m['thrust_reversals_per_s']:.0f}" if "thrust_reversals_per_s" in m else "-"
        print(f"| {kind} | {tuning} | {loop} | {bound} | {m['force_rms_2_5']:.1f} | {m['force_max_2_5']:.1f} | "
              f"{1e3 * m['z_err_5']:.1f} | {m['theta_rms_2_5_deg']:.2f} | {sat} | {tv} | {rv} |")
    (ROOT / "docs" / "img").mkdir(parents=True, exist_ok=True)
    for kind in ("sliding_pd", "pd"):
        fig, ax = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
        for j, tuning in enumerate(("paper", "retuned")):
            for rate, style in (("ideal", "k-"), (1000, "C0-"), (100, "C3-")):
                if (kind, tuning, rate) not in data:
                    continue
                status, d = data[(kind, tuning, rate)]
                if status != "ok":
                    continue
                lbl = "ideal loop (20 kHz, paper gains)" if rate == "ideal" else f"{rate} Hz + thrusters + sensors"
                ax[0, j].plot(d["time"], d["lambda"], style, lw=0.8, label=lbl)
                ax[1, j].plot(d["time"], d["q__z"], style, lw=0.8)
                ax[2, j].plot(d["time"], np.degrees(d["q__theta"]), style, lw=0.8)
            ax[0, j].axhline(170.0, color="gray", ls=":")
            ax[0, j].set_ylim(-500, 1000)
            ax[0, j].set_title(f"{kind}, {tuning} gains")
            ax[0, j].set_ylabel("lambda (N)")
            ax[1, j].set_ylabel("z (m)")
            ax[2, j].set_ylabel("theta (deg)")
            ax[2, j].set_xlabel("time (s)")
            ax[0, j].legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(ROOT / "docs" / "img" / f"realistic_{kind}.png", dpi=110)
        plt.close(fig)


if __name__ == "__main__":
    if sys.argv[1:] == ["run"]:
        with ProcessPoolExecutor(max_workers=2) as ex:
            for name, status in ex.map(one_run, RUNS):
                print(name, status, flush=True)
    elif sys.argv[1:] == ["report"]:
        report()
    else:
        print(__doc__)
        sys.exit(2)
