"""Process supervision with real processes: an FMU that never returns from doStep (a C ``for(;;)``), or
that kills its process (abort, a NULL dereference, ``_exit``), in `run` and `sweep`; signals sent from
the test. The misbehaving FMU is tests/data_src/c_force_controller.c compiled with -DMISBEHAVE: at its
first doStep at t >= 0.05 s it spins (k_i = 13), aborts (14), segfaults (15) or _exit(3)s (16)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import sysconfig
import time
import zipfile
from pathlib import Path

import pandas as pd
import pytest
from test_plugin import _scenario_without_runs
from test_plugin_c import SRC, _model_description

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def bad_fmu(tmp_path_factory) -> Path:
    import fmpy
    cc = shutil.which((sysconfig.get_config_var("CC") or "cc").split()[0]) or shutil.which("cc")
    assert cc is not None, "no C compiler (cc)"
    d = tmp_path_factory.mktemp("badfmu")
    so = d / "CForceController.so"
    r = subprocess.run([cc, "-shared", "-fPIC", "-O2", "-std=c99", "-DMISBEHAVE", "-Wall", "-Wno-unused-parameter",
                        f"-I{Path(fmpy.__file__).parent / 'c-code'}", str(SRC), "-o", str(so), "-lm"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    fmu = d / "Misbehaving.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", _model_description())
        z.write(so, "binaries/linux64/CForceController.so")
    return fmu


def _scenario(tmp_path: Path, fmu: Path, k_i: float) -> Path:
    p = tmp_path / f"s_{k_i:g}.toml"
    p.write_text(_scenario_without_runs() + f"""
[[runs]]
name = "c"
controller = {{ fmu = "{fmu.as_posix()}", parameters = {{ k_i = {k_i!r} }} }}
""")
    return p


def _env(tmp_path: Path) -> dict:
    t = tmp_path / "tmpdir"
    t.mkdir(exist_ok=True)
    return {**os.environ, "TMPDIR": str(t)}


def _ours_in_tmp(tmp_path: Path) -> list[str]:
    return sorted(n for n in os.listdir(tmp_path / "tmpdir") if n.startswith("subcontact-"))


def _children(pid: int) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = Path(f"/proc/{d}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _cli(*args) -> list[str]:
    return [sys.executable, "-m", "subcontact", *args]


def test_run_timeout_fails_the_hung_run_naming_the_instance(tmp_path, fmus, bad_fmu):  # noqa: F811
    """A C controller spinning in doStep: `run --timeout 8` ends with exit 1 and the reason naming the
    instance, its FMU file, the call and the time; nothing is published, no stage or temp dir is left.
    (Before: no --timeout; the run hung until SIGKILL.)"""
    scen = _scenario(tmp_path, bad_fmu, 13.0)
    out = tmp_path / "o"
    t0 = time.monotonic()
    # 8 s: the limit counts the FMUs' loading too, which takes seconds on a loaded machine
    r = subprocess.run(_cli("run", str(scen), "--set", "experiment.stop=0.3", "--timeout", "8", "--out", str(out),
                            "--fmus", str(fmus.dir), "--quiet"), capture_output=True, text=True, timeout=120,
                       env=_env(tmp_path), cwd=tmp_path)
    elapsed = time.monotonic() - t0
    assert r.returncode == 1, r.stderr
    assert "timeout after 8 s" in r.stderr and "instance 'controller'" in r.stderr, r.stderr
    assert str(bad_fmu) in r.stderr and "fmi2DoStep at t = 0.05 s" in r.stderr, r.stderr
    assert not out.exists() and not any(n.startswith(".o.partial") for n in os.listdir(tmp_path))
    assert _ours_in_tmp(tmp_path) == []
    print(f"run --timeout 8: exit after {elapsed:.2f} s (interpreter start included)")


def test_run_second_sigterm_ends_a_hung_run_and_keeps_the_previous_results(tmp_path, fmus, bad_fmu):  # noqa: F811
    """The first SIGTERM cannot be acted on inside a doStep that never returns; the second ends the run
    at once: exit 143, the previous results byte for byte as they were, stage and temp dirs removed."""
    out = tmp_path / "o"
    good = _scenario(tmp_path, bad_fmu, 50.0)
    r = subprocess.run(_cli("run", str(good), "--set", "experiment.stop=0.1", "--out", str(out), "--fmus",
                            str(fmus.dir), "--quiet"), capture_output=True, text=True, timeout=120, env=_env(tmp_path))
    assert r.returncode == 0, r.stderr
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    proc = subprocess.Popen(_cli("run", str(_scenario(tmp_path, bad_fmu, 13.0)), "--set", "experiment.stop=0.3",
                                 "--out", str(out), "--fmus", str(fmus.dir), "--quiet"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(tmp_path))
    try:
        t_end = time.monotonic() + 60
        while time.monotonic() < t_end and not any(n.startswith(".o.partial") for n in os.listdir(tmp_path)):
            time.sleep(0.05)
        time.sleep(3.0)                      # in the spinning doStep (t = 0.05 s is reached at once)
        proc.send_signal(signal.SIGTERM)
        time.sleep(1.0)
        if proc.poll() is not None:
            pytest.skip("the first signal arrived before the run reached the hung doStep (machine too slow)")
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        dt = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    assert "SIGTERM again: stopped at once" in err and "previous results" in err, err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not any(n.startswith(".o.partial") for n in os.listdir(tmp_path))
    assert _ours_in_tmp(tmp_path) == []
    print(f"second SIGTERM to exit: {dt:.3f} s")


def test_sweep_worker_deaths_are_failed_rows_and_the_sweep_goes_on(tmp_path, fmus, bad_fmu):  # noqa: F811
    """abort(), a NULL dereference and _exit(3) in a user FMU, each in one run of a sweep of 6 on 2
    workers: every row is in the table (3 completed, 3 failed naming the signal or status and the FMU
    file), exit 0. (Before: BrokenProcessPool traceback, no table.)"""
    base = _scenario(tmp_path, bad_fmu, 50.0)
    sw = tmp_path / "sw.toml"
    sw.write_text(f"""[sweep]
