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

/* The sampled force loop of the sliding PD (docs/force_loop_bound.md; core/stability.py). With a rigid
 * constraint, d lambda / d u = -a^T M^{-1} / (a^T M^{-1} a) (eq. (18)); the part of u_q (34) driven by
 * S_F = int lambda~ dt is [(1 + gamma2 mu) I + beta K_d] J^T S_F (tanh linearised at 0), so the loop gain
 * from S_F to -lambda at pose q is
 *     G = a^T M^{-1} J_v^{-T} [(1 + gamma2 mu) I + beta K_d] J^T / (a^T M^{-1} a)      [1/s]
 * (M: the plant's M_v, or diag(M_hat) in a controller that knows only M_hat; for the paper's wall, J = e_x
 * and r_c = 0, G = 1 + gamma2 mu + beta K_d,x). The controller integrates S_F by the right-rectangle rule
 * on the sampled lambda: with a Gauss-Seidel master S_F,k = (1 - h G) S_F,k-1 + ..., stable iff h < 2/G,
 * without ringing iff h < 1/G; with a Jacobi master (one step more of delay, as libcosim and ecos)
 * z^2 - z + h G = 0, stable iff h < 1/G, without ringing iff h <= 1/(4G). */
#define SC_MASTER_GAUSS_SEIDEL 0
#define SC_MASTER_JACOBI 1

typedef struct sc_force_bound {
    double G;               /* loop gain (1/s) */
    double h_max;           /* largest stable communication step (s) */
    double h_no_ringing;    /* largest step without oscillating transients (s) */
    int32_t algorithm;      /* SC_MASTER_* */
    int32_t pad_;
} sc_force_bound;

/* The bound of the sliding PD p (its wall, beta, gamma2, mu, K_d) at pose q for the inertia M (row-major
 * 6x6) and the master algorithm. Returns SC_CONTROL_OK, or SC_CONTROL_EINVAL with a message if M is
 * singular, the algorithm unknown, or G not a finite number > 0. */
int sc_force_loop_bound(const sc_sliding_pd_params *p, const double M[36], const double q[6], int algorithm,
                        sc_force_bound *b, char *msg, size_t msg_len);

/* Whether the communication step h (what: how the caller names it, e.g. "expected_step") breaks the bound b:
 * 1 with the warning's text in msg (the controller FMUs log it at initialization), else 0 (h <= 0: 0). */
int sc_force_bound_warning(const sc_force_bound *b, double h, const char *what, char *msg, size_t msg_len);

/* The generalised sampled force loop on the base grid t_k = k h (docs/force_loop_bound.md, "Generalised"):
 *     controller every n_c steps (T_c = n_c h):  S_F <- S_F + T_c y_k,  u = S_F held;
 *     delivered (e = extra_delay steps later):   w_k = u_{k-e};
 *     thrusters (time constant T = lag):          x_{k+1} = a x_k + (1 - a) w_k,  a = exp(-h/T) (T = 0: a = 0);
 *     plant (rigid contact):                      lambda~_k = -G x_k;
 *     force sensor every n_s steps, d samples:   y_k = lambda~ of the sample d samples back, held.
 * rho: the spectral radius of the monodromy matrix over one common period lcm(n_c, n_s) (stable iff < 1, by
 * Gelfand's formula on repeated squares); gain_margin: the factor on G at which rho reaches 1 (bisection in
 * log space over [1e-9, 1e6]; inf if none below 1e6, 0 if rho >= 1 already at 1e-9). With n_c = n_s = 1,
 * no lag and no delay it is the loop of sc_force_loop_bound: e = 0 Gauss-Seidel, e = 1 Jacobi. */
#define SC_LOOP_MAX_DELAY 56    /* sensor_delay + extra_delay at the most (the monodromy matrix is at most 62 x 62) */

typedef struct sc_sampled_loop {
    double G, h, lag;
    int32_t n_c, n_s, sensor_delay, extra_delay;
    double rho, gain_margin;
} sc_sampled_loop;

/* The loop above: SC_CONTROL_OK, or SC_CONTROL_EINVAL with a message naming the argument. */
int sc_sampled_force_loop(double G, double h, int n_c, double lag, int n_s, int sensor_delay, int extra_delay,
                          sc_sampled_loop *out, char *msg, size_t msg_len);

/* The loop and its verdict in words (the scenario check's and the controller FMUs' text). */
void sc_sampled_loop_describe(const sc_sampled_loop *l, char *msg, size_t msg_len);

/* The controller FMUs' force-loop check (fmu_glue/controller_slave.py and the standalone shells): the bound at
 * the start pose, and the rest of the importer's loop from the expected_* parameters: base (plant) step h0,
 * thruster lag, force sensor period T_s and delay d (all 0: the closed-form bound on the step alone). */
typedef struct sc_force_check {
    sc_force_bound bound;
    double h0, lag, T_s;
    int32_t d, generalised;
} sc_force_check;

/* Check the expected_* parameters (finite >= 0; d an integer >= 0) and fill c from the bound b: SC_CONTROL_OK,
 * or SC_CONTROL_EINVAL with a message naming the parameter. */
int sc_force_check_init(sc_force_check *c, const sc_force_bound *b, double h0, double lag, double T_s, double d,
                        char *msg, size_t msg_len);

/* Whether the controller's communication step h (named what) breaks the force loop c: 1 with the warning's text
 * in msg (also when the loop could not be checked: a step that is no integer multiple of the base step), or 0. */
int sc_force_check_step(const sc_force_check *c, double h, const char *what, char *msg, size_t msg_len);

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
