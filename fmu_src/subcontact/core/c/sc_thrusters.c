/* sc_thrusters: configuration matrix, allocation within limits, first-order lag (sc_thrusters.h). */
#include "sc_thrusters.h"

#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

/* LSQ_EPS: relative size of the lsq stage's Tikhonov term (sc_thrusters.h) */
#define LSQ_EPS 1e-14
#define MAXR (2 * SC_THR_MAX + 2)   /* rows of any least-squares subproblem */
#define MAXC (2 * SC_THR_MAX + 2)   /* columns of any least-squares subproblem */

static void set_msg(char *msg, size_t len, const char *fmt, ...)
{
    va_list ap;
    if (!msg || len == 0)
        return;
    va_start(ap, fmt);
    vsnprintf(msg, len, fmt, ap);
    va_end(ap);
}

static double clip(double x, double lo, double hi)
{
    /* np.minimum(np.maximum(x, lo), hi) */
    double y = x < lo ? lo : x;
    return y > hi ? hi : y;
}

/* ---------------------------------------------------------------------------------------------------
 * Dense linear algebra on small row-major matrices
 * --------------------------------------------------------------------------------------------------- */

/* One-sided Jacobi SVD (Hestenes 1958; Demmel and Veselic 1992): the columns of U (m x n, in: A) are
 * rotated pairwise until orthogonal, so that on return U = A V with V (n x n) orthogonal and the column
 * norms of U the singular values. Zero columns stay zero. Returns the number of sweeps or -1. */
static int jacobi_svd(int m, int n, double *U, int ldu, double *V, int ldv)
{
    int sweep, p, q, i;
    double frob2 = 0.0, tiny2;
    for (i = 0; i < n; ++i) {
        for (p = 0; p < n; ++p)
            V[i * ldv + p] = (i == p) ? 1.0 : 0.0;
    }
    for (i = 0; i < m; ++i)
        for (p = 0; p < n; ++p)
            frob2 += U[i * ldu + p] * U[i * ldu + p];
    /* a column at rounding level (norm <= eps ||A||_F, below every rank tolerance used here) is a null
     * direction already: rotating it is noise (and its products underflow), so it is left alone */
    tiny2 = DBL_EPSILON * DBL_EPSILON * frob2;
    for (sweep = 0; sweep < 80; ++sweep) {
        int rotated = 0;
        for (p = 0; p < n - 1; ++p) {
            for (q = p + 1; q < n; ++q) {
                double alpha = 0.0, beta = 0.0, gamma = 0.0, zeta, t, c, s;
                for (i = 0; i < m; ++i) {
                    double up = U[i * ldu + p], uq = U[i * ldu + q];
                    alpha += up * up;
                    beta += uq * uq;
                    gamma += up * uq;
                }
                if (gamma == 0.0 || fabs(gamma) <= DBL_EPSILON * sqrt(alpha) * sqrt(beta)
                    || alpha <= tiny2 || beta <= tiny2)
                    continue;
                rotated = 1;
                zeta = (beta - alpha) / (2.0 * gamma);
                t = (zeta >= 0.0 ? 1.0 : -1.0) / (fabs(zeta) + hypot(1.0, zeta));
                c = 1.0 / sqrt(1.0 + t * t);
                s = c * t;
                for (i = 0; i < m; ++i) {
                    double up = U[i * ldu + p], uq = U[i * ldu + q];
                    U[i * ldu + p] = c * up - s * uq;
                    U[i * ldu + q] = s * up + c * uq;
                }
                for (i = 0; i < n; ++i) {
                    double vp = V[i * ldv + p], vq = V[i * ldv + q];
                    V[i * ldv + p] = c * vp - s * vq;
                    V[i * ldv + q] = s * vp + c * vq;
                }
            }
        }
        if (!rotated)
            return sweep + 1;
    }
    return -1;
}

/* The singular values of U's columns after jacobi_svd, and their order (descending) in idx. */
static void sv_sorted(int m, int n, const double *U, int ldu, double *s, int *idx)
{
    int i, j;
    for (j = 0; j < n; ++j) {
        double acc = 0.0;
        for (i = 0; i < m; ++i)
            acc += U[i * ldu + j] * U[i * ldu + j];
        s[j] = sqrt(acc);
        idx[j] = j;
    }
    for (i = 1; i < n; ++i) {          /* insertion sort, stable */
        int k = idx[i];
        j = i - 1;
        while (j >= 0 && s[idx[j]] < s[k]) {
            idx[j + 1] = idx[j];
            --j;
        }
        idx[j + 1] = k;
    }
}

/* Minimum-norm least squares by the SVD: x = sum over s_i > rcond s_max of v_i (U_i . b) / s_i^2. */
static int lstsq_svd(int m, int n, const double *A, int lda, const double *b, double *x, double rcond)
{
    double U[MAXR * MAXC], V[MAXC * MAXC], s[MAXC];
    int idx[MAXC], i, j, r;
    for (i = 0; i < m; ++i)
        for (j = 0; j < n; ++j)
            U[i * MAXC + j] = A[i * lda + j];
    if (jacobi_svd(m, n, U, MAXC, V, MAXC) < 0)
        return SC_THR_ENOCONV;
    sv_sorted(m, n, U, MAXC, s, idx);
    for (j = 0; j < n; ++j)
        x[j] = 0.0;
    for (r = 0; r < n; ++r) {
        int c = idx[r];
        double ub = 0.0, coef;
        if (!(s[c] > rcond * s[idx[0]]) || s[c] == 0.0)
            break;
        for (i = 0; i < m; ++i)
            ub += U[i * MAXC + c] * b[i];
        coef = ub / (s[c] * s[c]);
        for (j = 0; j < n; ++j)
            x[j] += V[j * MAXC + c] * coef;
    }
    return 0;
}

