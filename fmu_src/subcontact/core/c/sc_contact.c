/* sc_contact: constraint (6), (8), (48), stabilisation (17), friction (F1), (F2), Hunt-Crossley (HC).
 * See sc_contact.h. */
#include "sc_contact.h"

#include <math.h>
#include <stddef.h>

int sc_wall_normalize(const double n[3], double d, double n_out[3], double *d_out)
{
    double scale = fabs(n[0]), norm, s;
    int i;
    if (fabs(n[1]) > scale)
        scale = fabs(n[1]);
    if (fabs(n[2]) > scale)
        scale = fabs(n[2]);
    norm = 0.0;
    if (scale > 0.0) {   /* scaled first: |n|^2 of (1e200, 0, 0) overflows */
        s = 0.0;
        for (i = 0; i < 3; ++i)
            s = s + pow(fabs(n[i] / scale), 2.0);
        norm = scale * sqrt(s);
    }
    if (norm < 1e-12)
        return -1;
    for (i = 0; i < 3; ++i)
        n_out[i] = n[i] / norm;
    *d_out = d / norm;
    return 0;
}

/* (6), (8), (48) */
void sc_contact_geometry(const double n[3], double d, const double r_c[3], double x, double y, double z,
                         const double v[6], const double R[9], sc_contact_geom *g)
{
    const double nx = n[0], ny = n[1], nz = n[2], cx = r_c[0], cy = r_c[1], cz = r_c[2];
    const double v0 = v[0], v1 = v[1], v2 = v[2], w0 = v[3], w1 = v[4], w2 = v[5];
    double nb0, nb1, nb2, m0, m1, m2, o0, o1, o2, s0, s1, s2;
    /* n_b = R^T n */
    nb0 = R[0] * nx + R[3] * ny + R[6] * nz;
    nb1 = R[1] * nx + R[4] * ny + R[7] * nz;
    nb2 = R[2] * nx + R[5] * ny + R[8] * nz;
    /* r_c x n_b */
    m0 = cy * nb2 - cz * nb1;
    m1 = cz * nb0 - cx * nb2;
    m2 = cx * nb1 - cy * nb0;
    /* n.(R r_c) = n_b . r_c */
    g->varphi = nx * x + ny * y + nz * z + nb0 * cx + nb1 * cy + nb2 * cz - d;
    g->varphi_dot = nb0 * v0 + nb1 * v1 + nb2 * v2 + m0 * w0 + m1 * w1 + m2 * w2;
    /* omega x n_b and v_1 + omega x r_c */
    o0 = w1 * nb2 - w2 * nb1;
    o1 = w2 * nb0 - w0 * nb2;
    o2 = w0 * nb1 - w1 * nb0;
    s0 = v0 + (w1 * cz - w2 * cy);
    s1 = v1 + (w2 * cx - w0 * cz);
    s2 = v2 + (w0 * cy - w1 * cx);
    g->adot_v = -(o0 * s0 + o1 * s1 + o2 * s2);
    g->a[0] = nb0;
    g->a[1] = nb1;
    g->a[2] = nb2;
    g->a[3] = m0;
    g->a[4] = m1;
    g->a[5] = m2;
    g->n[0] = nx;
    g->n[1] = ny;
    g->n[2] = nz;
}

