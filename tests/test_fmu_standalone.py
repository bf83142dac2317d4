"""The FMUs carry everything they need: they run in a Python where the project is not importable.

The child interpreter runs with -S (site is not imported, so the editable install's .pth hook is not
processed) and gets only the venv's site-packages on sys.path (fmpy, numpy, ...), from a neutral
working directory.
"""

from __future__ import annotations

import json
import math

from conftest_fmu import H, PLANT_U, run_python, site_packages  # noqa: F401

N_STEPS = 20

STANDALONE_SCRIPT = r"""
import json, sys
sys.path.extend(json.loads(sys.argv[1]))
res = {"no_site": bool(sys.flags.no_site)}
try:
    import subcontact  # noqa: F401
    res["subcontact_importable"] = True
    res["subcontact_file"] = getattr(subcontact, "__file__", None)
except ImportError:
    res["subcontact_importable"] = False
import numpy as np
from fmpy import simulate_fmu
fmu, n, h, u = sys.argv[2], int(sys.argv[3]), float(sys.argv[4]), json.loads(sys.argv[5])
names = list(u)
inp = np.array([(0.0, *u.values()), (n * h, *u.values())], dtype=[("time", np.float64)] + [(k, np.float64) for k in names])
out = ["q.x", "q.z", "q.theta", "v.u", "v.w", "lambda", "varphi"]
r = simulate_fmu(fmu, start_time=0.0, stop_time=n * h, step_size=h, output_interval=h, input=inp, output=out)
res["columns"] = list(r.dtype.names)
res["rows"] = [[float(x) for x in row] for row in r]
res["subcontact_modules"] = sorted(m for m in sys.modules if m == "subcontact" or m.startswith("subcontact."))
res["private_modules"] = sorted(m for m in sys.modules if m.startswith("_subcontact_"))[:3]
print(json.dumps(res), flush=True)
"""


def test_plant_runs_without_the_project_installed(fmus, tmp_path):
    proc, res = run_python(STANDALONE_SCRIPT, json.dumps(site_packages()), fmus.path["SubmarinePlant"],
                           N_STEPS, H, json.dumps(PLANT_U), no_site=True, cwd=tmp_path)
    assert proc.returncode == 0 and res is not None, proc.stderr[-3000:]
    assert res["no_site"]
    assert res["subcontact_importable"] is False, res.get("subcontact_file")
    assert res["subcontact_modules"] == []
    assert res["private_modules"], "the FMU should have imported its private copy _subcontact_<digest>"
    col = {c: i for i, c in enumerate(res["columns"])}
    rows = res["rows"]
    assert len(rows) == N_STEPS + 1
    assert all(math.isfinite(x) for row in rows for x in row)
    for row in rows:
        assert abs(row[col["q.x"]] - 2.0) <= 1e-9, row          # stays on the wall
        assert abs(row[col["varphi"]]) <= 1e-9, row
        # pushed into the wall with u.X = -300 N: the wall pushes back with about 300 N
        assert 250.0 < row[col["lambda"]] < 350.0, row
    # the heave command moves the vehicle (down, +z in NED) and the pitch moment tilts it
    assert rows[-1][col["v.w"]] > rows[0][col["v.w"]]
    assert rows[-1][col["q.theta"]] != rows[0][col["q.theta"]]
