"""Our FMUs are checked for identity before a run, damaged binaries are refused before anything loads
them (``run``) and loaded in a child process by ``validate``, scenario values that no FMU takes are
errors (or, for a user's FMU that lacks an optional parameter, listed).

The damaged FMUs are copies of our built FMUs with one thing changed; each case says what ``run --fmus``
and ``validate --fmus`` must answer.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import one_line, run_cli

REPO = Path(__file__).resolve().parent.parent
SETPOINT = REPO / "scenarios" / "paper_setpoint.toml"


def _rewrite(fmu: Path, member: str, edit, prefix: bool = False):
    """Rewrite one member of an FMU archive (every member under a name ``prefix``) through
    ``edit(bytes) -> bytes`` (None: remove it)."""
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for it in zin.infolist():
            data = zin.read(it.filename)
            if it.filename == member or (prefix and it.filename.startswith(member)):
                data = edit(data)
                if data is None:
                    continue
            zout.writestr(it, data)
    tmp.replace(fmu)


def _md_edit(fmu: Path, edit):
    _rewrite(fmu, "modelDescription.xml", lambda b: edit(b.decode()).encode())


def _swap_value_references(md: str, a: str, b: str) -> str:
    va = re.search(rf'name="{re.escape(a)}" valueReference="(\d+)"', md).group(1)
    vb = re.search(rf'name="{re.escape(b)}" valueReference="(\d+)"', md).group(1)
    md = md.replace(f'name="{a}" valueReference="{va}"', f'name="{a}" valueReference="@@"')
    md = md.replace(f'name="{b}" valueReference="{vb}"', f'name="{b}" valueReference="{va}"')
    return md.replace(f'name="{a}" valueReference="@@"', f'name="{a}" valueReference="{vb}"')


def _remove_variable(md: str, name: str) -> str:
    """Remove a parameter's ScalarVariable (our tables list the parameters last, after every output, so
    the ModelStructure's indices stay right: a consistent modelDescription without the variable)."""
    out, n = re.subn(rf'\s*<ScalarVariable name="{re.escape(name)}".*?</ScalarVariable>', "", md, count=1, flags=re.S)
    assert n == 1
    return out


def _run(capsys, fmus_dir, out, *extra, scenario=SETPOINT):
    return run_cli(capsys, ["run", str(scenario), "--stop", "0.01", "--out", str(out), "--fmus", str(fmus_dir),
                            "--quiet", "--no-figures", *extra])


@pytest.fixture
def mine(tmp_path, fmus):  # noqa: F811
    """A copy of our FMU directory, as a user keeps one (``--fmus DIR``)."""
    return Path(shutil.copytree(fmus.dir, tmp_path / "myfmus", ignore=shutil.ignore_patterns("_unzipped")))


# -- identity of our FMUs ---------------------------------------------------------------------------

def test_swapped_value_references_are_refused(tmp_path, capsys, mine):
    """q.x and q.z with swapped value references (the version digest kept): read as they are, the CSV would
    have the values in each other's column; exit 2 naming the variable, no results."""
    _md_edit(mine / "SubmarinePlant.fmu", lambda md: _swap_value_references(md, "q.x", "q.z"))
    rc, _, err = _run(capsys, mine, tmp_path / "out")
    line = one_line(err)
    assert rc == 2 and "SubmarinePlant.fmu" in line and "q.x" in line and "valueReference" in line, line
    assert not (tmp_path / "out").exists()


def test_removed_parameter_is_refused(tmp_path, capsys, mine):
    """vehicle.mass removed from our plant's modelDescription: --set vehicle.overrides.mass=3000 would be
    silently ignored (the runner sets only the variables an FMU has); exit 2."""
    _md_edit(mine / "SubmarinePlant.fmu", lambda md: _remove_variable(md, "vehicle.mass"))
    rc, _, err = _run(capsys, mine, tmp_path / "out", "--set", "vehicle.overrides.mass=3000")
    line = one_line(err)
    assert rc == 2 and "SubmarinePlant.fmu" in line and "variables" in line, line


def test_swapped_controller_files_are_refused(tmp_path, capsys, mine):
    """PDController.fmu and SlidingPDController.fmu swapped: run 'pd' would run the sliding PD under the
    PD's label; exit 2 naming the model the file holds."""
    a, b = mine / "PDController.fmu", mine / "SlidingPDController.fmu"
    a.rename(tmp_path / "x.fmu")
    b.rename(a)
    (tmp_path / "x.fmu").rename(b)
    rc, _, err = _run(capsys, mine, tmp_path / "out")
    line = one_line(err)
    assert rc == 2 and "SlidingPDController" in line and "another FMU under this file name" in line, line


