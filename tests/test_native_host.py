"""The FMUs in a native FMI host: tests/native/host.c, a C program that loads the FMUs' shared libraries
with dlopen as Simulink, Dymola or OMSimulator do, with no Python of its own, NO LD_PRELOAD, no
PYTHONPATH and no PYTHONHOME (our FMI layer, subcontact/fmi2c/, finds and starts Python itself).

Checked against independent expectations: the master's results for the same scenario (bit for bit),
the FMI 2.0 status rules (every bad call fmi2Error, the host alive), resident memory, exit statuses.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from urllib.parse import quote

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "native"))
from plan import compile_host, write_plan  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "scenarios" / "paper_setpoint.toml"
STOP = 0.1           # s: 2000 steps of 50 us, every FMU exercised on the paper loop
SHORT_STOP = 0.005   # s: 100 steps, for the many-runs and URI tests
RUNS = 100           # native-host runs per FMU kind (compiled, pure Python) in the no-abort test


def clean_env(**extra) -> dict:
    """The environment of a user's native tool: no LD_PRELOAD, PYTHONPATH, PYTHONHOME, and no venv on PATH."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "SUBCONTACT_LIBPYTHON",
                        "SUBCONTACT_PYTHON")}
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep)
                                  if p and not Path(p, "python3").exists()) or "/usr/bin:/bin"
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    return compile_host(tmp_path_factory.mktemp("host"))


@pytest.fixture(scope="module")
def pure_fmus(tmp_path_factory):
    from subcontact.build import build_all
    out = tmp_path_factory.mktemp("pure_fmus")
    return {k: Path(v) for k, v in build_all(out, pure=True).items()}


def _loop(fmu_dir: Path, run_name: str, stop: float):
    from subcontact.runner import closed_loop
    from subcontact.scenario import load_scenario
    from subcontact.timegrid import whole_steps
    scen = load_scenario(SCENARIO)
    run = next(r for r in scen.runs if r.name == run_name)
    instances, con, record = closed_loop(scen, run, fmu_dir)
    return scen, instances, con, record, whole_steps(scen.start, stop, scen.step)


def _plan(tmp: Path, fmu_dir: Path, stop: float = STOP, run_name: str = "sliding_pd", with_pd: bool = True,
          uri=None) -> tuple[Path, object]:
    """The paper loop's plan (reference -> sliding PD -> plant), plus an unconnected PDController instance
    so that the paper loop's four FMUs are all loaded by one host process."""
    from subcontact.cosim.master import Instance
    scen, instances, con, record, n = _loop(fmu_dir, run_name, stop)
    if with_pd:
        instances = instances + [Instance("pd_alone", Path(fmu_dir) / "PDController.fmu", {})]
    plan = tmp / "plan.txt"
    write_plan(plan, instances, con, record, scen.start, scen.step, n, tmp / "unzipped", scen.algorithm)
    if uri is not None:
        text = plan.read_text().splitlines()
        for j, line in enumerate(text):
            if line.startswith("instance "):
                parts = line.split(" ")
                parts[2] = uri(Path(parts[1]).parent.parent.parent / "resources")
                text[j] = " ".join(parts)
        plan.write_text("\n".join(text) + "\n")
    return plan, (scen, instances, con, record, n)


def _master(fmu_dir: Path, run_name: str, stop: float) -> np.ndarray:
    from subcontact.cosim.master import Master
    scen, instances, con, record, _ = _loop(fmu_dir, run_name, stop)
    return Master(instances, con, record, algorithm=scen.algorithm).run(scen.start, stop, scen.step).data


def _run_host(host, *args, env=None, timeout=300):
    return subprocess.run([str(host), *map(str, args)], capture_output=True, text=True, timeout=timeout,
                          env=env or clean_env())


def _read(out: Path) -> np.ndarray:
    return np.loadtxt(out, delimiter=",", ndmin=2)


@pytest.fixture(scope="module")
def master_paper(fmus):  # noqa: F811
    return _master(fmus.dir, "sliding_pd", STOP)


