/* sc_plant: the constrained vehicle's right-hand side and the constraint-split RK4 stepper.
 * See sc_plant.h; the derivation of the stepper is in docs/stepper.md. */
#include "sc_plant.h"

#include <math.h>

#include "sc_dynamics.h"
#include "sc_kinematics.h"

/* (w, m_a): w = M_v^{-1} a = (M_v^{-1} A) n_b, m_a = a^T M_v^{-1} a, the constraint's mobility ((18)) */
static double w_ma(const double MiA[18], const double a[6], double w[6])
{
    const double n0 = a[0], n1 = a[1], n2 = a[2];
    int i;
    for (i = 0; i < 6; ++i)
        w[i] = MiA[3 * i] * n0 + MiA[3 * i + 1] * n1 + MiA[3 * i + 2] * n2;
    return n0 * w[0] + n1 * w[1] + n2 * w[2] + a[3] * w[3] + a[4] * w[4] + a[5] * w[5];
}

/* The relative-velocity form with a current (core/current.py; Fossen 2011 eq. (8.1)):
 * c = C_RB(nu) nu + C_A(nu_r) nu_r - M_A nu_c_dot - tau_FK, dv = D(nu_r) nu_r, nu_c = (R^T V_c, 0),
 * nu_c_dot = (R^T A_c - omega x nu_c, 0), tau_FK = m_d (R^T A_c, r_b x R^T A_c). */
static void relative_terms(const sc_plant_params *p, const double R[9], const double v[6], const double E[7],
                           double c[6], double dv[6])
{
    const double cn = E[0], ce = E[1], cd = E[2], an = E[4], ae = E[5], ad = E[6];
    const double q = v[4], r = v[5], pp = v[3];
    double b0, b1, b2, vr[6], ab[6], cr[6], ka[6], m[6], y[6], f0, f1, f2, md, rx, ry, rz;
    int i;
    b0 = R[0] * cn + R[3] * ce + R[6] * cd;     /* nu_c = R^T V_c */
    b1 = R[1] * cn + R[4] * ce + R[7] * cd;
    b2 = R[2] * cn + R[5] * ce + R[8] * cd;
    vr[0] = v[0] - b0;
    vr[1] = v[1] - b1;
    vr[2] = v[2] - b2;
    vr[3] = pp;
    vr[4] = q;
    vr[5] = r;
    sc_mat6_vec(p->MRB, v, ab);
    sc_coriolis_vector(ab, v, cr);
    sc_mat6_vec(p->MA, vr, ab);
    sc_coriolis_vector(ab, vr, ka);
    if (an == 0.0 && ae == 0.0 && ad == 0.0) {     /* a current constant in NED: nu_c_dot = -omega x nu_c */
        y[0] = q * b2 - r * b1;
        y[1] = r * b0 - pp * b2;
        y[2] = pp * b1 - q * b0;
        y[3] = y[4] = y[5] = 0.0;
        sc_mat6_vec(p->MA, y, m);
    } else {
        f0 = R[0] * an + R[3] * ae + R[6] * ad;   /* R^T A_c */
        f1 = R[1] * an + R[4] * ae + R[7] * ad;
        f2 = R[2] * an + R[5] * ae + R[8] * ad;
        y[0] = q * b2 - r * b1 - f0;
        y[1] = r * b0 - pp * b2 - f1;
        y[2] = pp * b1 - q * b0 - f2;
        y[3] = y[4] = y[5] = 0.0;
        sc_mat6_vec(p->MA, y, m);
        md = p->fk[0];
        rx = p->fk[1];
        ry = p->fk[2];
        rz = p->fk[3];
        m[0] = m[0] - md * f0;
        m[1] = m[1] - md * f1;
        m[2] = m[2] - md * f2;
        m[3] = m[3] - md * (ry * f2 - rz * f1);
        m[4] = m[4] - md * (rz * f0 - rx * f2);
        m[5] = m[5] - md * (rx * f1 - ry * f0);
    }
    sc_damping_vector(p->lin, p->quad, vr, dv);
    for (i = 0; i < 6; ++i)
        c[i] = cr[i] + ka[i] + m[i];
}

/* x_dot with a contact force: v_dot = e + w lambda + |lambda| M_v^{-1} beta (w = M_v^{-1} a).
 * Rigid (not compliant): lambda from (18) with friction, lambda = rhs' / (m_a + sgn(rhs') w^T beta),
 * rhs' = rhs - a^T e (rhs = g - adot^T v); beyond m_a - |w^T beta| <= 0.01 m_a (Painleve's paradox) NaN.
 * Compliant: lam given by (HC). */
static void contact_accel(const sc_plant_params *p, const double qd[6], const double e[6], const double a[6],
                          double phid, const double v[6], double rhs, double lam, double phi, double out[14])
{
    double w[6], b[6], pm[6], s, m_a, kf, num, den, al;
    int i;
    m_a = w_ma(p->MiA, a, w);
    if (p->flags & SC_FRICTION) {
        sc_friction_unit(p->fr, p->r_c, a[0], a[1], a[2], phid, v, b, &s);
        sc_mat6_vec(p->Mi, b, pm);
    } else {
        for (i = 0; i < 6; ++i)
            pm[i] = b[i] = 0.0;
    }
    if (!(p->flags & SC_COMPLIANT)) {
        kf = w[0] * b[0] + w[1] * b[1] + w[2] * b[2] + w[3] * b[3] + w[4] * b[4] + w[5] * b[5];
        num = rhs - (a[0] * e[0] + a[1] * e[1] + a[2] * e[2] + a[3] * e[3] + a[4] * e[4] + a[5] * e[5]);
        den = num >= 0.0 ? m_a + kf : m_a - kf;
        lam = den > 1e-2 * m_a ? num / den : NAN;
    }
    al = fabs(lam);
    for (i = 0; i < 6; ++i) {
        out[i] = qd[i];
        out[6 + i] = e[i] + w[i] * lam + pm[i] * al;
    }
    out[12] = lam;
    out[13] = phi;
}

