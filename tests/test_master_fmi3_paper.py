"""The paper loop with our FMI 3.0 FMUs (the plant, the sliding-PD controller on its input clock, the reference)
equals the FMI 2.0 multi-rate run bit for bit, and so does the mixed system (FMI 2.0 plant, FMI 3.0 clocked
controller); the scenario key ``fmi`` that chooses them, validated.

    reference (100 us) --q_d, q_dot_d, lambda_d--> controller (FMI 2.0: step 100 us | FMI 3.0: clock 'sample')
    plant (50 us) --q, v, lambda (delayed)--> controller --u--> plant
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fmi3_builds import paper_system
from subcontact.scenario import ScenarioError, load_scenario

pytestmark = pytest.mark.slow   # builds the FMI 3 FMUs of the paper loop
ROOT = Path(__file__).resolve().parent.parent
PAPER = ("SubmarinePlant", "SlidingPDController", "ReferenceGenerator")

def _scenario(tmp: Path, name: str, ref: int, ctrl: int, plant: int, stop: float = 0.1) -> Path:
    base = (ROOT / "scenarios" / "paper_setpoint.toml").read_text()
    base = base.replace("stop = 5.0", f"stop = {stop}")
    p = tmp / f"{name}.toml"
    p.write_text(base.replace("[outputs]", paper_system(ref, ctrl, plant, step="1e-4") + "\n[outputs]"))
    return p


@pytest.fixture(scope="module")
def fmu_dirs(tmp_path_factory):
    """Our FMI 2.0 standalone FMUs in DIR and the FMI 3.0 builds in DIR3 (assembly's fmi3_dir)."""
    build_fmi3 = pytest.importorskip("subcontact.build_fmi3", reason="the FMI 3.0 builds (fmi3's build_fmi3) are "
                                                                     "not in this tree")
    from subcontact.assembly import fmi3_dir
    from subcontact.build import build_all
    d = tmp_path_factory.mktemp("paper") / "fmus"
    build_all(d, models=list(PAPER), kind="standalone", platforms=["linux64"])
    build_fmi3.build_all3(fmi3_dir(d), models=list(PAPER), platforms=("x86_64-linux",))
    return d


def _run(path: Path, fmu_dir: Path):
    from subcontact.assembly import assemble
    scen = load_scenario(path)
    run = next(r for r in scen.runs if r.name == "sliding_pd")
    cs = assemble(scen, run, fmu_dir, warn=lambda msg: None)
    m = cs.master(warn=lambda msg: None)
    return cs, m, m.run(scen.start, scen.stop, scen.step)


@pytest.mark.parametrize("loop", ["compiled", "python"])
def test_fmi3_paper_loop_equals_the_fmi2_multirate_run_bit_for_bit(fmu_dirs, tmp_path, loop, monkeypatch):
    if loop == "python":
        monkeypatch.setenv("SUBCONTACT_COMPILED_LOOP", "0")
    _, _, two = _run(_scenario(tmp_path, "fmi2", 2, 2, 2), fmu_dirs)
    cs3, m3, three = _run(_scenario(tmp_path, "fmi3", 3, 3, 3), fmu_dirs)
    csm, _, mixed = _run(_scenario(tmp_path, "mixed", 3, 3, 2), fmu_dirs)
    assert m3.executor == loop
    ctrl = cs3.infos["controller"]
    assert ctrl.fmi == 3 and ctrl.clocks and cs3.infos["plant"].fmi == 3 and csm.infos["plant"].fmi == 2
    assert [i.step_multiple for i in cs3.instances if i.name == "controller"] == [1]     # the clock schedules it
    assert two.columns == three.columns == mixed.columns and len(two.data) == 2001
    assert np.isfinite(two.data).all()
    assert np.array_equal(three.data, two.data)
    assert np.array_equal(mixed.data, two.data)
    u = two.data[:, two.columns.index("u.X")]
    assert np.all(u[0:-1:2] == u[1::2]) and not np.all(u[1:-1:2] == u[2::2])      # held over the 100 us sample


def test_the_fmi_key_is_validated(tmp_path):
    base = _scenario(tmp_path, "k", 2, 2, 2).read_text()
    for bad, msg in [("fmi = 4", r"system\.components\[1\]\.fmi: must be 2 or 3 \(the FMI version of our FMU\), "
                                 r"got 4"),
                     ('fmi = "3"', r"system\.components\[1\]\.fmi: must be 2 or 3"),
                     ("fmi = true", r"system\.components\[1\]\.fmi: must be 2 or 3")]:
        p = tmp_path / "bad.toml"
        p.write_text(base.replace('fmu = "SlidingPDController"\nstep = 1e-4\n',
                                  f'fmu = "SlidingPDController"\nstep = 1e-4\n{bad}\n'))
        with pytest.raises(ScenarioError, match=msg):
            load_scenario(p)
    fmu = tmp_path / "My.fmu"
    fmu.write_bytes(b"")
    p = tmp_path / "user.toml"
    p.write_text(base.replace('fmu = "SlidingPDController"\nstep = 1e-4\n', f'fmu = "{fmu}"\nstep = 1e-4\nfmi = 3\n'))
    with pytest.raises(ScenarioError, match=r"components\[1\]\.fmi: applies to our FMUs only"):
        load_scenario(p)
    p.write_text(base.replace('fmu = "SlidingPDController"\nstep = 1e-4\n', 'fmu = "SlidingPDController"\nfmi = 3\n'))
    scen = load_scenario(p)
    assert scen.system.component("controller").fmi == 3 and scen.system.component("plant").fmi is None


def test_a_missing_fmi3_build_says_how_to_make_it(tmp_path):
    from subcontact.assembly import assemble, fmi3_dir
    from subcontact.cosim.system import InvalidSystem
    scen = load_scenario(_scenario(tmp_path, "m", 2, 3, 2))
    run = next(r for r in scen.runs if r.name == "sliding_pd")
    d = tmp_path / "fmus"
    d.mkdir()
    with pytest.raises(InvalidSystem, match=r"component 'controller': .*SlidingPDController\.fmu: FMU file not found; "
                                            r"the scenario asks for our FMI 3\.0 SlidingPDController \(fmi = 3\): "
                                            r"build it with subcontact build --fmi 3 --out " + str(fmi3_dir(d))):
        assemble(scen, run, d, warn=lambda msg: None)


@pytest.mark.slow
def test_a_run_builds_the_missing_fmi3_fmus_beside_the_default_fmi2_ones(standalone_fmus, tmp_path, monkeypatch,
                                                                         capsys):
    """simulate_scenario (`subcontact run`) without --fmus: the FMI 3.0 builds the scenario asks for are made in
    the directory beside the default one (build/fmus -> build/fmus3), this machine's binary only, and kept
    while fresh; a directory given (--fmus) is used as it is, so its missing FMI 3.0 build is an error saying
    how to make it."""
    import shutil
    import zipfile

    from subcontact import fmustore
    from subcontact.assembly import fmi3_dir
    from subcontact.build_fmi3 import host_platform3
    from subcontact.cosim.system import InvalidSystem
    from subcontact.pipeline import simulate_scenario
    d = tmp_path / "build" / "fmus"
    shutil.copytree(standalone_fmus.dir, d)
    monkeypatch.setattr(fmustore, "default_fmu_dir", lambda kind="standalone": d)
    scen = load_scenario(_scenario(tmp_path, "auto", 3, 3, 2, stop=0.002))
    res = simulate_scenario(scen, quiet=False)
    assert "building FMI 3.0 FMUs into " + str(tmp_path / "build" / "fmus3") in capsys.readouterr().err
    d3 = fmi3_dir(d)
    # the pd run puts PDController in the controller role, FMI 3.0 as the component it replaces
    assert sorted(p.name for p in d3.iterdir()) == ["PDController.fmu", "ReferenceGenerator.fmu",
                                                   "SlidingPDController.fmu"]
    for p in d3.iterdir():
        with zipfile.ZipFile(p) as z:
            assert {n.split("/")[1] for n in z.namelist() if n.startswith("binaries/")} == {host_platform3()}
    assert {n: s.value for n, s in res.statuses().items()} == {"sliding_pd": "completed", "pd": "completed"}
    stamps = {p.name: p.stat().st_mtime_ns for p in d3.iterdir()}
    simulate_scenario(scen, quiet=False)                  # fresh: nothing rebuilt
    assert "building" not in capsys.readouterr().err
    assert {p.name: p.stat().st_mtime_ns for p in d3.iterdir()} == stamps
    given = tmp_path / "given" / "fmus"
    shutil.copytree(standalone_fmus.dir, given)
    with pytest.raises(InvalidSystem, match=r"build it with subcontact build --fmi 3 --out " + str(fmi3_dir(given))):
        simulate_scenario(scen, given)
    assert not fmi3_dir(given).exists()


@pytest.mark.slow
def test_a_sweep_builds_the_missing_fmi3_fmus_as_a_run_does(standalone_fmus, tmp_path, monkeypatch):
    """A sweep over a scenario whose components ask for FMI 3.0 (without --fmus) builds those beside the default
    directory, as `subcontact run` does, and its rows are the runs' (completed)."""
    import csv
    import shutil

    from subcontact import fmustore
    from subcontact.assembly import fmi3_dir
    from subcontact.sweep import load_sweep, run_sweep
    d = tmp_path / "build" / "fmus"
    shutil.copytree(standalone_fmus.dir, d)
    monkeypatch.setattr(fmustore, "default_fmu_dir", lambda kind="standalone": d)
    scen = _scenario(tmp_path, "auto", 3, 3, 2, stop=0.002)
    sw = tmp_path / "sw.toml"
    sw.write_text(f'[sweep]\nname = "fmi3"\nscenario = "{scen}"\nruns = ["sliding_pd"]\n\n'
                  '[grid]\n"runs.0.gains.k_d" = [100.0, 200.0]\n')
    report = run_sweep(load_sweep(sw), tmp_path / "out", workers=1, progress=False, plots=False)
    # what the scenario's runs ask for (the sweep's base scenario keeps its pd run: PDController in FMI 3.0 too)
    assert sorted(p.name for p in fmi3_dir(d).iterdir()) == ["PDController.fmu", "ReferenceGenerator.fmu",
                                                             "SlidingPDController.fmu"]
    with open(tmp_path / "out" / "table.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 and {r["status"] for r in rows} == {"completed"}, (report, rows)


@pytest.mark.slow
def test_the_fmi3_example_gives_the_paper_scenarios_numbers(standalone_fmus, tmp_path, monkeypatch):
    """examples/paper_setpoint_fmi3.toml (reference, clocked sliding PD or PD, plant: FMI 3.0, arrays connected
    whole) runs as `subcontact run` runs it, building its FMI 3.0 FMUs, and both of its runs equal
    scenarios/paper_setpoint.toml's (FMI 2.0) sample for sample, bit for bit (0.05 s: 1000 steps, one sample in 20)."""
    import shutil

    from subcontact import fmustore
    from subcontact.pipeline import simulate_scenario
    from subcontact.scenario import with_overrides
    d = tmp_path / "build" / "fmus"
    shutil.copytree(standalone_fmus.dir, d)
    monkeypatch.setattr(fmustore, "default_fmu_dir", lambda kind="standalone": d)
    stop = {"experiment.stop": 0.05}
    three = simulate_scenario(with_overrides(load_scenario(ROOT / "examples" / "paper_setpoint_fmi3.toml"), stop))
    two = simulate_scenario(with_overrides(load_scenario(ROOT / "scenarios" / "paper_setpoint.toml"), stop), d)
    assert set(three.runs) == set(two.runs) == {"sliding_pd", "pd"}
    for name in two.runs:
        a, b = two.runs[name].result, three.runs[name].result
        assert three.runs[name].system.infos["controller"].fmi == 3
        assert a.columns == b.columns and len(a.data) == 51 and np.ptp(a.data[:, a.columns.index("u.X")]) > 1.0
        assert np.array_equal(a.data, b.data), name
