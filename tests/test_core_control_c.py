"""The controllers' C kernels (core/c/sc_control, sc_reference, sc_supervisor; subcontact.core._control_c).

Independent expectations: the sliding PD's S_qp, S_qF, the sign integrals and u at a chosen second sample
written out by hand from the paper's eqs. (24)-(35) with numpy (scipy's rotation, the hand T^{-1}); the C
sources compiled alone (gcc -std=c99 -Wall -Wextra -Werror, no Python headers) into a small C program whose
numbers equal, bit for bit, those the Python API returns (the one implementation behind both); the FMUs'
value-list sampler equal to the records' path; the Python modules free of the laws' arithmetic.
"""

from __future__ import annotations

import ast
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from subcontact.core import _control_c
from subcontact.core.contact import Wall
from subcontact.core.control import PD, ControllerState, Measurement, PDGains, SlidingPD, SlidingPDGains
from subcontact.core.reference import Profile, Reference
from subcontact.core.supervisor import ApproachPush, ApproachPushGains, SupervisorState

CORE = Path(__file__).resolve().parents[1] / "fmu_src" / "subcontact" / "core"
C_DIR = CORE / "c"
OURS = ("sc_control.c", "sc_reference.c", "sc_supervisor.c")
DEPS = ("sc_kinematics.c", "sc_dynamics.c", "sc_contact.c")          # kplant's kinematics, M_v^{-1} and wall geometry
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-ffp-contract=off", "-fno-fast-math"]

Q0 = (2.0, 0.05, 1.1, 0.08, -0.12, 0.3)
V0 = (0.01, -0.02, 0.05, 0.03, -0.01, 0.02)
Q1 = (2.001, 0.04, 1.12, 0.07, -0.10, 0.31)
V1 = (0.02, -0.01, 0.04, 0.02, 0.01, -0.03)
QD = (2.0, 0.0, 1.5, 0.0, 0.0, 0.0)
QDD = (0.0, 0.0, 0.01, 0.0, 0.0, 0.0)
T0, T1 = 0.0, 0.004
LAM0, LAM1, LAMD = 150.0, 181.5, 170.0