def test_identity_check_accepts_our_build_and_gives_the_same_numbers(tmp_path, capsys, mine, fmus):  # noqa: F811
    """The unedited copy runs and gives the same CSV as the build directory (the check changes nothing)."""
    rc, _, err = _run(capsys, mine, tmp_path / "a")
    assert rc == 0, err
    rc, _, err = _run(capsys, fmus.dir, tmp_path / "b")
    assert rc == 0, err
    for name in ("sliding_pd", "pd"):
        a = np.loadtxt(tmp_path / "a" / f"{name}.csv", delimiter=",", skiprows=1)
        b = np.loadtxt(tmp_path / "b" / f"{name}.csv", delimiter=",", skiprows=1)
        assert np.array_equal(a, b)


# -- scenario values no FMU takes ---------------------------------------------------------------------

def _user_plant_scenario(tmp_path, mine) -> tuple[Path, Path]:
    """A scenario whose runs use a user's plant: our plant FMU without the vehicle.mass parameter."""
    plant = tmp_path / "user" / "MyPlant.fmu"
    plant.parent.mkdir()
    shutil.copyfile(mine / "SubmarinePlant.fmu", plant)
    _md_edit(plant, lambda md: _remove_variable(md, "vehicle.mass"))
    text = SETPOINT.read_text().replace('controller = "pd" ', 'controller = "pd"\nplant = { fmu = "user/MyPlant.fmu" } ', 1)
    text = text.replace('controller = "sliding_pd" ', 'controller = "sliding_pd"\nplant = { fmu = "user/MyPlant.fmu" } ', 1)
    scen = tmp_path / "s.toml"
    scen.write_text(text)
    return scen, plant


def test_an_override_no_fmu_takes_is_an_error(tmp_path, capsys, mine):
    """A user's plant without vehicle.mass: --set vehicle.overrides.mass=3000, which no FMU would take, is
    exit 2 naming the key, the component and its file."""
    scen, plant = _user_plant_scenario(tmp_path, mine)
    assert scen.read_text().count('plant = { fmu = "user/MyPlant.fmu" }') == 2
    rc, _, err = _run(capsys, mine, tmp_path / "out", "--set", "vehicle.overrides.mass=3000", scenario=scen)
    line = one_line(err)
    assert rc == 2 and "vehicle.overrides.mass" in line and "MyPlant.fmu" in line and "vehicle.mass" in line, line


def test_values_a_user_fmu_does_not_take_are_listed(tmp_path, capsys, mine):
    """Without the override the run goes on (the preset's mass is a default, the user's model may not need
    it) and says which values were not taken."""
    scen, plant = _user_plant_scenario(tmp_path, mine)
    rc, _, err = _run(capsys, mine, tmp_path / "out", scenario=scen)
    assert rc == 0, err
    said = [ln for ln in err.splitlines() if "does not take" in ln]
    assert len(said) == 2 and all("vehicle.mass" in ln and "'plant'" in ln and "MyPlant.fmu" in ln for ln in said), err
    assert "run 'pd'" in said[1] and "run 'sliding_pd'" in said[0]


# -- damaged FMUs: validate loads the binary in a child, run refuses before loading ---------------------

def _binary(fmu: Path, edit, model: str | None = None):
    _rewrite(fmu, f"binaries/linux64/{model or fmu.stem}.so", edit)


def _other_shared_object(_data: bytes) -> bytes:
    import _ctypes
    return Path(_ctypes.__file__).read_bytes()      # a complete x86-64 shared object without FMI functions


def _machine_aarch64(data: bytes) -> bytes:
    return data[:18] + (183).to_bytes(2, "little") + data[20:]


def _edit_guid(md: str) -> str:
    return re.sub(r'guid="\{[^}]*\}"', 'guid="{00000000-1111-2222-3333-444444444444}"', md, count=1)


def _edit_config_guid(text: bytes) -> bytes:
    return re.sub(rb"guid=\{[^}]*\}", b"guid={00000000-1111-2222-3333-444444444444}", text)


