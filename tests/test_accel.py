"""The Cython-compiled hot modules (subcontact.accel, docs/performance.md).

The same source files run compiled inside the FMUs and as pure Python everywhere else; these tests
check that the FMUs really carry the compiled modules, that the two forms give bit-identical numbers
(plant step and outputs, both control laws, the reference) over randomised states, inputs and step
sizes, that a pure-Python FMU (the fallback on another interpreter) reproduces a compiled one exactly
in co-simulation, and that a failed compilation is reported and leaves a working pure FMU.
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
import zipfile
from pathlib import Path

import pytest

from subcontact.accel import COMPILED_MODULES, compiled_modules_in_fmu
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
        assert not [n for n in names if n.endswith(".c")], model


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
    whatever -O / PYTHONOPTIMIZE the build ran under: the same bytes (a build under PYTHONOPTIMIZE=2 used to
    strip the asserts of the bundled pythonfmu and every docstring, and its FMU bytes differed)."""
    script = ("import hashlib, sys; from pathlib import Path; from subcontact.build import _bytecode; "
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
        from subcontact.build import _bytecode
        assert all(z.read(n) == b for n, b in _bytecode(Path(fmu)).items())


def test_the_fmu_core_is_the_compiled_one(compiled_pkg):
    for m in COMPILED_MODULES:
        mod = _mod(compiled_pkg, m[:-3].replace("/", "."))
        assert mod.__file__.endswith(SUFFIX), mod.__file__
    import subcontact.core.plant as pure
    assert pure.__file__.endswith(".py")
    # the .pxd static types were applied: the hot path exists as C functions (a missing .pxd still
    # compiles, to code three times slower, with no C functions exported)
    plant = _mod(compiled_pkg, "core.plant")
    assert {"_xdot", "_rk4", "_project", "_mat6_vec", "_w_ma"} <= set(plant.__pyx_capi__)
    assert {"rotation_cs", "q_dot_rt", "trig_cs"} <= set(_mod(compiled_pkg, "core.kinematics").__pyx_capi__)


def _random_states(rng, n):
    """States on the wall x = 2 (varphi = 0) and up to 1 mm / 1 mm/s off it, with attitudes up to
    +-30 deg and body rates up to 0.5 rad/s."""
    out = []
    for _ in range(n):
        q = (2.0 + rng.choice([0.0, rng.uniform(-1e-3, 1e-3)]), rng.uniform(-1, 1), rng.uniform(0, 3),
             rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-3, 3))
        v = tuple(rng.uniform(-0.5, 0.5) for _ in range(6))
        out.append(q + v)
    return out


@pytest.mark.parametrize("preset,mode", [("rexrov", "bilateral"), ("bluerov2_heavy", "bilateral"),
                                         ("rexrov", "unilateral"), ("rexrov", "none"),
                                         ("rexrov", "bilateral+friction+current"), ("rexrov", "unilateral+friction"),
                                         ("bluerov2_heavy", "compliant+friction+current")])
def test_plant_compiled_equals_pure_bit_for_bit(compiled_pkg, preset, mode):
    import subcontact.core.contact as pc
    import subcontact.core.current as pcur
    import subcontact.core.plant as pp
    import subcontact.core.vehicle as pv
    cc, cp, cv, ccur = (_mod(compiled_pkg, f"core.{m}") for m in ("contact", "plant", "vehicle", "current"))
    mode, *extra = mode.split("+")
    wall = dict(n=(1.0, 0.2, 0.0), d=2.0, r_c=(0.3, 0.0, 0.1), mode=mode, k=1e7)
    if "friction" in extra:
        wall.update(mu_s=0.6, mu_d=0.4, v_eps=1e-3)
    cur = dict(velocity=(0.4, -0.3, 0.2)) if "current" in extra else {}
    pure = pp.Plant(pv.load_vehicle(preset), pc.Wall(**wall), current=pcur.Current(**cur))
    comp = cp.Plant(cv.load_vehicle(preset), cc.Wall(**wall), current=ccur.Current(**cur))
    rng = random.Random(7)
    n_checked = 0
    for x in _random_states(rng, 60):
        if "friction" in extra:
            # on the wall: a rigid constraint excited by 1 mm gives lambda ~ 1e7 N, and the friction's
            # regularised sticking then needs ~1e-8 s substeps (docs/physics.md)
            phi, _ = pure.constraint_error(x)
            n = pure.wall.n
            x = (x[0] - phi * n[0], x[1] - phi * n[1], x[2] - phi * n[2]) + x[3:]
            _, phid = pure.constraint_error(x)
            R = pv.np.array(__import__("subcontact.core.kinematics", fromlist=["rotation"]).rotation(*x[3:6])).reshape(3, 3)
            nb = R.T @ pv.np.array(n)
            x = x[:6] + tuple(float(c) for c in pv.np.array(x[6:9]) - phid * nb) + x[9:]
        u = tuple(rng.uniform(-500, 500) for _ in range(6))
        for h in (1e-5, 5e-5, 1e-3, 1e-2):
            a, b = pure.step(x, u, h), comp.step(x, u, h)
            assert a == b, (x, u, h, [p - q for p, q in zip(a, b)])
            assert pure.outputs(a, u) == comp.outputs(b, u)
            n_checked += 1
        assert pure.rhs(x, u) == comp.rhs(x, u)
    assert n_checked == 240


