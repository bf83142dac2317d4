"""Regenerate the numbers and figures of docs/contact.md.

    python docs/contact_report.py run [approach|friction|current ...]   # co-simulations (FMUs), -> build/contact/
    python docs/contact_report.py report                                # tables (markdown), docs/img/contact_*.png

* approach: scenarios/approach_and_push.toml (RexROV 0.5 m off a unilateral rigid wall with mu = 0.3,
  the ApproachPushController FMU), ~15 s.
* friction: the paper's set-point task (scenarios/paper_setpoint.toml: z 1 -> 1.5 m, theta 5 -> 0 deg,
  170 N, bilateral wall) with mu_s = mu_d = 0, 0.1, 0.3, 0.6; sliding PD and PD; ~1 min.
* current: the same task in a constant current of 0, 0.25, 0.5, 0.75, 1 m/s, along the wall (east, lateral
  to the task) and against the wall (north, -x: pushing the vehicle onto it); both controllers; ~2 min.

Every run goes through the FMUs and the master exactly as `subcontact run` does (the API, no figures).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "build" / "contact"
IMG = ROOT / "docs" / "img"
MUS = (0.0, 0.1, 0.3, 0.6)
SPEEDS = (0.0, 0.25, 0.5, 0.75, 1.0)
DIRECTIONS = {"lateral": (0.0, 1.0, 0.0), "onto_wall": (-1.0, 0.0, 0.0)}


def _save(res, name: str):
    OUT.mkdir(parents=True, exist_ok=True)
    for r in res:
        df = r.data
        cols = {"time": df.index.to_numpy()}
        cols.update({c: df[c].to_numpy() for c in df.columns})
        np.savez_compressed(OUT / f"{name}__{r.name}.npz", **cols)
        (OUT / f"{name}__{r.name}.json").write_text(json.dumps(r.summary, indent=1))


def _load(name: str, run: str) -> dict:
    with np.load(OUT / f"{name}__{run}.npz") as z:
        return {k: z[k] for k in z.files}


def run(which):
    import subcontact
    if "approach" in which:
        _save(subcontact.run(ROOT / "scenarios" / "approach_and_push.toml"), "approach")
        _approach_samples()
    if "friction" in which:
        for mu in MUS:
            _save(subcontact.run(ROOT / "scenarios" / "paper_setpoint.toml",
                                 overrides={"wall.mu_s": mu, "wall.mu_d": mu}), f"friction_mu{mu:g}")
    if "current" in which:
        for dname, d in DIRECTIONS.items():
            for V in SPEEDS:
                if V == 0.0 and dname != "lateral":
                    continue
                _save(subcontact.run(ROOT / "scenarios" / "paper_setpoint.toml",
                                     overrides={"current.velocity": [V * c for c in d]}), f"current_{dname}_V{V:g}")


def _approach_samples():
    """The same scenario with every communication point recorded (the CSV keeps one in 20), kept from 0.1 s
    before the contact to 0.5 s after it, with the supervisor's mode of every sample."""
    import subcontact
    res = subcontact.run(ROOT / "scenarios" / "approach_and_push.toml", overrides={"experiment.decimation": 1})
    df = next(iter(res)).data
    cols = {"time": df.index.to_numpy(), **{c: df[c].to_numpy() for c in df.columns}}
    step = res.metadata["scenario"]["experiment"]["step"]
    ic = int(np.argmax(cols["varphi"] <= 0.0))
    sel = slice(max(ic - int(0.1 / step), 0), ic + int(0.5 / step))
    OUT.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(OUT / "approach_samples.npz", **{c: v[sel] for c, v in cols.items()})


def _m_eff(q) -> float:
    """Effective mass along the wall normal at q, 1 / (a^T M_v^-1 a) (kg)."""
    from subcontact.core.contact import Wall, contact_geometry
    from subcontact.core.vehicle import load_vehicle
    M = load_vehicle("rexrov").M_v()
    _, _, a, _ = contact_geometry(Wall(), q, (0.0,) * 6)
    a = np.array(a)
    return float(1.0 / (a @ np.linalg.solve(M, a)))


