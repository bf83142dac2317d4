"""Scenario-file errors, CLI usage errors and exit codes, ``list`` and ``validate``, and master errors
for a connection to a variable an FMU does not have.

Most CLI checks call ``subcontact.cli.main([...])`` in-process (it returns the exit status) and read
stderr with capsys; a few go through ``python -m subcontact`` to check the real process exit status.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from subcontact import cli, runner
from subcontact.core.vehicle import load_vehicle
from subcontact.cosim.master import Connection, Master, MasterError
from subcontact.cosim.system import InvalidSystem
from subcontact.runner import closed_loop
from subcontact import registry
from subcontact.scenario import ScenarioError, load_scenario, with_overrides

REPO = Path(__file__).resolve().parents[1]
PY = sys.executable
SETPOINT = REPO / "scenarios" / "paper_setpoint.toml"
SHIPPED = ("paper_setpoint.toml", "paper_tracking.toml", "force_tracking.toml", "approach_and_push.toml",
           "friction_current.toml")
FMU_MODELS = registry.MODELS


# the session fixture `fmus` (tests/conftest.py) builds the FMUs once, in a fresh process



@pytest.fixture(scope="module", autouse=True)
def _site_pythonfmu():
    """Import pythonfmu from site-packages before this module loads FMUs in-process, so that the FMUs
    reuse it instead of importing their bundled copy (which would break later in-process builds in the
    same pytest session; see test_build_after_loading_an_fmu_in_process_keeps_binaries)."""
    import pythonfmu.builder  # noqa: F401


def variant(tmp_path: Path, name: str, pattern: str, repl: str, src: Path = SETPOINT) -> Path:
    """A copy of a shipped scenario with one regex substitution (which must apply exactly once)."""
    text, n = re.subn(pattern, repl, src.read_text(), count=1, flags=re.M)
    assert n == 1, f"pattern {pattern!r} not found in {src.name}"
    p = tmp_path / f"{name}.toml"
    p.write_text(text)
    return p


def run_cli(capsys, argv) -> tuple[int, str, str]:
    try:
        rc = cli.main(argv)
    except SystemExit as exc:          # argparse usage errors
        rc = exc.code
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def one_line_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, f"expected a one-line reason on stderr, got {lines!r}"
    assert lines[0].startswith("subcontact: error: "), lines[0]
    return lines[0]


# ------------------------------------------------------------------------------------------------
# the shipped scenarios load

@pytest.mark.parametrize("name", [n for n in SHIPPED if n != "approach_and_push.toml"])
def test_shipped_scenarios_load(name):
    s = load_scenario(REPO / "scenarios" / name)
    assert s.step == pytest.approx(5e-5) and len(s.runs) == 2
    assert {r.controller for r in s.runs} == {"sliding_pd", "pd"}


def test_approach_and_push_loads_with_its_supervisor_gains():
    s = load_scenario(REPO / "scenarios" / "approach_and_push.toml")
    assert [r.controller for r in s.runs] == ["approach_push"]
    assert s.wall.mode == "unilateral" and s.wall.mu_s == 0.3 and s.q0[0] == 2.5
    g = s.runs[0].gains
    assert (g.v_contact, g.n_on, g.k_d) == (0.02, 20, 200.0)
    # a supervisor gain from --set is validated like the file (named key)
    with pytest.raises(ScenarioError, match="n_on"):
        with_overrides(s, {"runs.0.gains.n_on": 0})


def test_setpoint_scenario_resolves_degrees():
    s = load_scenario(SETPOINT)
    assert s.q0 == pytest.approx((2.0, 0.0, 1.0, 0.0, math.radians(5.0), 0.0))
    assert s.reference.q[2].value == 1.5 and s.reference.lam.value == 170.0


# ------------------------------------------------------------------------------------------------
# scenario errors: message names the file and the key; exit status 2

# (case, pattern, replacement, key the message must name, words it must contain)
ERRORS = [
    ("missing_step", r"^step = .*$", "", "experiment.step", ["missing"]),
    ("step_wrong_type", r"^step = .*$", 'step = "fast"', "experiment.step", ["number", "fast"]),
    ("wall_unknown_key", r"^mode = \"bilateral\"$", 'mode = "bilateral"\ncolour = 1', "wall.colour",
     ["unknown"]),
    ("unknown_channel", r"^lambda = ", 'w = { kind = "constant", value = 1.0 }\nlambda = ', "reference.w",
     ["unknown"]),
    ("unknown_field", r"^z = \{ kind = \"constant\", value = 1\.5 \}$", 'z = { kind = "constant", valu = 1.5 }',
     "reference.z.valu", ["unknown"]),
    ("unknown_kind", r"^z = \{ kind = \"constant\"", 'z = { kind = "parabola"', "reference.z.kind",
     ["parabola", "sinusoid"]),
    ("unknown_controller", r"^controller = \"pd\"", 'controller = "pid"', "runs[1].controller", ["pid"]),
    ("unknown_gain", r"^controller = \"pd\".*$", 'controller = "pd"\ngains = { k_i = 1.0 }', "runs[1].gains.k_i",
     ["unknown"]),
    ("unknown_top_table", r"^\[outputs\]$", "[output]", "output", ["unknown"]),
    ("step_not_dividing", r"^step = .*$", "step = 3e-5", "experiment.step", ["whole number"]),
    ("negative_step", r"^step = .*$", "step = -5e-5", "experiment.step", ["> 0"]),
    ("stop_before_start", r"^stop = 5\.0$", "stop = -1.0", "experiment.stop", []),
    ("bad_algorithm", r"^algorithm = .*$", 'algorithm = "euler"', "experiment.algorithm", ["euler"]),
    ("unknown_preset", r"^preset = .*$", 'preset = "nautilus"', "vehicle.preset", []),
    ("both_attitudes", r"^attitude_deg = .*$", "attitude_deg = [0.0, 5.0, 0.0]\nattitude = [0.0, 0.1, 0.0]",
     "initial.attitude", ["not both"]),
    ("short_position", r"^position = .*$", "position = [2.0, 0.0]", "initial.position", ["3 numbers"]),
]


@pytest.mark.parametrize("case, pattern, repl, key, words", ERRORS, ids=[e[0] for e in ERRORS])
def test_scenario_error_message(tmp_path, case, pattern, repl, key, words):
    p = variant(tmp_path, case, pattern, repl)
    with pytest.raises(ScenarioError) as ei:
        load_scenario(p)
    msg = str(ei.value)
    assert str(p) in msg, f"message does not name the file: {msg}"
    assert f": {key}:" in msg or f": {key} " in msg, f"message does not name the key {key!r}: {msg}"
    for w in words:
        assert w in msg, f"{w!r} not in: {msg}"


@pytest.mark.parametrize("case, pattern, repl, key, words", ERRORS, ids=[e[0] for e in ERRORS])
def test_scenario_error_via_cli_exit_2(tmp_path, capsys, case, pattern, repl, key, words):
    p = variant(tmp_path, case, pattern, repl)
    rc, out, err = run_cli(capsys, ["run", str(p), "--out", str(tmp_path / "out"), "--quiet"])
    assert rc == 2
    line = one_line_error(err)
    assert str(p) in line and key in line
    assert not (tmp_path / "out").exists(), "a bad scenario must not create a results directory"


def test_scenario_error_subprocess_exit_2(tmp_path):
    p = variant(tmp_path, "wall_unknown_key", r"^mode = \"bilateral\"$", 'mode = "bilateral"\ncolour = 1')
    r = subprocess.run([PY, "-m", "subcontact", "run", str(p), "--out", str(tmp_path / "out")], cwd=REPO,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    line = one_line_error(r.stderr)
    assert str(p) in line and "wall.colour" in line


def test_not_toml_and_missing_file(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[experiment\nstop = 1\n")
    rc, _, err = run_cli(capsys, ["run", str(bad)])
    assert rc == 2 and str(bad) in one_line_error(err) and "TOML" in err
    rc, _, err = run_cli(capsys, ["run", str(tmp_path / "nope.toml")])
    assert rc == 2 and "not found" in one_line_error(err)


# ------------------------------------------------------------------------------------------------
# the force-loop step bound

def _bound_paper_wall() -> float:
    """h_max = 2/G, G = 1 + gamma2 mu + beta k_d M_hat_x for the paper's wall (docs/force_loop_bound.md)."""
    m_x = load_vehicle("rexrov").M_hat()[0]
    G = 1.0 + 1e-3 * 1.0 + 0.025 * 200.0 * m_x
    return 2.0 / G