def test_paper_loop_bit_identical_to_the_master_without_preload(host, fmus, master_paper, tmp_path):  # noqa: F811
    plan, _ = _plan(tmp_path, fmus.dir)
    proc = _run_host(host, "run", plan, tmp_path / "out.csv")
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = _read(tmp_path / "out.csv")
    assert got.shape == master_paper.shape == (2001, master_paper.shape[1])
    assert np.array_equal(got, master_paper)          # every sample, every column, bit for bit
    assert abs(got[-1, 0] - STOP) < 1e-12


def test_pd_run_bit_identical(host, fmus, tmp_path):  # noqa: F811
    plan, _ = _plan(tmp_path, fmus.dir, stop=0.02, run_name="pd", with_pd=False)
    proc = _run_host(host, "run", plan, tmp_path / "out.csv")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert np.array_equal(_read(tmp_path / "out.csv"), _master(fmus.dir, "pd", 0.02))


def test_two_host_threads_drive_two_loops_at_once(host, fmus, master_paper, tmp_path):  # noqa: F811
    """Two threads of the host, each with its own instances of the paper loop's four FMUs, step at the same time (each
    thread gets a persistent Python thread state); both give the single-threaded result."""
    plan, _ = _plan(tmp_path, fmus.dir)
    proc = _run_host(host, "run", plan, tmp_path / "out.csv", 2)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for k in (0, 1):
        assert np.array_equal(_read(tmp_path / f"out.csv.{k}"), master_paper), k


@pytest.mark.parametrize("form", ["file:///p", "file:/p", "file://localhost/p", "percent-encoded"])
def test_every_resource_uri_form(host, fmus, tmp_path, form):  # noqa: F811
    """FMI 2.0 allows every file URI form of RFC 8089; the path here needs encoding (a space, a '%')."""
    def uri(resources: Path) -> str:
        link = tmp_path / "dir with space %41" / resources.parent.name
        link.parent.mkdir(exist_ok=True)
        link.symlink_to(resources.parent, target_is_directory=True)
        s = str(link / "resources")
        return {"file:///p": "file://" + quote(s), "file:/p": "file:" + quote(s),
                "file://localhost/p": "file://localhost" + quote(s),
                "percent-encoded": "file://" + "".join(ch if ch.isalnum() or ch == "/" else f"%{ord(ch):02x}"
                                                       for ch in s)}[form]
    plan, _ = _plan(tmp_path, fmus.dir, stop=SHORT_STOP, with_pd=False, uri=uri)
    uris = [ln.split()[2] for ln in plan.read_text().splitlines() if ln.startswith("instance ")]
    assert all("%2541" in u or "%2541" in u.lower() for u in uris), uris
    proc = _run_host(host, "run", plan, tmp_path / "out.csv")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert np.array_equal(_read(tmp_path / "out.csv"), _master(fmus.dir, "sliding_pd", SHORT_STOP))


def _edit_config(unzipped: Path, **values):
    cfg = unzipped / "resources" / "subcontact_fmi2c.txt"
    lines = dict(ln.split("=", 1) for ln in cfg.read_text().splitlines() if "=" in ln)
    lines.update(values)
    cfg.write_text("".join(f"{k}={v}\n" for k, v in lines.items()))


def _unzipped_dirs(plan: Path) -> list[Path]:
    return [Path(ln.split()[1]).parent.parent.parent for ln in plan.read_text().splitlines()
            if ln.startswith("instance ")]


def test_no_python_found_is_a_logged_null_instance(host, fmus, tmp_path):  # noqa: F811
    plan, _ = _plan(tmp_path, fmus.dir, stop=SHORT_STOP, with_pd=False)
    for d in _unzipped_dirs(plan):
        _edit_config(d, libpython="/nonexistent/libpython3.99.so", python="/nonexistent/python3")
    proc = _run_host(host, "run", plan, tmp_path / "out.csv",
                     env=clean_env(HOST_VERBOSE="1", SUBCONTACT_LIBPYTHON="/nowhere/libpython.so",
                                   PATH="/nonexistent-bin"))
    assert proc.returncode == 3, (proc.returncode, proc.stderr[-2000:])   # the host's "NULL instance" exit
    assert "fmi2Instantiate returned NULL" in proc.stderr
    msg = proc.stderr
    # the log says what was tried, in order
    assert "cannot start Python" in msg
    for tried in ("/nowhere/libpython.so", "/nonexistent/libpython3.99.so", "python3 on PATH"):
        assert tried in msg, msg[-2000:]


