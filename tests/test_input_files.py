"""Every input file through one bounded reader (core/textfile.py): a FIFO (never waited on), a device,
a directory, a file or zip member over its limit (declared or actual size) is one clear line, exit 2;
dotted keys of 20 000 parts are refused before tomllib (whose time grows with their square) and no
reader recurses over a document.
"""

from __future__ import annotations

import os
import struct
import threading
import zipfile
from pathlib import Path

import pytest

from cli_helpers import one_line, run_cli
from fake_fmus import fake_fmu
from subcontact.core import textfile
from subcontact.core.textfile import InputFileError

REPO = Path(__file__).resolve().parents[1]
SETPOINT = REPO / "scenarios" / "paper_setpoint.toml"


def in_time(fn, timeout=60.0):
    """fn() in a thread: a reader that blocks (on a FIFO) fails the test instead of hanging it."""
    box = {}

    def target():
        try:
            box["value"] = fn()
        except BaseException as exc:   # noqa: BLE001 - re-raised below
            box["exc"] = exc
    th = threading.Thread(target=target, daemon=True)
    th.start()
    th.join(timeout)
    assert not th.is_alive(), f"blocked for more than {timeout} s"
    if "exc" in box:
        raise box["exc"]
    return box["value"]


# ------------------------------------------------------------------------------------------------
# the helper

