"""The package installs: a wheel and a non-editable `pip install .` into fresh venvs, then
`subcontact run paper_setpoint` from another directory; --version, list, LICENSE, CHANGELOG, py.typed,
and mypy --strict on the API example against the installed package.

Fast and offline: each venv is created without pip and given the test venv's site-packages as a
fallback path (a .pth line) for the dependencies, then `pip --python VENV install --no-deps
--no-build-isolation` installs this project into it. The dependencies are the test venv's; what is
tested is that the project itself, as installed, finds its shells, scenarios, vehicle files and
reference files without the source tree. The FMUs are built pure (SUBCONTACT_PURE=1, same numbers as
compiled: test_accel) into a per-user cache, for speed.
"""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import numpy as np
import pytest

import subcontact

REPO = Path(__file__).resolve().parent.parent
PYVER = f"python{sys.version_info.major}.{sys.version_info.minor}"


def _venv(path: Path) -> Path:
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(path)], check=True, timeout=120)
    site = path / "lib" / PYVER / "site-packages"
    (site / "_subcontact_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return path / "bin" / "python"


def _pip(py: Path, *args: str) -> None:
    r = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps",
                        "--no-build-isolation", "-q", *args], capture_output=True, text=True, timeout=600,
                       cwd=REPO)
    assert r.returncode == 0, r.stdout + r.stderr


def _cli(py: Path, cwd: Path, env: dict, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(py.parent / "subcontact"), *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=900)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """{kind: python of a fresh venv}: kind "wheel" (a built wheel installed) and "dir" (pip install .)."""
    tmp = tmp_path_factory.mktemp("pkg")
    wheels = tmp / "wheels"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                        str(wheels), str(REPO)], capture_output=True, text=True, timeout=600, cwd=tmp)
    assert r.returncode == 0, r.stderr
    (whl,) = wheels.glob("subcontact-*.whl")
    out = {"wheel": _venv(tmp / "venv_wheel"), "dir": _venv(tmp / "venv_dir")}
    _pip(out["wheel"], str(whl))
    _pip(out["dir"], str(REPO))
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(XDG_CACHE_HOME=str(tmp / "cache"), SUBCONTACT_PURE="1", HOME=str(tmp / "home"))
    return out, env, tmp


@pytest.mark.slow   # a wheel built and installed into two fresh venvs
@pytest.mark.parametrize("kind", ["wheel", "dir"])
def test_installed_package_runs_a_shipped_scenario_by_name(installed, kind, fmus):  # noqa: F811
    pys, env, tmp = installed
    py = pys[kind]
    work = tmp / f"elsewhere_{kind}"
    work.mkdir()
    where = subprocess.run([str(py), "-c", "import subcontact; print(subcontact.__file__)"], cwd=work, env=env,
                           capture_output=True, text=True, timeout=120)
    assert Path(where.stdout.strip()).is_relative_to(py.parent.parent), where.stdout + where.stderr
    r = _cli(py, work, env, "--version")
    assert r.stdout.strip() == f"subcontact {subcontact.__version__}", r.stdout + r.stderr
    r = _cli(py, work, env, "list")
    assert r.returncode == 0 and "paper_setpoint:" in r.stdout and "paper_tracking:" in r.stdout, r.stdout + r.stderr
    r = _cli(py, work, env, "run", "paper_setpoint", "--stop", "0.02", "--out", "res", "--quiet", "--no-figures")
    assert r.returncode == 0, r.stderr
    fmu_cache = tmp / "cache" / "subcontact" / subcontact.__version__ / "fmus"
    assert (fmu_cache / "SubmarinePlant.fmu").is_file()
    assert not list(py.parent.parent.rglob("*.fmu")), "FMUs were written inside the venv"
    # the same numbers as this checkout's FMUs give (same sources, same digest)
    from subcontact.runner import run_scenario
    from subcontact.scenario import load_scenario
    ref = tmp / f"ref_{kind}"
    run_scenario(load_scenario(REPO / "scenarios" / "paper_setpoint.toml"), ref, fmu_dir=fmus.dir, quiet=True,
                 stop=0.02, figures=False)
    for run in ("sliding_pd", "pd"):
        a = np.loadtxt(work / "res" / f"{run}.csv", delimiter=",", skiprows=1)
        b = np.loadtxt(ref / f"{run}.csv", delimiter=",", skiprows=1)
        assert np.array_equal(a, b), run
    # reference files ship as package data
    data = Path(where.stdout.strip()).parent / "_data"
    assert (data / "plant_fmu" / "SubmarinePlant_ref.csv").is_file()
    assert (data / "controller_fmu" / "SlidingPDController_ref.csv").is_file()