void sc_plant_xdot(const sc_plant_params *p, const double E[7], const double x[12], const double u[6],
                   double g, int use_g, int active, double out[14])
{
    sc_trig t;
    sc_contact_geom cg;
    double R[9], T[9], qd[6], c[6], dv[6], gv[6], ab[6], f[6], e[6], w[6], m_a, lam;
    const double *v = x + 6;
    int i;
    sc_trig_cs(x[3], x[4], x[5], &t);
    sc_pose_maps(&t, R, T);
    sc_q_dot_rt(R, T, v, qd);                               /* (2) */
    if (p->flags & SC_CURRENT) {
        relative_terms(p, R, v, E, c, dv);
    } else {
        sc_mat6_vec(p->M, v, ab);
        sc_coriolis_vector(ab, v, c);                       /* C_v(v) v */
        sc_damping_vector(p->lin, p->quad, v, dv);          /* D_v(v) v */
    }
    sc_restoring_from_down(p->gcoef, R[6], R[7], R[8], gv); /* g_v(q) */
    for (i = 0; i < 6; ++i)                                 /* acc = M_v^{-1} (u - h_v), (1) */
        f[i] = u[i] - (c[i] + dv[i] + gv[i]);
    sc_mat6_vec(p->Mi, f, e);
    sc_surface_geometry(&p->surf, p->r_c, x[0], x[1], x[2], v, R, &cg);
    if (p->flags & SC_COMPLIANT) {
        lam = sc_hunt_crossley(p->co[0], p->co[1], cg.varphi, cg.varphi_dot, E[3]);
        if (lam != 0.0) {
            contact_accel(p, qd, e, cg.a, cg.varphi_dot, v, 0.0, lam, cg.varphi, out);
            return;
        }
        active = 0;
    }
    if (!active) {
        for (i = 0; i < 6; ++i) {
            out[i] = qd[i];
            out[6 + i] = e[i];
        }
        out[12] = 0.0;
        out[13] = cg.varphi;
        return;
    }
    if (!use_g)
        g = -p->D * cg.varphi_dot - p->P * cg.varphi;       /* the stabilisation of (17) */
    if (p->flags & SC_FRICTION) {
        contact_accel(p, qd, e, cg.a, cg.varphi_dot, v, g - cg.adot_v, 0.0, cg.varphi, out);
        return;
    }
    m_a = w_ma(p->MiA, cg.a, w);
    lam = (-(cg.a[0] * e[0] + cg.a[1] * e[1] + cg.a[2] * e[2] + cg.a[3] * e[3] + cg.a[4] * e[4]
             + cg.a[5] * e[5]) - cg.adot_v + g) / m_a;      /* (18) */
    for (i = 0; i < 6; ++i) {
        out[i] = qd[i];
        out[6 + i] = e[i] + w[i] * lam;                     /* (1) with F_c^(v) = a lambda, (10) */
    }
    out[12] = lam;
    out[13] = cg.varphi;
}

void sc_plant_constraint_error(const sc_plant_params *p, const double x[12], double out[3])
{
    sc_trig t;
    sc_contact_geom cg;
    double R[9], w[6];
    sc_trig_cs(x[3], x[4], x[5], &t);
    sc_rotation_cs(t.cph, t.sph, t.cth, t.sth, t.cps, t.sps, R);
    sc_surface_geometry(&p->surf, p->r_c, x[0], x[1], x[2], x + 6, R, &cg);
    out[0] = cg.varphi;
    out[1] = cg.varphi_dot;
    out[2] = w_ma(p->MiA, cg.a, w);
}

int sc_plant_is_active(const sc_plant_params *p, const double E[7], const double x[12], const double u[6],
                       double h)
{
    double ce[3], f[14];
    switch (p->mode) {
    case SC_MODE_BILATERAL:
        return 1;
    case SC_MODE_UNILATERAL:
        break;
    default:
        return 0;
    }
    sc_plant_constraint_error(p, x, ce);
    if (ce[0] > sc_surface_tolerance(&p->surf, p->r_c, p->P, p->D, x, h))
        return 0;
    sc_plant_xdot(p, E, x, u, 0.0, 0, 1, f);
    return f[12] >= 0.0;
}

void sc_plant_wrench_R(const double n[3], const double r_c[3], const double R[9], double lam, double out[6])
{
    const double nx = n[0], ny = n[1], nz = n[2], cx = r_c[0], cy = r_c[1], cz = r_c[2];
    const double rx = R[0] * cx + R[1] * cy + R[2] * cz;
    const double ry = R[3] * cx + R[4] * cy + R[5] * cz;
    const double rz = R[6] * cx + R[7] * cy + R[8] * cz;
    out[0] = nx * lam;
    out[1] = ny * lam;
    out[2] = nz * lam;
    out[3] = (ry * nz - rz * ny) * lam;
    out[4] = (rz * nx - rx * nz) * lam;
    out[5] = (rx * ny - ry * nx) * lam;
}

