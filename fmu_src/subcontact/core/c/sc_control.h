/* sc_control: the model-free second-order sliding "sliding PD" (paper Sec. 3, eqs. (20)-(35)) and the PD
 * of Sec. 4. The one implementation: the Python core (subcontact.core.control, through the Cython module
 * subcontact.core._control_c) and the standalone controller FMUs run this file.
 *
 * Measured at each sample t_k: q (m, rad), v (body-frame velocity, m/s, rad/s), lambda (N); references
 * q_d, q_dot_d, lambda_d. Discrete time (Delta_k = t_k - t_{k-1}; every integral a right-rectangle sum,
 * zero at t0 as the paper requires):
 *
 *     q~   = q - q_d,   q_dot = J_v(q)^{-1} v,   q~dot = q_dot - q_dot_d
 *     S_p  = q~dot + sigma q~                                   (24)
 *     S_dp = S_p(t0) exp(-alpha (t_k - t0))                     (25)
 *     S_qp = S_p - S_dp                                         (26)   S_qp(t0) = 0
 *     S_F  = S_F,k-1 + Delta_k (lambda_k - lambda_d,k)          (27)   S_F(t0) = 0
 *     S_dF = S_F(t0) exp(-eta (t_k - t0)) = 0                   (28)
 *     S_qF = S_F - S_dF = S_F                                   (29)
 *     I_p  = I_p,k-1 + Delta_k sgn(S_qp),  I_F = I_F,k-1 + Delta_k sgn(S_qF)
 *     S_vp = S_qp + gamma1 I_p,   S_vF = S_qF + gamma2 I_F      (32), (33)
 *     J    = J_varphi / ||J_varphi||,  Q = I - J^T J            (20)
 *            (J_varphi = (n, (r_c x n_b)^T T^{-1}), n the measured contact normal n_c when given, else the wall's) 
 *     u_q  = -K_d (Q S_vp - beta J^T S_vF) + J^T (-lambda_d + S_F)
 *            + gamma2 J^T (tanh(mu S_qF) + eta I_F)             (34)
 *     u    = J_v(q)^{-T} u_q                                    (35)
 *
 * The PD (Sec. 4): u_q = -K_p q~ - K_d q~dot, u = J_v^{-T} u_q; it reports S_qp (same sigma, alpha) and
 * S_qF = S_F as diagnostics.
 *
 * Use: an output call computes the sample at t from the committed state and returns the state after
 * committing it (next); the caller commits (copies next into its state) when the sample is final (the FMU:
 * at doStep). Calling again at the same t with other inputs before committing recomputes the sample.
 *
 * C99, fixed-size arrays, caller-owned plain-data structs (state get/set/serialize is a memcpy), no
 * globals, no allocation, no I/O; only libm (exp, tanh; sin, cos, tan, sqrt through sc_kinematics and
 * sc_contact). Compile with -ffp-contract=off -fno-fast-math: the operations run in the source's order. */
#ifndef SC_CONTROL_H
#define SC_CONTROL_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define SC_CONTROL_OK 0
#define SC_CONTROL_EINVAL (-1)      /* invalid parameter: the message names it */

/* The wall as the controller knows it (varphi(q), eq. (6)): unit normal n (NED, into free space), offset d
 * (the wall is n.p = d), contact point r_c (body frame). n must be of unit length and d scaled with it
 * (core/contact.py's Wall normalises both: n / |n|, d / |n|). */
typedef struct sc_control_wall {
    double n[3];
    double d;
    double r_c[3];
} sc_control_wall;

/* Sliding-PD gains as the user gives them (the SlidingPDController FMU's parameters); defaults: the paper's
 * table (Sec. 4). M_hat: the diagonal of M_v (kg, kg m^2), K_d = k_d diag(M_hat). */
typedef struct sc_sliding_pd_gains {
    double M_hat[6];
    double alpha, beta, gamma1, gamma2, k_d, sigma, eta, mu;
} sc_sliding_pd_gains;

/* PD gains (the PDController FMU's parameters): K_p = k_p diag(M_hat), K_d = k_d diag(M_hat); sigma, alpha
 * only for the S_qp diagnostic. */
typedef struct sc_pd_gains {
    double M_hat[6];
    double k_p, k_d, sigma, alpha;
} sc_pd_gains;

