"""The compiled parts of the Python FMUs (subcontact.accel, docs/performance.md).

The C kernels (subcontact.core._plant_c) are built at install time and every Python FMU carries this
installation's binary. The glue and the core modules not yet in C run Cython-compiled inside the FMUs and
as pure Python everywhere else; these tests check that the FMUs really carry both kinds, that the
compiled and pure forms give bit-identical numbers (the reference, thrusters, sensors) over randomised
inputs, that a pure-Python FMU (the fallback on another interpreter) reproduces a compiled one exactly in
co-simulation, and that a failed compilation is reported and leaves a working pure FMU.
"""

from __future__ import annotations

import ast
import importlib
import os
import random
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

import pytest

from subcontact.accel import COMPILED_MODULES, compiled_modules_in_fmu, kernel_modules
from subcontact.build import private_package_name, source_digest

ROOT = Path(__file__).resolve().parent.parent
SUFFIX = sysconfig.get_config_var("EXT_SUFFIX")


@pytest.fixture(scope="module")
def compiled_pkg(fmus, tmp_path_factory):
    """The compiled private package of the session's SubmarinePlant FMU, imported from its resources."""
    name = private_package_name(source_digest())
    if name not in sys.modules:
        res = tmp_path_factory.mktemp("compiled")
        with zipfile.ZipFile(fmus.path["SubmarinePlant"]) as z:
            z.extractall(res)
        sys.path.insert(0, str(res / "resources"))
        try:
            importlib.import_module(name)
        finally:
            sys.path.remove(str(res / "resources"))
    return name


def _mod(pkg, sub):
    return importlib.import_module(f"{pkg}.{sub}")


def test_every_fmu_carries_the_compiled_modules(fmus):
    pkg = private_package_name(source_digest())
    want = sorted(f"resources/{pkg}/{m[:-3]}{SUFFIX}" for m in COMPILED_MODULES)
    for model, path in fmus.path.items():
        assert compiled_modules_in_fmu(path) == want, model
        with zipfile.ZipFile(path) as z:     # the sources stay beside them (fallback), no generated C
            names = z.namelist()
        assert all(f"resources/{pkg}/{m}" in names for m in COMPILED_MODULES), model
        # the C kernels: this installation's extension modules, byte for byte, and their sources; no C
        # that Cython generated
        for so in kernel_modules():
            assert z_read(path, f"resources/{pkg}/core/{so.name}") == so.read_bytes(), model
        assert f"resources/{pkg}/core/c/sc_plant.c" in names and f"resources/{pkg}/core/_plant_c.pyx" in names
        assert not [n for n in names if n.endswith(".c") and "/core/c/" not in n], model


def z_read(path, member):
    with zipfile.ZipFile(path) as z:
        return z.read(member)


def test_every_fmu_carries_checked_bytecode_for_its_python_sources(fmus):
    """Each Python source the build's interpreter imports from an FMU (not one a compiled module shadows)
    has a hash-checked .pyc beside it that this interpreter accepts: the header's magic and flags, the
    source's hash, and code that names the member and runs like the source's (the same module dict)."""
    import importlib.util
    import marshal
    tag = sys.implementation.cache_tag
    for model, path in fmus.path.items():
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            py = [n for n in names if n.startswith("resources/") and n.endswith(".py")]
            shadowed = {n for n in py if any(m.startswith(n[:-3] + ".") and m.endswith(SUFFIX) for m in names)}
            assert len(shadowed) == len(COMPILED_MODULES), model
            for n in py:
                folder, _, file = n.rpartition("/")
                pyc = f"{folder}/__pycache__/{file[:-3]}.{tag}.pyc"
                if n in shadowed:
                    assert pyc not in names, (model, pyc)
                    continue
                data, src = z.read(pyc), z.read(n)
                assert data[:4] == importlib.util.MAGIC_NUMBER and int.from_bytes(data[4:8], "little") == 0b11
                assert data[8:16] == importlib.util.source_hash(src), (model, n)
                code = marshal.loads(data[16:])
                assert code.co_filename == n
                if file == "enums.py":        # a module without imports: run both and compare
                    a, b = {"__name__": "x"}, {"__name__": "x"}
                    exec(code, a)
                    exec(compile(src, n, "exec"), b)
                    assert sorted(a) == sorted(b)


