"""Count aborts at process exit: N fresh Python processes, each runs our master on the
paper loop for a few steps with the given FMUs and then fmpy's band test (scipy's Fortran-backed code,
where pythonfmu 0.7.0's binary made such processes abort at exit: "corrupted double-linked list", rc 134).

    python benchmarks/exit_aborts.py FMU_DIR [FMU_DIR ...] [--runs 50]

Prints, per FMU directory, the exit statuses seen and how many runs aborted; exit status 1 if any did.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import sys
from pathlib import Path
import numpy as np
from subcontact.cosim.master import Master
from subcontact.crosscheck import band_outliers
from subcontact.runner import closed_loop
from subcontact.scenario import load_scenario
scen = load_scenario(sys.argv[1])
inst, con, rec = closed_loop(scen, scen.runs[0], Path(sys.argv[2]))
res = Master(inst, con, rec, algorithm=scen.algorithm).run(scen.start, 0.005, scen.step)
y = res.data[:, 1]
assert band_outliers(res.data[:, 0], y, res.data[:, 0], y) == 0
print("ok", flush=True)
"""


def count(fmu_dir: Path, runs: int, workers: int = 2) -> Counter:
    def one(_):
        p = subprocess.run([sys.executable, "-c", CHILD, str(ROOT / "scenarios" / "paper_setpoint.toml"),
                            str(fmu_dir)], capture_output=True, text=True, timeout=600)
        return p.returncode if p.returncode or "ok" in p.stdout else -1
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return Counter(pool.map(one, range(runs)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("fmu_dirs", nargs="+", type=Path)
    ap.add_argument("--runs", type=int, default=50)
    a = ap.parse_args(argv)
    bad = 0
    for d in a.fmu_dirs:
        c = count(d, a.runs)
        aborted = sum(v for k, v in c.items() if k != 0)
        bad += aborted
        print(f"{d}: {a.runs} runs, exit statuses {dict(c)}, {aborted} not clean")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
