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
    sc_contact_geometry(p->n, p->d, p->r_c, x[0], x[1], x[2], v, R, &cg);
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
    sc_contact_geometry(p->n, p->d, p->r_c, x[0], x[1], x[2], x + 6, R, &cg);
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
    if (ce[0] > sc_varphi_tolerance(p->n, p->d, p->r_c, p->P, p->D, x, h))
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
    sc_trig_cs(x[3], x[4], x[5], &t);
    sc_rotation_cs(t.cph, t.sph, t.cth, t.sth, t.cps, t.sps, R);
    if (!(p->flags & SC_FRICTION)) {
        sc_plant_wrench_R(n, r_c, R, lam, out);
        out[6] = 0.0;
        out[7] = 0.0;
        return;
    }
    sc_contact_geometry(n, p->d, r_c, x[0], x[1], x[2], x + 6, R, &cg);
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
    sc_contact_geometry(p->n, p->d, p->r_c, x[0], x[1], x[2], v, R, &cg);
    m_a = w_ma(p->MiA, cg.a, w);
    sc_q_dot_rt(R, T, w, q);
    dq = (e1 - cg.varphi) / m_a;
    for (i = 0; i < 6; ++i)
        x[i] = x[i] + dq * q[i];
    sc_trig_cs(x[3], x[4], x[5], &t);
    sc_rotation_cs(t.cph, t.sph, t.cth, t.sth, t.cps, t.sps, R);
    sc_contact_geometry(p->n, p->d, p->r_c, x[0], x[1], x[2], v, R, &cg);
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
