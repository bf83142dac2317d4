"""Process supervision with real processes: an FMU that never returns from doStep (a C ``for(;;)``), or
that kills its process (abort, a NULL dereference, ``_exit``), in `run` and `sweep`; signals sent from
the test. The misbehaving FMU is tests/data_src/c_force_controller.c compiled with -DMISBEHAVE: at its
first doStep at t >= 0.05 s it spins (k_i = 13), aborts (14), segfaults (15) or _exit(3)s (16)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import sysconfig
import time
import zipfile
from pathlib import Path

import pandas as pd
import pytest
from conftest_fmu import fmus  # noqa: F401
from test_plugin import _scenario_without_runs
from test_plugin_c import SRC, _model_description

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def bad_fmu(tmp_path_factory) -> Path:
    import fmpy
    cc = shutil.which((sysconfig.get_config_var("CC") or "cc").split()[0]) or shutil.which("cc")
    assert cc is not None, "no C compiler (cc)"
    d = tmp_path_factory.mktemp("badfmu")
    so = d / "CForceController.so"
    r = subprocess.run([cc, "-shared", "-fPIC", "-O2", "-std=c99", "-DMISBEHAVE", "-Wall", "-Wno-unused-parameter",
                        f"-I{Path(fmpy.__file__).parent / 'c-code'}", str(SRC), "-o", str(so), "-lm"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    fmu = d / "Misbehaving.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", _model_description())
        z.write(so, "binaries/linux64/CForceController.so")
    return fmu


def _scenario(tmp_path: Path, fmu: Path, k_i: float, stop: float = 0.3) -> Path:
    p = tmp_path / f"s_{k_i:g}.toml"
    text = _scenario_without_runs().replace("figures = false", "figures = false")
    p.write_text(text + f"""
[[runs]]
name = "c"
controller = {{ fmu = "{fmu.as_posix()}", parameters = {{ k_i = {k_i!r} }} }}
""")
    import re
    txt = p.read_text()
    txt = re.sub(r"(?m)^stop\s*=.*$", f"stop = {stop!r}", txt, count=1)
    p.write_text(txt)
    return p


def _env(tmp_path: Path) -> dict:
    t = tmp_path / "tmpdir"
    t.mkdir(exist_ok=True)
    return {**os.environ, "TMPDIR": str(t)}


def _ours_in_tmp(tmp_path: Path) -> list[str]:
    return sorted(n for n in os.listdir(tmp_path / "tmpdir") if n.startswith("subcontact-"))


def _children(pid: int) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = Path(f"/proc/{d}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _cli(*args) -> list[str]:
    return [sys.executable, "-m", "subcontact", *args]
