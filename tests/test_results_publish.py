"""A user's files are sacred: all-or-nothing publishing on every file system, the
results-directory marker, a user's FMU directory never written to, the lock between concurrent runs,
and partial results of a diverged run kept with ``allow_unstable_step``.

Each test fails on the publish of before (delete the old files, then move the new ones in).
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from subcontact import results
from subcontact.results import MARKER, ResultsDirError, ResultsTarget, read_marker
from cli_helpers import one_line, run_cli

REPO = Path(__file__).resolve().parents[1]
PY = sys.executable
SETPOINT = REPO / "scenarios" / "paper_setpoint.toml"
SHM = Path("/dev/shm")


def snapshot(d: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(Path(d).iterdir()) if p.is_file()}


def run_args(out, fmus, stop="0.01", scen=SETPOINT):
    return ["run", str(scen), "--stop", stop, "--out", str(out), "--quiet", "--no-figures", "--fmus", str(fmus)]


def stop_used(d: Path) -> float:
    return json.loads((d / "metadata.json").read_text())["stop_used"]


# -- 1: all-or-nothing on every file system ------------------------------------------------------

@pytest.mark.skipif(not SHM.is_dir() or os.stat(SHM).st_dev == os.stat(REPO).st_dev,
                    reason="needs /dev/shm on another file system than the work disk")
def test_out_symlink_into_another_file_system_publishes_the_new_set(tmp_path, capsys, fmus):
    """The issue's repro: results copied into /dev/shm, --out a symlink to them from the work disk."""
    prev = tmp_path / "prev"
    rc, _, err = run_cli(capsys, run_args(prev, fmus, "0.01"))
    assert rc == 0, err
    shm = Path(shutil.copytree(prev, SHM / f"subcontact-test-{os.getpid()}-{tmp_path.name}"))
    try:
        link = tmp_path / "link"
        link.symlink_to(shm)
        rc, _, err = run_cli(capsys, run_args(link, fmus, "0.02"))
        assert rc == 0, err
        names = {p.name for p in shm.iterdir()}
        assert {"sliding_pd.csv", "pd.csv", "summary.json", "metadata.json", MARKER} <= names
        assert stop_used(shm) == 0.02
        rows = np.loadtxt(shm / "pd.csv", delimiter=",", skiprows=1)
        assert rows[-1, 0] == pytest.approx(0.02)
        assert link.is_symlink()                     # the user's symlink is left as it was
        leftovers = [p.name for p in SHM.iterdir() if p.name.startswith(f".{shm.name}.partial")]
        assert not leftovers
    finally:
        shutil.rmtree(shm, ignore_errors=True)
        (SHM / f".{shm.name}.lock").unlink(missing_ok=True)


def _fake_set(stage: Path, tag: int, n_files: int = 4):
    for i in range(n_files):
        (stage / f"f{i}.txt").write_text(f"{tag}\n" * 50)


def test_a_reader_sees_the_complete_old_or_new_set_at_every_instant(tmp_path):
    """200 publishes while another thread reads the directory as fast as it can: every look (open the
    directory, then read its files relative to it) shows one complete set: all files present, all from
    the same publish. (The publish of before replaced files inside one directory: mixtures and gaps.)"""
    out = tmp_path / "res"
    target = ResultsTarget(out)
    with target.locked():
        s = target.new_stage()
        _fake_set(s, 0)
        target.publish(s)
    bad, looks = [], [0]
    done = threading.Event()

    def reader():
        while not done.is_set():
            try:
                dfd = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
            except FileNotFoundError:
                bad.append("no directory")
                continue
            try:
                tags = set()
                for i in range(4):
                    fd = os.open(f"f{i}.txt", os.O_RDONLY, dir_fd=dfd)
                    with os.fdopen(fd) as fh:
                        tags.add(fh.readline().strip())
            except FileNotFoundError as exc:
                # a file missing from the directory that is still the target is a broken set; from an old
                # set that was swapped out and is being deleted, it is a reader that came too late
                try:
                    current = os.stat(out).st_ino == os.fstat(dfd).st_ino
                except FileNotFoundError:
                    current = False
                if current:
                    bad.append(f"missing {exc.filename}")
                continue
            finally:
                os.close(dfd)
            looks[0] += 1
            if len(tags) != 1:
                bad.append(f"mixed {tags}")

    th = threading.Thread(target=reader)
    th.start()
    try:
        for tag in range(1, 201):
            with target.locked():
                s = target.new_stage()
                _fake_set(s, tag)
                target.publish(s)
    finally:
        done.set()
        th.join()
    assert looks[0] > 50
    assert not bad, f"{len(bad)} of {looks[0]} looks saw a broken set, e.g. {bad[:3]}"
    assert (out / "f3.txt").read_text().startswith("200\n")