def test_step_over_force_loop_bound_is_refused(tmp_path):
    p = variant(tmp_path, "big_step", r"^step = .*$", "step = 5e-4")
    with pytest.raises(ScenarioError) as ei:
        load_scenario(p)
    msg = str(ei.value)
    assert str(p) in msg and "experiment.step" in msg and "stability bound" in msg
    assert "allow_unstable_step" in msg
    nums = [float(x) for x in re.findall(r"(?<![\w.])[-+]?\d+(?:\.\d*)?(?:e[-+]?\d+)?", msg)]
    h_max = _bound_paper_wall()
    assert 1.4e-4 < h_max < 1.6e-4          # 1.51e-4 s for RexROV, as the scenario's comment says
    assert any(math.isclose(x, h_max, rel_tol=1e-4) for x in nums), f"bound {h_max:.6g} not in: {msg}"
    assert any(math.isclose(x, 5e-4, rel_tol=1e-9) for x in nums), f"step 5e-4 not in: {msg}"


def test_step_over_bound_via_cli_exit_2(tmp_path, capsys):
    p = variant(tmp_path, "big_step", r"^step = .*$", "step = 5e-4")
    rc, _, err = run_cli(capsys, ["run", str(p), "--out", str(tmp_path / "out")])
    assert rc == 2
    line = one_line_error(err)
    assert "stability bound" in line and str(p) in line and "experiment.step" in line


