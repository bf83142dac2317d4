/* sc_supervisor: see sc_supervisor.h (modes, equations (A1), (B1), (B2)). */
#include "sc_supervisor.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "sc_contact.h"
#include "sc_kinematics.h"
#include "sc_reference.h"

void sc_supervisor_state_init(sc_supervisor_state *s)
{
    memset(s, 0, sizeof *s);
}

double sc_supervisor_push_at_wall(const sc_supervisor_gains *g, const sc_control_wall *w)
{
    double m_n = 0.0;                           /* M_hat along the wall normal: sum n_i^2 M_hat_i */
    int i;
    for (i = 0; i < 3; i++)
        m_n += w->n[i] * w->n[i] * g->sliding.M_hat[i];
    return g->k_d_app * m_n * g->v_contact;
}

int sc_supervisor_check(const sc_supervisor_gains *g, char *msg, size_t msg_len)
{
    const sc_gain_rule rules[] = {
        {"v_contact", g->v_contact, 1}, {"t_blend", g->t_blend, 1}, {"t_force", g->t_force, 1},
        {"tau_bumpless", g->tau_bumpless, 1}, {"settle_tol", g->settle_tol, 1},
        {"k_p_app", g->k_p_app, 0}, {"k_d_app", g->k_d_app, 0}, {"v_far", g->v_far, 0},
        {"d_slow", g->d_slow, 0}, {"lam_on", g->lam_on, 0}, {"lam_off", g->lam_off, 0},
        {"standoff", g->standoff, 0},
    };
    const int64_t counts[2] = {g->n_on, g->n_off};
    static const char *const count_names[2] = {"n_on", "n_off"};
    int i, rc = sc_sliding_pd_check(&g->sliding, msg, msg_len);
    if (rc == SC_CONTROL_OK)
        rc = sc_check_gains(rules, sizeof rules / sizeof rules[0], msg, msg_len);
    if (rc != SC_CONTROL_OK)
        return rc;
    for (i = 0; i < 2; i++)
        if (counts[i] < 1) {
            if (msg != NULL && msg_len > 0)
                snprintf(msg, msg_len, "'%s' must be an integer >= 1 (samples), got %lld", count_names[i],
                         (long long)counts[i]);
            return SC_CONTROL_EINVAL;
        }
    if (g->lam_off > g->lam_on) {
        if (msg != NULL && msg_len > 0)
            snprintf(msg, msg_len, "'lam_off' (%g N) must not exceed 'lam_on' (%g N)", g->lam_off, g->lam_on);
        return SC_CONTROL_EINVAL;
    }
    if (g->v_far < g->v_contact) {
        if (msg != NULL && msg_len > 0)
            snprintf(msg, msg_len, "'v_far' (%g m/s) must not be below 'v_contact' (%g m/s)", g->v_far,
                     g->v_contact);
        return SC_CONTROL_EINVAL;
    }
    return SC_CONTROL_OK;
}

int sc_supervisor_setup(sc_supervisor_params *p, const sc_supervisor_gains *g, const sc_control_wall *w,
                        char *msg, size_t msg_len)
{
    double push;
    int i, rc = sc_supervisor_check(g, msg, msg_len);
    if (rc == SC_CONTROL_OK)
        rc = sc_sliding_pd_setup(&p->sliding, &g->sliding, w, msg, msg_len);
    if (rc != SC_CONTROL_OK)
        return rc;
    push = sc_supervisor_push_at_wall(g, w);
    if (!(g->lam_on < 0.5 * push)) {
        if (msg != NULL && msg_len > 0)
            snprintf(msg, msg_len, "'lam_on' = %g N would never detect the contact: at the wall the approach law "
                     "pushes with about k_d_app M_hat_n v_contact = %.4g N (M_hat along the wall normal); choose "
                     "lam_on below half of it (and lam_off below lam_on), or raise k_d_app or v_contact",
                     g->lam_on, push);
        return SC_CONTROL_EINVAL;
    }
    for (i = 0; i < 6; i++) {
        p->K_p[i] = g->k_p_app * g->sliding.M_hat[i];          /* K_p = k_p_app diag(M_hat) (A1) */
        p->K_d[i] = g->k_d_app * g->sliding.M_hat[i];          /* K_d = k_d_app diag(M_hat) (A1) */
    }
    p->gains = *g;
    return SC_CONTROL_OK;
}