def report():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from subcontact.metrics import approach_metrics, setpoint_errors
    IMG.mkdir(parents=True, exist_ok=True)
    lines = []
    if (OUT / "approach__approach_push.npz").exists():
        c = _load("approach", "approach_push")
        ic = int(np.argmax(c["varphi"] <= 0.0))
        q_c = tuple(float(c[f"q.{n}"][ic]) for n in ("x", "y", "z", "phi", "theta", "psi"))
        m = approach_metrics(c, m_eff=_m_eff(q_c))        # the FMU run (CSV: one sample in 20)
        m["m_eff"] = _m_eff(q_c)
        if (OUT / "approach_samples.npz").exists():     # every sample: peak, impact speed, output steps
            with np.load(OUT / "approach_samples.npz") as z:
                fine = {k: z[k] for k in z.files}
            mf = approach_metrics(fine, m_eff=m["m_eff"])
            for k in ("v_impact", "peak_lambda", "impulse", "detection_delay", "lambda_at_switch", "du_switch",
                      "du_after_switch", "du_approach_max"):
                m[k] = mf[k]
        (OUT / "approach_metrics.json").write_text(json.dumps(m, indent=1))
        lines.append("## Approach and push (scenarios/approach_and_push.toml)\n")
        lines.append("| quantity | value |\n|---|---|")
        for k, fmt in (("t_contact", ".4f"), ("v_impact", ".4f"), ("m_eff", ".1f"), ("impulse", ".2f"),
                       ("peak_lambda", ".4g"), ("approach_drift.z", ".4f"), ("approach_drift.theta", ".3f"),
                       ("detection_delay", ".5f"), ("lambda_at_switch", ".2f"),
                       ("du_switch", ".3g"), ("du_after_switch", ".3g"), ("du_approach_max", ".3g"),
                       ("settling_2pct", ".4f"), ("lambda_error_end", ".3g"), ("max_abs_lambda_error_last_s", ".3g"),
                       ("error_end.z", ".3g"), ("max_abs_error_last_s.z", ".3g"), ("error_end.theta", ".3g"),
                       ("max_abs_error_last_s.y", ".3g")):
            lines.append(f"| {k} | {format(m[k], fmt)} |")
        lines.append("")
        t = c["time"]
        fig, ax = plt.subplots(4, 1, figsize=(7.5, 9), sharex=True)
        ax[0].plot(t, c["varphi"] * 100, "C0")
        ax[0].set_ylabel(r"$\varphi$ (cm)")
        ax[1].semilogy(t, np.maximum(c["lambda"], 1e-1), "C0", label=r"$\lambda$")
        ax[1].semilogy(t, np.maximum(c["lambda_d"], 1e-1), "k--", lw=0.8, label=r"$\lambda_d$")
        ax[1].set_ylabel(r"$\lambda$ (N, log)")
        ax[1].legend(loc="lower right", fontsize=8)
        ax[2].plot(t, c["q.z"], "C0", label="z")
        ax[2].plot(t, c["q_d.z"], "k--", lw=0.8, label=r"$z_d$")
        ax2 = ax[2].twinx()
        ax2.plot(t, np.degrees(c["q.theta"]), "C1", label=r"$\theta$")
        ax2.set_ylabel(r"$\theta$ (deg)", color="C1")
        ax[2].set_ylabel("z (m)")
        ax[2].legend(loc="center left", fontsize=8)
        for n, col in (("X", "C0"), ("Z", "C2"), ("M", "C3")):
            ax[3].plot(t, c[f"u.{n}"], col, label=f"u.{n}")
        ax[3].set_ylim(-1500, 2500)
        ax[3].set_ylabel("u (N, N m)")
        ax[3].legend(fontsize=8, ncol=3)
        for a in ax:
            a.axvline(m["t_contact"], color="grey", lw=0.6)
        ax[3].set_xlabel("t (s)")
        ax[0].set_title(f"Approach and push (RexROV, mu = 0.3): contact at {m['t_contact']:.3f} s, "
                        f"2 % force settling {m['settling_2pct'] * 1000:.0f} ms", fontsize=9)
        fig.tight_layout()
        fig.savefig(IMG / "contact_approach.png", dpi=110)
        plt.close(fig)
        # zoom on the impact and the switch, every sample (the core loop's record)
        if (OUT / "approach_samples.npz").exists():
            with np.load(OUT / "approach_samples.npz") as z:
                f = {k: z[k] for k in z.files}
            tf = f["time"]
            icf = int(np.argmax(f["varphi"] <= 0.0))
            tc = tf[icf]
            sel = (tf >= tc - 0.002) & (tf <= tc + 0.02)
            fig, ax = plt.subplots(2, 1, figsize=(7.5, 5), sharex=True)
            ax[0].semilogy((tf[sel] - tc) * 1000, np.maximum(f["lambda"][sel], 1e-1), "C0.-", ms=3)
            ax[0].set_ylabel(r"$\lambda$ (N, log; 0.1 = none)")
            for n, col in (("X", "C0"), ("Z", "C2"), ("M", "C3")):
                ax[1].plot((tf[sel] - tc) * 1000, f[f"u.{n}"][sel], col + ".-", ms=2, lw=0.8, label=f"u.{n}")
            for a in ax:
                a.axvline((m["t_switch"] - tc) * 1000, color="k", lw=0.6, ls="--")
            ax[1].set_xlabel("t - t_contact (ms), one point per sample (50 us)")
            ax[1].set_ylabel("u (N, N m)")
            ax[1].legend(fontsize=8)
            ax[0].set_title(f"Impact at {m['v_impact'] * 100:.1f} cm/s (sampled peak {m['peak_lambda']:.3g} N, "
                            f"impulse {m['impulse']:.0f} N s) and the switch to push (dashed)", fontsize=9)
            fig.tight_layout()
            fig.savefig(IMG / "contact_switch.png", dpi=110)
            plt.close(fig)

    def table(title, keys):
        rows = [f"## {title}\n", "| case | controller | lambda err end (N) | max abs lambda err after 0.5 s (N) | "
                "z err end (m) | RMS z err (m) | y err end (m) | max abs y err (m) | theta err end (deg) |",
                "|---|---|---|---|---|---|---|---|---|"]
        res = {}
        for label, name in keys:
            for ctrl in ("sliding_pd", "pd"):
                if not (OUT / f"{name}__{ctrl}.npz").exists():
                    continue
                e = setpoint_errors(_load(name, ctrl))
                res[(label, ctrl)] = e
                rows.append(f"| {label} | {ctrl} | {e['lambda_error_end']:.3g} | {e['max_abs_lambda_error_after']:.4g} "
                            f"| {e['error_end.z']:.3g} | {e['rms_error.z']:.5g} | {e['error_end.y']:.3g} "
                            f"| {e['max_abs_error_after.y']:.3g} | {e['error_end.theta']:.3g} |")
        return rows + [""], res

    rows, fr = table("Paper set-point task with friction", [(f"mu = {mu:g}", f"friction_mu{mu:g}") for mu in MUS])
    lines += rows
    cur_keys = [(f"lateral {V:g} m/s", f"current_lateral_V{V:g}") for V in SPEEDS]
    cur_keys += [(f"onto wall {V:g} m/s", f"current_onto_wall_V{V:g}") for V in SPEEDS if V > 0]
    rows, cr = table("Paper set-point task in a current", cur_keys)
    lines += rows
    if fr:
        fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
        for ctrl, st in (("sliding_pd", "o-"), ("pd", "s:")):
            mus = [mu for mu in MUS if (f"mu = {mu:g}", ctrl) in fr]
            ax[0].plot(mus, [abs(fr[(f"mu = {mu:g}", ctrl)]["max_abs_lambda_error_after"]) for mu in mus], st, label=ctrl)
            ax[1].plot(mus, [fr[(f"mu = {mu:g}", ctrl)]["rms_error.z"] for mu in mus], st, label=ctrl)
        ax[0].set_yscale("log")
        ax[0].set_xlabel(r"$\mu_s = \mu_d$")
        ax[0].set_ylabel(r"max $|\tilde\lambda|$ after 0.5 s (N)")
        ax[1].set_xlabel(r"$\mu_s = \mu_d$")
        ax[1].set_ylabel(r"RMS $\tilde z$ (m)")
        ax[0].legend(fontsize=8)
        fig.suptitle("Paper set-point task (RexROV) on a wall with friction", fontsize=9)
        fig.tight_layout()
        fig.savefig(IMG / "contact_friction.png", dpi=110)
        plt.close(fig)
    if cr:
        fig, ax = plt.subplots(1, 3, figsize=(11, 3.5))
        for dname, lab in (("lateral", "lateral"), ("onto_wall", "onto wall")):
            for ctrl, st in (("sliding_pd", "-"), ("pd", ":")):
                Vs = [V for V in SPEEDS if (f"{lab} {V:g} m/s" if V > 0 or dname == "lateral" else "lateral 0 m/s", ctrl) in cr]
                key = lambda V: (f"{lab} {V:g} m/s" if V > 0 else "lateral 0 m/s", ctrl)   # noqa: E731
                mk = "o" if dname == "lateral" else "s"
                ax[0].plot(Vs, [max(abs(cr[key(V)]["lambda_error_end"]), 1e-6) for V in Vs], mk + st, label=f"{ctrl}, {lab}")
                ax[1].plot(Vs, [max(abs(cr[key(V)]["error_end.z"]), 1e-12) for V in Vs], mk + st)
                ax[2].plot(Vs, [max(abs(cr[key(V)]["error_end.y"]), 1e-12) for V in Vs], mk + st)
        for a, yl in zip(ax, (r"$|\tilde\lambda|$ at 5 s (N)", r"$|\tilde z|$ at 5 s (m)", r"$|\tilde y|$ at 5 s (m)")):
            a.set_yscale("log")
            a.set_xlabel("current speed (m/s)")
            a.set_ylabel(yl)
        ax[0].legend(fontsize=7)
        fig.suptitle("Paper set-point task (RexROV) in a constant current", fontsize=9)
        fig.tight_layout()
        fig.savefig(IMG / "contact_current.png", dpi=110)
        plt.close(fig)
    text = "\n".join(lines)
    (OUT / "tables.md").write_text(text)
    print(text)


if __name__ == "__main__":
    cmd = sys.argv[1] if len(sys.argv) > 1 else ""
    if cmd == "run":
        run(sys.argv[2:] or ("approach", "friction", "current"))
    elif cmd == "report":
        report()
    else:
        sys.exit(__doc__)
