"""Plans for the native C host (tests/native/host.c): a scenario run as plain numbers.

The plan is derived here from the run's instances, connections and recorded signals (the same data the
master gets) by the master's documented Gauss-Seidel / Jacobi rules (cosim/master.py's module docstring),
written independently of the master's code: which getReal / setReal calls happen at each communication
point, in which order, with which value references.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: an invalid value of one parameter per model (the misuse mode's exitInitializationMode case)
BAD_PARAMETER = {"SubmarinePlant": ("vehicle.mass", -1.0), "SlidingPDController": ("beta", -1.0),
                 "PDController": ("k_p", -1.0), "ReferenceGenerator": ("ref.x.kind", 9)}


def compile_host(out_dir: Path) -> Path:
    """Compile host.c with the system C compiler (cc); returns the executable."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise RuntimeError("no C compiler (cc) on PATH")
    exe = Path(out_dir) / "host"
    subprocess.run([cc, "-O2", "-std=gnu11", "-Wall", "-o", str(exe), str(HERE / "host.c"), "-ldl",
                    "-lpthread", "-lm"], check=True, capture_output=True, text=True)
    return exe


def write_plan(path: Path, instances, connections, record, t0: float, h: float, n_steps: int,
               unzip_root: Path, algorithm: str = "gauss-seidel") -> list[str]:
    """Write the plan file; returns the recorded column names (after "time")."""
    from fmpy import extract, read_model_description

    units, md_of, dirs = [], {}, {}
    for inst in instances:
        fmu = str(Path(inst.fmu).resolve())
        if fmu not in dirs:
            dirs[fmu] = Path(extract(fmu, unzipdir=str(Path(unzip_root) / Path(fmu).stem)))
            md_of[fmu] = read_model_description(fmu)
        units.append((inst, md_of[fmu], dirs[fmu]))
    index = {inst.name: j for j, (inst, _, _) in enumerate(units)}
    var = [{v.name: v for v in md.modelVariables} for _, md, _ in units]
    reads: list[list[int]] = [[] for _ in units]

    def want(j: int, name: str) -> int:
        vr = var[j][name].valueReference
        if vr not in reads[j]:
            reads[j].append(vr)
        return reads[j].index(vr)

    writes: list[list[tuple[int, int, int]]] = [[] for _ in units]
    for c in connections:
        si, _, sv = c.src.partition(".")
        di, _, dv = c.dst.partition(".")
        writes[index[di]].append((var[index[di]][dv].valueReference, index[si], want(index[si], sv)))
    rec = []
    for _, ref in record:
        inst, _, name = ref.partition(".")
        rec.append((index[inst], want(index[inst], name)))
    # the call sequence of one communication point
    if algorithm == "jacobi":
        seq = [f"r{j}" for j in range(len(units)) if reads[j]] + [f"w{j}" for j in range(len(units)) if writes[j]]
    else:
        seq = gauss_seidel_sequence([{s for _, s, _ in w} for w in writes], [bool(r) for r in reads])
    lines = []
    for j, (inst, md, ud) in enumerate(units):
        model = md.coSimulation.modelIdentifier
        so = ud / "binaries" / "linux64" / f"{model}.so"
        lines.append(f"instance {so} {(ud / 'resources').as_uri()} {md.guid} {inst.name} {len(md.modelVariables)}")
        for name, value in inst.start_values.items():
            v = var[j][name]
            kind = "I" if v.type == "Integer" else "R"
            lines.append(f"start {j} {kind} {v.valueReference} {float(value)!r}")
        if model in BAD_PARAMETER:
            name, value = BAD_PARAMETER[model]
            v = var[j][name]
            lines.append(f"badparam {j} {'I' if v.type == 'Integer' else 'R'} {v.valueReference} {float(value)!r}")
    for j, (inst, _, _) in enumerate(units):
        if getattr(inst, "step_multiple", 1) != 1:      # multi-rate: due at k a multiple of it, doStep(t_k, m h)
            lines.append(f"mult {j} {int(inst.step_multiple)}")
    lines.append(f"time {t0!r} {h!r} {n_steps}")
    for j in range(len(units)):
        lines.append(f"reads {j} {len(reads[j])} " + " ".join(map(str, reads[j])))
        if writes[j]:
            lines.append(f"write {j} {len(writes[j])} " + " ".join(f"{vr} {s} {i}" for vr, s, i in writes[j]))
    lines.append(f"seq {len(seq)} " + " ".join(seq))
    lines.append(f"record {len(rec)} " + " ".join(f"{j} {i}" for j, i in rec))
    Path(path).write_text("\n".join(lines) + "\n")
    return [col for col, _ in record]


