"""A sweep's output directory holds one sweep's rows: resuming with other settings is refused (naming the
difference), a second sweep into a directory in use is refused (naming the first one's pid), a damaged
journal line is skipped with a warning (that point runs again), and a ``--dask`` address that is not a
Dask scheduler is one line, exit 2, within the probe's timeout (socket servers on 127.0.0.1 started here).
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import textwrap
import threading
import time
import zipfile
from pathlib import Path

import pandas as pd
import pytest

from subcontact import cli
from subcontact import sweep as sw
from subcontact.sweep import dask_executor as sw_dask, rows as sw_rows, table as sw_table
from subcontact.results import ResultsDirError, ResultsTarget

REPO = Path(__file__).resolve().parents[1]
SETPOINT = (REPO / "scenarios" / "paper_setpoint.toml").as_posix()


def _sweep_file(tmp_path, values=(500.0, 1000.0), extra="", name="s.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(f"""
    [sweep]
    name = "t"
    scenario = "{SETPOINT}"
    set = ["experiment.stop=0.02"]
    runs = ["sliding_pd"]
    {extra}
    [grid]
    "runs.0.gains.eta" = [{", ".join(repr(v) for v in values)}]
    """))
    return p


def _sweep(p, out, fmus, *args):
    return cli.main(["sweep", str(p), "--out", str(out), "--quiet", "--workers", "1", "--fmus", str(fmus), *args])


# ------------------------------------------------------------------------------------------------
# identity

def test_resuming_with_other_settings_is_refused_naming_the_difference(tmp_path, capsys, fmus):
    p, out = _sweep_file(tmp_path), tmp_path / "o"
    assert _sweep(p, out, fmus, "--set", "experiment.stop=0.03") == 0
    table = (out / "table.parquet").read_bytes()
    state = json.loads((out / "sweep.json").read_text())
    assert state["identity"]["scenario"]["experiment"]["stop"] == 0.03
    capsys.readouterr()
    assert _sweep(p, out, fmus) == 2                  # the sweep file's own stop, 0.02
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "experiment.stop: 0.03 then, 0.02 now" in err[0] and "2 rows" in err[0], err
    # nothing mixed: the table and the state are those of the first invocation
    assert (out / "table.parquet").read_bytes() == table
    assert json.loads((out / "sweep.json").read_text()) == state
    # the same settings resume (nothing to run); more grid values run only the new point
    assert _sweep(p, out, fmus, "--set", "experiment.stop=0.03") == 0
    assert "ran 0 now, 2 already in the table" in capsys.readouterr().out
    assert _sweep(_sweep_file(tmp_path, (500.0, 1000.0, 2000.0)), out, fmus, "--set", "experiment.stop=0.03") == 0
    assert "ran 1 now, 2 already in the table" in capsys.readouterr().out
    df = pd.read_parquet(out / "table.parquet")
    assert len(df) == 3 and df["hash"].is_unique and set(df["step"]) == {5e-5}


def test_other_tolerance_seed_or_runs_are_other_sweeps(tmp_path, capsys, fmus):
    p, out = _sweep_file(tmp_path, (500.0,)), tmp_path / "o"
    assert _sweep(p, out, fmus) == 0
    for extra, words in (("", None),
                         ('[outputs]\nforce_tolerance = 0.05', "force_tolerance: 0.01 then, 0.05 now"),
                         ('controller_model = "actual"', 'controller_model: "nominal" then, "actual" now')):
        text = p.read_text()
        if extra.startswith("[outputs]"):
            body = text + "\n" + extra + "\n"
        else:
            body = text.replace('runs = ["sliding_pd"]', 'runs = ["sliding_pd"]\n' + extra)
        q = tmp_path / "q.toml"
        q.write_text(body)
        capsys.readouterr()
        rc = _sweep(q, out, fmus)
        err = capsys.readouterr().err
        if words is None:
            assert rc == 0, err
        else:
            assert rc == 2 and words in err, err


def test_an_fmu_with_other_bytes_is_another_sweep(tmp_path, capsys, fmus):
    """The FMUs' SHA-256 are part of the identity: a rebuilt (here: re-commented) plant refuses the resume."""
    mine = tmp_path / "fmus"
    mine.mkdir()
    for f in Path(fmus).glob("*.fmu"):
        (mine / f.name).write_bytes(f.read_bytes())
    p, out = _sweep_file(tmp_path, (500.0,)), tmp_path / "o"
    assert _sweep(p, out, mine) == 0
    with zipfile.ZipFile(mine / "SubmarinePlant.fmu", "a") as z:
        z.comment = b"rebuilt"
    capsys.readouterr()
    assert _sweep(p, out, mine) == 2
    err = capsys.readouterr().err
    assert "FMU SubmarinePlant: sha256" in err and "other settings" in err, err