/* the wall's wrench on the vehicle in NED: normal (eq. (9)) plus friction (F1) at the contact point */
void sc_plant_contact_out(const sc_plant_params *p, const double x[12], double lam, double out[8])
{
    sc_trig t;
    sc_contact_geom cg;
    double R[9], b[6], s, al, fx, fy, fz, rx, ry, rz;
    const double *n = p->n, *r_c = p->r_c;
    double nc[3];
    sc_trig_cs(x[3], x[4], x[5], &t);
    sc_rotation_cs(t.cph, t.sph, t.cth, t.sth, t.cps, t.sps, R);
    if (p->surf.kind != SC_SURFACE_PLANE) {   /* the normal at the contact point */
        sc_surface_normal(&p->surf, r_c, x[0], x[1], x[2], R, nc);
        n = nc;
    }
    if (!(p->flags & SC_FRICTION)) {
        sc_plant_wrench_R(n, r_c, R, lam, out);
        out[6] = 0.0;
        out[7] = 0.0;
        return;
    }
    sc_surface_geometry(&p->surf, r_c, x[0], x[1], x[2], x + 6, R, &cg);
    sc_friction_unit(p->fr, r_c, cg.a[0], cg.a[1], cg.a[2], cg.varphi_dot, x + 6, b, &s);
    al = fabs(lam);
    /* force n lambda + R t |lambda| (NED), moment (R r_c) x force */
    fx = n[0] * lam + (R[0] * b[0] + R[1] * b[1] + R[2] * b[2]) * al;
    fy = n[1] * lam + (R[3] * b[0] + R[4] * b[1] + R[5] * b[2]) * al;
    fz = n[2] * lam + (R[6] * b[0] + R[7] * b[1] + R[8] * b[2]) * al;
    rx = R[0] * r_c[0] + R[1] * r_c[1] + R[2] * r_c[2];
    ry = R[3] * r_c[0] + R[4] * r_c[1] + R[5] * r_c[2];
    rz = R[6] * r_c[0] + R[7] * r_c[1] + R[8] * r_c[2];
    out[0] = fx;
    out[1] = fy;
    out[2] = fz;
    out[3] = ry * fz - rz * fy;
    out[4] = rz * fx - rx * fz;
    out[5] = rx * fy - ry * fx;
    out[6] = al * sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
    out[7] = s;
}

void sc_plant_normal(const sc_plant_params *p, const double x[12], double n[3])
{
    sc_trig t;
    double R[9];
    if (p->surf.kind == SC_SURFACE_PLANE) {
        n[0] = p->n[0];
        n[1] = p->n[1];
        n[2] = p->n[2];
        return;
    }
    sc_trig_cs(x[3], x[4], x[5], &t);
    sc_rotation_cs(t.cph, t.sph, t.cth, t.sth, t.cps, t.sps, R);
    sc_surface_normal(&p->surf, p->r_c, x[0], x[1], x[2], R, n);
}

void sc_plant_outputs(const sc_plant_params *p, const double E[7], const double x[12], const double u[6],
                      int active, double out[16])
{
    double f[14], c[8];
    int i;
    sc_plant_xdot(p, E, x, u, 0.0, 0, active, f);
    sc_plant_contact_out(p, x, f[12], c);
    for (i = 0; i < 6; ++i)
        out[i] = f[i];
    out[6] = f[12];
    out[7] = f[13];
    for (i = 0; i < 8; ++i)
        out[8 + i] = c[i];
}

/* E with the current moved on to tau into the step: V_c + A_c tau */
static void env_at(const double E[7], double tau, double out[7])
{
    out[0] = E[0] + E[4] * tau;
    out[1] = E[1] + E[5] * tau;
    out[2] = E[2] + E[6] * tau;
    out[3] = E[3];
    out[4] = E[4];
    out[5] = E[5];
    out[6] = E[6];
}

static void axpy12(const double x[12], double h, const double k[14], double out[12])
{
    int i;
    for (i = 0; i < 12; ++i)
        out[i] = x[i] + h * k[i];
}

/* one classical RK4 substep of length hs of the split system, the closed-form forcing g1, g2, g4 and the
 * environment E1, E2, E4 at the substep's start, middle and end (docs/stepper.md) */
static void rk4(const sc_plant_params *p, const double E1[7], const double E2[7], const double E4[7],
                const double x[12], const double u[6], double hs, double g1, double g2, double g4, int use_g,
                int active, double out[12])
{
    const double hh = 0.5 * hs, h6 = hs / 6.0;
    double k1[14], k2[14], k3[14], k4[14], y[12];
    int i;
    sc_plant_xdot(p, E1, x, u, g1, use_g, active, k1);
    axpy12(x, hh, k1, y);
    sc_plant_xdot(p, E2, y, u, g2, use_g, active, k2);
    axpy12(x, hh, k2, y);
    sc_plant_xdot(p, E2, y, u, g2, use_g, active, k3);
    axpy12(x, hs, k3, y);
    sc_plant_xdot(p, E4, y, u, g4, use_g, active, k4);
    for (i = 0; i < 12; ++i)
        out[i] = x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
}

/* rk4 over the substep [tau, tau + hs] of a step whose environment is E */
static void rk4_at(const sc_plant_params *p, const double E[7], double tau, const double x[12],
                   const double u[6], double hs, double g1, double g2, double g4, int use_g, int active,
                   double out[12])
{
    double E1[7], E2[7], E4[7];
    if (p->flags & SC_CURRENT) {
        env_at(E, tau, E1);
        env_at(E, tau + 0.5 * hs, E2);
        env_at(E, tau + hs, E4);
        rk4(p, E1, E2, E4, x, u, hs, g1, g2, g4, use_g, active, out);
    } else {
        rk4(p, E, E, E, x, u, hs, g1, g2, g4, use_g, active, out);
    }
}

/* Put (varphi, varphi_dot) on their closed-form values e(h), in the M_v metric: q += J_v^{-1} w
 * (e1 - varphi) / m_a, then, at the corrected pose, v += w (e2 - a.v) / m_a (docs/stepper.md). */
static void project(const sc_plant_params *p, double x[12], double e1, double e2)
{
    sc_trig t;
    sc_contact_geom cg;
    double R[9], T[9], w[6], q[6], m_a, dq, dv;
    const double *v = x + 6;
    int i;
    sc_trig_cs(x[3], x[4], x[5], &t);
    sc_pose_maps(&t, R, T);
    sc_surface_geometry(&p->surf, p->r_c, x[0], x[1], x[2], v, R, &cg);
    m_a = w_ma(p->MiA, cg.a, w);
    sc_q_dot_rt(R, T, w, q);
    dq = (e1 - cg.varphi) / m_a;
    for (i = 0; i < 6; ++i)
        x[i] = x[i] + dq * q[i];
    sc_trig_cs(x[3], x[4], x[5], &t);
    sc_rotation_cs(t.cph, t.sph, t.cth, t.sth, t.cps, t.sps, R);
    sc_surface_geometry(&p->surf, p->r_c, x[0], x[1], x[2], v, R, &cg);
    m_a = w_ma(p->MiA, cg.a, w);
    dv = (e2 - cg.varphi_dot) / m_a;
    for (i = 0; i < 6; ++i)
        x[6 + i] = x[6 + i] + dv * w[i];
}