@pytest.mark.parametrize("how", ["SUBCONTACT_LIBPYTHON", "python3 on PATH"])
def test_python_found_without_the_recorded_one(host, fmus, tmp_path, how):  # noqa: F811
    import sysconfig
    from subcontact.fmi2c import build_libpython
    lib = build_libpython()
    if not lib:
        pytest.skip("this Python has no shared libpython")
    plan, _ = _plan(tmp_path, fmus.dir, stop=SHORT_STOP, with_pd=False)
    site = sysconfig.get_paths()["purelib"]
    for d in _unzipped_dirs(plan):
        _edit_config(d, libpython="/nonexistent/libpython3.99.so", python="/nonexistent/python3",
                     site="" if how == "python3 on PATH" else site)
    if how == "SUBCONTACT_LIBPYTHON":
        env = clean_env(SUBCONTACT_LIBPYTHON=lib, SUBCONTACT_PYTHON=sys.executable)
    else:
        env = clean_env(PATH=f"{Path(sys.executable).parent}{os.pathsep}/usr/bin{os.pathsep}/bin")
    proc = _run_host(host, "run", plan, tmp_path / "out.csv", env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert np.array_equal(_read(tmp_path / "out.csv"), _master(fmus.dir, "sliding_pd", SHORT_STOP))


@pytest.mark.slow   # a thousand calls of each class
def test_thousand_bad_calls_of_each_class_in_one_process(host, fmus, tmp_path):  # noqa: F811
    """Bad value references (0xFFFFFFFF, one past the last), NaN times and steps, garbage and foreign-JSON
    serialized states, foreign state pointers, and invalid parameters (exitInitializationMode): every call
    returns fmi2Error, 1000 times in a row per class and FMU, and each instance still steps afterwards."""
    n = 1000
    plan, _ = _plan(tmp_path, fmus.dir, stop=SHORT_STOP)
    proc = _run_host(host, "misuse", plan, n, timeout=900)
    assert proc.returncode == 0, (proc.stdout[-3000:], proc.stderr[-3000:])
    rows = [ln.split("\t") for ln in proc.stdout.splitlines()]
    per_class = [r for r in rows if len(r) == 3]
    assert {r[0] for r in per_class} == {"reference", "controller", "plant", "pd_alone"}
    assert len(per_class) == 4 * 9
    for name, what, count in per_class:
        want = 2 * n if "invalid parameter" in what else n
        assert count == f"{want}/{want}", (name, what, count)
    errors = int(next(r[1] for r in rows if r[0] == "errors logged"))
    assert errors >= 4 * 8 * n          # every refused call also logged an error message


@pytest.mark.slow   # a thousand instantiate/free cycles
def test_thousand_instantiate_free_cycles_keep_memory_flat(host, fmus, tmp_path):  # noqa: F811
    n = 1000
    plan, _ = _plan(tmp_path, fmus.dir, stop=SHORT_STOP)
    proc = _run_host(host, "cycles", plan, n, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = [ln.split("\t") for ln in proc.stdout.splitlines()]
    assert len(rows) == 4
    for name, cycles, before, after in rows:
        assert int(cycles) == n
        growth_mb = (int(after) - int(before)) / 1024
        assert growth_mb < 5.0, (name, growth_mb)


def test_first_instances_of_four_fmus_made_at_once(host, fmus, tmp_path):  # noqa: F811
    """Four host threads, released by one barrier, each make the FIRST instance of a different FMU in a fresh
    process: each FMU's copy of the layer finds no interpreter at the same instant (before the process-wide
    start-up lock, 20 of 20 such processes crashed or failed to import), and their imports with their own
    resources on sys.path must not interleave. Ten processes, every instance initializes and steps."""
    plan, _ = _plan(tmp_path, fmus.dir, stop=SHORT_STOP)
    env = clean_env()
    env["HOST_VERBOSE"] = "1"           # a failure shows the FMUs' own messages (warnings and errors)
    for k in range(10):
        proc = _run_host(host, "race", plan, 20, env=env)
        said = [ln for ln in proc.stderr.splitlines() if not ln.startswith("[0]")]
        assert proc.returncode == 0 and proc.stdout.strip() == "race\t4\tok", (k, proc.returncode,
                                                                              "\n".join(said)[-3000:])


def test_first_instances_made_while_another_fmu_is_still_starting_python(host, fmus, tmp_path):  # noqa: F811
    """Three host threads make their first instances the moment the interpreter that the first thread's FMU
    is starting reports itself initialized (`host race ... late`: Py_IsInitialized, looked up by name). CPython
    says so before it has run site, so those FMUs' layers used an interpreter whose sys.path did not have the
    environment's packages yet. Here the Python's packages come through a .pth file processed after a slow
    one (0.3 s), as in environments with editable installs or path hooks: a layer that did not wait would
    fail here in every process ("No module named 'numpy'"; in the plain venv the window is narrow). A layer
    waits for the start-up lock, which the starting copy holds until its interpreter and paths are complete."""
    import site
    import venv
    env_dir = tmp_path / "env"
    venv.EnvBuilder(with_pip=False, symlinks=True).create(env_dir)
    sp = next(env_dir.glob("lib/python3*/site-packages"))
    (sp / "aaa_slow.pth").write_text("import time; time.sleep(0.3)\n")
    (sp / "zzz_packages.pth").write_text("".join(p + "\n" for p in site.getsitepackages() if Path(p).is_dir()))
    plan, _ = _plan(tmp_path, fmus.dir, stop=SHORT_STOP)
    env = clean_env(SUBCONTACT_PYTHON=str(env_dir / "bin" / "python"), HOST_VERBOSE="1")
    for k in range(3):
        proc = _run_host(host, "race", plan, 20, "late", env=env)
        said = [ln for ln in proc.stderr.splitlines() if not ln.startswith("[0]")]
        assert proc.returncode == 0 and proc.stdout.strip() == "race\t4\tok", (k, proc.returncode,
                                                                              "\n".join(said)[-3000:])


def test_exited_host_threads_leave_no_python_thread_state(host, fmus, tmp_path):  # noqa: F811
    """3000 short-lived host threads, one after the other, each call fmi2GetReal and fmi2DoStep of the same
    four instances once. Each gets a Python thread state from the layer; it is deleted when the thread exits
    (without that: 4.4 kB per thread, 13 MB here)."""
    n = 3000
    plan, _ = _plan(tmp_path, fmus.dir, stop=SHORT_STOP)
    proc = _run_host(host, "threads", plan, n)
    assert proc.returncode == 0, proc.stderr[-3000:]
    tag, count, before, after = proc.stdout.split()
    assert tag == "threads" and int(count) == n
    growth_mb = (int(after) - int(before)) / 1024
    assert growth_mb < 2.0, growth_mb


def _many_runs(host, fmu_dir: Path, tmp: Path, runs: int) -> list[int]:
    plan, _ = _plan(tmp, fmu_dir, stop=SHORT_STOP)
    expected = _master(fmu_dir, "sliding_pd", SHORT_STOP)

    def one(k):
        out = tmp / f"out{k}.csv"
        proc = _run_host(host, "run", plan, out)
        same = proc.returncode == 0 and np.array_equal(_read(out), expected)
        return proc.returncode if proc.returncode != 0 else (0 if same else -1)

    with ThreadPoolExecutor(max_workers=2) as pool:
        return list(pool.map(one, range(runs)))


@pytest.mark.slow   # RUNS native-host runs per FMU kind, a pure build included
@pytest.mark.parametrize("kind", ["compiled", "pure"])
def test_many_native_runs_without_an_abort_at_exit(host, fmus, pure_fmus, tmp_path, kind):  # noqa: F811
    """pythonfmu 0.7.0's binary aborted at exit (use after free in its library destructor) in 20 of 20 such
    runs with pure-Python FMUs; ours has no destructor and never finalises Python."""
    from subcontact.accel import compiled_modules_in_fmu
    fmu_dir = fmus.dir if kind == "compiled" else pure_fmus["SubmarinePlant"].parent
    assert bool(compiled_modules_in_fmu(fmu_dir / "SubmarinePlant.fmu")) == (kind == "compiled")
    codes = _many_runs(host, fmu_dir, tmp_path, RUNS)
    assert codes == [0] * RUNS, {c: codes.count(c) for c in set(codes)}


@pytest.mark.slow   # builds an FMU with pythonfmu's binary
def test_stock_pythonfmu_export_keeps_its_binary(tmp_path):
    """`subcontact build --export pythonfmu` ships pythonfmu 0.7.0's own binary (for comparison); the
    default ships ours; both keep pythonfmu's win64 binary."""
    import importlib.metadata
    from subcontact.build import build_all, fmi_layer
    stock = Path(importlib.metadata.distribution("pythonfmu").locate_file("pythonfmu")) / "resources" / "binaries"
    a = build_all(tmp_path / "ours", models=["ReferenceGenerator"], pure=True)["ReferenceGenerator"]
    b = build_all(tmp_path / "stock", models=["ReferenceGenerator"], pure=True,
                  export="pythonfmu")["ReferenceGenerator"]
    assert (fmi_layer(a), fmi_layer(b)) == ("subcontact", "pythonfmu")
    with zipfile.ZipFile(a) as za, zipfile.ZipFile(b) as zb:
        so = "binaries/linux64/ReferenceGenerator.so"
        dll = "binaries/win64/ReferenceGenerator.dll"
        assert zb.read(so) == (stock / "linux64" / "libpythonfmu-export.so").read_bytes()
        assert za.read(so) != zb.read(so)
        assert za.read(dll) == zb.read(dll) == (stock / "win64" / "pythonfmu-export.dll").read_bytes()
        assert b"fmi2Instantiate" in za.read(so)
    shutil.rmtree(tmp_path / "ours")


# -- the host's environment, long messages, the FMI state machine, resource locations -----------------------

def _venv(path: Path) -> Path:
    import venv
    venv.EnvBuilder(with_pip=False, symlinks=True).create(path)
    return path


def _garbage_env(tmp: Path, var: str) -> dict:
    """One PYTHON* variable of another Python (or of nobody) in the host's environment. PYTHONPATH names a
    directory whose numpy raises at import (honoured, no FMU could start)."""
    if var == "PYTHONHOME":
        return {var: str(_venv(tmp / "other_venv"))}
    if var == "PYTHONPATH":
        fake = tmp / "shadow" / "numpy"
        fake.mkdir(parents=True)
        (fake / "__init__.py").write_text("raise ImportError('the host environment numpy shadowed ours')\n")
        return {var: str(fake.parent)}
    return {var: {"PYTHONIOENCODING": "no-such-codec", "PYTHONHASHSEED": "not-a-number",
                  "PYTHONMALLOC": "no-such-allocator", "PYTHONPLATLIBDIR": "no/such/libdir"}[var]}


GARBAGE = ["PYTHONHOME", "PYTHONPATH", "PYTHONIOENCODING", "PYTHONHASHSEED", "PYTHONMALLOC", "PYTHONPLATLIBDIR"]


@pytest.mark.parametrize("var", GARBAGE + ["all six"])
def test_python_variables_of_the_host_environment_do_not_reach_the_fmus(host, fmus, tmp_path, var):  # noqa: F811
    """Each variable made Py_InitializeEx call exit(1) inside fmi2Instantiate (host exit status 1, no log
    line; PYTHONPATH: numpy shadowed, a NULL instance). The layer starts Python isolated: the paper loop runs
    bit-identical to the master's."""
    extra = {}
    for v in (GARBAGE if var == "all six" else [var]):
        extra.update(_garbage_env(tmp_path, v))
    plan, _ = _plan(tmp_path, fmus.dir, stop=SHORT_STOP, with_pd=False)
    proc = _run_host(host, "run", plan, tmp_path / "out.csv", env=clean_env(HOST_VERBOSE="1", **extra))
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-3000:])
    assert np.array_equal(_read(tmp_path / "out.csv"), _master(fmus.dir, "sliding_pd", SHORT_STOP))