name = "bad"
scenario = "{base.as_posix()}"
set = ["experiment.stop=0.3"]
[grid]
"runs.0.controller.parameters.k_i" = [50.0, 14.0, 15.0, 16.0, 51.0, 52.0]
""")
    out = tmp_path / "so"
    r = subprocess.run(_cli("sweep", str(sw), "--out", str(out), "--fmus", str(fmus.dir), "--workers", "2",
                            "--quiet", "--no-plots"), capture_output=True, text=True, timeout=300, env=_env(tmp_path))
    assert r.returncode == 0, r.stderr
    df = pd.read_parquet(out / "table.parquet").set_index("runs.0.controller.parameters.k_i")
    assert len(df) == 6 and df["hash"].is_unique
    assert list(df.loc[[50.0, 51.0, 52.0], "status"]) == ["completed"] * 3
    msgs = df.loc[[14.0, 15.0, 16.0], "message"].tolist()
    assert (df.loc[[14.0, 15.0, 16.0], "status"] == "failed").all()
    for m, how in zip(msgs, ("killed by SIGABRT", "killed by SIGSEGV", "exited with status 3")):
        assert how in m and str(bad_fmu) in m, m
    # the completed rows are the runs a fresh sweep of them gives (the replaced workers changed nothing)
    assert (df.loc[[50.0, 51.0, 52.0], "steps"] == 6000).all()
    assert _ours_in_tmp(tmp_path) == []


def test_sweep_timeout_is_a_failed_row_and_the_worker_is_replaced(tmp_path, fmus, bad_fmu):  # noqa: F811
    base = _scenario(tmp_path, bad_fmu, 50.0)
    sw = tmp_path / "sw.toml"
    sw.write_text(f"""[sweep]
