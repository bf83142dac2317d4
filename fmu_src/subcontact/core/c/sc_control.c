/* sc_control: see sc_control.h (the discrete-time form of eqs. (20)-(35) and the PD of Sec. 4). */
#include "sc_control.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "sc_contact.h"
#include "sc_dynamics.h"
#include "sc_kinematics.h"

double sc_sgn(double x)
{
    return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : 0.0);
}

void sc_control_state_init(sc_control_state *s)
{
    memset(s, 0, sizeof *s);
}

/* ---- gains ------------------------------------------------------------------------------------- */

int sc_check_gains(const sc_gain_rule *rules, size_t n, char *msg, size_t msg_len)
{
    size_t i;
    for (i = 0; i < n; i++)
        if (!isfinite(rules[i].value)) {
            if (msg != NULL && msg_len > 0)
                snprintf(msg, msg_len, "gain '%s' must be a finite number, got %g", rules[i].name, rules[i].value);
            return SC_CONTROL_EINVAL;
        }
    for (i = 0; i < n; i++)
        if (rules[i].positive ? !(rules[i].value > 0.0) : rules[i].value < 0.0) {
            if (msg != NULL && msg_len > 0)
                snprintf(msg, msg_len, "gain '%s' must be %s, got %g", rules[i].name,
                         rules[i].positive ? "> 0" : ">= 0", rules[i].value);
            return SC_CONTROL_EINVAL;
        }
    return SC_CONTROL_OK;
}

int sc_check_M_hat(const double M_hat[6], char *msg, size_t msg_len)
{
    int i;
    for (i = 0; i < 6; i++)
        if (!isfinite(M_hat[i]) || !(M_hat[i] > 0.0)) {
            if (msg != NULL && msg_len > 0)
                snprintf(msg, msg_len, "'M_hat[%d]' must be a finite number > 0 (kg or kg m^2), got %g", i + 1,
                         M_hat[i]);
            return SC_CONTROL_EINVAL;
        }
    return SC_CONTROL_OK;
}

int sc_sliding_pd_check(const sc_sliding_pd_gains *g, char *msg, size_t msg_len)
{
    const sc_gain_rule rules[] = {
        {"alpha", g->alpha, 1}, {"sigma", g->sigma, 1}, {"eta", g->eta, 1}, {"mu", g->mu, 1},
        {"beta", g->beta, 0}, {"gamma1", g->gamma1, 0}, {"gamma2", g->gamma2, 0}, {"k_d", g->k_d, 0},
    };
    int rc = sc_check_gains(rules, sizeof rules / sizeof rules[0], msg, msg_len);
    return rc != SC_CONTROL_OK ? rc : sc_check_M_hat(g->M_hat, msg, msg_len);
}

int sc_pd_check(const sc_pd_gains *g, char *msg, size_t msg_len)
{
    const sc_gain_rule rules[] = {{"sigma", g->sigma, 1}, {"alpha", g->alpha, 1}, {"k_p", g->k_p, 0},
                                  {"k_d", g->k_d, 0}};
    int rc = sc_check_gains(rules, sizeof rules / sizeof rules[0], msg, msg_len);
    return rc != SC_CONTROL_OK ? rc : sc_check_M_hat(g->M_hat, msg, msg_len);
}

int sc_sliding_pd_setup(sc_sliding_pd_params *p, const sc_sliding_pd_gains *g, const sc_control_wall *w,
                        char *msg, size_t msg_len)
{
    int i, rc = sc_sliding_pd_check(g, msg, msg_len);
    if (rc != SC_CONTROL_OK)
        return rc;
    memset(p, 0, sizeof *p);
    p->wall = *w;
    for (i = 0; i < 6; i++)
        p->K_d[i] = g->k_d * g->M_hat[i];                       /* K_d = k_d diag(M_hat), eq. (34) */
    p->alpha = g->alpha;
    p->beta = g->beta;
    p->gamma1 = g->gamma1;
    p->gamma2 = g->gamma2;
    p->sigma = g->sigma;
    p->eta = g->eta;
    p->mu = g->mu;
    return SC_CONTROL_OK;
}

