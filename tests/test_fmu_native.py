"""The standalone FMI 2.0 layer (subcontact/native/fmi2.c) on its own test model, Dahlquist
(tests/native/dahlquist.c: x' = u - k x, explicit Euler per step), in the native C host (tests/native/host.c)
and in fmpy: the FMI 2.0 state machine, the misuse cases, parameter ranges, NaN inputs, FMU states and their
serialization, reset, logging, a host without Python.

Independent expectations: the explicit Euler recursion written here, the FMI 2.0 state table
(test_native_host.WRONG_STATE), fmpy's validation.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "native"))
from plan import compile_host, dahlquist_fmu, write_plan  # noqa: E402
from test_native_host import GARBAGE, WRONG_STATE, _garbage_env, clean_env  # noqa: E402

K, U, X0, H, N = 2.0, 0.5, 1.0, 1e-3, 200


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    return compile_host(tmp_path_factory.mktemp("host"))


@pytest.fixture(scope="module")
def dahlquist(tmp_path_factory) -> Path:
    return dahlquist_fmu(tmp_path_factory.mktemp("dahlquist"))


def euler(n: int = N, k: float = K, u: float = U, x0: float = X0, h: float = H) -> np.ndarray:
    """(t, x, y) at t_0 .. t_n: x_{j+1} = x_j + h (u - k x_j), y = u - k x (the model's formula)."""
    rows, x = [], x0
    for j in range(n + 1):
        rows.append((j * h, x, u - k * x))
        x = x + h * (u - k * x)
    return np.array(rows)


class _Inst:
    def __init__(self, name, fmu, start_values):
        self.name, self.fmu, self.start_values = name, fmu, start_values


def _plan(tmp: Path, fmu: Path, n: int = N, start=None) -> Path:
    plan = tmp / "plan.txt"
    start = {"k": K, "u": U, "x0": X0} if start is None else start
    write_plan(plan, [_Inst("d", fmu, start)], [], [("x", "d.x"), ("y", "d.y")], 0.0, H, n, tmp / "unzipped")
    text = plan.read_text()
    # the misuse mode's invalid parameter (below the table's min 0)
    vr_k = 3
    plan.write_text(text.replace("time ", f"badparam 0 R {vr_k} -1.0\ntime ", 1))
    return plan


def _host(host, *args, env=None):
    return subprocess.run([str(host), *map(str, args)], capture_output=True, text=True, timeout=300,
                          env=env if env is not None else clean_env())


def test_run_in_the_native_host_is_the_euler_recursion(host, dahlquist, tmp_path):
    plan = _plan(tmp_path, dahlquist)
    proc = _host(host, "run", plan, tmp_path / "out.csv")
    assert proc.returncode == 0, proc.stderr
    got = np.loadtxt(tmp_path / "out.csv", delimiter=",", ndmin=2)
    assert np.array_equal(got, euler())        # bit for bit: the same operations in the same order


def test_wrong_state_calls_are_refused_with_one_log_line(host, dahlquist, tmp_path):
    """Every call the FMI 2.0 co-simulation table does not allow in the instance's state: fmi2Error and one
    log line naming the call, the state and where it is allowed; the allowed sequences (reset and
    re-initialization included) fmi2OK without an error."""
    proc = _host(host, "states", _plan(tmp_path, dahlquist))
    assert proc.returncode == 0, proc.stderr
    rows = {}
    for ln in proc.stdout.splitlines():
        fmu, case, status, errors, last = (ln.split("\t") + [""])[:5]
        rows[case] = (int(status), int(errors), last)
    for case, state in WRONG_STATE.items():
        if case == "setReal after terminate":
            continue                                     # the host sets only connected inputs (none here)
        status, errors, last = rows[case]
        assert (status, errors) == (3, 1), (case, status, errors, last)
        assert f"is not allowed in the state {state}; FMI 2.0 allows it in: " in last, (case, last)
    ok = {case: v for case, v in rows.items() if case.startswith("ok: ")}
    assert len(ok) >= 15 and all(v[:2] == (0, 0) for v in ok.values()), ok


def test_misuse_is_answered_with_fmi2error_and_the_instance_lives_on(host, dahlquist, tmp_path):
    """Unknown value references (0xFFFFFFFF, the number of variables), NaN times and steps, garbage and
    foreign bytes to deserialize, a foreign pointer as FMU state, an invalid parameter: fmi2Error each time,
    500 times, then the instance still steps."""
    n = 500
    proc = _host(host, "misuse", _plan(tmp_path, dahlquist), n)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = [ln.split("\t") for ln in proc.stdout.splitlines()]
    counts = {ln[1]: ln[2] for ln in lines if len(ln) == 3}
    assert len(counts) == 9, counts
    assert all(c == f"{n}/{n}" or c == f"{2 * n}/{2 * n}" for c in counts.values()), counts


# -- through fmpy: parameters, inputs, states -----------------------------------------------------------------

class _Log:
    def __init__(self):
        self.lines = []

    def __call__(self, env, name, status, category, message):
        self.lines.append((status, message.decode()))


def _slave(fmu: Path, tmp: Path, log: _Log, name="d"):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, \
        fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
    from fmpy import calloc, free
    md = read_model_description(str(fmu))
    ud = extract(str(fmu), unzipdir=str(tmp / f"u_{name}"))
    s = FMU2Slave(guid=md.guid, unzipDirectory=ud, modelIdentifier="Dahlquist", instanceName=name)
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    s._keep = cb
    s.instantiate(loggingOn=True, callbacks=cb)
    return s


def _init(s, k=K, u=U, x0=X0):
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([3, 4, 0], [k, x0, u])
    s.exitInitializationMode()


@pytest.mark.parametrize("value, why", [(-1.0, "is below its minimum 0"), (float("nan"), "must be a finite number"),
                                        (2e6, "too stiff")])
def test_an_invalid_parameter_is_fmi2error_naming_it(dahlquist, tmp_path, value, why):
    from fmpy.fmi1 import FMICallException
    log = _Log()
    s = _slave(dahlquist, tmp_path, log)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([3], [value])
    with pytest.raises(FMICallException) as exc:
        s.exitInitializationMode()
    assert exc.value.status == 3
    err = [m for st, m in log.lines if st == 3]
    assert len(err) == 1 and "invalid parameter: 'k'" in err[0] and why in err[0], err
    assert np.isnan(s.getReal([1])[0])                   # no plausible-looking output
    s.freeInstance()


def test_a_nan_input_is_refused_and_the_last_outputs_stay(dahlquist, tmp_path):
    from fmpy.fmi1 import FMICallException
    log = _Log()
    s = _slave(dahlquist, tmp_path, log)
    _init(s)
    before = s.getReal([1, 2])
    s.setReal([0], [float("nan")])
    with pytest.raises(FMICallException):
        s.getReal([2])
    with pytest.raises(FMICallException):
        s.doStep(0.0, H)
    assert "input 'u' is nan; inputs must be finite numbers" in log.lines[-1][1]
    s.setReal([0], [U])
    assert s.getReal([1, 2]) == before
    s.doStep(0.0, H)                                     # the instance lives on
    assert s.getReal([1])[0] == euler(1)[1, 1]
    s.freeInstance()


def test_parameters_are_fixed_after_initialization_and_outputs_cannot_be_set(dahlquist, tmp_path):
    from fmpy.fmi1 import FMICallException
    log = _Log()
    s = _slave(dahlquist, tmp_path, log)
    _init(s)
    with pytest.raises(FMICallException):
        s.setReal([3, 0], [5.0, 0.25])
    assert "parameter(s) k are fixed after initialization" in log.lines[-1][1]
    assert s.getReal([3, 0]) == [K, 0.25]                # k ignored, u set
    with pytest.raises(FMICallException):
        s.setReal([1], [3.0])
    assert "value reference 1 (x) is an output: it cannot be set" in log.lines[-1][1]
    with pytest.raises(FMICallException):
        s.getInteger([0])
    assert "value reference 0 (u) is a Real variable, not a Integer" in log.lines[-1][1]
    s.freeInstance()


def test_a_state_serialized_and_restored_continues_bit_identically(dahlquist, tmp_path):
    """Serialize at step 50, run to 100, deserialize into a second instance, run it to 100: the same x; the
    first instance set back to the state gives it again; garbage, a truncated or flipped state, and another
    FMU's bytes are refused with a log line."""
    from fmpy.fmi1 import FMICallException
    log = _Log()
    a = _slave(dahlquist, tmp_path, log, "a")
    _init(a)
    for j in range(50):
        a.doStep(j * H, H)
    st = a.getFMUstate()
    blob = a.serializeFMUstate(st)
    for j in range(50, 100):
        a.doStep(j * H, H)
    x100 = a.getReal([1])[0]
    assert x100 == euler(100)[100, 1]
    b = _slave(dahlquist, tmp_path, log, "b")           # never initialized: the state carries that
    b.setFMUstate(b.deSerializeFMUstate(blob))
    for j in range(50, 100):
        b.doStep(j * H, H)
    assert b.getReal([1])[0] == x100
    a.setFMUstate(st)
    assert a.getReal([1])[0] == euler(50)[50, 1]
    flipped = bytearray(blob)
    flipped[-3] ^= 0x10
    for bad, why in ((b"not a state", "shorter than a state's header"), (blob[:-8], "its length differs"),
                     (bytes(flipped), "damaged (checksum mismatch)"), (b"\0" * len(blob), "no state header")):
        with pytest.raises(FMICallException):
            b.deSerializeFMUstate(bad)
        assert why in log.lines[-1][1], (why, log.lines[-1])
    a.freeFMUstate(st)
    a.freeInstance()
    b.freeInstance()


def test_reset_gives_a_fresh_instance(dahlquist, tmp_path):
    log = _Log()
    s = _slave(dahlquist, tmp_path, log)
    _init(s, k=5.0)
    for j in range(10):
        s.doStep(j * H, H)
    s.terminate()
    s.reset()
    assert s.getReal([1, 3]) == [1.0, 1.0]             # the start values again
    _init(s)
    for j in range(3):
        s.doStep(j * H, H)
    assert s.getReal([1])[0] == euler(3)[3, 1]
    s.freeInstance()


def test_logging_categories_and_logging_off(dahlquist, tmp_path):
    log = _Log()
    s = _slave(dahlquist, tmp_path, log)
    s.setDebugLogging(True, ["logStatusError"])
    n = len(log.lines)
    _init(s)
    s.doStep(0.0, H)
    assert len(log.lines) == n                           # nothing but errors
    with pytest.raises(Exception):
        s.setDebugLogging(True, ["noSuchCategory"])
    assert "unknown log category 'noSuchCategory'" in log.lines[-1][1]
    s.setDebugLogging(False, [])
    n = len(log.lines)
    with pytest.raises(Exception):
        s.doStep(5.0, H)                                 # the wrong time: fmi2Error, not logged
    assert len(log.lines) == n
    s.freeInstance()


def test_fmpy_validation_is_clean(dahlquist):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(dahlquist)) == []


