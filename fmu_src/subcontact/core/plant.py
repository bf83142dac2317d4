"""The constrained vehicle as a system x_dot = f(t, x, u, params) and its communication-step stepper.

State x = (q, v), 12 floats: q = (x, y, z, phi, theta, psi) NED, v = (u, v, w, p, q, r) body frame.
Input u: body-frame thrust wrench (X, Y, Z in N; K, M, N in N m), held over a step.

Right-hand side (paper eqs. (1), (2), (10), (18)):

    q_dot = J_v(q)^{-1} v
    M_v v_dot = u - h_v(q, v) + a(q) lambda,          h_v = C_v(v) v + D_v(v) v + g_v(q)
    lambda = [a^T M_v^{-1} a]^{-1} ( a^T M_v^{-1} (h_v - u) - adot^T v - D varphi_dot - P varphi )   (18)

With lambda from (18) the constraint error obeys varphi'' + D varphi' + P varphi = 0 (17) exactly,
whatever u is. Its roots are s = -252 and -35748 1/s for the paper's P = 9e6, D = 36e3: the system is
stiff in one direction only, and that direction's motion is known in closed form.

Stepper ("constraint-split RK4", derivation in docs/stepper.md): over a step the constraint error
e(tau) = (varphi, varphi_dot) is the closed-form solution of (17) from its value at the step start;
the stabilisation term -D varphi_dot - P varphi in (18) is replaced by the known function
g(tau) = e_1''(tau). What remains is the ideal constrained dynamics plus a known forcing: not stiff.
Classical RK4 integrates it; substeps are shortened only while a constraint mode is excited
(resolution kappa/|s| per significant mode). At the next step the constraint error is measured
again from the state, so integration drift decays through (17) exactly as the paper intends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .contact import V0_MIN, Wall, contact_geometry, contact_geometry_cs, friction_unit_cs, hunt_crossley_cs, \
    restitution_alpha, varphi_tolerance
from .current import Current
from .dynamics import coriolis_vector, damping_vector, restoring_coefficients, restoring_from_down
from .kinematics import euler_rate_matrix_cs, q_dot_rt, rotation, rotation_cs, trig_cs
from .vehicle import VehicleParams, skew

try:
    import cython
except ImportError:  # pure Python without Cython installed
    from . import _cython_pure as cython

if cython.compiled:  # the C library's functions: the same libm calls as Python's math module
    from cython.cimports.libc.math import cos, exp, pow, sin, sqrt
else:
    from math import cos, exp, pow, sin, sqrt

__all__ = ["Plant", "StepperOptions", "ConstraintErrorSolution"]


@dataclass(frozen=True)
class StepperOptions:
    """Numerical options of :meth:`Plant.step`.

    kappa: substep resolution of an excited constraint mode, h_sub <= kappa / |s_i|.
    force_tol: a constraint mode whose contribution to lambda is below this (N) is not resolved.
    h_max: largest RK4 substep (s); the accuracy against Radau is established up to 1e-2 s.
    max_substeps: safety cap on substeps per communication step.
    """

    kappa: float = 0.2
    force_tol: float = 1e-9
    h_max: float = 1e-2
    max_substeps: int = 100000


#: kinds of root pair of s^2 + D s + P = 0 (ConstraintErrorSolution.kind)
FREE, REAL, COMPLEX, REPEATED = 0, 1, 2, 3


class ConstraintErrorSolution:
    """Closed-form solution e(tau) of e1'' + D e1' + P e1 = 0 from e(0) = (e1, e2) (eq. (17)).

    kind REAL: e1 = c1 exp(s1 tau) + c2 exp(s2 tau); COMPLEX: e1 = exp(s1 tau) (c1 cos(s2 tau)
    + c2 sin(s2 tau)) with (s1, s2) = (sigma, omega); REPEATED: e1 = (c1 + c2 tau) exp(s1 tau);
    FREE (P = D = 0): e1 = c1 + c2 tau. ``rate`` is the mode's |s| (REAL: that of s2).
    """

    def __init__(self, P: float, D: float, e1: float, e2: float):
        disc: float = D * D - 4.0 * P
        scale: float = max(D * D, 4.0 * P, 1e-300)
        r: float
        self.P, self.D = P, D
        if P == 0.0 and D == 0.0:
            self.kind, self.s1, self.s2, self.c1, self.c2, self.rate = FREE, 0.0, 0.0, e1, e2, 0.0
        elif disc > 1e-12 * scale:
            r = math.sqrt(disc)
            self.s1, self.s2 = (-D + r) / 2.0, (-D - r) / 2.0
            self.c2 = (e2 - self.s1 * e1) / (self.s2 - self.s1)
            self.c1 = e1 - self.c2
            self.kind, self.rate = REAL, abs(self.s2)
        elif disc < -1e-12 * scale:
            self.s1, self.s2 = -D / 2.0, math.sqrt(-disc) / 2.0
            self.kind, self.c1, self.c2, self.rate = COMPLEX, e1, (e2 - self.s1 * e1) / self.s2, math.sqrt(P)
        else:
            self.s1 = self.s2 = -D / 2.0
            self.kind, self.c1, self.c2, self.rate = REPEATED, e1, e2 - self.s1 * e1, abs(self.s1)

    def at(self, tau: float):
        """(e1, e2) = (varphi, varphi_dot) at tau."""
        s1: float = self.s1
        s2: float = self.s2
        c1: float = self.c1
        c2: float = self.c2
        x1: float; x2: float; ex: float; co: float; si: float
        k = self.kind
        if k == REAL:
            x1 = c1 * exp(s1 * tau)
            x2 = c2 * exp(s2 * tau)
            return x1 + x2, s1 * x1 + s2 * x2
        if k == COMPLEX:
            ex, co, si = exp(s1 * tau), cos(s2 * tau), sin(s2 * tau)
            x1 = ex * (c1 * co + c2 * si)
            return x1, s1 * x1 + ex * s2 * (-c1 * si + c2 * co)
        if k == REPEATED:
            ex = exp(s1 * tau)
            return (c1 + c2 * tau) * ex, (c2 + s1 * (c1 + c2 * tau)) * ex
        return c1 + c2 * tau, c2

    def forcing(self, tau: float) -> float:
        """g(tau) = e1''(tau) = -D e2 - P e1: the stabilisation term of (18) along the solution."""
        e1: float; e2: float
        e1, e2 = self.at(tau)
        return -self.D * e2 - self.P * e1

    def max_substep(self, tau: float, tol: float, kappa: float) -> float:
        """The longest substep that resolves every mode still significant at tau: kappa / |s| for each
        mode whose contribution to e1'' exceeds tol (m/s^2); inf when none does."""
        s1: float = self.s1
        s2: float = self.s2
        e1: float; e2: float
        h: float = math.inf
        k = self.kind
        if k == REAL:
            if abs(self.c1 * s1 * s1) * exp(s1 * tau) > tol:
                h = kappa / -s1
            if abs(self.c2 * s2 * s2) * exp(s2 * tau) > tol:
                h = min(h, kappa / -s2)
        elif k != FREE:
            e1, e2 = self.at(tau)
            if self.P * abs(e1) + self.D * abs(e2) > tol:
                h = kappa / self.rate
        return h


# ----------------------------------------------------------------------------------------------
# The per-stage hot path: module functions on plain numbers (C doubles when compiled, plant.pxd).
# K is the plant's constant tuple (M_v, M_v^-1, D_lin, D_quad, restoring constants, M_v^-1 A, n, d, r_c,
# P, D, flags, fr, cu, co), built once by Plant.__init__; x is the 12-state, u the held 6-input.
# flags: FRICTION | CURRENT | COMPLIANT; fr = (mu_s, mu_d, v_eps, 1/v_s^2) of the friction (F1), (F2);
# cu = (M_RB, M_A, (m_d, r_b)) for the relative-velocity form, m_d = rho V the displaced water's mass and r_b
# the centre of buoyancy (the Froude-Krylov force of an accelerating current); co = (k, n, G, alpha) of the Hunt-Crossley law (HC), G a
# bound of the mobility of any unit wrench at r_c (for the substep length), alpha = alpha(e). With flags = 0 the code is the
# paper's model, operation for operation (bit-identical to the version without these terms).
# E = (V_c,N, V_c,E, V_c,D, chi, A_c,N, A_c,E, A_c,D): the environment of a step, the current at the step's
# start (NED, m/s), the Hunt-Crossley damping chi = alpha(e) / v_0 of the current impact (s/m) and the
# current's acceleration over the step (NED, m/s^2): V_c(t_k + tau) = V_c + A_c tau (_env_at).
# ----------------------------------------------------------------------------------------------

FRICTION, CURRENT, COMPLIANT = 1, 2, 4

def _mat6_vec(M, v):
    """M v for a row-major 36-tuple M and a 6-vector v (plain floats: ~30x faster than numpy at 6x6).

    The local annotations make every number a C double when the module is compiled
    (docs/performance.md); they change nothing in pure Python.
    """
    m0: float; m1: float; m2: float; m3: float; m4: float; m5: float
    m6: float; m7: float; m8: float; m9: float; m10: float; m11: float
    m12: float; m13: float; m14: float; m15: float; m16: float; m17: float
    m18: float; m19: float; m20: float; m21: float; m22: float; m23: float
    m24: float; m25: float; m26: float; m27: float; m28: float; m29: float
    m30: float; m31: float; m32: float; m33: float; m34: float; m35: float
    v0: float; v1: float; v2: float; v3: float; v4: float; v5: float
    (m0, m1, m2, m3, m4, m5, m6, m7, m8, m9, m10, m11, m12, m13, m14, m15, m16, m17,
     m18, m19, m20, m21, m22, m23, m24, m25, m26, m27, m28, m29, m30, m31, m32, m33, m34, m35) = M
    v0, v1, v2, v3, v4, v5 = v
    return (
        m0 * v0 + m1 * v1 + m2 * v2 + m3 * v3 + m4 * v4 + m5 * v5,
        m6 * v0 + m7 * v1 + m8 * v2 + m9 * v3 + m10 * v4 + m11 * v5,
        m12 * v0 + m13 * v1 + m14 * v2 + m15 * v3 + m16 * v4 + m17 * v5,
        m18 * v0 + m19 * v1 + m20 * v2 + m21 * v3 + m22 * v4 + m23 * v5,
        m24 * v0 + m25 * v1 + m26 * v2 + m27 * v3 + m28 * v4 + m29 * v5,
        m30 * v0 + m31 * v1 + m32 * v2 + m33 * v3 + m34 * v4 + m35 * v5,
    )


def _w_ma(MiA, a):
    """(w, m_a): w = M_v^{-1} a = (M_v^{-1} A) n_b (a = A n_b, A = [I; S(r_c)]) and m_a = a^T M_v^{-1} a,
    the constraint's mobility (eq. (18)'s [a^T M_v^{-1} a]); 7 numbers."""
    W0: float; W1: float; W2: float; W3: float; W4: float; W5: float; W6: float; W7: float; W8: float
    W9: float; W10: float; W11: float; W12: float; W13: float; W14: float; W15: float; W16: float
    W17: float
    n0: float; n1: float; n2: float; a3: float; a4: float; a5: float
    W0, W1, W2, W3, W4, W5, W6, W7, W8, W9, W10, W11, W12, W13, W14, W15, W16, W17 = MiA
    n0, n1, n2, a3, a4, a5 = a
    w0 = W0 * n0 + W1 * n1 + W2 * n2
    w1 = W3 * n0 + W4 * n1 + W5 * n2
    w2 = W6 * n0 + W7 * n1 + W8 * n2
    w3 = W9 * n0 + W10 * n1 + W11 * n2
    w4 = W12 * n0 + W13 * n1 + W14 * n2
    w5 = W15 * n0 + W16 * n1 + W17 * n2
    return w0, w1, w2, w3, w4, w5, n0 * w0 + n1 * w1 + n2 * w2 + a3 * w3 + a4 * w4 + a5 * w5


def _xdot(K, E, x, u, g: float, use_g: bool, active: bool):
    """f(x, u): (x_dot (12), lambda, varphi), 14 numbers.

    q_dot = J_v^{-1} v (2);  M_v v_dot = u - h_v + a lambda + |lambda| beta (1), (10), (F1),
    h_v = C_v v + D_v v + g_v; lambda from (18), with the stabilisation term -D varphi_dot - P varphi
    replaced by g if use_g (the constraint-split stepper's closed-form value). Inactive constraint:
    lambda = 0. With friction, (18) becomes lambda (m_a + sgn(lambda) w^T beta) = rhs of (18), solved in
    closed form (sgn(lambda) = sgn(rhs) while m_a - |w^T beta| > 0; beyond, the rigid contact with this
    friction has no solution, Painleve's paradox, and lambda is NaN). With a current (flags & CURRENT),
    h_v = C_RB(nu) nu + C_A(nu_r) nu_r + D(nu_r) nu_r + g - M_A nu_c_dot - tau_FK (_relative_terms,
    core/current.py).
    Compliant contact (flags & COMPLIANT): lambda from (HC), no constraint.
    """
    cph: float; sph: float; cth: float; sth: float; cps: float; sps: float; tth: float
    c0: float; c1: float; c2: float; c3: float; c4: float; c5: float
    d0: float; d1: float; d2: float; d3: float; d4: float; d5: float
    g0: float; g1: float; g2: float; g3: float; g4: float; g5: float
    e0: float; e1: float; e2: float; e3: float; e4: float; e5: float
    a0: float; a1: float; a2: float; a3: float; a4: float; a5: float
    w0: float; w1: float; w2: float; w3: float; w4: float; w5: float
    u0: float; u1: float; u2: float; u3: float; u4: float; u5: float
    phi: float; phid: float; adv: float; m_a: float; lam: float; P: float; D: float; d: float
    flags: int
    M, Mi, lin, quad, gcoef, MiA, n, d, r_c, P, D, flags, fr, cu, co = K
    cph, sph, cth, sth, cps, sps, tth = trig_cs(x[3], x[4], x[5])
    R = rotation_cs(cph, sph, cth, sth, cps, sps)
    v = (x[6], x[7], x[8], x[9], x[10], x[11])
    qd = q_dot_rt(R, euler_rate_matrix_cs(cph, sph, cth, tth), v)
    if flags & CURRENT:
        c0, c1, c2, c3, c4, c5, d0, d1, d2, d3, d4, d5 = _relative_terms(cu, lin, quad, R, v, E)
    else:
        c0, c1, c2, c3, c4, c5 = coriolis_vector(_mat6_vec(M, v), v)
        d0, d1, d2, d3, d4, d5 = damping_vector(lin, quad, v)
    g0, g1, g2, g3, g4, g5 = restoring_from_down(gcoef, R[6], R[7], R[8])
    u0, u1, u2, u3, u4, u5 = u
    # acc = M_v^{-1} (u - h_v)
    e0, e1, e2, e3, e4, e5 = _mat6_vec(Mi, (u0 - (c0 + d0 + g0), u1 - (c1 + d1 + g1), u2 - (c2 + d2 + g2),
                                            u3 - (c3 + d3 + g3), u4 - (c4 + d4 + g4), u5 - (c5 + d5 + g5)))
    phi, phid, a0, a1, a2, a3, a4, a5, adv = contact_geometry_cs(n, d, r_c, x[0], x[1], x[2], v, R)
    if flags & COMPLIANT:
        lam = hunt_crossley_cs(co[0], co[1], phi, phid, E[3])
        if lam == 0.0:
            return qd[0], qd[1], qd[2], qd[3], qd[4], qd[5], e0, e1, e2, e3, e4, e5, 0.0, phi
        return _contact_accel(Mi, MiA, fr, r_c, flags, qd, (e0, e1, e2, e3, e4, e5), (a0, a1, a2, a3, a4, a5),
                              phid, v, 0.0, lam, phi)
    if not active:
        return qd[0], qd[1], qd[2], qd[3], qd[4], qd[5], e0, e1, e2, e3, e4, e5, 0.0, phi
    if not use_g:
        g = -D * phid - P * phi
    if flags & FRICTION:
        return _contact_accel(Mi, MiA, fr, r_c, flags, qd, (e0, e1, e2, e3, e4, e5), (a0, a1, a2, a3, a4, a5),
                              phid, v, g - adv, 0.0, phi)
    w0, w1, w2, w3, w4, w5, m_a = _w_ma(MiA, (a0, a1, a2, a3, a4, a5))
    lam = (-(a0 * e0 + a1 * e1 + a2 * e2 + a3 * e3 + a4 * e4 + a5 * e5) - adv + g) / m_a
    return (qd[0], qd[1], qd[2], qd[3], qd[4], qd[5], e0 + w0 * lam, e1 + w1 * lam, e2 + w2 * lam,
            e3 + w3 * lam, e4 + w4 * lam, e5 + w5 * lam, lam, phi)


def _relative_terms(cu, lin, quad, R, v, E):
    """(C v-terms, D v-terms) of the relative-velocity form (core/current.py; Fossen 2011 eq. (8.1)):
    C_RB(nu) nu + C_A(nu_r) nu_r - M_A nu_c_dot - tau_FK and D(nu_r) nu_r, nu_c = (R^T V_c, 0),
    nu_c_dot = (R^T A_c - omega x nu_c, 0), tau_FK = m_d (R^T A_c, r_b x R^T A_c) (the Froude-Krylov force
    of the accelerating water at the centre of buoyancy; 0 for a current constant in NED)."""
    r0: float; r1: float; r2: float; r3: float; r4: float; r5: float; r6: float; r7: float; r8: float
    cn: float; ce: float; cd: float; b0: float; b1: float; b2: float; f0: float; f1: float; f2: float
    an: float; ae: float; ad: float; md: float; rx: float; ry: float; rz: float
    v0: float; v1: float; v2: float; p: float; q: float; r: float
    c0: float; c1: float; c2: float; c3: float; c4: float; c5: float
    k0: float; k1: float; k2: float; k3: float; k4: float; k5: float
    m0: float; m1: float; m2: float; m3: float; m4: float; m5: float
    MRB, MA, fk = cu
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
    cn, ce, cd = E[0], E[1], E[2]
    v0, v1, v2, p, q, r = v
    b0 = r0 * cn + r3 * ce + r6 * cd      # nu_c = R^T V_c
    b1 = r1 * cn + r4 * ce + r7 * cd
    b2 = r2 * cn + r5 * ce + r8 * cd
    vr = (v0 - b0, v1 - b1, v2 - b2, p, q, r)
    c0, c1, c2, c3, c4, c5 = coriolis_vector(_mat6_vec(MRB, v), v)
    k0, k1, k2, k3, k4, k5 = coriolis_vector(_mat6_vec(MA, vr), vr)
    an, ae, ad = E[4], E[5], E[6]
    if an == 0.0 and ae == 0.0 and ad == 0.0:      # a current constant in NED: nu_c_dot = -omega x nu_c
        m0, m1, m2, m3, m4, m5 = _mat6_vec(MA, (q * b2 - r * b1, r * b0 - p * b2, p * b1 - q * b0, 0.0, 0.0, 0.0))
    else:
        f0 = r0 * an + r3 * ae + r6 * ad      # R^T A_c
        f1 = r1 * an + r4 * ae + r7 * ad
        f2 = r2 * an + r5 * ae + r8 * ad
        m0, m1, m2, m3, m4, m5 = _mat6_vec(MA, (q * b2 - r * b1 - f0, r * b0 - p * b2 - f1, p * b1 - q * b0 - f2,
                                                0.0, 0.0, 0.0))
        md, rx, ry, rz = fk
        m0, m1, m2 = m0 - md * f0, m1 - md * f1, m2 - md * f2
        m3, m4, m5 = m3 - md * (ry * f2 - rz * f1), m4 - md * (rz * f0 - rx * f2), m5 - md * (rx * f1 - ry * f0)
    d = damping_vector(lin, quad, vr)
    return (c0 + k0 + m0, c1 + k1 + m1, c2 + k2 + m2, c3 + k3 + m3, c4 + k4 + m4, c5 + k5 + m5,
            d[0], d[1], d[2], d[3], d[4], d[5])


def _contact_accel(Mi, MiA, fr, r_c, flags, qd, e, a, phid: float, v, rhs: float, lam: float,
                   phi: float):
    """x_dot with a contact force: v_dot = e + w lambda + |lambda| M_v^{-1} beta (w = M_v^{-1} a).

    Rigid (lam == 0 on entry): lambda from (18) with friction, lambda = rhs' / (m_a + sgn(rhs') w^T beta),
    rhs' = rhs - a^T e (rhs = g - adot^T v). Compliant: lam given by (HC)."""
    e0: float; e1: float; e2: float; e3: float; e4: float; e5: float
    a0: float; a1: float; a2: float; a3: float; a4: float; a5: float
    w0: float; w1: float; w2: float; w3: float; w4: float; w5: float
    b0: float; b1: float; b2: float; b3: float; b4: float; b5: float
    p0: float; p1: float; p2: float; p3: float; p4: float; p5: float
    m_a: float; kf: float; den: float; al: float; s: float; num: float
    e0, e1, e2, e3, e4, e5 = e
    a0, a1, a2, a3, a4, a5 = a
    w0, w1, w2, w3, w4, w5, m_a = _w_ma(MiA, a)
    if flags & FRICTION:
        b0, b1, b2, b3, b4, b5, s = friction_unit_cs(fr, r_c, a0, a1, a2, phid, v)
        p0, p1, p2, p3, p4, p5 = _mat6_vec(Mi, (b0, b1, b2, b3, b4, b5))
    else:
        p0 = p1 = p2 = p3 = p4 = p5 = 0.0
        b0 = b1 = b2 = b3 = b4 = b5 = 0.0
    if not flags & COMPLIANT:
        kf = w0 * b0 + w1 * b1 + w2 * b2 + w3 * b3 + w4 * b4 + w5 * b5
        num = rhs - (a0 * e0 + a1 * e1 + a2 * e2 + a3 * e3 + a4 * e4 + a5 * e5)
        den = m_a + kf if num >= 0.0 else m_a - kf
        lam = num / den if den > 1e-2 * m_a else math.nan
    al = abs(lam)
    return (qd[0], qd[1], qd[2], qd[3], qd[4], qd[5], e0 + w0 * lam + p0 * al, e1 + w1 * lam + p1 * al,
            e2 + w2 * lam + p2 * al, e3 + w3 * lam + p3 * al, e4 + w4 * lam + p4 * al, e5 + w5 * lam + p5 * al,
            lam, phi)