name = "hang"
scenario = "{base.as_posix()}"
set = ["experiment.stop=0.3"]
[grid]
"runs.0.controller.parameters.k_i" = [13.0, 50.0, 51.0, 52.0]
""")
    out = tmp_path / "so"
    r = subprocess.run(_cli("sweep", str(sw), "--out", str(out), "--fmus", str(fmus.dir), "--workers", "2",
                            "--timeout", "2", "--quiet", "--no-plots"), capture_output=True, text=True, timeout=300,
                       env=_env(tmp_path))
    assert r.returncode == 0, r.stderr
    df = pd.read_parquet(out / "table.parquet").set_index("runs.0.controller.parameters.k_i")
    assert len(df) == 4 and list(df.loc[[50.0, 51.0, 52.0], "status"]) == ["completed"] * 3
    m = df.loc[13.0, "message"]
    assert df.loc[13.0, "status"] == "failed" and "timeout after 2 s" in m and "instance 'controller'" in m, m
    assert "fmi2DoStep at t = 0.05 s" in m and str(bad_fmu) in m, m
    assert _ours_in_tmp(tmp_path) == []
    print(f"sweep --timeout 2: the hung row reported after {df.loc[13.0, 'task_time_s']:.3f} s of its run")


def test_sigkill_of_a_sweep_leaves_no_worker_and_a_later_sweep_removes_its_temp_dirs(tmp_path, fmus, bad_fmu):  # noqa: F811
    """SIGKILL of a sweep whose workers spin in an FMU: the workers die with it (before: both lived on
    with parent pid 1, forever), and the next sweep removes the temporary directories it left."""
    base = _scenario(tmp_path, bad_fmu, 13.0)
    sw = tmp_path / "sw.toml"
    sw.write_text(f"""[sweep]
name = "hang"
scenario = "{base.as_posix()}"
set = ["experiment.stop=0.3"]
[grid]
"runs.0.controller.parameters.k_i" = [13.0, 13.0000001]
""".replace("13.0000001", "13.0, 50.0").replace("[13.0, 13.0, 50.0]", "[13.0, 50.0]"))
    out = tmp_path / "so"
    proc = subprocess.Popen(_cli("sweep", str(sw), "--out", str(out), "--fmus", str(fmus.dir), "--workers", "2",
                                 "--quiet", "--no-plots"), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=_env(tmp_path))
    try:
        t_end = time.monotonic() + 60
        kids = []
        while time.monotonic() < t_end and proc.poll() is None:
            kids = _children(proc.pid)
            if len(kids) >= 2 and (out / "rows.jsonl").is_file() and (out / "rows.jsonl").read_text():
                break                           # the good run finished; the other worker spins
            time.sleep(0.1)
        assert len(kids) >= 2, kids
        proc.kill()
        proc.wait(timeout=30)
        t_end = time.monotonic() + 30
        while time.monotonic() < t_end and any(_alive(k) for k in kids):
            time.sleep(0.05)
        orphans = [k for k in kids if _alive(k)]
    finally:
        if proc.poll() is None:
            proc.kill()
    for k in orphans:
        os.kill(k, signal.SIGKILL)
    assert orphans == []
    left = _ours_in_tmp(tmp_path)
    assert left and all(f"-{proc.pid}-" in n or any(f"-{k}-" in n for k in kids) for n in left), left
    r = subprocess.run(_cli("sweep", str(sw), "--out", str(tmp_path / "other"), "--fmus", str(fmus.dir),
                            "--workers", "2", "--timeout", "5", "--quiet", "--no-plots"),
                       capture_output=True, text=True, timeout=300, env=_env(tmp_path))
    assert r.returncode == 0, r.stderr
    assert _ours_in_tmp(tmp_path) == []


@pytest.mark.parametrize("how", ["SIGINT twice", "SIGINT to the group", "SIGTERM"])
def test_crosscheck_interrupted_while_ecos_runs_leaves_no_temp_dir(tmp_path, fmus, how):  # noqa: F811
    """Ctrl-C pressed twice (the second during the clean-up), Ctrl-C (SIGINT to the process group) or
    SIGTERM to crosscheck while its ecos process runs: the tool process is ended and waited for before
    the directories are removed, and a second interrupt does not cut the removal short, so nothing stays
    in TMPDIR (before: the second SIGINT interrupted shutil.rmtree, 2-4 MB left each time)."""
    setpoint = REPO / "scenarios" / "paper_setpoint.toml"
    proc = subprocess.Popen(_cli("crosscheck", str(setpoint), "--tools", "ecos", "--stop", "0.5", "--out",
                                 str(tmp_path / "cc" / "cc.json"), "--fmus", str(fmus.dir), "--quiet"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(tmp_path),
                            start_new_session=True)
    try:
        t_end = time.monotonic() + 240
        tool = None
        while time.monotonic() < t_end and proc.poll() is None and tool is None:
            for k in _children(proc.pid):
                try:
                    if b"subcontact.crosscheck\0ecos" in Path(f"/proc/{k}/cmdline").read_bytes():
                        tool = k
                except OSError:
                    pass
            time.sleep(0.02)
        if tool is None:
            pytest.skip("the ecos process was not seen (finished before the test looked)")
        time.sleep(0.3)                     # the tool is unzipping the FMUs or stepping
        if how == "SIGINT to the group":
            os.killpg(proc.pid, signal.SIGINT)
        elif how == "SIGTERM":
            proc.send_signal(signal.SIGTERM)
        else:
            proc.send_signal(signal.SIGINT)
            time.sleep(0.3)
            proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode != 0, err
    assert not _alive(tool)
    assert os.listdir(tmp_path / "tmpdir") == [], err


def _sweep_file(tmp_path: Path, fmu: Path, values: str) -> Path:
    base = _scenario(tmp_path, fmu, 50.0)
    sw = tmp_path / "sw.toml"
    sw.write_text(f"""[sweep]