@pytest.mark.slow   # a wheel built and installed into two fresh venvs
def test_installed_wheel_sweeps_a_shipped_sweep_by_name(installed, fmus, tmp_path):  # noqa: F811
    """The wheel ships sweeps/: `list` names them, `sweep example` runs the shipped file by name (the rows
    equal this checkout's), and a user's sweep file may name its base scenario as `run` does."""
    pys, env, tmp = installed
    py = pys["wheel"]
    work = tmp / "elsewhere_sweep"
    work.mkdir()
    r = _cli(py, work, env, "list")
    assert r.returncode == 0 and "sweeps (run one by name: subcontact sweep NAME):" in r.stdout, r.stdout + r.stderr
    for name in ("example", "model_uncertainty", "step_size", "realistic_gains"):
        assert f"  {name}: " in r.stdout and f"  {name}: INVALID" not in r.stdout, r.stdout
    r = _cli(py, work, env, "sweep", "example", "--set", "experiment.stop=0.02", "--out", "sw", "--quiet",
             "--no-plots", "--workers", "1")
    assert r.returncode == 0, r.stdout + r.stderr
    import pandas as pd

    from subcontact import sweep as sw
    got = pd.read_parquet(work / "sw" / "table.parquet")
    ref = tmp_path / "ref"
    sw.run_sweep(sw.load_sweep(REPO / "sweeps" / "example.toml", overrides=["experiment.stop=0.02"]), ref,
                 workers=1, fmu_dir=fmus.dir, progress=False, plots=False)
    want = pd.read_parquet(ref / "table.parquet")
    assert len(got) == 9 and (got["status"] == "completed").all()
    timing = ["sim_time_s", "task_time_s"]
    pd.testing.assert_frame_equal(got.drop(columns=timing), want.drop(columns=timing))
    (work / "mine.toml").write_text('[sweep]\nscenario = "paper_setpoint"\nset = ["experiment.stop=0.02"]\n'
                                    'runs = ["pd"]\n[grid]\n"wall.P" = [9e6]\n')
    r = _cli(py, work, env, "sweep", "mine.toml", "--out", "mine", "--quiet", "--workers", "1")
    assert r.returncode == 0, r.stdout + r.stderr
    assert len(pd.read_parquet(work / "mine" / "table.parquet")) == 1


@pytest.mark.slow   # a wheel built and installed into two fresh venvs
def test_mypy_strict_on_the_api_example_against_the_installed_package(installed):
    pys, env, tmp = installed
    r = subprocess.run([str(pys["wheel"]), "-m", "mypy", "--strict", "--no-incremental",
                        str(REPO / "examples" / "api_example.py")], cwd=tmp, env=env, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Success: no issues found" in r.stdout


def test_wheel_and_install_carry_the_c_kernels(installed):
    """The wheel holds the built C-kernel module and its C sources; both installs import it, built from
    exactly the installed sources (its recorded digest), and step the plant with it."""
    import zipfile
    pys, env, tmp = installed
    (whl,) = (tmp / "wheels").glob("subcontact-*.whl")
    names = zipfile.ZipFile(whl).namelist()
    assert [n for n in names if n.startswith("subcontact/core/_plant_c.") and n.endswith((".so", ".pyd"))]
    for f in ("sc_rng", "sc_kinematics", "sc_dynamics", "sc_contact", "sc_current", "sc_plant"):
        assert f"subcontact/core/c/{f}.c" in names and f"subcontact/core/c/{f}.h" in names, f
    assert "subcontact/core/_plant_c.pyx" in names
    code = ("from subcontact.core import _plant_c, kernel_files as ks; "
            "assert _plant_c.SOURCES_DIGEST == ks.sources_digest(), (_plant_c.SOURCES_DIGEST, ks.sources_digest()); "
            "from subcontact.core.plant import Plant; from subcontact.core.vehicle import load_vehicle; "
            "print(Plant(load_vehicle('rexrov')).step((2.0, 0, 1, 0, 0, 0) + (0.0,) * 6, (0.0,) * 6, 1e-3)[2])")
    outs = set()
    for kind in ("wheel", "dir"):
        r = subprocess.run([str(pys[kind]), "-c", code], capture_output=True, text=True, env=env, cwd=tmp,
                           timeout=120)
        assert r.returncode == 0, (kind, r.stderr[-2000:])
        outs.add(r.stdout.strip())
    assert len(outs) == 1 and 0.99 < float(outs.pop()) < 1.0     # rising from z = 1 m (RexROV is buoyant)


def test_license_changelog_py_typed_and_every_subpackage_shipped():
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert meta["project"]["license"] == "MIT"
    lic = (REPO / "LICENSE").read_text()
    assert lic.startswith("MIT License") and "Permission is hereby granted, free of charge" in lic
    assert f"## {meta['project']['version']}" in (REPO / "CHANGELOG.md").read_text()
    assert meta["project"]["version"] == subcontact.__version__
    assert (REPO / "fmu_src" / "subcontact" / "py.typed").is_file()
    listed = set(meta["tool"]["setuptools"]["packages"])
    pkg = REPO / "fmu_src" / "subcontact"
    found = {"subcontact"} | {"subcontact." + ".".join(p.relative_to(pkg).parts) for p in pkg.rglob("*")
                              if p.is_dir() and "__pycache__" not in p.parts and not p.name.endswith(".egg-info")
                              and any(f.suffix in (".py", ".toml", ".pxd", ".c", ".h", ".json") for f in p.iterdir())}
    assert found <= listed, f"subpackages missing from pyproject.toml [tool.setuptools] packages: {found - listed}"
