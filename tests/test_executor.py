"""The master's compiled step loop (cosim/_executor.py, the default) against its Python loop
(SUBCONTACT_COMPILED_LOOP=0): the same calls in the same order, so bit-identical results (every shipped
scenario's CSV files, single- and multi-rate, Gauss-Seidel and Jacobi, decimations that do not divide the
steps), the same failures (message, time, partial samples), and a clean fall-back with a reason."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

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
info["reason"] = m.executor_reason
print(json.dumps(info))
"""


def _run(fmus_dir, run, h, stop, algorithm, decimation, out: Path, python_loop: bool):  # noqa: F811
    import json
    import os
    env = dict(os.environ)
    env.pop("SUBCONTACT_PYTHON_LOOP", None)
    env.pop("SUBCONTACT_COMPILED_LOOP", None)      # the compiled loop is the default
    if python_loop:
        env["SUBCONTACT_COMPILED_LOOP"] = "0"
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


def test_a_diverged_run_keeps_its_last_finite_sample_whatever_the_decimation(fmus, tmp_path):  # noqa: F811
    """h = 1 ms, decimation 20: the plant's doStep fails at t = 0.012 s. Both loops keep the samples a
    decimation-1 run records at k = 0, 20, ... and its last finite one (t = 0.012 s), bit for bit (before:
    only t = 0)."""
    ref_info, ref = _run(fmus.dir, "sliding_pd", 1e-3, 0.5, "gauss-seidel", 1, tmp_path / "r.npy", False)
    k = np.arange(len(ref))
    expected = ref[(k % 20 == 0) | (k == len(ref) - 1)]
    assert ref_info["time"] == pytest.approx(ref[-1, 0]) and len(expected) >= 2
    for python_loop in (False, True):
        info, d = _run(fmus.dir, "sliding_pd", 1e-3, 0.5, "gauss-seidel", 20, tmp_path / "d.npy", python_loop)
        assert (info["error"], info["time"], info["steps"]) == (ref_info["error"], ref_info["time"], ref_info["steps"])
        assert np.array_equal(d, expected), (python_loop, d[:, 0], expected[:, 0])
        assert np.isfinite(d).all()


def test_the_python_loop_says_why_it_ran(fmus, tmp_path):  # noqa: F811
    info, _ = _run(fmus.dir, "pd", 5e-5, 0.001, "gauss-seidel", 1, tmp_path / "p.npy", True)
    assert info["executor"] == "python" and info["reason"] == "SUBCONTACT_COMPILED_LOOP=0"


SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))


def _cli(scenario: Path, out: Path, loop: str, *extra: str):
    import json
    import os
    env = {k: v for k, v in os.environ.items() if k not in ("SUBCONTACT_PYTHON_LOOP", "SUBCONTACT_COMPILED_LOOP")}
    if loop == "python":
        env["SUBCONTACT_COMPILED_LOOP"] = "0"
    p = subprocess.run([sys.executable, "-m", "subcontact", "run", str(scenario), "--out", str(out), "--quiet",
                        "--no-figures", *extra], capture_output=True, text=True, env=env, timeout=600, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert {s["performance"]["step_loop"] for s in summary.values()} == {loop}, summary
    return sorted(out.glob("*.csv"))


# the paper's set-point in the fast run; every other shipped scenario (two processes each) marked slow
@pytest.mark.parametrize("scenario, extra", [
    pytest.param(s, (), id=s.stem, marks=() if s.stem == "paper_setpoint" else pytest.mark.slow) for s in SCENARIOS] + [
    # multi-rate Jacobi with a decimation that does not divide the steps (the last sample still recorded)
    pytest.param(ROOT / "scenarios" / "realistic_setpoint.toml",
                 ("--set", 'experiment.algorithm="jacobi"', "--set", "experiment.decimation=7"),
                 id="realistic_setpoint-jacobi-decimation7", marks=pytest.mark.slow)])
def test_every_shipped_scenario_writes_the_same_csv_bytes_with_both_loops(fmus, tmp_path, scenario, extra):  # noqa: F811
    """Short horizons (0.03 s: 600 steps of 50 us, several 1 ms controller periods of the multi-rate
    scenario); the CSV files of the compiled loop and of the Python loop are the same bytes."""
    args = ("--stop", "0.03", "--fmus", str(fmus.dir), *extra)
    a = _cli(scenario, tmp_path / "compiled", "compiled", *args)
    b = _cli(scenario, tmp_path / "python", "python", *args)
    assert [f.name for f in a] == [f.name for f in b] and a
    for fa, fb in zip(a, b):
        ta, tb = fa.read_bytes(), fb.read_bytes()
        assert ta.count(b"\n") >= 5, fa           # a header and samples, not an empty file
        assert ta == tb, fa.name


def test_a_plan_the_compiled_loop_cannot_take_runs_in_python_with_a_reason(fmus, monkeypatch):  # noqa: F811
    """If the plan cannot be handed to C (here: the executor refuses it), the master runs its Python loop,
    says why, and the result is the same as the compiled one's."""
    from subcontact.cosim import _executor
    from subcontact.runner import closed_loop
    from subcontact.scenario import load_scenario
    monkeypatch.delenv("SUBCONTACT_COMPILED_LOOP", raising=False)
    monkeypatch.delenv("SUBCONTACT_PYTHON_LOOP", raising=False)
    from subcontact.cosim.master import Master
    scen = load_scenario(ROOT / "scenarios" / "paper_setpoint.toml")
    inst, con, rec = closed_loop(scen, scen.runs[0], fmus.dir)
    m = Master(inst, con, rec, warn=lambda msg: None)
    compiled = m.run(0.0, 0.005, 5e-5, decimation=3)
    if _executor.executor_library() is None:
        pytest.skip(f"no compiled loop here: {_executor.executor_unavailable()}")
    assert m.executor == "compiled" and m.executor_reason is None

    class Refuses:
        def __init__(self, *a, **k):
            raise ValueError("recorded views must be contiguous float64")

    monkeypatch.setattr(_executor, "CompiledLoop", Refuses)
    fallback = m.run(0.0, 0.005, 5e-5, decimation=3)
    assert m.executor == "python" and "cannot run compiled" in m.executor_reason
    assert "contiguous" in m.executor_reason
    assert np.array_equal(compiled.data, fallback.data) and len(fallback.data) == 100 // 3 + 2
