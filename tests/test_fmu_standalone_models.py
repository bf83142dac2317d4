"""Our standalone FMUs (C: subcontact/native/ + the model's C shell + the kernels of core/c/) against today's
Python FMUs of the same sources: the same modelDescription (variables, value references, units, ranges,
dependencies), the same numbers bit for bit on each model's reference inputs (<Model>_in.csv, _ref.opt), the
shipped reference results, the FMI state machine and the misuse cases of the native host, fmpy validation,
the sources inside compiled as an importer would (gcc, and FMPy's CMake source-FMU build).

Models without a C shell yet are skipped with the reason.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "native"))
from plan import compile_host  # noqa: E402

from subcontact.registry import FOLDERS as FOLDER  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


_FAILED: dict[str, str] = {}


def _ready(model: str):
    from subcontact.build import standalone_status
    if model in _FAILED:
        pytest.fail(f"{model}: the standalone build failed: {_FAILED[model]}")
    why = standalone_status()[model]
    if why:
        pytest.skip(f"{model}: no standalone build: {why}")


@pytest.fixture(scope="module")
def standalone(tmp_path_factory) -> Path:
    from subcontact.build import FMUS, build_standalone, standalone_models
    from subcontact.native import NativeError
    out = tmp_path_factory.mktemp("standalone")
    for d in FMUS:
        if d.model in standalone_models():
            try:
                build_standalone(d, out, platforms=["linux64"])
            except NativeError as exc:      # reported by the tests of that model (_ready)
                _FAILED[d.model] = str(exc)
    return out


def _simulate(fmu: Path, model: str, outputs=None, start_values=None):
    from fmpy import simulate_fmu
    from fmpy.util import read_csv
    d = ROOT / FOLDER[model]
    opts = dict(line.split(", ") for line in (d / f"{model}_ref.opt").read_text().splitlines())
    kw = {}
    if (d / f"{model}_in.csv").is_file():
        kw["input"] = read_csv(str(d / f"{model}_in.csv"))
    ref = read_csv(str(d / f"{model}_ref.csv"))
    return simulate_fmu(str(fmu), start_time=float(opts["StartTime"]), stop_time=float(opts["StopTime"]),
                        step_size=float(opts["StepSize"]), output_interval=float(opts["StepSize"]),
                        output=outputs or list(ref.dtype.names[1:]), start_values=start_values or {}, **kw), ref


@pytest.mark.parametrize("model", sorted(FOLDER))
def test_same_numbers_as_the_python_fmu(standalone, fmus, model):  # noqa: F811
    """Every output on the model's reference inputs, every sample, bit for bit."""
    _ready(model)
    from fmpy import read_model_description
    outs = [v.name for v in read_model_description(str(fmus.path[model])).modelVariables
            if v.causality == "output"]
    # the Sensors' noise included: both kinds draw it from sc_rng (core/c/sc_rng.c) with the same seed
    got, _ = _simulate(standalone / f"{model}.fmu", model, outs)
    want, _ = _simulate(fmus.path[model], model, outs)
    assert got.dtype.names == want.dtype.names
    for name in got.dtype.names:
        # the one C implementation in both (the plant's M_v^{-1} and G, the allocation's pseudo-inverse included)
        assert np.array_equal(got[name], want[name]), (model, name, np.max(np.abs(got[name] - want[name])))


@pytest.mark.parametrize("model", sorted(FOLDER))
def test_shipped_reference_is_reproduced(standalone, model):
    _ready(model)
    got, ref = _simulate(standalone / f"{model}.fmu", model)
    for name in ref.dtype.names[1:]:
        scale = max(1.0, float(np.max(np.abs(ref[name]))))
        assert np.max(np.abs(got[name] - ref[name])) <= 1e-9 * scale, (model, name)


