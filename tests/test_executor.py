"""The master's compiled step loop (cosim/_executor.py) against its Python loop: the same calls in the same
order, so bit-identical results, the same failures (message, time, partial samples)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest_fmu import fmus  # noqa: F401  (session fixture)

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import json, sys
from pathlib import Path
import numpy as np
from subcontact.cosim.master import Master, MasterError
from subcontact.runner import closed_loop
from subcontact.scenario import load_scenario
scen = load_scenario(sys.argv[1])
run = next(r for r in scen.runs if r.name == sys.argv[3])
inst, con, rec = closed_loop(scen, run, Path(sys.argv[2]))
h, stop, algorithm, out = float(sys.argv[4]), float(sys.argv[5]), sys.argv[6], sys.argv[7]
m = Master(inst, con, rec, algorithm=algorithm, warn=lambda msg: None)
info = {}
try:
    res = m.run(scen.start, stop, h, decimation=int(sys.argv[8]))
    data = res.data
except MasterError as exc:
    info = {"error": str(exc), "time": exc.time, "steps": exc.partial.steps}
    data = exc.partial.data
np.save(out, data)
info["executor"] = m.executor
print(json.dumps(info))
"""


def _run(fmus_dir, run, h, stop, algorithm, decimation, out: Path, python_loop: bool):  # noqa: F811
    import json
    import os
    env = dict(os.environ)
    env.pop("SUBCONTACT_PYTHON_LOOP", None)
    env["SUBCONTACT_COMPILED_LOOP"] = "1"      # opt-in for now
    if python_loop:
        env["SUBCONTACT_PYTHON_LOOP"] = "1"
    p = subprocess.run([sys.executable, "-c", CHILD, str(ROOT / "scenarios" / "paper_setpoint.toml"),
                        str(fmus_dir), run, repr(h), repr(stop), algorithm, str(out), str(decimation)],
                       capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1]), np.load(out)


@pytest.mark.parametrize("run, algorithm, decimation", [("sliding_pd", "gauss-seidel", 1),
                                                         ("pd", "jacobi", 7)])
def test_compiled_loop_is_bit_identical_to_the_python_loop(fmus, tmp_path, run, algorithm, decimation):  # noqa: F811
    a_info, a = _run(fmus.dir, run, 5e-5, 0.1, algorithm, decimation, tmp_path / "c.npy", False)
    b_info, b = _run(fmus.dir, run, 5e-5, 0.1, algorithm, decimation, tmp_path / "p.npy", True)
    assert (a_info["executor"], b_info["executor"]) == ("compiled", "python")
    assert a.shape == b.shape and len(a) >= 2000 // decimation + 1
    assert np.array_equal(a, b)


def test_compiled_loop_fails_like_the_python_loop(fmus, tmp_path):  # noqa: F811
    """h = 1 ms breaks the force-loop bound: the plant diverges and its doStep fails; both loops stop at the
    same communication point with the same message and the same partial samples."""
    a_info, a = _run(fmus.dir, "sliding_pd", 1e-3, 0.5, "gauss-seidel", 1, tmp_path / "c.npy", False)
    b_info, b = _run(fmus.dir, "sliding_pd", 1e-3, 0.5, "gauss-seidel", 1, tmp_path / "p.npy", True)
    assert "error" in a_info, a_info
    assert a_info["executor"] == "compiled" and b_info["executor"] == "python"
    for key in ("error", "time", "steps"):
        assert a_info[key] == b_info[key], key
    assert "fmi2DoStep" in a_info["error"] and 0.0 < a_info["time"] < 0.5
    assert np.array_equal(a, b) and len(a) >= 1
