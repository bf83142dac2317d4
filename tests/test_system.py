"""Systems as data: load-time checks and the Gauss-Seidel order from declared feedthrough.

Each test sketches its system; the components are fake FMUs (tests/fake_fmus.py: a modelDescription
and no binary), because checks and ordering read nothing else, as for a third-party FMU.
"""

from __future__ import annotations

import pytest
from fake_fmus import fake_fmu

from subcontact.cosim.master import Connection, Instance, Master
from subcontact.cosim.system import InvalidSystem, check_system, gauss_seidel_order

N_BASE = {"kg": 1, "m": 1, "s": -2}


def _ctrl(tmp_path, deps=None, name="Ctrl"):
    # Ctrl: inputs y, lam -> output u (u depends on y and lam unless told otherwise)
    return fake_fmu(tmp_path / f"{name}.fmu", name,
                    [("y", "input", "Real", "m", 0.0), ("lam", "input", "Real", "N", 0.0),
                     ("u", "output", "Real", "N", None), ("k", "parameter", "Real", "1", 2.0)],
                    deps=deps if deps is not None else {"u": ["y", "lam"]},
                    units={"m": {"m": 1}, "N": N_BASE, "1": {}})


def _plant(tmp_path, deps=None, name="Plant"):
    # Plant: input u -> outputs y (no feedthrough), lam (feedthrough from u)
    return fake_fmu(tmp_path / f"{name}.fmu", name,
                    [("u", "input", "Real", "N", 0.0), ("y", "output", "Real", "m", None),
                     ("lam", "output", "Real", "N", None)],
                    deps=deps if deps is not None else {"y": [], "lam": ["u"]},
                    units={"m": {"m": 1}, "N": N_BASE})


def _loop(tmp_path, delayed=True, plant_first=False, ctrl_deps=None, plant_deps=None):
    inst = [Instance("controller", _ctrl(tmp_path, ctrl_deps)), Instance("plant", _plant(tmp_path, plant_deps))]
    if plant_first:
        inst.reverse()
    con = [Connection("plant.y", "controller.y"), Connection("plant.lam", "controller.lam", delayed=delayed),
           Connection("controller.u", "plant.u")]
    return inst, con


def _order(inst, con):
    return gauss_seidel_order(inst, con, check_system(inst, con))


def test_order_follows_feedthrough_not_the_list(tmp_path):
    """plant listed first; controller.u feeds plant.u and plant.lam depends on it: controller goes first.
    (plant.y has no feedthrough, so reading it before the plant's input is set is no constraint.)"""
    inst, con = _loop(tmp_path, plant_first=True)
    assert [i.name for i in inst] == ["plant", "controller"]
    assert _order(inst, con) == ["controller", "plant"]


def test_unbroken_loop_is_named_as_a_path(tmp_path):
    """controller.u -> plant.u ~> plant.lam -> controller.lam ~> controller.u, nothing delayed."""
    inst, con = _loop(tmp_path, delayed=False)
    with pytest.raises(InvalidSystem) as ei:
        _order(inst, con)
    msg = str(ei.value)
    assert "algebraic loop controller -> plant -> controller" in msg, msg
    assert "controller.u (depends on controller.lam) -> plant.u" in msg, msg
    assert "plant.lam (depends on plant.u) -> controller.lam" in msg, msg
    assert "delayed = true" in msg


def test_missing_dependencies_means_all_inputs(tmp_path):
    """A plant that declares no dependencies on y (FMI 2.0: depends on every input) closes a second loop
    through y even with lam delayed; declaring y = "" (no feedthrough) opens it."""
    inst, con = _loop(tmp_path, plant_deps={"y": None, "lam": ["u"]})
    with pytest.raises(InvalidSystem, match=r"plant\.y \(depends on plant\.u\) -> controller\.y"):
        _order(inst, con)
    inst, con = _loop(tmp_path / "..", plant_deps={"y": [], "lam": ["u"]})
    assert _order(inst, con) == ["controller", "plant"]


def test_ties_keep_the_listed_order(tmp_path):
    """Two independent sources a, b (no inputs) and a sink: order a, b, sink as listed, then b, a."""
    src = [("y", "output", "Real", None, None)]
    a = fake_fmu(tmp_path / "A.fmu", "A", src)
    b = fake_fmu(tmp_path / "B.fmu", "B", src)
    s = fake_fmu(tmp_path / "S.fmu", "S", [("u1", "input", "Real", None, 0.0), ("u2", "input", "Real", None, 0.0)])
    con = [Connection("a.y", "sink.u1"), Connection("b.y", "sink.u2")]
    assert _order([Instance("a", a), Instance("b", b), Instance("sink", s)], con) == ["a", "b", "sink"]
    assert _order([Instance("sink", s), Instance("b", b), Instance("a", a)], con) == ["sink", "b", "a"]