@pytest.mark.parametrize("model", sorted(FOLDER))
def test_same_model_description_and_identity(standalone, fmus, model):  # noqa: F811
    """Variables (name, value reference, causality, variability, type, unit, start, min, max, description),
    ModelStructure and units as the Python FMU's; the identity check of `run` accepts it; fmpy validates it."""
    _ready(model)
    from fmpy.validation import validate_fmu
    from lxml import etree

    from subcontact.build import source_digest
    from subcontact.fmucheck import identity_problems

    def md(p):
        with zipfile.ZipFile(p) as z:
            return etree.fromstring(z.read("modelDescription.xml")), z.namelist()
    (a, names), (b, _) = md(standalone / f"{model}.fmu"), md(fmus.path[model])
    for tag in ("ModelVariables", "ModelStructure", "UnitDefinitions", "DefaultExperiment"):
        assert etree.tostring(a.find(tag)) == etree.tostring(b.find(tag)), (model, tag)
    assert a.get("guid") != b.get("guid")                      # another binary: another GUID
    with zipfile.ZipFile(standalone / f"{model}.fmu") as z:
        assert identity_problems(a, model, source_digest(), z) == []
    listed = [f.get("name") for f in a.find("CoSimulation/SourceFiles")]
    assert listed and all(f"sources/{n}" in names for n in listed)
    assert not any(n.startswith("resources/") for n in names)   # no Python package inside
    assert validate_fmu(str(standalone / f"{model}.fmu")) == []


def test_identity_check_refuses_an_edited_standalone_fmu(standalone):
    _ready("ReferenceGenerator")
    from lxml import etree

    from subcontact.build import source_digest
    from subcontact.fmucheck import identity_problems
    with zipfile.ZipFile(standalone / "ReferenceGenerator.fmu") as z:
        root = etree.fromstring(z.read("modelDescription.xml"))
        sv = root.find("ModelVariables")[0]
        sv.set("valueReference", "7")
        assert any("valueReference" in p for p in identity_problems(root, "ReferenceGenerator", source_digest(), z))


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    return compile_host(tmp_path_factory.mktemp("host"))


def test_state_machine_and_misuse_in_the_native_host(standalone, host, tmp_path):
    """The paper loop's FMUs, standalone: the states table and the misuse suite of tests/test_native_host.py."""
    for m in ("SubmarinePlant", "SlidingPDController", "PDController", "ReferenceGenerator"):
        _ready(m)
    from test_native_host import _check_states, _plan, _run_host, _states
    plan, _ = _plan(tmp_path, standalone)
    _check_states(_states(host, plan), ["reference", "controller", "plant", "pd_alone"])
    proc = _run_host(host, "misuse", plan, 200)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]


# -- the paper loop without Python ---------------------------------------------------------------------------

PAPER = ("SubmarinePlant", "SlidingPDController", "PDController", "ReferenceGenerator")


def test_paper_loop_in_a_host_without_python_is_the_masters_run(standalone, host, tmp_path):
    """The native host runs the paper loop (reference -> sliding PD -> plant, 2000 steps of 50 us) with the
    standalone FMUs under `env -i`, in a mount namespace where every Python installation, libpython and the
    venv are hidden: every sample bit-identical to our master's run (fmpy, in this Python) with the same FMUs."""
    for m in PAPER:
        _ready(m)
    from test_fmu_native import hidden_python
    from test_native_host import STOP, _master, _plan
    plan, _ = _plan(tmp_path, standalone)
    want = _master(standalone, "sliding_pd", STOP)
    proc = hidden_python([str(host), "run", str(plan), str(tmp_path / "out.csv")], tmp_path)
    if proc is None:
        pytest.skip("this machine does not allow `unshare -m` (needs root or user namespaces)")
    assert proc.returncode == 0 and "VISIBLE" not in proc.stdout, (proc.stdout, proc.stderr[-2000:])
    got = np.loadtxt(tmp_path / "out.csv", delimiter=",", ndmin=2)
    assert got.shape == want.shape == (2001, want.shape[1])
    assert np.array_equal(got, want)
    # the loop regulates as the paper's: on the wall, pushing
    col = 1 + [c for c, _ in _plan(tmp_path / "again", standalone)[1][3]].index("lambda")
    assert 100.0 < got[-1, col] < 400.0, got[-1, col]