int sc_pd_setup(sc_pd_params *p, const sc_pd_gains *g, const sc_control_wall *w, char *msg, size_t msg_len)
{
    int i, rc = sc_pd_check(g, msg, msg_len);
    if (rc != SC_CONTROL_OK)
        return rc;
    memset(p, 0, sizeof *p);
    p->wall = *w;
    for (i = 0; i < 6; i++) {
        p->K_p[i] = g->k_p * g->M_hat[i];                       /* K_p = k_p diag(M_hat) */
        p->K_d[i] = g->k_d * g->M_hat[i];                       /* K_d = k_d diag(M_hat) */
    }
    p->sigma = g->sigma;
    p->alpha = g->alpha;
    return SC_CONTROL_OK;
}

/* ---- the sample ------------------------------------------------------------------------------- */

/* Eqs. (24)-(26): q~ (e), q~dot (f), S_p(t0) (S_p0_out) and S_qp at one sample. At the first sample (first,
 * decay = 1) S_p(t0) is this sample's S_p, so S_qp = 0; decay = exp(-alpha (t - t0)). */
static void errors(const sc_control_input *in, const double R[9], const double T[9], const double S_p0[6],
                   int first, double decay, double sigma, double e[6], double f[6], double S_p0_out[6],
                   double S_qp[6])
{
    double qdot[6], p;
    int i;
    sc_q_dot_rt(R, T, in->v, qdot);                             /* q_dot = J_v^{-1} v, eq. (2) */
    for (i = 0; i < 6; i++) {
        e[i] = in->q[i] - in->q_d[i];                           /* q~ */
        f[i] = qdot[i] - in->q_dot_d[i];                        /* q~dot */
        p = f[i] + sigma * e[i];                                /* S_p, eq. (24) */
        S_p0_out[i] = first ? p : S_p0[i];
        S_qp[i] = p - decay * S_p0_out[i];                      /* S_qp = S_p - S_dp, eqs. (25), (26) */
    }
}

/* Eq. (27): S_F (right-rectangle sum of lambda~, 0 at t0) and Delta_k (0 at the first sample). */
static void force_integral(const sc_control_state *s, double t, const sc_control_input *in, double *S_F,
                           double *dt)
{
    if (s->k == 0) {
        *S_F = 0.0;
        *dt = 0.0;
        return;
    }
    *dt = t - s->t_prev;
    *S_F = s->S_F + *dt * (in->lambda - in->lambda_d);
}

void sc_sliding_pd_output(const sc_sliding_pd_params *p, const sc_control_state *s, double t,
                          const sc_control_input *in, sc_control_output *out, sc_control_state *next)
{
    const int first = s->k == 0;
    double S_F, dt, decay, R[9], T[9], J[6], e[6], f[6], S_p0[6], sv[6], I_F, S_vF, JS, F;
    sc_trig tr;
    int i;

    force_integral(s, t, in, &S_F, &dt);                        /* (27) */
    decay = first ? 1.0 : exp(-p->alpha * (t - s->t0));         /* exp(-alpha (t - t0)) of (25) */
    sc_trig_cs(in->q[3], in->q[4], in->q[5], &tr);              /* R and T at q: shared by (2), (20) and (35) */
    sc_pose_maps(&tr, R, T);
    errors(in, R, T, s->S_p0, first, decay, p->sigma, e, f, S_p0, out->S_qp);        /* (24)-(26) */
    /* J of (20) at the contact point: the plant's normal there when given (a curved surface), else the wall's */
    sc_J_varphi_normalized(in->n_c[0] != 0.0 || in->n_c[1] != 0.0 || in->n_c[2] != 0.0 ? in->n_c : p->wall.n,
                           p->wall.d, p->wall.r_c, R, T, J);

    /* S_qF = S_F: S_dF = S_F(t0) exp(-eta (t - t0)) = 0 since S_F(t0) = 0, eqs. (28), (29) */
    for (i = 0; i < 6; i++)
        next->I_p[i] = s->I_p[i] + dt * sc_sgn(out->S_qp[i]);                        /* int sgn(S_qp) */
    I_F = s->I_F + dt * sc_sgn(S_F);                                                   /* int sgn(S_qF) */
    for (i = 0; i < 6; i++)
        sv[i] = out->S_qp[i] + p->gamma1 * next->I_p[i];                              /* S_vp, eq. (32) */
    S_vF = S_F + p->gamma2 * I_F;                                                      /* S_vF, eq. (33) */
    /* Q S_vp - beta J^T S_vF = S_vp - J^T (J S_vp) - beta J^T S_vF, Q = I - J^T J (20), (31) */
    JS = J[0] * sv[0] + J[1] * sv[1] + J[2] * sv[2] + J[3] * sv[3] + J[4] * sv[4] + J[5] * sv[5];
    F = -in->lambda_d + S_F + p->gamma2 * (tanh(p->mu * S_F) + p->eta * I_F);
    for (i = 0; i < 6; i++)                                                            /* u_q, eq. (34) */
        out->u_q[i] = -p->K_d[i] * (sv[i] - J[i] * JS - p->beta * J[i] * S_vF) + J[i] * F;
    sc_map_u_q_rt(R, T, out->u_q, out->u);                                             /* u = J_v^{-T} u_q (35) */
    out->S_qF = S_F;

    next->k = s->k + 1;
    next->t0 = first ? t : s->t0;
    next->t_prev = t;
    memcpy(next->S_p0, S_p0, sizeof S_p0);
    next->S_F = S_F;
    next->I_F = I_F;
}