def test_shipped_bytecode_does_not_depend_on_the_builds_optimization_level(fmus):
    """The .pyc a build ships (named for plain interpreters: no .opt-N) hold what a plain interpreter compiles,
    whatever -O / PYTHONOPTIMIZE the build ran under: the same bytes (PYTHONOPTIMIZE=2 would strip the asserts
    of the bundled pythonfmu and every docstring, and change the FMU's bytes)."""
    script = ("import hashlib, sys; from pathlib import Path; from subcontact.fmuzip import bytecode_files as _bytecode; "
              "b = _bytecode(Path(sys.argv[1])); print(len(b), hashlib.sha256(b''.join(b[k] for k in sorted(b))).hexdigest())")
    fmu = str(fmus.path["SubmarinePlant"])
    out = {}
    for level in ("0", "2"):
        env = dict(os.environ, PYTHONOPTIMIZE=level) if level != "0" else {k: v for k, v in os.environ.items()
                                                                         if k != "PYTHONOPTIMIZE"}
        r = subprocess.run([sys.executable, "-c", script, fmu], capture_output=True, text=True, env=env, timeout=120)
        assert r.returncode == 0, r.stderr[-2000:]
        out[level] = r.stdout.split()
    assert int(out["0"][0]) >= 10 and out["0"] == out["2"], out
    with zipfile.ZipFile(fmu) as z:      # and they are the bytes the FMU carries
        from subcontact.fmuzip import bytecode_files as _bytecode
        assert all(z.read(n) == b for n, b in _bytecode(Path(fmu)).items())


def test_the_fmu_core_is_the_compiled_one(compiled_pkg):
    for m in COMPILED_MODULES:
        mod = _mod(compiled_pkg, m[:-3].replace("/", "."))
        assert mod.__file__.endswith(SUFFIX), mod.__file__
    # the plant's physics is the C kernel, loaded from the FMU's own package
    kern = _mod(compiled_pkg, "core._plant_c")
    assert kern.__file__.endswith(SUFFIX) and f"{compiled_pkg}{os.sep}core" in kern.__file__
    assert _mod(compiled_pkg, "core.plant")._c is kern


def test_reference_compiled_equals_pure(compiled_pkg):
    import subcontact.core.reference as pr
    cr = _mod(compiled_pkg, "core.reference")
    rng = random.Random(11)
    profiles = [dict(kind="sinusoid", value=1.0, amplitude=0.3, period=0.7, phase=0.2),
                dict(kind="smooth_step", value=0.5, amplitude=-2.0, t0=0.1, duration=0.9),
                dict(kind="ramp", value=0.0, amplitude=1.0, t0=0.2, duration=0.5),
                dict(kind="step", value=1.0, amplitude=3.0, t0=0.4)]
    for p in profiles:
        a, b = pr.Profile(**p), cr.Profile(**p)
        for _ in range(200):
            t = rng.uniform(-0.5, 2.0)
            assert a.evaluate(t) == b.evaluate(t), (p, t)