def test_python_that_cannot_start_is_a_logged_null_instance(host, fmus, tmp_path):  # noqa: F811
    """The recorded home and standard library gone (a moved installation): Python's start-up fails with a
    status, which the layer logs; fmi2Instantiate returns NULL and the host lives (its own exit status 3)."""
    plan, _ = _plan(tmp_path, fmus.dir, stop=SHORT_STOP, with_pd=False)
    for d in _unzipped_dirs(plan):
        _edit_config(d, home="/nonexistent/home", paths="/nonexistent/lib/python3.11")
    proc = _run_host(host, "run", plan, tmp_path / "out.csv", env=clean_env(HOST_VERBOSE="1"))
    assert proc.returncode == 3, (proc.returncode, proc.stderr[-3000:])
    assert "fmi2Instantiate returned NULL" in proc.stderr
    line = next(ln for ln in proc.stderr.splitlines() if "cannot start Python" in ln)
    assert "did not start (Py_InitializeFromConfig:" in line, line


def test_a_long_traceback_reaches_the_host_whole(host, fmus, tmp_path):  # noqa: F811
    """A slave module that fails at import 80 frames deep: the message (here ~9000 characters) was cut at 2048,
    so "No module named 'numpy'" at its end never reached the host. Now the whole traceback, in one log
    line."""
    plan, _ = _plan(tmp_path, fmus.dir, stop=SHORT_STOP, with_pd=False)
    d = _unzipped_dirs(plan)[0]
    # 80 different functions (Python folds repeated frames of one function into one line)
    (d / "resources" / "deep_failure.py").write_text(
        "".join(f"def level_{k}():\n    level_{k + 1}()\n" for k in range(80))
        + "def level_80():\n    raise ModuleNotFoundError(\"No module named 'numpy'\")\n"
        + "level_0()\n")
    _edit_config(d, module="deep_failure")
    proc = _run_host(host, "run", plan, tmp_path / "out.csv", env=clean_env(HOST_VERBOSE="1"))
    assert proc.returncode == 3 and "fmi2Instantiate returned NULL" in proc.stderr, proc.stderr[-3000:]
    start = proc.stderr.index("creating the slave raised:")
    line = proc.stderr[start:proc.stderr.index("\nhost: reference: fmi2Instantiate returned NULL", start)]
    assert len(line) > 2048 * 3, len(line)
    assert line.startswith("creating the slave raised: Traceback (most recent call last):\n"), line[:200]
    assert all(f'deep_failure.py", line {2 * k + 2}, in level_{k}\n' in line for k in range(80))
    assert line.rstrip().endswith("ModuleNotFoundError: No module named 'numpy'"), line[-200:]