int sc_thr_lstsq(int m, int n, const double *A, int lda, const double *b, double *x)
{
    /* Householder QR when A has at least as many rows as columns and is well conditioned (the usual
     * case: the lsq stage's matrix has full column rank by its Tikhonov rows); the SVD otherwise. */
    double R[MAXR * MAXC], y[MAXR];
    int i, j, k;
    double rmax = 0.0, rmin = INFINITY;
    if (m <= 0 || n <= 0 || m > MAXR || n > MAXC)
        return SC_THR_ENOCONV;
    if (m >= n) {
        for (i = 0; i < m; ++i) {
            y[i] = b[i];
            for (j = 0; j < n; ++j)
                R[i * MAXC + j] = A[i * lda + j];
        }
        for (k = 0; k < n; ++k) {
            double norm = 0.0, alpha, vnorm2, v0;
            for (i = k; i < m; ++i)
                norm += R[i * MAXC + k] * R[i * MAXC + k];
            norm = sqrt(norm);
            if (norm == 0.0) {
                rmin = 0.0;
                break;
            }
            alpha = R[k * MAXC + k] > 0.0 ? -norm : norm;
            v0 = R[k * MAXC + k] - alpha;           /* v = x - alpha e_1, stored in column k below */
            R[k * MAXC + k] = v0;
            vnorm2 = v0 * v0;
            for (i = k + 1; i < m; ++i)
                vnorm2 += R[i * MAXC + k] * R[i * MAXC + k];
            for (j = k + 1; j < n; ++j) {
                double d = 0.0, g;
                for (i = k; i < m; ++i)
                    d += R[i * MAXC + k] * R[i * MAXC + j];
                g = 2.0 * d / vnorm2;
                for (i = k; i < m; ++i)
                    R[i * MAXC + j] -= g * R[i * MAXC + k];
            }
            {
                double d = 0.0, g;
                for (i = k; i < m; ++i)
                    d += R[i * MAXC + k] * y[i];
                g = 2.0 * d / vnorm2;
                for (i = k; i < m; ++i)
                    y[i] -= g * R[i * MAXC + k];
            }
            R[k * MAXC + k] = alpha;
            if (fabs(alpha) > rmax)
                rmax = fabs(alpha);
            if (fabs(alpha) < rmin)
                rmin = fabs(alpha);
        }
        if (rmin > 1e3 * (double)m * DBL_EPSILON * rmax) {
            for (k = n - 1; k >= 0; --k) {
                double acc = y[k];
                for (j = k + 1; j < n; ++j)
                    acc -= R[k * MAXC + j] * x[j];
                x[k] = acc / R[k * MAXC + k];
            }
            return 0;
        }
    }
    return lstsq_svd(m, n, A, lda, b, x, (double)(m > n ? m : n) * DBL_EPSILON);
}

/* ---------------------------------------------------------------------------------------------------
 * Bounded-variable least squares (Stark and Parker, Computational Statistics 10 (1995) 129-141)
 * --------------------------------------------------------------------------------------------------- */

/* z = lstsq(A[:, F], b - A[:, ~free] x[~free]) */
static int free_solve(int m, int n, const double *A, int lda, const double *b, const double *x,
                      const int *isfree, int *F, int *nf, double *z)
{
    double Af[MAXR * MAXC], r[MAXR];
    int i, j, c = 0;
    for (j = 0; j < n; ++j)
        if (isfree[j])
            F[c++] = j;
    *nf = c;
    if (c == 0)
        return 0;
    for (i = 0; i < m; ++i) {
        double acc = 0.0;
        for (j = 0; j < n; ++j)
            if (!isfree[j])
                acc += A[i * lda + j] * x[j];
        r[i] = b[i] - acc;
        for (j = 0; j < c; ++j)
            Af[i * MAXC + j] = A[i * lda + F[j]];
    }
    return sc_thr_lstsq(m, c, Af, MAXC, r, z);
}

