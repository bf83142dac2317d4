"""Cost of one thruster allocation (core.thrusters.Allocator.allocate), microseconds, RexROV and BlueROV2 Heavy.

    .venv/bin/python benchmarks/allocation.py [--before REV] [--repeat N] [--n N]

Commands: a saturated trajectory (a slowly turning wrench at 1.5 to 3 times the single-axis limits, what the
paper gains command at 1 kHz) and unsaturated random wrenches (the weighted pseudo-inverse only). Each case is
timed N times (median, min, max of the per-allocation mean). ``--before REV`` also times the implementation of
git revision REV (e.g. d30e636, the numpy implementation before the C kernel), loaded from ``git show`` into a
scratch module, in the same run, and prints the ratios.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

try:
    import numpy as np
    import subcontact  # noqa: F401
except ModuleNotFoundError:  # a Python without the package: the venv is not active
    sys.exit(f"{Path(__file__).name}: subcontact is not installed for {sys.executable}; from the checkout run "
             f".venv/bin/python benchmarks/{Path(__file__).name} (or: make venv first)")

ROOT = Path(__file__).resolve().parent.parent


def _commands(t, kind: str, n: int) -> list[list[float]]:
    rng = np.random.default_rng(1)
    scale = max(t.f_max)
    if kind == "unsaturated":
        f = rng.uniform(-0.3, 0.3, (n, t.n)) * scale
        return (f @ t.matrix().T).tolist()
    s = np.linspace(0.0, 2.0 * np.pi, n)
    d = np.stack([np.cos(s), np.sin(s), np.cos(2 * s), 0.3 * np.sin(3 * s), 0.5 * np.cos(s), np.sin(2 * s)], axis=1)
    return (d * scale * 4.0 * (1.5 + 0.75 * (1 + np.sin(5 * s)))[:, None]).tolist()


def _time(alloc, us, repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for u in us:
            alloc.allocate(u)
        out.append((time.perf_counter() - t0) / len(us) * 1e6)
    return out


def _old_module(rev: str):
    """core/thrusters.py of git revision rev, importable beside the installed package's modules."""
    src = subprocess.run(["git", "show", f"{rev}:fmu_src/subcontact/core/thrusters.py"], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    src = src.replace("from .errors import", "from subcontact.core.errors import")
    src = src.replace("from . import cython_shim", "from subcontact.core import cython_shim")
    src = src.replace("from .textfile import", "from subcontact.core.textfile import")
    path = Path(tempfile.mkdtemp(prefix="alloc-bench-")) / f"thrusters_{rev}.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = mod
    spec.loader.exec_module(mod)
    return mod


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--before", help="git revision whose implementation to time as well")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--n", type=int, default=400, help="allocations per timing")
    a = ap.parse_args(argv)
    from subcontact.core import thrusters as new
    old = _old_module(a.before) if a.before else None
    print(f"{'preset':16s} {'method':11s} {'commands':12s} {'_io_c call us':>22s} {'Allocator us':>22s}"
          + (f" {a.before + ' us':>22s} {'ratio':>7s}" if old else ""))
    for preset in ("rexrov", "bluerov2_heavy"):
        t = new.load_thrusters(preset)
        for method in ("lsq", "pinv-clip", "pinv-scale"):
            for kind in ("saturated", "unsaturated"):
                if kind == "unsaturated" and method != "lsq":
                    continue
                us = _commands(t, kind, a.n)
                al = new.Allocator(t, method)
                tk = _time(_Kernel(al._model), us, a.repeat)     # the C allocation through the binding only
                tn = _time(al, us, a.repeat)                     # the public API (validation, Allocation)
                row = (f"{preset:16s} {method:11s} {kind:12s} {statistics.median(tk):8.2f} [{min(tk):5.2f}, {max(tk):5.2f}]"
                       f" {statistics.median(tn):8.2f} [{min(tn):5.2f}, {max(tn):5.2f}]")
                if old:
                    to = _time(old.Allocator(_old_set(old, t), method),
                               us, a.repeat)
                    row += (f" {statistics.median(to):8.2f} [{min(to):5.1f}, {max(to):5.1f}]"
                            f" {statistics.median(tn) / statistics.median(to):7.3f}")
                print(row)
    import os
    print(f"load average at the end: {os.getloadavg()[0]:.2f} (2 cores shared: only a quiet machine compares)")


class _Kernel:
    def __init__(self, model):
        self.allocate = model.allocate


def _old_set(old, t):
    return old.ThrusterSet(name=t.name, B=t.B, f_max=t.f_max, f_min=t.f_min, time_constant=t.time_constant)


if __name__ == "__main__":
    main()