WRONG_STATE = {   # case -> the state the standard's table does not allow it in
    "exitInitializationMode without enterInitializationMode": "instantiated",
    "enterInitializationMode twice": "initializationMode",
    "exitInitializationMode twice": "stepComplete",
    "enterInitializationMode after initialization": "stepComplete",
    "setupExperiment after initialization": "stepComplete",
    "setupExperiment in initialization mode": "initializationMode",
    "doStep in initialization mode": "initializationMode",
    "terminate in initialization mode": "initializationMode",
    "doStep before initialization": "instantiated",
    "terminate before initialization": "instantiated",
    "doStep after terminate": "terminated",
    "doStep after terminate, again": "terminated",
    "terminate twice": "terminated",
    "setReal after terminate": "terminated",
    "enterInitializationMode after terminate": "terminated",
    "doStep after reset": "instantiated",
}


def _states(host, plan: Path, env=None) -> dict:
    proc = _run_host(host, "states", plan, env=env)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-3000:])
    rows = {}
    for ln in proc.stdout.splitlines():
        fmu, case, status, errors, last = (ln.split("\t") + [""])[:5]
        rows[(fmu, case)] = (int(status), int(errors), last)
    return rows


def _check_states(rows: dict, names):
    for name in names:
        cases = {case: v for (fmu, case), v in rows.items() if fmu == name}
        for case, state in WRONG_STATE.items():
            if case not in cases and case == "setReal after terminate":
                continue   # an FMU without inputs
            status, errors, last = cases[case]
            assert (status, errors) == (3, 1), (name, case, status, errors, last)
            assert f"is not allowed in the state {state}; FMI 2.0 allows it in: " in last, (name, case, last)
        ok = {case: v for case, v in cases.items() if case.startswith("ok: ")}
        assert len(ok) >= 15, (name, sorted(ok))
        assert all(v[:2] == (0, 0) for v in ok.values()), (name, {c: v for c, v in ok.items() if v[:2] != (0, 0)})