int sc_thr_bvls(int m, int n, const double *A, int lda, const double *b, const double *lo, const double *hi,
                const double *x0, double *x, char *msg, size_t msg_len)
{
    int isfree[SC_THR_MAX], blocked[SC_THR_MAX], F[SC_THR_MAX], nf, i, j, it, inner;
    int max_iter = 10 * n + 10;
    double z[MAXC], amax = 0.0, bmax = 0.0, dmax = 0.0, scale, tol;
    if (n < 1 || n > SC_THR_MAX || m > MAXR) {
        set_msg(msg, msg_len, "bounded least squares: %d columns (1 to %d)", n, SC_THR_MAX);
        return SC_THR_EPARAM;
    }
    for (j = 0; j < n; ++j) {
        x[j] = clip(x0 ? x0[j] : 0.0, lo[j], hi[j]);
        isfree[j] = hi[j] > lo[j] && (!x0 || (x[j] > lo[j] && x[j] < hi[j]));
        blocked[j] = 0;
        if (fabs(hi[j] - lo[j]) > dmax)
            dmax = fabs(hi[j] - lo[j]);
    }
    for (i = 0; i < m; ++i) {
        if (fabs(b[i]) > bmax)
            bmax = fabs(b[i]);
        for (j = 0; j < n; ++j)
            if (fabs(A[i * lda + j]) > amax)
                amax = fabs(A[i * lda + j]);
    }
    scale = amax * (bmax >= amax * dmax ? bmax : amax * dmax);
    tol = 1e-13 * scale;
    for (it = 0; it < max_iter; ++it) {
        double w[SC_THR_MAX], wbest = -1.0;
        int jbest = -1;
        /* inner loop: move the free variables towards their unconstrained solution */
        for (inner = 0; inner < n + 1; ++inner) {
            double alpha = INFINITY, alphas[SC_THR_MAX], bound[SC_THR_MAX];
            int out[SC_THR_MAX], anyout = 0;
            if (free_solve(m, n, A, lda, b, x, isfree, F, &nf, z) != 0)
                goto noconv;
            if (nf == 0)
                break;
            for (i = 0; i < nf; ++i) {
                int c = F[i];
                out[i] = z[i] > hi[c] || z[i] < lo[c];
                bound[i] = z[i] > hi[c] ? hi[c] : lo[c];
                alphas[i] = out[i] ? (bound[i] - x[c]) / (z[i] - x[c]) : INFINITY;
                if (alphas[i] < alpha)
                    alpha = alphas[i];
                anyout |= out[i];
            }
            if (!anyout) {
                for (i = 0; i < nf; ++i)
                    x[F[i]] = z[i];
                break;
            }
            alpha = alpha < 0.0 ? 0.0 : (alpha > 1.0 ? 1.0 : alpha);
            for (i = 0; i < nf; ++i)
                x[F[i]] = x[F[i]] + alpha * (z[i] - x[F[i]]);
            for (i = 0; i < nf; ++i) {
                if (out[i] && alphas[i] <= alpha + 1e-15) {
                    x[F[i]] = bound[i];
                    isfree[F[i]] = 0;
                }
            }
        }
        for (j = 0; j < n; ++j)
            x[j] = clip(x[j], lo[j], hi[j]);
        /* KKT: w = -gradient; held at lo wants to rise if w > 0, held at hi wants to fall if w < 0 */
        {
            double r[MAXR];
            for (i = 0; i < m; ++i) {
                double acc = 0.0;
                for (j = 0; j < n; ++j)
                    acc += A[i * lda + j] * x[j];
                r[i] = b[i] - acc;
            }
            for (j = 0; j < n; ++j) {
                double acc = 0.0;
                for (i = 0; i < m; ++i)
                    acc += A[i * lda + j] * r[i];
                w[j] = acc;
            }
        }
        for (j = 0; j < n; ++j) {
            int want = !isfree[j] && !blocked[j] && hi[j] > lo[j]
                       && ((x[j] <= lo[j] && w[j] > tol) || (x[j] >= hi[j] && w[j] < -tol));
            if (want && fabs(w[j]) > wbest) {
                wbest = fabs(w[j]);
                jbest = j;
            }
        }
        if (jbest < 0)
            return 0;
        isfree[jbest] = 1;
        /* a freed variable must move into the box (else rounding: keep it held, look no more at it) */
        if (free_solve(m, n, A, lda, b, x, isfree, F, &nf, z) != 0)
            goto noconv;
        {
            double zj = 0.0;
            for (i = 0; i < nf; ++i)
                if (F[i] == jbest)
                    zj = z[i];
            j = jbest;
            if ((x[j] <= lo[j] && zj <= lo[j]) || (x[j] >= hi[j] && zj >= hi[j])) {
                isfree[j] = 0;
                blocked[j] = 1;
            } else {
                for (i = 0; i < n; ++i)
                    blocked[i] = 0;
            }
        }
    }
noconv:
    set_msg(msg, msg_len, "bounded least squares did not converge in %d iterations", max_iter);
    return SC_THR_ENOCONV;
}

/* ---------------------------------------------------------------------------------------------------
 * Non-negative least squares (Lawson and Hanson, Solving Least Squares Problems, 1974, ch. 23, NNLS)
 * --------------------------------------------------------------------------------------------------- */

/* s = 0; s[P] = lstsq(E[:, P], e) */
static int nnls_solve(int m, int n, const double *E, int lde, const double *e, const int *P, double *s)
{
    double Ep[MAXR * MAXC], z[MAXC];
    int idx[MAXC], i, j, c = 0, rc;
    for (j = 0; j < n; ++j) {
        s[j] = 0.0;
        if (P[j])
            idx[c++] = j;
    }
    if (c == 0)
        return 0;
    for (i = 0; i < m; ++i)
        for (j = 0; j < c; ++j)
            Ep[i * MAXC + j] = E[i * lde + idx[j]];
    /* the minimum-norm solution by the SVD: columns of nearly parallel limits make E[:, P] ill conditioned */
    rc = lstsq_svd(m, c, Ep, MAXC, e, z, (double)(m > c ? m : c) * DBL_EPSILON);
    for (j = 0; j < c; ++j)
        s[idx[j]] = z[j];
    return rc;
}