void sc_pd_output(const sc_pd_params *p, const sc_control_state *s, double t, const sc_control_input *in,
                  sc_control_output *out, sc_control_state *next)
{
    const int first = s->k == 0;
    double S_F, dt, decay, R[9], T[9], e[6], f[6], S_p0[6];
    sc_trig tr;
    int i;

    sc_trig_cs(in->q[3], in->q[4], in->q[5], &tr);
    sc_pose_maps(&tr, R, T);
    decay = first ? 1.0 : exp(-p->alpha * (t - s->t0));
    errors(in, R, T, s->S_p0, first, decay, p->sigma, e, f, S_p0, out->S_qp);        /* diagnostics (24)-(26) */
    force_integral(s, t, in, &S_F, &dt);                                               /* (27) */
    for (i = 0; i < 6; i++)
        out->u_q[i] = -p->K_p[i] * e[i] - p->K_d[i] * f[i];                           /* -K_p q~ - K_d q~dot */
    sc_map_u_q_rt(R, T, out->u_q, out->u);                                             /* u = J_v^{-T} u_q */
    out->S_qF = S_F;

    next->k = s->k + 1;
    next->t0 = first ? t : s->t0;
    next->t_prev = t;
    memcpy(next->S_p0, S_p0, sizeof S_p0);
    next->S_F = S_F;
    memcpy(next->I_p, s->I_p, sizeof s->I_p);
    next->I_F = s->I_F;
}

/* ---- the sampled force loop's bound -------------------------------------------------------------- */

