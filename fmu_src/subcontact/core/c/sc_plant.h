/* sc_plant: the constrained vehicle x_dot = f(x, u, E) (paper eqs. (1), (2), (10), (18)) and its
 * communication-step stepper, the constraint-split RK4 (docs/stepper.md).
 *
 * State x = (q, v), 12 doubles: q = (x, y, z, phi, theta, psi) NED, v = (u, v, w, p, q, r) body frame.
 * Input u: the body-frame thrust wrench (X, Y, Z in N; K, M, N in N m), held over a step.
 *     q_dot = J_v(q)^{-1} v                                                          (2)
 *     M_v v_dot = u - h_v(q, v) + a(q) lambda (+ |lambda| beta, friction (F1)),       (1), (10)
 *     h_v = C_v(v) v + D_v(v) v + g_v(q)
 *     lambda = [a^T M_v^{-1} a]^{-1} (a^T M_v^{-1} (h_v - u) - adot^T v - D varphi_dot - P varphi)   (18)
 * With a current (flags & SC_CURRENT), the relative-velocity form (Fossen 2011 eq. (8.1)):
 *     h_v = C_RB(nu) nu + C_A(nu_r) nu_r + D(nu_r) nu_r + g - M_A nu_c_dot - tau_FK.
 * Compliant contact (flags & SC_COMPLIANT): lambda from (HC) instead of the constraint.
 *
 * The environment of a step E[7] = (V_c,N, V_c,E, V_c,D, chi, A_c,N, A_c,E, A_c,D): the current at the
 * step's start (NED, m/s), the Hunt-Crossley damping chi of the current impact (s/m) and the current's
 * acceleration over the step (NED, m/s^2): V_c(t_k + tau) = V_c + A_c tau.
 *
 * The parameters are the plant's constants, derived once from the vehicle, wall, current and stepper
 * options by sc_plant_derive (the Python core's Plant.__init__ and the standalone FMU alike). C99, libm only, no globals, no allocation. */
#ifndef SC_PLANT_H
#define SC_PLANT_H

#include <stdint.h>

#include "sc_contact.h"
#include "sc_current.h"

