"""Tiny fake FMUs for system tests: a modelDescription.xml in a zip, no binary (checks and ordering
read only the modelDescription, as for any third-party FMU)."""

from __future__ import annotations

import zipfile
from pathlib import Path


def fake_fmu(path: Path, model: str, variables, deps=None, units=None) -> Path:
    """variables: (name, causality, type, unit, start); deps: {output: [inputs] | None} (None: no
    dependencies attribute = depends on all inputs; outputs not in deps have dependencies=""); units:
    {name: {"kg": 1, ..., "factor": 1000}}."""
    deps = deps or {}
    units = units or {}
    idx = {v[0]: i + 1 for i, v in enumerate(variables)}
    sv = []
    for name, caus, typ, unit, start in variables:
        attrs = f' unit="{unit}"' if unit and typ == "Real" else ""
        if start is not None and caus in ("input", "parameter"):
            attrs += f' start="{start}"'
        var = ' variability="fixed"' if caus == "parameter" else (' variability="discrete"' if typ != "Real" else "")
        init = ' initial="exact"' if caus == "parameter" else ""
        sv.append(f'<ScalarVariable name="{name}" valueReference="{idx[name] - 1}" causality="{caus}"{var}'
                  f'{init}><{typ}{attrs}/></ScalarVariable>')
    outs = []
    for name, caus, *_ in variables:
        if caus != "output":
            continue
        d = deps.get(name, [])
        dep = "" if d is None else f' dependencies="{" ".join(str(idx[x]) for x in d)}"'
        outs.append(f'<Unknown index="{idx[name]}"{dep}/>')
    def base(b):
        return " ".join('%s="%s"' % kv for kv in b.items())

    ud = "".join(f'<Unit name="{n}"><BaseUnit {base(b)}/></Unit>' for n, b in units.items())
    xml = f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{model}" guid="{{00000000-0000-0000-0000-{abs(hash(model)) % 10**12:012d}}}">
<CoSimulation modelIdentifier="{model}"/>
{"<UnitDefinitions>" + ud + "</UnitDefinitions>" if ud else ""}
<ModelVariables>{"".join(sv)}</ModelVariables>
<ModelStructure>{"<Outputs>" + "".join(outs) + "</Outputs>" if outs else ""}</ModelStructure>
</fmiModelDescription>"""
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", xml)
    return path
