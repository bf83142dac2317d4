"""The thrusters' and sensors' C kernels (core/c/sc_thrusters.c, core/c/sc_sensors.c): the lsq allocation
against scipy.optimize.lsq_linear and the optimality conditions of both of its stages; the sources compile
as plain C99 without Python and, so compiled, give the Python core's numbers bit for bit; the sensors'
noise is the sc_rng stream of the seed."""

from __future__ import annotations

import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog, lsq_linear

import subcontact
from subcontact.core.sensors import MAX_DELAY, SensorError, SensorGroup, Sensors
from subcontact.core.thrusters import Allocator, ThrusterSet, load_thrusters

C_DIR = Path(subcontact.__file__).parent / "core" / "c"
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off", "-O2", "-fno-fast-math"]


def _saturated_commands(t: ThrusterSet, n: int, seed: int) -> list[np.ndarray]:
    """Commands from 0.5 to 3 times each thruster's limit along random directions: most are beyond capability."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        d = rng.normal(size=6)
        out.append(d / np.linalg.norm(d) * rng.uniform(0.5, 3.0) * max(t.f_max) * 4.0)
    return out


def _stage_two_kkt(f, B, w, lo, hi):
    """Smallest violation, over the multipliers mu of the wrench, of the optimality conditions of
    min 1/2 f^T W f subject to B f = B f (the fixed wrench), lo <= f <= hi: r = W f - B^T mu is 0 on the free
    thrusters, >= 0 at the lower limit, <= 0 at the upper. A linear programme in (mu, t): min t with every
    condition violated by at most t (scipy's HiGHS); returned relative to ||W f||."""
    tol = 1e-7 * np.maximum(np.abs(lo), np.abs(hi))
    at_lo, at_hi = f - lo <= tol, hi - f <= tol
    free = ~at_lo & ~at_hi
    Wf = w * f
    rows, rhs = [], []
    for i in range(f.size):          # r_i = Wf_i - B_i^T mu; conditions as  a^T (mu, t) <= b
        if free[i]:
            rows += [np.append(-B[:, i], -1.0), np.append(B[:, i], -1.0)]
            rhs += [-Wf[i], Wf[i]]
        elif at_lo[i]:               # r_i >= -t
            rows.append(np.append(B[:, i], -1.0))
            rhs.append(Wf[i])
        else:                        # r_i <= t
            rows.append(np.append(-B[:, i], -1.0))
            rhs.append(-Wf[i])
    res = linprog(np.append(np.zeros(6), 1.0), A_ub=np.array(rows), b_ub=np.array(rhs),
                  bounds=[(None, None)] * 6 + [(0.0, None)], method="highs")
    assert res.status == 0, res.message
    return float(res.x[-1]) / float(np.linalg.norm(Wf))


@pytest.mark.parametrize("preset", ("rexrov", "bluerov2_heavy"))
@pytest.mark.parametrize("weighted", (False, True))
def test_lsq_allocation_is_scipy_optimum_and_least_weighted_norm(preset, weighted):
    """Stage 1: the wrench within the limits is scipy's lsq_linear optimum (objective equal to 1e-9 relative,
    wrench to 5e-5 N). Stage 2: among the thrusts that make that wrench within the limits, f has the least
    ||W^(1/2) f|| (its KKT conditions hold to 1e-6 of ||W f||); and it does not depend on the history."""
    t = load_thrusters(preset)
    B = t.matrix()
    lo, hi = np.array(t.f_min), np.array(t.f_max)
    rng = np.random.default_rng(5)
    w = rng.uniform(0.5, 2.0, t.n) if weighted else np.ones(t.n)
    q = rng.uniform(0.5, 2.0, 6) if weighted else np.ones(6)
    alloc = Allocator(t, "lsq", thruster_weights=w, dof_weights=q)
    sq = np.sqrt(q)
    worst = {"obj": 0.0, "tau": 0.0, "kkt": 0.0}
    n_sat = 0
    for u in _saturated_commands(t, 60, 7):
        a = alloc.allocate(u)
        f = np.array(a.f)
        assert np.all(f >= lo) and np.all(f <= hi)
        ref = lsq_linear(sq[:, None] * B, sq * u, bounds=(lo, hi), method="bvls", tol=1e-14)
        obj, obj_ref = np.linalg.norm(sq * (B @ f - u)), np.linalg.norm(sq * (B @ ref.x - u))
        assert obj <= obj_ref * (1.0 + 1e-9) + 1e-9
        worst["obj"] = max(worst["obj"], abs(obj - obj_ref) / max(obj_ref, 1.0))
        worst["tau"] = max(worst["tau"], float(np.abs(B @ f - B @ ref.x).max()))
        worst["kkt"] = max(worst["kkt"], _stage_two_kkt(f, B, w, lo, hi))
        n_sat += a.saturated_fraction > 0.0
    assert worst["tau"] < 5e-5, worst
    assert worst["kkt"] < 1e-6, worst
    assert n_sat > 30
    # history independence: the same u after another command gives the same thrusts (to rounding)
    u = _saturated_commands(t, 1, 11)[0]
    f1 = np.array(alloc.allocate(u).f)
    alloc.allocate(-3.0 * u)
    f2 = np.array(alloc.allocate(u).f)
    assert np.abs(f1 - f2).max() < 1e-6 * max(t.f_max)
    print(f"\n[allocation {preset} weighted={weighted}] vs scipy: objective {worst['obj']:.1e} rel, wrench "
          f"{worst['tau']:.1e} N; stage-2 KKT {worst['kkt']:.1e}")


#: RexROV, the realistic loop's PD at t = 3.72 s: thrusters 4 and 7 end at opposite limits whose null-space rows
#: agree to 6 digits (nearly parallel limits in the tie-break's least-distance problem)
U_PARALLEL = (-1137.6416428350078, 5658.660625549629, -1197.5196610350342, -381.09569632482413,
              -1468.7932640218928, 216.03566104243535)


def test_lsq_at_nearly_parallel_limits_allocates_the_least_norm_thrusts():
    """Around U_PARALLEL (400 commands within 1e-9 relative of it, where the LDP's duals were ill conditioned
    and the allocation failed): every one allocates, within the limits, with scipy's wrench and stage-2 KKT."""
    t = load_thrusters("rexrov")
    B = t.matrix()
    lo, hi = np.array(t.f_min), np.array(t.f_max)
    alloc = Allocator(t, "lsq")
    rng = np.random.default_rng(2)
    worst_tau = worst_kkt = 0.0
    for k in range(400):
        u = np.array(U_PARALLEL) * (1.0 + (1e-9 * rng.normal(size=6) if k else 0.0))
        f = np.array(alloc.allocate(u).f)
        assert np.all(f >= lo) and np.all(f <= hi)
        ref = lsq_linear(B, u, bounds=(lo, hi), method="bvls", tol=1e-14)
        worst_tau = max(worst_tau, float(np.abs(B @ f - B @ ref.x).max()))
        if k < 40:
            worst_kkt = max(worst_kkt, _stage_two_kkt(f, B, np.ones(t.n), lo, hi))
    assert worst_tau < 5e-5 and worst_kkt < 1e-6, (worst_tau, worst_kkt)


def test_weighted_pseudo_inverse_and_rank_deficient_set():
    """B_W^+ = W^-1/2 (B W^-1/2)^+ from numpy; a set of rank 3 (three thrusters in one plane): the
    pseudo-inverse still gives the least-squares wrench, and lsq matches scipy."""
    rex = load_thrusters("rexrov")
    w = np.linspace(0.5, 3.0, rex.n)
    a = Allocator(rex, "lsq", thruster_weights=w)
    ref = np.diag(w ** -0.5) @ np.linalg.pinv(rex.matrix() @ np.diag(w ** -0.5))
    assert np.abs(a.B_pinv - ref).max() < 1e-13
    B = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0.5, -0.5, 0.0]])
    t = ThrusterSet(name="planar", B=tuple(map(tuple, B)), f_max=(10.0,) * 3, f_min=(-5.0,) * 3,
                    time_constant=(0.0,) * 3)
    al = Allocator(t, "lsq")
    assert not al.full_rank
    for u in ([3.0, 2.0, 0, 0, 0, 0.1], [30.0, -20.0, 1.0, 0, 0, 5.0]):
        f = np.array(al.allocate(u).f)
        ref = lsq_linear(B, u, bounds=(t.f_min, t.f_max), method="bvls", tol=1e-14)
        assert np.linalg.norm(B @ f - u) <= np.linalg.norm(B @ ref.x - u) + 1e-9


