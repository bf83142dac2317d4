"""Bad input gets exit 2 and one line naming the file, key or argument:
vehicle asymmetry, time grids double precision cannot represent, wall normals that overflow, degrees in
radian keys, undocumented keys, multi-line --set values, huge integers, deep nesting, special files,
long path components, invalid mathtext, huge texts and echoed values.

All of these are refused while loading the scenario, before any FMU is built or loaded.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import pytest

from subcontact.core.contact import Wall
from subcontact.core.vehicle import VehicleError, load_vehicle
from subcontact.scenario import ScenarioError, load_scenario
from cli_helpers import run_cli

REPO = Path(__file__).resolve().parents[1]
SETPOINT = REPO / "scenarios" / "paper_setpoint.toml"
BASE = SETPOINT.read_text()
HUGE = "9" * 400


def refused(capsys, argv, *words, limit=2100):
    """exit 2, one line on stderr starting 'subcontact: error:', no traceback, containing the words."""
    rc, out, err = run_cli(capsys, argv)
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("subcontact: error:"), (rc, err[:2000])
    for w in words:
        assert w in lines[0], (w, lines[0][:500])
    assert len(lines[0]) <= limit, len(lines[0])
    return lines[0]


def variant(tmp_path, pattern, repl, name="s.toml", text=BASE) -> Path:
    new, n = re.subn(pattern, lambda m: repl, text, count=1, flags=re.M)
    assert n == 1, pattern
    p = tmp_path / name
    p.write_text(new)
    return p


def validate(p, *extra):
    return ["run", str(p), "--out", "/nonexistent-dir-never-created/x", *extra]


# -- 9: vehicle symmetry -----------------------------------------------------------------------------

def _vehicle_file(tmp_path, m15: float, m51: float) -> Path:
    rows = [[0.0] * 6 for _ in range(6)]
    for i, d in enumerate((800.0, 900.0, 1000.0, 300.0, 400.0, 350.0)):
        rows[i][i] = d
    rows[0][4], rows[4][0] = m15, m51
    text = (REPO / "fmu_src/subcontact/vehicles/rexrov.toml").read_text()
    start = text.index("[added_mass]")
    end = text.index("\n[damping]", start) + 1
    block = "[added_mass]\nmatrix = [\n" + "".join(f"  {r},\n" for r in rows) + "]\n\n"
    p = tmp_path / "veh.toml"
    p.write_text(text[:start] + block + text[end:])
    return p


def test_asymmetric_added_mass_is_refused_naming_the_entries(tmp_path):
    """A sign typo (M_A_15 = -M_A_51) was averaged to 0 in silence."""
    p = _vehicle_file(tmp_path, 120.0, -120.0)
    with pytest.raises(VehicleError) as ei:
        load_vehicle(p)
    msg = str(ei.value)
    assert str(p) in msg and "[0][4] = 120" in msg and "[4][0] = -120" in msg and "symmetric" in msg


def test_rounding_between_the_triangles_is_accepted_and_averaged(tmp_path):
    """The published tables round the two triangles differently (10.774 / 10.775): within the tolerance."""
    v = load_vehicle(_vehicle_file(tmp_path, 10.774, 10.775))
    assert abs(v.added_mass[0][4]) == pytest.approx(10.7745, abs=1e-12) and v.added_mass[0][4] == v.added_mass[4][0]


def test_asymmetric_inertia_in_parameters_names_the_entries(rexrov):
    from dataclasses import replace
    I = [list(r) for r in rexrov.inertia]
    I[0][2] = 50.0
    I[2][0] = -50.0
    with pytest.raises(VehicleError, match=r"I_o_13 = 50 but I_o_31 = -50"):
        replace(rexrov, inertia=tuple(tuple(r) for r in I))


def test_asymmetric_vehicle_via_cli_is_exit_2(tmp_path, capsys):
    v = _vehicle_file(tmp_path, 120.0, 0.0)
    p = variant(tmp_path, r'^preset = "rexrov"', f'preset = "{v}"')
    refused(capsys, validate(p), "vehicle.preset", "symmetric", "[0][4]")


# -- 11: integer time representability ---------------------------------------------------------------

@pytest.mark.parametrize("start, stop, step", [(1e9, 1e9 + 1.2, 0.003), (1e12, 1e12 + 1.0, 5e-5),
                                               (0.0, 5.0, 5e-324), (0.0, 5.0, 1e-200)])
def test_a_time_grid_double_precision_cannot_hold_is_refused(tmp_path, capsys, start, stop, step):
    p = variant(tmp_path, r"^start = 0.0\nstop = 5.0\nstep = 5e-5", f"start = {start!r}\nstop = {stop!r}\nstep = {step!r}")
    refused(capsys, validate(p), "experiment.step")


def test_whole_steps_tolerance_scales_with_the_step_not_the_stop():
    from subcontact.timegrid import grid_problem, whole_steps
    assert whole_steps(0.0, 5.0, 5e-5) == 100000 and whole_steps(0.1, 0.3, 0.1) == 2
    # 1e9 + 0.0015: half a step off; the old check (1e-9 * |stop| = 1 s of tolerance) accepted it
    assert whole_steps(1e9, 1e9 + 1.5 * 0.003, 0.003) is None
    assert "resolved only" in grid_problem(1e12, 1e12 + 1.0, 5e-5)
    assert whole_steps(0.0, 1.0, 5e-324) is None           # was OverflowError in round(inf)


def test_stop_option_on_an_unrepresentable_grid(tmp_path, capsys):
    refused(capsys, ["run", str(SETPOINT), "--stop", "1e-320"], "--stop")


# -- 12: values that meant something else ------------------------------------------------------------

def test_huge_wall_normal_is_normalised_not_zero():
    w = Wall(n=(1e200, 0.0, 0.0), d=2e200)
    assert w.n == (1.0, 0.0, 0.0) and w.d == pytest.approx(2.0)
    w = Wall(n=(1e308, 1e308, 0.0), d=0.0)
    assert w.n == pytest.approx((math.sqrt(0.5), math.sqrt(0.5), 0.0))


def test_huge_wall_normal_in_a_scenario(tmp_path):
    p = variant(tmp_path, r"^normal = \[1.0, 0.0, 0.0\]\s*#.*\noffset = 2.0", "normal = [1e200, 0.0, 0.0]\noffset = 2e200")
    s = load_scenario(p)
    assert s.wall.n == (1.0, 0.0, 0.0) and s.wall.d == pytest.approx(2.0)


@pytest.mark.parametrize("pattern, repl, key", [
    (r"^attitude_deg = \[0.0, 5.0, 0.0\]", "attitude = [90.0, 0.0, 0.0]", "initial.attitude"),
    (r"^attitude_deg = \[0.0, 5.0, 0.0\]", "attitude = [0.0, 0.0, -90.0]", "initial.attitude"),
    (r"^theta = \{ kind = \"constant\", value_deg = 0.0 \}", "psi = { kind = \"constant\", value = 90.0 }",
     "reference.psi.value"),
    (r"^theta = \{ kind = \"constant\", value_deg = 0.0 \}",
     "phi = { kind = \"sinusoid\", value = 0.0, amplitude = 45.0, period = 1.0 }", "reference.phi.amplitude"),
    (r"^z = \{ kind = \"constant\", value = 1.5 \}",
     "z = { kind = \"sinusoid\", value = 1.5, amplitude = 0.1, period = 1.0, phase = 90.0 }", "reference.z.phase"),
])
def test_degrees_in_a_radian_key_are_refused(tmp_path, capsys, pattern, repl, key):
    line = refused(capsys, validate(variant(tmp_path, pattern, repl)), key, "_deg")
    assert "degrees" in line


def test_radians_within_2_pi_and_degree_keys_are_accepted(tmp_path):
    s = load_scenario(variant(tmp_path, r"^attitude_deg = \[0.0, 5.0, 0.0\]", "attitude = [1.0, 0.05, -3.0]"))
    assert s.q0[3:] == (1.0, 0.05, -3.0)
    s = load_scenario(variant(tmp_path, r"^theta = \{ kind = \"constant\", value_deg = 0.0 \}",
                              "psi = { kind = \"constant\", value_deg = 90.0 }"))
    assert s.reference.q[5].value == pytest.approx(math.pi / 2)


def test_runs_style_is_not_a_key(tmp_path, capsys):
    """`runs.style` was accepted and ignored (the figures follow the paper's line convention)."""
    p = variant(tmp_path, r'^controller = "pd"', 'controller = "pd"\nstyle = "--"')
    refused(capsys, validate(p), "runs[1].style", "unknown key")


@pytest.mark.parametrize("item, words", [
    ('experiment.step=1e-4\nexperiment.stop = 1.0', ("second line",)),
    ('experiment.step=1e-4\n[outputs]\nfigures = false', ("second line",)),
    ('runs.¹.name="x"', ("index",)),
    ('runs.0..name="x"', ("dotted path",)),
    ("experiment.step=" + "[" * 5000 + "]" * 5000, ("nested too deeply",)),
    ("experiment.step=" + "9" * 5000, ("experiment.step",)),
    ('scenario.description="' + "x" * 25_000_000 + '"', ("longer than",)),
])
def test_bad_set_values(capsys, item, words):
    refused(capsys, ["run", str(SETPOINT), "--set", item], "--set", *words)


def test_a_multi_line_string_value_is_still_one_value(tmp_path):
    s = load_scenario(SETPOINT, overrides=['scenario.description="""two\nlines"""'])
    assert s.description == "two\nlines"


# -- 13: bounded, clear errors for every input ---------------------------------------------------------

@pytest.mark.parametrize("pattern, repl, key", [
    (r"^stop = 5.0", f"stop = {HUGE}", "experiment.stop"),
    (r"^step = 5e-5", f"step = {HUGE}", "experiment.step"),
    (r"^offset = 2.0", f"offset = {HUGE}", "wall.offset"),
    (r"^P = 9e6", f"P = -{HUGE}", "wall.P"),
    (r"^position = \[2.0, 0.0, 1.0\]", f"position = [{HUGE}, 0.0, 1.0]", "initial.position"),
    (r"^z = \{ kind = \"constant\", value = 1.5 \}", f"z = {{ kind = \"constant\", value = {HUGE} }}",
     "reference.z.value"),
    (r'^controller = "pd"', f'controller = "pd"\ngains = {{ k_p = {HUGE} }}', "runs[1].gains.k_p"),
    (r'^preset = "rexrov"', f'preset = "rexrov"\noverrides = {{ mass = {HUGE} }}', "vehicle.overrides.mass"),
    (r"^transient = 0.5", f"transient = {HUGE}", "outputs.transient"),
])
def test_integers_of_400_digits(tmp_path, capsys, pattern, repl, key):
    line = refused(capsys, validate(variant(tmp_path, pattern, repl)), key)
    assert HUGE not in line


def test_integer_of_400_digits_in_a_vehicle_file(tmp_path, capsys):
    text = (REPO / "fmu_src/subcontact/vehicles/rexrov.toml").read_text()
    v = tmp_path / "veh.toml"
    v.write_text(re.sub(r"^mass = .*$", f"mass = {HUGE}", text, count=1, flags=re.M))
    p = variant(tmp_path, r'^preset = "rexrov"', f'preset = "{v}"')
    refused(capsys, validate(p), "vehicle.preset", "physical.mass")


def test_deeply_nested_toml(tmp_path, capsys):
    p = tmp_path / "deep.toml"
    p.write_text("x = " + "[" * 20000 + "]" * 20000 + "\n")
    refused(capsys, validate(p), str(p), "nested too deeply")


def test_vehicle_preset_that_is_a_directory_or_not_utf8(tmp_path, capsys):
    d = tmp_path / "dir.toml"
    d.mkdir()
    refused(capsys, validate(variant(tmp_path, r'^preset = "rexrov"', f'preset = "{d}"')), "vehicle.preset",
            "directory")
    b = tmp_path / "latin1.toml"
    b.write_bytes("name = 'V\xe9hicule'\n".encode("latin-1"))
    refused(capsys, validate(variant(tmp_path, r'^preset = "rexrov"', f'preset = "{b}"', name="t.toml")),
            "vehicle.preset", "UTF-8")


@pytest.mark.parametrize("kind", ["fifo", "dev_zero"])
@pytest.mark.parametrize("which", ["scenario", "vehicle"])
def test_fifo_and_dev_zero_are_refused_without_blocking(tmp_path, capsys, kind, which):
    special = tmp_path / "special.toml"
    if kind == "fifo":
        os.mkfifo(special)
    else:
        special.symlink_to("/dev/zero")
    p = special if which == "scenario" else variant(tmp_path, r'^preset = "rexrov"', f'preset = "{special}"')
    refused(capsys, validate(p), "not a regular file")


def test_a_file_over_the_size_limit_is_refused(tmp_path, capsys):
    p = tmp_path / "big.toml"
    p.write_text(BASE + "\n" + "# padding\n" * 200_000)
    refused(capsys, validate(p), str(p), "limit")


def test_path_component_over_255_bytes(tmp_path, capsys):
    long = "a" * 300
    refused(capsys, validate(tmp_path / f"{long}.toml"), "File name too long")
    refused(capsys, ["run", str(SETPOINT), "--stop", "0.001", "--out", str(tmp_path / long)],
            "File name too long")


@pytest.mark.parametrize("key, text", [("runs[0].label", r"$\frac{1$"), ("runs[0].label", r"$\undefinedmacro$"),
                                        ("scenario.description", r"force $\lambda_{d$ tracking")])
def test_invalid_mathtext_is_refused_before_the_run(tmp_path, capsys, key, text):
    if key == "scenario.description":
        p = variant(tmp_path, r"^description = .*$", f"description = '{text}'")
    else:
        p = variant(tmp_path, r'^controller = "sliding_pd"', f"controller = \"sliding_pd\"\nlabel = '{text}'")
    refused(capsys, validate(p), key, "mathtext")


def test_valid_mathtext_is_accepted(tmp_path):
    p = variant(tmp_path, r'^controller = "sliding_pd"', "controller = \"sliding_pd\"\nlabel = '$\\lambda_d$ PD'")
    assert load_scenario(p).runs[0].label == r"$\lambda_d$ PD"


def test_texts_are_bounded(tmp_path, capsys):
    p = variant(tmp_path, r"^description = .*$", f"description = '{'x' * 600}'")
    refused(capsys, validate(p), "scenario.description", "at most 500")
    p = variant(tmp_path, r'^controller = "pd"', f"controller = \"pd\"\nlabel = '{'y' * 200}'")
    refused(capsys, validate(p), "runs[1].label", "at most 80")


def test_an_echoed_value_is_truncated(tmp_path, capsys):
    """A value of 900 kB in a key that echoes it: the one-line message stays short."""
    p = variant(tmp_path, r'^algorithm = "gauss-seidel"', f'algorithm = "{"g" * 900_000}"')
    refused(capsys, validate(p), "experiment.algorithm", "characters)", limit=600)


def test_scenario_error_is_one_line():
    with pytest.raises(ScenarioError) as ei:
        load_scenario(SETPOINT, overrides=['scenario.name="a\\nb"'])
    assert "\n" not in str(ei.value)


# -- the current's knot interval ----------------------------------------------------------------------

CURRENT_SCENARIO = REPO / "scenarios" / "friction_current.toml"


@pytest.mark.parametrize("bad", ["0.0", "-1.0", "nan", "inf"])
def test_the_current_knot_interval_is_validated(tmp_path, capsys, bad):
    p = variant(tmp_path, r"^velocity = \[-0.3, 0.4, 0.0\].*$", f"velocity = [-0.3, 0.4, 0.0]\ninterval = {bad}",
                text=CURRENT_SCENARIO.read_text())
    refused(capsys, validate(p), "current.interval")


def test_the_current_knot_interval_reaches_the_scenario(tmp_path):
    p = variant(tmp_path, r"^velocity = \[-0.3, 0.4, 0.0\].*$", "velocity = [-0.3, 0.4, 0.0]\ninterval = 0.25",
                text=CURRENT_SCENARIO.read_text())
    assert load_scenario(p).current.interval == 0.25
    assert load_scenario(CURRENT_SCENARIO).current.interval == 1.0


def test_a_gauss_markov_current_before_t_0_is_refused(tmp_path, capsys):
    text = CURRENT_SCENARIO.read_text().replace("start = 0.0\n", "start = -1.0\n", 1)
    p = variant(tmp_path, r"^velocity = \[-0.3, 0.4, 0.0\].*$", "velocity = [-0.3, 0.4, 0.0]\nsigma = 0.1", text=text)
    refused(capsys, validate(p), "experiment.start", ">= 0")