def test_a_table_without_a_recorded_identity_is_not_resumed(tmp_path, capsys, fmus):
    p, out = _sweep_file(tmp_path, (500.0,)), tmp_path / "o"
    assert _sweep(p, out, fmus) == 0
    state = json.loads((out / "sweep.json").read_text())
    del state["identity"]
    (out / "sweep.json").write_text(json.dumps(state))
    capsys.readouterr()
    assert _sweep(p, out, fmus) == 2
    assert "records no identity" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------
# lock

def test_a_sweep_holds_the_lock_of_its_output_directory(tmp_path, fmus, monkeypatch):
    """While a sweep runs, its --out is locked (the same lock as `subcontact run`): another taker is
    refused with this process's pid."""
    p, out = _sweep_file(tmp_path, (500.0,)), tmp_path / "o"
    seen = []
    real = sw_rows._simulate

    def during(scen, run, fmu_dir, **kw):
        try:
            with ResultsTarget(out).locked(marker=False):
                seen.append("got the lock")
        except ResultsDirError as exc:
            seen.append(str(exc))
        return real(scen, run, fmu_dir, **kw)
    monkeypatch.setattr(sw_rows, "_simulate", during)
    sw.run_sweep(sw.load_sweep(p), out, workers=1, fmu_dir=fmus, progress=False)
    assert len(seen) == 1 and f"pid {os.getpid()}" in seen[0], seen
    with ResultsTarget(out).locked(marker=False):      # released at the end
        pass