def test_delay_beyond_the_kernel_line_is_named():
    from subcontact.fmu_glue.specs import SENSOR_MAX_DELAY
    assert SENSOR_MAX_DELAY == MAX_DELAY
    Sensors((SensorGroup("f", ("lambda",), delay=MAX_DELAY),))
    with pytest.raises(SensorError, match=f"sensor group 'f': 'delay' must be at most {MAX_DELAY} samples, got 256"):
        Sensors((SensorGroup("f", ("lambda",), delay=256),))


def test_sensor_noise_is_the_sc_rng_stream_of_the_seed():
    """With x = 0, sigma = 1, every step sampled: the outputs are sc_rng's normals for the seed, in order,
    channel by channel (the generator the FMUs share); mean and variance of N(0, 1)."""
    from subcontact.core import _io_c
    s = Sensors((SensorGroup("a", ("x", "y"), noise_std=(1.0, 1.0)),), seed=42)
    st = s.initial_state()
    ys = []
    for _ in range(5000):
        ys.extend(s.measure(st, (0.0, 0.0)))
        s.advance(st, (0.0, 0.0), 1e-3)
    assert ys == _io_c.rng_normals(42, len(ys))
    y = np.array(ys)
    assert abs(y.mean()) < 4.0 / np.sqrt(y.size) and y.std() == pytest.approx(1.0, rel=0.03)