/* The longest substep that resolves the friction's regularised sticking (rate mu_s |lambda| G / v_eps)
 * and a compliant contact (rate sqrt(G dlambda/ddelta) + G chi k delta^n) over the rest of the step:
 * kappa / rate; HUGE_VAL when neither is present. */
static double stiff_substep(const sc_plant_params *p, const double E[7], const double x[12], const double u[6],
                            double g, int use_g, int active, double rest, double kappa)
{
    const double G = p->co[2];
    double h = HUGE_VAL, lam = 0.0, ce[3], f[14], app, delta, k, ne, chi, kn, rate, y;
    if (p->flags & SC_COMPLIANT) {
        sc_plant_constraint_error(p, x, ce);
        app = ce[1] < 0.0 ? -ce[1] : 0.0;
        delta = (ce[0] < 0.0 ? -ce[0] : 0.0) + app * rest;
        if (delta > 0.0) {
            k = p->co[0];
            ne = p->co[1];
            chi = E[3];
            kn = ne * k * pow(delta, ne - 1.0) * (1.0 + chi * app);
            rate = sqrt(G * kn) + G * chi * k * pow(delta, ne);
            h = kappa / rate;
            lam = k * pow(delta, ne) * (1.0 + chi * app);
        }
    }
    if (p->flags & SC_FRICTION && (active || p->flags & SC_COMPLIANT)) {
        sc_plant_xdot(p, E, x, u, g, use_g, active, f);
        y = fabs(f[12]);
        if (y > lam)
            lam = y;
        if (lam > 0.0) {
            y = kappa * p->fr[2] / (p->fr[0] * lam * G);
            if (y < h)
                h = y;
        }
    }
    return h;
}

/* The substep length ts in (0, hs] at which varphi = 0 along the free-flight RK4 substep from x
 * (varphi(x) = pa > 0, after hs pb <= 0): Newton's method from the secant, to the substep's rounding. */
static double contact_instant(const sc_plant_params *p, const double E[7], double tau, const double x[12],
                              const double u[6], double hs, double pa, double pb)
{
    double ts = hs * pa / (pa - pb), nxt, y[12], ce[3];
    int i;
    for (i = 0; i < 50; ++i) {
        rk4_at(p, E, tau, x, u, ts, 0.0, 0.0, 0.0, 0, 0, y);
        sc_plant_constraint_error(p, y, ce);
        if (!(ce[1] < 0.0))
            break;
        nxt = ts - ce[0] / ce[1];
        nxt = nxt > hs ? hs : (nxt <= 0.0 ? 0.5 * ts : nxt);
        if (fabs(nxt - ts) <= 1e-15 * hs)
            return nxt;
        ts = nxt;
    }
    return ts;
}

int sc_plant_step(const sc_plant_params *p, const double E_in[7], const double x_in[12], const double u[6],
                  double h, int active, double x_out[12], double *chi_out)
{
    double E[7], x[12], x1[12], Et[7], ce[3], tau = 0.0, hs, k, tol = 0.0, pa, pb, v0, e1, e2, g0;
    const int flags = p->flags;
    int have_sol = 0, just_touched = 0, i;
    int32_t n = 0;
    sc_cerr sol;
    for (i = 0; i < 7; ++i)
        E[i] = E_in[i];
    for (i = 0; i < 12; ++i)
        x[i] = x_in[i];
    if (active) {
        sc_plant_constraint_error(p, x, ce);
        sc_cerr_init(&sol, p->P, p->D, ce[0], ce[1]);
        have_sol = 1;
        tol = p->force_tol * ce[2];    /* mode strength in lambda units (N): |e1'' contribution| / m_a */
    }
    while (tau < h) {
        hs = h - tau;
        if (have_sol) {
            k = sc_cerr_max_substep(&sol, tau, tol, p->kappa);
            if (k < hs)
                hs = k;
        }
        if (flags & (SC_FRICTION | SC_COMPLIANT)) {
            env_at(E, tau, Et);
            g0 = have_sol ? sc_cerr_forcing(&sol, tau) : 0.0;
            k = stiff_substep(p, Et, x, u, g0, have_sol, active, h - tau, p->kappa);
            if (k < hs)
                hs = k;
        }
        if (p->h_max < hs)
            hs = p->h_max;
        if (h - tau - hs < 1e-12 * h)   /* avoid a sliver of a last substep */
            hs = h - tau;
        if (!have_sol) {
            if (flags & SC_COMPLIANT && !just_touched) {
                sc_plant_constraint_error(p, x, ce);
                pa = ce[0];
                rk4_at(p, E, tau, x, u, hs, 0.0, 0.0, 0.0, 0, 0, x1);
                sc_plant_constraint_error(p, x1, ce);
                pb = ce[0];
                if (pa > 0.0 && pb <= 0.0) {   /* the impact: cut the substep at the contact instant */
                    hs = contact_instant(p, E, tau, x, u, hs, pa, pb);
                    rk4_at(p, E, tau, x, u, hs, 0.0, 0.0, 0.0, 0, 0, x1);
                    sc_plant_constraint_error(p, x1, ce);
                    v0 = -ce[1];
                    E[3] = p->co[3] / (v0 > SC_V0_MIN ? v0 : SC_V0_MIN);
                    just_touched = 1;
                }
                for (i = 0; i < 12; ++i)
                    x[i] = x1[i];
            } else {
                rk4_at(p, E, tau, x, u, hs, 0.0, 0.0, 0.0, 0, 0, x1);
                for (i = 0; i < 12; ++i)
                    x[i] = x1[i];
                just_touched = 0;
            }
        } else {
            rk4_at(p, E, tau, x, u, hs, sc_cerr_forcing(&sol, tau), sc_cerr_forcing(&sol, tau + 0.5 * hs),
                   sc_cerr_forcing(&sol, tau + hs), 1, 1, x1);
            for (i = 0; i < 12; ++i)
                x[i] = x1[i];
        }
        tau = hs == h - tau ? h : tau + hs;
        n += 1;
        if (n > p->max_substeps)
            return SC_ERR_SUBSTEPS;
    }
    if (have_sol) {
        sc_cerr_at(&sol, h, &e1, &e2);
        project(p, x, e1, e2);
    }
    for (i = 0; i < 12; ++i)
        x_out[i] = x[i];
    *chi_out = E[3];
    return SC_OK;
}

