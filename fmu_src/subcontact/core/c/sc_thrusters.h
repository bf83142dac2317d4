/* sc_thrusters: configuration matrix, control allocation within limits, first-order thrust lag.
 *
 * SI units, SNAME body frame (x forward, y starboard, z down). The one implementation of these equations:
 * the Python core (subcontact.core.thrusters, through the Cython module subcontact.core._io_c) and the
 * standalone Thrusters FMU both run this file.
 *
 * Configuration matrix (Fossen 2021, Handbook of Marine Craft Hydrodynamics and Motion Control, 2nd ed.,
 * Sec. 11.2, eq. (11.11) ff.): thruster i at r_i pushing along the unit axis a_i with thrust f_i has the
 * column t_i = [a_i; r_i x a_i] of B (6 x n); the delivered wrench is tau = B f.
 *
 * Allocation of a commanded wrench u (6) to thrusts f_min,i <= f_i <= f_max,i (f_min <= 0 <= f_max):
 *   SC_THR_PINV_CLIP  f = clip(B_W^+ u) (uuv_simulator's thruster manager);
 *   SC_THR_PINV_SCALE f = s B_W^+ u, s in (0, 1] the largest within the limits (direction kept);
 *   SC_THR_LSQ        min ||Q^(1/2) (B f - u)||^2 within the limits (bounded-variable least squares,
 *                     Stark and Parker 1995, with a Tikhonov term eps ||W^(1/2) f||^2, eps = 1e-14
 *                     ||Q^(1/2) B||_2^2), then, among the thrusts within the limits that make the same
 *                     wrench, the least ||W^(1/2) f|| (a least-distance problem in the null space of
 *                     B W^(-1/2), Lawson and Hanson 1974 ch. 23, LDP through NNLS): history independent.
 * B_W^+ = W^(-1/2) (B W^(-1/2))^+ is the weighted pseudo-inverse (Fossen 2021 eq. (11.43)), W =
 * diag(weight), Q = diag(dof_weight). When B_W^+ u is within the limits every method returns it.
 *
 * Thrust dynamics: T f_dot = f_cmd - f, exact for f_cmd held over h:
 *   f_{k+1} = f_cmd + (f_k - f_cmd) exp(-h / T)            (T = 0: f_{k+1} = f_cmd).
 *
 * C99, fixed-size arrays, caller-owned structs, no allocation, no globals, no I/O, only libm. Functions
 * returning int give 0 or a negative SC_THR_E* code, with a one-line message in msg (msg_len > 0) when
 * the caller must tell the user something. Structs are plain data (memcpy-able). */
#ifndef SC_THRUSTERS_H
#define SC_THRUSTERS_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define SC_THR_MAX 16          /* thrusters at most (the FMU has 8 slots; idle slots: zero column and limits) */

enum { SC_THR_PINV_CLIP = 0, SC_THR_PINV_SCALE = 1, SC_THR_LSQ = 2 };

#define SC_THR_EPARAM (-1)     /* an invalid parameter (msg names it) */
#define SC_THR_EINPUT (-2)     /* a non-finite input (msg names it) */
#define SC_THR_ENOCONV (-3)    /* an iteration did not converge / rounding defeated the tie-break (msg) */

/* Parameters (what the user sets). */
typedef struct sc_thr_params {
    int32_t n;                        /* thrusters, 1..SC_THR_MAX */
    int32_t method;                   /* SC_THR_PINV_CLIP, SC_THR_PINV_SCALE or SC_THR_LSQ */
    double B[6][SC_THR_MAX];          /* configuration matrix, rows X Y Z K M N, column i thruster i */
    double f_max[SC_THR_MAX];         /* forward limit, N, >= 0 */
    double f_min[SC_THR_MAX];         /* reverse limit, N, <= 0 */
    double T[SC_THR_MAX];             /* first-order time constant, s, >= 0 */
    double weight[SC_THR_MAX];        /* W, > 0 */
    double dof_weight[6];             /* Q, > 0 */
} sc_thr_params;

/* The allocator: the parameters and what sc_thr_init derives from them (constant afterwards). */
typedef struct sc_thr_model {
    sc_thr_params p;
    double B_pinv[SC_THR_MAX][6];     /* weighted pseudo-inverse B_W^+ (n x 6) */
    double Bw[6][SC_THR_MAX];         /* B W^(-1/2) */
    double A[6 + SC_THR_MAX][SC_THR_MAX]; /* [Q^(1/2) B; sqrt(eps) W^(1/2)]: the lsq stage's matrix */
    double Nul[SC_THR_MAX][SC_THR_MAX];   /* orthonormal null space of Bw over the movable thrusters (n x k) */
    double sq[6];                     /* Q^(1/2) */
    double sw[SC_THR_MAX];            /* W^(1/2) */
    int32_t k;                        /* null-space dimension (0: the least-squares thrusts are unique) */
    int32_t full_rank;                /* rank(B) == 6 */
    int32_t active[SC_THR_MAX];       /* thruster can push (f_max > f_min and a non-zero column) */
    int32_t n_active;
} sc_thr_model;

