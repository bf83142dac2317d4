"""End-to-end runs of the shipped scenarios through ``python -m subcontact run``, their result files,
``subcontact plot``, and what an interrupted run leaves behind.

The two end-to-end runs are shortened with ``--stop`` (1.5 s set-point, 2.5 s tracking) and started in
parallel once per module; the FMUs are built once into a temporary directory (``--fmus``) so that the
tests never touch build/fmus.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

import subcontact
from subcontact import cli, runner
from subcontact.core.kernel_files import KERNEL_EXTENSIONS
from subcontact.runner import write_csv_atomic

REPO = Path(__file__).resolve().parents[1]
PY = sys.executable

Q = ("x", "y", "z", "phi", "theta", "psi")
V = ("u", "v", "w", "p", "q", "r")
U = ("X", "Y", "Z", "K", "M", "N")
EXPECTED_COLUMNS = (
    ["time"] + [f"q.{n}" for n in Q] + [f"v.{n}" for n in V] + [f"q_dot.{n}" for n in Q]
    + ["lambda", "varphi"] + [f"u.{n}" for n in U] + [f"S_qp.{n}" for n in Q] + ["S_qF"]
    + [f"q_d.{n}" for n in Q] + [f"q_dot_d.{n}" for n in Q] + ["lambda_d"]
)

LAMBDA_D = 170.0          # N, both paper scenarios
STEP = 5e-5               # s, experiment.step of the shipped scenarios
DECIMATION = 20           # one CSV row per 1 ms


# ------------------------------------------------------------------------------------------------
# fixtures and helpers

# the session fixtures `standalone_fmus` (what a run builds; the end-to-end runs) and `fmus` (Python FMUs) of
# tests/conftest.py build the FMUs once, in a fresh process



def _run_cmd(scenario: str, stop: float, out: Path, fmu_dir: Path) -> list[str]:
    return [PY, "-m", "subcontact", "run", f"scenarios/{scenario}.toml", "--stop", str(stop),
            "--out", str(out), "--quiet", "--fmus", str(fmu_dir)]


@pytest.fixture(scope="module")
def e2e(tmp_path_factory, standalone_fmus):
    """Run the set-point (1.5 s) and tracking (2.5 s) scenarios in parallel with the FMUs a user's run builds
    (standalone); {name: (out dir, proc)}."""
    jobs = {}
    for name, stop in (("paper_setpoint", 1.5), ("paper_tracking", 2.5)):
        base = tmp_path_factory.mktemp(name)
        out = base / "results"
        # one FMU directory per concurrent run: if the sources change under the test, each run
        # rebuilds its own copy instead of two processes rebuilding the same files at once
        own = shutil.copytree(standalone_fmus, base / "fmus")
        jobs[name] = (out, subprocess.Popen(_run_cmd(name, stop, out, own), cwd=REPO, text=True,
                                            stdout=subprocess.PIPE, stderr=subprocess.PIPE))
    done = {}
    for name, (out, p) in jobs.items():
        try:
            so, se = p.communicate(timeout=180)
        except subprocess.TimeoutExpired:
            p.kill()
            so, se = p.communicate()
        done[name] = (out, subprocess.CompletedProcess(p.args, p.returncode, so, se))
    return done


def _ok(e2e, name) -> Path:
    out, proc = e2e[name]
    assert proc.returncode == 0, f"{name}: exit {proc.returncode}\nstderr:\n{proc.stderr}"
    return out


def load_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as fh:
        header = next(csv.reader(fh))
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    assert data.shape[1] == len(header), f"{path}: {data.shape[1]} values per row, {len(header)} columns"
    return {c: data[:, i] for i, c in enumerate(header)}


def _strict_json(path: Path):
    def reject(token):
        raise AssertionError(f"{path}: non-standard JSON constant {token}")
    return json.loads(path.read_text(), parse_constant=reject)


def setpoint_error(t, e0, alpha=4.0, sigma=5.0):
    """Ideal sliding-mode position error of the sliding PD from rest (q~dot(0) = 0).

    The controller drives S_qp = S_p - S_p(0) e^{-alpha t} to 0, with S_p = q~dot + sigma q~ (paper
    eqs. (24)-(25)). On S_qp = 0:  q~dot + sigma q~ = sigma e0 e^{-alpha t}, whose solution is
    q~(t) = e0 (sigma e^{-alpha t} - alpha e^{-sigma t}) / (sigma - alpha). With the paper's gains
    (sigma 5, alpha 4) this is e0 (5 e^{-4t} - 4 e^{-5t}): a sum of e^{-5t} and e^{-4t} modes, dominated by
    e^{-4t} - not a pure e^{-5t} decay.
    """
    return e0 * (sigma * np.exp(-alpha * t) - alpha * np.exp(-sigma * t)) / (sigma - alpha)


# ------------------------------------------------------------------------------------------------
# end-to-end: exit status, files, headers

@pytest.mark.parametrize("name", ["paper_setpoint", "paper_tracking"])
def test_run_exits_0_and_writes_result_files(e2e, name):
    out = _ok(e2e, name)
    _, proc = e2e[name]
    assert "results:" in proc.stdout
    for f in ("sliding_pd.csv", "pd.csv", "summary.json", "metadata.json"):
        assert (out / f).is_file(), f"{name}: {f} missing; got {sorted(p.name for p in out.iterdir())}"
    assert not list(out.glob("*.tmp")), "temporary files left in the results directory"


@pytest.mark.parametrize("name, stop", [("paper_setpoint", 1.5), ("paper_tracking", 2.5)])
def test_csv_header_and_time_grid(e2e, name, stop):
    out = _ok(e2e, name)
    for run in ("sliding_pd", "pd"):
        with open(out / f"{run}.csv", newline="") as fh:
            header = next(csv.reader(fh))
        assert header == EXPECTED_COLUMNS
        c = load_csv(out / f"{run}.csv")
        t = c["time"]
        n_rows = round(stop / (STEP * DECIMATION)) + 1
        assert len(t) == n_rows
        assert t[0] == 0.0 and t[-1] == pytest.approx(stop, abs=1e-12)
        np.testing.assert_allclose(np.diff(t), STEP * DECIMATION, rtol=1e-9)
        for col, v in c.items():
            assert np.all(np.isfinite(v)), f"{run}.csv: non-finite values in {col}"


# ------------------------------------------------------------------------------------------------
# set-point (paper Sec. 4.1): z 1 -> 1.5 m, theta 5 -> 0 deg, lambda_d = 170 N

def test_setpoint_sliding_pd_force_within_1pct_after_transient(e2e):
    c = load_csv(_ok(e2e, "paper_setpoint") / "sliding_pd.csv")
    np.testing.assert_array_equal(c["lambda_d"], LAMBDA_D)
    m = c["time"] > 0.5
    err = np.abs(c["lambda"][m] - LAMBDA_D)
    assert err.max() < 0.01 * LAMBDA_D, f"max |lambda - 170| after 0.5 s = {err.max():.4g} N"


def test_setpoint_sliding_pd_depth_and_pitch_converge(e2e):
    c = load_csv(_ok(e2e, "paper_setpoint") / "sliding_pd.csv")
    t, z, th = c["time"], c["q.z"], c["q.theta"]
    np.testing.assert_array_equal(c["q_d.z"], 1.5)
    np.testing.assert_array_equal(c["q_d.theta"], 0.0)
    assert z[0] == pytest.approx(1.0) and th[0] == pytest.approx(math.radians(5.0))
    # measured: |z - 1.5| = 5.1e-3 m and theta = 0.051 deg at t = 1.5 s
    assert abs(z[-1] - 1.5) < 0.02
    assert abs(th[-1]) < math.radians(0.2)
    # the error follows the ideal sliding-mode response e0 (5 e^{-4t} - 4 e^{-5t}) (docstring of
    # setpoint_error): 0.174 / 0.0323 / 0.0051 m at 0.5 / 1 / 1.5 s; a pure e^{-5t} would give 0.0003 m
    # at 1.5 s, which the controller does not claim.
    m = t >= 0.5
    np.testing.assert_allclose(z[m] - 1.5, setpoint_error(t[m], -0.5), atol=2e-3)
    np.testing.assert_allclose(th[m], setpoint_error(t[m], math.radians(5.0)), atol=math.radians(0.05))
    # monotone approach, no overshoot
    assert np.all(np.diff(z) >= -1e-9) and np.all(z <= 1.5 + 1e-6)


def test_setpoint_pd_has_no_force_to_speak_of(e2e):
    c = load_csv(_ok(e2e, "paper_setpoint") / "pd.csv")
    m = c["time"] > 1.0
    lam = np.abs(c["lambda"][m])
    assert lam.max() < 0.1 * LAMBDA_D, f"PD max |lambda| after 1 s = {lam.max():.4g} N"  # measured 6.1 N
    # ... while the PD does regulate the pose
    assert abs(c["q.z"][-1] - 1.5) < 0.01


# ------------------------------------------------------------------------------------------------
# tracking (paper Sec. 4.2): z_d = 1 + 0.5 sin(2 pi t / 5), lambda_d = 170 N

def test_tracking_reference_is_the_paper_sinusoid(e2e):
    c = load_csv(_ok(e2e, "paper_tracking") / "sliding_pd.csv")
    t = c["time"]
    np.testing.assert_allclose(c["q_d.z"], 1.0 + 0.5 * np.sin(2 * np.pi * t / 5.0), atol=1e-9)
    np.testing.assert_allclose(c["q_dot_d.z"], 0.5 * 2 * np.pi / 5.0 * np.cos(2 * np.pi * t / 5.0), atol=1e-9)


def test_tracking_sliding_pd_force_and_depth(e2e):
    c = load_csv(_ok(e2e, "paper_tracking") / "sliding_pd.csv")
    t = c["time"]
    m = t > 0.5
    err = np.abs(c["lambda"][m] - LAMBDA_D)
    assert err.max() < 0.01 * LAMBDA_D, f"max |lambda - 170| after 0.5 s = {err.max():.4g} N"  # measured 0.024
    ez = np.abs(c["q.z"] - c["q_d.z"])
    assert ez[t > 1.0].max() < 0.01, f"max |z - z_d| after 1 s = {ez[t > 1.0].max():.3g} m"   # measured 6.7e-3
    assert ez[t > 2.0].max() < 1e-3, f"max |z - z_d| after 2 s = {ez[t > 2.0].max():.3g} m"   # measured 7e-5


def test_tracking_pd_force_far_from_reference(e2e):
    c = load_csv(_ok(e2e, "paper_tracking") / "pd.csv")
    m = c["time"] > 1.0
    err = np.abs(c["lambda"][m] - LAMBDA_D)
    assert err.min() > 0.5 * LAMBDA_D, f"PD min |lambda - 170| after 1 s = {err.min():.4g} N"  # measured > 91 N


# ------------------------------------------------------------------------------------------------
# summary.json, metadata.json

@pytest.mark.parametrize("name", ["paper_setpoint", "paper_tracking"])
def test_summary_json(e2e, name):
    out = _ok(e2e, name)
    s = _strict_json(out / "summary.json")
    assert set(s) == {"sliding_pd", "pd"}
    c = load_csv(out / "sliding_pd.csv")
    after = c["time"] >= 0.5
    assert s["sliding_pd"]["max_abs_lambda_error_after_transient"] == pytest.approx(
        np.abs(c["lambda"][after] - c["lambda_d"][after]).max(), rel=1e-9)
    assert s["sliding_pd"]["final_error"]["q.z"] == pytest.approx(c["q.z"][-1] - c["q_d.z"][-1], rel=1e-9)
    assert s["sliding_pd"]["final_error"]["lambda"] == pytest.approx(c["lambda"][-1] - c["lambda_d"][-1], rel=1e-9)


@pytest.mark.parametrize("name, stop", [("paper_setpoint", 1.5), ("paper_tracking", 2.5)])
def test_metadata_json(e2e, name, stop):
    out = _ok(e2e, name)
    meta = _strict_json(out / "metadata.json")
    units = meta["units"]
    with open(out / "sliding_pd.csv", newline="") as fh:
        header = next(csv.reader(fh))
    missing = [c for c in header if c not in units]
    assert not missing, f"columns without units: {missing}"
    expected = {"time": "s", "q.x": "m", "q.z": "m", "q.theta": "rad", "v.u": "m/s", "v.q": "rad/s",
                "q_dot.theta": "rad/s", "lambda": "N", "lambda_d": "N", "varphi": "m", "u.X": "N",
                "u.M": "N.m", "S_qF": "N.s", "q_d.z": "m", "q_dot_d.z": "m/s"}
    for col, unit in expected.items():
        assert units[col] == unit, f"unit of {col}: {units[col]!r}, expected {unit!r}"

    assert meta["stop_used"] == pytest.approx(stop)
    assert meta["scenario"]["name"] == name
    assert meta["scenario"]["experiment"]["step"] == pytest.approx(STEP)

    v = meta["versions"]
    assert v["subcontact"] == subcontact.__version__
    for k in ("fmpy", "numpy", "python"):
        assert isinstance(v.get(k), str) and v[k], f"versions.{k} missing"
    assert v["numpy"] == np.__version__

    assert set(meta["fmus"]) == {"sliding_pd", "pd"}
    expected_fmu = {"sliding_pd": "SlidingPDController", "pd": "PDController"}
    for run, inst in meta["fmus"].items():
        assert set(inst) == {"reference", "controller", "plant"}
        assert Path(inst["controller"]["file"]).name == f"{expected_fmu[run]}.fmu"
        assert Path(inst["plant"]["file"]).name == "SubmarinePlant.fmu"
        for iname, d in inst.items():
            assert re.fullmatch(r"[0-9a-f]{64}", d["sha256"]), f"{run}.{iname}: sha256 {d['sha256']!r}"
            f = Path(d["file"])
            if f.is_file():
                assert d["sha256"] == hashlib.sha256(f.read_bytes()).hexdigest(), f"{run}.{iname}: digest"
                with zipfile.ZipFile(f) as z:     # how the FMU ran: its Cython-compiled modules (a Python FMU),
                    # not the C kernels' extension modules every Python FMU carries; none in a standalone one
                    n_so = sum(1 for nm in z.namelist() if nm.startswith("resources/") and nm.endswith(".so")
                               and nm.rpartition("/")[2].split(".")[0] not in KERNEL_EXTENSIONS)
                    kind = "standalone" if any(nm.startswith("sources/") for nm in z.namelist()) else "python"
                assert d["kind"] == kind == "standalone", f"{run}.{iname}: the run used {d['kind']} FMUs"
                assert d["compiled_modules"] == n_so == 0, f"{run}.{iname}: compiled"


# ------------------------------------------------------------------------------------------------
# figures and `subcontact plot`

def test_result_files_have_normal_permissions(e2e):
    """The atomic writer (mkstemp, mode 0600) must not make results private: CSV/JSON get the same mode
    as any file written with open() under the current umask (like the figures)."""
    import os
    out = _ok(e2e, "paper_setpoint")
    umask = os.umask(0)
    os.umask(umask)
    want = 0o666 & ~umask
    modes = {p.name: oct(p.stat().st_mode & 0o777) for p in sorted(out.iterdir())}
    bad = {n: m for n, m in modes.items() if n.endswith((".csv", ".json")) and m != oct(want)}
    assert not bad, f"expected mode {oct(want)} (umask {oct(umask)}), got {bad}; all: {modes}"


def _assert_pngs(d: Path, numbers):
    for n in numbers:
        found = list(d.glob(f"fig{n}_*.png"))
        assert len(found) == 1, f"fig{n}_*.png: found {[p.name for p in found]} in {d}"
        b = found[0].read_bytes()
        assert len(b) > 1000 and b[:8] == b"\x89PNG\r\n\x1a\n", f"{found[0].name} is not a non-empty PNG"


def test_setpoint_figures_1_to_5(e2e):
    out = _ok(e2e, "paper_setpoint")
    _assert_pngs(out, range(1, 6))
    assert not list(out.glob("fig6_*.png"))


def test_tracking_figures_6_to_10(e2e):
    out = _ok(e2e, "paper_tracking")
    _assert_pngs(out, range(6, 11))
    assert not list(out.glob("fig1_*.png"))


def test_plot_recreates_figures(e2e, tmp_path, capsys):
    src = _ok(e2e, "paper_setpoint")
    d = tmp_path / "copy"
    d.mkdir()
    for f in ("sliding_pd.csv", "pd.csv", "summary.json", "metadata.json", ".subcontact-results"):
        shutil.copy2(src / f, d / f)
    for f in d.glob("fig*.png"):
        f.unlink()
    assert not list(d.glob("*.png"))
    assert cli.main(["plot", str(d)]) == 0
    printed = capsys.readouterr().out.split()
    _assert_pngs(d, range(1, 6))
    assert sorted(Path(p).name for p in printed) == sorted(p.name for p in d.glob("fig*.png"))
    # the redrawn figures are ours (a later run into this directory replaces them)
    from subcontact.results import read_marker
    assert {p.name for p in d.glob("fig*.png")} <= set(read_marker(d))


def test_plot_nonexistent_dir_exits_2(capsys):
    assert cli.main(["plot", "/nonexistent"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "/nonexistent" in err[0] and "metadata.json" in err[0]


def test_plot_nonexistent_dir_exits_2_subprocess():
    p = subprocess.run([PY, "-m", "subcontact", "plot", "/nonexistent"], cwd=REPO, capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1 and "/nonexistent" in p.stderr


# ------------------------------------------------------------------------------------------------
# interrupted runs leave no truncated result file

def _good_csv(path: Path) -> bytes:
    cols = ["time", "a", "b"]
    write_csv_atomic(path, cols, np.arange(30.0).reshape(10, 3))
    return path.read_bytes()


def test_write_csv_atomic_interrupted_keeps_existing_file(tmp_path, monkeypatch):
    path = tmp_path / "run.csv"
    good = _good_csv(path)
    assert good.startswith(b"time,a,b\n") and good.count(b"\n") == 11

    calls = []

    def savetxt_then_interrupt(fh, data, *a, **k):
        calls.append(1)
        fh.write("0,1,2\n3,4")        # half a file, then Ctrl-C
        fh.flush()
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savetxt", savetxt_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        write_csv_atomic(path, ["time", "a", "b"], np.ones((1000, 3)))
    assert calls, "write_csv_atomic does not write through numpy.savetxt any more; test is void"
    assert path.read_bytes() == good
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv"]


def test_write_csv_atomic_failure_leaves_no_file(tmp_path, monkeypatch):
    def savetxt_fail(fh, data, *a, **k):
        fh.write("0,1")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savetxt", savetxt_fail)
    with pytest.raises(OSError):
        write_csv_atomic(tmp_path / "new.csv", ["time"], np.ones((3, 1)))
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory, fmus):
    """Start the full set-point run (5 s simulated, ~30 s), SIGINT it ~2 s into the co-simulation."""
    import os
    out = tmp_path_factory.mktemp("interrupted") / "results"
    tmpdir = tmp_path_factory.mktemp("interrupted-tmpdir")
    # a background child of a non-interactive shell may inherit SIGINT = ignored: restore the default
    p = subprocess.Popen([PY, "-m", "subcontact", "run", "scenarios/paper_setpoint.toml", "--out", str(out),
                          "--fmus", str(fmus)], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
                         env={**os.environ, "TMPDIR": str(tmpdir)})
    err = bytearray()

    def pump():
        for chunk in iter(lambda: p.stderr.read1(4096), b""):
            err.extend(chunk)

    th = threading.Thread(target=pump, daemon=True)
    th.start()
    t0 = time.monotonic()
    while b"step/s" not in err and p.poll() is None and time.monotonic() - t0 < 30:   # progress bar shown
        time.sleep(0.05)
    time.sleep(1.5)
    assert p.poll() is None, f"run ended before it could be interrupted:\n{err.decode(errors='replace')}"
    p.send_signal(signal.SIGINT)
    try:
        p.wait(timeout=60)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
    so = p.stdout.read()
    th.join(timeout=10)
    INTERRUPTED_TMPDIR.append(tmpdir)
    return out, p.returncode, so.decode(errors="replace"), err.decode(errors="replace")


INTERRUPTED_TMPDIR = []


def test_interrupted_run_leaves_nothing_in_tmpdir(interrupted):
    """The FMUs the run extracted into TMPDIR are removed on Ctrl-C too."""
    left = sorted(p.name for p in INTERRUPTED_TMPDIR[-1].iterdir())
    assert not left, left


def test_interrupted_run_exit_status_and_one_line_reason(interrupted):
    out, rc, stdout, stderr = interrupted
    assert rc == 1, f"exit status {rc}; stderr tail: {stderr[-500:]!r}"
    lines = [ln for ln in re.split(r"[\r\n]", stderr) if ln.strip()]
    reasons = [i for i, ln in enumerate(lines) if ln.startswith("subcontact: error:")]
    assert len(reasons) == 1, f"expected one 'subcontact: error:' line; stderr tail: {stderr[-500:]!r}"
    reason = lines[reasons[0]]
    assert "interrupted" in reason, f"reason does not say 'interrupted': {reason!r}"
    assert reasons[0] == len(lines) - 1, f"reason is not one line (continues after): {lines[reasons[0]:]!r}"


def test_interrupted_run_leaves_no_partial_file(interrupted):
    out, rc, _, stderr = interrupted
    files = sorted(p.name for p in out.iterdir()) if out.exists() else []
    assert not [f for f in files if f.endswith(".tmp") or ".tmp" in f], f"temporary files left: {files}"
    n_rows = round(5.0 / (STEP * DECIMATION)) + 1
    for f in files:
        if f.endswith(".csv"):
            c = load_csv(out / f)           # a truncated last line would fail here
            assert len(c["time"]) == n_rows and c["time"][-1] == pytest.approx(5.0), f"{f} is incomplete"
