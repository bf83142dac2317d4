"""Checks of an FMU file beyond its modelDescription's own consistency: its Linux binary (read, never
loaded, so a damaged one is a message, not a SIGBUS), the identity of our own FMUs (what the shells'
variable tables say the modelDescription must declare), and a probe that loads the binary in a child
process (``subcontact validate``).

* :func:`binary_problems`: the ELF file ``binaries/linux64/<model>.so`` (FMI 3.0:
  ``binaries/x86_64-linux/``) is a complete x86-64 shared object (every loadable segment and the section table
  inside the file: a truncated binary is what the dynamic loader maps past its end) that defines every FMI 2.0
  (3.0) co-simulation function.
* :func:`identity_problems`: model name, model identifier, GUID, and each variable's name, value
  reference, causality, variability, type and unit, and the outputs' dependencies, against the
  variable table of the shell the FMU claims to be built from (a modelDescription edited after the
  build, or one FMU file renamed as another, is refused).
* :func:`probe_fmu`: in a child process, load the binary, read fmi2GetVersion / fmi2GetTypesPlatform
  (FMI 3.0: fmi3GetVersion of binaries/x86_64-linux), instantiate with the modelDescription's GUID (FMI 3.0:
  co-simulation, with event mode when it has clocks) and free the instance. A crash is reported with its signal.

``subcontact validate`` puts these together with the run's own checks (subcontact.validate); this module
imports nothing of the run pipeline, which uses it.
"""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

__all__ = ["FMI2_CS_FUNCTIONS", "FMI3_CS_FUNCTIONS", "binary_problems", "identity_problems", "probe_fmu",
           "expected_variables"]

#: every function an FMI 2.0 co-simulation binary exports (FMI 2.0.x sec. 2.1 and 4.2; fmpy binds them all)
FMI2_CS_FUNCTIONS = (
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
    "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal",
    "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives",
    "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus", "fmi2GetStringStatus")

#: the FMI 3.0 functions a co-simulation binary exports (FMI 3.0 sec. 2.3: every function of the common and
#: the co-simulation interface, supported or not)
FMI3_CS_FUNCTIONS = tuple(f"fmi3{n}" for n in (
    "GetVersion", "SetDebugLogging", "InstantiateCoSimulation", "FreeInstance", "EnterInitializationMode",
    "ExitInitializationMode", "EnterEventMode", "Terminate", "Reset", "GetFloat32", "GetFloat64", "GetInt8",
    "GetUInt8", "GetInt16", "GetUInt16", "GetInt32", "GetUInt32", "GetInt64", "GetUInt64", "GetBoolean",
    "GetString", "GetBinary", "GetClock", "SetFloat32", "SetFloat64", "SetInt8", "SetUInt8", "SetInt16",
    "SetUInt16", "SetInt32", "SetUInt32", "SetInt64", "SetUInt64", "SetBoolean", "SetString", "SetBinary",
    "SetClock", "GetNumberOfVariableDependencies", "GetVariableDependencies", "GetFMUState", "SetFMUState",
    "FreeFMUState", "SerializedFMUStateSize", "SerializeFMUState", "DeserializeFMUState",
    "GetDirectionalDerivative", "GetAdjointDerivative", "EnterConfigurationMode", "ExitConfigurationMode",
    "GetIntervalDecimal", "GetIntervalFraction", "GetShiftDecimal", "GetShiftFraction", "SetIntervalDecimal",
    "SetIntervalFraction", "SetShiftDecimal", "SetShiftFraction", "EvaluateDiscreteStates",
    "UpdateDiscreteStates", "EnterStepMode", "GetOutputDerivatives", "DoStep"))

#: larger than any FMU binary we know of (pythonfmu's is ~1 MB, ours ~0.1 MB)
BINARY_SIZE_LIMIT = 256 << 20

_ET_DYN, _EM_X86_64, _PT_LOAD, _SHT_DYNSYM, _SHN_UNDEF = 3, 62, 1, 11, 0