def _outputs(K, E, x, u, active: bool):
    """Plant.outputs on plain numbers: q_dot (6), lambda, varphi, F_c^(0) (6), friction force magnitude, slip
    speed (16 numbers), from one _xdot and one _contact_out at (x, u)."""
    f = _xdot(K, E, x, u, 0.0, False, active)
    c = _contact_out(K, x, f[12])
    return (f[0], f[1], f[2], f[3], f[4], f[5], f[12], f[13], c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7])


def _axpy12(x, h: float, k):
    """x + h k over the 12 state components (k: a 14-number _xdot result; its last two are ignored)."""
    x0: float; x1: float; x2: float; x3: float; x4: float; x5: float
    x6: float; x7: float; x8: float; x9: float; x10: float; x11: float
    k0: float; k1: float; k2: float; k3: float; k4: float; k5: float
    k6: float; k7: float; k8: float; k9: float; k10: float; k11: float; k12: float; k13: float
    x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11 = x
    k0, k1, k2, k3, k4, k5, k6, k7, k8, k9, k10, k11, k12, k13 = k
    return (x0 + h * k0, x1 + h * k1, x2 + h * k2, x3 + h * k3, x4 + h * k4, x5 + h * k5,
            x6 + h * k6, x7 + h * k7, x8 + h * k8, x9 + h * k9, x10 + h * k10, x11 + h * k11)