/* One allocation: thrust commands f (within the limits), tau = B f, residual = u - tau, the fraction of
 * the active thrusters at a limit (0 when B_W^+ u is within the limits). */
typedef struct sc_thr_allocation {
    double f[SC_THR_MAX];
    double tau[6];
    double residual[6];
    double saturated_fraction;
} sc_thr_allocation;

/* The lsq stage's warm start (the previous solution's active set); plain data, part of the FMU state.
 * Any value gives the same thrusts (to rounding): the tie-break makes them history independent. */
typedef struct sc_thr_warm {
    double last[SC_THR_MAX];
    int32_t has_last;
    int32_t pad_;
} sc_thr_warm;

/* The Thrusters FMU's state: thrusts after the lag, whether a step was taken, the warm start, and the
 * allocation of the last input (reused while the input is the same, bit for bit). */
typedef struct sc_thr_state {
    double f[SC_THR_MAX];
    sc_thr_warm warm;
    int32_t stepped;
    int32_t has_cache;
    double cache_u[6];
    sc_thr_allocation cache;
} sc_thr_state;

/* Geometry. The thrust axis of a frame rotated by roll-pitch-yaw (URDF convention R = R_z(yaw) R_y(pitch)
 * R_x(roll)): a = R e_x = (cos y cos p, sin y cos p, -sin p). */
void sc_thr_axis_from_rpy(double roll, double pitch, double yaw, double a[3]);

/* Column of B for a thruster at r pushing along a: [a; r x a] (Fossen 2021 Sec. 11.2). */
void sc_thr_column(const double r[3], const double a[3], double col[6]);

/* Validate the parameters and derive the model. 0 or SC_THR_EPARAM (msg names the parameter). */
int sc_thr_init(sc_thr_model *m, const sc_thr_params *p, char *msg, size_t msg_len);

/* Allocate u (6). warm may be NULL (cold start); it is updated by the lsq stage.
 * 0, SC_THR_EINPUT (u not finite) or SC_THR_ENOCONV. */
int sc_thr_allocate(const sc_thr_model *m, sc_thr_warm *warm, const double u[6], sc_thr_allocation *out,
                    char *msg, size_t msg_len);

/* tau = B f (each row summed left to right from 0.0). */
void sc_thr_wrench(const sc_thr_model *m, const double *f, double tau[6]);

/* exp(-h / T), the weight of the old thrust after a step h (0 for T <= 0: no lag). */
double sc_thr_lag_factor(double h, double T);

/* out_j = f_cmd_j + (f_j - f_cmd_j) factor_j, j < n (out may alias f). */
void sc_thr_lag_step(int n, const double *f, const double *f_cmd, const double *factor, double *out);

/* The FMU's state at instantiation: f = 0, not stepped, cold start. */
void sc_thr_state_init(const sc_thr_model *m, sc_thr_state *s);

/* The FMU's outputs at the current instant for the input u: tau = B f and f (of the state), and the
 * allocation of u (f_cmd, residual, saturated_fraction). steady_start != 0: before the first step the
 * state's thrusts are the allocation's (no start-up transient). */
int sc_thr_outputs(const sc_thr_model *m, sc_thr_state *s, const double u[6], int steady_start,
                   sc_thr_allocation *alloc, double tau[6], char *msg, size_t msg_len);

/* doStep(t, h): allocate u, hold f_cmd over h and advance the lag exactly. 0 or an error code. */
int sc_thr_step(const sc_thr_model *m, sc_thr_state *s, const double u[6], double h, int steady_start,
                sc_thr_allocation *alloc, char *msg, size_t msg_len);

/* Drop the cached allocation (after the model changed under a kept state). */
void sc_thr_state_forget(sc_thr_state *s);

/* 0 if s is a state of this model (finite thrusts within reach), else SC_THR_EINPUT. */
int sc_thr_state_check(const sc_thr_model *m, const sc_thr_state *s, char *msg, size_t msg_len);

/* Building blocks, exposed for the tests (n <= SC_THR_MAX columns, m <= 6 + SC_THR_MAX rows, row-major
 * with leading dimension lda). */

/* min ||A x - b|| (min-norm solution when A is rank deficient, singular values below
 * max(m, n) eps s_max dropped). 0 or SC_THR_ENOCONV. */
int sc_thr_lstsq(int m, int n, const double *A, int lda, const double *b, double *x);

/* min ||A x - b|| subject to lo <= x <= hi, A of full column rank; x0 (may be NULL) warm start. */
int sc_thr_bvls(int m, int n, const double *A, int lda, const double *b, const double *lo, const double *hi,
                const double *x0, double *x, char *msg, size_t msg_len);

/* min ||E u - e|| subject to u >= 0, E (m x n), n <= 2 SC_THR_MAX, m <= SC_THR_MAX + 1. */
int sc_thr_nnls(int m, int n, const double *E, int lde, const double *e, double *u, char *msg, size_t msg_len);

#ifdef __cplusplus
}
#endif

#endif /* SC_THRUSTERS_H */
