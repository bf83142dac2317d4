"""docs/interfaces.md lists exactly the role contracts of contracts.py, and our FMUs fit their roles."""

from pathlib import Path

import pytest

from subcontact.contracts import CONTRACTS, check_contract

ROOT = Path(__file__).resolve().parent.parent


def test_docs_tables_equal_the_contracts():
    text = (ROOT / "docs" / "interfaces.md").read_text()
    for role, c in CONTRACTS.items():
        section = text.split(f"\n## {role}\n", 1)[1].split("\n## ", 1)[0]
        rows = [ln for ln in section.splitlines() if ln.startswith("| `")]
        sig = [ln for ln in rows if ln.count("|") == 7]
        expected = [(s.name, s.causality, s.unit, "yes") for s in c.required] + \
                   [(s.name, s.causality, s.unit, "no") for s in c.optional]
        got = [tuple(x.strip().strip("`") for x in ln.split("|")[1:5]) for ln in sig]
        assert got == expected, role


@pytest.mark.parametrize("model, role", [("SubmarinePlant", "plant"), ("SlidingPDController", "controller"),
                                         ("PDController", "controller"), ("ApproachPushController", "controller"),
                                         ("ReferenceGenerator", "reference")])
def test_our_fmus_fit_their_roles(fmus, model, role):  # noqa: F811
    assert check_contract(fmus.path[model], role) == []


def test_a_controller_is_not_a_plant(fmus):  # noqa: F811
    problems = check_contract(fmus.path["SlidingPDController"], "plant")
    assert "u.X: is output, the plant role expects an input" in problems
    assert "lambda: is input, the plant role expects an output" in problems