def _env_at(E, tau: float):
    """E with the current moved on to tau into the step: V_c + A_c tau (the current linear between the
    communication points, so continuous in time)."""
    return (E[0] + E[4] * tau, E[1] + E[5] * tau, E[2] + E[6] * tau, E[3], E[4], E[5], E[6])


def _rk4_at(K, E, tau: float, x, u, hs: float, g1: float, g2: float, g4: float, use_g: bool, active: bool):
    """_rk4 for the substep [tau, tau + hs] of a step whose environment is E (the current at each stage's
    time when there is one)."""
    flags: int = K[11]
    if flags & CURRENT:
        return _rk4(K, _env_at(E, tau), _env_at(E, tau + 0.5 * hs), _env_at(E, tau + hs), x, u, hs, g1, g2, g4,
                    use_g, active)
    return _rk4(K, E, E, E, x, u, hs, g1, g2, g4, use_g, active)


def _rk4(K, E1, E2, E4, x, u, hs: float, g1: float, g2: float, g4: float, use_g: bool, active: bool):
    """One classical RK4 substep of length hs of the split system: x + hs/6 (k1 + 2 k2 + 2 k3 + k4), with
    the closed-form forcing g1, g2, g4 and the environment E1, E2, E4 at the substep's start, middle and
    end (docs/stepper.md)."""
    hh: float = 0.5 * hs
    h6: float = hs / 6.0
    x0: float; x1: float; x2: float; x3: float; x4: float; x5: float
    x6: float; x7: float; x8: float; x9: float; x10: float; x11: float
    a0: float; a1: float; a2: float; a3: float; a4: float; a5: float
    a6: float; a7: float; a8: float; a9: float; a10: float; a11: float; a12: float; a13: float
    b0: float; b1: float; b2: float; b3: float; b4: float; b5: float
    b6: float; b7: float; b8: float; b9: float; b10: float; b11: float; b12: float; b13: float
    c0: float; c1: float; c2: float; c3: float; c4: float; c5: float
    c6: float; c7: float; c8: float; c9: float; c10: float; c11: float; c12: float; c13: float
    d0: float; d1: float; d2: float; d3: float; d4: float; d5: float
    d6: float; d7: float; d8: float; d9: float; d10: float; d11: float; d12: float; d13: float
    k1 = _xdot(K, E1, x, u, g1, use_g, active)
    k2 = _xdot(K, E2, _axpy12(x, hh, k1), u, g2, use_g, active)
    k3 = _xdot(K, E2, _axpy12(x, hh, k2), u, g2, use_g, active)
    k4 = _xdot(K, E4, _axpy12(x, hs, k3), u, g4, use_g, active)
    x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11 = x
    a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13 = k1
    b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10, b11, b12, b13 = k2
    c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11, c12, c13 = k3
    d0, d1, d2, d3, d4, d5, d6, d7, d8, d9, d10, d11, d12, d13 = k4
    return (x0 + h6 * (a0 + 2.0 * (b0 + c0) + d0), x1 + h6 * (a1 + 2.0 * (b1 + c1) + d1),
            x2 + h6 * (a2 + 2.0 * (b2 + c2) + d2), x3 + h6 * (a3 + 2.0 * (b3 + c3) + d3),
            x4 + h6 * (a4 + 2.0 * (b4 + c4) + d4), x5 + h6 * (a5 + 2.0 * (b5 + c5) + d5),
            x6 + h6 * (a6 + 2.0 * (b6 + c6) + d6), x7 + h6 * (a7 + 2.0 * (b7 + c7) + d7),
            x8 + h6 * (a8 + 2.0 * (b8 + c8) + d8), x9 + h6 * (a9 + 2.0 * (b9 + c9) + d9),
            x10 + h6 * (a10 + 2.0 * (b10 + c10) + d10), x11 + h6 * (a11 + 2.0 * (b11 + c11) + d11))


