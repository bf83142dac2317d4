/* sc_control: see sc_control.h (the discrete-time form of eqs. (20)-(35) and the PD of Sec. 4). */
#include "sc_control.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "sc_contact.h"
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