# -- no Python on the host -------------------------------------------------------------------------------

def _python_dirs() -> list[str]:
    """Every place a Python installation, libpython or this venv lives on this machine."""
    import glob
    import sysconfig
    out = set()
    for pat in ("/usr/lib/python3*", "/usr/local/lib/python3*", "/usr/lib64/python3*", "/opt/python*",
                "/usr/share/python3*"):
        out.update(glob.glob(pat))
    for p in (sys.prefix, sys.base_prefix, sys.exec_prefix, sysconfig.get_paths()["stdlib"]):
        out.add(os.path.realpath(p) if p not in ("/usr", "/usr/local") else sysconfig.get_paths()["stdlib"])
    dirs = sorted(p for p in out if os.path.isdir(p))
    # a folder inside another one hidden already is hidden with it (and its mount point is gone)
    return [d for d in dirs if not any(d != e and d.startswith(e.rstrip("/") + "/") for e in dirs)]


def _python_files() -> list[str]:
    import glob
    out = set()
    for pat in ("/usr/lib/*/libpython3*", "/usr/lib/libpython3*", "/usr/local/lib/libpython3*",
                "/usr/bin/python3*", "/usr/local/bin/python3*"):
        # a link is hidden through its target (binding over a link binds over the target)
        out.update(os.path.realpath(p) for p in glob.glob(pat) if os.path.isfile(p))
    return sorted(f for f in out if not any(f.startswith(d.rstrip("/") + "/") for d in _python_dirs()))