double sc_supervisor_approach_speed(const sc_supervisor_gains *g, double varphi)
{
    double s;
    if (g->d_slow <= 0.0 || varphi >= g->d_slow)
        return g->v_far;
    s = (varphi < 0.0 ? 0.0 : varphi) / g->d_slow;
    return g->v_contact + s * (g->v_far - g->v_contact);
}

/* The pose's maps and the wall's geometry at a measurement (trigonometry once). */
typedef struct pose {
    double R[9], T[9];
    double J[6];                                /* J_varphi / ||J_varphi||, eq. (9) */
    double scale;                               /* ||J_varphi|| */
    sc_contact_geom geom;                       /* varphi, varphi_dot, ... (6), (8) */
} pose;

static void pose_at(const sc_supervisor_params *p, const sc_control_input *in, pose *ps)
{
    const sc_control_wall *w = &p->sliding.wall;
    sc_trig tr;
    sc_trig_cs(in->q[3], in->q[4], in->q[5], &tr);
    sc_pose_maps(&tr, ps->R, ps->T);
    sc_contact_geometry(w->n, w->d, w->r_c, in->q[0], in->q[1], in->q[2], in->v, ps->R, &ps->geom);
    ps->scale = sc_J_varphi_normalized(w->n, w->d, w->r_c, ps->R, ps->T, ps->J);
}

/* The posture PD of APPROACH (A1) and BACK_OFF:
 * u_q = -K_p (Q (q - q_hold) + J^T normal_err) - K_d (q_dot - J^T normal_rate), u = J_v^{-T} u_q. */
static void posture(const sc_supervisor_params *p, const sc_control_input *in, const pose *ps,
                    const double q_hold[6], double normal_rate, double normal_err, sc_control_output *out)
{
    const double *J = ps->J;
    double qd[6], e[6], Je = 0.0;
    int i;
    sc_q_dot_rt(ps->R, ps->T, in->v, qd);
    for (i = 0; i < 6; i++) {
        e[i] = in->q[i] - q_hold[i];
        Je += J[i] * e[i];                                                  /* J (q - q_hold) */
    }
    for (i = 0; i < 6; i++)
        out->u_q[i] = -p->K_p[i] * (e[i] - J[i] * Je + J[i] * normal_err)
                      - p->K_d[i] * (qd[i] - J[i] * normal_rate);
    sc_map_u_q_rt(ps->R, ps->T, out->u_q, out->u);
    memset(out->S_qp, 0, sizeof out->S_qp);
    out->S_qF = 0.0;
}

/* APPROACH (A1): the contact point towards the wall at v_cmd(varphi), normal rate -v_cmd / ||J_varphi||. */
static void approach(const sc_supervisor_params *p, const sc_control_input *in, const pose *ps,
                     const double q_hold[6], sc_control_output *out)
{
    posture(p, in, ps, q_hold, -sc_supervisor_approach_speed(&p->gains, ps->geom.varphi) / ps->scale, 0.0, out);
}

/* BACK_OFF: the contact point to the standoff, normal error (varphi - standoff) / ||J_varphi||. */
static void back_off(const sc_supervisor_params *p, const sc_control_input *in, const pose *ps,
                     const double q_hold[6], sc_control_output *out)
{
    posture(p, in, ps, q_hold, 0.0, (ps->geom.varphi - p->gains.standoff) / ps->scale, out);
}