def test_plant_impact_and_accelerating_current_compiled_equal_pure(compiled_pkg):
    """The paths the paper's plant does not take: a compliant impact located within the step (its chi), a
    current accelerating over the step (added-mass and Froude-Krylov terms), and the unilateral contact's
    tolerance for the step: compiled and pure bit for bit."""
    import subcontact.core.contact as pc
    import subcontact.core.current as pcur
    import subcontact.core.plant as pp
    import subcontact.core.vehicle as pv
    cc, cp, cv, ccur = (_mod(compiled_pkg, f"core.{m}") for m in ("contact", "plant", "vehicle", "current"))
    rng = random.Random(11)
    for mode in ("compliant", "unilateral"):
        wall = dict(n=(1.0, 0.0, 0.0), d=2.0, r_c=(0.4, 0.15, -0.2), mode=mode, k=1e6, mu_s=0.3, mu_d=0.2)
        cur = dict(velocity=(0.2, 0.1, 0.0), sigma=0.05, seed=3)
        pure = pp.Plant(pv.load_vehicle("rexrov"), pc.Wall(**wall), current=pcur.Current(**cur))
        comp = cp.Plant(cv.load_vehicle("rexrov"), cc.Wall(**wall), current=ccur.Current(**cur))
        for _ in range(10):
            q = (2.0 - 0.4 + rng.uniform(0.0, 3e-4), 0.0, 1.0, 0.0, 0.0, 0.0)
            x = q + (-0.1, rng.uniform(-0.1, 0.1), 0.0, 0.0, 0.0, 0.0)
            u = tuple(rng.uniform(-500, 500) for _ in range(6))
            A = tuple(rng.uniform(-0.5, 0.5) for _ in range(3))
            for h in (1e-4, 1e-3, 1e-2):
                a = pure.step_env(x, u, h, pure.environment(None, (0.1, 0.0, 0.0), accel=A))
                b = comp.step_env(x, u, h, comp.environment(None, (0.1, 0.0, 0.0), accel=A))
                assert a == b, (mode, x, u, h)
                assert pure.outputs(a[0], u, a[1], h) == comp.outputs(b[0], u, b[1], h)


def _law_trace(mod_l, mod_c):
    """600 samples of both laws (sliding PD with the paper's gains, PD) on random measurements."""
    wall = mod_c.Wall(n=(1.0, 0.0, 0.0), d=2.0)
    m_hat = (2643.0, 3085.0, 5523.0, 1060.0, 1637.0, 915.5)
    laws = (mod_l.SlidingPD(mod_l.SlidingPDGains(M_hat=m_hat), wall), mod_l.PD(mod_l.PDGains(M_hat=m_hat), wall))
    r = random.Random(3)
    out = []
    for law in laws:
        st = law.initial_state()
        for k in range(300):
            q = (2.0, r.uniform(-1, 1), r.uniform(0, 3), r.uniform(-.4, .4), r.uniform(-.4, .4), r.uniform(-3, 3))
            m = mod_l.Measurement(q, tuple(r.uniform(-.5, .5) for _ in range(6)), r.uniform(0, 400))
            o, st = law.output(st, k * 5e-5, m, tuple(r.uniform(-1, 1) for _ in range(6)),
                               tuple(r.uniform(-1, 1) for _ in range(6)), 170.0)
            out.append((tuple(o.u), tuple(o.u_q), tuple(o.S_qp), o.S_qF))
    return out


def test_control_laws_compiled_equal_pure(compiled_pkg):
    import subcontact.core.contact as pc
    import subcontact.core.control as pl
    pure = _law_trace(pl, pc)
    comp = _law_trace(_mod(compiled_pkg, "core.control"), _mod(compiled_pkg, "core.contact"))
    assert len(pure) == len(comp) == 600
    assert max(abs(x) for row in pure for x in row[0]) > 100.0       # real forces, not zeros
    for k, (a, b) in enumerate(zip(pure, comp)):
        assert a == b, (k, a, b)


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


def test_pure_fmu_reproduces_the_compiled_one_in_cosimulation(fmus, tmp_path):
    """The fallback FMUs (their core as .py files, as on an interpreter the extension does not fit) give
    the same co-simulation, byte for byte in the result files. Each runs in its own process: FMUs of
    the same sources share their private package within a process."""
    pure_dir = tmp_path / "pure"
    env = dict(os.environ, SUBCONTACT_PURE="1")
    subprocess.run([sys.executable, "-m", "subcontact", "build", "--out", str(pure_dir)], check=True,
                   env=env, capture_output=True, text=True)
    for p in pure_dir.glob("*.fmu"):
        assert compiled_modules_in_fmu(p) == [], p
    pure = _run(pure_dir, tmp_path / "r_pure")
    comp = _run(fmus.dir, tmp_path / "r_comp")
    assert pure["sliding_pd"].count(b"\n") == 1 + 51      # header + 1000 steps / decimation 20 + 1
    assert pure == comp


