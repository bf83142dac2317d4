"""What the FMI 3 tests (tests/test_fmi3_*.py) share: the builds (FMI 3 and, for comparison, FMI 2 standalone,
Linux binaries only) and the plan of the native FMI 3 host (tests/native/host3.c).

The FMI 3 plan is written here from the run's instances, connections and recorded signals (the same data the
master and tests/native/plan.py get), element by element onto the FMI 3 arrays read from each FMU's
modelDescription.xml: which variables are read and set at each communication point, in the Gauss-Seidel order
of tests/native/plan.py, each clocked FMU's clocks and the clock of each variable it is set, and the step
multiple of an unclocked FMU stepped less often than the base step.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

from lxml import etree

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
NATIVE = HERE / "native"
sys.path.insert(0, str(NATIVE))
from plan import gauss_seidel_sequence  # noqa: E402  (tests/native/plan.py: the FMI 2 host's plan)


def build_fmi2_standalone(out: Path, models) -> dict[str, Path]:
    from subcontact.build import FMUS, build_standalone, source_digest
    digest = source_digest()
    return {d.model: build_standalone(d, out, digest, platforms=("linux64",)) for d in FMUS if d.model in models}


def build_fmi3(out: Path, models) -> dict[str, Path]:
    from subcontact.build_fmi3 import build_all3
    return build_all3(out, models=models, platforms=("x86_64-linux",))


def compile_host3(out_dir: Path) -> Path:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise RuntimeError("no C compiler (cc) on PATH")
    exe = Path(out_dir) / "host3"
    subprocess.run([cc, "-O2", "-std=gnu11", "-Wall", "-o", str(exe), str(NATIVE / "host3.c"), "-ldl", "-lm"],
                   check=True, capture_output=True, text=True)
    return exe


class Md3:
    """The FMI 3 variables of an FMU (modelDescription.xml): name -> (vr, type, size, clocks), and the
    FMI 2 element names (base.elem) of each array, in order, from the FMI 2 table (specs)."""

    def __init__(self, fmu: Path):
        with zipfile.ZipFile(fmu) as z:
            self.root = etree.fromstring(z.read("modelDescription.xml"))
        self.token = self.root.get("instantiationToken")
        self.model = self.root.find("CoSimulation").get("modelIdentifier")
        self.vars = {}
        for el in self.root.find("ModelVariables"):
            dims = el.findall("Dimension")
            self.vars[el.get("name")] = {"vr": int(el.get("valueReference")), "type": el.tag,
                                         "clocks": el.get("clocks"), "causality": el.get("causality"),
                                         "dims": dims, "el": el}
        self.clocks = [v for v in self.vars.values() if v["type"] == "Clock"]
        from subcontact.build import variables_of
        from subcontact.build_fmi3 import fmi3_table
        table = fmi3_table(self.model, variables_of(self.model))
        self.elem = {}   # FMI 2 element name -> (FMI 3 name, index)
        for v in table.vars:
            for k, e in enumerate(v.elems):
                self.elem[e.name] = (v.name, k)
        self.size = {v.name: v.n for v in table.vars}
        self.table = table


def write_plan3(path: Path, instances, connections, record, t0: float, h: float, n_steps: int,
                unzip_root: Path) -> None:
    """The FMI 3 plan of a run (Gauss-Seidel, as tests/native/plan.py's)."""
    units = []
    for inst in instances:
        fmu = Path(inst.fmu).resolve()
        ud = Path(unzip_root) / inst.name
        with zipfile.ZipFile(fmu) as z:
            z.extractall(ud)
        units.append((inst, Md3(fmu), ud))
    index = {inst.name: j for j, (inst, _, _) in enumerate(units)}
    reads: list[list[str]] = [[] for _ in units]          # FMI 3 variable names read, per unit

    def offset(j: int, name: str) -> int:
        md = units[j][1]
        var, k = md.elem[name]
        if var not in reads[j]:
            reads[j].append(var)
        o = 0
        for r in reads[j]:
            if r == var:
                return o + k
            o += md.size[r]
        raise AssertionError

    writes: list[dict[str, list]] = [{} for _ in units]   # dst FMI 3 variable -> [(src unit, elem name)] * n
    for c in connections:
        si, _, sv = c.src.partition(".")
        di, _, dv = c.dst.partition(".")
        md = units[index[di]][1]
        var, k = md.elem[dv]
        slot = writes[index[di]].setdefault(var, [None] * md.size[var])
        slot[k] = (index[si], sv)
    for j, w in enumerate(writes):
        for var, slot in w.items():
            assert None not in slot, f"{units[j][0].name}.{var}: only some elements connected"
    # resolve the source offsets only after every read is known (offsets depend on the read order)
    for w in writes:
        for slot in w.values():
            for s, name in slot:
                offset(s, name)
    rec = [(index[ref.partition(".")[0]], ref.partition(".")[2]) for _, ref in record]
    for j, name in rec:
        offset(j, name)
    seq = gauss_seidel_sequence([{s for slot in w.values() for s, _ in slot} for w in writes],
                                [bool(r) for r in reads])
    lines = []
    for j, (inst, md, ud) in enumerate(units):
        so = ud / "binaries" / "x86_64-linux" / f"{md.model}.so"
        clock = md.clocks[0]["vr"] if md.clocks else md.vars["time"]["vr"]
        arr_in = next((v for v in md.table.vars if v.causality == "input" and v.n >= 2),
                      next((v for v in md.table.vars if v.causality == "input" and v.kind == "Float64"), None))
        bad = arr_in or next(v for v in md.table.vars if v.kind == "Float64" and v.causality == "parameter")
        lines.append(f"instance {so} {ud / 'resources'} {md.token} {inst.name} {int(bool(md.clocks))} {clock} "
                     f"{bad.vr} {bad.n}")
        # start values: whole FMI 3 variables, the unset elements at their table start values
        starts: dict[str, list] = {}
        for name, value in inst.start_values.items():
            var, k = md.elem[name]
            if var not in starts:
                starts[var] = [e.start for e in md.table.by_name(var).elems]
            starts[var][k] = float(value)
        for var, vals in starts.items():
            v = md.table.by_name(var)
            kind = "I" if v.kind == "Int32" else "R"
            lines.append(f"start {j} {kind} {v.vr} {len(vals)} " + " ".join(repr(float(x)) for x in vals))
        if len(md.clocks) > 1:          # the Sensors: a clock per group
            lines.append(f"clocks {j} {len(md.clocks)} " + " ".join(str(c["vr"]) for c in md.clocks))
        if getattr(inst, "step_multiple", 1) != 1:   # an unclocked FMU stepped every m base steps
            lines.append(f"mult {j} {int(inst.step_multiple)}")
    lines.append(f"time {t0!r} {h!r} {n_steps}")
    for j, (_, md, _) in enumerate(units):
        lines.append(f"reads {j} {len(reads[j])} " + " ".join(f"{md.vars[r]['vr']} {md.size[r]}" for r in reads[j]))
        if writes[j]:
            md = units[j][1]
            parts = []
            for var, slot in writes[j].items():
                parts.append(f"{md.vars[var]['vr']} {len(slot)} " + " ".join(f"{s} {offset(s, n)}" for s, n in slot))
            lines.append(f"write {j} {len(writes[j])} " + " ".join(parts))
            clock_index = {str(c["vr"]): k for k, c in enumerate(md.clocks)}
            lines.append(f"wclocks {j} {len(writes[j])} "
                         + " ".join(str(clock_index.get(md.vars[var]["clocks"] or "", -1)) for var in writes[j]))
    lines.append(f"seq {len(seq)} " + " ".join(seq))
    lines.append(f"record {len(rec)} " + " ".join(f"{j} {offset(j, n)}" for j, n in rec))
    Path(path).write_text("\n".join(lines) + "\n")


_CONNECTIONS = (("reference.q_d", "controller.q_d"), ("reference.q_dot_d", "controller.q_dot_d"),
                ("reference.lambda_d", "controller.lambda_d"), ("plant.q", "controller.q"),
                ("plant.v", "controller.v"), ("plant.lambda", "controller.lambda"), ("controller.u", "plant.u"))


def paper_system(ref: int = 2, ctrl: int = 2, plant: int = 2, step: str | None = None) -> str:
    """The paper loop as a scenario's [system] (reference, controller, plant; the plant's lambda into the
    controller delayed, the loop's tear), each component in FMI ``ref``, ``ctrl``, ``plant`` (2 or 3), the
    reference and the controller at their own ``step`` if given (its TOML text, e.g. "1e-4")."""
    lines = []
    for name, role, fmu, fmi, own in (("reference", "reference", "ReferenceGenerator", ref, step),
                                      ("controller", "controller", "SlidingPDController", ctrl, step),
                                      ("plant", "plant", "SubmarinePlant", plant, None)):
        lines += ["[[system.components]]", f'name = "{name}"', f'role = "{role}"', f'fmu = "{fmu}"']
        lines += [f"step = {own}"] if own is not None else []
        lines += ["fmi = 3"] if fmi == 3 else []
    for src, dst in _CONNECTIONS:
        lines += ["[[system.connections]]", f'from = "{src}"', f'to = "{dst}"']
        lines += ["delayed = true"] if src == "plant.lambda" else []
    return "\n" + "\n".join(lines) + "\n"


def misuse_refusals(stdout: str, n_fmus: int = 3) -> list[list[str]]:
    """The refused calls of a ``host3 misuse`` run (one row per call: FMU, case, status, error lines, last
    error), checked for what every FMI 3.0 FMU of ours must do: each of the ``n_fmus`` FMUs ends "alive" (a
    fresh instance still initializes and steps), at least 20 refused calls each, every one fmi3Error with
    exactly one error line."""
    rows = [ln.split("\t") for ln in stdout.splitlines()]
    names = {row[0] for row in rows}
    assert len(names) == n_fmus, names
    for name in names:
        assert [row[1] for row in rows if row[0] == name][-1] == "alive", name
    bad = [row for row in rows if row[1] != "alive" and not row[1].startswith("ok:")]
    assert len(bad) >= n_fmus * 20
    for fmu, case, status, n_err, last in bad:
        assert (status, n_err) == ("3", "1"), (fmu, case, status, n_err, last)   # fmi3Error, one error line
    return bad