def _project(K, x, e1: float, e2: float):
    """Put (varphi, varphi_dot) on their closed-form values e(h), in the M_v metric.

    The quadrature error of the forcing acts on v along w = M_v^{-1} a (and on q along
    J_v^{-1} w); correcting along those directions removes it without touching the motion
    the constraint does not see: q += J_v^{-1} w (e1 - varphi)/m_a, then, at the corrected pose
    (a depends on q), v += w (e2 - a.v)/m_a.
    """
    cph: float; sph: float; cth: float; sth: float; cps: float; sps: float; tth: float
    a0: float; a1: float; a2: float; a3: float; a4: float; a5: float
    w0: float; w1: float; w2: float; w3: float; w4: float; w5: float
    x0: float; x1: float; x2: float; x3: float; x4: float; x5: float
    x6: float; x7: float; x8: float; x9: float; x10: float; x11: float
    q0: float; q1: float; q2: float; q3: float; q4: float; q5: float
    phi: float; phid: float; adv: float; m_a: float; dq: float; dv: float; d: float
    M, Mi, lin, quad, gcoef, MiA, n, d, r_c, P, D, flags, fr, cu, co = K
    x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11 = x
    v = (x6, x7, x8, x9, x10, x11)
    cph, sph, cth, sth, cps, sps, tth = trig_cs(x3, x4, x5)
    R = rotation_cs(cph, sph, cth, sth, cps, sps)
    phi, phid, a0, a1, a2, a3, a4, a5, adv = contact_geometry_cs(n, d, r_c, x0, x1, x2, v, R)
    w0, w1, w2, w3, w4, w5, m_a = _w_ma(MiA, (a0, a1, a2, a3, a4, a5))
    q0, q1, q2, q3, q4, q5 = q_dot_rt(R, euler_rate_matrix_cs(cph, sph, cth, tth), (w0, w1, w2, w3, w4, w5))
    dq = (e1 - phi) / m_a
    x0, x1, x2, x3, x4, x5 = x0 + dq * q0, x1 + dq * q1, x2 + dq * q2, x3 + dq * q3, x4 + dq * q4, x5 + dq * q5
    cph, sph, cth, sth, cps, sps, tth = trig_cs(x3, x4, x5)
    R = rotation_cs(cph, sph, cth, sth, cps, sps)
    phi, phid, a0, a1, a2, a3, a4, a5, adv = contact_geometry_cs(n, d, r_c, x0, x1, x2, v, R)
    w0, w1, w2, w3, w4, w5, m_a = _w_ma(MiA, (a0, a1, a2, a3, a4, a5))
    dv = (e2 - phid) / m_a
    return (x0, x1, x2, x3, x4, x5,
            x6 + dv * w0, x7 + dv * w1, x8 + dv * w2, x9 + dv * w3, x10 + dv * w4, x11 + dv * w5)


