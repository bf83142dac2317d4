/* sc_contact: the contact surface (paper Sec. 2.2-2.3): holonomic constraint, its Jacobians, the
 * constraint stabilisation (17), the unilateral rule, friction at the contact point and the compliant
 * Hunt-Crossley law. Surfaces: the plane (the paper's wall), a pipe (cylinder, contact outside) and a hull
 * (sphere or axis-aligned ellipsoid, contact outside); docs/physics.md, "Curved contact surfaces", eqs.
 * (S1)-(S9).
 *
 * Wall { p : n . p = d }, unit normal n (NED) into free space, body-fixed contact point r_c:
 *     varphi(q) = n . (p + R r_c) - d,   > 0 free side, = 0 on the wall           (6), (48)
 * lambda > 0: the wall pushes the vehicle; its force is lambda n (NED) at the contact point.
 *     a(q) = (n_b, r_c x n_b), n_b = R^T n,   F_c^(v) = a lambda,  varphi_dot = a^T v   (8), (10)
 * Friction (docs/physics.md; the paper's Sec. 5.3 leaves it out):
 *     f_t = -mu(s) |lambda| v_t / sqrt(s^2 + v_eps^2), moment r_c x f_t               (F1)
 *     mu(s) = mu_d + (mu_s - mu_d) / (1 + (s / v_s)^2)                                (F2)
 * Compliant contact: lambda = max(0, k delta^n (1 + chi delta_dot)), delta = -varphi   (HC)
 * C99, libm only, no state. */
#ifndef SC_CONTACT_H
#define SC_CONTACT_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* roundings in the longest chain of the computed varphi (the unilateral rule's tolerance) */
#define SC_VARPHI_ROUNDINGS 16
/* smallest impact velocity in chi = alpha(e) / v_0 (m/s) */
#define SC_V0_MIN 1e-3

/* (varphi, varphi_dot, a, adot_v) at one state. */
typedef struct sc_contact_geom {
    double varphi;      /* (6) */
    double varphi_dot;  /* (8): a^T v */
    double a[6];        /* (n_b, r_c x n_b) */
    double adot_v;      /* (d a / dt)^T v = -(omega x n_b) . v_c + (R v_c)^T H (R v_c), v_c = v_1 + omega x r_c (S5) */
    double n[3];        /* the unit normal at the contact point (NED), into free space */
} sc_contact_geom;

/* Surface kinds (the FMU parameter wall.surface). */
enum { SC_SURFACE_PLANE = 0, SC_SURFACE_PIPE = 1, SC_SURFACE_HULL = 2 };
/* roundings in the longest chain of a curved surface's computed varphi (S2), (S3) */
#define SC_SURFACE_ROUNDINGS 32
/* the ellipsoid's varphi (S7): the sphere's chain and the Newton solve's last residual, bounded by as many
   again */
#define SC_ELLIPSOID_ROUNDINGS 64

/* A contact surface. Plane: { p : n . p = d }. Pipe: the cylinder of radius rho about the axis through c
 * with unit direction e. Hull: the sphere of radius rho about c, or the ellipsoid about c with the
 * semi-axes semi[0..2] along NED x, y, z (ellipsoid = 1; a sphere when they are equal). Pipe and sphere
 * are held by s0, the surface point nearest the NED origin, and m, the outward unit normal there (s0 = c +
 * rho m), so that varphi is computed from the contact point's displacement from s0 without cancellation
 * (S2), (S3); the ellipsoid's varphi is its signed distance from the foot point (S7). */
typedef struct sc_surface {
    int32_t kind;       /* SC_SURFACE_* */
    int32_t ellipsoid;  /* hull: 1 an ellipsoid of unequal semi-axes, 0 the sphere */
    double n[3], d;     /* plane: unit normal (NED), offset */
    double c[3];        /* pipe: axis point; hull: centre (as given) */
    double e[3];        /* pipe: unit axis direction */
    double rho;         /* pipe, hull: radius (m) */
    double s0[3];       /* pipe, hull: the reference point on the surface */
    double m[3];        /* pipe, hull: the unit normal at s0 */
    double semi[3];     /* hull: the semi-axes along NED x, y, z (m; all rho for the sphere) */
} sc_surface;

/* The surface of the given kind: plane (n unit, d scaled with it: sc_wall_normalize), pipe (c, axis, rho),
 * hull (c, rho, semi: the semi-axes along NED x, y, z, each 0 meaning rho; NULL: all rho); the arguments a
 * kind does not use are ignored. A hull whose three semi-axes are equal is the sphere of that radius.
 * Returns 0, or -1 (kind unknown, radius not finite and > 0, a semi-axis not finite and >= 0, axis zero or
 * not finite, c not finite). */
int sc_surface_init(sc_surface *s, int kind, const double n[3], double d, const double c[3],
                    const double axis[3], double rho, const double semi[3]);

/* varphi, varphi_dot, a, adot_v and the normal at the contact point, for any surface (the plane: exactly
 * sc_contact_geometry). */
void sc_surface_geometry(const sc_surface *s, const double r_c[3], double x, double y, double z,
                         const double v[6], const double R[9], sc_contact_geom *g);

/* The unit normal (NED) at the contact point p + R r_c (the plane: n). */
void sc_surface_normal(const sc_surface *s, const double r_c[3], double x, double y, double z, const double R[9],
                       double n_out[3]);