def test_failed_compilation_warns_and_builds_a_working_pure_fmu(tmp_path):
    env = dict(os.environ, CC="/bin/false", SUBCONTACT_CACHE_DIR=str(tmp_path / "cache"))
    env.pop("SUBCONTACT_PURE", None)
    proc = subprocess.run([sys.executable, "-m", "subcontact", "build", "--out", str(tmp_path / "fmus")],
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
from subcontact.core import control, kinematics, plant
from subcontact.scenario import load_scenario
print(kinematics.cython.__name__, kinematics.cos.__module__)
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
    """Where Cython is absent (an FMU's fallback on another interpreter), the core takes
    ``cython.compiled`` from its stand-in module and Python's math, and gives the same numbers."""
    scen = str(ROOT / "scenarios" / "paper_setpoint.toml")
    out = {}
    for mode in ("block", "normal"):
        r = subprocess.run([sys.executable, "-c", _TRACE, scen, mode], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        out[mode] = r.stdout.splitlines()
    assert out["block"][0] == "subcontact.core._cython_pure math"
    assert out["normal"][0] == "cython math"          # Cython's own pure-Python shadow module
    x = ast.literal_eval(out["block"][1])
    assert x[0] == pytest.approx(2.0, abs=1e-6)        # still on the wall after 50 samples ...
    assert max(abs(c) for c in x[6:]) > 1e-6           # ... and moving
    assert out["block"][1] == out["normal"][1]


def test_unwritable_cache_directory_falls_back_to_a_temporary_one(tmp_path):
    """A read-only home (SUBCONTACT_CACHE_DIR under a file) still gives compiled FMUs, cached under the
    system's temporary directory."""
    from subcontact import accel
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("")
    env = dict(os.environ, SUBCONTACT_CACHE_DIR=str(blocker / "cache"))
    env.pop("SUBCONTACT_PURE", None)
    r = subprocess.run([sys.executable, "-m", "subcontact", "build", "--out", str(tmp_path / "fmus")],
                       env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "warning" not in r.stderr.lower(), r.stderr
    assert compiled_modules_in_fmu(tmp_path / "fmus" / "SubmarinePlant.fmu")
    assert (accel._tmp_cache_root() / "accel").is_dir()


def test_incomplete_cache_entry_is_rebuilt(fmus, tmp_path):
    """An entry with a module missing (an interrupted build) is compiled again and replaced whole."""
    from subcontact import accel
    key = accel.entry_key(source_digest())
    entries = [root / "accel" / key for root in (accel.cache_dir(), accel._tmp_cache_root())
               if (root / "accel" / key).is_dir()]
    assert entries, "the session's build left no cache entry"
    cache = tmp_path / "cache"
    entry = cache / "accel" / key
    shutil.copytree(entries[0], entry)
    missing = entry / ("core/reference" + SUFFIX)
    missing.unlink()
    env = dict(os.environ, SUBCONTACT_CACHE_DIR=str(cache))
    env.pop("SUBCONTACT_PURE", None)
    r = subprocess.run([sys.executable, "-m", "subcontact", "build", "--out", str(tmp_path / "fmus")],
                       env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "warning" not in r.stderr.lower(), r.stderr
    assert len(compiled_modules_in_fmu(tmp_path / "fmus" / "SubmarinePlant.fmu")) == len(COMPILED_MODULES)
    assert missing.is_file()
    assert sorted(p.name for p in entry.rglob("*.so")) == sorted(Path(m).stem + SUFFIX for m in COMPILED_MODULES)


def test_unloadable_compiled_modules_fall_back_to_the_sources(fmus, tmp_path):
    """Compiled modules with this interpreter's ABI tag that cannot be loaded here (e.g. built against a
    newer C library; simulated by replacing them with junk) make the FMU import its .py files instead:
    the same results, not a failed instantiation."""
    broken = tmp_path / "broken"
    broken.mkdir()
    for src in Path(fmus.dir).glob("*.fmu"):
        with zipfile.ZipFile(src) as zi, zipfile.ZipFile(broken / src.name, "w", zipfile.ZIP_DEFLATED) as zo:
            n = 0
            for item in zi.infolist():
                data = zi.read(item.filename)
                if item.filename.startswith("resources/_subcontact_") and item.filename.endswith(SUFFIX):
                    data, n = b"not an ELF file", n + 1
                zo.writestr(item, data)
        assert n == len(COMPILED_MODULES), src.name
    assert _run(broken, tmp_path / "r_broken") == _run(fmus.dir, tmp_path / "r_ok")