int sc_thr_nnls(int m, int n, const double *E, int lde, const double *e, double *u, char *msg, size_t msg_len)
{
    int P[MAXC], skip[MAXC], i, j, it, inner, max_iter = 10 * n + 10;
    double s[MAXC], w[MAXC], colmax = 0.0, tol;
    if (n > MAXC || m > MAXR) {
        set_msg(msg, msg_len, "the lsq tie-break: %d constraints is too many", n);
        return SC_THR_EPARAM;
    }
    for (j = 0; j < n; ++j) {
        double acc = 0.0;
        for (i = 0; i < m; ++i)
            acc += fabs(E[i * lde + j]);
        if (acc > colmax)
            colmax = acc;
        u[j] = 0.0;
        P[j] = 0;
        skip[j] = 0;     /* columns whose entry would not be positive (rounding): not tried again */
    }
    tol = 10.0 * DBL_EPSILON * colmax * (double)(m > n ? m : n);
    for (it = 0; it < max_iter; ++it) {
        double best = -INFINITY;
        int jbest = -1;
        {
            double r[MAXR];
            for (i = 0; i < m; ++i) {
                double acc = 0.0;
                for (j = 0; j < n; ++j)
                    acc += E[i * lde + j] * u[j];
                r[i] = e[i] - acc;
            }
            for (j = 0; j < n; ++j) {
                double acc = 0.0;
                for (i = 0; i < m; ++i)
                    acc += E[i * lde + j] * r[i];
                w[j] = acc;
            }
        }
        for (j = 0; j < n; ++j)
            if (!P[j] && !skip[j] && w[j] > tol && w[j] > best) {
                best = w[j];
                jbest = j;
            }
        if (jbest < 0)
            return 0;
        P[jbest] = 1;
        if (nnls_solve(m, n, E, lde, e, P, s) != 0)
            break;
        if (!(s[jbest] > 0.0)) {
            P[jbest] = 0;
            skip[jbest] = 1;
            continue;
        }
        for (j = 0; j < n; ++j)
            skip[j] = 0;
        for (inner = 0; inner < n + 1; ++inner) {
            int allpos = 1;
            double alpha = INFINITY;
            if (inner > 0 && nnls_solve(m, n, E, lde, e, P, s) != 0)
                goto noconv;
            for (j = 0; j < n; ++j)
                if (P[j] && !(s[j] > 0.0))
                    allpos = 0;
            if (allpos) {
                for (j = 0; j < n; ++j)
                    u[j] = s[j];
                break;
            }
            for (j = 0; j < n; ++j)
                if (P[j] && s[j] <= 0.0) {
                    double a = u[j] / (u[j] - s[j]);
                    if (a < alpha)
                        alpha = a;
                }
            for (j = 0; j < n; ++j) {
                u[j] = u[j] + alpha * (s[j] - u[j]);
                P[j] = P[j] && u[j] > tol;
                if (!P[j])
                    u[j] = 0.0;
            }
        }
    }
noconv:
    set_msg(msg, msg_len, "the lsq tie-break (NNLS) did not converge in %d iterations", max_iter);
    return SC_THR_ENOCONV;
}

/* ---------------------------------------------------------------------------------------------------
 * The lsq stage's tie-break: the least ||W^(1/2) f|| among the thrusts within the limits with B f = B f1
 * --------------------------------------------------------------------------------------------------- */

/* In g = W^(1/2) f the thrusts with B f = B f1 are g1 + N z (N: orthonormal null space of Bw), so this
 * is min ||g1 + N z|| subject to lo <= (g1 + N z) / sw <= hi in k = n - rank(B) variables: with
 * x = z - z_u, z_u = -N^T g1, min ||x|| subject to G x >= h (Lawson and Hanson 1974, ch. 23, LDP, solved
 * through NNLS: robust to the nearly parallel limits of thruster pairs). Unique, so the result depends on
 * f1 only through its wrench. Thrusters whose row of N is zero keep f1's value. */
