"""Regenerate the baselines' table of docs/benchmark.md ("The baselines on the battery") from the battery
itself: every shipped task (tasks/*.toml) scored with the baselines only, through the one run path
(subcontact.score.score, the FMUs under our master).

    python docs/benchmark_report.py [--workers N] [--json FILE]   # the markdown table on stdout

Per task and baseline: the verdict (runs passed / runs), then the task's thresholded metrics and the
force error, each the worst over the task's variants (the largest; a threshold holds per run), with
units; "unsettled" where a settling time was never reached, the status where a run did not complete.
"""

from __future__ import annotations

import argparse
import json
import sys

COLUMNS = ("lambda_rms_error", "lambda_max_error", "settling_posture", "position_rms_error", "contact_losses",
           "saturation_fraction")
HEAD = ("λ̃ RMS (N)", "max \\|λ̃\\| (N)", "posture settling (s)", "position RMS (m)", "contact losses",
        "saturated (share)")


def _fmt(a: dict, m: str) -> str:
    if m in a["unsettled"]:
        return "unsettled"
    v = a["worst"].get(m)
    if v is None:
        return "–"
    if m == "contact_losses":
        return f"{v:.0f}"
    return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.3e}"


def table(card: dict) -> str:
    out = ["| task | thresholds | baseline | passed | " + " | ".join(HEAD) + " |",
           "|---|---|---|---|" + "---|" * len(HEAD)]
    for t in card["tasks"]:
        thr = ", ".join(th["text"].replace("lambda_", "λ̃ ").replace("_error", "") for th in t["thresholds"])
        if t.get("pass_fraction", 1.0) < 1.0:
            thr += f" in ≥ {t['pass_fraction']:.0%} of the runs"
        for c, a in t["results"].items():
            if a["skipped"]:
                cells = ["skipped"] + [""] * len(HEAD)
            else:
                verdict = ("**pass**" if a["passed"] else "fail") + f" {a['passed_runs']}/{a['runs']}"
                bad = {r["status"] for r in t["rows"] if r["controller"] == c and r["status"] != "completed"}
                if bad:
                    verdict += f" ({', '.join(sorted(bad))})"
                cells = [verdict] + [_fmt(a, m) for m in COLUMNS]
            out.append(f"| `{t['name']}` | {thr} | {card['controllers'].get(c, c)} | " + " | ".join(cells) + " |")
            thr = ""
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", help="also write the scorecard's data here")
    args = ap.parse_args(argv)
    from subcontact.score import score
    card = score(None, None, workers=args.workers, baselines_only=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(card.data, f, indent=1)
    print(table(card.data))
    run = card.data["run"]
    print(f"\n{run['runs']} runs, {run['executor']}, wall {run['wall_time_s']:.1f} s, load average "
          f"{run['load_average']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