def test_sliding_pd_second_sample_by_hand(rexrov, indep):
    """S_qp = S_p(t1) - S_p(t0) exp(-alpha (t1 - t0)) (24)-(26), S_qF = (t1 - t0)(lambda_1 - lambda_d) (27)-(29),
    the sign integrals, S_vp, S_vF (32), (33), u_q (34) with Q = I - J^T J (20), u = J_v^{-T} u_q (35), on the
    paper's wall (J = e_x), computed here from the equations; the law that computes them is the C kernel."""
    g = SlidingPDGains(M_hat=rexrov.M_hat(), gamma1=0.3, beta=0.2, mu=2.0)
    law = SlidingPD(g, Wall())
    assert isinstance(law.kernel, _control_c.Law) and law.kernel.kind == _control_c.SLIDING_PD
    out0, st = law.output(law.initial_state(), T0, Measurement(Q0, V0, LAM0), QD, QDD, LAMD)
    out1, st = law.output(st, T1, Measurement(Q1, V1, LAM1), QD, QDD, LAMD)

    def S_p(q, v):
        qdot = np.linalg.solve(indep.J_v(q), v)
        return (qdot - np.array(QDD)) + g.sigma * (np.array(q) - np.array(QD))

    dt = T1 - T0
    S_qp = S_p(Q1, V1) - S_p(Q0, V0) * math.exp(-g.alpha * dt)
    S_qF = dt * (LAM1 - LAMD)
    I_p, I_F = dt * np.sign(S_qp), dt * np.sign(S_qF)
    J = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    Q = np.eye(6) - np.outer(J, J)
    S_vp, S_vF = S_qp + g.gamma1 * I_p, S_qF + g.gamma2 * I_F
    Kd = g.k_d * np.array(rexrov.M_hat())
    u_q = (-Kd * (Q @ S_vp - g.beta * J * S_vF) + J * (-LAMD + S_qF)
           + g.gamma2 * J * (math.tanh(g.mu * S_qF) + g.eta * I_F))
    u = np.linalg.solve(indep.J_v(Q1).T, u_q)

    assert out0.S_qp == (0.0,) * 6 and out0.S_qF == 0.0               # S_qp(t0) = 0, S_qF(t0) = 0
    np.testing.assert_allclose(out1.S_qp, S_qp, rtol=1e-12, atol=1e-15)
    assert out1.S_qF == pytest.approx(S_qF, rel=1e-13)
    assert S_qF > 0.0 and np.abs(S_qp).min() > 1e-4                    # every sign integral moves
    np.testing.assert_allclose(st.I_p, I_p, rtol=1e-15)
    assert st.I_F == dt and st.S_F == out1.S_qF and st.k == 2 and st.t0 == T0 and st.t_prev == T1
    np.testing.assert_allclose(out1.u_q, u_q, rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(out1.u, u, rtol=1e-11, atol=1e-9)


def _c_compiler():
    return shutil.which("gcc") or shutil.which("cc")


def _hex(x):
    return float(x).hex()


#: a C program on the kernels alone: the sliding PD, PD, supervisor and reference at fixed inputs, every
#: number printed exactly (%a)
_MAIN = r"""
#include <stdio.h>
#include <string.h>
#include "sc_control.h"
#include "sc_reference.h"
#include "sc_supervisor.h"

static void row(const char *what, const sc_control_output *o)
{
    int i;
    printf("%s", what);
    for (i = 0; i < 6; i++) printf(" %a", o->u[i]);
    for (i = 0; i < 6; i++) printf(" %a", o->u_q[i]);
    for (i = 0; i < 6; i++) printf(" %a", o->S_qp[i]);
    printf(" %a\n", o->S_qF);
}

int main(void)
{
    const double M_hat[6] = {M_HAT};
    const double q0[6] = {Q0_}, v0[6] = {V0_}, q1[6] = {Q1_}, v1[6] = {V1_}, qd[6] = {QD_}, qdd[6] = {QDD_};
    sc_control_wall w = {{1.0, 0.0, 0.0}, 2.0, {0.0, 0.0, 0.0}};
    sc_sliding_pd_gains g = {{0}, 4.0, 0.2, 0.3, 1e-3, 200.0, 5.0, 1000.0, 2.0};
    sc_pd_gains gp = {{0}, 100.0, 20.0, 5.0, 4.0};
    sc_supervisor_gains gs;
    sc_sliding_pd_params p;
    sc_pd_params pp;
    sc_supervisor_params ps;
    sc_control_state s0, s1, s2;
    sc_supervisor_state u0, u1, u2;
    sc_control_input in;
    sc_control_output out;
    sc_reference_params ref;
    double qr[6], qrd[6], lr;
    char msg[256];
    int i;
    memset(&ref, 0, sizeof ref);
    for (i = 0; i < 6; i++) g.M_hat[i] = gp.M_hat[i] = M_hat[i];
    gs.sliding = g;
    gs.k_p_app = 4.0; gs.k_d_app = 4.0; gs.v_far = 0.1; gs.v_contact = 0.02; gs.d_slow = 0.1; gs.lam_on = 20.0;
    gs.lam_off = 5.0; gs.standoff = 0.1; gs.settle_tol = 0.01; gs.t_blend = 2.0; gs.t_force = 0.25;
    gs.tau_bumpless = 0.2; gs.n_on = 1; gs.n_off = 200;
    if (sc_sliding_pd_setup(&p, &g, &w, msg, sizeof msg) || sc_pd_setup(&pp, &gp, &w, msg, sizeof msg)
        || sc_supervisor_setup(&ps, &gs, &w, msg, sizeof msg)) {
        printf("setup: %s\n", msg);
        return 1;
    }
    g.alpha = 0.0;
    if (sc_sliding_pd_setup(&p, &g, &w, msg, sizeof msg) == SC_CONTROL_OK) return 2;
    printf("refused: %s\n", msg);
    g.alpha = 4.0;
    sc_sliding_pd_setup(&p, &g, &w, msg, sizeof msg);
    for (i = 0; i < 6; i++) {
        in.q[i] = q0[i]; in.v[i] = v0[i]; in.q_d[i] = qd[i]; in.q_dot_d[i] = qdd[i];
    }
    in.lambda = LAM0_; in.lambda_d = LAMD_;
    in.n_c[0] = in.n_c[1] = in.n_c[2] = 0.0;   /* no contact normal given: the wall's */
    sc_control_state_init(&s0);
    sc_sliding_pd_output(&p, &s0, T0_, &in, &out, &s1);
    row("spd0", &out);
    sc_pd_output(&pp, &s0, T0_, &in, &out, &s2);
    row("pd0", &out);
    sc_supervisor_state_init(&u0);
    sc_supervisor_output(&ps, &u0, T0_, &in, &out, &u1);            /* lambda > lam_on, n_on = 1: PUSH */
    row("sup0", &out);
    printf("mode %d\n", (int)u1.mode);
    for (i = 0; i < 6; i++) { in.q[i] = q1[i]; in.v[i] = v1[i]; }
    in.lambda = LAM1_;
    sc_sliding_pd_output(&p, &s1, T1_, &in, &out, &s0);
    row("spd1", &out);
    printf("I %a %a %a\n", s0.I_p[0], s0.I_p[5], s0.I_F);
    sc_pd_output(&pp, &s2, T1_, &in, &out, &s0);
    row("pd1", &out);
    sc_supervisor_output(&ps, &u1, T1_, &in, &out, &u2);
    row("sup1", &out);
    ref.q[2].kind = SC_PROFILE_SINUSOID; ref.q[2].value = 1.0; ref.q[2].amplitude = 0.5; ref.q[2].period = 5.0;
    ref.q[2].duration = 1.0;
    ref.q[4].kind = SC_PROFILE_SMOOTH_STEP; ref.q[4].amplitude = 0.2; ref.q[4].t0 = 0.5; ref.q[4].duration = 2.0;
    ref.q[4].period = 1.0;
    for (i = 0; i < 6; i++) if (ref.q[i].kind == 0) { ref.q[i].duration = 1.0; ref.q[i].period = 1.0; }
    ref.lam.value = 170.0; ref.lam.duration = 1.0; ref.lam.period = 1.0;
    sc_reference_eval(&ref, 1.3, qr, qrd, &lr);
    printf("ref %a %a %a %a %a\n", qr[2], qrd[2], qr[4], qrd[4], lr);
    return 0;
}
"""


def _arr(xs):
    return ", ".join(repr(float(x)) for x in xs)


def _python_rows(rexrov):
    """What the C program prints, from the Python API."""
    wall = Wall()
    g = SlidingPDGains(M_hat=rexrov.M_hat(), gamma1=0.3, beta=0.2, mu=2.0)
    sp, pd = SlidingPD(g, wall), PD(PDGains(M_hat=rexrov.M_hat()), wall)
    sup = ApproachPush(ApproachPushGains(M_hat=rexrov.M_hat(), gamma1=0.3, beta=0.2, mu=2.0, n_on=1), wall)
    rows = []

    def row(name, o):
        rows.append(" ".join([name] + [_hex(x) for x in o.u + o.u_q + o.S_qp] + [_hex(o.S_qF)]))

    m0, m1 = Measurement(Q0, V0, LAM0), Measurement(Q1, V1, LAM1)
    o, s1 = sp.output(sp.initial_state(), T0, m0, QD, QDD, LAMD)
    row("spd0", o)
    o, s2 = pd.output(pd.initial_state(), T0, m0, QD, QDD, LAMD)
    row("pd0", o)
    o, u1 = sup.output(sup.initial_state(), T0, m0, QD, QDD, LAMD)
    row("sup0", o)
    rows.append(f"mode {u1.mode}")
    o, s = sp.output(s1, T1, m1, QD, QDD, LAMD)
    row("spd1", o)
    rows.append(f"I {_hex(s.I_p[0])} {_hex(s.I_p[5])} {_hex(s.I_F)}")
    row("pd1", pd.output(s2, T1, m1, QD, QDD, LAMD)[0])
    row("sup1", sup.output(u1, T1, m1, QD, QDD, LAMD)[0])
    P = Profile
    ref = Reference(q=(P(), P(), P(kind="sinusoid", value=1.0, amplitude=0.5, period=5.0), P(),
                       P(kind="smooth_step", amplitude=0.2, t0=0.5, duration=2.0), P()), lam=P(value=170.0))
    q_d, qd_d, lam_d = ref.evaluate(1.3)
    rows.append(" ".join(["ref"] + [_hex(x) for x in (q_d[2], qd_d[2], q_d[4], qd_d[4], lam_d)]))
    return rows


def test_c_sources_compile_alone_and_equal_the_python_api_bit_for_bit(rexrov, tmp_path):
    """The kernels are plain C99: compiled with -Werror and no Python headers into a C program, they print
    the numbers the Python API returns, exactly (the Python core runs the same C)."""
    cc = _c_compiler()
    if cc is None:
        pytest.skip("no C compiler (gcc or cc) on PATH")
    src = _MAIN
    for name, val in (("M_HAT", _arr(rexrov.M_hat())), ("Q0_", _arr(Q0)), ("V0_", _arr(V0)), ("Q1_", _arr(Q1)),
                      ("V1_", _arr(V1)), ("QD_", _arr(QD)), ("QDD_", _arr(QDD)), ("LAM0_", repr(LAM0)),
                      ("LAM1_", repr(LAM1)), ("LAMD_", repr(LAMD)), ("T0_", repr(T0)), ("T1_", repr(T1))):
        src = src.replace(name, val)
    (tmp_path / "main.c").write_text(src)
    objs = []
    for f in OURS + DEPS + ("main.c",):
        path = tmp_path / f if f == "main.c" else C_DIR / f
        obj = tmp_path / (Path(f).stem + ".o")
        cmd = [cc] + STRICT + ["-I", str(C_DIR), "-c", str(path), "-o", str(obj)]
        r = subprocess.run(cmd, capture_output=True, text=True)
        assert r.returncode == 0, f"{' '.join(cmd)}:\n{r.stderr}"
        objs.append(str(obj))
    exe = tmp_path / "kernels"
    r = subprocess.run([cc] + objs + ["-lm", "-o", str(exe)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "refused: gain 'alpha' must be > 0, got 0"
    # %a and float.hex spell the same double differently (0x1.8p+1 vs 0x1.8000000000000p+1): compare values
    got = [[float.fromhex(w) if w.startswith(("0x", "-0x")) else w for w in ln.split()] for ln in lines[1:]]
    want = [[float.fromhex(w) if w.startswith(("0x", "-0x")) else w for w in ln.split()] for ln in _python_rows(rexrov)]
    assert len(got) == len(want)
    for g_row, w_row in zip(got, want):
        assert g_row == w_row, (g_row[0], g_row, w_row)
        assert [math.copysign(1.0, x) for x in g_row if isinstance(x, float)] == \
               [math.copysign(1.0, x) for x in w_row if isinstance(x, float)]      # signed zeros too
    assert "mode 1" in lines


@pytest.mark.parametrize("kind", ["sliding_pd", "pd", "approach_push"])
def test_fmu_sampler_equals_the_records_path(rexrov, kind):
    """The controller FMUs' hot path (Sampler on the value list, state kept in C) gives the numbers of
    law.output on the records, sample for sample; its state leaves and returns as the record."""
    wall = Wall(n=(1.0, 0.3, -0.2), d=1.5, r_c=(0.4, -0.2, 0.3))
    M = rexrov.M_hat()
    law = {"sliding_pd": lambda: SlidingPD(SlidingPDGains(M_hat=M), wall),
           "pd": lambda: PD(PDGains(M_hat=M), wall),
           "approach_push": lambda: ApproachPush(ApproachPushGains(M_hat=M, n_on=3, n_off=3, settle_tol=10.0), wall)}[kind]()
    # value list: q 0-5, v 6-11, lambda 12, q_d 13-18, q_dot_d 19-24, lambda_d 25, u 26-31, S_qp 32-37, S_qF 38,
    # mode 39
    vals = [0.0] * 40
    smp = _control_c.Sampler(law.kernel, range(0, 6), range(6, 12), 12, range(13, 19), range(19, 25), 25, 26,
                             39 if kind == "approach_push" else -1)
    rng = np.random.default_rng(3)
    st = law.initial_state()
    for k in range(60):
        q = tuple(float(x) for x in np.array([1.2, 0.0, 1.0, 0.0, 0.1, 0.0]) + rng.normal(scale=0.05, size=6))
        v = tuple(float(x) for x in rng.normal(scale=0.1, size=6))
        lam = float([100.0, 0.0][(k // 20) % 2] + rng.normal())
        t = k * 1e-3
        vals[0:6], vals[6:12], vals[12] = q, v, lam
        vals[13:19], vals[19:25], vals[25] = QD, QDD, LAMD
        smp.compute(vals, t)
        if k % 5 == 0:                       # the inputs change before doStep: the sample is recomputed
            vals[12] = lam = lam + 1.0
            smp.compute(vals, t)
        smp.commit()
        out, st = law.output(st, t, Measurement(q, v, lam), QD, QDD, LAMD)
        assert vals[26:39] == list(out.u + out.S_qp + (out.S_qF,))
        assert smp.state() == st
        if kind == "approach_push":
            assert vals[39] == float(st.mode)
    assert isinstance(st, SupervisorState if kind == "approach_push" else ControllerState)
    if kind == "approach_push":
        assert st.switches >= 2                            # pushed, backed off, approached and pushed again
    smp.set_state(law.initial_state())
    assert smp.state() == law.initial_state() and not smp.pending


def test_python_modules_hold_no_control_arithmetic():
    """One formula, one place: control.py, reference.py and supervisor.py import no elementary function
    (exp, tanh, sin, cos, sqrt: the laws' arithmetic is sc_control.c, sc_reference.c, sc_supervisor.c)."""
    banned = {"exp", "tanh", "sin", "cos", "tan", "sqrt", "pow"}
    for name in ("control.py", "reference.py", "supervisor.py"):
        tree = ast.parse((CORE / name).read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                assert not {a.name for a in node.names} & banned, (name, node.module)
                assert node.module not in ("math", "cython.cimports.libc.math"), (name, node.module)
                assert not (node.module or "").endswith(("kinematics", "contact")) or \
                    {a.name for a in node.names} <= {"Wall"}, (name, node.module)
            if isinstance(node, ast.Import):
                assert "math" not in {a.name for a in node.names}, name
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "math":
                raise AssertionError(f"{name} calls math.{node.attr}")