#ifdef __cplusplus
extern "C" {
#endif

/* flags */
#define SC_FRICTION 1
#define SC_CURRENT 2
#define SC_COMPLIANT 4

/* contact modes (the FMU parameter wall.mode) */
#define SC_MODE_BILATERAL 0
#define SC_MODE_UNILATERAL 1
#define SC_MODE_NONE 2
#define SC_MODE_COMPLIANT 3

/* error codes */
#define SC_OK 0
#define SC_ERR_INVALID (-1)    /* an invalid parameter (message in the caller's buffer) */
#define SC_ERR_SUBSTEPS (-2)   /* more than max_substeps RK4 substeps in one step */
#define SC_ERR_DIVERGED (-3)   /* the state is no longer finite */
#define SC_ERR_CURRENT (-4)    /* the current is not defined at that time (t < 0) */

typedef struct sc_plant_params {
    double M[36];       /* M_v = M_RB + M_A, row-major */
    double Mi[36];      /* M_v^{-1} */
    double lin[6];      /* D_lin: SNAME linear damping derivatives (< 0) */
    double quad[6];     /* D_quad: SNAME quadratic damping derivatives (< 0) */
    double gcoef[4];    /* sc_restoring_coefficients(W, B, r_g, r_b) */
    double MiA[18];     /* M_v^{-1} A, A = [I; S(r_c)] (6x3, row-major): w = M_v^{-1} a = MiA n_b */
    double n[3];        /* unit wall normal (NED) */
    double d;           /* wall offset: n.p = d */
    double r_c[3];      /* contact point (body frame) */
    double P, D;        /* constraint stabilisation (17) */
    double fr[4];       /* friction: mu_s, mu_d, v_eps, 1 / v_stribeck^2 */
    double MRB[36];     /* M_RB (current: relative-velocity form) */
    double MA[36];      /* M_A */
    double fk[4];       /* m_d = rho V, r_b (x, y, z): Froude-Krylov force of an accelerating current */
    double co[4];       /* Hunt-Crossley: k, exponent n, G (mobility bound of a unit wrench at r_c), alpha(e) */
    double kappa;       /* stepper: substep resolution of an excited constraint mode, h_sub <= kappa / |s| */
    double force_tol;   /* stepper: a constraint mode below this (N) is not resolved */
    double h_max;       /* stepper: largest RK4 substep (s) */
    int32_t max_substeps; /* stepper: cap on substeps per communication step */
    int32_t flags;      /* SC_FRICTION | SC_CURRENT | SC_COMPLIANT */
    int32_t mode;       /* SC_MODE_* */
    int32_t pad_;
    sc_surface surf;    /* the contact surface (the plane: n, d as above) */
} sc_plant_params;

/* ---------------------------------------------------------------------------------------------------------
 * The SubmarinePlant FMU's model (what fmu_glue/plant_slave.py does per FMI call, for a C shell).
 * ------------------------------------------------------------------------------------------------------- */

/* The FMU's parameters, SI (fmu_glue/specs.py, plant_variables; names in the comments). */
typedef struct sc_plant_config {
    double mass, volume, rho, g;          /* vehicle.mass, .volume, .rho, .g */
    double r_g[3], r_b[3];                /* vehicle.r_g.{x,y,z}, vehicle.r_b.{x,y,z} */
    double inertia[9];                    /* vehicle.I_o_ij (row-major, symmetric: I_o_ji = I_o_ij) */
    double added_mass[36];                /* vehicle.M_A_ij (row-major, symmetric) */
    double damping_linear[6];             /* vehicle.D_lin.{surge,...,yaw} */
    double damping_quadratic[6];          /* vehicle.D_quad.{surge,...,yaw} */
    double n[3], d, r_c[3], P, D;         /* wall.n.{x,y,z}, wall.d, wall.r_c.{x,y,z}, wall.P, wall.D */
    double mu_s, mu_d, v_eps, v_stribeck; /* wall.mu_s, .mu_d, .v_eps, .v_stribeck */
    double k, exponent, restitution;      /* wall.k, .exponent, .restitution */
    int32_t mode;                         /* wall.mode: SC_MODE_* */
    int32_t pad0_;
    double current_velocity[3];           /* current.n, current.e, current.d */
    double current_tau, current_sigma, current_interval;   /* current.tau, .sigma, .interval */
    int64_t current_seed;                 /* current.seed */
    double q0[6], v0[6];                  /* q0.*, v0.* */
    /* stepper options (no FMU parameters: Plant's StepperOptions defaults 0.2, 1e-9, 1e-2, 100000) */
    double kappa, force_tol, h_max;
    int32_t max_substeps;
    int32_t pad1_;
    /* the contact surface: wall.surface (SC_SURFACE_*, default the plane), wall.c.{x,y,z} (pipe: axis point;
       hull: centre), wall.axis.{x,y,z} (pipe), wall.radius (pipe, hull), wall.semi.{x,y,z} (hull: the
       ellipsoid's semi-axes along NED x, y, z; 0, the default: wall.radius) */
    int32_t surface;
    int32_t pad2_;
    double surf_c[3], surf_axis[3], surf_radius, surf_semi[3];
} sc_plant_config;

/* The FMU's state between calls (plain data: FMU get/set/serialize state is a memcpy). */
typedef struct sc_plant_state {
    double x[12];         /* q, v */
    double env[7];        /* the held environment (sc_plant_xdot's E) */
    double h_last;        /* the last communication step (s); 0: none yet (the unilateral tolerance) */
    int32_t varying;      /* flags & (SC_CURRENT | SC_COMPLIANT): env varies over the run */
    int32_t pad_;
    sc_current_state current;
} sc_plant_state;

/* f(x, u): out = (x_dot (12), lambda, varphi). g: the stabilisation term -D varphi_dot - P varphi of (18)
 * if use_g (the stepper's closed-form value), else computed from x. active: whether the constraint acts. */
void sc_plant_xdot(const sc_plant_params *p, const double E[7], const double x[12], const double u[6],
                   double g, int use_g, int active, double out[14]);

/* Whether the constraint acts at (x, u): bilateral always; none and compliant never; unilateral while
 * varphi <= sc_varphi_tolerance (for the last communication step h; h <= 0: none yet) and lambda >= 0. */
int sc_plant_is_active(const sc_plant_params *p, const double E[7], const double x[12], const double u[6],
                       double h);

/* One communication step of length h > 0 with u and E held: x_out = x(t + h); *chi_out the Hunt-Crossley
 * damping to hold after the step (E[3] unless an impact was located in the step). Returns SC_OK or
 * SC_ERR_SUBSTEPS. x_out may alias x. */
int sc_plant_step(const sc_plant_params *p, const double E[7], const double x[12], const double u[6], double h,
                  int active, double x_out[12], double *chi_out);

/* The outputs at (x, u): q_dot (6), lambda, varphi, F_c^(0) (6), friction force magnitude, slip speed. */
void sc_plant_outputs(const sc_plant_params *p, const double E[7], const double x[12], const double u[6],
                      int active, double out[16]);

/* (varphi, varphi_dot, m_a) at x (eqs. (6), (8), (18)). */
void sc_plant_constraint_error(const sc_plant_params *p, const double x[12], double out[3]);

/* (F_c^(0) (6), friction force magnitude, slip speed) at x for the normal force lam (eq. (9), (F1)). */
void sc_plant_contact_out(const sc_plant_params *p, const double x[12], double lam, double out[8]);

/* The surface's unit normal (NED) at the contact point of x (the FMU's outputs n.x, n.y, n.z). */
void sc_plant_normal(const sc_plant_params *p, const double x[12], double n[3]);

/* F_c^(0) = (n lambda, (R r_c) x n lambda) (eq. (9)). */
void sc_plant_wrench_R(const double n[3], const double r_c[3], const double R[9], double lam, double out[6]);

/* The configuration with StepperOptions' defaults and the FMU parameters' defaults for the vehicle-free part
 * (wall: the paper's, no current); the caller fills the vehicle. */
void sc_plant_config_defaults(sc_plant_config *c);

/* Derive p and cp from c, no checks, n taken as the unit normal (what sc_plant_init does after its checks and
 * the normalisation of n, d; the Python core calls this with its validated parameters). */
void sc_plant_derive(const sc_plant_config *c, sc_plant_params *p, sc_current_params *cp);

/* Check the vehicle's parameters of c (physical admissibility: mass, volume, rho, g > 0, finite r_g, r_b,
 * inertia and added mass finite and symmetric to a relative 1e-3, the inertia and M_v = M_RB + M_A positive
 * definite, damping derivatives <= 0). names: SC_NAMES_FMU or SC_NAMES_API (sc_current.h). Returns 0, or -1
 * with a one-line message naming the parameter in msg (at most len bytes). */
int sc_plant_check_vehicle(const sc_plant_config *c, int names, char *msg, unsigned long len);

/* Check the initial state q0, v0 of c (finite, the pitch within +-89 deg). Returns 0, or -1 with a message. */
int sc_plant_check_start(const sc_plant_config *c, char *msg, unsigned long len);

/* Check c (sc_plant_check_vehicle, the wall, sc_current_check, sc_plant_check_start) and derive p (M_v, M_v^{-1} by Gauss-Jordan elimination with partial pivoting, G from the largest
 * eigenvalue of M_v^{-1} by the Jacobi method, the restoring constants, the wall's unit normal, alpha(e))
 * and cp. Returns 0, or -1 with a one-line message naming the parameter in msg (at most len bytes). */
int sc_plant_init(const sc_plant_config *c, sc_plant_params *p, sc_current_params *cp, char *msg,
                  unsigned long len);

/* The state at the start time t0 (exitInitializationMode): x = (q0, v0), the current at t0, no step yet.
 * Returns 0, or -1 (message in msg) if the current cannot be evaluated at t0 (t0 < 0). */
int sc_plant_start(const sc_plant_params *p, const sc_current_params *cp, const sc_plant_config *c, double t0,
                   sc_plant_state *s, char *msg, unsigned long len);

/* The 28 outputs at the state with input u, in the FMU's order: q (6), v (6), q_dot (6), lambda, varphi,
 * F_c.{fx,fy,fz,mx,my,mz}, F_t, slip. */
void sc_plant_fmu_outputs(const sc_plant_params *p, const sc_plant_state *s, const double u[6], double out[28]);

/* fmi2DoStep(t, h) with u held: the state to t + h and the 28 outputs there. Returns SC_OK; SC_ERR_SUBSTEPS;
 * SC_ERR_DIVERGED (the new state is not finite: s unchanged, out[0..11] the non-finite state);
 * SC_ERR_CURRENT (t < 0 with a varying current). s is changed only on SC_OK. */
int sc_plant_fmu_step(const sc_plant_params *p, const sc_current_params *cp, sc_plant_state *s,
                      const double u[6], double t, double h, double out[28]);

#ifdef __cplusplus
}
#endif

#endif /* SC_PLANT_H */