def test_calls_in_the_wrong_state_are_refused_with_a_log_line(host, fmus, tmp_path):  # noqa: F811
    """The FMI 2.0 co-simulation state machine (section 4.2.4) for each of the paper loop's four FMUs, each
    call from the native host: every call the table does not allow in the instance's state returns fmi2Error with one log
    line naming the call, the state and where it is allowed (before: fmi2OK and no log line for the first
    six, and doStep after fmi2Terminate stepped on); the allowed sequences, reset and re-initialization
    included, return fmi2OK with no error."""
    plan, _ = _plan(tmp_path, fmus.dir, stop=SHORT_STOP)
    _check_states(_states(host, plan), ["reference", "controller", "plant", "pd_alone"])


def test_user_fmu_under_a_garbage_python_home(host, tmp_path):
    """A `build-fmu` FMU (the controller template) in the native host with PYTHONHOME set to another venv and
    every other PYTHON* variable garbage: it instantiates, and the state machine holds for it too."""
    from subcontact.cosim.master import Instance
    from subcontact.userfmu import build_user_fmu
    script = tmp_path / "pdpi_controller.py"
    shutil.copyfile(ROOT / "examples" / "controller_template" / "pdpi_controller.py", script)
    fmu, problems = build_user_fmu(script, tmp_path / "out", role="controller")
    assert problems == [], problems
    plan = tmp_path / "plan.txt"
    from fmpy import read_model_description
    md = read_model_description(str(fmu))
    out = next(v.name for v in md.modelVariables if v.causality == "output")
    write_plan(plan, [Instance("user", fmu, {})], [], [("u", f"user.{out}")], 0.0, 1e-3, 10, tmp_path / "unzipped")
    extra = {}
    for v in GARBAGE:
        extra.update(_garbage_env(tmp_path, v))
    rows = _states(host, plan, env=clean_env(**extra))
    _check_states(rows, ["user"])