/* (8): J_varphi = a^T J_v */
void sc_J_varphi(const double n[3], double d, const double r_c[3], const double R[9], const double T[9],
                 double J[6])
{
    static const double zero6[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    sc_contact_geom g;
    double cph, sph, sth, cth_sph, cth_cph, m0, m1, m2;
    sc_contact_geometry(n, d, r_c, 0.0, 0.0, 0.0, zero6, R, &g);
    m0 = g.a[3];
    m1 = g.a[4];
    m2 = g.a[5];
    /* cos(phi) = T[4], sin(phi) = -T[5]; third row of R: (-sin(theta), cos(theta) sin(phi), cos(theta) cos(phi)) */
    cph = T[4];
    sph = -T[5];
    sth = -R[6];
    cth_sph = R[7];
    cth_cph = R[8];
    /* row vector (m0, m1, m2) times T^{-1} = [[1, 0, -sth], [0, cph, cth sph], [0, -sph, cth cph]] */
    J[0] = n[0];
    J[1] = n[1];
    J[2] = n[2];
    J[3] = m0;
    J[4] = m1 * cph - m2 * sph;
    J[5] = -m0 * sth + m1 * cth_sph + m2 * cth_cph;
}

/* (9) */
double sc_J_varphi_normalized(const double n[3], double d, const double r_c[3], const double R[9],
                            const double T[9], double J[6])
{
    double j[6], norm;
    int i;
    sc_J_varphi(n, d, r_c, R, T, j);
    norm = sqrt(j[0] * j[0] + j[1] * j[1] + j[2] * j[2] + j[3] * j[3] + j[4] * j[4] + j[5] * j[5]);
    for (i = 0; i < 6; ++i)
        J[i] = j[i] / norm;
    return norm;
}

/* (F2) */
double sc_friction_coefficient(double mu_s, double mu_d, double inv_vs2, double s)
{
    return mu_d + (mu_s - mu_d) / (1.0 + inv_vs2 * s * s);
}

/* (F1), (F2) */
void sc_friction_unit(const double fr[4], const double r_c[3], double nb0, double nb1, double nb2,
                      double phid, const double v[6], double beta[6], double *s_out)
{
    const double mu_s = fr[0], mu_d = fr[1], v_eps = fr[2], inv_vs2 = fr[3];
    const double cx = r_c[0], cy = r_c[1], cz = r_c[2];
    const double v0 = v[0], v1 = v[1], v2 = v[2], w0 = v[3], w1 = v[4], w2 = v[5];
    double st0, st1, st2, s, f, t0, t1, t2;
    /* slip v_t = v_c - varphi_dot n_b, v_c = v_1 + omega x r_c */
    st0 = v0 + (w1 * cz - w2 * cy) - phid * nb0;
    st1 = v1 + (w2 * cx - w0 * cz) - phid * nb1;
    st2 = v2 + (w0 * cy - w1 * cx) - phid * nb2;
    s = sqrt(st0 * st0 + st1 * st1 + st2 * st2);
    f = -sc_friction_coefficient(mu_s, mu_d, inv_vs2, s) / sqrt(s * s + v_eps * v_eps);
    t0 = f * st0;
    t1 = f * st1;
    t2 = f * st2;
    beta[0] = t0;
    beta[1] = t1;
    beta[2] = t2;
    beta[3] = cy * t2 - cz * t1;
    beta[4] = cz * t0 - cx * t2;
    beta[5] = cx * t1 - cy * t0;
    *s_out = s;
}

/* (HC) */
double sc_hunt_crossley(double k, double n, double phi, double phid, double chi)
{
    double lam;
    if (phi >= 0.0)
        return 0.0;
    lam = k * pow(-phi, n) * (1.0 - chi * phid);
    return lam > 0.0 ? lam : 0.0;
}

/* f(alpha) > 0 on (0, root), < 0 on (root, 1/e): the restitution relation of (HC) in logarithms */
static double restitution_f(double e, double a)
{
    return log1p(-e * a) - log1p(a) + (1.0 + e) * a;
}

double sc_restitution_alpha(double e)
{
    double lo = 1e-12, hi, mid;
    int i;
    if (e >= 1.0)
        return 0.0;
    hi = (1.0 - 1e-15) / e;
    for (i = 0; i < 200; ++i) {
        mid = 0.5 * (lo + hi);
        if (restitution_f(e, mid) > 0.0)
            lo = mid;
        else
            hi = mid;
        if (hi - lo <= 1e-15 * hi)
            break;
    }
    return 0.5 * (lo + hi);
}

/* the roots of s^2 + D s + P = 0 (17), the discriminant's square root as the principal power ^0.5 */
void sc_constraint_roots(double P, double D, double re[2], double im[2])
{
    const double a = D * D - 4.0 * P;
    double sr, si;
    if (a == 0.0) {
        sr = 0.0;
        si = 0.0;
    } else {
        const double len = pow(hypot(a, 0.0), 0.5);
        const double phase = atan2(0.0, a) * 0.5;
        sr = len * cos(phase);
        si = len * sin(phase);
    }
    re[0] = (-D + sr) / 2.0;
    im[0] = si / 2.0;
    re[1] = (-D - sr) / 2.0;
    im[1] = -si / 2.0;
}

double sc_varphi_tolerance(const double n[3], double d, const double r_c[3], double P, double D,
                           const double pos[3], double h)
{
    double S, delta, re[2], im[2], sigma, restored;
    S = fabs(n[0] * pos[0]) + fabs(n[1] * pos[1]) + fabs(n[2] * pos[2])
        + sqrt(pow(fabs(r_c[0]), 2.0) + pow(fabs(r_c[1]), 2.0) + pow(fabs(r_c[2]), 2.0)) + fabs(d);
    delta = SC_VARPHI_ROUNDINGS * 0x1.0p-53 * S;
    if (!(h > 0.0))
        return delta;
    sc_constraint_roots(P, D, re, im);
    sigma = re[1] > re[0] ? re[1] : re[0];
    restored = -expm1(sigma * h);     /* 1 - rho, the part of an error restored in one step */
    return restored > 0.0 ? delta / restored : delta;
}

/* (17) in closed form */
void sc_cerr_init(sc_cerr *s, double P, double D, double e1, double e2)
{
    const double disc = D * D - 4.0 * P;
    double scale = D * D, r;
    if (4.0 * P > scale)
        scale = 4.0 * P;
    if (1e-300 > scale)
        scale = 1e-300;
    s->P = P;
    s->D = D;
    if (P == 0.0 && D == 0.0) {
        s->kind = SC_CERR_FREE;
        s->s1 = 0.0;
        s->s2 = 0.0;
        s->c1 = e1;
        s->c2 = e2;
        s->rate = 0.0;
    } else if (disc > 1e-12 * scale) {
        r = sqrt(disc);
        s->s1 = (-D + r) / 2.0;
        s->s2 = (-D - r) / 2.0;
        s->c2 = (e2 - s->s1 * e1) / (s->s2 - s->s1);
        s->c1 = e1 - s->c2;
        s->kind = SC_CERR_REAL;
        s->rate = fabs(s->s2);
    } else if (disc < -1e-12 * scale) {
        s->s1 = -D / 2.0;
        s->s2 = sqrt(-disc) / 2.0;
        s->kind = SC_CERR_COMPLEX;
        s->c1 = e1;
        s->c2 = (e2 - s->s1 * e1) / s->s2;
        s->rate = sqrt(P);
    } else {
        s->s1 = -D / 2.0;
        s->s2 = s->s1;
        s->kind = SC_CERR_REPEATED;
        s->c1 = e1;
        s->c2 = e2 - s->s1 * e1;
        s->rate = fabs(s->s1);
    }
}

void sc_cerr_at(const sc_cerr *s, double tau, double *e1, double *e2)
{
    const double s1 = s->s1, s2 = s->s2, c1 = s->c1, c2 = s->c2;
    double x1, x2, ex, co, si;
    switch (s->kind) {
    case SC_CERR_REAL:
        x1 = c1 * exp(s1 * tau);
        x2 = c2 * exp(s2 * tau);
        *e1 = x1 + x2;
        *e2 = s1 * x1 + s2 * x2;
        return;
    case SC_CERR_COMPLEX:
        ex = exp(s1 * tau);
        co = cos(s2 * tau);
        si = sin(s2 * tau);
        x1 = ex * (c1 * co + c2 * si);
        *e1 = x1;
        *e2 = s1 * x1 + ex * s2 * (-c1 * si + c2 * co);
        return;
    case SC_CERR_REPEATED:
        ex = exp(s1 * tau);
        *e1 = (c1 + c2 * tau) * ex;
        *e2 = (c2 + s1 * (c1 + c2 * tau)) * ex;
        return;
    default:
        *e1 = c1 + c2 * tau;
        *e2 = c2;
    }
}

double sc_cerr_forcing(const sc_cerr *s, double tau)
{
    double e1, e2;
    sc_cerr_at(s, tau, &e1, &e2);
    return -s->D * e2 - s->P * e1;
}

double sc_cerr_max_substep(const sc_cerr *s, double tau, double tol, double kappa)
{
    const double s1 = s->s1, s2 = s->s2;
    double h = HUGE_VAL, e1, e2, k;
    if (s->kind == SC_CERR_REAL) {
        if (fabs(s->c1 * s1 * s1) * exp(s1 * tau) > tol)
            h = kappa / -s1;
        if (fabs(s->c2 * s2 * s2) * exp(s2 * tau) > tol) {
            k = kappa / -s2;
            if (k < h)
                h = k;
        }
    } else if (s->kind != SC_CERR_FREE) {
        sc_cerr_at(s, tau, &e1, &e2);
        if (s->P * fabs(e1) + s->D * fabs(e2) > tol)
            h = kappa / s->rate;
    }
    return h;
}

/* ---- curved surfaces: pipe and hull (docs/physics.md, (S1)-(S9)) ---------------------------------------- */

static double norm3(const double a[3])
{
    return sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
}

int sc_surface_init(sc_surface *s, int kind, const double n[3], double d, const double c[3],
                    const double axis[3], double rho, const double semi[3])
{
    double u0[3], ec, len, best;
    int i, k;
    for (i = 0; i < 3; ++i) {
        s->n[i] = n[i];
        s->c[i] = c[i];
        s->e[i] = 0.0;
        s->s0[i] = 0.0;
        s->m[i] = 0.0;
        s->semi[i] = rho;
    }
    s->d = d;
    s->kind = kind;
    s->ellipsoid = 0;
    s->rho = rho;
    if (kind == SC_SURFACE_PLANE)
        return 0;
    if (kind != SC_SURFACE_PIPE && kind != SC_SURFACE_HULL)
        return -1;
    if (!(isfinite(rho) && rho > 0.0) || !isfinite(c[0]) || !isfinite(c[1]) || !isfinite(c[2]))
        return -1;
    if (kind == SC_SURFACE_HULL && semi != NULL) {
        /* each semi-axis 0: the radius; three equal: the sphere of that radius (the sphere's own code) */
        for (i = 0; i < 3; ++i) {
            if (!(isfinite(semi[i]) && semi[i] >= 0.0))
                return -1;
            s->semi[i] = semi[i] > 0.0 ? semi[i] : rho;
        }
        if (s->semi[0] == s->semi[1] && s->semi[1] == s->semi[2]) {
            s->rho = rho = s->semi[0];
        } else {
            s->ellipsoid = 1;
            return 0;
        }
    }
    if (kind == SC_SURFACE_PIPE) {
        if (!isfinite(axis[0]) || !isfinite(axis[1]) || !isfinite(axis[2]))
            return -1;
        if (sc_wall_normalize(axis, 0.0, s->e, &ec) != 0)
            return -1;
        /* u0 = P_e (0 - c): from the axis towards the origin */
        ec = s->e[0] * c[0] + s->e[1] * c[1] + s->e[2] * c[2];
        for (i = 0; i < 3; ++i)
            u0[i] = -(c[i] - ec * s->e[i]);
    } else {
        for (i = 0; i < 3; ++i)
            u0[i] = -c[i];
    }
    len = norm3(u0);
    if (!(len > 1e-9 * (fabs(c[0]) + fabs(c[1]) + fabs(c[2]) + rho))) {
        /* the origin on the axis (pipe) or at the centre (hull): any normal, the coordinate axis farthest
           from the pipe's axis */
        k = 0;
        best = HUGE_VAL;
        for (i = 0; i < 3; ++i)
            if (fabs(s->e[i]) < best) {
                best = fabs(s->e[i]);
                k = i;
            }
        for (i = 0; i < 3; ++i)
            u0[i] = (i == k ? 1.0 : 0.0) - s->e[k] * s->e[i];
        len = norm3(u0);
    }
    for (i = 0; i < 3; ++i) {
        s->m[i] = u0[i] / len;
        s->s0[i] = c[i] + rho * s->m[i];
    }
    return 0;
}

/* The contact point's offset from the surface's axis (pipe) or centre (hull), u = rho m + y_perp (S2), (S3),
 * y = p + R r_c - s0 (y_perp: y without its part along the pipe's axis), |u| and varphi. */
static void curved_point(const sc_surface *s, const double r_c[3], double x, double y, double z,
                         const double R[9], double u[3], double *r, double *phi)
{
    double yv[3], ye, my, yy;
    int i;
    yv[0] = (x + (R[0] * r_c[0] + R[1] * r_c[1] + R[2] * r_c[2])) - s->s0[0];
    yv[1] = (y + (R[3] * r_c[0] + R[4] * r_c[1] + R[5] * r_c[2])) - s->s0[1];
    yv[2] = (z + (R[6] * r_c[0] + R[7] * r_c[1] + R[8] * r_c[2])) - s->s0[2];
    if (s->kind == SC_SURFACE_PIPE) {
        ye = s->e[0] * yv[0] + s->e[1] * yv[1] + s->e[2] * yv[2];
        for (i = 0; i < 3; ++i)
            yv[i] = yv[i] - ye * s->e[i];
    }
    my = s->m[0] * yv[0] + s->m[1] * yv[1] + s->m[2] * yv[2];
    yy = yv[0] * yv[0] + yv[1] * yv[1] + yv[2] * yv[2];
    for (i = 0; i < 3; ++i)
        u[i] = s->rho * s->m[i] + yv[i];
    *r = norm3(u);
    /* |u| - rho = (|u|^2 - rho^2) / (|u| + rho) = (2 rho m.y + |y|^2) / (|u| + rho): no cancellation (S2) */
    *phi = (2.0 * s->rho * my + yy) / (*r + s->rho);
}

/* The ellipsoid's foot point (S7), (S8): y = p + R r_c - c and t the root of
 *     F(t) = sum_i a_i^2 y_i^2 / (a_i^2 + t)^2 - 1,
 * decreasing in t > -min a_i^2, t > 0 outside, t < 0 inside; with L_i = 1 / (a_i^2 + t) and w_i = y_i L_i the
 * foot point is x_i = a_i^2 w_i, the outward normal there w / |w| and the signed distance varphi = t |w|.
 * Newton from t = 0 in the bracket where F changes sign (bisection when a step leaves it), to the last ulp
 * of t. Inside, the root nearest 0 is the foot point while the penetration is less than the smallest radius
 * of curvature (a contact's millimetres against a hull's metres). */
static void ellipsoid_point(const sc_surface *s, const double r_c[3], double x, double y, double z,
                            const double R[9], double w[3], double L[3], double *wn, double *phi)
{
    double yv[3], A[3], amin2, amax, t, lo, hi, F, dF, tn;
    int i, it;
    yv[0] = (x + (R[0] * r_c[0] + R[1] * r_c[1] + R[2] * r_c[2])) - s->c[0];
    yv[1] = (y + (R[3] * r_c[0] + R[4] * r_c[1] + R[5] * r_c[2])) - s->c[1];
    yv[2] = (z + (R[6] * r_c[0] + R[7] * r_c[1] + R[8] * r_c[2])) - s->c[2];
    amin2 = HUGE_VAL;
    amax = 0.0;
    for (i = 0; i < 3; ++i) {
        A[i] = s->semi[i] * s->semi[i];
        if (A[i] < amin2)
            amin2 = A[i];
        if (s->semi[i] > amax)
            amax = s->semi[i];
    }
    /* the bracket: outside, F(amax |y| - amin^2) <= 0; inside, the pole at -amin^2 */
    F = yv[0] * yv[0] / A[0] + yv[1] * yv[1] / A[1] + yv[2] * yv[2] / A[2] - 1.0;
    if (F > 0.0) {
        lo = 0.0;
        hi = amax * norm3(yv) - amin2;
    } else {
        lo = -amin2;
        hi = 0.0;
    }
    t = 0.0;
    for (it = 0; it < 200 && F != 0.0; ++it) {
        dF = 0.0;
        F = -1.0;
        for (i = 0; i < 3; ++i) {
            L[i] = 1.0 / (A[i] + t);
            w[i] = yv[i] * L[i];
            F += A[i] * w[i] * w[i];
            dF -= 2.0 * A[i] * w[i] * w[i] * L[i];
        }
        if (F > 0.0)
            lo = t;
        else if (F < 0.0)
            hi = t;
        else
            break;
        tn = t - F / dF;
        if (!(tn > lo && tn < hi))
            tn = 0.5 * (lo + hi);
        if (fabs(tn - t) <= 0x1.0p-52 * (fabs(tn) + amin2)) {
            t = tn;
            break;
        }
        t = tn;
    }
    for (i = 0; i < 3; ++i) {
        L[i] = 1.0 / (A[i] + t);
        w[i] = yv[i] * L[i];
    }
    *wn = norm3(w);
    *phi = t * *wn;
}

/* The ellipsoid's curvature term (S9): (R v_c)^T H (R v_c) with H = dn/dp_c, n = w / |w|:
 *     dw/dy = diag(L) - (L o w) g^T,   g = (L o A o w) / (w^T (A o L o w))   (g = dt/dy)
 *     (R v_c)^T H (R v_c) = t_v . (dw/dy R v_c) / |w|,   t_v = (I - n n^T) R v_c. */
static double ellipsoid_curvature(const sc_surface *s, const double w[3], const double L[3], double wn,
                                  const double n[3], const double vw[3])
{
    double A[3], tv[3], k, gv = 0.0, den = 0.0, q = 0.0;
    int i;
    k = n[0] * vw[0] + n[1] * vw[1] + n[2] * vw[2];
    for (i = 0; i < 3; ++i) {
        A[i] = s->semi[i] * s->semi[i];
        tv[i] = vw[i] - k * n[i];
        gv += L[i] * A[i] * w[i] * vw[i];
        den += A[i] * w[i] * w[i] * L[i];
    }
    for (i = 0; i < 3; ++i)
        q += tv[i] * (L[i] * vw[i] - L[i] * w[i] * gv / den);
    return q / wn;
}

void sc_surface_normal(const sc_surface *s, const double r_c[3], double x, double y, double z, const double R[9],
                       double n_out[3])
{
    double u[3], r, phi;
    int i;
    double L[3];
    if (s->kind == SC_SURFACE_PLANE) {
        for (i = 0; i < 3; ++i)
            n_out[i] = s->n[i];
        return;
    }
    if (s->ellipsoid) {
        ellipsoid_point(s, r_c, x, y, z, R, u, L, &r, &phi);
    } else {
        curved_point(s, r_c, x, y, z, R, u, &r, &phi);
    }
    for (i = 0; i < 3; ++i)
        n_out[i] = u[i] / r;
}

void sc_surface_geometry(const sc_surface *s, const double r_c[3], double x, double y, double z,
                         const double v[6], const double R[9], sc_contact_geom *g)
{
    const double cx = r_c[0], cy = r_c[1], cz = r_c[2];
    const double v0 = v[0], v1 = v[1], v2 = v[2], w0 = v[3], w1 = v[4], w2 = v[5];
    double u[3], r, phi, n[3], nb0, nb1, nb2, m0, m1, m2, o0, o1, o2, s0, s1, s2, vw[3], t[3], k, L[3];
    int i;
    if (s->kind == SC_SURFACE_PLANE) {
        sc_contact_geometry(s->n, s->d, r_c, x, y, z, v, R, g);
        return;
    }
    if (s->ellipsoid) {
        ellipsoid_point(s, r_c, x, y, z, R, u, L, &r, &phi);   /* u = w, r = |w| (S8) */
    } else {
        curved_point(s, r_c, x, y, z, R, u, &r, &phi);
    }
    for (i = 0; i < 3; ++i)
        n[i] = u[i] / r;                                   /* (S4), (S8): the gradient of varphi at p + R r_c */
    nb0 = R[0] * n[0] + R[3] * n[1] + R[6] * n[2];         /* n_b = R^T n */
    nb1 = R[1] * n[0] + R[4] * n[1] + R[7] * n[2];
    nb2 = R[2] * n[0] + R[5] * n[1] + R[8] * n[2];
    m0 = cy * nb2 - cz * nb1;                              /* r_c x n_b */
    m1 = cz * nb0 - cx * nb2;
    m2 = cx * nb1 - cy * nb0;
    g->varphi = phi;
    g->varphi_dot = nb0 * v0 + nb1 * v1 + nb2 * v2 + m0 * w0 + m1 * w1 + m2 * w2;   /* (8) */
    o0 = w1 * nb2 - w2 * nb1;                              /* omega x n_b */
    o1 = w2 * nb0 - w0 * nb2;
    o2 = w0 * nb1 - w1 * nb0;
    s0 = v0 + (w1 * cz - w2 * cy);                         /* v_c = v_1 + omega x r_c */
    s1 = v1 + (w2 * cx - w0 * cz);
    s2 = v2 + (w0 * cy - w1 * cx);
    vw[0] = R[0] * s0 + R[1] * s1 + R[2] * s2;             /* the contact point's velocity (NED), R v_c */
    vw[1] = R[3] * s0 + R[4] * s1 + R[5] * s2;
    vw[2] = R[6] * s0 + R[7] * s1 + R[8] * s2;
    /* (S5): (R v_c)^T H (R v_c), H = (I - n n^T [- e e^T]) / |u|: the tangential part of R v_c (across the
       pipe's axis), squared, over the radius of curvature at the point */
    if (s->ellipsoid) {
        g->adot_v = -(o0 * s0 + o1 * s1 + o2 * s2) + ellipsoid_curvature(s, u, L, r, n, vw);   /* (S9) */
    } else {
        k = n[0] * vw[0] + n[1] * vw[1] + n[2] * vw[2];
        for (i = 0; i < 3; ++i)
            t[i] = vw[i] - k * n[i];
        if (s->kind == SC_SURFACE_PIPE) {
            k = s->e[0] * t[0] + s->e[1] * t[1] + s->e[2] * t[2];
            for (i = 0; i < 3; ++i)
                t[i] = t[i] - k * s->e[i];
        }
        g->adot_v = -(o0 * s0 + o1 * s1 + o2 * s2) + (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]) / r;
    }
    g->a[0] = nb0;
    g->a[1] = nb1;
    g->a[2] = nb2;
    g->a[3] = m0;
    g->a[4] = m1;
    g->a[5] = m2;
    for (i = 0; i < 3; ++i)
        g->n[i] = n[i];
}