def test_step_just_under_bound_is_accepted(tmp_path):
    # 1.25e-4 s divides 5 s and is below h_max = 1.51e-4 s
    p = variant(tmp_path, "under", r"^step = .*$", "step = 1.25e-4")
    assert load_scenario(p).step == pytest.approx(1.25e-4)


def test_allow_unstable_step_accepts_big_step(tmp_path):
    p = variant(tmp_path, "allowed", r"^step = .*$", "step = 5e-4\nallow_unstable_step = true")
    s = load_scenario(p)
    assert s.step == pytest.approx(5e-4) and s.allow_unstable_step is True


def test_allow_unstable_step_must_be_boolean(tmp_path):
    p = variant(tmp_path, "allowed", r"^step = .*$", 'step = 5e-4\nallow_unstable_step = "yes"')
    with pytest.raises(ScenarioError, match=r"experiment\.allow_unstable_step"):
        load_scenario(p)


def test_pd_only_scenario_has_no_bound(tmp_path):
    """The bound is the sliding PD's force loop; a PD-only scenario with a big step is accepted."""
    text = SETPOINT.read_text()
    text = re.sub(r"^step = .*$", "step = 5e-4", text, count=1, flags=re.M)
    text = re.sub(r"\[\[runs\]\]\nname = \"sliding_pd\"\ncontroller = \"sliding_pd\".*?\n\n", "", text, flags=re.S)
    assert text.count("[[runs]]") == 1
    p = tmp_path / "pd_only.toml"
    p.write_text(text)
    assert [r.controller for r in load_scenario(p).runs] == ["pd"]


# ------------------------------------------------------------------------------------------------
# CLI usage errors

@pytest.mark.parametrize("argv", [[], ["frobnicate"], ["run"], ["plot"], ["run", str(SETPOINT), "--stop", "soon"],
                                  ["list", "--bogus"]], ids=["none", "unknown_cmd", "run_no_arg", "plot_no_arg",
                                                              "stop_not_number", "unknown_option"])
def test_usage_errors_exit_2(capsys, argv):
    rc, out, err = run_cli(capsys, argv)
    assert rc == 2
    lines = err.strip().splitlines()
    assert lines and lines[-1].startswith("subcontact: error:"), err


def test_unknown_subcommand_subprocess_exit_2():
    r = subprocess.run([PY, "-m", "subcontact", "frobnicate"], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1].startswith("subcontact: error:")
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("stop", ["0", "-1", "10"])
def test_stop_outside_experiment_exits_2(tmp_path, capsys, stop):
    rc, _, err = run_cli(capsys, ["run", str(SETPOINT), "--stop", stop, "--out", str(tmp_path / "o")])
    assert rc == 2
    assert "--stop" in one_line_error(err)
    assert not (tmp_path / "o").exists()


