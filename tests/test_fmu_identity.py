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
from conftest_fmu import fmus  # noqa: F401

REPO = Path(__file__).resolve().parent.parent
SETPOINT = REPO / "scenarios" / "paper_setpoint.toml"


def _rewrite(fmu: Path, member: str, edit):
    """Rewrite one member of an FMU archive through ``edit(bytes) -> bytes`` (None: remove it)."""
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for it in zin.infolist():
            data = zin.read(it.filename)
            if it.filename == member or (member.endswith("/") and it.filename.startswith(member)):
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
    """q.x and q.z with swapped value references (the version digest kept): before, the CSV had q.x = 1,
    q.z = 2 (the read values land in the other column); now exit 2 naming the variable."""
    _md_edit(mine / "SubmarinePlant.fmu", lambda md: _swap_value_references(md, "q.x", "q.z"))
    rc, _, err = _run(capsys, mine, tmp_path / "out")
    line = one_line(err)
    assert rc == 2 and "SubmarinePlant.fmu" in line and "q.x" in line and "valueReference" in line, line
    assert not (tmp_path / "out").exists()


def test_removed_parameter_is_refused(tmp_path, capsys, mine):
    """vehicle.mass removed from our plant's modelDescription: before, --set vehicle.overrides.mass=3000
    was silently ignored (the runner sets only the variables an FMU has); now exit 2."""
    _md_edit(mine / "SubmarinePlant.fmu", lambda md: _remove_variable(md, "vehicle.mass"))
    rc, _, err = _run(capsys, mine, tmp_path / "out", "--set", "vehicle.overrides.mass=3000")
    line = one_line(err)
    assert rc == 2 and "SubmarinePlant.fmu" in line and "variables" in line, line


def test_swapped_controller_files_are_refused(tmp_path, capsys, mine):
    """PDController.fmu and SlidingPDController.fmu swapped: before, run 'pd' ran the sliding PD under the
    PD's label; now exit 2 naming the model the file holds."""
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
    """A user's plant without vehicle.mass: --set vehicle.overrides.mass=3000 was silently ignored; now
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