def _wrench(K, x, lam: float):
    """F_c^(0) at x for the contact force lam (eq. (9)); see Plant.contact_wrench_inertial."""
    cph: float; sph: float; cth: float; sth: float; cps: float; sps: float; tth: float
    cph, sph, cth, sth, cps, sps, tth = trig_cs(x[3], x[4], x[5])
    return _wrench_R(K[6], K[8], rotation_cs(cph, sph, cth, sth, cps, sps), lam)


def _wrench_R(n, r_c, R, lam: float):
    """F_c^(0) = (n lambda, (R r_c) x n lambda) from the wall's n, r_c and R (row-major 9-tuple)."""
    nx: float; ny: float; nz: float; cx: float; cy: float; cz: float
    r0: float; r1: float; r2: float; r3: float; r4: float; r5: float; r6: float; r7: float; r8: float
    nx, ny, nz = n
    cx, cy, cz = r_c
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
    rx = r0 * cx + r1 * cy + r2 * cz
    ry = r3 * cx + r4 * cy + r5 * cz
    rz = r6 * cx + r7 * cy + r8 * cz
    return (nx * lam, ny * lam, nz * lam,
            (ry * nz - rz * ny) * lam, (rz * nx - rx * nz) * lam, (rx * ny - ry * nx) * lam)