name = "hang"
scenario = "{base.as_posix()}"
set = ["experiment.stop=0.3"]
[grid]
"runs.0.controller.parameters.k_i" = [{values}]
""")
    return sw


def _wait_for_rows(proc, journal: Path, n: int, seconds: float = 120.0):
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end and proc.poll() is None:
        if journal.is_file() and journal.read_text().count("\n") >= n:
            return True
        time.sleep(0.05)
    return False


def test_sigterm_ends_a_sweep_whose_worker_is_hung(tmp_path, fmus, bad_fmu):  # noqa: F811
    """One SIGTERM ends a sweep with a worker spinning in an FMU (before: the pool's shutdown waited for
    it forever): exit 143, no worker left, the finished row in the table, no temporary directory."""
    sw = _sweep_file(tmp_path, bad_fmu, "13.0, 50.0")
    out = tmp_path / "so"
    proc = subprocess.Popen(_cli("sweep", str(sw), "--out", str(out), "--fmus", str(fmus.dir), "--workers", "2",
                                 "--quiet", "--no-plots"), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=_env(tmp_path))
    try:
        assert _wait_for_rows(proc, out / "rows.jsonl", 1), proc.stderr.read() if proc.poll() is not None else ""
        kids = _children(proc.pid)
        proc.send_signal(signal.SIGTERM)
        t0 = time.monotonic()
        _, err = proc.communicate(timeout=60)
        dt = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143 and "terminated (SIGTERM)" in err, err
    assert not any(_alive(k) for k in kids)
    df = pd.read_parquet(out / "table.parquet")
    assert list(df["runs.0.controller.parameters.k_i"]) == [50.0] and list(df["status"]) == ["completed"]
    assert _ours_in_tmp(tmp_path) == []
    print(f"sweep, SIGTERM to exit: {dt:.3f} s")


def test_second_sigint_ends_an_in_process_sweep_stuck_in_an_fmu(tmp_path, fmus, bad_fmu):  # noqa: F811
    """--workers 1 runs in the sweep's own process: the first SIGINT waits for the FMU (and says so), the
    second ends the sweep at once, exit 130; the finished row is in the journal and the next sweep (with
    a timeout) resumes from it."""
    sw = _sweep_file(tmp_path, bad_fmu, "50.0, 13.0")
    out = tmp_path / "so"
    cmd = _cli("sweep", str(sw), "--out", str(out), "--fmus", str(fmus.dir), "--workers", "1", "--quiet",
               "--no-plots")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(tmp_path))
    try:
        assert _wait_for_rows(proc, out / "rows.jsonl", 1)
        time.sleep(2.0)                                  # into the second run's spinning doStep
        proc.send_signal(signal.SIGINT)
        time.sleep(3.0)
        if proc.poll() is not None:
            pytest.skip("the first signal arrived before the run reached the hung doStep (machine too slow)")
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        dt = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "waiting for an FMU's call to return" in err and "SIGINT again: stopped at once" in err, err
    assert _ours_in_tmp(tmp_path) == []
    r = subprocess.run(cmd + ["--timeout", "1"], capture_output=True, text=True, timeout=300, env=_env(tmp_path))
    assert r.returncode == 0, r.stderr
    assert "ran 1 now, 1 already in the table" in r.stdout, r.stdout
    df = pd.read_parquet(out / "table.parquet").set_index("runs.0.controller.parameters.k_i")
    assert df.loc[50.0, "status"] == "completed" and df.loc[13.0, "status"] == "failed"
    assert "timeout after 1 s" in df.loc[13.0, "message"]
    print(f"in-process sweep, second SIGINT to exit: {dt:.3f} s")


SLEEPER = '''
import time

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Sleeper(Fmi2Slave):
    """A controller that outputs nothing but sleeps in its first doStep at t >= 0.05 s if nap > 0."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.nap = 0.0
        self.register_variable(Real("nap", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.q = {}
        for n in ("x", "y", "z", "phi", "theta", "psi"):
            self.q[n] = 0.0
            self.register_variable(Real("q." + n, causality=Fmi2Causality.input,
                                        getter=lambda n=n: self.q[n], setter=lambda v, n=n: self.q.__setitem__(n, v)))
        for n in ("X", "Y", "Z", "K", "M", "N"):
            self.register_variable(Real("u." + n, causality=Fmi2Causality.output, getter=lambda: 0.0))

    def do_step(self, current_time, step_size):
        if self.nap > 0 and current_time >= 0.05:
            time.sleep(self.nap)
        return True
'''


def test_run_timeout_with_a_python_fmu_sleeping_in_do_step(tmp_path, fmus):  # noqa: F811
    """A pythonfmu controller in time.sleep(3600) inside doStep: --timeout 8 ends the run (exit 1,
    "timeout after 2 s" naming the instance and the FMU), nothing published, no temp dir left."""
    script = tmp_path / "sleeper.py"
    script.write_text(SLEEPER)
    r = subprocess.run([str(Path(sys.executable).parent / "pythonfmu"), "build", "-f", str(script), "-d", str(tmp_path)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    fmu = tmp_path / "Sleeper.fmu"
    scen = tmp_path / "sleep.toml"
    scen.write_text(_scenario_without_runs() + f"""
[[runs]]
name = "nap"
controller = {{ fmu = "{fmu.as_posix()}", parameters = {{ nap = 3600.0 }} }}
""")
    out = tmp_path / "o"
    r = subprocess.run(_cli("run", str(scen), "--set", "experiment.stop=0.3", "--timeout", "8", "--out", str(out),
                            "--fmus", str(fmus.dir), "--quiet"), capture_output=True, text=True, timeout=120,
                       env=_env(tmp_path))
    assert r.returncode == 1, r.stderr
    assert "timeout after 8 s" in r.stderr and "instance 'controller'" in r.stderr and str(fmu) in r.stderr, r.stderr
    assert r.stderr.rstrip().splitlines()[-1].startswith("subcontact: error: run 'nap'"), r.stderr
    assert not out.exists() and _ours_in_tmp(tmp_path) == []


def test_timeout_from_python_stops_a_slow_run_between_steps(tmp_path, fmus):  # noqa: F811
    """In a caller's process the limit stops a run at its next check (a chunk of 1000 steps) with
    RunTimeout naming the run, the instance and t < stop; the results directory is not created and the
    process goes on."""
    from subcontact.cosim.master import MasterError
    from subcontact.runner import run_scenario
    from subcontact.scenario import load_scenario
    scen = load_scenario(REPO / "scenarios" / "paper_setpoint.toml",
                         overrides=["experiment.timeout=0.05", "experiment.stop=60.0"])
    out = tmp_path / "o"
    with pytest.raises(MasterError) as ei:          # every run failed: nothing is published
        run_scenario(scen, out, fmu_dir=fmus.dir, quiet=True, figures=False)
    msg = str(ei.value)
    assert msg.count("timeout after 0.05 s, stopped ") == len(scen.runs) == 2, msg
    assert f"run '{scen.runs[0].name}' of " in msg and f"run '{scen.runs[1].name}' of " in msg, msg
    for part in msg.split("timeout after 0.05 s, stopped ")[1:]:
        t = float(part.split("at t = ", 1)[1].split()[0])
        assert 0.0 < t < 60.0
    assert not out.exists()
