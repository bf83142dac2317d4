"""The one run path: subcontact.run keeps its results in memory (no file anywhere), equals the CLI's
published CSV number for number, and the single run function reports its status as data."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent

_CHILD = r"""
import json, os, sys, tempfile
tempfile.gettempdir()        # Python's own probe of TMPDIR (a file created and removed) happens before the hook
written = []
def audit(event, args):
    # every file or directory this process creates, opens for writing, renames or removes
    if event == "open" and args[0] is not None and not isinstance(args[0], int):
        mode, flags = args[1] or "", args[2] or 0
        if any(c in mode for c in "wax+") or flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
            written.append(("open", str(args[0])))
    elif event == "os.mkdir" and not os.path.exists(args[0]):
        written.append((event, str(args[0])))
    elif event in ( "os.rename", "os.replace", "os.remove", "os.rmdir", "os.symlink", "os.link"):
        written.append((event, str(args[0])))
sys.addaudithook(audit)
import subcontact
res = subcontact.run("paper_setpoint", overrides={"experiment.stop": 0.05}, fmu_dir=sys.argv[1])
extracted = os.path.join(os.environ["TMPDIR"], "subcontact-fmu-")
left = sorted(n for n in os.listdir(os.environ["TMPDIR"]) if not n.startswith("subcontact-fmu-"))
from subcontact.accel import cache_dir
cache = str(cache_dir()) + os.sep             # the per-user build cache (compiled modules, the step loop)
written = [w for w in written if not w[1].startswith((extracted, cache)) and w[1] != os.devnull]
df = res["sliding_pd"].data
print(json.dumps({"written": written, "cwd": os.listdir("."), "tmp_during": left, "directory": res.directory,
                  "columns": list(df.columns), "time": df.index.tolist(), "rows": df.to_numpy().tolist(),
                  "summary": res["sliding_pd"].summary, "units": df.attrs["units"]}))