def test_stop_not_a_whole_number_of_steps_exits_2(tmp_path, capsys, fmus):
    """--stop 0.00012 is 2.4 steps of 5e-5 s: bad usage (exit 2), like an out-of-range --stop."""
    rc, _, err = run_cli(capsys, ["run", str(SETPOINT), "--stop", "0.00012", "--out", str(tmp_path / "o"),
                                  "--fmus", str(fmus), "--quiet", "--no-figures"])
    line = one_line_error(err)
    assert rc == 2, f"exit {rc}: {line}"


# ------------------------------------------------------------------------------------------------
# list, validate

def test_list_shows_shipped_scenarios(capsys):
    rc, out, err = run_cli(capsys, ["list"])
    assert rc == 0
    for name in SHIPPED:
        stem = name[:-5] if name.endswith(".toml") else name
        line = next((ln for ln in out.splitlines() if ln.strip().startswith(f"{stem}: ")), None)
        assert line is not None, f"{name} not listed:\n{out}"
        assert "INVALID" not in line, line
    for m in FMU_MODELS:
        assert m in out


def test_validate_four_fmus_ok(capsys, fmus):
    rc, out, err = run_cli(capsys, ["validate", "--fmus", str(fmus)])
    assert rc == 0, out + err
    status = dict(ln.split(": ", 1) for ln in out.splitlines() if ": " in ln and not ln.startswith(" "))
    assert status == {m: "OK" for m in FMU_MODELS}, out


# ------------------------------------------------------------------------------------------------
# a connection to a variable the FMU does not have

def _bad_loop(fmus):
    scen = load_scenario(SETPOINT)
    instances, con, record = closed_loop(scen, scen.runs[0], fmus)
    return instances, con + [Connection("plant.q.nonexistent", "controller.q.x")], record


def test_master_rejects_unknown_variable_before_stepping(fmus, monkeypatch):
    instances, con, record = _bad_loop(fmus)

    def no_loop(*a, **k):
        raise AssertionError("the master started stepping with a connection to a missing variable")

    monkeypatch.setattr(Master, "_loop", no_loop)
    with pytest.raises(InvalidSystem) as ei:
        Master(instances, con, record).run(0.0, 1.0, 5e-5)
    msg = str(ei.value)
    assert "plant" in msg and "q.nonexistent" in msg, msg


def test_master_rejects_unknown_destination_and_instance(fmus):
    scen = load_scenario(SETPOINT)
    instances, con, record = closed_loop(scen, scen.runs[0], fmus)
    with pytest.raises(InvalidSystem, match=r"controller.*q\.nowhere|q\.nowhere.*controller"):
        Master(instances, con + [Connection("plant.q.x", "controller.q.nowhere")], record).run(0.0, 1e-3, 5e-5)
    with pytest.raises(InvalidSystem, match="ghost"):
        Master(instances, con + [Connection("ghost.q.x", "controller.q.x")], record).run(0.0, 1e-3, 5e-5)


def test_unknown_variable_via_cli_exit_2(tmp_path, capsys, fmus):
    """A system whose connection names a variable the FMU lacks: exit 2 before any step, no result file."""
    text = SETPOINT.read_text() + (
        '\n[system]\nfile = "%s"\n' % (tmp_path / "bad_system.toml"))
    system = (Path(runner.__file__).parent / "systems" / "paper_loop.toml").read_text()
    (tmp_path / "bad_system.toml").write_text(system + '\n[[connections]]\nfrom = "plant.q.nonexistent"\n'
                                              'to = "controller.q.x"\n')
    scen = tmp_path / "s.toml"
    scen.write_text(text)
    out = tmp_path / "out"
    rc, _, err = run_cli(capsys, ["run", str(scen), "--stop", "0.01", "--out", str(out), "--fmus", str(fmus),
                                  "--quiet", "--no-figures"])
    assert rc == 2
    line = one_line_error(err)
    assert "plant" in line and "q.nonexistent" in line and "run 'sliding_pd'" in line, line
    assert not (out.exists() and list(out.glob("*.csv"))), "a failed run wrote a result file"


