"""FMI 3.0 co-simulation builds of Python FMUs: our models (``subcontact build --python --fmi 3``, default
build/fmus-python3) and a user's pythonfmu script (``subcontact build-fmu SCRIPT --fmi 3``).

The Python side is the FMI 2.0 build's, unchanged: pythonfmu's slave object with scalar variables on value
references (our glue, or the user's class). What differs is the FMI layer and the modelDescription:

- the binary ``binaries/x86_64-linux/<model>.so`` is our FMI 3.0 layer for Python slaves (subcontact.fmi2c,
  fmi3c_entry.c: the same interpreter start, slave calls and FMU-state store as the FMI 2.0 layer);
- modelDescription.xml is FMI 3.0 from the same mapping as the standalone FMI 3 FMUs (build_fmi3.fmi3_table:
  a group ``base.elem`` on contiguous value references is one fmi3Float64 array ``base``; Integer is Int32,
  Boolean and String keep their names) and the same writer (build_fmi3.model_description3);
- ``resources/subcontact_fmi3.txt`` gives the layer that mapping (each FMI 3 variable: its value reference,
  type, causality, variability, the slave's first value reference, size, clock) and the sample clock's
  interval parameter; ``resources/subcontact_fmi2c.txt`` names the slave's module and class and the build's
  Python as for FMI 2.0, with the instantiation token.

Our three controllers get the standalone controllers' input clock ``sample`` (interval: their parameter
``expected_step``); the other models and every user FMU are unclocked (fmi3DoStep steps the slave as
fmi2DoStep does). A user's slave keeps its own variability (a tunable parameter stays tunable). The Thrusters'
arrays ``f`` and ``f_cmd`` are sized by the structural parameter ``n_slots``, as in the standalone build.
"""

from __future__ import annotations

import tempfile
import uuid
import zipfile
from pathlib import Path

from . import __version__
from .build import FMUS, BuildError, FmuDef, build_fmu, shell_class, source_digest, zip_fmu
from .build_fmi3 import CLOCKED_MODELS, Md3Options, Table3, fmi3_table, model_description3

__all__ = ["PYTHON3_DEFAULT_OUT", "view_text", "python3_guid", "to_fmi3", "build_python3", "build_all_python3",
           "PLATFORM3"]

PYTHON3_DEFAULT_OUT = "build/fmus-python3"   # beside build/fmus-python, as assembly.fmi3_dir finds it
#: the one platform of a Python FMI 3 build (the layer is compiled here, for this machine)
PLATFORM3 = "x86_64-linux"

_KIND = {"Float64": "R", "Int32": "I", "Boolean": "B", "String": "S", "time": "T", "Clock": "C", "UInt64": "U"}
_CAUSALITY = {"input": "i", "output": "o", "parameter": "p"}
_VARIABILITY = {"fixed": "f", "tunable": "t", "continuous": "c", "discrete": "d"}


def view_text(table: Table3) -> str:
    """resources/subcontact_fmi3.txt: the FMI 3 variables onto the slave's value references (fmi3c_entry.c
    reads it): "var <vr> <kind> <causality> <variability> <first> <n> <clock> <name>" per variable,
    "clock <vr> <interval parameter's value reference> <shift>" per clock."""
    lines = []
    for v in table.vars:
        var = getattr(v.elems[0], "variability", None) if v.elems else None
        if v.causality == "parameter" and var != "tunable":
            var = "fixed"
        n = v.start if v.kind == "UInt64" else v.n
        if "\n" in v.name or "\r" in v.name:
            raise BuildError(f"variable name {v.name!r} contains a line break")
        lines.append(f"var {v.vr} {_KIND[v.kind]} {_CAUSALITY.get(v.causality, '-')} "
                     f"{_VARIABILITY.get(var or '', '-')} {v.first} {n} {v.clock} {v.name}")
    lines += [f"clock {c.vr} {c.interval_param} {c.shift!r}" for c in table.clocks]
    return "\n".join(lines) + "\n"


def python3_guid(model: str, digest: str) -> str:
    """The instantiationToken of the Python FMI 3 build of ``model`` from sources (or script) ``digest``."""
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"subcontact/{model}/{digest}/python-fmi3")) + "}"