REALISTIC = ROOT / "scenarios" / "realistic_setpoint.toml"
REALISTIC_STOP = 0.05     # s: 1000 plant steps of 50 us, 50 controller, sensor and reference steps of 1 ms


def _realistic(fmu_dir: Path, run_name: str, stop: float):
    """(scenario, instances in the master's Gauss-Seidel order, connections, record, base steps, master's data)
    of a run of the five-FMU realistic loop."""
    from subcontact.cosim.master import Master
    from subcontact.runner import run_system
    from subcontact.scenario import load_scenario
    from subcontact.timegrid import whole_steps
    scen = load_scenario(REALISTIC)
    run = next(r for r in scen.runs if r.name == run_name)
    rs = run_system(scen, run, fmu_dir)
    instances, con, record = list(rs.instances), list(rs.connections), list(rs.record)
    # the controller's contact-normal inputs n.* stay unconnected in this system (the wall's normal is used)
    master = Master(instances, con, record, algorithm=scen.algorithm, allow_unconnected=rs.allow_unconnected)
    order = master.check()
    instances = sorted(instances, key=lambda i: order.index(i.name))
    data = master.run(scen.start, stop, scen.step).data
    return scen, instances, con, record, whole_steps(scen.start, stop, scen.step), data


@pytest.mark.parametrize("run_name", ["sliding_pd_retuned", "pd"])
def test_realistic_loop_in_a_host_without_python_is_the_masters_run(standalone, host, tmp_path, run_name):
    """The five-FMU loop of scenarios/realistic_setpoint.toml (reference and sliding-PD or PD controller at
    1 kHz, thrusters and plant at 50 us, sensors with seeded noise at their own rates, Gauss-Seidel) run by the
    native host with the standalone FMUs under `env -i`, every Python hidden: every sample bit-identical to our
    master's run (fmpy, in this Python) of the same FMUs, with the multi-rate rules of docs/multirate.md."""
    from subcontact.registry import MODELS
    for m in MODELS:                    # the realistic loop's six FMUs (every one but the approach-push controller)
        if m != "ApproachPushController":
            _ready(m)
    from plan import write_plan

    from test_fmu_native import hidden_python
    scen, instances, con, record, n, want = _realistic(standalone, run_name, REALISTIC_STOP)
    assert {i.name: i.step_multiple for i in instances} == {"reference": 20, "controller": 20, "sensors": 20,
                                                            "thrusters": 1, "plant": 1}
    plan = tmp_path / "plan.txt"
    cols = write_plan(plan, instances, con, record, scen.start, scen.step, n, tmp_path / "unzipped", scen.algorithm)
    proc = hidden_python([str(host), "run", str(plan), str(tmp_path / "out.csv")], tmp_path)
    if proc is None:
        pytest.skip("this machine does not allow `unshare -m` (needs root or user namespaces)")
    assert proc.returncode == 0 and "VISIBLE" not in proc.stdout, (proc.stdout, proc.stderr[-2000:])
    got = np.loadtxt(tmp_path / "out.csv", delimiter=",", ndmin=2)
    assert got.shape == want.shape == (n + 1, 1 + len(cols))
    assert np.array_equal(got, want), np.max(np.abs(got - want))
    # the noise and the hold are in it: the measured position differs from the true one and changes at the
    # position sensor's 20 Hz only (samples at t = 0 and 0.05 s in this window)
    i_q, i_m = 1 + cols.index("q.x"), 1 + cols.index("sensors.q_m.x")
    assert np.any(got[:, i_m] != got[:, i_q])
    assert len(np.unique(got[:, i_m])) <= 2
    # the thrusters' lag: tau follows u, not equal to it
    i_u, i_tau = 1 + cols.index("u.X"), 1 + cols.index("thrusters.tau.X")
    assert np.any(got[1:, i_u] != got[1:, i_tau])