def elf_problems(data: bytes, functions: tuple = FMI2_CS_FUNCTIONS, fmi: str | None = None) -> list[str]:
    """Problems of an x86-64 ELF shared object given as bytes (empty: complete, defines the co-simulation
    ``functions``: FMI 2.0's, or FMI3_CS_FUNCTIONS; ``fmi``: the version the message names, by default the
    list's)."""
    n = len(data)
    if n < 64 or data[:4] != b"\x7fELF":
        return [f"not an ELF shared object ({n} bytes, starts {data[:4]!r})"]
    if data[4] != 2 or data[5] != 1:
        return [f"not a 64-bit little-endian ELF file (class {data[4]}, data {data[5]}): not a linux64 binary"]
    (e_type, e_machine, _, _, e_phoff, e_shoff, _, _, e_phentsize, e_phnum, e_shentsize, e_shnum,
     _) = struct.unpack_from("<HHIQQQIHHHHHH", data, 16)
    if e_machine != _EM_X86_64:
        return [f"an ELF file for machine {e_machine}, not x86-64"]
    if e_type != _ET_DYN:
        return [f"an ELF file of type {e_type}, not a shared object"]
    if e_phentsize < 56 or e_phoff + e_phnum * e_phentsize > n:
        return [f"truncated or damaged ELF file: its program headers end at byte {e_phoff + e_phnum * e_phentsize}, "
                f"the file has {n}"]
    for k in range(e_phnum):
        p_type, _, p_offset, _, _, p_filesz, _, _ = struct.unpack_from("<IIQQQQQQ", data, e_phoff + k * e_phentsize)
        if p_type == _PT_LOAD and p_offset + p_filesz > n:
            return [f"truncated ELF file: a loadable segment ends at byte {p_offset + p_filesz}, the file has {n} "
                    f"(loading it would crash the host)"]
    if e_shentsize < 64 or e_shnum == 0 or e_shoff + e_shnum * e_shentsize > n:
        return [f"truncated or damaged ELF file: its section table ends at byte {e_shoff + e_shnum * e_shentsize}, "
                f"the file has {n}"]
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, e_shoff + k * e_shentsize) for k in range(e_shnum)]
    defined: set[str] = set()
    for _, sh_type, _, _, off, size, link, _, _, entsize in sections:
        if sh_type != _SHT_DYNSYM:
            continue
        if off + size > n or link >= len(sections) or entsize < 24:
            return ["damaged ELF file: its dynamic symbol table lies outside the file"]
        str_off, str_size = sections[link][4], sections[link][5]
        if str_off + str_size > n:
            return ["damaged ELF file: its dynamic string table lies outside the file"]
        for j in range(size // entsize):
            st_name, st_info, _, st_shndx = struct.unpack_from("<IBBH", data, off + j * entsize)
            if st_shndx == _SHN_UNDEF or (st_info >> 4) == 0 or st_name >= str_size:   # undefined or local
                continue
            end = data.find(b"\0", str_off + st_name, str_off + str_size)
            defined.add(data[str_off + st_name:end if end >= 0 else str_off + str_size].decode("latin-1"))
    missing = [f for f in functions if f not in defined]
    if missing:
        version = fmi or ("3.0" if functions is FMI3_CS_FUNCTIONS else "2.0")
        return [f"the binary does not export {len(missing)} of the {len(functions)} FMI {version} functions "
                f"({', '.join(missing[:4])}{' ...' if len(missing) > 4 else ''})"]
    return []


def binary_problems(fmu_path: Path, z: zipfile.ZipFile | None = None) -> list[str]:
    """Problems of an FMU's Linux binary (``binaries/linux64/<modelIdentifier>.so``; FMI 3.0:
    ``binaries/x86_64-linux/``), read from the archive and never loaded. An FMU without one gets one
    problem saying so."""
    from lxml import etree
    own = z is None
    try:
        if z is None:
            z = zipfile.ZipFile(fmu_path)
        try:
            root = etree.fromstring(z.read("modelDescription.xml"),
                                    parser=etree.XMLParser(resolve_entities=False, no_network=True))
            cs = root.find("CoSimulation")
            model = cs.get("modelIdentifier") if cs is not None else None
            if not model:
                return ["modelDescription.xml declares no CoSimulation modelIdentifier"]
            fmi3 = root.get("fmiVersion", "").startswith("3")
            name = f"binaries/{'x86_64-linux' if fmi3 else 'linux64'}/{model}.so"
            try:
                info = z.getinfo(name)
            except KeyError:
                return [f"{name} is missing"]
            if info.file_size > BINARY_SIZE_LIMIT:
                return [f"{name}: {info.file_size} bytes, larger than any FMU binary (limit {BINARY_SIZE_LIMIT})"]
            data = z.read(info)
        finally:
            if own:
                z.close()
    except (OSError, zipfile.BadZipFile, EOFError, NotImplementedError, ValueError, KeyError,
            etree.XMLSyntaxError) as exc:
        return [f"cannot read the Linux binary from the archive: {exc}"]
    return [f"{name}: {p}" for p in elf_problems(data, FMI3_CS_FUNCTIONS if fmi3 else FMI2_CS_FUNCTIONS)]


def _variability(causality: str, typ: str) -> str:
    if causality == "parameter":
        return "fixed"
    return "discrete" if typ == "Integer" else "continuous"


#: (model, digest) -> [(name, causality, variability, type, unit or None, depends_on)]
_TABLES: dict[tuple[str, str], list] = {}


def expected_variables(model: str, digest: str) -> list[tuple]:
    """The variables our builder writes for ``model`` from the current sources (whose digest is
    ``digest``): (name, causality, variability, type, unit or None, outputs' dependencies) in value
    reference order. Importing the seven shells costs ~0.5 s, so the tables are kept per source digest
    (the digest covers the shells and every module they import) in the cache directory."""
    if (model, digest) in _TABLES:
        return _TABLES[(model, digest)]
    from .accel import cache_dir
    path = cache_dir() / "identity" / f"{digest}.json"
    try:
        stored = json.loads(path.read_text())
        tables = {m: [tuple(v[:5]) + (tuple(v[5]),) for v in rows] for m, rows in stored.items()}
    except (OSError, ValueError, TypeError, IndexError, AttributeError):
        from .build import FMUS, variables_of
        tables = {d.model: [(v.name, v.causality, _variability(v.causality, v.type), v.type,
                             (v.unit or None) if v.type == "Real" else None, tuple(v.depends_on))
                            for v in variables_of(d.model)] for d in FMUS}
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            part = path.with_name(f".{path.name}.{os.getpid()}.part")
            part.write_text(json.dumps(tables))
            part.replace(path)
        except OSError:
            pass                          # no writable cache: computed again in the next process
    for m, rows in tables.items():
        _TABLES[(m, digest)] = rows
    if (model, digest) not in _TABLES:
        raise KeyError(model)
    return _TABLES[(model, digest)]


def identity_problems(root, model: str, digest: str, z: zipfile.ZipFile | None = None) -> list[str]:
    """Where a parsed modelDescription (lxml root) differs from what our builder writes for ``model``
    from sources ``digest`` (the shell's variable table: build.variables_of). With the archive ``z``:
    the shell module and the private package are in resources/, and our FMI layer's
    resources/subcontact_fmi2c.txt (when present) names this class and GUID."""
    out = []
    config = None
    cs_ = root.find("CoSimulation")
    standalone = cs_ is not None and cs_.find("SourceFiles") is not None
    if z is not None and standalone:
        # a standalone FMU (C, no Python): its sources inside, the generated variable table among them
        names = set(z.namelist())
        listed = [f.get("name") for f in cs_.find("SourceFiles")]
        missing = [n for n in listed if f"sources/{n}" not in names]
        if missing or f"{model}_vars.c" not in listed:
            lacking = ", ".join(missing) or model + "_vars.c"
            out.append(f"sources/ lacks {lacking} (a standalone FMU carries its sources)")
    elif z is not None:
        names = set(z.namelist())
        if "resources/subcontact_fmi2c.txt" in names:
            config = z.read("resources/subcontact_fmi2c.txt").decode("utf-8", "replace")
        module = dict(line.partition("=")[::2] for line in (config or "").splitlines()).get("module")
        if not module and "resources/slavemodule.txt" in names:
            module = z.read("resources/slavemodule.txt").decode("utf-8", "replace").strip()
        if not module or f"resources/{module}.py" not in names:
            out.append(f"resources/ lacks the shell module {module or '(none named)'}.py")
        if not any(n.startswith(f"resources/_subcontact_{digest}") and n.endswith("/__init__.py") for n in names):
            out.append(f"resources/ lacks the private package _subcontact_{digest}")
    name, cs = root.get("modelName"), root.find("CoSimulation")
    ident = cs.get("modelIdentifier") if cs is not None else None
    if name != model or ident != model:
        return out + [f"it is the model {name!r} (identifier {ident!r}), not {model}: another FMU under this file name"]
    from .build import expected_guid
    guid = expected_guid(model, digest, standalone)
    if root.get("guid") != guid:
        out.append(f"GUID {root.get('guid')!r}, the build of these sources gives {guid}")
    if config is not None:
        cfg = dict(line.partition("=")[::2] for line in config.splitlines() if "=" in line)
        if cfg.get("class") != model or cfg.get("guid") != guid:
            out.append(f"resources/subcontact_fmi2c.txt names class {cfg.get('class')!r} and GUID {cfg.get('guid')!r}, "
                       f"not {model} {guid}")
    want = expected_variables(model, digest)
    mv = root.find("ModelVariables")
    svs = mv.findall("ScalarVariable") if mv is not None else []
    if len(svs) != len(want):
        out.append(f"{len(svs)} variables, {model} has {len(want)}")
    vr_of = {}
    for i, (sv, (name_, causality, variability, typ_, unit, _)) in enumerate(zip(svs, want)):
        typ = next((c for c in sv if isinstance(c.tag, str)), None)
        got = (sv.get("name"), sv.get("valueReference"), sv.get("causality"), sv.get("variability", "continuous"),
               typ.tag if typ is not None else None, (typ.get("unit") if typ is not None else None) or None)
        exp = (name_, str(i), causality, variability, typ_, unit)
        if got != exp:
            fields = ("name", "valueReference", "causality", "variability", "type", "unit")
            diff = [f"{f} {g!r} (expected {e!r})" for f, g, e in zip(fields, got, exp) if g != e]
            out.append(f"variable {i + 1} ({name_}): {', '.join(diff)}")
            if len(out) >= 3:
                break
        vr_of[str(i + 1)] = name_
    if not out:
        outputs = root.find("ModelStructure/Outputs")
        got_deps = {vr_of.get(u.get("index")): tuple(vr_of.get(d) for d in (u.get("dependencies") or "").split())
                    for u in (outputs if outputs is not None else [])}
        exp_deps = {v[0]: tuple(v[5]) for v in want if v[1] == "output"}
        if got_deps != exp_deps:
            bad = sorted(str(k) for k in set(got_deps) | set(exp_deps) if got_deps.get(k) != exp_deps.get(k))
            out.append(f"ModelStructure/Outputs differ from {model}'s dependencies (at {', '.join(map(str, bad[:3]))})")
    return out


_PROBE = r"""
import ctypes, json, os, shutil, sys, tempfile, zipfile
fmu, model, guid, fmi, clocked = sys.argv[1:6]
out = {"stage": "extract"}
def done():
    sys.stdout.write(json.dumps(out) + "\n"); sys.stdout.flush()
ud = tempfile.mkdtemp(prefix="subcontact-probe-")
try:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(ud)
    out["stage"] = "load"
    sys.stdout.write(json.dumps(out) + "\n"); sys.stdout.flush()
    lib = ctypes.CDLL(os.path.join(ud, "binaries", "x86_64-linux" if fmi == "3" else "linux64", model + ".so"))
    if fmi == "3":
        lib.fmi3GetVersion.restype = ctypes.c_char_p
        out["version"] = lib.fmi3GetVersion().decode("latin-1")
        out["types_platform"] = "default"
    else:
        lib.fmi2GetVersion.restype = ctypes.c_char_p
        lib.fmi2GetTypesPlatform.restype = ctypes.c_char_p
        out["version"] = lib.fmi2GetVersion().decode("latin-1")
        out["types_platform"] = lib.fmi2GetTypesPlatform().decode("latin-1")
    out["stage"] = "instantiate"
    sys.stdout.write(json.dumps(out) + "\n"); sys.stdout.flush()
    if fmi == "3":
        from fmpy.fmi3 import FMU3Slave
        s = FMU3Slave(guid=guid, unzipDirectory=ud, modelIdentifier=model, instanceName="probe")
    else:
        from fmpy.fmi2 import FMU2Slave
        s = FMU2Slave(guid=guid, unzipDirectory=ud, modelIdentifier=model, instanceName="probe")
    try:
        if fmi == "3":
            s.instantiate(loggingOn=True, eventModeUsed=clocked == "1")
        else:
            s.instantiate(loggingOn=True, callbacks=None)
    except Exception as exc:
        out["instantiate"] = str(exc)
    else:
        out["instantiate"] = "ok"
        out["stage"] = "free"
        sys.stdout.write(json.dumps(out) + "\n"); sys.stdout.flush()
        s.freeInstance()
    out["stage"] = "done"
finally:
    done()
    shutil.rmtree(ud, ignore_errors=True)
# every call has returned: leave without the exit handlers, in which pythonfmu's own binaries abort now and then
# (a static freed twice; ../shared/reference/fmi-toolchain-notes.md), so that the verdict does not vary run to run
os._exit(0)
"""


def probe_fmu(fmu_path: Path, timeout: float = 120.0) -> list[str]:
    """Load an FMU's Linux binary in a child process, read its FMI version and types platform,
    instantiate it with its modelDescription's GUID and free it; problems found (empty: it loads and
    instantiates). A crash of the child is a problem naming the signal and the stage. The child leaves with
    _exit once every call has returned: a crash in the exit handlers (pythonfmu's binaries abort there at
    random) is not the FMU's FMI behaviour."""
    from fmpy import read_model_description
    try:
        md = read_model_description(str(fmu_path), validate=False)
    except Exception as exc:  # noqa: BLE001 - fmpy raises bare Exception / ValidationError
        return [f"cannot read modelDescription.xml: {' '.join(str(exc).split())}"]
    model = md.coSimulation.modelIdentifier
    fmi = "3" if str(md.fmiVersion).startswith("3") else "2"
    clocked = "1" if any(v.type == "Clock" for v in md.modelVariables) else "0"
    fn = f"fmi{fmi}Instantiate{'CoSimulation' if fmi == '3' else ''}"
    try:
        r = subprocess.run([sys.executable, "-c", _PROBE, str(fmu_path), model, md.guid, fmi, clocked],
                           capture_output=True,
                           text=True, timeout=timeout, env={**os.environ, "PYTHONFAULTHANDLER": ""})
    except subprocess.TimeoutExpired:
        return [f"loading and instantiating the binary did not finish within {timeout:g} s (probe process killed)"]
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
    try:
        last = json.loads(lines[-1]) if lines else {"stage": "start"}
    except ValueError:
        last = {"stage": "start"}
    stages: dict[object, object] = {"extract": "extracting the archive", "load": "loading the binary",
                                    "instantiate": fn, "free": f"fmi{fmi}FreeInstance", "start": "starting"}
    stage = stages.get(last.get("stage"), last.get("stage"))
    if r.returncode < 0:
        try:
            sig = signal.Signals(-r.returncode).name
        except ValueError:
            sig = f"signal {-r.returncode}"
        return [f"the binary crashed the probe process ({sig}) while {stage}; it would take a host down"]
    problems = []
    if last.get("stage") != "done":
        tail = " ".join(r.stderr.strip().splitlines()[-1:]) or f"exit status {r.returncode}"
        return [f"the probe failed while {stage}: {tail}"]
    if last.get("version") != f"{fmi}.0":
        problems.append(f"fmi{fmi}GetVersion returns {last.get('version')!r}, not '{fmi}.0'")
    if last.get("types_platform") != "default":
        problems.append(f"fmi2GetTypesPlatform returns {last.get('types_platform')!r}, not 'default'")
    if last.get("instantiate") != "ok":
        log = [ln.strip() for ln in r.stdout.splitlines() if ln.strip() and not ln.startswith("{")]
        problems.append(f"{fn} with the modelDescription's GUID {md.guid} failed: {last.get('instantiate')}"
                        + (f" (FMU log: {' | '.join(log[-2:])})" if log else ""))
    return problems