def test_a_failing_exchange_leaves_the_old_set(tmp_path, capsys, fmus, monkeypatch):
    out = tmp_path / "res"
    rc, _, err = run_cli(capsys, run_args(out, fmus, "0.01"))
    assert rc == 0, err
    before = snapshot(out)

    def broken(a, b):
        raise OSError(errno.EIO, "Input/output error (injected)", str(a))

    monkeypatch.setattr(results, "exchange", broken)
    rc, _, err = run_cli(capsys, run_args(out, fmus, "0.02"))
    assert rc == 2 and "injected" in one_line(err)
    assert snapshot(out) == before
    assert not [p for p in tmp_path.iterdir() if ".partial-" in p.name or ".old-" in p.name]


@pytest.mark.parametrize("fail_second_rename", [False, True])
def test_fallback_without_rename_exchange(tmp_path, monkeypatch, fail_second_rename):
    """A file system without RENAME_EXCHANGE: old aside, new in, old deleted; a failure moves the old back."""
    out = tmp_path / "res"
    target = ResultsTarget(out)
    with target.locked():
        s = target.new_stage()
        _fake_set(s, 1)
        target.publish(s)

    def unsupported(a, b):
        raise OSError(errno.EINVAL, "Invalid argument", str(a))

    monkeypatch.setattr(results, "exchange", unsupported)
    real_rename = os.rename
    calls = []

    def rename(a, b):
        calls.append((a, b))
        if fail_second_rename and len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device (injected)")
        return real_rename(a, b)

    monkeypatch.setattr(results.os, "rename", rename)
    with target.locked():
        s = target.new_stage()
        _fake_set(s, 2)
        if fail_second_rename:
            with pytest.raises(OSError, match="injected"):
                target.publish(s)
        else:
            target.publish(s)
    expected = "1\n" if fail_second_rename else "2\n"
    assert all((out / f"f{i}.txt").read_text().startswith(expected) for i in range(4))
    assert not [p for p in tmp_path.iterdir() if ".old-" in p.name]


def test_target_that_cannot_be_renamed_is_published_file_by_file(tmp_path, monkeypatch):
    """A mount point (or a directory whose parent is not writable): staged inside, moved in file by file;
    the files of the old set that the new one lacks are removed, a user's file stays."""
    out = tmp_path / "res"
    target = ResultsTarget(out)
    with target.locked():
        s = target.new_stage()
        _fake_set(s, 1, n_files=5)
        target.publish(s)
    (out / "notes.txt").write_text("mine")
    monkeypatch.setattr(results.os.path, "ismount", lambda p: Path(p) == out)
    target = ResultsTarget(out)
    with target.locked():
        assert target.inside
        s = target.new_stage()
        assert s.parent == out
        _fake_set(s, 2, n_files=3)
        target.publish(s)
    assert sorted(p.name for p in out.iterdir()) == sorted([MARKER, ".subcontact-lock", "f0.txt", "f1.txt",
                                                             "f2.txt", "notes.txt"])
    assert (out / "f0.txt").read_text().startswith("2\n") and (out / "notes.txt").read_text() == "mine"
    assert read_marker(out) == ["f0.txt", "f1.txt", "f2.txt"]


# -- 2: only a directory we created is replaced ----------------------------------------------------

def test_foreign_directory_is_refused_and_untouched(tmp_path, capsys, fmus):
    """The issue's repro: a thesis directory with fig1.png, summary.json and a metadata.json naming thesis.tex."""
    d = tmp_path / "thesis"
    d.mkdir()
    (d / "thesis.tex").write_text("\\documentclass{article}")
    (d / "fig1_q_v.png").write_bytes(b"\x89PNG mine")
    (d / "summary.json").write_text("{}")
    (d / "metadata.json").write_text(json.dumps({"files": {"x": "thesis.tex"}}))
    before = snapshot(d)
    rc, _, err = run_cli(capsys, run_args(d, fmus))
    line = one_line(err)
    assert rc == 2 and str(d) in line and "did not create" in line
    assert snapshot(d) == before and sorted(p.name for p in d.iterdir()) == sorted(before)