def test_thrusters_compiled_equal_pure(compiled_pkg):
    """Allocation (the three methods, saturated and not), the lag and tau = B f, bit for bit."""
    import subcontact.core.thrusters as pt
    ct = _mod(compiled_pkg, "core.thrusters")
    assert ct.__file__.endswith(SUFFIX)
    rng = random.Random(13)
    for preset in ("rexrov", "bluerov2_heavy"):
        tp, tc = pt.load_thrusters(preset), ct.load_thrusters(preset)
        B = tuple(tuple(r) for r in tp.matrix().tolist())
        assert B == tuple(tuple(r) for r in tc.matrix().tolist())
        f_max = max(tp.f_max)
        for method in ("pinv-clip", "pinv-scale", "lsq"):
            ap, ac = pt.Allocator(tp, method), ct.Allocator(tc, method)
            f = (0.0,) * tp.n
            n_sat, peak = 0, 0.0
            for k in range(40):
                u = tuple(rng.uniform(-3.0, 3.0) * f_max for _ in range(6))
                a, b = ap.allocate(u), ac.allocate(u)
                fields = ("f", "tau", "residual", "saturated_fraction")       # (two modules' dataclasses)
                assert [getattr(a, x) for x in fields] == [getattr(b, x) for x in fields], (preset, method, k)
                n_sat += a.saturated_fraction > 0.0
                factors = tuple(pt.lag_factor(h, 0.05) for h in (0.02,) * tp.n)
                assert factors == tuple(ct.lag_factor(h, 0.05) for h in (0.02,) * tp.n)
                f2p, f2c = pt.lag_step(f, a.f, factors), ct.lag_step(f, b.f, factors)
                assert f2p == f2c and pt.wrench(B, f2p) == ct.wrench(B, f2c)
                f = f2p
                peak = max(peak, max(abs(x) for x in f))
            assert n_sat > 10, (preset, method)         # the saturated branches ran
            assert peak > 0.5 * f_max                   # real thrusts, not zeros


def test_sensors_compiled_equal_pure(compiled_pkg):
    """Sampling, hold, delay, noise, bias and quantisation (with y / q at exact halves), bit for bit."""
    import subcontact.core.sensors as ps
    cs = _mod(compiled_pkg, "core.sensors")
    assert cs.__file__.endswith(SUFFIX)
    for y, q in ((0.005, 0.002), (-0.005, 0.002), (0.003, 0.002), (2.5, 1.0), (3.5, 1.0), (-2.5, 1.0)):
        assert ps.quantise(y, q) == cs.quantise(y, q), (y, q)      # Python's round: half to even
    rng = random.Random(17)

    def make(mod):
        g = (mod.SensorGroup("a", ("x", "y"), period=2e-4, delay=2, noise_std=(0.1, 0.0), bias=(0.01, -0.02),
                             quantum=(0.002, 0.0)),
             mod.SensorGroup("b", ("z",), period=0.0, delay=0, noise_std=(0.5,), quantum=(0.25,)),
             mod.SensorGroup("c", ("w",), period=5e-4, delay=1))
        return mod.Sensors(g, seed=3)

    sp, sc = make(ps), make(cs)
    stp, stc = sp.initial_state(), sc.initial_state()
    for k in range(500):
        x = tuple(rng.uniform(-2.0, 2.0) for _ in range(4))
        assert sp.measure(stp, x) == sc.measure(stc, x), k
        sp.advance(stp, x, 5e-5)
        sc.advance(stc, x, 5e-5)
    assert stp.to_dict() == stc.to_dict()