static int tie_break(const sc_thr_model *m, double *f)
{
    const int n = m->p.n, k = m->k;
    const double *lo = m->p.f_min, *hi = m->p.f_max, *sw = m->sw;
    double g1[SC_THR_MAX], zu[SC_THR_MAX], x[SC_THR_MAX], base[SC_THR_MAX];
    double G[2 * SC_THR_MAX][SC_THR_MAX], h[2 * SC_THR_MAX];
    int J[SC_THR_MAX], nj = 0, i, a, c, rows, allneg = 1, held[SC_THR_MAX], rc = 0;
    double tol[SC_THR_MAX];
    for (i = 0; i < n; ++i) {
        double nn = 0.0;
        g1[i] = sw[i] * f[i];
        for (a = 0; a < k; ++a)
            nn += m->Nul[i][a] * m->Nul[i][a];
        if (sqrt(nn) > 1e-12)
            J[nj++] = i;
    }
    for (a = 0; a < k; ++a) {                      /* the unconstrained minimiser */
        double acc = 0.0;
        for (i = 0; i < n; ++i)
            acc += m->Nul[i][a] * g1[i];
        zu[a] = -acc;
    }
    rows = 2 * nj;
    for (c = 0; c < nj; ++c) {
        int r = J[c];
        double acc = 0.0;
        for (a = 0; a < k; ++a)
            acc += m->Nul[r][a] * zu[a];
        base[c] = acc + g1[r];
        /* upper -N_j x >= N_j z_u + g1_j - sw_j hi_j, lower N_j x >= sw_j lo_j - g1_j - N_j z_u */
        for (a = 0; a < k; ++a) {
            G[c][a] = -m->Nul[r][a];
            G[nj + c][a] = m->Nul[r][a];
        }
        h[c] = base[c] - sw[r] * hi[r];
        h[nj + c] = sw[r] * lo[r] - base[c];
    }
    for (c = 0; c < rows; ++c)
        if (h[c] > 0.0)
            allneg = 0;
    for (a = 0; a < k; ++a)
        x[a] = 0.0;
    if (!allneg) {
        double E[SC_THR_MAX + 1][2 * SC_THR_MAX], e[SC_THR_MAX + 1], u[2 * SC_THR_MAX], scale = 0.0, rlast;
        double Ga[2 * SC_THR_MAX][SC_THR_MAX], ha[2 * SC_THR_MAX];
        int na = 0;
        for (c = 0; c < rows; ++c)
            if (fabs(h[c]) > scale)
                scale = fabs(h[c]);
        for (c = 0; c < rows; ++c) {
            for (a = 0; a < k; ++a)
                E[a][c] = G[c][a];
            E[k][c] = h[c] / scale;
        }
        for (a = 0; a < k; ++a)
            e[a] = 0.0;
        e[k] = 1.0;
        rc = sc_thr_nnls(k + 1, rows, &E[0][0], 2 * SC_THR_MAX, e, u, NULL, 0);
        rlast = -1.0;
        for (c = 0; rc == 0 && c < rows; ++c)
            rlast += E[k][c] * u[c];
        if (rc == 0 && rlast < 0.0) {
            /* the limits that hold at the solution are those with a positive dual; x is the least-norm
             * point of their intersection */
            for (c = 0; c < rows; ++c)
                if (u[c] > 0.0) {
                    for (a = 0; a < k; ++a)
                        Ga[na][a] = G[c][a];
                    ha[na++] = h[c];
                }
            if (na > 0 && sc_thr_lstsq(na, k, &Ga[0][0], SC_THR_MAX, ha, x) != 0)
                rc = SC_THR_ENOCONV;
        } else {
            rc = SC_THR_ENOCONV;
        }
        if (rc != 0) {
            /* rounding defeated the LDP (it is feasible: f1 is within the limits): keep f1's point, x = -z_u,
             * which the least-norm step below still improves over the thrusters off their limits */
            for (a = 0; a < k; ++a)
                x[a] = -zu[a];
        }
    }
    for (c = 0; c < nj; ++c) {
        int r = J[c];
        double acc = 0.0;
        for (a = 0; a < k; ++a)
            acc += m->Nul[r][a] * (zu[a] + x[a]);
        f[r] = (g1[r] + acc) / sw[r];
    }
    for (i = 0; i < n; ++i)
        f[i] = clip(f[i], lo[i], hi[i]);
    /* where nearly parallel limits meet (thruster pairs), x carries ~1e-6 N of rounding: with the limits it
     * found held, the others are the least-norm thrusts that make f1's wrench exactly (weighted
     * pseudo-inverse of their columns), kept when they are within their limits */
    {
        int F[SC_THR_MAX], nf = 0, r, ok = 1;
        double BWF[6 * SC_THR_MAX], rhs[6], g[SC_THR_MAX];
        for (i = 0; i < n; ++i) {
            double l = fabs(lo[i]), u = fabs(hi[i]);
            tol[i] = 1e-9 * (l > u ? l : u);
            held[i] = (f[i] - lo[i] <= tol[i]) || (hi[i] - f[i] <= tol[i]);
            if (!held[i])
                F[nf++] = i;
        }
        if (nf > 0) {
            for (r = 0; r < 6; ++r) {
                double acc = 0.0, acc2 = 0.0;
                for (i = 0; i < n; ++i) {
                    acc += m->Bw[r][i] * g1[i];
                    if (held[i])
                        acc2 += m->Bw[r][i] * (sw[i] * f[i]);
                }
                rhs[r] = acc - acc2;
                for (c = 0; c < nf; ++c)
                    BWF[r * SC_THR_MAX + c] = m->Bw[r][F[c]];
            }
            if (lstsq_svd(6, nf, BWF, SC_THR_MAX, rhs, g, 1e-15) != 0)
                ok = 0;
            for (c = 0; ok && c < nf; ++c) {
                double fF = g[c] / sw[F[c]];
                if (!(fF >= lo[F[c]] - tol[F[c]] && fF <= hi[F[c]] + tol[F[c]]))
                    ok = 0;
            }
            if (ok)
                for (c = 0; c < nf; ++c)
                    f[F[c]] = g[c] / sw[F[c]];
        }
    }
    for (i = 0; i < n; ++i)
        f[i] = clip(f[i], lo[i], hi[i]);
    return 0;
}

/* ---------------------------------------------------------------------------------------------------
 * Geometry (Fossen 2021 Sec. 11.2, eq. (11.11) ff.)
 * --------------------------------------------------------------------------------------------------- */

void sc_thr_axis_from_rpy(double roll, double pitch, double yaw, double a[3])
{
    double cp = cos(pitch);
    (void)roll;                         /* a rotation about the thrust axis does not move it */
    a[0] = cos(yaw) * cp;
    a[1] = sin(yaw) * cp;
    a[2] = -sin(pitch);
}

