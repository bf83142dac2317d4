"""The plant's C kernel (core/c/sc_*.c through subcontact.core._plant_c): the numbers the Python API gives
against independent expectations, and the C sources as a standalone C99 library (no Python), giving the
same bits as the binding."""

from __future__ import annotations

import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from subcontact.core import kernel_files, _plant_c
from subcontact.core.contact import Wall
from subcontact.core.plant import Plant
from subcontact.core.vehicle import load_vehicle

C_DIR = Path(kernel_files.CORE_DIR) / "c"
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-ffp-contract=off", "-fno-fast-math", "-O2"]


def test_constraint_error_after_steps_is_the_closed_form_solution_of_17():
    """Started 1 mm and 2 mm/s off a tilted wall with a lever arm, the constraint error (varphi,
    varphi_dot) after each communication step is exp(A t) e(0), A = [[0, 1], [-P, -D]] (eq. (17), by
    scipy's matrix exponential): the stepper's closed form and projection, through Plant.step, to 1e-9 of
    the initial error, over 40 steps while thrust acts."""
    veh = load_vehicle("rexrov")
    wall = Wall(n=(1.0, 0.3, -0.2), d=1.5, r_c=(0.4, -0.2, 0.3), P=4.0e4, D=300.0)
    plant = Plant(veh, wall)
    q = np.array([0.0, 0.3, 1.0, 0.1, -0.2, 0.5])
    v = np.array([0.1, -0.05, 0.02, 0.05, 0.02, -0.1])
    x = tuple(q) + tuple(v)
    phi, phid = plant.constraint_error(x)
    x = (x[0] - (phi - 1e-3) / wall.n[0],) + x[1:]          # varphi = 1 mm
    phi, phid = plant.constraint_error(x)
    assert phi == pytest.approx(1e-3, abs=1e-12)
    e0 = np.array([phi, phid])
    A = np.array([[0.0, 1.0], [-wall.P, -wall.D]])
    h, u = 1e-3, (300.0, -200.0, 150.0, 40.0, -30.0, 20.0)
    scale = np.abs(e0) + 1e-3 * np.array([1.0, np.sqrt(wall.P)])
    for k in range(1, 41):
        x = plant.step(x, u, h)
        expected = expm(A * (k * h)) @ e0
        got = np.array(plant.constraint_error(x))
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9 * float(scale.max()))
    assert abs(got[0]) < 0.2 * abs(e0[0])       # it decayed: the comparison is not one of zeros


def test_energy_is_conserved_sliding_on_a_frictionless_wall():
    """Undamped vehicle, no thrust, sliding on a frictionless wall (bilateral): the wall's force
    lambda a does no work (a^T v = varphi_dot = 0) and C_v is skew, so the energy 0.5 v^T M_v v + U(q),
    with U = -W z_G + B z_B computed here from scipy's rotation, stays constant to RK4's accuracy."""
    base = load_vehicle("rexrov")
    from subcontact.core.vehicle import with_overrides
    veh = with_overrides(base, damping_linear=(0.0,) * 6, damping_quadratic=(0.0,) * 6)
    wall = Wall(n=(1.0, 0.0, 0.0), d=2.0)
    plant = Plant(veh, wall)
    M = veh.M_v()
    W, B = veh.weight, veh.buoyancy

    def energy(x):
        q, v = np.asarray(x[:6]), np.asarray(x[6:])
        R = Rotation.from_euler("ZYX", [q[5], q[4], q[3]]).as_matrix()
        zG = q[2] + (R @ np.asarray(veh.r_g))[2]
        zB = q[2] + (R @ np.asarray(veh.r_b))[2]
        return 0.5 * v @ M @ v - W * zG + B * zB

    x = (2.0, 0.0, 1.0, 0.05, -0.03, 0.2, 0.0, 0.3, -0.1, 0.05, 0.0, 0.1)
    phid = plant.constraint_error(x)[1]
    nb = Rotation.from_euler("ZYX", [x[5], x[4], x[3]]).as_matrix().T @ np.asarray(wall.n)
    x = x[:6] + tuple(float(c) for c in np.asarray(x[6:9]) - phid * nb) + x[9:]   # varphi_dot = n_b . v_1 = 0
    assert abs(plant.constraint_error(x)[1]) < 1e-15
    E0 = energy(x)
    kin0 = 0.5 * np.asarray(x[6:]) @ M @ np.asarray(x[6:])
    for _ in range(1000):
        x = plant.step(x, (0.0,) * 6, 1e-3)
    assert abs(plant.constraint_error(x)[0]) < 1e-12
    assert abs(energy(x) - E0) < 1e-10 * kin0
    assert np.linalg.norm(x[6:]) > 0.05            # still moving


def _compile(tmp_path, *extra):
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler")
    return cc