def _run(fmu_dir, out, env=None):
    r = subprocess.run([sys.executable, "-m", "subcontact", "run", str(ROOT / "scenarios" / "paper_setpoint.toml"),
                        "--fmus", str(fmu_dir), "--out", str(out), "--stop", "0.05", "--quiet", "--no-figures"],
                       env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return {c: (out / f"{c}.csv").read_bytes() for c in ("sliding_pd", "pd")}


@pytest.mark.slow   # a second build of every FMU (pure) and two co-simulations
def test_pure_fmu_reproduces_the_compiled_one_in_cosimulation(fmus, tmp_path):
    """The fallback FMUs (their core as .py files, as on an interpreter the extension does not fit) give
    the same co-simulation, byte for byte in the result files. Each runs in its own process: FMUs of
    the same sources share their private package within a process."""
    pure_dir = tmp_path / "pure"
    env = dict(os.environ, SUBCONTACT_PURE="1")
    subprocess.run([sys.executable, "-m", "subcontact", "build", "--python", "--out", str(pure_dir)], check=True,
                   env=env, capture_output=True, text=True)
    for p in pure_dir.glob("*.fmu"):
        assert compiled_modules_in_fmu(p) == [], p
    pure = _run(pure_dir, tmp_path / "r_pure")
    comp = _run(fmus.dir, tmp_path / "r_comp")
    assert pure["sliding_pd"].count(b"\n") == 1 + 51      # header + 1000 steps / decimation 20 + 1
    assert pure == comp


@pytest.mark.slow   # a build with a failing compiler
def test_failed_compilation_warns_and_builds_a_working_pure_fmu(tmp_path):
    env = dict(os.environ, CC="/bin/false", SUBCONTACT_CACHE_DIR=str(tmp_path / "cache"))
    env.pop("SUBCONTACT_PURE", None)
    proc = subprocess.run([sys.executable, "-m", "subcontact", "build", "--python", "--out", str(tmp_path / "fmus")],
                          env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "compilation failed" in proc.stderr and "pure Python" in proc.stderr, proc.stderr
    assert "returned non-zero exit status" in proc.stderr, proc.stderr     # the compiler's own error
    assert proc.stderr.count("compilation failed") == 1, proc.stderr     # once per build, not per FMU
    assert "(pure Python)" in proc.stdout
    for p in (tmp_path / "fmus").glob("*.fmu"):
        assert compiled_modules_in_fmu(p) == []
    # and it runs the paper loop
    assert _run(tmp_path / "fmus", tmp_path / "res", env)["sliding_pd"].count(b"\n") == 52


_TRACE = r"""
import sys
if sys.argv[2] == "block":
    sys.modules["cython"] = None      # as if Cython were not installed: `import cython` raises ImportError
from subcontact.core import control, plant
from subcontact.fmu_glue import slave
from subcontact.scenario import load_scenario
print(slave.cython.__name__)
scen = load_scenario(sys.argv[1])
p = plant.Plant(scen.vehicle, scen.wall)
law = control.SlidingPD(scen.runs[0].gains, scen.wall)
x = tuple(scen.q0) + tuple(scen.v0)
st = law.initial_state()
for k in range(50):
    m = control.Measurement(x[:6], x[6:], p.outputs(x, (0.0,) * 6)[1])
    out, st = law.output(st, k * 5e-5, m, (2.0, 0.0, 1.5, 0.0, 0.0, 0.0), (0.0,) * 6, 170.0)
    x = p.step(x, out.u, 5e-5)
print(repr(x))
"""


def test_pure_core_runs_without_cython_installed():
    """Where Cython is absent (an FMU's fallback on another interpreter), the glue's pure-mode modules take
    ``cython.compiled`` from the stand-in module, and the core (the C kernels) gives the same numbers."""
    scen = str(ROOT / "scenarios" / "paper_setpoint.toml")
    out = {}
    for mode in ("block", "normal"):
        r = subprocess.run([sys.executable, "-c", _TRACE, scen, mode], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        out[mode] = r.stdout.splitlines()
    assert out["block"][0] == "subcontact.core.cython_shim"
    assert out["normal"][0] == "cython"               # Cython's own pure-Python shadow module
    x = ast.literal_eval(out["block"][1])
    assert x[0] == pytest.approx(2.0, abs=1e-6)        # still on the wall after 50 samples ...
    assert max(abs(c) for c in x[6:]) > 1e-6           # ... and moving
    assert out["block"][1] == out["normal"][1]


#: a tiny package for the cache tests: compile_bundle's cache logic is independent of what it compiles, and
#: two small modules compile in seconds where the FMUs' thirteen take a minute and a half
_TINY = {"tiny/a.py": "def twice(x: float) -> float:\n    return 2.0 * x\n",
         "tiny/b.py": "def thrice(x: float) -> float:\n    return 3.0 * x\n"}


def _tiny_package(base: Path, digest: str) -> Path:
    pkg = base / f"_subcontact_{digest}"
    for rel, text in _TINY.items():
        (pkg / rel).parent.mkdir(parents=True, exist_ok=True)
        (pkg / rel).write_text(text)
        (pkg / rel).parent.joinpath("__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    return pkg


@pytest.fixture
def tiny_accel(monkeypatch, tmp_path):
    """compile_bundle set up for the tiny package: its module list, a fresh system temporary directory and
    a digest no other test uses (the per-process record of failed keys stays clean)."""
    from subcontact import accel
    monkeypatch.setattr(accel, "COMPILED_MODULES", tuple(_TINY))
    systmp = tmp_path / "systmp"
    systmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(systmp))
    monkeypatch.delenv("SUBCONTACT_PURE", raising=False)
    digest = "tiny" + os.urandom(4).hex()
    return accel, digest


def _imported_compiled(pkg: Path):
    """Import the package's modules from ``pkg``'s parent in a fresh interpreter; their files and results."""
    code = ("import json, sys; sys.path.insert(0, sys.argv[1]); import importlib; "
            "a = importlib.import_module(sys.argv[2] + '.tiny.a'); b = importlib.import_module(sys.argv[2] + '.tiny.b'); "
            "print(json.dumps([a.__file__, b.__file__, a.twice(1.5), b.thrice(1.5)]))")
    r = subprocess.run([sys.executable, "-c", code, str(pkg.parent), pkg.name], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    import json
    return json.loads(r.stdout)


def test_unwritable_cache_directory_falls_back_to_a_temporary_one(tiny_accel, tmp_path, monkeypatch):
    """A read-only home (SUBCONTACT_CACHE_DIR under a file) still gives compiled modules, cached under the
    system's temporary directory."""
    accel, digest = tiny_accel
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("")
    monkeypatch.setenv("SUBCONTACT_CACHE_DIR", str(blocker / "cache"))
    pkg = _tiny_package(tmp_path / "stage", digest)
    res = accel.compile_bundle(pkg, digest)
    assert res.compiled, res.reason
    assert "warning" not in res.reason.lower(), res.reason
    entry = tmp_path / "systmp" / f"subcontact-cache-{os.getuid()}" / "accel" / accel.entry_key(digest)
    assert accel._tmp_cache_root() == entry.parents[1]
    assert sorted(p.relative_to(entry).as_posix() for p in entry.rglob("*" + SUFFIX)) == \
        sorted(m[:-3] + SUFFIX for m in _TINY)
    assert not (blocker / "cache").exists()
    a_file, b_file, two, three = _imported_compiled(pkg)
    assert a_file.endswith(SUFFIX) and b_file.endswith(SUFFIX), (a_file, b_file)
    assert (two, three) == (3.0, 4.5)


def test_a_complete_cache_entry_is_kept_when_another_build_publishes_the_same(tmp_path):
    """Two builds of the same sources that compiled at the same time (two test workers, two users): the
    second to publish keeps the first one's entry, which a third build may be copying from at that moment;
    an incomplete entry is replaced."""
    from subcontact import accel

    def built(name: str, data: bytes) -> Path:
        out = tmp_path / name / "out"
        (out / "tiny").mkdir(parents=True)
        (out / "tiny" / ("a" + SUFFIX)).write_bytes(data)
        (out / "tiny" / ("b" + SUFFIX)).write_bytes(data)
        return out

    entry = tmp_path / "cache" / "accel" / "key"
    entry.parent.mkdir(parents=True)
    accel._publish(built("first", b"first"), entry)
    inode = (entry / "tiny" / ("a" + SUFFIX)).stat().st_ino
    accel._publish(built("second", b"second"), entry)
    a = entry / "tiny" / ("a" + SUFFIX)
    assert a.read_bytes() == b"first" and a.stat().st_ino == inode
    (entry / "tiny" / ("b" + SUFFIX)).unlink()              # an interrupted build's entry
    accel._publish(built("third", b"third"), entry)
    assert sorted(p.read_bytes() for p in entry.rglob("*" + SUFFIX)) == [b"third", b"third"]
    assert sorted(p.name for p in entry.parent.iterdir()) == ["key"]     # no staging directory left


@pytest.mark.slow
def test_incomplete_cache_entry_is_rebuilt(tiny_accel, tmp_path, monkeypatch):
    """An entry with a module missing (an interrupted build) is compiled again and replaced whole; a
    complete entry is reused as it is."""
    accel, digest = tiny_accel
    cache = tmp_path / "cache"
    monkeypatch.setenv("SUBCONTACT_CACHE_DIR", str(cache))
    first = accel.compile_bundle(_tiny_package(tmp_path / "one", digest), digest)
    assert first.compiled, first.reason
    entry = cache / "accel" / accel.entry_key(digest)
    missing = entry / ("tiny/b" + SUFFIX)
    kept = entry / ("tiny/a" + SUFFIX)
    assert missing.is_file() and kept.is_file()
    # a complete entry is reused: nothing is compiled (the compiler is not even looked for)
    (entry / "marker").write_text("")
    monkeypatch.setattr(accel, "_compile", lambda *a: pytest.fail("a complete entry was compiled again"))
    again = accel.compile_bundle(_tiny_package(tmp_path / "two", digest), digest)
    assert again.compiled and (entry / "marker").is_file()
    monkeypatch.undo()
    monkeypatch.setattr(accel, "COMPILED_MODULES", tuple(_TINY))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "systmp"))
    monkeypatch.setenv("SUBCONTACT_CACHE_DIR", str(cache))
    monkeypatch.delenv("SUBCONTACT_PURE", raising=False)
    # an incomplete one is compiled again and replaced whole (the marker goes with the old entry)
    missing.unlink()
    pkg = _tiny_package(tmp_path / "three", digest)
    res = accel.compile_bundle(pkg, digest)
    assert res.compiled, res.reason
    assert "warning" not in res.reason.lower(), res.reason
    assert missing.is_file() and not (entry / "marker").exists()
    assert sorted(p.name for p in entry.rglob("*" + SUFFIX)) == sorted(Path(m).stem + SUFFIX for m in _TINY)
    assert len(res.files) == len(_TINY) and all(f.is_file() for f in res.files)
    a_file, b_file, two, three = _imported_compiled(pkg)
    assert a_file.endswith(SUFFIX) and b_file.endswith(SUFFIX), (a_file, b_file)
    assert (two, three) == (3.0, 4.5)


@pytest.mark.slow
def test_unloadable_compiled_modules_fall_back_to_the_sources(fmus, tmp_path):
    """Compiled modules with this interpreter's ABI tag that cannot be loaded here (e.g. built against a
    newer C library; simulated by replacing them with junk) make the FMU import its .py files instead:
    the same results, not a failed instantiation. (The C kernels have no .py form: they are the
    installation's own binary, which runs here.)"""
    kernels = {so.name for so in kernel_modules()}
    broken = tmp_path / "broken"
    broken.mkdir()
    for src in Path(fmus.dir).glob("*.fmu"):
        with zipfile.ZipFile(src) as zi, zipfile.ZipFile(broken / src.name, "w", zipfile.ZIP_DEFLATED) as zo:
            n = 0
            for item in zi.infolist():
                data = zi.read(item.filename)
                if item.filename.startswith("resources/_subcontact_") and item.filename.endswith(SUFFIX) \
                        and item.filename.rpartition("/")[2] not in kernels:
                    data, n = b"not an ELF file", n + 1
                zo.writestr(item, data)
        assert n == len(COMPILED_MODULES), src.name
    assert _run(broken, tmp_path / "r_broken") == _run(fmus.dir, tmp_path / "r_ok")
