"""The FMU READMEs' variable tables list exactly the FMUs' variables, with the same causality and unit."""

import re
from pathlib import Path

import pytest

from subcontact.build import variables_of

ROOT = Path(__file__).resolve().parent.parent


def _tables(path: Path):
    text = path.read_text()
    tables = {}
    for block in re.split(r"^### ", text, flags=re.M)[1:]:
        model = block.split("\n", 1)[0].strip()
        rows = re.findall(r"^\| `([^`]+)` \| (\w+) \| (\w+) \| ([^|]+) \|", block, flags=re.M)
        if rows:
            tables[model] = [(n, c, var, u.strip()) for n, c, var, u in rows]
    return tables


@pytest.mark.parametrize("readme, model", [("plant_fmu/README.md", "SubmarinePlant"),
                                           ("controller_fmu/README.md", "SlidingPDController"),
                                           ("controller_fmu/README.md", "PDController"),
                                           ("controller_fmu/README.md", "ApproachPushController"),
                                           ("controller_fmu/README.md", "ReferenceGenerator"),
                                           ("thrusters_fmu/README.md", "Thrusters"),
                                           ("sensors_fmu/README.md", "Sensors")])
def test_readme_variable_table_matches_the_fmu(readme, model):
    rows = _tables(ROOT / readme)[model]
    expected = [(v.name, v.causality, v.unit) for v in variables_of(model)]
    assert [(n, c, u) for n, c, _, u in rows] == expected
    for n, c, var, _ in rows:
        assert var == ("fixed" if c == "parameter" else var)