def test_a_second_sweep_into_the_same_directory_is_refused_with_the_pid(tmp_path, capsys, fmus):
    """Two processes: the first sweep (6 points) runs; the second (a subset) is refused, exit 2, naming the
    first's pid; the first completes with all its rows and removes its journal."""
    vals = (300.0, 500.0, 700.0, 1000.0, 1500.0, 2000.0)
    p, out = _sweep_file(tmp_path, vals), tmp_path / "o"
    q = _sweep_file(tmp_path, vals[:4], name="subset.toml")
    lock = tmp_path / ".o.lock"
    first = subprocess.Popen([sys.executable, "-m", "subcontact", "sweep", str(p), "--out", str(out), "--quiet",
                              "--workers", "1", "--fmus", str(fmus), "--set", "experiment.stop=0.5"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(600):                              # until the first holds the lock (bounded: 60 s)
            if lock.is_file() and lock.read_text().strip() == str(first.pid):
                break
            assert first.poll() is None, first.communicate()
            time.sleep(0.1)
        rc = _sweep(q, out, fmus, "--set", "experiment.stop=0.5")
        err = capsys.readouterr().err.strip().splitlines()
        still_running = first.poll() is None
        o, e = first.communicate(timeout=600)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert still_running, "the first sweep ended before the second was tried: the test proves nothing"
    assert rc == 2 and len(err) == 1 and f"pid {first.pid}" in err[0], err
    assert first.returncode == 0, e
    df = pd.read_parquet(out / "table.parquet")
    assert len(df) == 6 and sorted(df["runs.0.gains.eta"]) == sorted(vals) and df["hash"].is_unique
    assert not (out / "rows.jsonl").exists()


# ------------------------------------------------------------------------------------------------
# journal

def test_damaged_journal_lines_are_skipped_with_a_warning_and_rerun(tmp_path, capsys, fmus, monkeypatch):
    p, out = _sweep_file(tmp_path, (500.0, 1000.0, 2000.0)), tmp_path / "o"
    s = sw.load_sweep(p)
    sw.run_sweep(s, out, workers=1, fmu_dir=fmus, progress=False)
    df = pd.read_parquet(out / "table.parquet")
    rows = df.to_dict("records")
    keep, journal_ok, damaged = rows[0], rows[1], dict(rows[2])
    # the table keeps one row; the journal holds one good row and damaged lines (one of them the third row
    # with a list as its hash)
    sw_table.write_table(out, [keep], list(s.varied))
    damaged["hash"] = [1, 2]
    lines = [json.dumps({"point": 7}), json.dumps(damaged), json.dumps([1, 2, 3]), "{not json",
             json.dumps(dict(journal_ok, status=["x"])), json.dumps(journal_ok),
             json.dumps(dict(journal_ok, hash="0" * 16, **{"runs.0.gains.eta": "b"}))]
    (out / "rows.jsonl").write_text("\n".join(lines) + "\n")
    ran = []
    real = sw_rows._simulate
    monkeypatch.setattr(sw_rows, "_simulate", lambda scen, run, fmu_dir, **kw: ran.append(scen.runs[0].gains.eta)
                        or real(scen, run, fmu_dir, **kw))
    warnings = []
    rep = sw.run_sweep(sw.load_sweep(p), out, workers=1, fmu_dir=fmus, progress=False, warn=warnings.append)
    assert len(warnings) == 1 and "rows.jsonl: skipped 6 damaged line(s)" in warnings[0], warnings
    for words in ("line 1: hash None", "line 2: hash [1, 2]", "line 3: a JSON list"):
        assert words in warnings[0], warnings
    assert ran == [2000.0] and rep["executed"] == 1           # only the point of the damaged line ran again
    df2 = pd.read_parquet(out / "table.parquet")
    assert len(df2) == 3 and df2["hash"].is_unique and set(df2["hash"]) == set(df["hash"])
    assert not (out / "rows.jsonl").exists()


def test_the_cli_prints_the_journal_warning_as_one_line(tmp_path, capsys, fmus):
    p, out = _sweep_file(tmp_path, (500.0,)), tmp_path / "o"
    assert _sweep(p, out, fmus) == 0
    (out / "rows.jsonl").write_text(json.dumps({"hash": {"a": 1}}) + "\n")
    capsys.readouterr()
    assert _sweep(p, out, fmus) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("subcontact: warning:") and "line 1" in err[0], err


# ------------------------------------------------------------------------------------------------
# --dask addresses

class _Server:
    """A TCP server on 127.0.0.1 that accepts connections and answers each with ``reply`` (None: never
    answers, b"": closes it at once), until closed."""

    def __init__(self, reply: bytes | None):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.reply, self.stop, self.conns = reply, threading.Event(), []
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while not self.stop.is_set():
            try:
                c, _ = self.sock.accept()
            except OSError:
                continue
            if self.reply == b"":
                c.close()
                continue
            self.conns.append(c)
            if self.reply is not None:
                try:
                    c.sendall(self.reply)
                except OSError:
                    pass

    def close(self):
        self.stop.set()
        self.thread.join(5)
        for c in self.conns:
            c.close()
        self.sock.close()


HTTP = b"HTTP/1.1 400 Bad Request\r\nContent-Type: text/plain\r\nContent-Length: 11\r\n\r\nBad Request"


@pytest.mark.parametrize("reply, words", [
    (None, "sent no handshake within 1 s"),
    (HTTP, "not a Dask scheduler: it answered b'HTTP/1.1'"),
    (b"\xff" * 64, "not a Dask scheduler: it answered"),
    (b"\x20\x00\x00\x00\x00\x00\x00\x00" + b"\x01" * 32, "is not a Dask handshake"),
    (b"", "closed the connection without a handshake"),
], ids=["silent", "http", "garbage", "framed-garbage", "closes"])
def test_a_port_that_is_not_a_dask_scheduler_is_one_line(tmp_path, capsys, fmus, monkeypatch, reply, words):
    monkeypatch.setattr(sw_dask, "DASK_TIMEOUT_S", 1.0)
    srv = _Server(reply)
    try:
        p = _sweep_file(tmp_path, (500.0,))
        rc = cli.main(["sweep", str(p), "--out", str(tmp_path / "o"), "--quiet", "--fmus", str(fmus),
                       "--dask", f"tcp://127.0.0.1:{srv.port}"])
    finally:
        srv.close()
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and f"--dask tcp://127.0.0.1:{srv.port}" in err[0] and words in err[0], err
    assert not (tmp_path / "o" / "table.parquet").exists()


@pytest.mark.parametrize("address, words", [
    ("", "--dask '': give a scheduler address"),
    ("   ", "give a scheduler address"),
    ("tls://127.0.0.1:8786", "the tls:// protocol is not supported"),
    ("ucx://127.0.0.1:8786", "the ucx:// protocol is not supported"),
    ("tcp://127.0.0.1:99999", "port '99999' is not a number in 1..65535"),
    ("tcp://:8786", "expected tcp://HOST:PORT"),
    ("local:0", "local:N"),
])
def test_a_malformed_dask_address_is_one_line(tmp_path, capsys, address, words):
    p = _sweep_file(tmp_path, (500.0,))
    rc = cli.main(["sweep", str(p), "--out", str(tmp_path / "o"), "--quiet", "--dask", address])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and words in err[0], err
    assert not (tmp_path / "o").exists()


def test_a_closed_port_is_one_line(tmp_path, capsys):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()                                   # nothing listens there now
    p = _sweep_file(tmp_path, (500.0,))
    rc = cli.main(["sweep", str(p), "--out", str(tmp_path / "o"), "--quiet", "--dask", f"127.0.0.1:{port}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "cannot connect to the Dask scheduler" in err[0], err


# ------------------------------------------------------------------------------------------------
# names

def test_a_sweep_names_its_base_scenario_and_is_named_like_a_scenario(tmp_path, capsys, monkeypatch):
    from subcontact.resources import data_root, sweep_path
    p = tmp_path / "s.toml"
    p.write_text('[sweep]\nscenario = "paper_setpoint"\n[grid]\n"wall.P" = [9e6]\n')
    s = sw.load_sweep(p)
    assert s.scenario == data_root() / "scenarios" / "paper_setpoint.toml" and s.size() == 2
    (tmp_path / "paper_setpoint.toml").write_text((REPO / "scenarios" / "paper_setpoint.toml").read_text())
    p.write_text(p.read_text().replace('"paper_setpoint"', '"paper_setpoint.toml"'))
    assert sw.load_sweep(p).scenario == tmp_path / "paper_setpoint.toml"     # a file beside the sweep first
    p.write_text('[sweep]\nscenario = "no_such_scenario"\n[grid]\n"wall.P" = [9e6]\n')
    with pytest.raises(sw.SweepError, match="no_such_scenario"):
        sw.load_sweep(p)
    monkeypatch.chdir(tmp_path)
    assert sweep_path("example") == data_root() / "sweeps" / "example.toml"
    assert sweep_path("example.toml") == data_root() / "sweeps" / "example.toml"
    assert cli.main(["sweep", "no_such_sweep"]) == 2
    assert "no_such_sweep: sweep file not found" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------
# a user's controller FMU in the base scenario

def _users_controller_scenario(tmp_path) -> Path:
    """The paper's set-point with a second run on a user's controller FMU (its outputs unknown until it runs)."""
    from fake_fmus import fake_fmu
    fake_fmu(tmp_path / "My.fmu", "My", [("u.X", "output", "Real", None, None)])
    text = (REPO / "scenarios" / "paper_setpoint.toml").read_text()
    runs = text.index("[[runs]]")
    text = (text[:runs] + '[[runs]]\nname = "sliding_pd"\ncontroller = "sliding_pd"\n\n'
            '[[runs]]\nname = "mine"\ncontroller = { fmu = "My.fmu" }\n\n' + text[text.index("[outputs]"):])
    (tmp_path / "base.toml").write_text(text)
    return tmp_path / "base.toml"


def test_a_thruster_plot_over_a_users_system_is_one_line(tmp_path, capsys):
    """A plot of thrust_max.<i> whose index is not a number, over a system with a user's FMU (whose thrusters
    are known only when it runs): a problem of the sweep file naming the plot, not a TypeError."""
    _users_controller_scenario(tmp_path)
    p = tmp_path / "s.toml"
    p.write_text('[sweep]\nscenario = "base.toml"\n[grid]\n"wall.P" = [9e6]\n'
                 '[[plots]]\nkind = "ecdf"\nmetric = "thrust_max.x"\n')
    with pytest.raises(sw.SweepError) as info:
        sw.load_sweep(p)
    assert list(info.value.problems) == [f"{p}: plots[0].metric: 'thrust_max.x': no such thruster"]


def test_a_vehicle_sweep_pins_the_model_of_our_controllers_only(tmp_path):
    """[grid] over the vehicle with controller_model = "nominal": our controller's run keeps the base
    vehicle's M_hat (an override of runs.0.gains.M_hat), the user's controller FMU (no gains) gets none."""
    from subcontact.scenario import load_scenario
    base = load_scenario(_users_controller_scenario(tmp_path))
    p = tmp_path / "s.toml"
    p.write_text('[sweep]\nscenario = "base.toml"\n[grid]\n"vehicle.overrides.mass" = [5000.0, 6000.0]\n')
    s = sw.load_sweep(p)
    pins = [o for o in sw.expand(s)[1].overrides if "M_hat" in o]
    assert pins == [f"runs.0.gains.M_hat={sw.toml_value(list(base.runs[0].gains.M_hat))}"], pins
    assert list(base.runs[0].gains.M_hat) == list(base.vehicle.M_hat()) and base.runs[1].gains is None


def test_a_relative_distribution_without_its_base_value_is_a_sweep_error():
    import numpy as np
    with pytest.raises(sw.SweepError, match="needs the key's base value"):
        sw.Dist("relative", pct=10.0).sample(np.random.default_rng(0), 3, None)


def test_connecting_to_local_n_is_a_sweep_error():
    """local:N starts a cluster of its own (run_dask); asked to connect to it, a SweepError, not a TypeError."""
    with pytest.raises(sw.SweepError, match="--dask local:2: local:N starts a cluster of its own"):
        sw_dask.connect_dask("local:2", object)