def test_empty_existing_directory_is_used_and_marked(tmp_path, capsys, fmus):
    d = tmp_path / "empty"
    d.mkdir()
    rc, _, err = run_cli(capsys, run_args(d, fmus))
    assert rc == 0, err
    assert set(read_marker(d)) == {"pd.csv", "sliding_pd.csv", "summary.json", "metadata.json"}


def test_a_users_files_in_a_results_directory_are_kept(tmp_path, capsys, fmus):
    """A file or folder the user added to a results directory survives a re-run; a stale CSV of a run
    the scenario no longer has goes."""
    out = tmp_path / "res"
    rc, _, err = run_cli(capsys, run_args(out, fmus))
    assert rc == 0, err
    (out / "notes.txt").write_text("my notes")
    (out / "analysis").mkdir()
    (out / "analysis" / "a.py").write_text("print(1)")
    one = tmp_path / "one.toml"
    text = SETPOINT.read_text()
    one.write_text(text[: text.index("[[runs]]\nname = \"pd\"")] + text[text.index("[outputs]"):])
    rc, _, err = run_cli(capsys, run_args(out, fmus, scen=one))
    assert rc == 0, err
    assert (out / "notes.txt").read_text() == "my notes" and (out / "analysis" / "a.py").read_text() == "print(1)"
    assert not (out / "pd.csv").exists()
    assert sorted(read_marker(out)) == ["metadata.json", "sliding_pd.csv", "summary.json"]


def test_a_users_file_with_the_name_of_a_result_is_not_overwritten(tmp_path, capsys, fmus):
    out = tmp_path / "res"
    rc, _, err = run_cli(capsys, run_args(out, fmus))
    assert rc == 0, err
    marker = json.loads((out / MARKER).read_text())
    marker["files"].remove("pd.csv")            # pd.csv is now the user's file
    (out / MARKER).write_text(json.dumps(marker))
    (out / "pd.csv").write_text("mine")
    rc, _, err = run_cli(capsys, run_args(out, fmus))
    assert rc == 2 and "pd.csv" in one_line(err)
    assert (out / "pd.csv").read_text() == "mine"


def test_plot_refuses_a_directory_we_did_not_write(tmp_path, capsys, fmus):
    out = tmp_path / "res"
    rc, _, err = run_cli(capsys, run_args(out, fmus))
    assert rc == 0, err
    (out / MARKER).unlink()
    (out / "fig1_q_v.png").write_bytes(b"mine")
    rc, _, err = run_cli(capsys, ["plot", str(out)])
    assert rc == 2 and "marker" in one_line(err)
    assert (out / "fig1_q_v.png").read_bytes() == b"mine"


# -- 3: a user's FMU directory is never written to ---------------------------------------------------

def _truncate(p: Path):
    p.write_bytes(p.read_bytes()[: 3000])


def _foreign(p: Path):
    """Same FMU with another version in its modelDescription.xml (a build from other sources)."""
    tmp = p.with_suffix(".tmp")
    with zipfile.ZipFile(p) as zin, zipfile.ZipFile(tmp, "w") as zout:
        for it in zin.infolist():
            data = zin.read(it.filename)
            if it.filename == "modelDescription.xml":
                data = data.replace(b'version="', b'version="9.9.9+deadbeef0000" old="', 1)
            zout.writestr(it, data)
    tmp.replace(p)


def _bad_xml(p: Path):
    tmp = p.with_suffix(".tmp")
    with zipfile.ZipFile(p) as zin, zipfile.ZipFile(tmp, "w") as zout:
        for it in zin.infolist():
            data = zin.read(it.filename)
            zout.writestr(it, data[:-40] if it.filename == "modelDescription.xml" else data)
    tmp.replace(p)


@pytest.mark.parametrize("damage", ["truncated", "not_zip", "foreign", "bad_xml", "directory", "fifo", "missing"])
def test_fmus_dir_with_a_damaged_or_foreign_fmu_is_an_error_and_untouched(tmp_path, capsys, fmus, damage):
    d = Path(shutil.copytree(fmus, tmp_path / "myfmus"))
    p = d / "PDController.fmu"
    if damage == "truncated":
        _truncate(p)
    elif damage == "not_zip":
        p.write_text("this is my own file")
    elif damage == "foreign":
        _foreign(p)
    elif damage == "bad_xml":
        _bad_xml(p)
    elif damage == "directory":
        p.unlink()
        p.mkdir()
    elif damage == "fifo":
        p.unlink()
        os.mkfifo(p)
    else:
        p.unlink()
    before = {q.name: (q.read_bytes() if q.is_file() else None) for q in d.iterdir()}
    for argv in (run_args(tmp_path / "out", d), ["validate", "--fmus", str(d)]):
        if argv[0] == "validate" and damage in ("foreign",):
            continue                          # validate checks an FMU as it is, whatever built it
        rc, _, err = run_cli(capsys, argv)
        line = one_line(err)
        assert rc == 2 and "PDController.fmu" in line, (argv[0], line)
    after = {q.name: (q.read_bytes() if q.is_file() else None) for q in d.iterdir()}
    assert after == before, "the user's FMU directory was written to"
    assert not (tmp_path / "out").exists()


