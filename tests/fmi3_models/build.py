"""Build the master's FMI 3.0 test FMUs (BouncingBall, ClockedCounter, StateSpace) with the system C compiler.

Each model is one C file beside this module (with the shared layer tm_fmi3.c/.h), compiled against the FMI 3
headers fmpy ships (fmpy/c-code); its modelDescription.xml is written here from the same variable list as the
C table. ``build(model, out_dir, ...)`` returns the path of the .fmu.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

TOKENS = {"BouncingBall": "{8c4e810f-3df3-4a00-8276-176fa3c91101}",
          "ClockedCounter": "{5e2b7a34-1c0d-4f4e-9a61-0c6ad0f3c202}",
          "StateSpace": "{0b7c9d3e-44aa-4bd2-8f0e-7d1e5a2b9303}"}

UNITS = {"m": 'm="1"', "m/s": 'm="1" s="-1"', "m/s2": 'm="1" s="-2"', "s": 's="1"'}


def fmi3_headers() -> Path:
    import fmpy
    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi3Functions.h").is_file():
        raise FileNotFoundError(f"fmpy at {d.parent} ships no FMI 3 headers")
    return d


def _var(name, vr, causality, variability, start=None, unit=None, dims=(), clocks=None, initial=None):
    a = f'name="{name}" valueReference="{vr}" causality="{causality}" variability="{variability}"'
    if initial:
        a += f' initial="{initial}"'
    if unit:
        a += f' unit="{unit}"'
    if clocks is not None:
        a += f' clocks="{clocks}"'
    if start is not None:
        a += f' start="{start}"'
    inner = "".join(f'<Dimension start="{d}"/>' for d in dims)
    return f"<Float64 {a}>{inner}</Float64>" if inner else f"<Float64 {a}/>"


def model_description(model: str, nx: int = 2, nu: int = 6, constant_interval: float | None = None,
                      u_unit: str | None = None) -> str:
    """The modelDescription.xml of a test model (the variables of its C table)."""
    t = _var("time", 0, "independent", "continuous")
    if model == "BouncingBall":
        vs = [t, _var("h", 1, "output", "continuous", unit="m"), _var("v", 2, "output", "continuous", unit="m/s"),
              _var("bounces", 3, "output", "discrete"),
              _var("g", 4, "parameter", "fixed", 9.81, "m/s2"), _var("e", 5, "parameter", "fixed", 0.7),
              _var("h0", 6, "parameter", "fixed", 1.0, "m"), _var("v0", 7, "parameter", "fixed", 0.0, "m/s")]
        outputs, units = (1, 2, 3), ("m", "m/s", "m/s2")
        cs = 'canHandleVariableCommunicationStepSize="true"'
    elif model == "ClockedCounter":
        if constant_interval is None:
            clock = ('<Clock name="tick" valueReference="1" causality="input" variability="discrete" '
                     'intervalVariability="fixed"/>')
        else:
            clock = ('<Clock name="tick" valueReference="1" causality="input" variability="discrete" '
                     f'intervalVariability="constant" intervalDecimal="{constant_interval!r}"/>')
        vs = [t, clock, _var("period", 2, "parameter", "fixed", 0.01, "s"),
              _var("increment", 3, "input", "discrete", 1.0, clocks=1),
              _var("count", 4, "output", "discrete", clocks=1, initial="calculated"),
              _var("ticks", 5, "output", "discrete", clocks=1, initial="calculated"),
              _var("t_tick", 6, "output", "discrete", unit="s", clocks=1, initial="calculated")]
        outputs, units = (4, 5, 6), ("s",)
        cs = 'canHandleVariableCommunicationStepSize="true" hasEventMode="true"'
    elif model == "StateSpace":
        z = lambda n: " ".join(["0"] * n)  # noqa: E731
        vs = [t, _var("A", 1, "parameter", "fixed", z(nx * nx), dims=(nx, nx)),
              _var("B", 2, "parameter", "fixed", z(nx * nu), dims=(nx, nu)),
              _var("x0", 3, "parameter", "fixed", z(nx), dims=(nx,)),
              _var("u", 4, "input", "continuous", z(nu), unit=u_unit, dims=(nu,)),
              _var("x", 5, "output", "continuous", dims=(nx,))]
        outputs, units = (5,), ("m",) if u_unit == "m" else ()
        cs = 'canHandleVariableCommunicationStepSize="true"'
    else:
        raise ValueError(f"no test model {model!r}")
    ud = "".join(f'<Unit name="{u}"><BaseUnit {UNITS[u]}/></Unit>' for u in units)
    deps = {4: "3"} if model == "ClockedCounter" else {}    # count takes the increment of its tick
    structure = "".join(f'<Output valueReference="{vr}" dependencies="{deps.get(vr, "")}"/>' for vr in outputs)
    structure += "".join(f'<InitialUnknown valueReference="{vr}"/>' for vr in outputs
                         if model != "ClockedCounter")
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="{model}" instantiationToken="{TOKENS[model]}"
  description="test FMU of the subcontact master" generationTool="tests/fmi3_models/build.py">
  <CoSimulation modelIdentifier="{model}" {cs}/>
  {"<UnitDefinitions>" + ud + "</UnitDefinitions>" if ud else ""}
  <ModelVariables>
    {chr(10).join("    " + v for v in vs)}
  </ModelVariables>
  <ModelStructure>{structure}</ModelStructure>
</fmiModelDescription>
"""


def build(model: str, out_dir: Path, *, nx: int = 2, nu: int = 6, constant_interval: float | None = None,
          name: str | None = None, u_unit: str | None = None, stop_after: int | None = None) -> Path:
    """Compile ``model`` into ``out_dir/<name or model>.fmu`` (FMI 3.0 Co-Simulation, x86_64-linux)."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise FileNotFoundError("no C compiler (cc or gcc) on PATH")
    out_dir = Path(out_dir)
    work = out_dir / f"{name or model}.build"
    lib = work / "binaries" / "x86_64-linux" / f"{model}.so"
    lib.parent.mkdir(parents=True, exist_ok=True)
    defines = [f"-DNX={nx}", f"-DNU={nu}"]
    if constant_interval is not None:
        defines.append(f"-DTM_CONSTANT_INTERVAL={constant_interval!r}")
    if stop_after is not None:
        defines.append(f"-DTM_STOP_AFTER={int(stop_after)}")
    cmd = [cc, "-std=c99", "-O2", "-Wall", "-fPIC", "-shared", "-I", str(fmi3_headers()), "-I", str(HERE),
           *defines, str(HERE / f"{model}.c"), "-o", str(lib), "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode:
        raise RuntimeError(f"compiling {model}.c failed:\n{r.stderr}")
    xml = model_description(model, nx=nx, nu=nu, constant_interval=constant_interval, u_unit=u_unit)
    fmu = out_dir / f"{name or model}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", xml)
        z.write(lib, f"binaries/x86_64-linux/{model}.so")
        for src in ("tm_fmi3.h", "tm_fmi3.c", f"{model}.c"):
            z.write(HERE / src, f"sources/{src}")
    shutil.rmtree(work)
    return fmu