void sc_supervisor_references(const sc_supervisor_params *p, const sc_supervisor_state *s, double t,
                              const double q_d[6], const double q_dot_d[6], double lambda_d, double q_ref[6],
                              double q_dot_ref[6], double *lambda_ref)
{
    double b, db, bF, dbF;
    int i;
    sc_quintic_step((t - s->t_s) / p->gains.t_blend, &b, &db);                  /* b(t), posture blend (B1) */
    for (i = 0; i < 6; i++) {
        q_ref[i] = s->q_s[i] + b * (q_d[i] - s->q_s[i]);
        q_dot_ref[i] = b * q_dot_d[i] + db / p->gains.t_blend * (q_d[i] - s->q_s[i]);
    }
    sc_quintic_step((t - s->t_s) / p->gains.t_force, &bF, &dbF);                /* b_F(t), force blend (B1) */
    *lambda_ref = s->lam_s + bF * (lambda_d - s->lam_s);
}

/* PUSH: the sliding PD on the blended references (B1), plus the decaying switch offset (B2). */
static void push(const sc_supervisor_params *p, sc_supervisor_state *next, double t, const sc_control_input *in,
                 sc_control_output *out)
{
    sc_control_input ref = *in;
    sc_control_state inner = next->inner;
    double decay;
    int i;
    sc_supervisor_references(p, next, t, in->q_d, in->q_dot_d, in->lambda_d, ref.q_d, ref.q_dot_d, &ref.lambda_d);
    sc_sliding_pd_output(&p->sliding, &inner, t, &ref, out, &next->inner);
    decay = exp(-(t - next->t_s) / p->gains.tau_bumpless);
    for (i = 0; i < 6; i++)
        out->u[i] = out->u[i] + decay * next->u_off[i];
}

void sc_supervisor_output(const sc_supervisor_params *p, const sc_supervisor_state *s, double t,
                          const sc_control_input *in, sc_control_output *out, sc_supervisor_state *next)
{
    pose ps;
    int i;
    *next = *s;
    if (s->k == 0)
        memcpy(next->q_hold, in->q, sizeof next->q_hold);
    pose_at(p, in, &ps);
    if (next->mode == SC_MODE_APPROACH) {
        next->count = in->lambda > p->gains.lam_on ? next->count + 1 : 0;
        if (next->count >= p->gains.n_on) {                                       /* contact: switch to PUSH */
            sc_control_output app, first;
            sc_control_state inner0, unused;
            sc_control_input at_switch = *in;
            approach(p, in, &ps, next->q_hold, &app);
            /* the sliding PD's first output from the references (B1) at b = 0: q_ref = q_s, q_dot_ref = 0 */
            sc_control_state_init(&inner0);
            memcpy(at_switch.q_d, in->q, sizeof at_switch.q_d);
            memset(at_switch.q_dot_d, 0, sizeof at_switch.q_dot_d);
            at_switch.lambda_d = in->lambda;
            sc_sliding_pd_output(&p->sliding, &inner0, t, &at_switch, &first, &unused);
            next->mode = SC_MODE_PUSH;
            next->count = 0;
            next->t_s = t;
            memcpy(next->q_s, in->q, sizeof next->q_s);
            next->lam_s = in->lambda;
            for (i = 0; i < 6; i++)
                next->u_off[i] = app.u[i] - first.u[i];
            next->inner = inner0;
            next->switches = s->switches + 1;
            next->k = s->k + 1;
            push(p, next, t, in, out);
            return;
        }
    } else if (next->mode == SC_MODE_PUSH) {
        next->count = in->lambda < p->gains.lam_off ? next->count + 1 : 0;
        if (next->count >= p->gains.n_off) {                                      /* contact lost: back off */
            next->mode = SC_MODE_BACK_OFF;
            next->count = 0;
            memcpy(next->q_hold, in->q, sizeof next->q_hold);
        }
    } else if (fabs(ps.geom.varphi - p->gains.standoff) < p->gains.settle_tol
               && fabs(ps.geom.varphi_dot) < p->gains.settle_tol) {
        next->mode = SC_MODE_APPROACH;                                      /* at the standoff: approach again */
        next->count = 0;
        memcpy(next->q_hold, in->q, sizeof next->q_hold);
    }
    next->k = s->k + 1;
    if (next->mode == SC_MODE_PUSH)
        push(p, next, t, in, out);
    else if (next->mode == SC_MODE_APPROACH)
        approach(p, in, &ps, next->q_hold, out);
    else
        back_off(p, in, &ps, next->q_hold, out);
}