/* ---------------------------------------------------------------------------------------------------------
 * The FMU's model: parameters -> constants, state, step (what fmu_glue/plant_slave.py does per FMI call)
 * ------------------------------------------------------------------------------------------------------- */
#include <stdio.h>
#include <string.h>

#define SC_PI 3.14159265358979323846

void sc_plant_config_defaults(sc_plant_config *c)
{
    memset(c, 0, sizeof *c);
    c->n[0] = 1.0;
    c->d = 2.0;
    c->P = 9.0e6;
    c->D = 36.0e3;
    c->mode = SC_MODE_BILATERAL;
    c->v_eps = 1.0e-3;
    c->v_stribeck = 0.0316;
    c->k = 1.0e6;
    c->exponent = 1.5;
    c->restitution = 0.5;
    c->current_tau = 60.0;
    c->current_interval = 1.0;
    c->q0[0] = 2.0;
    c->q0[2] = 1.0;
    c->kappa = 0.2;
    c->force_tol = 1e-9;
    c->h_max = 1e-2;
    c->max_substeps = 100000;
    c->surface = SC_SURFACE_PLANE;
    c->surf_axis[1] = 1.0;
    c->surf_radius = 1.0;
}

static int fail(char *msg, unsigned long len, const char *text, double value)
{
    if (msg != NULL && len > 0)
        snprintf(msg, (size_t)len, text, value);
    return SC_ERR_INVALID;
}