def test_every_connection_problem_is_reported_at_once(tmp_path):
    """Missing variable, wrong causality, type mismatch, unit mismatch, two sources, bad parameter."""
    c = _ctrl(tmp_path)
    p = fake_fmu(tmp_path / "P2.fmu", "P2",
                 [("u", "input", "Real", "kN", 0.0), ("y", "output", "Real", "m", None),
                  ("mode", "output", "Integer", None, None), ("lam", "output", "Real", "N", None)],
                 units={"kN": {"kg": 1, "m": 1, "s": -2, "factor": 1000}, "N": N_BASE, "m": {"m": 1}})
    inst = [Instance("controller", c, {"k": 3.0, "nope": 1.0, "u": 1.0}), Instance("plant", p)]
    con = [Connection("plant.yy", "controller.y"),            # missing variable
           Connection("plant.y", "plant.lam"),                # target is an output
           Connection("plant.mode", "controller.lam"),        # Integer -> Real
           Connection("controller.u", "plant.u"),             # N -> kN
           Connection("plant.lam", "controller.lam")]         # second source of controller.lam
    with pytest.raises(InvalidSystem) as ei:
        check_system(inst, con)
    probs = ei.value.problems
    text = "\n".join(probs)
    assert "component 'plant' (P2) has no variable 'yy'" in text, text
    assert "plant.lam is output, expected an input" in text, text
    assert "type mismatch, plant.mode is Integer and controller.lam is Real" in text, text
    assert "unit mismatch: controller.u is in 'N', plant.u in 'kN'" in text, text
    assert "controller.lam already has the source plant.mode" in text, text
    assert "parameter 'nope': Ctrl has no such variable" in text, text
    assert "parameter 'u': is output" in text, text
    assert len(probs) == 8, text     # the 7 above and controller.y left unconnected


def test_same_unit_under_two_names_is_accepted(tmp_path):
    """'N' and 'kg.m/s2' reduce to the same SI base exponents: no unit problem."""
    c = fake_fmu(tmp_path / "C.fmu", "C", [("u", "output", "Real", "N", None)], units={"N": N_BASE})
    p = fake_fmu(tmp_path / "P.fmu", "P", [("f", "input", "Real", "kg.m/s2", 0.0)], units={"kg.m/s2": N_BASE})
    check_system([Instance("c", c), Instance("p", p)], [Connection("c.u", "p.f")])


def test_unconnected_inputs_are_listed_with_their_start_values(tmp_path):
    c = _ctrl(tmp_path)
    inst = [Instance("controller", c)]
    with pytest.raises(InvalidSystem) as ei:
        check_system(inst, [])
    msg = str(ei.value)
    assert "controller.y (start value 0.0)" in msg and "controller.lam (start value 0.0)" in msg, msg
    assert "system.unconnected" in msg
    # allowed by name, or given a value
    check_system(inst, [], allow_unconnected=["controller.y", "controller.lam"])
    check_system([Instance("controller", c, {"y": 1.0, "lam": 2.0})], [])


def test_master_checks_before_loading(tmp_path):
    """The master raises InvalidSystem before it loads anything (these FMUs have no binary at all)."""
    inst, con = _loop(tmp_path, delayed=False)
    with pytest.raises(InvalidSystem, match="algebraic loop"):
        Master(inst, con, [("u", "controller.u")]).run(0.0, 1e-3, 1e-4)
    # Jacobi has a delay on every connection: no loop, the check passes and loading then fails
    from subcontact.cosim.master import MasterError
    with pytest.raises(MasterError, match="cannot load"):
        Master(inst, con, [("u", "controller.u")], algorithm="jacobi").run(0.0, 1e-3, 1e-4)


def test_cli_reports_every_connection_problem_with_exit_2(tmp_path, capsys):
    """An inline [system] of fake FMUs: unit mismatch, type mismatch, wrong causality, missing variable and
    an unconnected input, all in one line on stderr, exit 2, nothing written."""
    from subcontact import cli
    _ctrl(tmp_path)
    fake_fmu(tmp_path / "P2.fmu", "P2",
             [("u", "input", "Real", "kN", 0.0), ("y", "output", "Real", "m", None),
              ("mode", "output", "Integer", None, None)],
             units={"kN": {"kg": 1, "m": 1, "s": -2, "factor": 1000}, "m": {"m": 1}})
    (tmp_path / "s.toml").write_text("""
[experiment]
stop = 0.01
step = 1e-3

[[system.components]]
name = "controller"
fmu = "Ctrl.fmu"

[[system.components]]
name = "plant"
fmu = "P2.fmu"

[[system.connections]]
from = "controller.u"
to = "plant.u"

[[system.connections]]
from = "plant.mode"
to = "controller.lam"

[[system.connections]]
from = "plant.u"
to = "controller.y"

[[system.connections]]
from = "plant.nope"
to = "controller.y"

[[runs]]
name = "r"
""")
    rc = cli.main(["run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert len(err.strip().splitlines()) == 1, err
    for part in ("run 'r'", "unit mismatch: controller.u is in 'N', plant.u in 'kN'",
                 "type mismatch, plant.mode is Integer and controller.lam is Real",
                 "plant.u is input, expected an output", "component 'plant' (P2) has no variable 'nope'",
                 "controller.y already has the source plant.u"):
        assert part in err, (part, err)
    assert not (tmp_path / "out").exists()
