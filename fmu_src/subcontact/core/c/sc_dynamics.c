/* sc_dynamics: C_v(v) v, D_v(v) v, g_v(q) of paper eq. (1). See sc_dynamics.h. */
#include "sc_dynamics.h"

#include <math.h>

/* Fossen 2011 eq. (3.44) */
void sc_rigid_body_inertia(double m, const double r_g[3], const double I_o[9], double M_RB[36])
{
    double S[9];
    int i, j;
    S[0] = 0.0;     S[1] = -r_g[2]; S[2] = r_g[1];     /* S(r_g), Fossen 2011 eq. (2.9) */
    S[3] = r_g[2];  S[4] = 0.0;     S[5] = -r_g[0];
    S[6] = -r_g[1]; S[7] = r_g[0];  S[8] = 0.0;
    for (i = 0; i < 3; ++i)
        for (j = 0; j < 3; ++j) {
            M_RB[6 * i + j] = i == j ? m : 0.0;
            M_RB[6 * i + j + 3] = -m * S[3 * i + j];
            M_RB[6 * (i + 3) + j] = m * S[3 * i + j];
            M_RB[6 * (i + 3) + j + 3] = I_o[3 * i + j];
        }
}

void sc_mat6_vec(const double M[36], const double v[6], double out[6])
{
    const double v0 = v[0], v1 = v[1], v2 = v[2], v3 = v[3], v4 = v[4], v5 = v[5];
    int i;
    for (i = 0; i < 6; ++i) {
        const double *m = M + 6 * i;
        out[i] = m[0] * v0 + m[1] * v1 + m[2] * v2 + m[3] * v3 + m[4] * v4 + m[5] * v5;
    }
}

/* Fossen 2011 Thm. 3.2 / eq. (6.43): C = [[0, -S(a)], [-S(a), -S(b)]] */
void sc_coriolis_vector(const double ab[6], const double x[6], double out[6])
{
    const double a0 = ab[0], a1 = ab[1], a2 = ab[2], b0 = ab[3], b1 = ab[4], b2 = ab[5];
    const double v0 = x[0], v1 = x[1], v2 = x[2], w0 = x[3], w1 = x[4], w2 = x[5];
    out[0] = -(a1 * w2 - a2 * w1);
    out[1] = -(a2 * w0 - a0 * w2);
    out[2] = -(a0 * w1 - a1 * w0);
    out[3] = -(a1 * v2 - a2 * v1) - (b1 * w2 - b2 * w1);
    out[4] = -(a2 * v0 - a0 * v2) - (b2 * w0 - b0 * w2);
    out[5] = -(a0 * v1 - a1 * v0) - (b0 * w1 - b1 * w0);
}

/* D_v(v) = -diag(lin) - diag(quad) diag(|v|) */
void sc_damping_diagonal(const double lin[6], const double quad[6], const double v[6], double out[6])
{
    int i;
    for (i = 0; i < 6; ++i)
        out[i] = -(lin[i] + quad[i] * fabs(v[i]));
}

void sc_damping_vector(const double lin[6], const double quad[6], const double v[6], double out[6])
{
    double dg[6];
    int i;
    sc_damping_diagonal(lin, quad, v, dg);
    for (i = 0; i < 6; ++i)
        out[i] = dg[i] * v[i];
}

void sc_restoring_coefficients(double W, double B, const double r_g[3], const double r_b[3], double coef[4])
{
    coef[0] = W - B;
    coef[1] = r_g[0] * W - r_b[0] * B;
    coef[2] = r_g[1] * W - r_b[1] * B;
    coef[3] = r_g[2] * W - r_b[2] * B;
}

/* Fossen 2011 eq. (4.6) */
void sc_restoring_from_down(const double coef[4], double d0, double d1, double d2, double out[6])
{
    const double WB = coef[0], xw = coef[1], yw = coef[2], zw = coef[3];
    out[0] = -WB * d0;
    out[1] = -WB * d1;
    out[2] = -WB * d2;
    out[3] = -(yw * d2 - zw * d1);
    out[4] = -(zw * d0 - xw * d2);
    out[5] = -(xw * d1 - yw * d0);
}

double sc_potential_energy(double W, double B, const double r_g[3], const double r_b[3], const double q[6])
{
    /* third row of R: (-s(theta), c(theta) s(phi), c(theta) c(phi)) */
    const double r0 = -sin(q[4]), r1 = cos(q[4]) * sin(q[3]), r2 = cos(q[4]) * cos(q[3]);
    const double zG = q[2] + (r0 * r_g[0] + r1 * r_g[1] + r2 * r_g[2]);
    const double zB = q[2] + (r0 * r_b[0] + r1 * r_b[1] + r2 * r_b[2]);
    return -W * zG + B * zB;
}

/* Gauss-Jordan elimination with partial pivoting on [M | I] */
int sc_mat6_inverse(const double M[36], double Mi[36])
{
    double a[6][12], f, t;
    int i, j, k, piv;
    for (i = 0; i < 6; ++i)
        for (j = 0; j < 12; ++j)
            a[i][j] = j < 6 ? M[6 * i + j] : (j - 6 == i ? 1.0 : 0.0);
    for (k = 0; k < 6; ++k) {
        piv = k;
        for (i = k + 1; i < 6; ++i)
            if (fabs(a[i][k]) > fabs(a[piv][k]))
                piv = i;
        if (a[piv][k] == 0.0)
            return -1;
        if (piv != k)
            for (j = 0; j < 12; ++j) {
                t = a[k][j];
                a[k][j] = a[piv][j];
                a[piv][j] = t;
            }
        f = a[k][k];
        for (j = 0; j < 12; ++j)
            a[k][j] /= f;
        for (i = 0; i < 6; ++i) {
            if (i == k || a[i][k] == 0.0)
                continue;
            f = a[i][k];
            for (j = 0; j < 12; ++j)
                a[i][j] -= f * a[k][j];
        }
    }
    for (i = 0; i < 6; ++i)
        for (j = 0; j < 6; ++j)
            Mi[6 * i + j] = a[i][j + 6];
    return 0;
}

double sc_weight(double m, double g) { return m * g; }

double sc_buoyancy(double rho, double g, double V) { return rho * g * V; }
