"""Fuzz suite over SSP archives (`subcontact run SYSTEM.ssp`): every archive either runs (exit 0, or 1
for a run that fails or is unstable) or is refused with exit 2 and one line on stderr that names the
archive, and never a traceback, a hang or a file written outside the run's temporary directory.

Two kinds of cases, from our own export of the paper set-point loop:

* named damages (:data:`NAMED`), each with the words its message must contain: zip members with a bad
  CRC, the encryption flag, an unknown compression method, a declared size of 3 GB; a component
  source that is not an FMU; ``baseStepSize`` missing or "abc"; the archive path a directory, a FIFO,
  /dev/zero; absolute member names and '..'; a truncated archive; and two sources where one is a file
  and the other a path under it, which runs;
* seeded random mutations (:func:`random_case`): attributes of the SSD replaced by hostile values,
  elements removed or duplicated, bytes of the archive flipped. The case number and the seed are in
  every failure message (SUBCONTACT_FUZZ_SEED, SUBCONTACT_FUZZ_CASES reproduce or extend the search).
"""

from __future__ import annotations

import os
import random
import struct
import threading
import zipfile
from pathlib import Path

import pytest
from lxml import etree

from subcontact import cli

REPO = Path(__file__).resolve().parents[1]
SETPOINT = REPO / "scenarios" / "paper_setpoint.toml"
SEED = int(os.environ.get("SUBCONTACT_FUZZ_SEED", "20261223"))
N_RANDOM = int(os.environ.get("SUBCONTACT_FUZZ_CASES", "80"))
SSD = "SystemStructure.ssd"
FMU = "resources/SubmarinePlant.fmu"


@pytest.fixture(scope="module")
def exported(tmp_path_factory, fmus):
    """Our export of paper_setpoint's sliding-PD loop, rewritten with stored (uncompressed) members so
    that the damages below can address their bytes."""
    d = tmp_path_factory.mktemp("ssp-fuzz")
    deflated = d / "deflated.ssp"
    assert cli.main(["export-ssp", str(SETPOINT), str(deflated), "--fmus", str(fmus)]) == 0
    stored = d / "loop.ssp"
    with zipfile.ZipFile(deflated) as zin, zipfile.ZipFile(stored, "w", zipfile.ZIP_STORED) as zout:
        for info in zin.infolist():
            zout.writestr(info.filename, zin.read(info))
    return stored



# ------------------------------------------------------------------------------------------------
# archive surgery

def members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as z:
        return {i.filename: z.read(i) for i in z.infolist()}