# ------------------------------------------------------------------------------------------------
# The C sources alone: plain C99, no Python headers, the same bits as the Python core
# ------------------------------------------------------------------------------------------------

MAIN_C = r"""
#include <stdio.h>
#include <string.h>
#include "sc_thrusters.h"
#include "sc_sensors.h"

/* stdin: n, method, B (6 x n), f_min, f_max, then k wrenches; stdout: each allocation's f and tau as %a;
   then sensors: 2 groups, seed 9, 300 steps of x_k = (k, -k, 0.5 k), each output as %a */
int main(void)
{
    sc_thr_params p;
    sc_thr_model m;
    sc_thr_warm warm;
    sc_thr_allocation a;
    char msg[512];
    int n, k, i, r;
    memset(&p, 0, sizeof p);
    memset(&warm, 0, sizeof warm);
    if (scanf("%d %d", &n, &p.method) != 2) return 3;
    p.n = n;
    for (r = 0; r < 6; ++r) for (i = 0; i < n; ++i) if (scanf("%la", &p.B[r][i]) != 1) return 3;
    for (i = 0; i < n; ++i) if (scanf("%la", &p.f_min[i]) != 1) return 3;
    for (i = 0; i < n; ++i) if (scanf("%la", &p.f_max[i]) != 1) return 3;
    for (i = 0; i < n; ++i) { p.T[i] = 0.05; p.weight[i] = 1.0; }
    for (r = 0; r < 6; ++r) p.dof_weight[r] = 1.0;
    if (sc_thr_init(&m, &p, msg, sizeof msg) != 0) { printf("init: %s\n", msg); return 4; }
    if (scanf("%d", &k) != 1) return 3;
    while (k-- > 0) {
        double u[6];
        for (r = 0; r < 6; ++r) if (scanf("%la", &u[r]) != 1) return 3;
        if (sc_thr_allocate(&m, &warm, u, &a, msg, sizeof msg) != 0) { printf("alloc: %s\n", msg); return 5; }
        for (i = 0; i < n; ++i) printf("%a ", a.f[i]);
        for (r = 0; r < 6; ++r) printf("%a ", a.tau[r]);
        printf("\n");
    }
    {
        sc_sensors_params sp;
        static sc_sensors_state ss;
        double x[3], y[3];
        memset(&sp, 0, sizeof sp);
        sp.n_groups = 2;
        sp.n_channels[0] = 2; sp.period[0] = 3e-3; sp.delay[0] = 2;
        sp.noise_std[0] = 0.5; sp.noise_std[1] = 0.1; sp.bias[0] = 0.01; sp.quantum[1] = 0.25;
        sp.n_channels[1] = 1; sp.period[1] = 0.0; sp.delay[1] = 0; sp.noise_std[2] = 2.0;
        sp.seed = 9;
        if (sc_sensors_init(&sp, &ss, msg, sizeof msg) != 0) { printf("sensors: %s\n", msg); return 6; }
        for (k = 0; k < 300; ++k) {
            x[0] = k; x[1] = -k; x[2] = 0.5 * k;
            sc_sensors_measure(&sp, &ss, x, y);
            printf("%a %a %a\n", y[0], y[1], y[2]);
            if (sc_sensors_advance(&sp, &ss, x, 1e-3, msg, sizeof msg) != 0) { printf("adv: %s\n", msg); return 7; }
        }
    }
    return 0;
}
"""