void sc_thr_column(const double r[3], const double a[3], double col[6])
{
    col[0] = a[0];                      /* t_i = [a_i; r_i x a_i] */
    col[1] = a[1];
    col[2] = a[2];
    col[3] = r[1] * a[2] - r[2] * a[1];
    col[4] = r[2] * a[0] - r[0] * a[2];
    col[5] = r[0] * a[1] - r[1] * a[0];
}

/* ---------------------------------------------------------------------------------------------------
 * Model set-up
 * --------------------------------------------------------------------------------------------------- */

int sc_thr_init(sc_thr_model *m, const sc_thr_params *p, char *msg, size_t msg_len)
{
    int n = p->n, i, r, c;
    double U[MAXR * MAXC], V[MAXC * MAXC], s[MAXC], eps, tol;
    int idx[MAXC];
    if (n < 1 || n > SC_THR_MAX) {
        set_msg(msg, msg_len, "the number of thrusters must be 1 to %d, got %d", SC_THR_MAX, n);
        return SC_THR_EPARAM;
    }
    if (p->method != SC_THR_PINV_CLIP && p->method != SC_THR_PINV_SCALE && p->method != SC_THR_LSQ) {
        set_msg(msg, msg_len, "'allocation' must be 0 (pinv-clip), 1 (pinv-scale) or 2 (lsq), got %d",
                (int)p->method);
        return SC_THR_EPARAM;
    }
    for (i = 0; i < n; ++i) {
        for (r = 0; r < 6; ++r)
            if (!isfinite(p->B[r][i])) {
                set_msg(msg, msg_len, "'thruster%d' column of the configuration matrix must be finite, got %g",
                        i, p->B[r][i]);
                return SC_THR_EPARAM;
            }
        if (!isfinite(p->f_max[i]) || !(p->f_max[i] >= 0.0)) {
            set_msg(msg, msg_len, "'thruster%d.f_max' must be a finite number >= 0 N, got %g", i, p->f_max[i]);
            return SC_THR_EPARAM;
        }
        if (!isfinite(p->f_min[i]) || !(p->f_min[i] <= 0.0)) {
            set_msg(msg, msg_len, "'thruster%d.f_min' must be a finite number <= 0 N, got %g", i, p->f_min[i]);
            return SC_THR_EPARAM;
        }
        if (!isfinite(p->T[i]) || !(p->T[i] >= 0.0)) {
            set_msg(msg, msg_len, "'thruster%d.T' must be a finite number >= 0 s, got %g", i, p->T[i]);
            return SC_THR_EPARAM;
        }
        if (!isfinite(p->weight[i]) || !(p->weight[i] > 0.0)) {
            set_msg(msg, msg_len, "'thruster%d.weight' must be a finite number > 0, got %g", i, p->weight[i]);
            return SC_THR_EPARAM;
        }
    }
    for (r = 0; r < 6; ++r)
        if (!isfinite(p->dof_weight[r]) || !(p->dof_weight[r] > 0.0)) {
            static const char *names[6] = {"X", "Y", "Z", "K", "M", "N"};
            set_msg(msg, msg_len, "'dof_weight.%s' must be a finite number > 0, got %g", names[r], p->dof_weight[r]);
            return SC_THR_EPARAM;
        }
    memset(m, 0, sizeof *m);
    m->p = *p;
    for (i = n; i < SC_THR_MAX; ++i) {      /* unused slots: idle */
        for (r = 0; r < 6; ++r)
            m->p.B[r][i] = 0.0;
        m->p.f_max[i] = m->p.f_min[i] = m->p.T[i] = 0.0;
        m->p.weight[i] = 1.0;
    }
    m->n_active = 0;
    for (i = 0; i < n; ++i) {
        int nz = 0;
        for (r = 0; r < 6; ++r)
            nz |= p->B[r][i] != 0.0;
        m->active[i] = p->f_max[i] > p->f_min[i] && nz;
        m->n_active += m->active[i];
        m->sw[i] = sqrt(p->weight[i]);
    }
    for (r = 0; r < 6; ++r)
        m->sq[r] = sqrt(p->dof_weight[r]);

    /* rank of B (numpy's matrix_rank tolerance: s_max max(6, n) eps) */
    for (r = 0; r < 6; ++r)
        for (i = 0; i < n; ++i)
            U[r * MAXC + i] = p->B[r][i];
    if (jacobi_svd(6, n, U, MAXC, V, MAXC) < 0)
        goto noconv;
    sv_sorted(6, n, U, MAXC, s, idx);
    {
        int rank = 0;
        tol = s[idx[0]] * (double)(n > 6 ? n : 6) * DBL_EPSILON;
        for (i = 0; i < n; ++i)
            rank += s[idx[i]] > tol;
        m->full_rank = rank == 6;
    }

    /* weighted pseudo-inverse B_W^+ = W^(-1/2) (B W^(-1/2))^+ (Fossen 2021 eq. (11.43)) */
    for (r = 0; r < 6; ++r)
        for (i = 0; i < n; ++i)
            m->Bw[r][i] = p->B[r][i] * (1.0 / m->sw[i]);
    for (r = 0; r < 6; ++r)
        for (i = 0; i < n; ++i)
            U[r * MAXC + i] = m->Bw[r][i];
    if (jacobi_svd(6, n, U, MAXC, V, MAXC) < 0)
        goto noconv;
    sv_sorted(6, n, U, MAXC, s, idx);
    for (i = 0; i < n; ++i)
        for (r = 0; r < 6; ++r) {
            double acc = 0.0;
            for (c = 0; c < n; ++c) {
                int j = idx[c];
                if (!(s[j] > 1e-15 * s[idx[0]]) || s[j] == 0.0)
                    break;
                acc += V[i * MAXC + j] * U[r * MAXC + j] / (s[j] * s[j]);
            }
            m->B_pinv[i][r] = acc * (1.0 / m->sw[i]);
        }

    /* the lsq stage: A = [Q^(1/2) B; sqrt(eps) W^(1/2)], eps = LSQ_EPS ||Q^(1/2) B||_2^2 */
    for (r = 0; r < 6; ++r)
        for (i = 0; i < n; ++i)
            U[r * MAXC + i] = m->sq[r] * p->B[r][i];
    if (jacobi_svd(6, n, U, MAXC, V, MAXC) < 0)
        goto noconv;
    sv_sorted(6, n, U, MAXC, s, idx);
    eps = LSQ_EPS * s[idx[0]] * s[idx[0]];
    for (r = 0; r < 6; ++r)
        for (i = 0; i < n; ++i)
            m->A[r][i] = m->sq[r] * p->B[r][i];
    for (r = 0; r < n; ++r)
        for (i = 0; i < n; ++i)
            m->A[6 + r][i] = (r == i) ? sqrt(eps) * m->sw[i] : 0.0;

    /* the tie-break's null space: Bw restricted to the thrusters that can move (rank by numpy's default
     * SVD tolerance, max(6, n) eps s_max) */
    {
        int cols[SC_THR_MAX], nc = 0, rank = 0;
        for (i = 0; i < n; ++i)
            if (p->f_max[i] > p->f_min[i])
                cols[nc++] = i;
        m->k = 0;
        if (nc > 0) {
            for (r = 0; r < 6; ++r)
                for (c = 0; c < nc; ++c)
                    U[r * MAXC + c] = m->Bw[r][cols[c]];
            if (jacobi_svd(6, nc, U, MAXC, V, MAXC) < 0)
                goto noconv;
            sv_sorted(6, nc, U, MAXC, s, idx);
            tol = (double)(n > 6 ? n : 6) * DBL_EPSILON * s[idx[0]];
            for (c = 0; c < nc; ++c)
                rank += s[idx[c]] > tol;
            if (rank > 6)
                rank = 6;
            if (rank < nc) {
                m->k = nc - rank;
                for (c = rank; c < nc; ++c)
                    for (i = 0; i < nc; ++i)
                        m->Nul[cols[i]][c - rank] = V[i * MAXC + idx[c]];
            }
        }
    }
    if (msg && msg_len > 0)
        msg[0] = '\0';
    return 0;
noconv:
    set_msg(msg, msg_len, "the SVD of the configuration matrix (%d thrusters) did not converge", n);
    return SC_THR_EPARAM;
}

