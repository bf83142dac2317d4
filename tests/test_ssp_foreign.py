"""An SSP written by another tool (no org.subcontact annotations) runs as the scenario it came from: our FMUs
get their roles from their identity, the paper loop is torn as the scenario's system tears it (by role and
variable) or by --tear, the loop message names the SSP and both ways, and the force-loop bound is the same
rule as on the scenario path."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from subcontact import cli

REPO = Path(__file__).resolve().parent.parent
SETPOINT = REPO / "scenarios" / "paper_setpoint.toml"
SSC = "{http://ssp-standard.org/SSP1/SystemStructureCommon}"


def _run(capsys, *args):
    rc = cli.main([str(a) for a in args])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _strip_annotations(src: Path, dst: Path) -> Path:
    """The archive without any org.subcontact annotation (what another tool writes)."""
    with zipfile.ZipFile(src) as z, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as o:
        for n in z.namelist():
            b = z.read(n)
            if n == "SystemStructure.ssd":
                root = etree.fromstring(b)
                for ann in list(root.iter(f"{SSC}Annotation")):
                    if ann.get("type") == "org.subcontact":
                        anns = ann.getparent()
                        anns.remove(ann)
                        if len(anns) == 0:
                            anns.getparent().remove(anns)
                b = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
                assert b"org.subcontact" not in b
            o.writestr(n, b)
    return dst


def _foreign(tmp_path, fmus):  # noqa: F811
    ssp = tmp_path / "ours.ssp"
    assert _run_quiet(["export-ssp", SETPOINT, ssp, "--fmus", fmus.dir]) == 0
    return _strip_annotations(ssp, tmp_path / "foreign.ssp")


def _run_quiet(args):
    return cli.main([str(a) for a in args])


def _rows(path: Path):
    return np.genfromtxt(path, delimiter=",", names=True)


def _same_samples(a, b):
    """a's samples at b's times (a recorded every step, b decimated) equal b's bit for bit."""
    assert a.dtype.names == b.dtype.names
    ia = np.isin(a["time"], b["time"])
    assert ia.sum() == len(b)
    for name in b.dtype.names:
        assert np.array_equal(a[name][ia], b[name]), name


def test_foreign_ssp_from_our_export_runs_bit_identically_to_the_scenario(tmp_path, fmus, capsys):  # noqa: F811
    ssp = _foreign(tmp_path, fmus)
    common = ["--stop", "0.1", "--quiet", "--fmus", fmus.dir]
    rc, out, err = _run(capsys, "run", ssp, "--out", tmp_path / "a", "--no-figures", *common)
    assert rc == 0, err          # before: "algebraic loop plant -> controller -> plant" under Gauss-Seidel
    rc, _, err = _run(capsys, "run", SETPOINT, "--out", tmp_path / "b", "--no-figures", *common)
    assert rc == 0, err
    a = _rows(next((tmp_path / "a").glob("*.csv")))
    b = _rows(tmp_path / "b" / "sliding_pd.csv")
    _same_samples(a, b)
    summary = json.loads(next(iter([(tmp_path / "a" / "summary.json").read_text()])))
    s = next(iter(summary.values()))
    assert "note" not in s and s["final_error"]["lambda"] == json.loads(
        (tmp_path / "b" / "summary.json").read_text())["sliding_pd"]["final_error"]["lambda"]


@pytest.mark.slow
def test_foreign_ssp_with_figures_lists_the_files_that_exist(tmp_path, fmus, capsys):  # noqa: F811
    ssp = _foreign(tmp_path, fmus)
    rc, out, err = _run(capsys, "run", ssp, "--scenario", SETPOINT, "--out", tmp_path / "a", "--stop", "0.1",
                        "--quiet", "--fmus", fmus.dir)
    assert rc == 0, err
    last = out.strip().splitlines()[-1]
    tail = last.rsplit("metadata.json", 1)[1]
    assert tail.startswith(", figures ") and "*" not in tail, tail
    listed = tail[len(", figures "):].strip(" )").split()
    assert listed and all((tmp_path / "a" / f).is_file() for f in listed), (last, sorted(p.name for p in (tmp_path / "a").iterdir()))


def test_loop_in_a_foreign_ssp_names_the_ssp_and_both_tears(tmp_path, fmus, capsys):  # noqa: F811
    """A scenario whose system tears nothing: the loop stays; the message names the SSP (not the scenario)
    and both ways out; --tear plant.lambda->controller.lambda then runs it bit-identically."""
    ssp = _foreign(tmp_path, fmus)
    loop = (REPO / "fmu_src" / "subcontact" / "systems" / "paper_loop.toml").read_text()
    untorn = (loop.replace("[[components]]", "[[system.components]]").replace("[[connections]]", "[[system.connections]]")
              .replace("delayed = true\n", ""))
    scen = tmp_path / "untorn.toml"
    scen.write_text(SETPOINT.read_text() + "\n" + untorn)
    common = ["--stop", "0.1", "--quiet", "--no-figures", "--fmus", fmus.dir]
    rc, _, err = _run(capsys, "run", ssp, "--scenario", scen, "--out", tmp_path / "x", *common)
    assert rc == 2
    assert f"{ssp}: algebraic loop" in err and str(scen) not in err.split("Roles found")[0], err
    assert "--tear plant.lambda->controller.lambda" in err and "scenario's system tears it" in err, err
    assert "plant: our SubmarinePlant" in err and "controller: our SlidingPDController" in err, err
    rc, _, err = _run(capsys, "run", ssp, "--scenario", scen, "--tear", "plant.lambda->controller.lambda",
                      "--out", tmp_path / "a", *common)
    assert rc == 0, err
    rc, _, err = _run(capsys, "run", SETPOINT, "--out", tmp_path / "b", *common)
    assert rc == 0, err
    assert next((tmp_path / "a").glob("*.csv")).read_bytes() == (tmp_path / "b" / "sliding_pd.csv").read_bytes()
    rc, _, err = _run(capsys, "run", ssp, "--tear", "plant.nope->controller.lambda", "--out", tmp_path / "y", *common)
    assert rc == 2 and "--tear 'plant.nope->controller.lambda': no connection" in err, err


def test_ssp_applies_the_force_loop_bound_as_the_scenario_does(tmp_path, fmus, capsys):  # noqa: F811
    """h = 5 ms breaks the sliding PD's bound (1.5e-4 s): the scenario path refuses it (exit 2); the SSP path
    did run it to 'completed', exit 0. Now both refuse with the same numbers, for our export and a foreign one."""
    ours = tmp_path / "ours.ssp"
    assert _run_quiet(["export-ssp", SETPOINT, ours, "--fmus", fmus.dir]) == 0
    foreign = _strip_annotations(ours, tmp_path / "foreign.ssp")
    args = ["--stop", "0.01", "--set", "experiment.step=0.005", "--quiet", "--no-figures", "--fmus", fmus.dir]
    rc, _, ref = _run(capsys, "run", SETPOINT, "--out", tmp_path / "s", *args)
    assert rc == 2 and "breaks the sampled force-loop stability bound h < 0.000151351 s" in ref, ref
    for ssp in (ours, foreign):
        rc, _, err = _run(capsys, "run", ssp, "--out", tmp_path / ssp.stem, *args)
        assert rc == 2, err
        # the same rule and numbers (the foreign SSP's run is named after its system)
        assert err.strip().splitlines()[-1].split(" for run ")[0] == ref.strip().splitlines()[-1].split(" for run ")[0]