int sc_force_loop_bound(const sc_sliding_pd_params *p, const double M[36], const double q[6], int algorithm,
                        sc_force_bound *b, char *msg, size_t msg_len)
{
    static const double zero[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    const double k0 = 1.0 + p->gamma2 * p->mu;
    double Mi[36], R[9], T[9], J[6], y[6], z[6], w[6], num, den, G;
    sc_contact_geom cg;
    sc_trig tr;
    int i;
    if (algorithm != SC_MASTER_GAUSS_SEIDEL && algorithm != SC_MASTER_JACOBI) {
        if (msg != NULL && msg_len > 0)
            snprintf(msg, msg_len, "'expected_algorithm' must be 0 (Gauss-Seidel) or 1 (Jacobi), got %d", algorithm);
        return SC_CONTROL_EINVAL;
    }
    if (sc_mat6_inverse(M, Mi) != 0) {
        if (msg != NULL && msg_len > 0)
            snprintf(msg, msg_len, "the force-loop bound needs a non-singular inertia (M_hat)");
        return SC_CONTROL_EINVAL;
    }
    sc_trig_cs(q[3], q[4], q[5], &tr);
    sc_pose_maps(&tr, R, T);
    sc_contact_geometry(p->wall.n, p->wall.d, p->wall.r_c, q[0], q[1], q[2], zero, R, &cg);
    sc_J_varphi_normalized(p->wall.n, p->wall.d, p->wall.r_c, R, T, J);
    for (i = 0; i < 6; i++)
        y[i] = (k0 + p->beta * p->K_d[i]) * J[i];          /* [(1 + gamma2 mu) I + beta K_d] J^T */
    sc_map_u_q_rt(R, T, y, z);                              /* J_v^{-T} (...) */
    sc_mat6_vec(Mi, z, w);
    num = cg.a[0] * w[0] + cg.a[1] * w[1] + cg.a[2] * w[2] + cg.a[3] * w[3] + cg.a[4] * w[4] + cg.a[5] * w[5];
    sc_mat6_vec(Mi, cg.a, w);
    den = cg.a[0] * w[0] + cg.a[1] * w[1] + cg.a[2] * w[2] + cg.a[3] * w[3] + cg.a[4] * w[4] + cg.a[5] * w[5];
    G = num / den;
    if (!(isfinite(G) && G > 0.0)) {
        if (msg != NULL && msg_len > 0)
            snprintf(msg, msg_len, "the force-loop gain G = %g 1/s at this pose is not a finite number > 0", G);
        return SC_CONTROL_EINVAL;
    }
    b->G = G;
    b->algorithm = algorithm;
    b->pad_ = 0;
    b->h_max = (algorithm == SC_MASTER_GAUSS_SEIDEL ? 2.0 : 1.0) / G;
    b->h_no_ringing = (algorithm == SC_MASTER_GAUSS_SEIDEL ? 1.0 : 0.25) / G;
    return SC_CONTROL_OK;
}

int sc_force_bound_warning(const sc_force_bound *b, double h, const char *what, char *msg, size_t msg_len)
{
    if (!(h > 0.0) || !(h >= b->h_max))
        return 0;
    if (msg != NULL && msg_len > 0)
        snprintf(msg, msg_len, "%s = %.6g s breaks the sampled force-loop stability bound h < %.6g s for a %s "
                 "master (Jacobi, e.g. libcosim and ecos: h < 1/G = %.6g s; Gauss-Seidel: h < 2/G = %.6g s; "
                 "G = %.6g 1/s); see docs/force_loop_bound.md", what, h, b->h_max,
                 b->algorithm == SC_MASTER_JACOBI ? "jacobi" : "gauss-seidel", 1.0 / b->G, 2.0 / b->G, b->G);
    return 1;
}

/* ---- the generalised sampled force loop ----------------------------------------------------------- */

#define LOOP_N (SC_LOOP_MAX_DELAY + 6)

static double max_abs(const double *X, int nn)
{
    double m = 0.0;
    int i;
    for (i = 0; i < nn; i++)
        if (fabs(X[i]) > m)
            m = fabs(X[i]);
    return m;
}

/* the spectral radius of the n x n matrix A (row-major) by Gelfand's formula: rho = lim |A^k|^(1/k) on
 * k = 2^m, the squares normalised (|.|: the largest entry), the logarithm of the scale kept divided by k */
static double spectral_radius(const double *A, int n)
{
    double X[LOOP_N * LOOP_N], Y[LOOP_N * LOOP_N], ell = 0.0, w = 1.0, s, acc;
    int i, j, k, it;
    for (i = 0; i < n * n; i++)
        X[i] = A[i];
    for (it = 0; it < 64; it++) {
        s = max_abs(X, n * n);
        if (s == 0.0)
            return 0.0;
        for (i = 0; i < n * n; i++)
            X[i] = X[i] / s;
        ell = ell + w * log(s);
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) {
                acc = 0.0;
                for (k = 0; k < n; k++)
                    acc = acc + X[i * n + k] * X[k * n + j];
                Y[i * n + j] = acc;
            }
        for (i = 0; i < n * n; i++)
            X[i] = Y[i];
        w = 0.5 * w;
    }
    s = max_abs(X, n * n);
    return s == 0.0 ? 0.0 : exp(ell + w * log(s));
}

/* X (n x n, rows: the state's components S | u_0 .. u_e | x | m_0 .. m_d | y; columns: the response to each
 * initial state) advanced over one common period of the loop with gain G */