def test_open_regular_refuses_what_is_not_a_regular_file(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    big = tmp_path / "big"
    big.write_bytes(b"x" * 1001)
    for path, words in ((fifo, "a FIFO"), ("/dev/zero", "a device"), (tmp_path, "a directory"),
                        (tmp_path / "none", "not found"), (big, "1001 bytes, more than the 1000-byte limit")):
        with pytest.raises(InputFileError, match=words):
            in_time(lambda: textfile.open_regular(path, 1000))
    with textfile.open_regular(big, 1001) as fh:
        assert fh.read() == b"x" * 1001


def _zip(path: Path, members: dict, method=zipfile.ZIP_DEFLATED) -> Path:
    with zipfile.ZipFile(path, "w", method) as z:
        for n, b in members.items():
            z.writestr(n, b)
    return path


def _declare(path: Path, name: str, size: int):
    """Patch a member's declared uncompressed size (local header and central directory)."""
    raw = bytearray(path.read_bytes())
    pos = raw.find(b"PK\x01\x02")
    while raw[pos + 46:pos + 46 + len(name)] != name.encode():
        n, m, k = struct.unpack("<HHH", raw[pos + 28:pos + 34])
        pos = raw.find(b"PK\x01\x02", pos + 46 + n + m + k)
    local = struct.unpack("<I", raw[pos + 42:pos + 46])[0]
    raw[pos + 24:pos + 28] = struct.pack("<I", size)
    raw[local + 22:local + 26] = struct.pack("<I", size)
    path.write_bytes(bytes(raw))


def test_zip_members_are_bounded_by_declared_and_actual_size(tmp_path):
    a = _zip(tmp_path / "a.zip", {"m": b"0123456789" * 100})
    with textfile.open_zip(a, 1 << 20) as z:
        assert textfile.read_member(z, "m", 1000) == b"0123456789" * 100
        with pytest.raises(InputFileError, match="'m' declares 1000 bytes, more than the 999-byte limit"):
            textfile.read_member(z, "m", 999)
        dest = tmp_path / "out.bin"
        with pytest.raises(InputFileError, match="declares"):
            textfile.extract_member(z, "m", dest, 10)
        assert not dest.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["a.zip"]
    # a header that understates the size: never more than it says is decompressed, and the CRC tells
    _declare(a, "m", 10)
    with textfile.open_zip(a, 1 << 20) as z:
        with pytest.raises(InputFileError, match="'m' is damaged"):
            textfile.read_member(z, "m", 100)
    # a 3 GB member is refused by its header, before anything is decompressed
    _declare(a, "m", 3_000_000_000)
    with textfile.open_zip(a, 1 << 20) as z:
        with pytest.raises(InputFileError, match="3000000000"):
            textfile.read_member(z, "m", 1 << 30)


def test_an_fmu_whose_model_description_declares_3_gb_is_refused(tmp_path, capsys, fmus):
    """A user's FMU in a scenario: read whole, as fmpy reads the member, it would be a MemoryError; one line,
    exit 2."""
    fmu = fake_fmu(tmp_path / "Big.fmu", "Big", [("y", "output", "Real", None, None)])
    _declare(fmu, "modelDescription.xml", 3_000_000_000)
    scen = tmp_path / "s.toml"
    scen.write_text(SETPOINT.read_text().replace('controller = "pd"', 'controller = { fmu = "Big.fmu" }'))
    rc, _, err = run_cli(capsys, ["run", str(scen), "--out", str(tmp_path / "o"), "--fmus", str(fmus), "--quiet"])
    line = one_line(err)
    assert rc == 2 and "Big.fmu" in line and "modelDescription.xml" in line and "3000000000" in line, line


# ------------------------------------------------------------------------------------------------
# every reader uses it

def test_a_fifo_as_system_file_is_refused_at_once(tmp_path, capsys):
    os.mkfifo(tmp_path / "system.toml")
    scen = tmp_path / "s.toml"
    scen.write_text(SETPOINT.read_text() + '\n[system]\nfile = "system.toml"\n')
    rc, _, err = in_time(lambda: run_cli(capsys, ["run", str(scen), "--out", str(tmp_path / "o")]))
    assert rc == 2 and "system.toml" in one_line(err) and "FIFO" in one_line(err)


def test_a_fifo_as_thruster_file_is_refused_at_once(tmp_path):
    from subcontact.core.thrusters import ThrusterError, load_thrusters
    os.mkfifo(tmp_path / "layout.toml")
    with pytest.raises(ThrusterError, match="layout.toml: is a FIFO"):
        in_time(lambda: load_thrusters(tmp_path / "layout.toml"))


def test_results_files_that_are_fifos_or_devices(tmp_path):
    import subcontact
    d = tmp_path / "res"
    d.mkdir()
    os.mkfifo(d / "metadata.json")
    (d / "summary.json").symlink_to("/dev/zero")
    with pytest.raises(subcontact.ResultsReadError, match="metadata.json: is a FIFO"):
        in_time(lambda: subcontact.load_results(d))


# ------------------------------------------------------------------------------------------------
# dotted keys and depth

DEEP = "a" + ".a" * 20_000 + " = 1\n"


def test_a_dotted_key_of_20000_parts_is_one_line(tmp_path, capsys):
    p = tmp_path / "deep.toml"
    p.write_text(SETPOINT.read_text() + DEEP)
    rc, _, err = run_cli(capsys, ["run", str(p), "--out", str(tmp_path / "o")])
    line = one_line(err)
    assert rc == 2 and str(p) in line and "more than 64 parts" in line, line
    assert len(err.splitlines()) == 1
    rc, _, err = run_cli(capsys, ["run", str(SETPOINT), "--out", str(tmp_path / "o"), "--set", DEEP.strip()])
    assert rc == 2 and "KEY has more than 64 parts" in one_line(err)


def test_key_depth_sees_keys_not_strings_numbers_or_comments():
    text = ('x = "a.b.c.d.e.f" # a.b.c.d.e\n"q.r".s = 1.5\ny = [1.5, 2.5, 3.5]\nz = """a.\n.b.c.d"""\n'
            "[runs.0.gains]\nk = 1979-05-27T07:32:00.999\n")
    assert textfile.key_depth(text) == 3          # runs.0.gains (the quoted "q.r".s counts 2)
    assert textfile.key_depth(DEEP) == 20_001
    assert textfile.key_depth("a." * 63 + "a = 1") == 64
    textfile.parse_toml("a." * 63 + "a = 1")     # the limit itself is accepted
    with pytest.raises(InputFileError, match="more than 64 parts"):
        textfile.parse_toml("a." * 64 + "a = 1")


def test_the_cached_copy_does_not_recurse(tmp_path):
    doc = leaf = {}
    for _ in range(5000):                        # deeper than the interpreter's recursion limit
        leaf["a"] = {}
        leaf = leaf["a"]
    leaf["v"] = [1, [2, {"w": 3}]]
    c = textfile._copy(doc)
    x, y, depth = c, doc, 0            # compared by walking (== on 5000 levels recurses itself)
    while "a" in y:
        assert x is not y and list(x) == list(y)
        x, y, depth = x["a"], y["a"], depth + 1
    assert depth == 5000 and list(x) == ["v"]
    assert x["v"] == [1, [2, {"w": 3}]] and x["v"] is not y["v"] and x["v"][1] is not y["v"][1]
    with pytest.raises(InputFileError, match="nested more than 64 levels"):
        textfile.check_depth(doc)
    # [a.a. ... a] table headers nest the same way: refused by key depth before parsing
    p = tmp_path / "t.toml"
    p.write_text("[" + ".".join(["a"] * 100) + "]\nx = 1\n")
    with pytest.raises(InputFileError, match="more than 64 parts"):
        textfile.load_toml(p)