/* ---------------------------------------------------------------------------------------------------
 * Allocation, wrench, lag
 * --------------------------------------------------------------------------------------------------- */

int sc_thr_allocate(const sc_thr_model *m, sc_thr_warm *warm, const double u[6], sc_thr_allocation *out,
                    char *msg, size_t msg_len)
{
    const int n = m->p.n;
    const double *lo = m->p.f_min, *hi = m->p.f_max;
    double f0[SC_THR_MAX], f[SC_THR_MAX] = {0.0};
    int i, r, feasible = 1, rc, at = 0;
    for (r = 0; r < 6; ++r)
        if (!isfinite(u[r])) {
            set_msg(msg, msg_len, "the commanded wrench u must be finite, got u[%d] = %g", r, u[r]);
            return SC_THR_EINPUT;
        }
    for (i = 0; i < n; ++i) {
        double acc = 0.0;
        for (r = 0; r < 6; ++r)
            acc += m->B_pinv[i][r] * u[r];
        f0[i] = acc;
        feasible &= f0[i] <= hi[i] && f0[i] >= lo[i];
    }
    if (feasible && (m->full_rank || m->p.method != SC_THR_LSQ)) {
        memcpy(f, f0, sizeof f);
    } else if (m->p.method == SC_THR_PINV_CLIP) {
        for (i = 0; i < n; ++i)
            f[i] = clip(f0[i], lo[i], hi[i]);
    } else if (m->p.method == SC_THR_PINV_SCALE) {
        /* the largest s in [0, 1] with lo <= s f0 <= hi */
        double s = 1.0;
        for (i = 0; i < n; ++i) {
            if (f0[i] > hi[i]) {
                double q = hi[i] / f0[i];
                s = q < s ? q : s;
            } else if (f0[i] < lo[i]) {
                double q = lo[i] / f0[i];
                s = q < s ? q : s;
            }
        }
        for (i = 0; i < n; ++i)
            f[i] = s * f0[i];
    } else {
        double b[6 + SC_THR_MAX];
        for (r = 0; r < 6; ++r)
            b[r] = m->sq[r] * u[r];
        for (i = 0; i < n; ++i)
            b[6 + i] = 0.0;
        rc = sc_thr_bvls(6 + n, n, &m->A[0][0], SC_THR_MAX, b, lo, hi,
                         (warm && warm->has_last) ? warm->last : NULL, f, msg, msg_len);
        if (rc != 0)
            return rc;
        if (warm) {
            memcpy(warm->last, f, sizeof warm->last);
            warm->has_last = 1;
        }
        if (m->k > 0)
            tie_break(m, f);
    }
    for (i = 0; i < n; ++i)
        out->f[i] = f[i];
    for (i = n; i < SC_THR_MAX; ++i)
        out->f[i] = 0.0;
    for (r = 0; r < 6; ++r) {
        double acc = 0.0;
        for (i = 0; i < n; ++i)
            acc = acc + m->p.B[r][i] * f[i];
        out->tau[r] = acc;
        out->residual[r] = u[r] - acc;
    }
    for (i = 0; i < n; ++i)
        at += m->active[i] && (fabs(f[i] - hi[i]) <= 1e-9 * fabs(hi[i]) || fabs(f[i] - lo[i]) <= 1e-9 * fabs(lo[i]));
    out->saturated_fraction = feasible ? 0.0 : (double)at / (double)(m->n_active >= 1 ? m->n_active : 1);
    return 0;
}

