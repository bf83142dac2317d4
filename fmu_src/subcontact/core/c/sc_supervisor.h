/* sc_supervisor: the approach-and-push supervisor around the sliding PD (core/supervisor.py's docstring
 * and docs/contact.md: the paper starts on the wall; this starts off it). Three modes:
 *
 *   APPROACH (0): a posture PD holds q_hold in the wall's tangent space and drives the contact point towards
 *       the wall at v_cmd(varphi) (v_far beyond d_slow, linear down to v_contact at the wall):
 *           u_q = -K_p Q (q - q_hold) - K_d (q_dot + v_cmd J^T),   u = J_v^{-T} u_q                  (A1)
 *   PUSH (1): after lambda > lam_on for n_on consecutive samples, the sliding PD (sc_control) starts fresh
 *       at the switch sample t_s with blended references
 *           q_ref = q_s + b(t) (q_d - q_s),  q_dot_ref = b q_dot_d + b' (q_d - q_s),
 *           lambda_ref = lambda_s + b_F(t) (lambda_d - lambda_s)                                      (B1)
 *       and the switch offset decaying:  u = u_slidingPD + exp(-(t - t_s)/tau_bumpless) u_off         (B2)
 *   BACK_OFF (2): after lambda < lam_off for n_off consecutive samples in PUSH, a posture PD holds the
 *       posture of that moment and the contact point at standoff:
 *           u_q = -K_p (Q (q - q_hold) + J^T (varphi - standoff) / ||J_varphi||) - K_d q_dot
 *       until |varphi - standoff| < settle_tol and |varphi_dot| < settle_tol / s: then APPROACH again.
 *
 * Same contract as sc_control: output computes the sample from the committed state and returns the next
 * state; the caller commits it. C99, plain data, no globals, no allocation, no I/O; libm only. */
#ifndef SC_SUPERVISOR_H
#define SC_SUPERVISOR_H

#include <stddef.h>
#include <stdint.h>

#include "sc_control.h"

#ifdef __cplusplus
extern "C" {
#endif

enum { SC_MODE_APPROACH = 0, SC_MODE_PUSH = 1, SC_MODE_BACK_OFF = 2 };

/* The ApproachPushController FMU's parameters: the sliding PD's gains plus the supervisor's own. */
typedef struct sc_supervisor_gains {
    sc_sliding_pd_gains sliding;     /* M_hat and the sliding PD's gains */
    double k_p_app;                  /* 1/s^2: approach/back-off PD, K_p = k_p_app diag(M_hat) */
    double k_d_app;                  /* 1/s: K_d = k_d_app diag(M_hat) */
    double v_far, v_contact;         /* m/s: approach speed beyond d_slow, at the wall */
    double d_slow;                   /* m */
    double lam_on;                   /* N: contact when lambda > lam_on for n_on consecutive samples */
    double lam_off;                  /* N: lost when lambda < lam_off for n_off consecutive samples (PUSH) */
    double standoff;                 /* m */
    double settle_tol;               /* m and m/s */
    double t_blend, t_force;         /* s: posture and force reference blends (B1) */
    double tau_bumpless;             /* s: decay of the switch offset (B2) */
    int64_t n_on, n_off;             /* samples (>= 1) */
} sc_supervisor_gains;

typedef struct sc_supervisor_params {
    sc_sliding_pd_params sliding;
    sc_supervisor_gains gains;       /* as given (checked) */
    double K_p[6], K_d[6];           /* k_p_app M_hat_i, k_d_app M_hat_i */
} sc_supervisor_params;

typedef struct sc_supervisor_state {
    int64_t mode;                    /* SC_MODE_* */
    int64_t k;                       /* committed samples */
    int64_t count;                   /* consecutive samples beyond the active threshold */
    int64_t switches;                /* switches to PUSH so far */
    double t_s;                      /* time of the last switch to PUSH */
    double q_s[6];                   /* posture at that switch */
    double lam_s;                    /* contact force at that switch */
    double u_off[6];                 /* bumpless offset (B2) */
    double q_hold[6];                /* posture held by the approach/back-off PD */
    sc_control_state inner;          /* the sliding PD's memory */
} sc_supervisor_state;

void sc_supervisor_state_init(sc_supervisor_state *s);

/* The gains' checks (no wall): the sliding PD's (sc_sliding_pd_check), then every supervisor gain finite;
 * v_contact, t_blend, t_force, tau_bumpless, settle_tol > 0; k_p_app, k_d_app, v_far, d_slow, lam_on,
 * lam_off, standoff >= 0; n_on, n_off >= 1; lam_off <= lam_on; v_far >= v_contact. 0 or SC_CONTROL_EINVAL
 * with a one-line message in msg. */
int sc_supervisor_check(const sc_supervisor_gains *g, char *msg, size_t msg_len);

/* Parameters from the gains (checked as above) and the wall, which must also let the approach detect the
 * contact: lam_on < half the approach law's push at the wall (sc_supervisor_push_at_wall). */
int sc_supervisor_setup(sc_supervisor_params *p, const sc_supervisor_gains *g, const sc_control_wall *w,
                        char *msg, size_t msg_len);

/* The approach law's steady push on the wall (N): k_d_app M_hat_n v_contact, M_hat_n = sum n_i^2 M_hat_i. */
double sc_supervisor_push_at_wall(const sc_supervisor_gains *g, const sc_control_wall *w);

/* v_cmd(varphi) (m/s): v_far beyond d_slow, linear down to v_contact at the wall (and inside it). */
double sc_supervisor_approach_speed(const sc_supervisor_gains *g, double varphi);

/* One sample at t from the committed state s: out (S_qp = 0, S_qF = 0 outside PUSH) and the state after
 * committing it (next; its mode is the FMU's output "mode"). next may not alias s. */
void sc_supervisor_output(const sc_supervisor_params *p, const sc_supervisor_state *s, double t,
                          const sc_control_input *in, sc_control_output *out, sc_supervisor_state *next);

/* (q_ref, q_dot_ref, lambda_ref) of (B1) in PUSH from state s (t_s, q_s, lam_s). */
void sc_supervisor_references(const sc_supervisor_params *p, const sc_supervisor_state *s, double t,
                              const double q_d[6], const double q_dot_d[6], double lambda_d, double q_ref[6],
                              double q_dot_ref[6], double *lambda_ref);

#ifdef __cplusplus
}
#endif

#endif /* SC_SUPERVISOR_H */