static void monodromy(double G, double h, int n_c, double lag, int n_s, int d, int e, double *X, int *n_out)
{
    const double a = lag > 0.0 ? exp(-h / lag) : 0.0, T_c = n_c * h;
    const int iS = 0, iu = 1, ix = 2 + e, im = ix + 1, iy = im + d + 1, n = iy + 1;
    int P, g, b, k, r, j;
    double lam[LOOP_N], wv[LOOP_N];
    for (g = n_c, b = n_s; b != 0;) {      /* gcd */
        r = g % b;
        g = b;
        b = r;
    }
    P = n_c / g * n_s;
    for (r = 0; r < n; r++)
        for (j = 0; j < n; j++)
            X[r * n + j] = r == j ? 1.0 : 0.0;
    for (k = 0; k < P; k++) {
        for (j = 0; j < n; j++)
            lam[j] = -G * X[ix * n + j];
        if (k % n_s == 0) {                 /* sensor sample: shift the delay line, hold the delayed one */
            for (r = im + d; r > im; r--)
                for (j = 0; j < n; j++)
                    X[r * n + j] = X[(r - 1) * n + j];
            for (j = 0; j < n; j++)
                X[im * n + j] = lam[j];
            for (j = 0; j < n; j++)
                X[iy * n + j] = X[(im + d) * n + j];
        }
        if (k % n_c == 0) {                 /* controller sample */
            for (j = 0; j < n; j++) {
                X[iS * n + j] = X[iS * n + j] + T_c * X[iy * n + j];
                X[iu * n + j] = X[iS * n + j];
            }
        }
        for (j = 0; j < n; j++)             /* what the thrusters / plant receive over [t_k, t_k+1) */
            wv[j] = X[(iu + e) * n + j];
        for (j = 0; j < n; j++)
            X[ix * n + j] = a * X[ix * n + j] + (1.0 - a) * wv[j];
        for (r = iu + e; r > iu; r--)
            for (j = 0; j < n; j++)
                X[r * n + j] = X[(r - 1) * n + j];
    }
    *n_out = n;
}

static double loop_rho(double G, double h, int n_c, double lag, int n_s, int d, int e)
{
    double X[LOOP_N * LOOP_N];
    int n;
    monodromy(G, h, n_c, lag, n_s, d, e, X, &n);
    return spectral_radius(X, n);
}

int sc_sampled_force_loop(double G, double h, int n_c, double lag, int n_s, int sensor_delay, int extra_delay,
                          sc_sampled_loop *out, char *msg, size_t msg_len)
{
    double lo = 1e-9, hi = 1e6, mid, margin;
    int i;
    if (n_c < 1 || n_s < 1) {
        if (msg != NULL && msg_len > 0)
            snprintf(msg, msg_len, "'%s' must be an integer >= 1, got %d", n_c < 1 ? "n_c" : "n_s", n_c < 1 ? n_c : n_s);
        return SC_CONTROL_EINVAL;
    }
    if (sensor_delay < 0 || extra_delay < 0 || sensor_delay + extra_delay > SC_LOOP_MAX_DELAY) {
        if (msg != NULL && msg_len > 0)
            snprintf(msg, msg_len, "'sensor_delay' (%d) and 'extra_delay' (%d) must be integers >= 0 of at most %d "
                     "together", sensor_delay, extra_delay, SC_LOOP_MAX_DELAY);
        return SC_CONTROL_EINVAL;
    }
    if (!(G > 0.0 && h > 0.0 && lag >= 0.0 && isfinite(G) && isfinite(h) && isfinite(lag))) {
        if (msg != NULL && msg_len > 0)
            snprintf(msg, msg_len, "need finite G > 0, h > 0, lag >= 0; got G = %.17g, h = %.17g, lag = %.17g", G, h,
                     lag);
        return SC_CONTROL_EINVAL;
    }
    out->G = G;
    out->h = h;
    out->lag = lag;
    out->n_c = n_c;
    out->n_s = n_s;
    out->sensor_delay = sensor_delay;
    out->extra_delay = extra_delay;
    out->rho = loop_rho(G, h, n_c, lag, n_s, sensor_delay, extra_delay);
    /* the gain margin: the smallest factor > 0 on G with rho = 1 (bisection in log space) */
    if (loop_rho(G * hi, h, n_c, lag, n_s, sensor_delay, extra_delay) < 1.0) {
        margin = HUGE_VAL;
    } else if (loop_rho(G * lo, h, n_c, lag, n_s, sensor_delay, extra_delay) >= 1.0) {
        margin = 0.0;
    } else {
        for (i = 0; i < 200; i++) {
            mid = sqrt(lo * hi);
            if (loop_rho(G * mid, h, n_c, lag, n_s, sensor_delay, extra_delay) < 1.0)
                lo = mid;
            else
                hi = mid;
            if (hi / lo < 1.0 + 1e-12)
                break;
        }
        margin = lo;
    }
    out->gain_margin = margin;
    return SC_CONTROL_OK;
}