void sc_thr_wrench(const sc_thr_model *m, const double *f, double tau[6])
{
    int r, j;
    for (r = 0; r < 6; ++r) {       /* tau = B f (Fossen 2021 eq. (11.11)), each row left to right */
        double acc = 0.0;
        for (j = 0; j < m->p.n; ++j)
            acc = acc + m->p.B[r][j] * f[j];
        tau[r] = acc;
    }
}

double sc_thr_lag_factor(double h, double T)
{
    return T > 0.0 ? exp(-h / T) : 0.0;
}

void sc_thr_lag_step(int n, const double *f, const double *f_cmd, const double *factor, double *out)
{
    int j;
    for (j = 0; j < n; ++j) {       /* f_{k+1} = f_cmd + (f_k - f_cmd) exp(-h/T) */
        double x = f[j], c = f_cmd[j], a = factor[j];
        out[j] = c + (x - c) * a;
    }
}

void sc_thr_state_init(const sc_thr_model *m, sc_thr_state *s)
{
    (void)m;
    memset(s, 0, sizeof *s);
}

/* the allocation of u, from the state's cache when u is the last input bit for bit */
static int cached_allocation(const sc_thr_model *m, sc_thr_state *s, const double u[6], char *msg, size_t msg_len)
{
    int rc;
    if (s->has_cache && memcmp(s->cache_u, u, sizeof s->cache_u) == 0)
        return 0;
    s->has_cache = 0;
    rc = sc_thr_allocate(m, &s->warm, u, &s->cache, msg, msg_len);
    if (rc != 0)
        return rc;
    memcpy(s->cache_u, u, sizeof s->cache_u);
    s->has_cache = 1;
    return 0;
}

int sc_thr_outputs(const sc_thr_model *m, sc_thr_state *s, const double u[6], int steady_start,
                   sc_thr_allocation *alloc, double tau[6], char *msg, size_t msg_len)
{
    int rc = cached_allocation(m, s, u, msg, msg_len);
    if (rc != 0)
        return rc;
    *alloc = s->cache;
    if (steady_start && !s->stepped)
        memcpy(s->f, alloc->f, sizeof s->f);
    sc_thr_wrench(m, s->f, tau);
    return 0;
}

int sc_thr_step(const sc_thr_model *m, sc_thr_state *s, const double u[6], double h, int steady_start,
                sc_thr_allocation *alloc, char *msg, size_t msg_len)
{
    double factor[SC_THR_MAX];
    int j, rc;
    if (!(h > 0.0) || !isfinite(h)) {
        set_msg(msg, msg_len, "the communication step must be finite and > 0 s, got %g", h);
        return SC_THR_EINPUT;
    }
    rc = cached_allocation(m, s, u, msg, msg_len);
    if (rc != 0)
        return rc;
    *alloc = s->cache;
    if (steady_start && !s->stepped)
        memcpy(s->f, alloc->f, sizeof s->f);
    for (j = 0; j < m->p.n; ++j)
        factor[j] = sc_thr_lag_factor(h, m->p.T[j]);
    sc_thr_lag_step(m->p.n, s->f, alloc->f, factor, s->f);     /* f_cmd held over h, exact lag */
    s->stepped = 1;
    return 0;
}

void sc_thr_state_forget(sc_thr_state *s)
{
    s->has_cache = 0;
}

int sc_thr_state_check(const sc_thr_model *m, const sc_thr_state *s, char *msg, size_t msg_len)
{
    int j;
    if ((s->stepped != 0 && s->stepped != 1) || (s->warm.has_last != 0 && s->warm.has_last != 1)
        || (s->has_cache != 0 && s->has_cache != 1)) {
        set_msg(msg, msg_len, "thruster state: invalid flags");
        return SC_THR_EINPUT;
    }
    for (j = 0; j < SC_THR_MAX; ++j)
        if (!isfinite(s->f[j]) || !isfinite(s->warm.last[j]) || !isfinite(s->cache.f[j])
            || (j >= m->p.n && s->f[j] != 0.0)) {
            set_msg(msg, msg_len, "thruster state: thrust %d is invalid (%g)", j, s->f[j]);
            return SC_THR_EINPUT;
        }
    return 0;
}