@pytest.mark.parametrize("uri", ["http://example.com/resources", "file://otherhost/tmp/resources",
                                 "ftp:///tmp/resources"])
def test_a_resource_location_that_is_not_a_local_file_is_refused(host, fmus, tmp_path, uri):  # noqa: F811
    """Before: silently replaced by the FMU's own resources (the run went on). Now: a NULL instance and a log
    line that quotes the URI and says why."""
    plan, _ = _plan(tmp_path, fmus.dir, stop=SHORT_STOP, with_pd=False, uri=lambda resources: uri)
    proc = _run_host(host, "run", plan, tmp_path / "out.csv", env=clean_env(HOST_VERBOSE="1"))
    assert proc.returncode == 3 and "fmi2Instantiate returned NULL" in proc.stderr, proc.stderr[-2000:]
    assert f"fmuResourceLocation '{uri}' is refused: " in proc.stderr, proc.stderr[-2000:]


def test_a_resource_path_with_a_byte_that_is_not_utf8_works(host, fmus, tmp_path):  # noqa: F811
    """A directory named with the byte 0xFF (a Latin-1 file name): percent-encoded in the URI as RFC 8089 says;
    the FMU reads its resources from there (Python decodes the name as it does every file name). Before: the
    path became False in Python, and the instance was NULL with an unrelated TypeError."""
    def uri(resources: Path) -> str:
        base = os.fsencode(tmp_path) + b"/caf\xff"
        os.makedirs(base, exist_ok=True)
        link = base + b"/" + os.fsencode(resources.parent.name)
        if not os.path.lexists(link):
            os.symlink(os.fsencode(resources.parent), link)
        return "file://" + quote(link + b"/resources")
    plan, _ = _plan(tmp_path, fmus.dir, stop=SHORT_STOP, with_pd=False, uri=uri)
    assert "%FF" in plan.read_text()
    proc = _run_host(host, "run", plan, tmp_path / "out.csv", env=clean_env(HOST_VERBOSE="1"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert np.array_equal(_read(tmp_path / "out.csv"), _master(fmus.dir, "sliding_pd", SHORT_STOP))