def write(path: Path, content: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as z:
        for name, data in content.items():
            z.writestr(name, data)
    return path


def _offsets(raw: bytes, name: str) -> tuple[int, int]:
    """(local header offset, central directory entry offset) of a member."""
    enc = name.encode()
    pos = raw.find(b"PK\x01\x02")
    while pos >= 0:
        n, m, k = struct.unpack("<HHH", raw[pos + 28:pos + 34])
        if raw[pos + 46:pos + 46 + n] == enc:
            return struct.unpack("<I", raw[pos + 42:pos + 46])[0], pos
        pos = raw.find(b"PK\x01\x02", pos + 46 + n + m + k)
    raise KeyError(name)


def patch(src: Path, dst: Path, name: str, how: str) -> Path:
    raw = bytearray(src.read_bytes())
    local, central = _offsets(bytes(raw), name)
    if how == "crc":                      # one byte of the stored data changed: the CRC-32 no longer matches
        n, m = struct.unpack("<HH", raw[local + 26:local + 30])
        raw[local + 30 + n + m + 40] ^= 0xFF
    elif how == "encrypted":              # general purpose flag bit 0
        raw[local + 6] |= 1
        raw[central + 8] |= 1
    elif how == "compression":            # method 77: none that zipfile knows
        raw[local + 8:local + 10] = struct.pack("<H", 77)
        raw[central + 10:central + 12] = struct.pack("<H", 77)
    elif how == "huge":                   # declares 3 GB uncompressed
        raw[central + 24:central + 28] = struct.pack("<I", 3_000_000_000)
        raw[local + 22:local + 26] = struct.pack("<I", 3_000_000_000)
    else:
        raise ValueError(how)
    dst.write_bytes(bytes(raw))
    return dst


def edit_ssd(src: Path, dst: Path, edit) -> Path:
    """A copy of the archive with SystemStructure.ssd changed by edit(root) (lxml, in place)."""
    content = members(src)
    root = etree.fromstring(content[SSD])
    edit(root)
    content[SSD] = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
    return write(dst, content)


def _fixed_step(root):
    return next(root.iter("{http://opensimulationplatform.com/SSP/OSPAnnotations}FixedStepAlgorithm"))


def _component(root, name="plant"):
    return next(e for e in root.iter("{http://ssp-standard.org/SSP1/SystemStructureDescription}Component")
                if e.get("name") == name)


def _not_an_fmu(src, dst):
    c = members(src)
    c[FMU] = b"this is not an FMU\n"
    return write(dst, c)


def _zip_without_md(src, dst):
    c = members(src)
    inner = dst.with_suffix(".inner.zip")
    write(inner, {"readme.txt": b"no modelDescription.xml"})
    c[FMU] = inner.read_bytes()
    return write(dst, c)


UNDER = FMU + "/SlidingPDController.fmu"


def _file_and_path_under_it(src, dst):
    """The controller's FMU at a path under the plant's FMU file (both members exist in a zip)."""
    c = members(src)
    c[UNDER] = c.pop("resources/SlidingPDController.fmu")
    out = write(dst, c)
    return edit_ssd(out, dst, lambda r: _component(r, "controller").set("source", UNDER))


def _absolute_member(src, dst):
    c = members(src)
    c["/" + FMU] = c.pop(FMU)
    out = write(dst, c)
    return edit_ssd(out, dst, lambda r: _component(r).set("source", "/" + FMU))


def _dotdot_member(src, dst):
    c = members(src)
    c["resources/../../outside.fmu"] = c[FMU]
    return write(dst, c)


def _truncated(src, dst):
    raw = src.read_bytes()
    dst.write_bytes(raw[: len(raw) // 2])
    return dst


def _directory(src, dst):
    dst.mkdir()
    return dst


def _fifo(src, dst):
    os.mkfifo(dst)
    return dst


#: (case, builder(src, dst) -> path to run, words the one-line message must contain)
NAMED = [
    ("bad CRC of the SSD", lambda s, d: patch(s, d, SSD, "crc"), [SSD, "damaged"]),
    ("bad CRC of an FMU", lambda s, d: patch(s, d, FMU, "crc"), [FMU, "damaged"]),
    ("encrypted SSD", lambda s, d: patch(s, d, SSD, "encrypted"), [SSD, "encrypted"]),
    ("encrypted FMU", lambda s, d: patch(s, d, FMU, "encrypted"), [FMU, "encrypted"]),
    ("unknown compression of the SSD", lambda s, d: patch(s, d, SSD, "compression"), [SSD, "compression"]),
    ("unknown compression of an FMU", lambda s, d: patch(s, d, FMU, "compression"), [FMU, "compression"]),
    ("an FMU member declaring 3 GB", lambda s, d: patch(s, d, FMU, "huge"), [FMU, "3000000000", "limit"]),
    ("a source that is not an FMU", _not_an_fmu, ["Component 'plant'", FMU, "not an FMU"]),
    ("a source that is a zip but not an FMU", _zip_without_md, ["Component 'plant'", "modelDescription.xml"]),
    ("baseStepSize missing", lambda s, d: edit_ssd(s, d, lambda r: _fixed_step(r).attrib.pop("baseStepSize")),
     ["baseStepSize"]),
    ("baseStepSize abc", lambda s, d: edit_ssd(s, d, lambda r: _fixed_step(r).set("baseStepSize", "abc")),
     ["baseStepSize", "'abc'", "not a number"]),
    ("stopTime INF", lambda s, d: edit_ssd(            # a valid xs:double, not a usable time
        s, d, lambda r: r.find("{http://ssp-standard.org/SSP1/SystemStructureDescription}DefaultExperiment")
        .set("stopTime", "INF")), ["stopTime", "finite"]),
    ("the archive path is a directory", _directory, ["is a directory"]),
    ("the archive path is a FIFO", _fifo, ["FIFO"]),
    ("an absolute member name", _absolute_member, ["'/resources/SubmarinePlant.fmu'", "absolute"]),
    ("a member name with ..", _dotdot_member, ["outside.fmu", ".."]),
    ("a truncated archive", _truncated, ["zip"]),
]


def run_case(capsys, path, out, fmus_dir, case: str, timeout: float = 120.0):
    """(exit status, stderr) of `run path`, asserting one clear line and no traceback; the call runs in a
    thread so that a hang fails the test instead of stopping the suite."""
    argv = ["run", str(path), "--out", str(out), "--fmus", str(fmus_dir), "--quiet", "--no-figures",
            "--stop", "0.0005"]
    box = {}

    def target():
        try:
            box["rc"] = cli.main(argv)
        except SystemExit as exc:
            box["rc"] = exc.code
        except BaseException as exc:    # noqa: BLE001 - reported below as the test failure
            box["exc"] = exc
    th = threading.Thread(target=target, daemon=True)
    th.start()
    th.join(timeout)
    assert not th.is_alive(), f"{case}: hangs (more than {timeout} s)"
    err = capsys.readouterr().err
    assert "exc" not in box, f"{case}: raised {box.get('exc')!r}"
    rc = box["rc"]
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("[")]   # FMU log lines
    assert "Traceback" not in err, (case, err[-3000:])
    if rc == 0:
        return rc, err
    assert rc in (1, 2), (case, rc, err[-2000:])
    assert len(lines) in (1, 2) and lines[-1].startswith("subcontact: error:"), (case, err[-2000:])
    assert rc == 1 or Path(path).name in lines[-1], (case, lines[-1])
    return rc, lines[-1]


@pytest.mark.parametrize("case,build,words", NAMED, ids=[c for c, _, _ in NAMED])
def test_damaged_archives_are_refused_in_one_line(tmp_path, capsys, exported, fmus, case, build, words):
    path = build(exported, tmp_path / "case.ssp")
    rc, line = run_case(capsys, path, tmp_path / "out", fmus, case)
    assert rc == 2, (case, line)
    for w in words:
        assert w in line, (case, w, line)
    assert not (tmp_path / "out").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) in (["case.ssp"], ["case.inner.zip", "case.ssp"]), case


def test_a_source_under_another_sources_path_runs(tmp_path, capsys, exported, fmus):
    """Sources "resources/SubmarinePlant.fmu" and "resources/SubmarinePlant.fmu/SlidingPDController.fmu":
    extracted by the archive's paths, a directory would be where the file is (FileExistsError); each source
    has its own directory, and the run gives the unmodified archive's numbers."""
    path = _file_and_path_under_it(exported, tmp_path / "case.ssp")
    rc, err = run_case(capsys, path, tmp_path / "a", fmus, "a file and a path under it")
    assert rc == 0, err
    rc, err = run_case(capsys, exported, tmp_path / "b", fmus, "the unmodified archive")
    assert rc == 0, err
    assert (tmp_path / "a" / "sliding_pd.csv").read_bytes() == (tmp_path / "b" / "sliding_pd.csv").read_bytes()


def test_dev_zero_is_refused(tmp_path, capsys, fmus):
    link = tmp_path / "zero.ssp"
    link.symlink_to("/dev/zero")
    rc, line = run_case(capsys, link, tmp_path / "out", fmus, "/dev/zero")
    assert rc == 2 and "a device" in line, line


# ------------------------------------------------------------------------------------------------
# seeded random mutations

HOSTILE = ["", "abc", "-1", "0", "1e400", "nan", "-inf", "5e-324", "x" * 5000, "../../etc/passwd", "/etc/passwd",
           "resources/", "resources/../resources/SubmarinePlant.fmu", "plant", "controller.u.X", "q.x", "1.0",
           "true", "\u00e9\u00e8", "a.b.c", "CoSimulation", "ModelExchange", "application/x-ssp-package"]


def random_case(rng: random.Random, src: Path, dst: Path) -> Path:
    kind = rng.random()
    if kind < 0.15:                                   # bytes of the archive flipped
        raw = bytearray(src.read_bytes())
        for _ in range(rng.randint(1, 8)):
            raw[rng.randrange(len(raw))] = rng.randrange(256)
        dst.write_bytes(bytes(raw))
        return dst

    def edit(root):
        els = [e for e in root.iter() if isinstance(e.tag, str)]
        for _ in range(rng.randint(1, 3)):
            el = rng.choice(els)
            op = rng.random()
            if op < 0.55 and el.attrib:
                el.set(rng.choice(sorted(el.attrib)), rng.choice(HOSTILE))
            elif op < 0.7 and el.attrib:
                el.attrib.pop(rng.choice(sorted(el.attrib)))
            elif op < 0.85 and el.getparent() is not None:
                el.getparent().remove(el)
                els = [e for e in root.iter() if isinstance(e.tag, str)]
            elif el.getparent() is not None:
                el.getparent().append(etree.fromstring(etree.tostring(el)))
            else:
                el.append(etree.Comment("a comment"))
    return edit_ssd(src, dst, edit)


@pytest.mark.slow
def test_random_mutations(tmp_path, capsys, exported, fmus):
    rng = random.Random(SEED)
    codes = []
    for i in range(N_RANDOM):
        case = f"random case {i} (seed {SEED})"
        path = random_case(rng, exported, tmp_path / f"case{i}.ssp")
        rc, _ = run_case(capsys, path, tmp_path / f"out{i}", fmus, case)
        codes.append(rc)
    print(f"SSP random cases: {codes.count(0)} ran, {codes.count(1)} failed runs, {codes.count(2)} refused")
    assert 2 in codes, codes
    # nothing was extracted or written outside the cases' own files
    assert not [p for p in tmp_path.iterdir() if not p.name.startswith(("case", "out", ".out"))]   # locks stay