def hidden_python(cmd: list[str], tmp: Path) -> subprocess.CompletedProcess | None:
    """Run cmd under `env -i` in a mount namespace where every Python installation, libpython, python3 and
    this venv are covered by empty directories / files (None: this machine cannot unshare)."""
    if not shutil.which("unshare"):
        return None
    empty_dir, empty_file = tmp / "empty_dir", tmp / "empty_file"
    empty_dir.mkdir(exist_ok=True)
    empty_file.write_bytes(b"")
    binds = [f"mount --bind {empty_dir} '{d}'" for d in _python_dirs()]
    binds += [f"mount --bind {empty_file} '{f}'" for f in _python_files()]
    probe = ("for p in /usr/bin/python3 " + " ".join(f"'{d}'" for d in _python_dirs()) + "; do "
             "if [ -d \"$p\" ]; then [ -z \"$(ls -A \"$p\")\" ] || echo \"VISIBLE $p\"; "
             "elif [ -s \"$p\" ]; then echo \"VISIBLE $p\"; fi; done; "
             "if /usr/bin/python3 -c pass 2>/dev/null; then echo 'VISIBLE python3 runs'; fi")
    script = " && ".join(binds + [probe, "exec env -i " + " ".join(f"'{c}'" for c in cmd)])
    proc = subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c", script],
                          capture_output=True, text=True, timeout=300)
    if proc.returncode != 0 and ("Operation not permitted" in proc.stderr or "unshare failed" in proc.stderr):
        return None
    return proc


