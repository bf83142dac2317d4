"""The whole default battery of `subcontact score` (every tasks/*.toml, the baselines and one user
controller: the controller template built with plain pythonfmu) with 2 local workers and with 1: wall time
of each and the speed-up, with the load average before and after (the machine is shared).

    .venv/bin/python benchmarks/score.py [--workers 2,1] [--tasks a,b] [--fmus DIR] [--out results.json]

Target (issue): the battery in under 10 minutes with --workers 2 on the 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def user_fmu(d: Path) -> Path:
    """examples/controller_template with other gains, built by plain pythonfmu."""
    script = d / "pdpi_controller.py"
    shutil.copyfile(REPO / "examples" / "controller_template" / "pdpi_controller.py", script)
    script.write_text(script.read_text().replace('"k_f": 0.5', '"k_f": 0.4'))
    exe = Path(sys.executable).parent / "pythonfmu"
    subprocess.run([str(exe), "build", "-f", str(script), "-d", str(d)], check=True, capture_output=True)
    return d / "PDPIController.fmu"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", default="2,1", help="comma-separated worker counts (default 2,1)")
    ap.add_argument("--tasks", help="comma-separated task names (default: the whole battery)")
    ap.add_argument("--fmus", help="directory of our built FMUs (default: build/fmus)")
    ap.add_argument("--out", help="write the measurements as JSON here")
    ap.add_argument("--publish", help="publish the first run's scorecard (score.json, report.html) into this directory")
    a = ap.parse_args(argv)
    from subcontact.score import score
    tasks = [t for t in a.tasks.split(",") if t] if a.tasks else None
    results = []
    with tempfile.TemporaryDirectory(prefix="score-bench-") as tmp:
        fmu = user_fmu(Path(tmp))
        for w in [int(x) for x in a.workers.split(",")]:
            load0 = os.getloadavg()
            ru0 = resource.getrusage(resource.RUSAGE_CHILDREN), resource.getrusage(resource.RUSAGE_SELF)
            t0 = time.perf_counter()
            card = score(fmu, tasks, workers=w, fmu_dir=Path(a.fmus) if a.fmus else None)
            wall = time.perf_counter() - t0
            ru1 = resource.getrusage(resource.RUSAGE_CHILDREN), resource.getrusage(resource.RUSAGE_SELF)
            # CPU time of this process and of the (joined) worker processes: what the battery costs on an
            # idle machine, whatever the load
            cpu = sum((b.ru_utime + b.ru_stime) - (a.ru_utime + a.ru_stime) for a, b in zip(ru0, ru1))
            rows = [r for t in card.tasks for r in t["rows"]]
            status = {}
            for r in rows:
                status[r["status"]] = status.get(r["status"], 0) + 1
            run_time = sum(r["wall_time_s"] or 0.0 for r in rows)
            res = {"workers": w, "wall_time_s": wall, "runs": len(rows), "status": status,
                   "sum_of_run_times_s": run_time, "cpu_time_s": cpu, "load_average_before": load0,
                   "load_average_after": os.getloadavg()}
            results.append(res)
            if a.publish and len(results) == 1:
                from subcontact.score import publish, summary_table
                publish(card, a.publish)
                print(summary_table(card), flush=True)
            print(f"--workers {w}: {wall:.1f} s for {len(rows)} rows ({status}); sum of the runs' own times "
                  f"{run_time:.1f} s; CPU {cpu:.1f} s; load average {load0[0]:.1f} -> "
                  f"{res['load_average_after'][0]:.1f}", flush=True)
    if len(results) > 1:
        base = next((r for r in results if r["workers"] == 1), None)
        for r in results:
            if base is not None and r is not base:
                print(f"speed-up of --workers {r['workers']} against 1: {base['wall_time_s'] / r['wall_time_s']:.2f}")
    if a.out:
        Path(a.out).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