def _contact_out(K, x, lam: float):
    """(F_c^(0) (6), friction force magnitude, slip speed s) at x for the normal force lam: the wall's
    wrench on the vehicle in NED, normal (eq. (9)) plus friction (F1) at the contact point."""
    cph: float; sph: float; cth: float; sth: float; cps: float; sps: float; tth: float
    phi: float; phid: float; adv: float; nb0: float; nb1: float; nb2: float; m0: float; m1: float; m2: float
    b0: float; b1: float; b2: float; b3: float; b4: float; b5: float; s: float; al: float; d: float
    r0: float; r1: float; r2: float; r3: float; r4: float; r5: float; r6: float; r7: float; r8: float
    fx: float; fy: float; fz: float; rx: float; ry: float; rz: float; cx: float; cy: float; cz: float
    M, Mi, lin, quad, gcoef, MiA, n, d, r_c, P, D, flags, fr, cu, co = K
    cph, sph, cth, sth, cps, sps, tth = trig_cs(x[3], x[4], x[5])
    R = rotation_cs(cph, sph, cth, sth, cps, sps)
    if not flags & FRICTION:
        fx, fy, fz, rx, ry, rz = _wrench_R(n, r_c, R, lam)
        return fx, fy, fz, rx, ry, rz, 0.0, 0.0
    v = (x[6], x[7], x[8], x[9], x[10], x[11])
    phi, phid, nb0, nb1, nb2, m0, m1, m2, adv = contact_geometry_cs(n, d, r_c, x[0], x[1], x[2], v, R)
    b0, b1, b2, b3, b4, b5, s = friction_unit_cs(fr, r_c, nb0, nb1, nb2, phid, v)
    al = abs(lam)
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
    # force n lambda + R t |lambda| (NED), moment (R r_c) x force
    fx = n[0] * lam + (r0 * b0 + r1 * b1 + r2 * b2) * al
    fy = n[1] * lam + (r3 * b0 + r4 * b1 + r5 * b2) * al
    fz = n[2] * lam + (r6 * b0 + r7 * b1 + r8 * b2) * al
    cx, cy, cz = r_c
    rx = r0 * cx + r1 * cy + r2 * cz
    ry = r3 * cx + r4 * cy + r5 * cz
    rz = r6 * cx + r7 * cy + r8 * cz
    return (fx, fy, fz, ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx,
            al * sqrt(b0 * b0 + b1 * b1 + b2 * b2), s)


def _stiff_substep(K, E, x, u, g: float, use_g: bool, active: bool, rest: float, kappa: float) -> float:
    """The longest substep that resolves the friction's regularised sticking (rate mu_s |lambda| G / v_eps)
    and a compliant contact (rate sqrt(G dlambda/ddelta) + G chi k delta^n) over the remaining rest of
    the step: kappa / rate; inf when neither is present. G bounds the mobility of a unit wrench at r_c."""
    phi: float; phid: float; m_a: float; delta: float; kn: float; rate: float; lam: float; h: float
    k: float; ne: float; G: float; chi: float; app: float
    flags: int = K[11]
    co = K[14]
    G = co[2]
    h = math.inf
    lam = 0.0
    if flags & COMPLIANT:
        phi, phid, m_a = _constraint_error(K, x)
        app = -phid if phid < 0.0 else 0.0
        delta = (-phi if phi < 0.0 else 0.0) + app * rest
        if delta > 0.0:
            k, ne, chi = co[0], co[1], E[3]
            kn = ne * k * pow(delta, ne - 1.0) * (1.0 + chi * app)
            rate = sqrt(G * kn) + G * chi * k * pow(delta, ne)
            h = kappa / rate
            lam = k * pow(delta, ne) * (1.0 + chi * app)
    if flags & FRICTION and (active or flags & COMPLIANT):
        lam = max(lam, abs(_xdot(K, E, x, u, g, use_g, active)[12]))
        if lam > 0.0:
            fr = K[12]
            h = min(h, kappa * fr[2] / (fr[0] * lam * G))
    return h


def _constraint_error(K, x):
    """(varphi, varphi_dot, m_a) at x (eqs. (6), (8), (18))."""
    a0: float; a1: float; a2: float; a3: float; a4: float; a5: float
    phi: float; phid: float; adv: float; d: float
    cph: float; sph: float; cth: float; sth: float; cps: float; sps: float; tth: float
    M, Mi, lin, quad, gcoef, MiA, n, d, r_c, P, D, flags, fr, cu, co = K
    cph, sph, cth, sth, cps, sps, tth = trig_cs(x[3], x[4], x[5])
    phi, phid, a0, a1, a2, a3, a4, a5, adv = contact_geometry_cs(
        n, d, r_c, x[0], x[1], x[2], (x[6], x[7], x[8], x[9], x[10], x[11]), rotation_cs(cph, sph, cth, sth, cps, sps))
    return phi, phid, _w_ma(MiA, (a0, a1, a2, a3, a4, a5))[6]


@cython.cclass
class _Constants:
    """Plant._K held for the hot functions: compiled, unboxed once into the C struct plant.pxd declares
    (consts), so that a call from Python does not convert the tuple each time; pure Python, the tuple."""

    def __init__(self, K):
        self.K = K

    def step(self, S, E, x, u, h: float, active: bool):
        return _step(self.K, S, E, x, u, h, active)

    def step_chi(self, S, E, x, u, h: float, active: bool):
        return _step_chi(self.K, S, E, x, u, h, active)

    def outputs(self, E, x, u, active: bool):
        return _outputs(self.K, E, x, u, active)