def test_runs_in_a_host_with_no_python_at_all(host, dahlquist, tmp_path):
    """env -i and a mount namespace hiding every Python installation, libpython and the venv: the standalone
    FMU runs the same numbers (a Python FMU could not even instantiate there)."""
    plan = _plan(tmp_path, dahlquist)
    proc = hidden_python([str(host), "run", str(plan), str(tmp_path / "out.csv")], tmp_path)
    if proc is None:
        pytest.skip("this machine does not allow `unshare -m` (needs root or user namespaces)")
    assert proc.returncode == 0 and "VISIBLE" not in proc.stdout, (proc.stdout, proc.stderr)
    assert np.array_equal(np.loadtxt(tmp_path / "out.csv", delimiter=",", ndmin=2), euler())


@pytest.mark.parametrize("var", GARBAGE + ["all six"])
def test_python_variables_of_the_host_do_not_matter(host, dahlquist, tmp_path, var):
    extra = {}
    for v in (GARBAGE if var == "all six" else [var]):
        extra.update(_garbage_env(tmp_path, v))
    plan = _plan(tmp_path, dahlquist)
    proc = _host(host, "run", plan, tmp_path / "out.csv", env=clean_env(**extra))
    assert proc.returncode == 0, proc.stderr
    assert np.array_equal(np.loadtxt(tmp_path / "out.csv", delimiter=",", ndmin=2), euler())


def test_the_binary_needs_only_the_c_runtime(dahlquist, tmp_path):
    if not shutil.which("readelf"):
        pytest.skip("readelf is not installed")
    with zipfile.ZipFile(dahlquist) as z:
        (tmp_path / "d.so").write_bytes(z.read("binaries/linux64/Dahlquist.so"))
    out = subprocess.run(["readelf", "-d", str(tmp_path / "d.so")], capture_output=True, text=True).stdout
    needed = {ln.split("[")[1].rstrip("]") for ln in out.splitlines() if "(NEEDED)" in ln}
    assert needed <= {"libc.so.6", "libm.so.6", "ld-linux-x86-64.so.2"}, needed
    lib = ctypes.CDLL(str(tmp_path / "d.so"))
    lib.fmi2GetVersion.restype = ctypes.c_char_p
    assert lib.fmi2GetVersion() == b"2.0"


def test_fmpy_source_fmu_build_of_the_sources_gives_the_same_numbers(host, dahlquist, tmp_path):
    """FMPy compiles the FMU's sources/ (CMake, its <SourceFiles>) into a binary: the same run, bit for bit."""
    if not shutil.which("cmake"):
        pytest.skip("cmake is not installed (FMPy's source-FMU build needs it)")
    from fmpy.build import build_platform_binary
    plan = _plan(tmp_path, dahlquist)
    ud = next(Path(ln.split()[1]).parents[2] for ln in plan.read_text().splitlines() if ln.startswith("instance "))
    (ud / "binaries" / "linux64" / "Dahlquist.so").unlink()
    build_platform_binary(str(ud))
    proc = _host(host, "run", plan, tmp_path / "out.csv")
    assert proc.returncode == 0, proc.stderr
    assert np.array_equal(np.loadtxt(tmp_path / "out.csv", delimiter=",", ndmin=2), euler())