def test_c_sources_compile_standalone_without_python(tmp_path):
    """Every sc_*.c compiles as strict C99 with -Wall -Wextra -Werror -pedantic -ffp-contract=off and no
    include path but its own directory (no Python headers), and the objects need nothing beyond libm
    and the C library."""
    cc = _compile(tmp_path)
    objs = []
    for src in sorted(C_DIR.glob("sc_*.c")):
        obj = tmp_path / (src.stem + ".o")
        r = subprocess.run([cc, *CFLAGS, "-I", str(C_DIR), "-c", str(src), "-o", str(obj)],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        objs.append(obj)
    assert {o.stem for o in objs} >= {"sc_rng", "sc_kinematics", "sc_dynamics", "sc_contact", "sc_current",
                                      "sc_plant"}
    nm = shutil.which("nm")
    if nm:
        undefined = set()
        for o in objs:
            out = subprocess.run([nm, "-u", str(o)], capture_output=True, text=True, check=True).stdout
            undefined |= {ln.split()[-1] for ln in out.splitlines() if ln.strip()}
        own = set()
        for o in objs:
            out = subprocess.run([nm, "--defined-only", str(o)], capture_output=True, text=True, check=True).stdout
            own |= {ln.split()[-1] for ln in out.splitlines() if ln.strip()}
        foreign = undefined - own
        assert not [s for s in foreign if s.startswith(("Py", "_Py"))], foreign
        libm_libc = {"cos", "sin", "tan", "exp", "expm1", "log", "log1p", "pow", "sqrt", "hypot", "atan2",
                     "floor", "memset", "memcpy", "snprintf", "__stack_chk_fail", "tanh", "nearbyint", "vsnprintf",
                     "sincos"}   # GCC fuses cos(x), sin(x) of one x into glibc's sincos (the same values)
        assert foreign <= libm_libc, foreign - libm_libc


_MAIN = r"""
#include <stdio.h>
#include <string.h>
#include "sc_plant.h"
/* reads the Python-built sc_plant_params, E, x, u, h from stdin as raw bytes; prints x(t + h) and the
   outputs there as hexadecimal floats */
int main(void)
{
    sc_plant_params p; double E[7], x[12], u[6], h, y[12], chi, o[16]; int i, active;
    if (fread(&p, sizeof p, 1, stdin) != 1 || fread(E, sizeof E, 1, stdin) != 1 || fread(x, sizeof x, 1, stdin) != 1
        || fread(u, sizeof u, 1, stdin) != 1 || fread(&h, sizeof h, 1, stdin) != 1) return 3;
    active = sc_plant_is_active(&p, E, x, u, h);
    if (sc_plant_step(&p, E, x, u, h, active, y, &chi) != SC_OK) return 4;
    sc_plant_outputs(&p, E, y, u, sc_plant_is_active(&p, E, y, u, h), o);
    for (i = 0; i < 12; ++i) printf("%a\n", y[i]);
    for (i = 0; i < 16; ++i) printf("%a\n", o[i]);
    printf("%a\n", chi);
    return 0;
}
"""


@pytest.mark.parametrize("mode,extra", [("bilateral", {}), ("unilateral", dict(mu_s=0.4, mu_d=0.3)),
                                        ("compliant", dict(mu_s=0.2, mu_d=0.2))])
def test_standalone_c_gives_the_bindings_bits(tmp_path, mode, extra):
    """A C program built from core/c alone (as a standalone FMU is), fed the Python plant's parameter
    struct, steps and outputs bit for bit as Plant.step_env / Plant.outputs do (current accelerating)."""
    cc = _compile(tmp_path)
    (tmp_path / "main.c").write_text(_MAIN)
    exe = tmp_path / "plant_main"
    srcs = [str(p) for p in sorted(C_DIR.glob("sc_*.c"))]
    r = subprocess.run([cc, *CFLAGS, "-I", str(C_DIR), str(tmp_path / "main.c"), *srcs, "-lm", "-o", str(exe)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    from subcontact.core.current import Current
    plant = Plant(load_vehicle("rexrov"), Wall(n=(1.0, 0.1, 0.0), d=2.0, r_c=(0.3, 0.0, 0.1), mode=mode, **extra),
                  current=Current(velocity=(0.2, -0.1, 0.0), sigma=0.05))
    x = (2.0 - 0.3 + 1e-5, 0.0, 1.0, 0.02, -0.01, 0.1, -0.01, 0.02, 0.0, 0.01, 0.0, 0.0)
    u = (400.0, -50.0, 30.0, 10.0, -5.0, 2.0)
    h = 1e-3
    E = plant.environment(None, (0.15, -0.1, 0.0), 40.0, (0.02, 0.01, 0.0))
    blob = plant.kernel.params_bytes() + struct.pack("<7d12d6dd", *E, *x, *u, h)
    out = subprocess.run([str(exe)], input=blob, capture_output=True, check=True).stdout.decode().split()
    got = [float.fromhex(s) for s in out]
    y, env2 = plant.step_env(x, u, h, E)
    o = plant.kernel.outputs(E, y, u, None, h)
    assert got[:12] == list(y)
    assert got[12:28] == list(o)
    assert got[28] == env2[3]
