"""Shared fixtures for the core test suite (tests/test_core_*.py).

Helpers that the tests use as *independent* references (rotation matrices from scipy, the Euler-rate
map written out by hand) live here so that no test checks the core against the core.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from subcontact.core.vehicle import load_vehicle


@pytest.fixture(scope="session")
def rexrov():
    return load_vehicle("rexrov")


@pytest.fixture(scope="session")
def bluerov():
    return load_vehicle("bluerov2_heavy")


def R_scipy(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body -> NED rotation R = Rz(psi) Ry(theta) Rx(phi) (intrinsic Z-Y'-X''), from scipy."""
    return Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()


def T_inv_hand(phi: float, theta: float) -> np.ndarray:
    """omega_body = T^{-1}(phi, theta) (phi, theta, psi)_dot, written out (Fossen 2011 eq. (2.28))."""
    cph, sph, cth, sth = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    return np.array([[1.0, 0.0, -sth], [0.0, cph, cth * sph], [0.0, -sph, cth * cph]])


def skew_hand(r) -> np.ndarray:
    x, y, z = r
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


class _Indep:
    """Namespace of independent reference helpers, exposed as the ``indep`` fixture."""

    R = staticmethod(R_scipy)
    T_inv = staticmethod(T_inv_hand)
    skew = staticmethod(skew_hand)

    @staticmethod
    def J_v(q) -> np.ndarray:
        """J_v(q) = diag(R^T, T^{-1}) (paper eq. (2)) from scipy's rotation and the hand T^{-1}."""
        J = np.zeros((6, 6))
        J[0:3, 0:3] = R_scipy(q[3], q[4], q[5]).T
        J[3:6, 3:6] = T_inv_hand(q[3], q[4])
        return J

    @staticmethod
    def flow(q0, v, tau: float) -> np.ndarray:
        """q(tau) for the constant body velocity v: q_dot = J_v(q)^{-1} v, integrated by scipy (DOP853)."""
        from scipy.integrate import solve_ivp
        if tau == 0.0:
            return np.asarray(q0)
        return solve_ivp(lambda _, q: np.linalg.solve(_Indep.J_v(q), v), (0.0, tau), q0, method="DOP853",
                         rtol=1e-13, atol=1e-15).y[:, -1]


@pytest.fixture(scope="session")
def indep():
    return _Indep


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """Our FMUs (subcontact.registry), built once per session by ``subcontact build`` in a fresh process
    and checked to contain their Linux binaries: a conftest_fmu.BuiltFmus (a Path to their directory).

    The one build of the session: every test module that needs FMUs asks for this fixture. Under
    pytest-xdist (``make test``: ``-n 2``) the workers share it: the first to get here builds into the
    session's common temporary directory under a file lock, the others wait for it and take the same
    files (pytest-xdist's documented pattern for a session fixture). Tests read these FMUs and never
    write beside them; each process extracts them into a directory of its own (conftest_fmu.BuiltFmus).
    (A build in a process that has already loaded a pythonfmu FMU must take care to use the installed
    pythonfmu, which subcontact.build does; a separate process keeps the tests honest.)"""
    import conftest_fmu

    out = _shared_build(tmp_path_factory, "fmus", _build_fmus)
    conftest_fmu.UNZIP_ROOT = tmp_path_factory.mktemp("fmus_unzipped")
    return conftest_fmu.BuiltFmus(out)


def _shared_build(tmp_path_factory, name: str, build) -> Path:
    """The directory ``name`` of the session's common temporary directory, made once by ``build(dir)``: under
    pytest-xdist the first worker to get here builds under a file lock, the others wait and take its files."""
    from filelock import FileLock

    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    out, built = shared / name, shared / f"{name}.built"
    with FileLock(str(shared / f"{name}.lock")):
        if not built.is_file():
            build(out)
            built.write_text("ok\n")
    return out


def _build_fmus(out: Path) -> None:
    import shutil
    import subprocess
    import sys
    import zipfile

    from subcontact.registry import MODELS

    if out.exists():
        shutil.rmtree(out)              # a build of this session that failed half-way
    root = Path(__file__).resolve().parent.parent
    r = subprocess.run([sys.executable, "-m", "subcontact", "build", "--python", "--out", str(out)], cwd=root,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, f"subcontact build failed:\n{r.stderr}"
    for m in MODELS:
        with zipfile.ZipFile(out / f"{m}.fmu") as z:
            assert f"binaries/linux64/{m}.so" in z.namelist(), f"{m}.fmu built without its Linux binary"


@pytest.fixture(scope="session")
def standalone_fmus(tmp_path_factory):
    """Our FMUs as `subcontact run` builds them when no --fmus is given (standalone C FMUs for this machine's
    platform; fmustore.ensure_fmus), built once per session in a fresh process, shared by pytest-xdist's
    workers as ``fmus`` is: a conftest_fmu.BuiltFmus. The tests of runs use these; the tests of the Python FMUs
    use ``fmus``."""
    import conftest_fmu

    out = _shared_build(tmp_path_factory, "standalone_fmus", _build_standalone_fmus)
    if conftest_fmu.UNZIP_ROOT is None:
        conftest_fmu.UNZIP_ROOT = tmp_path_factory.mktemp("fmus_unzipped")
    return conftest_fmu.BuiltFmus(out)


def _build_standalone_fmus(out: Path) -> None:
    import shutil
    import subprocess
    import sys

    from subcontact.registry import MODELS

    if out.exists():
        shutil.rmtree(out)              # a build of this session that failed half-way
    code = ("import sys; from subcontact.build import build_all, host_platform; "
            "build_all(sys.argv[1], kind='standalone', platforms=[host_platform()])")
    r = subprocess.run([sys.executable, "-c", code, str(out)], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, f"the standalone build failed:\n{r.stderr}"
    assert all((out / f"{m}.fmu").is_file() for m in MODELS)