def _slave_module(z: zipfile.ZipFile) -> str:
    names = set(z.namelist())
    if "resources/subcontact_fmi2c.txt" in names:
        for line in z.read("resources/subcontact_fmi2c.txt").decode().splitlines():
            if line.startswith("module="):
                return line[len("module="):]
    if "resources/slavemodule.txt" in names:
        return z.read("resources/slavemodule.txt").decode().strip()
    raise BuildError("the FMI 2.0 build names no slave module (no resources/slavemodule.txt)")


def to_fmi3(fmi2_fmu: Path, target: Path, table: Table3, md3: bytes, model: str, guid: str) -> Path:
    """Write ``target``: the Python FMU ``fmi2_fmu`` (its resources: the slave, pythonfmu, our package copy) with
    the FMI 3.0 modelDescription ``md3`` and our FMI 3.0 layer as its binary."""
    from .fmi2c import LayerError, compile_layer3, config_text
    try:
        lib = compile_layer3()
    except LayerError as exc:
        raise BuildError(f"{model}: the FMI 3.0 layer for Python slaves could not be compiled: {exc}") from None
    files: dict[str, bytes] = {}
    with zipfile.ZipFile(fmi2_fmu) as z:
        module = _slave_module(z)
        for name in z.namelist():
            if name == "modelDescription.xml" or name.startswith("binaries/") or name.endswith("/"):
                continue
            if name in ("resources/subcontact_fmi2c.txt", "resources/subcontact_fmi3.txt"):
                continue
            files[name] = z.read(name)
    files["modelDescription.xml"] = md3
    files[f"binaries/{PLATFORM3}/{model}.so"] = lib.read_bytes()
    files["resources/subcontact_fmi2c.txt"] = config_text(module, model, guid).encode()
    files["resources/subcontact_fmi3.txt"] = view_text(table).encode()
    target = Path(target)
    part = target.with_name(f".{target.name}.part")
    zip_fmu(part, files)
    part.replace(target)
    return target


def build_python3(fmu: FmuDef, out_dir: Path, digest: str | None = None) -> Path:
    """The FMI 3.0 Python FMU of one of our models into ``out_dir/<Model>.fmu``."""
    digest = digest or source_digest()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    # one clock per FMU at most (the sampled controllers'): the Sensors' groups sample on their own grid, as in
    # the FMI 2.0 build, instead of the standalone FMI 3.0 Sensors' clock per group
    table = fmi3_table(fmu.model, shell_class(fmu).variables(), group_clocks=False)
    if len(table.clocks) > 1 or (table.clocks and fmu.model not in CLOCKED_MODELS):
        raise BuildError(f"{fmu.model}: its FMI 3 table has the clocks {[c.name for c in table.clocks]}; the FMI 3 "
                         f"layer for Python slaves has one clock only, the sample clock of a sampled controller "
                         f"(whose activation is the slave's do_step over the clock's interval)")
    guid = python3_guid(fmu.model, digest)
    opts = Md3Options(generation=f"subcontact {__version__} (pythonfmu 0.7.0 slave; subcontact FMI 3.0 layer for "
                                 f"Python; binaries: {PLATFORM3})")
    md = model_description3(fmu, table, guid, digest, (PLATFORM3,), opts)
    with tempfile.TemporaryDirectory(prefix=f"subcontact-python3-{fmu.model}-") as tmp:
        fmi2 = build_fmu(fmu, Path(tmp), digest)
        return to_fmi3(fmi2, out_dir / f"{fmu.model}.fmu", table, md, fmu.model, guid)


def build_all_python3(out_dir: Path | str = PYTHON3_DEFAULT_OUT, models=None) -> dict[str, Path]:
    """FMI 3.0 Python FMUs of our models (all, or ``models``) into ``out_dir``."""
    digest = source_digest()
    unknown = set(models or ()) - {d.model for d in FMUS}
    if unknown:
        raise BuildError(f"unknown model(s) {sorted(unknown)}")
    return {d.model: build_python3(d, Path(out_dir), digest) for d in FMUS if models is None or d.model in models}