"""


def _child(code: str, fmu_dir: Path, tmp: Path, cwd: Path):
    env = dict(os.environ, TMPDIR=str(tmp))
    return subprocess.run([sys.executable, "-c", code, str(fmu_dir)], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=600)


def test_run_writes_no_file_and_equals_the_cli_csv(fmus, tmp_path):
    """subcontact.run with TMPDIR and the working directory at empty directories: both stay empty (the
    unzipped FMUs, a per-process cache, are the only thing in TMPDIR while the process lives, and go
    with it), and the process creates, writes, renames or removes no other file anywhere but the per-user build
    cache (audit hook); its DataFrame holds exactly the doubles of the CLI's CSV, its summary summary.json's."""
    tmp, cwd = tmp_path / "tmp", tmp_path / "cwd"
    tmp.mkdir()
    cwd.mkdir()
    r = _child(_CHILD, fmus.dir, tmp, cwd)
    assert r.returncode == 0, r.stderr[-3000:]
    got = json.loads(r.stdout.splitlines()[-1])
    assert got["written"] == []                      # not even a temporary file, anywhere
    assert got["cwd"] == [] and got["tmp_during"] == [] and got["directory"] is None
    assert os.listdir(cwd) == [] and os.listdir(tmp) == []

    out = tmp_path / "cli"
    c = subprocess.run([sys.executable, "-m", "subcontact", "run", "paper_setpoint", "--set",
                        "experiment.stop=0.05", "--fmus", str(fmus.dir), "--out", str(out), "--no-figures",
                        "--quiet"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert c.returncode == 0, c.stderr[-3000:]
    lines = (out / "sliding_pd.csv").read_text().splitlines()
    header, csv = lines[0].split(","), np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    assert header == ["time"] + got["columns"]
    assert len(csv) == round(0.05 / 5e-5) // 20 + 1 == len(got["rows"])       # decimation 20, t = 0 .. 0.05
    assert np.array_equal(csv[:, 0], np.array(got["time"]))
    assert np.array_equal(csv[:, 1:], np.array(got["rows"]))
    summary = json.loads((out / "summary.json").read_text())["sliding_pd"]
    perf = ("performance",)
    assert {k: v for k, v in summary.items() if k not in perf} == \
        {k: v for k, v in got["summary"].items() if k not in perf}
    units = json.loads((out / "metadata.json").read_text())["units"]
    assert got["units"] == {c: units[c] for c in got["columns"]}
    assert got["units"]["lambda"] == "N" and got["units"]["q.theta"] == "rad" and got["units"]["u.M"] == "N.m"


def test_status_is_data_and_a_divergence_keeps_its_samples(fmus):
    """A step past the sliding PD's sampled force-loop bound diverges (as test_cli_habits' run): the run function does not raise, its
    outcome says DIVERGED (kept with allow_unstable_step) or FAILED (without), the reason names the
    non-finite values, and the samples before the divergence are finite and end before the stop."""
    import subcontact
    from subcontact.cosim.outcome import Status
    from subcontact.pipeline import simulate_run

    scen = subcontact.load("paper_setpoint", overrides={"experiment.step": 2e-4, "experiment.stop": 0.1,
                                                        "experiment.allow_unstable_step": True})
    run = next(r for r in scen.runs if r.name == "sliding_pd")
    kept = simulate_run(scen, run, fmus.dir, keep_diverged=True)
    assert kept.status is Status.DIVERGED and kept.status == "diverged"
    assert kept.diverged_at is not None and 0.0 < kept.diverged_at < 2.0
    assert "diverg" in kept.reason or "non-finite" in kept.reason
    assert len(kept.result.data) >= 2 and np.isfinite(kept.result.data).all()
    assert kept.result.data[-1, 0] < kept.diverged_at + 1e-12
    assert kept.summary["status"].startswith(f"diverged at t = {kept.diverged_at:.9g} s: ")
    failed = simulate_run(scen, run, fmus.dir, keep_diverged=False)
    assert failed.status is Status.FAILED and failed.error is not None
    assert failed.summary["status"].startswith("failed at t = ")


def test_a_completed_run_is_completed_and_the_system_immutable(fmus):
    import dataclasses

    import subcontact
    from subcontact.assembly import assemble
    from subcontact.cosim.outcome import Status
    from subcontact.pipeline import simulate_run

    scen = subcontact.load("paper_setpoint", overrides={"experiment.stop": 0.01})
    system = assemble(scen, scen.runs[0], fmus.dir)
    with pytest.raises(dataclasses.FrozenInstanceError):
        system.record = ()                                   # type: ignore[misc]
    with pytest.raises(TypeError):
        system.roles["plant"] = "x"
    out = simulate_run(scen, scen.runs[0], fmus.dir, system=system)
    assert out.status is Status.COMPLETED and out.reason == "" and out.diverged_at is None
    assert out.result.data[-1, 0] == pytest.approx(0.01, abs=1e-12)
    assert out.units["lambda"] == "N" and out.units["time"] == "s"


def test_ctrl_c_during_the_steps_is_an_interrupted_outcome(fmus):
    """SIGINT during the step loop: the run function raises a KeyboardInterrupt (as before, so the CLI
    publishes nothing) that carries the INTERRUPTED outcome with the samples before the signal: finite,
    on the step grid, ending before the scenario's stop."""
    import signal
    import threading

    import subcontact
    from subcontact.cosim.outcome import Status
    from subcontact.pipeline import RunInterrupted, simulate_run

    scen = subcontact.load("paper_setpoint", overrides={"experiment.stop": 60.0})
    run = scen.runs[0]
    timer = threading.Timer(3.0, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt) as info:
            simulate_run(scen, run, fmus.dir)
    finally:
        timer.cancel()
    assert isinstance(info.value, RunInterrupted)
    out = info.value.outcome
    assert out.status is Status.INTERRUPTED and out.summary["status"].startswith("interrupted at t = ")
    t = out.result.data[:, 0]
    assert 1 <= len(t) and t[-1] < 60.0 and np.isfinite(out.result.data).all()
    k = np.round(t / (scen.step * scen.decimation))
    assert np.allclose(t[:-1], k[:-1] * scen.step * scen.decimation, rtol=0, atol=1e-12)


def test_one_transient_rule_and_one_settling_time():
    """The transient is half the simulated interval at most, measured on the stop actually used; the one
    settling time gives the summary's absolute time and the contact report's time after a start, against
    the analytic first passage of an exponential: |e| = 170 exp(-t / 0.05) <= 3.4 N from t = 0.05 ln 50."""
    import math

    import subcontact
    from subcontact.metrics import after_transient, settling_time, transient_used

    scen = subcontact.load("paper_setpoint")              # outputs.transient = 0.5, stop 5 s
    assert transient_used(scen) == 0.5
    assert transient_used(scen, 0.4) == pytest.approx(0.2, abs=1e-15)   # a run cut at 0.4 s
    t = np.arange(0, 1.0 + 1e-12, 1e-3)
    e = 170.0 * np.exp(-t / 0.05)
    t_pass = 0.05 * math.log(50.0)                          # 0.19560 s
    first = t[t > t_pass][0]                               # the first sample inside the band for good
    assert settling_time(t, e, 3.4) == pytest.approx(first, abs=1e-12)
    assert settling_time(t, e, 3.4, t_from=0.1) - 0.1 == pytest.approx(first - 0.1, abs=1e-12)
    assert settling_time(t, e, 3.4, t_from=0.5) == 0.5     # inside the band already at its start
    assert math.isnan(settling_time(t, np.cos(40 * t), 0.5))
    mode = (t >= 0.3).astype(float)                        # the supervisor switches to push at 0.3 s
    after = after_transient({"time": t, "mode": mode}, 0.2)
    assert t[after][0] == pytest.approx(0.5, abs=1e-12)
    assert t[after_transient({"time": t}, 0.2)][0] == pytest.approx(0.2, abs=1e-12)
