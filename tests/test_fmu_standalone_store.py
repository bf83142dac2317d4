"""What a run builds when no --fmus is given (fmustore.ensure_fmus): standalone FMUs (C, no Python) for this
machine's platform only, rebuilt when stale or of the other kind; Python FMUs with ``kind="python"`` /
``--python``, in their own directory. The default directories are redirected into a temporary one, so the
tests never touch build/fmus."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import pytest

from subcontact.registry import MODELS

pytestmark = pytest.mark.slow   # subcontact run and build in subprocesses, each building FMUs
ROOT = Path(__file__).resolve().parent.parent


def _binaries(fmu: Path) -> set[str]:
    with zipfile.ZipFile(fmu) as z:
        return {n.split("/")[1] for n in z.namelist() if n.startswith("binaries/")}


@pytest.fixture
def store(tmp_path, monkeypatch):
    """fmustore's default directories, one per kind, under tmp_path."""
    from subcontact import fmustore
    dirs = {"standalone": tmp_path / "fmus", "python": tmp_path / "fmus-python"}
    monkeypatch.setattr(fmustore, "default_fmu_dir", lambda kind="standalone": dirs[kind])
    return dirs


def test_the_automatic_build_is_standalone_for_this_platform(store, fmus):  # noqa: F811
    from subcontact.build import fmu_kind, host_platform, standalone_models
    from subcontact.fmustore import ensure_fmus
    assert set(standalone_models()) == set(MODELS)
    got = ensure_fmus(None)
    assert got == store["standalone"]
    for m in MODELS:
        p = got / f"{m}.fmu"
        assert fmu_kind(p) == "standalone", m
        assert _binaries(p) == {host_platform()}, m          # not the cross-compiled ones: fast
    # fresh: nothing rebuilt
    stamps = {m: (got / f"{m}.fmu").stat().st_mtime_ns for m in MODELS}
    ensure_fmus(None)
    assert {m: (got / f"{m}.fmu").stat().st_mtime_ns for m in MODELS} == stamps
    # a Python FMU of the current sources in the standalone directory is stale there: rebuilt standalone
    shutil.copyfile(fmus.path["ReferenceGenerator"], got / "ReferenceGenerator.fmu")
    ensure_fmus(None)
    assert fmu_kind(got / "ReferenceGenerator.fmu") == "standalone"
    assert {m: (got / f"{m}.fmu").stat().st_mtime_ns for m in MODELS if m != "ReferenceGenerator"} == \
        {m: s for m, s in stamps.items() if m != "ReferenceGenerator"}


def test_python_fmus_on_request_in_their_own_directory(store, fmus):  # noqa: F811
    from subcontact.build import fmu_kind
    from subcontact.fmustore import ensure_fmus
    py = store["python"]
    py.mkdir()
    for m in MODELS:
        shutil.copyfile(fmus.path[m], py / f"{m}.fmu")
    # a standalone FMU in the Python FMUs' directory is stale there (it would be kept by a kind-blind check)
    from subcontact.build import FMUS, build_standalone, host_platform
    build_standalone(next(d for d in FMUS if d.model == "ReferenceGenerator"), py, platforms=[host_platform()])
    assert fmu_kind(py / "ReferenceGenerator.fmu") == "standalone"
    stamps = {m: (py / f"{m}.fmu").stat().st_mtime_ns for m in MODELS}
    assert ensure_fmus(None, kind="python") == py
    assert {m: fmu_kind(py / f"{m}.fmu") for m in MODELS} == {m: "python" for m in MODELS}
    assert all((py / f"{m}.fmu").stat().st_mtime_ns == stamps[m] for m in MODELS if m != "ReferenceGenerator")
    assert not store["standalone"].exists()                 # the other kind's directory is not built


def test_a_directory_given_is_used_as_it_is_of_either_kind(store, fmus, tmp_path):  # noqa: F811
    from subcontact.fmustore import ensure_fmus
    assert ensure_fmus(fmus.dir) == fmus.dir                  # Python FMUs, kept
    assert ensure_fmus(fmus.dir, kind="python") == fmus.dir
    assert not store["standalone"].exists() and not store["python"].exists()


def test_run_builds_standalone_and_python_with_the_option(store, fmus, tmp_path, capsys):  # noqa: F811
    import json

    from subcontact import cli
    from subcontact.build import fmu_kind
    args = ["run", str(ROOT / "scenarios" / "paper_setpoint.toml"), "--stop", "0.002", "--quiet", "--no-figures",
            "--run", "sliding_pd"]
    assert cli.main(args + ["--out", str(tmp_path / "res")]) == 0
    assert {fmu_kind(p) for p in store["standalone"].glob("*.fmu")} == {"standalone"}
    # --python: the Python FMUs' directory (filled with the session's Python FMUs: fresh, so nothing is built)
    shutil.copytree(fmus.dir, store["python"])
    assert cli.main(args + ["--out", str(tmp_path / "res-py"), "--python"]) == 0
    for res, kind, where in (("res", "standalone", store["standalone"]), ("res-py", "python", store["python"])):
        used = json.loads((tmp_path / res / "metadata.json").read_text())["fmus"]["sliding_pd"]
        assert {d["kind"] for d in used.values()} == {kind}, res
        assert {Path(d["file"]).parent for d in used.values()} == {where}, res
    a = (tmp_path / "res" / "sliding_pd.csv").read_text().splitlines()
    b = (tmp_path / "res-py" / "sliding_pd.csv").read_text().splitlines()
    assert len(a) == len(b) > 2 and a[0] == b[0]


def test_build_options_of_python_fmus_need_the_python_kind(tmp_path, capsys):
    from subcontact import cli
    from subcontact.build import BuildError, build_all
    rc = cli.main(["build", "--pure", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 2 and "--pure" in err and "--python" in err
    assert not (tmp_path / "x").exists()
    with pytest.raises(BuildError, match="kind='python'"):
        build_all(tmp_path / "y", kind="standalone", pure=True)
    with pytest.raises(BuildError, match="kind must be one of"):
        build_all(tmp_path / "y", kind="c")