class Plant:
    """Constrained 6-DOF vehicle (paper Sec. 2). Pure: no FMI, no I/O, no hidden state.

    ``rhs(x, u)`` is f(x, u); ``step(x, u, h)`` advances one communication step with u held;
    ``contact_force(x, u)`` is lambda (N, > 0: the wall pushes the vehicle); ``outputs(x, u)`` is
    everything the FMU reports at (x, u) from one evaluation of the pose.

    Beyond the paper (docs/physics.md): friction at the contact point (Wall.mu_s, mu_d, v_eps,
    v_stribeck), the compliant Hunt-Crossley contact (Wall.mode = "compliant") and an ocean current
    (``current``). What varies over a run, the current's value and the impact damping chi of (HC), is the
    environment ``env`` = (V_c,N, V_c,E, V_c,D, chi) that the caller holds and passes per step
    (:meth:`environment`); by default the constant current and the chi of an impact at V0_MIN.

    Hot path: the module functions above, on plain numbers, with the constants precomputed here:
    M_v, M_v^{-1}, the restoring-force constants and the constant factor of the constraint direction,
    a = A n_b with A = [I; S(r_c)] (6x3), so w = M_v^{-1} a = (M_v^{-1} A) n_b.
    """

    def __init__(self, vehicle: VehicleParams, wall: Wall | None = None,
                 options: StepperOptions | None = None, current: Current | None = None):
        self.vehicle = vehicle
        self.wall = wall if wall is not None else Wall()
        self.options = options if options is not None else StepperOptions()
        self.current = current if current is not None else Current()
        M = vehicle.M_v()
        self.M = M
        self.M_inv = np.linalg.inv(M)
        wall = self.wall
        A = np.vstack([np.eye(3), skew(wall.r_c)])
        flags = 0
        if wall.friction and wall.mode != "none":
            flags |= FRICTION
        if self.current.active:
            flags |= CURRENT
        if wall.mode == "compliant":
            flags |= COMPLIANT
        self.flags = flags
        #: bound of the mobility of a unit wrench (t, r_c x t) at the contact point: |M_v^-1| (1 + |r_c|^2)
        G = float(np.linalg.eigvalsh(self.M_inv)[-1]) * (1.0 + sum(c * c for c in wall.r_c))
        self.alpha = restitution_alpha(wall.restitution)
        self._K = (tuple(float(x) for x in M.ravel()), tuple(float(x) for x in self.M_inv.ravel()),
                   tuple(vehicle.damping_linear), tuple(vehicle.damping_quadratic),
                   restoring_coefficients(vehicle.weight, vehicle.buoyancy, vehicle.r_g, vehicle.r_b),
                   tuple(float(x) for x in (self.M_inv @ A).ravel()), wall.n, wall.d, wall.r_c, wall.P, wall.D,
                   flags, (wall.mu_s, wall.mu_d, wall.v_eps, 1.0 / (wall.v_stribeck * wall.v_stribeck)),
                   (tuple(float(x) for x in vehicle.M_RB().ravel()), tuple(float(x) for x in vehicle.M_A().ravel()),
                    (vehicle.rho * vehicle.volume,) + tuple(float(c) for c in vehicle.r_b)),
                   (wall.k, wall.exponent, G, self.alpha))
        self._C = _Constants(self._K)
        opts = self.options
        self._S = (opts.kappa, opts.force_tol, opts.h_max, opts.max_substeps)
        self._mode = wall.mode
        #: whether the constraint acts when that does not depend on the state (bilateral: always; none and
        #: compliant: never, the compliant force is not a constraint); None: unilateral, decided per state
        self.constant_active = {"bilateral": True, "none": False, "compliant": False}.get(wall.mode)
        self._E = self.current.velocity + (self.alpha / V0_MIN, 0.0, 0.0, 0.0)

    # ------------------------------------------------------------------------------------------
    def environment(self, x=None, current=None, chi: float | None = None, accel=None) -> tuple[float, ...]:
        """env for a step from x: (V_c (NED, m/s), chi, A_c (NED, m/s^2)), 7 numbers.

        current: the current's value now (default: the constant one). chi: the Hunt-Crossley damping
        held from the previous step (:meth:`step_env` sets it at each impact, from the speed at the
        contact instant), else the default, that of a contact starting at rest (V0_MIN). accel: the current's
        acceleration over the step, (V_c(t + h) - V_c(t)) / h for a current linear between the
        communication points (default 0: constant). x is not used (kept for callers that pass it).
        """
        V = self.current.velocity if current is None else tuple(float(c) for c in current)
        if chi is None:
            chi = self._E[3]
        A = (0.0, 0.0, 0.0) if accel is None else tuple(float(c) for c in accel)
        return V + (float(chi),) + A

    def _env(self, env):
        """The 7-number environment from env (None: the default; a 4-tuple (V_c, chi): no acceleration)."""
        if env is None:
            return self._E
        env = tuple(env)
        return env + (0.0, 0.0, 0.0) if len(env) == 4 else env

    def rhs(self, x, u, forcing: float | None = None, active: bool | None = None, env=None,
            h: float | None = None):
        """f(x, u): returns (x_dot as a 12-tuple, lambda).

        forcing: if given, the value g of the stabilisation term -D varphi_dot - P varphi in (18)
        (the constraint-split stepper passes the closed-form value); otherwise it is computed from x.
        active: whether the constraint acts; default: by the contact mode at x (bilateral: always;
        unilateral: with the tolerance of contact.varphi_tolerance for the communication step h, None
        before any step).
        """
        E = self._env(env)
        if active is None:
            active = self._is_active(x, u, E, h)
        f = _xdot(self._K, E, tuple(x), tuple(u), 0.0 if forcing is None else forcing, forcing is not None,
                  active)
        return f[:12], f[12]

    def _is_active(self, x, u, E=None, h: float | None = None) -> bool:
        """Whether the constraint acts at (x, u): bilateral always; unilateral while the contact point is on
        the wall within the rounding that a kept contact can accumulate (contact.varphi_tolerance, for the
        communication step h) and the contact force is compressive."""
        if self.constant_active is not None:
            return self.constant_active
        if self.constraint_error(x)[0] > varphi_tolerance(self.wall, x, h):
            return False
        return _xdot(self._K, self._E if E is None else E, tuple(x), tuple(u), 0.0, False, True)[12] >= 0.0

    def contact_force(self, x, u, env=None, h: float | None = None) -> float:
        """lambda at (x, u), eq. (18) or (HC) (0 when the contact is inactive; h as in :meth:`rhs`)."""
        return self.rhs(x, u, env=env, h=h)[1]

    def constraint_error(self, x) -> tuple[float, float]:
        """(varphi, varphi_dot) at x."""
        phi, phid, _, _ = contact_geometry(self.wall, x, x[6:12])
        return phi, phid

    def contact_wrench_inertial(self, x, lam: float, R=None) -> tuple[float, ...]:
        """F_c^(0): the wall's wrench on the vehicle in NED, (n lambda, (R r_c) x n lambda) (eq. (9)),
        plus the friction (F1) at the contact point if the wall has friction."""
        if R is None and not self.flags & FRICTION:
            R = rotation(x[3], x[4], x[5])
        if not self.flags & FRICTION:
            return _wrench_R(self.wall.n, self.wall.r_c, R, lam)
        return _contact_out(self._K, tuple(x), lam)[:6]

    def outputs(self, x, u, env=None, h: float | None = None):
        """(q_dot, lambda, varphi, F_c^(0), friction force magnitude, slip speed) at (x, u): the same
        numbers as q_dot_from_v, contact_force, constraint_error and contact_wrench_inertial (h: the
        communication step just taken, for the unilateral contact's tolerance; None before any)."""
        x = tuple(x)
        E = self._env(env)
        o = self._C.outputs(E, x, tuple(u), self._is_active(x, u, E, h))
        return o[0:6], o[6], o[7], o[8:14], o[14], o[15]

    def step_outputs(self, x, u, h: float) -> tuple[float, ...]:
        """:meth:`step` and :meth:`outputs` at the new state (u held, the default environment) in one call,
        flat: x(t + h) (12), q_dot (6), lambda, varphi, F_c^(0) (6), friction force magnitude, slip speed:
        28 numbers, the plant FMU's output order. The outputs are NaN when x(t + h) is not finite."""
        if not h > 0.0:
            raise ValueError(f"step size h must be > 0, got {h!r}")
        x = tuple(x)
        u = tuple(u)
        E = self._E
        x = self._C.step(self._S, E, x, u, h, self._is_active(x, u, E, h))
        if not math.isfinite(sum(x)):   # diverged: the caller reports it
            return x + (math.nan,) * 16
        return x + self._C.outputs(E, x, u, self._is_active(x, u, E, h))

    # ------------------------------------------------------------------------------------------
    def step_env(self, x, u, h: float, env=None):
        """(x(t + h), env'): :meth:`step`, and the environment to hold after it. In the compliant mode an
        impact within the step (varphi from > 0 to <= 0) is located in time, and env' carries its
        Hunt-Crossley damping chi = alpha(e) / max(v_0, V0_MIN), v_0 the normal approach speed of the
        contact point at the contact instant (so the restitution does not depend on h); otherwise
        env' = env."""
        if not h > 0.0:
            raise ValueError(f"step size h must be > 0, got {h!r}")
        x = tuple(x)
        u = tuple(u)
        E = self._env(env)
        r = self._C.step_chi(self._S, E, x, u, h, self._is_active(x, u, E, h))
        return tuple(r[:12]), E[:3] + (r[12],) + E[4:]

    def step(self, x, u, h: float, env=None) -> tuple[float, ...]:
        """Advance x over one communication step of length h with u (and env) held (constraint-split RK4)."""
        if not h > 0.0:
            raise ValueError(f"step size h must be > 0, got {h!r}")
        x = tuple(x)
        u = tuple(u)
        E = self._env(env)
        return self._C.step(self._S, E, x, u, h, self._is_active(x, u, E, h))