@pytest.mark.parametrize("var", ["PYTHONHOME", "PYTHONPATH", "PYTHONIOENCODING", "PYTHONHASHSEED", "PYTHONMALLOC",
                                 "PYTHONPLATLIBDIR"])
def test_python_variables_do_not_reach_the_standalone_loop(standalone, host, tmp_path, var):
    for m in PAPER:
        _ready(m)
    from test_native_host import SHORT_STOP, _garbage_env, _master, _plan, _run_host, clean_env
    plan, _ = _plan(tmp_path, standalone, stop=SHORT_STOP, with_pd=False)
    proc = _run_host(host, "run", plan, tmp_path / "out.csv", env=clean_env(**_garbage_env(tmp_path, var)))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert np.array_equal(np.loadtxt(tmp_path / "out.csv", delimiter=",", ndmin=2),
                          _master(standalone, "sliding_pd", SHORT_STOP))


def _rebuild_from_sources(unzipped: Path, model: str, how: str):
    """Replace the unzipped FMU's linux64 binary by one compiled from its sources/ as an importer would: FMPy's
    source-FMU build (CMake, Release), or the C compiler with its defaults plus -O2."""
    lib = unzipped / "binaries" / "linux64" / f"{model}.so"
    lib.unlink()
    if how == "fmpy":
        if not shutil.which("cmake"):
            pytest.skip("cmake is not installed (FMPy's source-FMU build needs it)")
        from fmpy.build import build_platform_binary
        build_platform_binary(str(unzipped.resolve()))
    else:
        from fmpy import read_model_description
        files = read_model_description(str(unzipped)).buildConfigurations[0].sourceFileSets[0].sourceFiles
        subprocess.run(["cc", "-shared", "-fPIC", "-O2", "-o", str(lib), *[str(unzipped / "sources" / f) for f in files],
                        "-lm"], check=True, capture_output=True, text=True)
    assert lib.is_file()


@pytest.mark.parametrize("how", ["fmpy", "cc"])
def test_the_sources_inside_compile_to_the_same_numbers(standalone, host, tmp_path, how):
    """An importer compiles each FMU's sources/ for its platform: FMPy's source-FMU support (then FMPy runs
    them: our master), or cc as a C importer would (then the native host runs them): the paper loop gives the
    same samples as with the shipped binaries. (FMPy's CMake build does not link libm: the binary then needs
    a host that has it loaded, as every Python host has.)"""
    for m in PAPER:
        _ready(m)
    from test_native_host import _master, _plan, _run_host, _unzipped_dirs
    plan, _ = _plan(tmp_path, standalone, stop=0.02, with_pd=False)
    assert _run_host(host, "run", plan, tmp_path / "shipped.csv").returncode == 0
    a = np.loadtxt(tmp_path / "shipped.csv", delimiter=",", ndmin=2)
    rebuilt = tmp_path / "rebuilt"
    rebuilt.mkdir()
    for d in _unzipped_dirs(plan):
        model = next((d / "binaries" / "linux64").glob("*.so")).stem
        _rebuild_from_sources(d, model, how)
        with zipfile.ZipFile(rebuilt / f"{model}.fmu", "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(d.rglob("*")):
                if f.is_file():
                    z.write(f, f.relative_to(d).as_posix())
    shutil.copyfile(standalone / "PDController.fmu", rebuilt / "PDController.fmu")
    if how == "fmpy":
        b = _master(rebuilt, "sliding_pd", 0.02)
    else:
        proc = _run_host(host, "run", plan, tmp_path / "rebuilt.csv")
        assert proc.returncode == 0, proc.stderr[-2000:]
        b = np.loadtxt(tmp_path / "rebuilt.csv", delimiter=",", ndmin=2)
    assert a.shape == b.shape == (401, a.shape[1]) and np.array_equal(a, b)