/* What the laws run on (made by sc_sliding_pd_setup / sc_pd_setup). */
typedef struct sc_sliding_pd_params {
    sc_control_wall wall;
    double K_d[6];                              /* k_d M_hat_i, eq. (34) */
    double alpha, beta, gamma1, gamma2, sigma, eta, mu;
} sc_sliding_pd_params;

typedef struct sc_pd_params {
    sc_control_wall wall;                       /* not used by the law (kept for the FMU's parameters) */
    double K_p[6], K_d[6];                      /* k_p M_hat_i, k_d M_hat_i */
    double sigma, alpha;
} sc_pd_params;

/* Everything a controller remembers between samples (both laws; the PD leaves I_p, I_F at 0). */
typedef struct sc_control_state {
    int64_t k;              /* number of committed samples */
    double t0;              /* time of the first sample */
    double t_prev;          /* time of the last committed sample */
    double S_p0[6];         /* S_p(t0), eq. (25) */
    double S_F;             /* int lambda~ dt, eq. (27) */
    double I_p[6];          /* int sgn(S_qp) dt */
    double I_F;             /* int sgn(S_qF) dt */
} sc_control_state;

/* One sample's inputs (the controller FMUs' inputs). */
typedef struct sc_control_input {
    double q[6];            /* x, y, z (m), phi, theta, psi (rad) */
    double v[6];            /* u, v, w (m/s), p, q, r (rad/s), body frame */
    double lambda;          /* measured normal contact force (N) */
    double q_d[6];
    double q_dot_d[6];
    double lambda_d;
    double n_c[3];          /* the surface's unit normal (NED) at the contact point, from the plant; (0, 0, 0):
                               not given, the wall's n (J_varphi of (20) from it) */
} sc_control_input;

/* One sample's outputs. */
typedef struct sc_control_output {
    double u[6];            /* body-frame thrust wrench X, Y, Z (N), K, M, N (N m), eq. (35) */
    double u_q[6];          /* generalized force, eq. (34) */
    double S_qp[6];         /* eq. (26) */
    double S_qF;            /* eq. (29) */
} sc_control_output;

/* The initial state (all zero: no sample committed). */
void sc_control_state_init(sc_control_state *s);

/* Gain checks (the FMUs' parameter checks and the Python gains' range checks): 0, or SC_CONTROL_EINVAL
 * with a one-line message naming the gain in msg (msg_len bytes; msg may be NULL). Sliding PD: every gain
 * finite; alpha, sigma, eta, mu > 0; beta, gamma1, gamma2, k_d >= 0; every M_hat entry finite and > 0.
 * PD: sigma, alpha > 0; k_p, k_d >= 0; M_hat > 0. */
int sc_sliding_pd_check(const sc_sliding_pd_gains *g, char *msg, size_t msg_len);
int sc_pd_check(const sc_pd_gains *g, char *msg, size_t msg_len);

/* Parameters from the gains (checked as above) and the wall (copied as given). */
int sc_sliding_pd_setup(sc_sliding_pd_params *p, const sc_sliding_pd_gains *g, const sc_control_wall *w,
                        char *msg, size_t msg_len);
int sc_pd_setup(sc_pd_params *p, const sc_pd_gains *g, const sc_control_wall *w, char *msg, size_t msg_len);

/* Named gains for sc_check_gains: value finite and > 0 (positive != 0) or >= 0. */
typedef struct sc_gain_rule {
    const char *name;
    double value;
    int positive;
} sc_gain_rule;

/* Every value finite (in order), then each rule (in order); the first failure is reported. */
int sc_check_gains(const sc_gain_rule *rules, size_t n, char *msg, size_t msg_len);

/* Every M_hat entry finite and > 0 (kg, kg m^2). */
int sc_check_M_hat(const double M_hat[6], char *msg, size_t msg_len);

/* The sliding PD at sample time t from the committed state s: out, and the state after committing the
 * sample (next; may not alias s). */
void sc_sliding_pd_output(const sc_sliding_pd_params *p, const sc_control_state *s, double t,
                          const sc_control_input *in, sc_control_output *out, sc_control_state *next);

/* The PD at sample time t (same contract). */
void sc_pd_output(const sc_pd_params *p, const sc_control_state *s, double t, const sc_control_input *in,
                  sc_control_output *out, sc_control_state *next);

/* sgn(x): 1, -1 or 0 (0 for 0 and NaN). */
double sc_sgn(double x);

#ifdef __cplusplus
}
#endif

#endif /* SC_CONTROL_H */