def _step(K, S, E, x, u, h: float, active: bool):
    """Plant.step on plain numbers: x(t + h), the first 12 numbers of :func:`_step_chi`."""
    r = _step_chi(K, S, E, x, u, h, active)
    return r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10], r[11]


def _step_chi(K, S, E, x, u, h: float, active: bool):
    """Plant.step on plain numbers (docs/stepper.md): RK4 substeps of the split system, shortened to
    kappa / |s| while a constraint mode is significant (and to the friction's and the compliant
    contact's own rates, _stiff_substep), then the projection on e(h). Returns x(t + h) and chi (13).

    Compliant contact: a substep in which the contact point reaches the wall (varphi from > 0 to <= 0) is
    cut at the contact instant (:func:`_contact_instant`), and the Hunt-Crossley damping of the rest of the
    impact is chi = alpha(e) / max(v_0, V0_MIN) with v_0 = -varphi_dot there; otherwise chi = E[3].
    S = (kappa, force_tol, h_max, max_substeps) from StepperOptions."""
    kappa: float; force_tol: float; h_max: float
    tau: float = 0.0
    hs: float
    tol: float = 0.0
    e1: float; e2: float; m_a: float; pa: float; pb: float; v0: float
    flags: int = K[11]
    just_touched: bool = False
    kappa, force_tol, h_max, max_substeps = S
    sol = None
    if active:
        e1, e2, m_a = _constraint_error(K, x)
        sol = ConstraintErrorSolution(K[9], K[10], e1, e2)
        tol = force_tol * m_a          # mode strength in lambda units (N): |e1'' contribution| / m_a
    n = 0
    while tau < h:
        hs = h - tau
        if sol is not None:
            hs = min(hs, sol.max_substep(tau, tol, kappa))
        if flags & (FRICTION | COMPLIANT):
            hs = min(hs, _stiff_substep(K, _env_at(E, tau), x, u, 0.0 if sol is None else sol.forcing(tau),
                                        sol is not None, active, h - tau, kappa))
        hs = min(hs, h_max)
        if h - tau - hs < 1e-12 * h:  # avoid a sliver of a last substep
            hs = h - tau
        if sol is None:
            if flags & COMPLIANT and not just_touched:
                pa = _constraint_error(K, x)[0]
                x1 = _rk4_at(K, E, tau, x, u, hs, 0.0, 0.0, 0.0, False, False)
                pb = _constraint_error(K, x1)[0]
                if pa > 0.0 and pb <= 0.0:   # the impact: cut the substep at the contact instant
                    hs = _contact_instant(K, E, tau, x, u, hs, pa, pb)
                    x1 = _rk4_at(K, E, tau, x, u, hs, 0.0, 0.0, 0.0, False, False)
                    v0 = -_constraint_error(K, x1)[1]
                    E = (E[0], E[1], E[2], K[14][3] / (v0 if v0 > V0_MIN else V0_MIN), E[4], E[5], E[6])
                    just_touched = True
                x = x1
            else:
                x = _rk4_at(K, E, tau, x, u, hs, 0.0, 0.0, 0.0, False, False)
                just_touched = False
        else:
            x = _rk4_at(K, E, tau, x, u, hs, sol.forcing(tau), sol.forcing(tau + 0.5 * hs), sol.forcing(tau + hs),
                        True, True)
        tau = h if hs == h - tau else tau + hs
        n += 1
        if n > max_substeps:
            raise RuntimeError(f"plant stepper exceeded {max_substeps} substeps in a step of {h} s")
    if sol is not None:
        e1, e2 = sol.at(h)
        x = _project(K, x, e1, e2)
    return (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11], E[3])


def _contact_instant(K, E, tau: float, x, u, hs: float, pa: float, pb: float) -> float:
    """The substep length ts in (0, hs] at which varphi = 0 along the RK4 substep from x (varphi(x) = pa > 0,
    varphi after hs = pb <= 0): Newton's method on ts from the secant, each iterate a substep from x (free
    flight: the force is zero while varphi > 0), to the rounding of the substep's length."""
    ts: float = hs * pa / (pa - pb)
    nxt: float; phi: float; phid: float; m_a: float
    for _ in range(50):
        phi, phid, m_a = _constraint_error(K, _rk4_at(K, E, tau, x, u, ts, 0.0, 0.0, 0.0, False, False))
        if not phid < 0.0:
            break
        nxt = ts - phi / phid
        nxt = hs if nxt > hs else (0.5 * ts if nxt <= 0.0 else nxt)
        if abs(nxt - ts) <= 1e-15 * hs:
            return nxt
        ts = nxt
    return ts