double sc_surface_tolerance(const sc_surface *s, const double r_c[3], double P, double D, const double pos[3],
                            double h)
{
    double S, delta, re[2], im[2], sigma, restored;
    if (s->kind == SC_SURFACE_PLANE)
        return sc_varphi_tolerance(s->n, s->d, r_c, P, D, pos, h);
    if (s->ellipsoid) {
        S = fabs(pos[0]) + fabs(pos[1]) + fabs(pos[2]) + norm3(r_c) + norm3(s->c)
            + (s->semi[0] > s->semi[1] ? (s->semi[0] > s->semi[2] ? s->semi[0] : s->semi[2])
                                        : (s->semi[1] > s->semi[2] ? s->semi[1] : s->semi[2]));
        delta = SC_ELLIPSOID_ROUNDINGS * 0x1.0p-53 * S;
    } else {
        S = fabs(pos[0]) + fabs(pos[1]) + fabs(pos[2]) + norm3(r_c) + norm3(s->s0);
        delta = SC_SURFACE_ROUNDINGS * 0x1.0p-53 * S;
    }
    if (!(h > 0.0))
        return delta;
    sc_constraint_roots(P, D, re, im);
    sigma = re[1] > re[0] ? re[1] : re[0];
    restored = -expm1(sigma * h);
    return restored > 0.0 ? delta / restored : delta;
}