/* the eigenvalues of the symmetric n x n matrix A (lower triangle used), n <= 6, by cyclic Jacobi rotations */
static void sym_eigenvalues(const double *A, int n, double *ev)
{
    double a[36], off, t, c, s, tau, theta, apq, app, aqq, akp, akq;
    int i, j, p, q, k, sweep;
    for (i = 0; i < n; ++i)
        for (j = 0; j < n; ++j)
            a[i * n + j] = i >= j ? A[i * n + j] : A[j * n + i];
    for (sweep = 0; sweep < 100; ++sweep) {
        off = 0.0;
        for (p = 0; p < n; ++p)
            for (q = p + 1; q < n; ++q)
                off += a[p * n + q] * a[p * n + q];
        if (off == 0.0)
            break;
        for (p = 0; p < n; ++p) {
            for (q = p + 1; q < n; ++q) {
                apq = a[p * n + q];
                if (apq == 0.0)
                    continue;
                app = a[p * n + p];
                aqq = a[q * n + q];
                theta = (aqq - app) / (2.0 * apq);
                t = (theta >= 0.0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
                c = 1.0 / sqrt(t * t + 1.0);
                s = t * c;
                tau = s / (1.0 + c);
                a[p * n + p] = app - t * apq;
                a[q * n + q] = aqq + t * apq;
                a[p * n + q] = a[q * n + p] = 0.0;
                for (k = 0; k < n; ++k) {
                    if (k == p || k == q)
                        continue;
                    akp = a[k * n + p];
                    akq = a[k * n + q];
                    a[k * n + p] = a[p * n + k] = akp - s * (akq + tau * akp);
                    a[k * n + q] = a[q * n + k] = akq + s * (akp - tau * akq);
                }
            }
        }
    }
    for (i = 0; i < n; ++i)
        ev[i] = a[i * n + i];
}

static double min_of(const double *v, int n)
{
    double m = v[0];
    int i;
    for (i = 1; i < n; ++i)
        if (v[i] < m)
            m = v[i];
    return m;
}

/* the first pair i < j with |A_ij - A_ji| > max(1e-3 max(|A_ij|, |A_ji|), 1e-9 max|A|) (vehicle.py) */
static int asymmetric(const double *A, int n, int *pi, int *pj)
{
    double big = 1e-300, x, y, m;
    int i, j;
    for (i = 0; i < n * n; ++i)
        if (fabs(A[i]) > big)
            big = fabs(A[i]);
    for (i = 0; i < n; ++i)
        for (j = i + 1; j < n; ++j) {
            x = A[i * n + j];
            y = A[j * n + i];
            m = fabs(x) > fabs(y) ? fabs(x) : fabs(y);
            m = 1e-3 * m > 1e-9 * big ? 1e-3 * m : 1e-9 * big;
            if (fabs(x - y) > m) {
                *pi = i;
                *pj = j;
                return 1;
            }
        }
    return 0;
}

void sc_plant_derive(const sc_plant_config *c, sc_plant_params *p, sc_current_params *cp)
{
    double ev[6], A[18], W, B, G, rc2;
    int i, j, k;
    memset(p, 0, sizeof *p);
    /* M_RB (Fossen 2011 eq. (3.44)), M_v = M_RB + M_A (paper eq. (1)) */
    sc_rigid_body_inertia(c->mass, c->r_g, c->inertia, p->MRB);
    for (i = 0; i < 36; ++i) {
        p->MA[i] = c->added_mass[i];
        p->M[i] = p->MRB[i] + p->MA[i];
    }
    for (i = 0; i < 6; ++i) {
        p->lin[i] = c->damping_linear[i];
        p->quad[i] = c->damping_quadratic[i];
    }
    W = sc_weight(c->mass, c->g);
    B = sc_buoyancy(c->rho, c->g, c->volume);
    sc_restoring_coefficients(W, B, c->r_g, c->r_b, p->gcoef);
    p->fk[0] = c->rho * c->volume;         /* m_d = rho V, the displaced water's mass */
    for (i = 0; i < 3; ++i) {
        p->fk[1 + i] = c->r_b[i];
        p->n[i] = c->n[i];
        p->r_c[i] = c->r_c[i];
    }
    p->d = c->d;
    (void)sc_surface_init(&p->surf, c->surface, c->n, c->d, c->surf_c, c->surf_axis, c->surf_radius, c->surf_semi);
    p->P = c->P;
    p->D = c->D;
    p->mode = c->mode;
    p->fr[0] = c->mu_s;
    p->fr[1] = c->mu_d;
    p->fr[2] = c->v_eps;
    p->fr[3] = 1.0 / (c->v_stribeck * c->v_stribeck);
    p->co[0] = c->k;
    p->co[1] = c->exponent;
    p->co[3] = sc_restitution_alpha(c->restitution);
    p->flags = 0;
    if ((c->mu_s > 0.0 || c->mu_d > 0.0) && c->mode != SC_MODE_NONE)
        p->flags |= SC_FRICTION;
    if (c->current_sigma > 0.0 || c->current_velocity[0] != 0.0 || c->current_velocity[1] != 0.0
        || c->current_velocity[2] != 0.0)
        p->flags |= SC_CURRENT;
    if (c->mode == SC_MODE_COMPLIANT)
        p->flags |= SC_COMPLIANT;
    p->kappa = c->kappa;
    p->force_tol = c->force_tol;
    p->h_max = c->h_max;
    p->max_substeps = c->max_substeps;
    sc_current_init(cp, c->current_velocity, c->current_tau, c->current_sigma, c->current_interval,
                    (uint64_t)c->current_seed);
    /* the linear algebra: M_v^{-1} (Gauss-Jordan), M_v^{-1} A with A = [I; S(r_c)], the largest eigenvalue of
       M_v^{-1} (Jacobi) */
    if (sc_mat6_inverse(p->M, p->Mi) != 0)
        for (i = 0; i < 36; ++i)
            p->Mi[i] = NAN;
    for (i = 0; i < 3; ++i)
        for (j = 0; j < 3; ++j)
            A[3 * i + j] = i == j ? 1.0 : 0.0;
    A[9] = 0.0;          A[10] = -c->r_c[2]; A[11] = c->r_c[1];
    A[12] = c->r_c[2];   A[13] = 0.0;        A[14] = -c->r_c[0];
    A[15] = -c->r_c[1];  A[16] = c->r_c[0];  A[17] = 0.0;
    for (i = 0; i < 6; ++i)
        for (j = 0; j < 3; ++j) {
            double s = 0.0;
            for (k = 0; k < 6; ++k)
                s += p->Mi[6 * i + k] * A[3 * k + j];
            p->MiA[3 * i + j] = s;
        }
    sym_eigenvalues(p->Mi, 6, ev);
    G = ev[0];
    for (i = 1; i < 6; ++i)
        if (ev[i] > G)
            G = ev[i];
    rc2 = 0.0;
    for (i = 0; i < 3; ++i)
        rc2 = rc2 + p->r_c[i] * p->r_c[i];
    /* G = |M_v^{-1}| (1 + |r_c|^2): a bound of the mobility of a unit wrench (t, r_c x t) at the contact point */
    p->co[2] = G * (1.0 + rc2);
}

int sc_plant_check_vehicle(const sc_plant_config *c, int names, char *msg, unsigned long len)
{
    static const char *const dof[6] = {"surge", "sway", "heave", "roll", "pitch", "yaw"};
    static const char *const posname[4] = {"mass", "volume", "rho", "g"};
    static const char *const xyz[3] = {"x", "y", "z"};
    const double pos[4] = {c->mass, c->volume, c->rho, c->g};
    const char *pre = names == SC_NAMES_API ? "" : "vehicle.";
    const char *lin = names == SC_NAMES_API ? "damping_linear." : "vehicle.D_lin.";
    const char *quad = names == SC_NAMES_API ? "damping_quadratic." : "vehicle.D_quad.";
    double ev[6], MRB[36], M[36];
    int i, j;
    char buf[200];
    for (i = 0; i < 4; ++i)
        if (!(isfinite(pos[i]) && pos[i] > 0.0)) {
            snprintf(buf, sizeof buf, "'%s%s' must be a finite number > 0, got %%.17g", pre, posname[i]);
            return fail(msg, len, buf, pos[i]);
        }
    for (i = 0; i < 3; ++i) {
        if (!isfinite(c->r_g[i])) {
            snprintf(buf, sizeof buf, "'%sr_g.%s' must be a finite number (m), got %%.17g", pre, xyz[i]);
            return fail(msg, len, buf, c->r_g[i]);
        }
        if (!isfinite(c->r_b[i])) {
            snprintf(buf, sizeof buf, "'%sr_b.%s' must be a finite number (m), got %%.17g", pre, xyz[i]);
            return fail(msg, len, buf, c->r_b[i]);
        }
    }
    for (i = 0; i < 9; ++i)
        if (!isfinite(c->inertia[i])) {
            snprintf(buf, sizeof buf, "'%sI_o_%d%d' must be a finite number (kg m^2), got %%.17g", pre, i / 3 + 1,
                     i % 3 + 1);
            return fail(msg, len, buf, c->inertia[i]);
        }
    for (i = 0; i < 36; ++i)
        if (!isfinite(c->added_mass[i])) {
            snprintf(buf, sizeof buf, "'%sM_A_%d%d' must be a finite number, got %%.17g", pre, i / 6 + 1, i % 6 + 1);
            return fail(msg, len, buf, c->added_mass[i]);
        }
    if (asymmetric(c->inertia, 3, &i, &j)) {
        snprintf(buf, sizeof buf, "the inertia '%sI_o_ij' must be symmetric (to a relative 0.001): I_o_%d%d = %.6g "
                 "but I_o_%d%d = %%.6g", pre, i + 1, j + 1, c->inertia[3 * i + j], j + 1, i + 1);
        return fail(msg, len, buf, c->inertia[3 * j + i]);
    }
    sym_eigenvalues(c->inertia, 3, ev);
    if (min_of(ev, 3) <= 0.0) {
        snprintf(buf, sizeof buf, "the inertia '%sI_o_ij' must be positive definite (smallest eigenvalue %%.6g)", pre);
        return fail(msg, len, buf, min_of(ev, 3));
    }
    if (asymmetric(c->added_mass, 6, &i, &j)) {
        snprintf(buf, sizeof buf, "the added mass '%sM_A_ij' must be symmetric (to a relative 0.001): M_A_%d%d = "
                 "%.6g but M_A_%d%d = %%.6g", pre, i + 1, j + 1, c->added_mass[6 * i + j], j + 1, i + 1);
        return fail(msg, len, buf, c->added_mass[6 * j + i]);
    }
    for (i = 0; i < 6; ++i) {
        if (!isfinite(c->damping_linear[i]) || !(c->damping_linear[i] <= 0.0)) {
            snprintf(buf, sizeof buf, "'%s%s' must be a finite number <= 0 (SNAME sign: dissipative), got %%.17g",
                     lin, dof[i]);
            return fail(msg, len, buf, c->damping_linear[i]);
        }
        if (!isfinite(c->damping_quadratic[i]) || !(c->damping_quadratic[i] <= 0.0)) {
            snprintf(buf, sizeof buf, "'%s%s' must be a finite number <= 0 (SNAME sign: dissipative), got %%.17g",
                     quad, dof[i]);
            return fail(msg, len, buf, c->damping_quadratic[i]);
        }
    }
    /* M_v = M_RB + M_A positive definite */
    sc_rigid_body_inertia(c->mass, c->r_g, c->inertia, MRB);
    for (i = 0; i < 36; ++i)
        M[i] = MRB[i] + c->added_mass[i];
    sym_eigenvalues(M, 6, ev);
    if (min_of(ev, 6) <= 0.0)
        return fail(msg, len, "M_v = M_RB + M_A must be positive definite; smallest eigenvalue %.6g", min_of(ev, 6));
    return SC_OK;
}

int sc_plant_check_start(const sc_plant_config *c, char *msg, unsigned long len)
{
    static const char *const qn[6] = {"q0.x", "q0.y", "q0.z", "q0.phi", "q0.theta", "q0.psi"};
    static const char *const vn[6] = {"v0.u", "v0.v", "v0.w", "v0.p", "v0.q", "v0.r"};
    char buf[120];
    int i;
    for (i = 0; i < 6; ++i) {
        if (!isfinite(c->q0[i])) {
            snprintf(buf, sizeof buf, "initial state '%s' must be finite, got %%.17g", qn[i]);
            return fail(msg, len, buf, c->q0[i]);
        }
    }
    for (i = 0; i < 6; ++i) {
        if (!isfinite(c->v0[i])) {
            snprintf(buf, sizeof buf, "initial state '%s' must be finite, got %%.17g", vn[i]);
            return fail(msg, len, buf, c->v0[i]);
        }
    }
    if (fabs(c->q0[4]) >= 89.0 * (SC_PI / 180.0))
        return fail(msg, len, "'q0.theta' = %.17g rad: the pitch must be within +-89 deg (the roll-pitch-yaw "
                    "singularity is at 90 deg)", c->q0[4]);
    return SC_OK;
}

int sc_plant_init(const sc_plant_config *c, sc_plant_params *p, sc_current_params *cp, char *msg,
                  unsigned long len)
{
    double nn[3], dd;
    sc_plant_config cc;
    int i;
    char buf[160];
    if (sc_plant_check_vehicle(c, SC_NAMES_FMU, msg, len) != SC_OK)
        return SC_ERR_INVALID;
    /* the wall (contact.py, Wall) */
    {
        const double wv[16] = {c->n[0], c->n[1], c->n[2], c->d, c->r_c[0], c->r_c[1], c->r_c[2], c->P, c->D,
                               c->mu_s, c->mu_d, c->v_eps, c->v_stribeck, c->k, c->exponent, c->restitution};
        static const char *const wn[16] = {"n.x", "n.y", "n.z", "d", "r_c.x", "r_c.y", "r_c.z", "P", "D", "mu_s",
                                           "mu_d", "v_eps", "v_stribeck", "k", "exponent", "restitution"};
        for (i = 0; i < 16; ++i)
            if (!isfinite(wv[i])) {
                snprintf(buf, sizeof buf, "wall parameter 'wall.%s' must be a finite number, got %%.17g", wn[i]);
                return fail(msg, len, buf, wv[i]);
            }
    }
    if (sc_wall_normalize(c->n, c->d, nn, &dd) != 0)
        return fail(msg, len, "wall normal 'wall.n.x', 'wall.n.y', 'wall.n.z' must be non-zero%.0s", 0.0);
    if (c->surface < SC_SURFACE_PLANE || c->surface > SC_SURFACE_HULL)
        return fail(msg, len, "'wall.surface' must be 0 (plane), 1 (pipe) or 2 (hull), got %.0f", (double)c->surface);
    if (c->surface != SC_SURFACE_PLANE) {
        sc_surface sf;
        for (i = 0; i < 3; ++i)
            if (!isfinite(c->surf_c[i]) || !isfinite(c->surf_axis[i]))
                return fail(msg, len, "'wall.c.x/y/z' and 'wall.axis.x/y/z' must be finite numbers, got %.17g",
                            isfinite(c->surf_c[i]) ? c->surf_axis[i] : c->surf_c[i]);
        if (!(isfinite(c->surf_radius) && c->surf_radius > 0.0))
            return fail(msg, len, "'wall.radius' must be a finite number > 0 (m), got %.17g", c->surf_radius);
        for (i = 0; i < 3; ++i)
            if (!(isfinite(c->surf_semi[i]) && c->surf_semi[i] >= 0.0)) {
                static const char *const sn[3] = {"x", "y", "z"};
                snprintf(buf, sizeof buf, "the hull's semi-axis 'wall.semi.%s' must be a finite number >= 0 (m; 0: "
                         "wall.radius), got %%.17g", sn[i]);
                return fail(msg, len, buf, c->surf_semi[i]);
            }
        if (sc_surface_init(&sf, c->surface, nn, dd, c->surf_c, c->surf_axis, c->surf_radius, c->surf_semi) != 0)
            return fail(msg, len, "the pipe's axis 'wall.axis.x', 'wall.axis.y', 'wall.axis.z' must be non-zero%.0s",
                        0.0);
    }
    if (c->P < 0.0)
        return fail(msg, len, "constraint stabilization 'wall.P' must be >= 0 (1/s^2), got %.17g", c->P);
    if (c->D < 0.0)
        return fail(msg, len, "constraint stabilization 'wall.D' must be >= 0 (1/s), got %.17g", c->D);
    if (c->mode < 0 || c->mode > 3)
        return fail(msg, len, "'wall.mode' must be 0, 1, 2 or 3, got %.0f", (double)c->mode);
    if (c->mu_d < 0.0 || c->mu_s < c->mu_d)
        return fail(msg, len, "friction coefficients must satisfy 'wall.mu_s' >= 'wall.mu_d' >= 0 (mu_d = %.17g)",
                    c->mu_d);
    if (!(c->v_eps > 0.0))
        return fail(msg, len, "'wall.v_eps' must be > 0, got %.17g", c->v_eps);
    if (!(c->v_stribeck > 0.0))
        return fail(msg, len, "'wall.v_stribeck' must be > 0, got %.17g", c->v_stribeck);
    if (!(c->k > 0.0))
        return fail(msg, len, "'wall.k' must be > 0, got %.17g", c->k);
    if (c->exponent < 1.0)
        return fail(msg, len, "Hunt-Crossley 'wall.exponent' must be >= 1, got %.17g", c->exponent);
    if (!(c->restitution >= 0.05 && c->restitution <= 1.0))
        return fail(msg, len, "coefficient of restitution 'wall.restitution' must be within [0.05, 1], got %.17g",
                    c->restitution);
    if (sc_current_check(c->current_velocity, c->current_tau, c->current_sigma, c->current_interval,
                         SC_NAMES_FMU, msg, len) != 0)
        return SC_ERR_INVALID;
    if (sc_plant_check_start(c, msg, len) != SC_OK)
        return SC_ERR_INVALID;
    cc = *c;
    for (i = 0; i < 3; ++i)
        cc.n[i] = nn[i];
    cc.d = dd;
    sc_plant_derive(&cc, p, cp);
    return SC_OK;
}

static void default_env(const sc_plant_params *p, const sc_current_params *cp, const double V[3], double E[7])
{
    E[0] = V[0];
    E[1] = V[1];
    E[2] = V[2];
    E[3] = p->co[3] / SC_V0_MIN;
    E[4] = E[5] = E[6] = 0.0;
    (void)cp;
}

int sc_plant_start(const sc_plant_params *p, const sc_current_params *cp, const sc_plant_config *c, double t0,
                   sc_plant_state *s, char *msg, unsigned long len)
{
    double V[3];
    int i;
    memset(s, 0, sizeof *s);
    for (i = 0; i < 6; ++i) {
        s->x[i] = c->q0[i];
        s->x[6 + i] = c->v0[i];
    }
    s->h_last = 0.0;
    s->varying = (p->flags & (SC_CURRENT | SC_COMPLIANT)) != 0;
    sc_current_restart(cp, &s->current);
    if (sc_current_value_at(cp, &s->current, t0, V) != 0)
        return fail(msg, len, "'current.sigma' > 0 with the start time %.17g s: the current's Gauss-Markov "
                    "variation is defined for times t >= 0 s", t0);
    default_env(p, cp, s->varying ? V : cp->velocity, s->env);
    return SC_OK;
}

void sc_plant_fmu_outputs(const sc_plant_params *p, const sc_plant_state *s, const double u[6], double out[28])
{
    int i;
    for (i = 0; i < 12; ++i)
        out[i] = s->x[i];
    sc_plant_outputs(p, s->env, s->x, u, sc_plant_is_active(p, s->env, s->x, u, s->h_last), out + 12);
}

int sc_plant_fmu_step(const sc_plant_params *p, const sc_current_params *cp, sc_plant_state *s,
                      const double u[6], double t, double h, double out[28])
{
    double E[7], V0[3], A[3], V1[3], x[12], chi, sum;
    sc_current_state cs = s->current;
    int i, rc;
    for (i = 0; i < 7; ++i)
        E[i] = s->env[i];
    if (s->varying) {   /* the current linear over the step, from its knot interpolation at t to that at t + h */
        if (sc_current_over(cp, &cs, t, h, V0, A, V1) != 0)
            return SC_ERR_CURRENT;
        for (i = 0; i < 3; ++i) {
            E[i] = V0[i];
            E[4 + i] = A[i];
        }
    }
    rc = sc_plant_step(p, E, s->x, u, h, sc_plant_is_active(p, E, s->x, u, h), x, &chi);
    if (rc != SC_OK)
        return rc;
    sum = 0.0;
    for (i = 0; i < 12; ++i)
        sum += x[i];
    if (!isfinite(sum)) {
        for (i = 0; i < 12; ++i)
            out[i] = x[i];
        return SC_ERR_DIVERGED;
    }
    if (s->varying) {   /* the current at t + h (the step's acceleration: the left limit), the last impact's chi */
        for (i = 0; i < 3; ++i)
            E[i] = V1[i];
        E[3] = chi;
    }
    for (i = 0; i < 12; ++i)
        s->x[i] = x[i];
    for (i = 0; i < 7; ++i)
        s->env[i] = E[i];
    s->current = cs;
    s->h_last = h;
    sc_plant_fmu_outputs(p, s, u, out);
    return SC_OK;
}