def test_fmu_without_binary_is_refused_by_run_and_left_alone(tmp_path, capsys, fmus):
    """`run` does not accept an incomplete FMU (no Linux binary) in a directory the user gave, and does
    not rebuild over it: exit 2 naming the file, the file unchanged."""
    import shutil

    d = shutil.copytree(fmus, tmp_path / "fmus")
    _strip_binaries(d / "ReferenceGenerator.fmu")
    before = (d / "ReferenceGenerator.fmu").read_bytes()
    rc, _, err = run_cli(capsys, ["run", str(SETPOINT), "--stop", "0.01", "--out", str(tmp_path / "out"),
                                  "--fmus", str(d), "--quiet", "--no-figures"])
    assert rc == 2 and "ReferenceGenerator.fmu" in one_line_error(err) and "linux64" in err
    assert (d / "ReferenceGenerator.fmu").read_bytes() == before


def test_master_with_fmu_without_binary_is_a_one_line_failure(tmp_path, fmus):
    """The master itself, given an FMU with no Linux binary, raises MasterError naming the instance."""
    import shutil

    from subcontact.cosim.master import Instance, Master, MasterError

    d = shutil.copytree(fmus, tmp_path / "fmus")
    _strip_binaries(d / "ReferenceGenerator.fmu")
    m = Master([Instance("reference", d / "ReferenceGenerator.fmu")], [], [("z", "reference.q_d.z")])
    with pytest.raises(MasterError) as ei:
        m.run(0.0, 1e-3, 5e-5)
    msg = str(ei.value)
    assert "reference" in msg and "\n" not in msg


def _strip_binaries(fmu: Path):
    import zipfile
    tmp = fmu.with_suffix(".stripped")
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if not item.filename.startswith("binaries/"):
                zout.writestr(item, zin.read(item.filename))
    tmp.replace(fmu)


def test_validate_flags_fmu_without_binary(tmp_path, capsys, fmus):
    """`validate` must not report OK for an FMU that cannot be loaded (no binaries/ at all)."""
    import shutil
    d = shutil.copytree(fmus, tmp_path / "fmus")
    _strip_binaries(d / "ReferenceGenerator.fmu")
    rc, out, err = run_cli(capsys, ["validate", "--fmus", str(d)])
    status = dict(ln.split(": ", 1) for ln in out.splitlines() if ": " in ln and not ln.startswith(" "))
    assert status.get("ReferenceGenerator") != "OK" and rc == 1, f"exit {rc}:\n{out}{err}"


_POLLUTE = """
import json, sys, zipfile
from pathlib import Path
from subcontact.build import build_all
from subcontact.cosim.master import Master
from subcontact.runner import closed_loop
from subcontact.scenario import load_scenario
fmus = Path(sys.argv[1])
s = load_scenario("scenarios/paper_setpoint.toml")
inst, con, rec = closed_loop(s, s.runs[0], fmus)
Master(inst, con, rec).run(0.0, 1e-3, 5e-5)          # loads the FMUs' Python code in this process
pf = sys.modules["pythonfmu"].__file__
out = Path(sys.argv[2])
build_all(out, kind="python")
print(json.dumps({"pythonfmu": pf, "binaries": {p.stem: [n for n in zipfile.ZipFile(p).namelist()
                  if n.startswith("binaries/")] for p in sorted(out.glob("*.fmu"))}}))
"""


@pytest.mark.slow
def test_build_after_loading_an_fmu_in_process_keeps_binaries(fmus, tmp_path):
    """Run the master (as the benchmark, a notebook or a test session does), then build in the same process:
    the built FMUs must still contain their binaries (an FMU's bundled pythonfmu copy shadows the real one)."""
    import json
    r = subprocess.run([PY, "-c", _POLLUTE, str(fmus), str(tmp_path / "rebuilt")], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    missing = {m: b for m, b in res["binaries"].items() if f"binaries/linux64/{m}.so" not in b}
    assert not missing, (f"FMUs built in-process after loading an FMU lack binaries/linux64 "
                         f"(pythonfmu imported from {res['pythonfmu']}): {missing}")
