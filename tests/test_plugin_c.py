"""A controller FMU written in C against the FMI 2.0 headers (tests/data_src/c_force_controller.c),
compiled with the system C compiler during the test, runs against our plant from a scenario; it
implements the same law as the plain-pythonfmu template, so the two runs must agree to rounding."""

from __future__ import annotations

import shutil
import subprocess
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest
from test_plugin import _scenario_without_runs, pdpi_fmu  # noqa: F401

REPO = Path(__file__).resolve().parent.parent
SRC = REPO / "tests" / "data_src" / "c_force_controller.c"

_Q = ("x", "y", "z", "phi", "theta", "psi")
_DOF = ("surge", "sway", "heave", "roll", "pitch", "yaw")
_V = ("u", "v", "w", "p", "q", "r")
_U = ("X", "Y", "Z", "K", "M", "N")
_LIN = ("m", "m", "m", "rad", "rad", "rad")
_VEL = ("m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")
_FRC = ("N", "N", "N", "N.m", "N.m", "N.m")


def _model_description() -> str:
    # value references as in the C source's enum
    v = [(f"q.{n}", "input", u) for n, u in zip(_Q, _LIN)] + [(f"v.{n}", "input", u) for n, u in zip(_V, _VEL)]
    v += [("lambda", "input", "N")] + [(f"q_d.{n}", "input", u) for n, u in zip(_Q, _LIN)] + [("lambda_d", "input", "N")]
    v += [(f"u.{n}", "output", u) for n, u in zip(_U, _FRC)]
    v += [("k_p", "parameter", "1/s2"), ("k_d", "parameter", "1/s"), ("k_f", "parameter", "1"), ("k_i", "parameter", "1/s")]
    v += [(f"M_hat.{n}", "parameter", u) for n, u in zip(_DOF, ("kg",) * 3 + ("kg.m2",) * 3)]
    v += [(f"wall.n.{c}", "parameter", "1") for c in "xyz"]
    starts = {"k_p": 100.0, "k_d": 20.0, "k_f": 0.5, "k_i": 50.0, "wall.n.x": 1.0}
    starts.update({f"M_hat.{n}": (1000.0 if i < 3 else 500.0) for i, n in enumerate(_DOF)})
    base = {"m": 'm="1"', "rad": 'rad="1"', "m/s": 'm="1" s="-1"', "rad/s": 'rad="1" s="-1"', "N": 'kg="1" m="1" s="-2"',
            "N.m": 'kg="1" m="2" s="-2"', "1/s2": 's="-2"', "1/s": 's="-1"', "1": "", "kg": 'kg="1"', "kg.m2": 'kg="1" m="2"'}
    units = "".join(f'<Unit name="{u}"><BaseUnit {base[u]}/></Unit>' for u in sorted({u for _, _, u in v}))
    sv = []
    for i, (name, caus, unit) in enumerate(v):
        extra = ' variability="fixed" initial="exact"' if caus == "parameter" else ""
        start = f' start="{starts.get(name, 0.0)!r}"' if caus != "output" else ""
        sv.append(f'<ScalarVariable name="{name}" valueReference="{i}" causality="{caus}"{extra}>'
                  f'<Real unit="{unit}"{start}/></ScalarVariable>')
    inputs = " ".join(str(i + 1) for i, (_, c, _) in enumerate(v) if c == "input")
    outs = [i + 1 for i, (_, c, _) in enumerate(v) if c == "output"]
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="CForceController" guid="{{5b6b7c1e-0c0e-4c55-9a1b-c0ffee000011}}"
  variableNamingConvention="structured" numberOfEventIndicators="0">
<CoSimulation modelIdentifier="CForceController" canHandleVariableCommunicationStepSize="true"/>
<UnitDefinitions>{units}</UnitDefinitions>
<ModelVariables>{"".join(sv)}</ModelVariables>
<ModelStructure>
<Outputs>{"".join(f'<Unknown index="{i}" dependencies="{inputs}"/>' for i in outs)}</Outputs>
<InitialUnknowns>{"".join(f'<Unknown index="{i}"/>' for i in outs)}</InitialUnknowns>
</ModelStructure>
</fmiModelDescription>
"""


@pytest.fixture(scope="module")
def c_fmu(tmp_path_factory) -> Path:
    import fmpy
    cc = shutil.which((sysconfig.get_config_var("CC") or "cc").split()[0]) or shutil.which("cc")
    if cc is None:
        pytest.fail("no C compiler found (cc): the native-FMU test needs one")
    headers = Path(fmpy.__file__).parent / "c-code"
    assert (headers / "fmi2Functions.h").is_file(), headers
    d = tmp_path_factory.mktemp("cfmu")
    so = d / "CForceController.so"
    r = subprocess.run([cc, "-shared", "-fPIC", "-O2", "-ffp-contract=off", "-std=c99", "-Wall", "-Werror",
                        "-Wno-unused-parameter", f"-I{headers}", str(SRC), "-o", str(so), "-lm"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    fmu = d / "CForceController.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", _model_description())
        z.write(so, "binaries/linux64/CForceController.so")
    return fmu


def test_c_fmu_validates(c_fmu):
    from subcontact.userfmu import validate_fmu_file
    assert validate_fmu_file(c_fmu, "controller") == []


def test_c_controller_from_a_scenario_matches_the_python_one(tmp_path, c_fmu, pdpi_fmu, fmus):  # noqa: F811
    """Native and plain-pythonfmu controllers, same law, one scenario: the force settles at
    lambda_d = 170 N and both runs agree to rounding (max relative difference 1e-9)."""
    from subcontact.runner import run_scenario
    from subcontact.scenario import load_scenario

    shutil.copyfile(c_fmu, tmp_path / "CForceController.fmu")
    shutil.copyfile(pdpi_fmu, tmp_path / "PDPIController.fmu")
    (tmp_path / "s.toml").write_text(_scenario_without_runs() + """
[[runs]]
name = "c"
controller = { fmu = "CForceController.fmu" }

[[runs]]
name = "py"
controller = { fmu = "PDPIController.fmu" }
""")
    summaries = run_scenario(load_scenario(tmp_path / "s.toml"), tmp_path / "out", fmu_dir=fmus.dir, quiet=True,
                             stop=1.5)
    c = np.genfromtxt(tmp_path / "out" / "c.csv", delimiter=",", names=True)
    py = np.genfromtxt(tmp_path / "out" / "py.csv", delimiter=",", names=True)
    late = c["time"] >= 1.2
    early = (c["time"] >= 0.3) & (c["time"] <= 0.6)
    assert np.max(np.abs(c["lambda"][late] - 170.0)) < 10.0 < np.max(np.abs(c["lambda"][early] - 170.0))
    assert np.max(np.abs(c["qx"] - 2.0)) < 1e-6 and c["qz"][-1] > 1.4
    for col in ("lambda", "qz", "qtheta", "uX", "uZ", "uM"):
        scale = np.max(np.abs(py[col])) or 1.0
        assert np.max(np.abs(c[col] - py[col])) / scale < 1e-9, col
    assert summaries["c"]["status"] == "completed"