# case: (damage, what validate says, what run says); every one was "PDController: OK" in validate before
DAMAGES = {
    "binary_truncated_to_1000_bytes": (lambda f: _binary(f, lambda b: b[:1000]), "truncated", "truncated"),
    "binary_truncated_to_half": (lambda f: _binary(f, lambda b: b[: len(b) // 2]), "truncated", "truncated"),
    "binary_empty": (lambda f: _binary(f, lambda b: b""), "not an ELF shared object", "not an ELF"),
    "binary_text": (lambda f: _binary(f, lambda b: b"#!/bin/sh\necho not a library\n" * 40), "not an ELF", "not an ELF"),
    "binary_without_fmi_functions": (lambda f: _binary(f, _other_shared_object), "does not export 34 of the 34",
                                     "does not export"),
    "binary_for_aarch64": (lambda f: _binary(f, _machine_aarch64), "not x86-64", "not x86-64"),
    "guid_edited": (lambda f: _md_edit(f, _edit_guid), "fmi2Instantiate with the modelDescription's GUID", "GUID"),
    "layer_config_guid_edited": (lambda f: _rewrite(f, "resources/subcontact_fmi2c.txt", _edit_config_guid),
                                 "fmi2Instantiate", "subcontact_fmi2c.txt names"),
    "private_package_removed": (lambda f: _rewrite(f, "resources/_subcontact_", lambda b: None, prefix=True),
                                "lacks the private package", "lacks the private package"),
    "value_references_swapped": (lambda f: _md_edit(f, lambda md: _swap_value_references(md, "q.x", "q.z")),
                                 "valueReference", "valueReference"),
}


@pytest.mark.parametrize("case", sorted(DAMAGES))
def test_damaged_fmu_validate_and_run(tmp_path, capsys, mine, case):
    from subcontact.validate import validate_report
    damage, says_validate, says_run = DAMAGES[case]
    fmu = mine / "PDController.fmu"
    damage(fmu)
    problems, _ = validate_report(fmu, model="PDController")
    assert problems and any(says_validate in p for p in problems), problems
    rc, _, err = _run(capsys, mine, tmp_path / "out")
    line = one_line(err)
    assert rc == 2 and "PDController.fmu" in line and says_run in line, (rc, line)
    assert not (tmp_path / "out").exists()


def test_truncated_binary_is_exit_2_not_sigbus(tmp_path, mine):
    """The binary truncated to 1000 bytes killed `run --fmus` with SIGBUS (rc -7); validate said OK."""
    _binary(mine / "PDController.fmu", lambda b: b[:1000])
    r = subprocess.run([sys.executable, "-m", "subcontact", "run", str(SETPOINT), "--stop", "0.01", "--out",
                        str(tmp_path / "out"), "--fmus", str(mine), "--quiet", "--no-figures"],
                       capture_output=True, text=True, timeout=300, cwd=REPO)
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    line = one_line(r.stderr)
    assert "binaries/linux64/PDController.so" in line and "truncated" in line, line
    r = subprocess.run([sys.executable, "-m", "subcontact", "validate", "--fmus", str(mine)],
                       capture_output=True, text=True, timeout=600, cwd=REPO)
    status = dict(ln.split(": ", 1) for ln in r.stdout.splitlines() if ": " in ln and not ln.startswith(" "))
    assert r.returncode == 1 and status["PDController"].startswith("1 problem"), r.stdout + r.stderr
    assert all(status[m] == "OK" for m in status if m != "PDController"), r.stdout


def test_a_user_fmu_with_a_crashing_binary_is_a_message(tmp_path, mine):
    """A user's FMU whose binary passes the static check but crashes when loaded (a library whose
    constructor raises SIGBUS): validate reports the signal from its child process and lives."""
    from subcontact.fmi2c import compile_shared
    from subcontact.fmucheck import FMI2_CS_FUNCTIONS
    from subcontact.validate import validate_report
    src = tmp_path / "crash.c"
    src.write_text("#include <signal.h>\n__attribute__((constructor)) static void boom(void) { raise(SIGBUS); }\n"
                   + "".join(f"__attribute__((visibility(\"default\"))) int {f}(void) {{ return 0; }}\n"
                           for f in FMI2_CS_FUNCTIONS))
    lib = compile_shared(src, "crash")
    fmu = tmp_path / "Crash.fmu"
    shutil.copyfile(mine / "ReferenceGenerator.fmu", fmu)
    _binary(fmu, lambda b: lib.read_bytes(), "ReferenceGenerator")
    problems, _ = validate_report(fmu)
    assert any("crashed the probe process (SIGBUS) while loading the binary" in p for p in problems), problems