void sc_sampled_loop_describe(const sc_sampled_loop *l, char *msg, size_t msg_len)
{
    const int stable = l->rho < 1.0;
    if (msg == NULL || msg_len == 0)
        return;
    snprintf(msg, msg_len, "the sampled force loop with the controller every %.6g s, base step %.6g s, thruster lag "
             "%.6g s, force sensor every %.6g s (%d samples late), %s master, is %s: spectral radius %.4g%s, loop "
             "gain G = %.6g 1/s %s G_max = %.6g 1/s", l->n_c * l->h, l->h, l->lag, l->n_s * l->h, (int)l->sensor_delay,
             l->extra_delay ? "Jacobi" : "Gauss-Seidel", stable ? "stable" : "unstable", l->rho,
             stable ? " < 1" : " >= 1", l->G, stable ? "<" : ">", l->G * l->gain_margin);
}

int sc_force_check_init(sc_force_check *c, const sc_force_bound *b, double h0, double lag, double T_s, double d,
                        char *msg, size_t msg_len)
{
    static const char *const names[3] = {"expected_plant_step", "expected_thruster_lag", "expected_sensor_period"};
    const double x[3] = {h0, lag, T_s};
    int i;
    for (i = 0; i < 3; i++)
        if (!(x[i] >= 0.0 && isfinite(x[i]))) {
            if (msg != NULL && msg_len > 0)
                snprintf(msg, msg_len, "'%s' must be a finite number >= 0 s, got %.17g", names[i], x[i]);
            return SC_CONTROL_EINVAL;
        }
    if (!(d >= 0.0 && d == floor(d) && d <= SC_LOOP_MAX_DELAY - 1)) {
        if (msg != NULL && msg_len > 0)
            snprintf(msg, msg_len, "'expected_sensor_delay' must be an integer >= 0 and <= %d (samples), got %.17g",
                     SC_LOOP_MAX_DELAY - 1, d);
        return SC_CONTROL_EINVAL;
    }
    c->bound = *b;
    c->h0 = h0;
    c->lag = lag;
    c->T_s = T_s;
    c->d = (int32_t)d;
    c->generalised = !(h0 == 0.0 && lag == 0.0 && T_s == 0.0 && d == 0.0);
    return SC_CONTROL_OK;
}

/* n with |n h0 - T| <= 1e-9 T (n = T / h0 rounded half to even), or 0 if none >= 1 */
static int multiple_of(double T, double h0)
{
    double n = nearbyint(T / h0);
    return n >= 1.0 && n <= 1e9 && fabs(n * h0 - T) <= 1e-9 * T ? (int)n : 0;
}

int sc_force_check_step(const sc_force_check *c, double h, const char *what, char *msg, size_t msg_len)
{
    sc_sampled_loop loop;
    char text[700];
    double h0;
    int n_c, n_s;
    if (!(h > 0.0))
        return 0;
    if (!c->generalised)
        return sc_force_bound_warning(&c->bound, h, what, msg, msg_len);
    h0 = c->h0 > 0.0 ? c->h0 : h;
    n_c = multiple_of(h, h0);
    n_s = c->T_s > 0.0 ? multiple_of(c->T_s, h0) : 1;
    if (n_c == 0 || n_s == 0) {
        if (msg != NULL && msg_len > 0)
            snprintf(msg, msg_len, "%s = %.6g s is not an integer multiple of expected_plant_step = %.6g s: the "
                     "force-loop stability bound was not checked", n_c != 0 ? "expected_sensor_period" : what,
                     n_c != 0 ? c->T_s : h, h0);
        return 1;
    }
    if (sc_sampled_force_loop(c->bound.G, h0, n_c, c->lag, n_s, c->d, c->bound.algorithm == SC_MASTER_JACOBI, &loop,
                              text, sizeof text) != SC_CONTROL_OK) {
        if (msg != NULL && msg_len > 0)
            snprintf(msg, msg_len, "the force-loop stability bound was not checked: %s", text);
        return 1;
    }
    if (loop.rho < 1.0)
        return 0;
    sc_sampled_loop_describe(&loop, text, sizeof text);
    if (msg != NULL && msg_len > 0)
        snprintf(msg, msg_len, "with %s = %.6g s and the expected_* parameters, %s; see docs/force_loop_bound.md", what,
                 h, text);
    return 1;
}