def gauss_seidel_sequence(sources: list[set[int]], reads: list[bool]) -> list[str]:
    """The calls of one Gauss-Seidel communication point over units 0..n-1 in order ("r<j>": read unit j's
    outputs, "w<j>": set unit j's inputs): before unit j's inputs are set, the outputs of each unit it takes
    them from (``sources[j]``) are read once, in unit order; a unit's own outputs are read after its inputs
    are set (``reads[j]``: whether anything of unit j is read at all)."""
    seq, done = [], set()
    for j in range(len(sources)):
        for src in sorted(sources[j]):
            if src not in done:
                done.add(src)
                if reads[src]:
                    seq.append(f"r{src}")
        if sources[j]:
            seq.append(f"w{j}")
        if j not in done:
            done.add(j)
            if reads[j]:
                seq.append(f"r{j}")
    return seq


def paper_plan(scenario: Path, run_name: str | None, fmu_dir: Path, path: Path, stop: float, unzip_root: Path):
    """A plan for one run of a scenario file up to ``stop``; returns (scenario, run, instances, connections,
    record, n_steps)."""
    from subcontact.runner import closed_loop
    from subcontact.scenario import load_scenario
    from subcontact.timegrid import whole_steps

    scen = load_scenario(scenario)
    run = next(r for r in scen.runs if run_name in (None, r.name))
    instances, con, record = closed_loop(scen, run, Path(fmu_dir))
    n = whole_steps(scen.start, stop, scen.step)
    write_plan(path, instances, con, record, scen.start, scen.step, n, unzip_root, scen.algorithm)
    return scen, run, instances, con, record, n


# -- the standalone layer's own test model (tests/native/dahlquist.c) ------------------------------------

def dahlquist_variables():
    from subcontact.fmu_glue.specs import Var
    return [Var("u", "input", "1", 0.0, "input"), Var("x", "output", "1", 1.0, "state"),
            Var("y", "output", "1/s", 0.0, "x' = u - k x", depends_on=("u",)),
            Var("k", "parameter", "1/s", 1.0, "decay rate", min=0.0), Var("x0", "parameter", "1", 1.0, "initial x")]


def dahlquist_fmu(out_dir: Path, platforms=("linux64",)) -> Path:
    """The Dahlquist test model as a standalone FMU (the builder's code path, with a minimal skeleton XML
    in pythonfmu's form for the builder's post-processing)."""
    import uuid
    from xml.etree import ElementTree as ET

    from lxml import etree

    from subcontact.build import FmuDef, postprocess_model_description, write_standalone_fmu
    variables = dahlquist_variables()
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "subcontact/tests/Dahlquist")) + "}"
    root = ET.Element("fmiModelDescription", fmiVersion="2.0", modelName="Dahlquist", guid=guid)
    ET.SubElement(root, "CoSimulation", modelIdentifier="Dahlquist")
    mv = ET.SubElement(root, "ModelVariables")
    for i, v in enumerate(variables):
        sv = ET.SubElement(mv, "ScalarVariable", name=v.name, valueReference=str(i), description=v.description,
                           causality=v.causality, variability="fixed" if v.causality == "parameter" else "continuous")
        ET.SubElement(sv, "Real", **({} if v.causality == "output" else {"start": repr(v.start)}))
    ET.SubElement(root, "ModelStructure")
    fmu = FmuDef("Dahlquist", "tests/native/dahlquist.py", stop_time=1.0, step_size=1e-3)

    def md(c_files):
        x = etree.fromstring(postprocess_model_description(ET.tostring(root), variables, fmu, "tests"),
                             etree.XMLParser(remove_blank_text=True))
        x.set("guid", guid)
        cs = x.find("CoSimulation")
        cs.set("needsExecutionTool", "false")
        sf = etree.SubElement(cs, "SourceFiles")
        for n in c_files:
            etree.SubElement(sf, "File", name=n)
        return etree.tostring(x, pretty_print=True, xml_declaration=True, encoding="UTF-8")
    return write_standalone_fmu("Dahlquist", guid, variables, HERE / "dahlquist.c", md, Path(out_dir), platforms)