# -- 4: two runs into one directory -------------------------------------------------------------------

def test_two_concurrent_runs_into_one_directory(tmp_path, fmus):
    """A second process started while the first one runs fails at once naming the first one's pid; the
    first one publishes a consistent set."""
    out = tmp_path / "res"
    cmd = [PY, "-m", "subcontact", "run", str(SETPOINT), "--out", str(out), "--quiet", "--no-figures",
           "--fmus", str(fmus)]
    first = subprocess.Popen(cmd + ["--stop", "1.0"], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    lock = tmp_path / ".res.lock"
    t0 = time.monotonic()
    while not (lock.is_file() and lock.read_text().strip() == str(first.pid)) and time.monotonic() - t0 < 60:
        assert first.poll() is None, first.communicate()
        time.sleep(0.02)
    second = subprocess.run(cmd + ["--stop", "0.01"], cwd=REPO, capture_output=True, text=True, timeout=120)
    o, e = first.communicate(timeout=300)
    assert first.returncode == 0, e
    assert second.returncode == 2, second.stderr
    line = one_line(second.stderr)
    assert "another subcontact run" in line and str(first.pid) in line
    assert stop_used(out) == 1.0
    for name in ("pd.csv", "sliding_pd.csv"):
        t = np.loadtxt(out / name, delimiter=",", skiprows=1, usecols=0)
        assert t[-1] == pytest.approx(1.0)
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) == {"sliding_pd", "pd"}


def test_lock_is_released_after_a_run_and_a_killed_runs_stage_is_removed(tmp_path):
    out = tmp_path / "res"
    stale = tmp_path / ".res.partial-999999999"      # a run killed with SIGKILL left its stage
    stale.mkdir()
    (stale / "x.csv").write_text("1")
    target = ResultsTarget(out)
    with target.locked():
        assert not stale.exists()
        with pytest.raises(ResultsDirError, match="another subcontact run"):
            with ResultsTarget(out).locked():
                pass
    with ResultsTarget(out).locked():     # released
        pass


# -- 5: allow_unstable_step keeps what it has ---------------------------------------------------------

def _early_divergence(tmp_path) -> Path:
    """2e-4 s > the bound 1.51e-4 s: the sliding PD diverges within 0.5 s; one row per 2 s (decimation
    10000) so it diverges before its second recorded row; the PD completes."""
    text = SETPOINT.read_text()
    text = text.replace("stop = 5.0", "stop = 0.5").replace("step = 5e-5 ", "step = 2e-4 ")
    text = text.replace("decimation = 20 ", "decimation = 10000\nallow_unstable_step = true ")
    text = text.replace("transient = 0.5", "transient = 0.02").replace("figures = true", "figures = false")
    p = tmp_path / "unstable.toml"
    p.write_text(text)
    return p


def test_divergence_before_the_second_recorded_row_keeps_every_run(tmp_path, capsys, fmus):
    out = tmp_path / "study"
    rc, stdout, err = run_cli(capsys, ["run", str(_early_divergence(tmp_path)), "--out", str(out), "--fmus",
                                       str(fmus)])
    assert rc == 0, err                 # the scenario asked for it (allow_unstable_step = true)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["pd"]["status"] == "completed"
    assert summary["sliding_pd"]["status"].startswith("diverged at t = ")
    pd = np.loadtxt(out / "pd.csv", delimiter=",", skiprows=1, ndmin=2)
    assert pd[:, 0].tolist() == pytest.approx([0.0, 0.5])          # first and last sample
    sl = np.loadtxt(out / "sliding_pd.csv", delimiter=",", skiprows=1, ndmin=2)
    assert len(sl) == summary["sliding_pd"]["samples"] >= 1 and np.all(np.isfinite(sl))
    assert "DIVERGED" in stdout and "sliding_pd!" in stdout          # marked in the table