def test_c_sources_compile_standalone_and_match_python_bit_for_bit(tmp_path):
    """gcc -std=c99 -Wall -Wextra -Werror -ffp-contract=off on the kernels' sources with no Python include
    path: a C program's RexROV allocations (saturated, lsq) and sensor outputs equal the Python core's bits."""
    cc = shutil.which("gcc")
    if cc is None:
        pytest.skip("gcc is not installed")
    srcs = [C_DIR / f for f in ("sc_thrusters.c", "sc_sensors.c", "sc_rng.c")]
    for s in srcs:        # each file on its own, as an importer compiling the FMU's sources would
        proc = subprocess.run([cc, *CFLAGS, "-c", str(s), "-o", str(tmp_path / (s.stem + ".o"))],
                              capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
    (tmp_path / "main.c").write_text(MAIN_C)
    exe = tmp_path / "kernels"
    proc = subprocess.run([cc, *CFLAGS, "-I", str(C_DIR), str(tmp_path / "main.c"), *map(str, srcs), "-lm",
                           "-o", str(exe)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    t = load_thrusters("rexrov")
    us = _saturated_commands(t, 40, 3)
    hexs = lambda xs: " ".join(float(x).hex() for x in xs)     # noqa: E731
    stdin = (f"{t.n} 2\n" + "\n".join(hexs(row) for row in t.B) + f"\n{hexs(t.f_min)}\n{hexs(t.f_max)}\n"
             + f"{len(us)}\n" + "\n".join(hexs(u) for u in us) + "\n")
    proc = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = proc.stdout.split("\n")
    alloc = Allocator(t, "lsq")
    for u, line in zip(us, lines):
        a = alloc.allocate(u)
        got = [float.fromhex(v) for v in line.split()]
        assert [struct.pack("<d", x) for x in got] == [struct.pack("<d", x) for x in a.f + a.tau]
    s = Sensors((SensorGroup("a", ("x", "y"), period=3e-3, delay=2, noise_std=(0.5, 0.1), bias=(0.01, 0.0),
                             quantum=(0.0, 0.25)),
                 SensorGroup("b", ("z",), noise_std=(2.0,))), seed=9)
    st = s.initial_state()
    for k, line in enumerate(lines[len(us):len(us) + 300]):
        x = (float(k), float(-k), 0.5 * k)
        assert [float.fromhex(v) for v in line.split()] == list(s.measure(st, x)), k
        s.advance(st, x, 1e-3)