/* The unilateral rule's tolerance (sc_varphi_tolerance) for any surface: the plane's; pipe and sphere with
 * S = |x| + |y| + |z| + |r_c| + |s0| and SC_SURFACE_ROUNDINGS; the ellipsoid with S = |x| + |y| + |z| +
 * |r_c| + |c| + its largest semi-axis and SC_ELLIPSOID_ROUNDINGS. */
double sc_surface_tolerance(const sc_surface *s, const double r_c[3], double P, double D, const double pos[3],
                            double h);

/* Kinds of root pair of s^2 + D s + P = 0 (sc_cerr.kind). */
enum { SC_CERR_FREE = 0, SC_CERR_REAL = 1, SC_CERR_COMPLEX = 2, SC_CERR_REPEATED = 3 };

/* Closed-form solution e(tau) of e1'' + D e1' + P e1 = 0 from e(0) = (e1, e2) (eq. (17)).
 * REAL: e1 = c1 exp(s1 tau) + c2 exp(s2 tau); COMPLEX: e1 = exp(s1 tau)(c1 cos(s2 tau) + c2 sin(s2 tau));
 * REPEATED: e1 = (c1 + c2 tau) exp(s1 tau); FREE (P = D = 0): e1 = c1 + c2 tau. rate: the mode's |s|. */
typedef struct sc_cerr {
    int kind;
    double P, D, s1, s2, c1, c2, rate;
} sc_cerr;

/* Normalise the wall's normal: n_out = n / |n|, d_out = d / |n| (|n| computed scaled, no overflow).
 * Returns 0, or -1 if |n| < 1e-12 (n_out, d_out untouched). */
int sc_wall_normalize(const double n[3], double d, double n_out[3], double *d_out);

/* varphi, varphi_dot, a, adot_v from n, d, r_c, the position (x, y, z), v and R. */
void sc_contact_geometry(const double n[3], double d, const double r_c[3], double x, double y, double z,
                         const double v[6], const double R[9], sc_contact_geom *g);

/* J_varphi = a^T J_v (eq. (8)): position part n, angle part (r_c x n_b)^T T^{-1}. */
void sc_J_varphi(const double n[3], double d, const double r_c[3], const double R[9], const double T[9],
                 double J[6]);

/* J_varphi / ||J_varphi|| (eq. (9), used in Q = I - J^T J, eq. (20)); returns ||J_varphi||. */
double sc_J_varphi_normalized(const double n[3], double d, const double r_c[3], const double R[9],
                            const double T[9], double J[6]);

/* mu(s) of (F2); inv_vs2 = 1 / v_s^2. */
double sc_friction_coefficient(double mu_s, double mu_d, double inv_vs2, double s);

/* Friction wrench per unit normal force (body frame) beta = (t, r_c x t), t = -mu(s) v_t / sqrt(s^2 +
 * v_eps^2), and the slip speed *s (F1), (F2). fr = (mu_s, mu_d, v_eps, 1 / v_s^2); nb the body-frame
 * normal, phid = varphi_dot. */
void sc_friction_unit(const double fr[4], const double r_c[3], double nb0, double nb1, double nb2,
                      double phid, const double v[6], double beta[6], double *s);

/* lambda of (HC): max(0, k delta^n (1 - chi varphi_dot)), delta = -varphi; 0 off the wall. */
double sc_hunt_crossley(double k, double n, double phi, double phid, double chi);

/* alpha(e) > 0 with (1 - e alpha) = (1 + alpha) exp(-(1 + e) alpha) (bisection); 0 for e >= 1. */
double sc_restitution_alpha(double e);

/* The roots (re[i] + j im[i]) of s^2 + D s + P = 0 as (-D +- sqrt(D^2 - 4P)) / 2, the square root taken
 * as the principal complex power (D^2 - 4P)^0.5 = |.|^0.5 (cos(arg/2), sin(arg/2)). */
void sc_constraint_roots(double P, double D, double re[2], double im[2]);

/* The largest varphi (m) still in contact in the unilateral mode: delta / (1 - rho), delta =
 * SC_VARPHI_ROUNDINGS 2^-53 S, S = |n_x x| + |n_y y| + |n_z z| + |r_c| + |d|, rho = exp(sigma h), sigma
 * the slowest root's real part; h <= 0 or NaN (no step taken yet), or nothing restored: delta. */
double sc_varphi_tolerance(const double n[3], double d, const double r_c[3], double P, double D,
                           const double pos[3], double h);

/* The closed-form solution of (17) from e(0) = (e1, e2). */
void sc_cerr_init(sc_cerr *s, double P, double D, double e1, double e2);
/* (e1, e2) = (varphi, varphi_dot) at tau. */
void sc_cerr_at(const sc_cerr *s, double tau, double *e1, double *e2);
/* g(tau) = e1''(tau) = -D e2 - P e1: the stabilisation term of (18) along the solution. */
double sc_cerr_forcing(const sc_cerr *s, double tau);
/* The longest substep that resolves every mode still significant at tau: kappa / |s| for each mode whose
 * contribution to e1'' exceeds tol (m/s^2); HUGE_VAL when none does. */
double sc_cerr_max_substep(const sc_cerr *s, double tau, double tol, double kappa);

#ifdef __cplusplus
}
#endif

#endif /* SC_CONTACT_H */
