# cython: language_level=3, boundscheck=False, wraparound=False, initializedcheck=False, cdivision=True
"""The plant's C kernels (core/c/sc_*.c) for Python: thin conversions between Python numbers and the C
functions, no arithmetic of its own. core/{kinematics,dynamics,contact,plant,current}.py wrap these in
their public API; the standalone FMUs compile the same C files."""

from libc.stdint cimport int32_t, int64_t, uint64_t
from libc.string cimport memcpy

include "_sc_common.pxi"


cdef extern from "sc_rng.h":
    ctypedef struct sc_rng_state:
        uint64_t s[4]
        double spare
        int32_t has_spare
        int32_t pad_
    void sc_rng_seed(sc_rng_state *r, uint64_t seed)
    uint64_t sc_rng_next(sc_rng_state *r)
    double sc_rng_uniform(sc_rng_state *r)
    double sc_rng_normal(sc_rng_state *r)

cdef extern from "sc_kinematics.h":
    ctypedef struct sc_trig:
        double cph, sph, cth, sth, cps, sps, tth
    void sc_trig_cs(double phi, double theta, double psi, sc_trig *t)
    void sc_rotation_cs(double cph, double sph, double cth, double sth, double cps, double sps, double *R)
    void sc_euler_rate_cs(double cph, double sph, double cth, double tth, double *T)
    void sc_q_dot_rt(const double *R, const double *T, const double *v, double *qd)
    void sc_v_from_q_dot(const double *q, const double *qd, double *v)
    void sc_map_u_q_rt(const double *R, const double *T, const double *u_q, double *u)

cdef extern from "sc_dynamics.h":
    double sc_weight(double m, double g)
    double sc_buoyancy(double rho, double g, double V)
    void sc_rigid_body_inertia(double m, const double *r_g, const double *I_o, double *M_RB)
    void sc_mat6_vec(const double *M, const double *v, double *out)
    void sc_coriolis_vector(const double *ab, const double *x, double *out)
    void sc_damping_diagonal(const double *lin, const double *quad, const double *v, double *out)
    void sc_damping_vector(const double *lin, const double *quad, const double *v, double *out)
    void sc_restoring_coefficients(double W, double B, const double *r_g, const double *r_b, double *coef)
    void sc_restoring_from_down(const double *coef, double d0, double d1, double d2, double *out)
    double sc_potential_energy(double W, double B, const double *r_g, const double *r_b, const double *q)

cdef extern from "sc_contact.h":
    int SC_VARPHI_ROUNDINGS_ "SC_VARPHI_ROUNDINGS"
    double SC_V0_MIN_ "SC_V0_MIN"
    ctypedef struct sc_contact_geom:
        double varphi, varphi_dot
        double a[6]
        double adot_v
        double n[3]
    ctypedef struct sc_surface:
        int32_t kind
        int32_t ellipsoid
        double n[3]
        double d
        double c[3]
        double e[3]
        double rho
        double s0[3]
        double m[3]
        double semi[3]
    int sc_surface_init(sc_surface *s, int kind, const double *n, double d, const double *c,
                        const double *axis, double rho, const double *semi)
    void sc_surface_geometry(const sc_surface *s, const double *r_c, double x, double y, double z,
                             const double *v, const double *R, sc_contact_geom *g)
    double sc_surface_tolerance(const sc_surface *s, const double *r_c, double P, double D, const double *pos,
                                double h)
    ctypedef struct sc_cerr:
        int kind
        double P, D, s1, s2, c1, c2, rate
    int sc_wall_normalize(const double *n, double d, double *n_out, double *d_out)
    void sc_contact_geometry(const double *n, double d, const double *r_c, double x, double y, double z,
                             const double *v, const double *R, sc_contact_geom *g)
    void sc_J_varphi(const double *n, double d, const double *r_c, const double *R, const double *T, double *J)
    double sc_J_varphi_normalized(const double *n, double d, const double *r_c, const double *R,
                                  const double *T, double *J)
    double sc_friction_coefficient(double mu_s, double mu_d, double inv_vs2, double s)
    void sc_friction_unit(const double *fr, const double *r_c, double nb0, double nb1, double nb2,
                          double phid, const double *v, double *beta, double *s)
    double sc_hunt_crossley(double k, double n, double phi, double phid, double chi)
    double sc_restitution_alpha(double e)
    void sc_constraint_roots(double P, double D, double *re, double *im)
    double sc_varphi_tolerance(const double *n, double d, const double *r_c, double P, double D,
                               const double *pos, double h)
    void sc_cerr_init(sc_cerr *s, double P, double D, double e1, double e2)
    void sc_cerr_at(const sc_cerr *s, double tau, double *e1, double *e2)
    double sc_cerr_forcing(const sc_cerr *s, double tau)
    double sc_cerr_max_substep(const sc_cerr *s, double tau, double tol, double kappa)

cdef extern from "sc_plant.h":
    int SC_ERR_SUBSTEPS_ "SC_ERR_SUBSTEPS"
    ctypedef struct sc_plant_params:
        double M[36]
        double Mi[36]
        double lin[6]
        double quad[6]
        double gcoef[4]
        double MiA[18]
        double n[3]
        double d
        double r_c[3]
        double P, D
        double fr[4]
        double MRB[36]
        double MA[36]
        double fk[4]
        double co[4]
        double kappa, force_tol, h_max
        int32_t max_substeps, flags, mode, pad_
    void sc_plant_xdot(const sc_plant_params *p, const double *E, const double *x, const double *u,
                       double g, int use_g, int active, double *out)
    int sc_plant_is_active(const sc_plant_params *p, const double *E, const double *x, const double *u,
                           double h)
    int sc_plant_step(const sc_plant_params *p, const double *E, const double *x, const double *u, double h,
                      int active, double *x_out, double *chi_out)
    void sc_plant_outputs(const sc_plant_params *p, const double *E, const double *x, const double *u,
                          int active, double *out)
    void sc_plant_constraint_error(const sc_plant_params *p, const double *x, double *out)
    void sc_plant_contact_out(const sc_plant_params *p, const double *x, double lam, double *out)
    void sc_plant_wrench_R(const double *n, const double *r_c, const double *R, double lam, double *out)
    void sc_plant_normal(const sc_plant_params *p, const double *x, double *n)
    int SC_ERR_DIVERGED_ "SC_ERR_DIVERGED"
    int SC_ERR_CURRENT_ "SC_ERR_CURRENT"
    ctypedef struct sc_plant_config:
        double mass, volume, rho, g
        double r_g[3]
        double r_b[3]
        double inertia[9]
        double added_mass[36]
        double damping_linear[6]
        double damping_quadratic[6]
        double n[3]
        double d
        double r_c[3]
        double P, D, mu_s, mu_d, v_eps, v_stribeck, k, exponent, restitution
        int32_t mode
        double current_velocity[3]
        double current_tau, current_sigma, current_interval
        int64_t current_seed
        double q0[6]
        double v0[6]
        double kappa, force_tol, h_max
        int32_t max_substeps
        int32_t surface
        double surf_c[3]
        double surf_axis[3]
        double surf_radius
        double surf_semi[3]
    ctypedef struct sc_plant_state:
        double x[12]
        double env[7]
        double h_last
        int32_t varying

cdef extern from "sc_current.h":
    ctypedef struct sc_current_params:
        double velocity[3]
        double tau, sigma, interval, a, b
        uint64_t seed
    ctypedef struct sc_current_state:
        int64_t j
        double left[3]
        double right[3]
        sc_rng_state rng
    int SC_NAMES_FMU_ "SC_NAMES_FMU"
    int SC_NAMES_API_ "SC_NAMES_API"
    int sc_current_check(const double *velocity, double tau, double sigma, double interval, int names, char *msg,
                         unsigned long len)
    void sc_current_init(sc_current_params *p, const double *velocity, double tau, double sigma,
                         double interval, uint64_t seed)
    void sc_current_restart(const sc_current_params *p, sc_current_state *s)
    int sc_current_value_at(const sc_current_params *p, sc_current_state *s, double t, double *V)
    int sc_current_over(const sc_current_params *p, sc_current_state *s, double t, double h, double *V0,
                        double *A, double *V1)


cdef extern from "sc_plant.h":
    void sc_plant_config_defaults(sc_plant_config *c)
    void sc_plant_derive(const sc_plant_config *c, sc_plant_params *p, sc_current_params *cp)
    int sc_plant_init(const sc_plant_config *c, sc_plant_params *p, sc_current_params *cp, char *msg,
                      unsigned long len)
    int sc_plant_check_vehicle(const sc_plant_config *c, int names, char *msg, unsigned long len)
    int sc_plant_start(const sc_plant_params *p, const sc_current_params *cp, const sc_plant_config *c, double t0,
                       sc_plant_state *s, char *msg, unsigned long len)
    void sc_plant_fmu_outputs(const sc_plant_params *p, const sc_plant_state *s, const double *u, double *out)
    int sc_plant_fmu_step(const sc_plant_params *p, const sc_current_params *cp, sc_plant_state *s,
                          const double *u, double t, double h, double *out)


VARPHI_ROUNDINGS = SC_VARPHI_ROUNDINGS_
V0_MIN = SC_V0_MIN_


# ---------------------------------------------------------------------------------------------------------
# kinematics (sc_kinematics.h)
def trig_cs(double phi, double theta, double psi):
    cdef sc_trig t
    sc_trig_cs(phi, theta, psi, &t)
    return (t.cph, t.sph, t.cth, t.sth, t.cps, t.sps, t.tth)


def rotation_cs(double cph, double sph, double cth, double sth, double cps, double sps):
    cdef double R[9]
    sc_rotation_cs(cph, sph, cth, sth, cps, sps, R)
    return _tup(R, 9)


def euler_rate_matrix_cs(double cph, double sph, double cth, double tth):
    cdef double T[9]
    sc_euler_rate_cs(cph, sph, cth, tth, T)
    return _tup(T, 9)


def q_dot_rt(R, T, v):
    cdef double r[9]
    cdef double t[9]
    cdef double w[6]
    cdef double o[6]
    _load(R, r, 9, "R")
    _load(T, t, 9, "T")
    _load(v, w, 6, "v")
    sc_q_dot_rt(r, t, w, o)
    return _tup(o, 6)


def v_from_q_dot(q, qd):
    cdef double a[6]
    cdef double b[6]
    cdef double o[6]
    _load(q, a, 6, "q")
    _load(qd, b, 6, "q_dot")
    sc_v_from_q_dot(a, b, o)
    return _tup(o, 6)


def map_u_q_rt(R, T, u_q):
    cdef double r[9]
    cdef double t[9]
    cdef double w[6]
    cdef double o[6]
    _load(R, r, 9, "R")
    _load(T, t, 9, "T")
    _load(u_q, w, 6, "u_q")
    sc_map_u_q_rt(r, t, w, o)
    return _tup(o, 6)


# ---------------------------------------------------------------------------------------------------------
# dynamics (sc_dynamics.h)
def weight(double m, double g):
    """W = m g, N (sc_weight)."""
    return sc_weight(m, g)


def buoyancy(double rho, double g, double V):
    """B = rho g V, N (sc_buoyancy)."""
    return sc_buoyancy(rho, g, V)


def rigid_body_inertia(double m, r_g, I_o):
    """M_RB (Fossen 2011 eq. (3.44)) as a row-major 36-tuple; I_o row-major 9 numbers."""
    cdef double g[3]
    cdef double I[9]
    cdef double o[36]
    _load(r_g, g, 3, "r_g")
    _load(I_o, I, 9, "inertia")
    sc_rigid_body_inertia(m, g, I, o)
    return _tup(o, 36)


def mat6_vec(M, v):
    cdef double m[36]
    cdef double w[6]
    cdef double o[6]
    _load(M, m, 36, "M")
    _load(v, w, 6, "v")
    sc_mat6_vec(m, w, o)
    return _tup(o, 6)


def coriolis_vector(ab, v):
    cdef double a[6]
    cdef double w[6]
    cdef double o[6]
    _load(ab, a, 6, "M_v v")
    _load(v, w, 6, "v")
    sc_coriolis_vector(a, w, o)
    return _tup(o, 6)


def damping_diagonal(lin, quad, v):
    cdef double l[6]
    cdef double c[6]
    cdef double w[6]
    cdef double o[6]
    _load(lin, l, 6, "damping_linear")
    _load(quad, c, 6, "damping_quadratic")
    _load(v, w, 6, "v")
    sc_damping_diagonal(l, c, w, o)
    return _tup(o, 6)


def damping_vector(lin, quad, v):
    cdef double l[6]
    cdef double c[6]
    cdef double w[6]
    cdef double o[6]
    _load(lin, l, 6, "damping_linear")
    _load(quad, c, 6, "damping_quadratic")
    _load(v, w, 6, "v")
    sc_damping_vector(l, c, w, o)
    return _tup(o, 6)


def restoring_coefficients(double W, double B, r_g, r_b):
    cdef double g[3]
    cdef double b[3]
    cdef double o[4]
    _load(r_g, g, 3, "r_g")
    _load(r_b, b, 3, "r_b")
    sc_restoring_coefficients(W, B, g, b, o)
    return _tup(o, 4)


def restoring_from_down(coef, double d0, double d1, double d2):
    cdef double c[4]
    cdef double o[6]
    _load(coef, c, 4, "coef")
    sc_restoring_from_down(c, d0, d1, d2, o)
    return _tup(o, 6)


def potential_energy(double W, double B, r_g, r_b, q):
    cdef double g[3]
    cdef double b[3]
    cdef double qq[6]
    _load(r_g, g, 3, "r_g")
    _load(r_b, b, 3, "r_b")
    _load(q, qq, 6, "q")
    return sc_potential_energy(W, B, g, b, qq)


# ---------------------------------------------------------------------------------------------------------
# contact (sc_contact.h)
def wall_normalize(n, double d):
    """(n / |n|, d / |n|), or None if |n| < 1e-12."""
    cdef double a[3]
    cdef double o[3]
    cdef double do
    _load(n, a, 3, "n")
    if sc_wall_normalize(a, d, o, &do) != 0:
        return None
    return _tup(o, 3), do


def contact_geometry_cs(n, double d, r_c, double x, double y, double z, v, R):
    cdef double nn[3]
    cdef double c[3]
    cdef double w[6]
    cdef double r[9]
    cdef sc_contact_geom g
    _load(n, nn, 3, "n")
    _load(r_c, c, 3, "r_c")
    _load(v, w, 6, "v")
    _load(R, r, 9, "R")
    sc_contact_geometry(nn, d, c, x, y, z, w, r, &g)
    return (g.varphi, g.varphi_dot, g.a[0], g.a[1], g.a[2], g.a[3], g.a[4], g.a[5], g.adot_v)


cdef int _surface(object surf, sc_surface *s) except -1:
    """sc_surface_init from (kind, n, d, c, axis, radius[, semi_axes]) (semi_axes: the hull's, 0 each: the
    radius; absent: the sphere)."""
    cdef double nn[3]
    cdef double c[3]
    cdef double e[3]
    cdef double sa[3]
    kind, n, d, cc, axis, rho = surf[:6]
    semi = surf[6] if len(surf) > 6 else (0.0, 0.0, 0.0)
    _load(n, nn, 3, "n")
    _load(cc, c, 3, "c")
    _load(axis, e, 3, "axis")
    _load(semi, sa, 3, "semi_axes")
    if sc_surface_init(s, kind, nn, d, c, e, rho, sa) != 0:
        raise ValueError(f"invalid contact surface {surf!r}")
    return 0


def surface_reference(surf):
    """(s0, m) of a pipe or hull: the reference point on the surface and its unit normal (sc_surface)."""
    cdef sc_surface s
    _surface(surf, &s)
    return _tup(s.s0, 3), _tup(s.m, 3)


def surface_geometry_cs(surf, r_c, double x, double y, double z, v, R):
    """sc_surface_geometry: (varphi, varphi_dot, a_1..a_6, adot_v, n_1..n_3); surf = (kind, n, d, c, axis,
    radius[, semi_axes])."""
    cdef sc_surface s
    cdef double c[3]
    cdef double w[6]
    cdef double r[9]
    cdef sc_contact_geom g
    _surface(surf, &s)
    _load(r_c, c, 3, "r_c")
    _load(v, w, 6, "v")
    _load(R, r, 9, "R")
    sc_surface_geometry(&s, c, x, y, z, w, r, &g)
    return (g.varphi, g.varphi_dot, g.a[0], g.a[1], g.a[2], g.a[3], g.a[4], g.a[5], g.adot_v, g.n[0], g.n[1],
            g.n[2])


def surface_tolerance(surf, r_c, double P, double D, pos, h):
    """sc_surface_tolerance (h None: no step taken yet)."""
    cdef sc_surface s
    cdef double c[3]
    cdef double q[3]
    _surface(surf, &s)
    _load(r_c, c, 3, "r_c")
    _load(pos[:3], q, 3, "pos")
    return sc_surface_tolerance(&s, c, P, D, q, 0.0 if h is None else <double>h)


def J_varphi_cs(n, double d, r_c, R, T):
    cdef double nn[3]
    cdef double c[3]
    cdef double r[9]
    cdef double t[9]
    cdef double o[6]
    _load(n, nn, 3, "n")
    _load(r_c, c, 3, "r_c")
    _load(R, r, 9, "R")
    _load(T, t, 9, "T")
    sc_J_varphi(nn, d, c, r, t, o)
    return _tup(o, 6)


def J_varphi_normalized_cs(n, double d, r_c, R, T):
    cdef double nn[3]
    cdef double c[3]
    cdef double r[9]
    cdef double t[9]
    cdef double o[6]
    _load(n, nn, 3, "n")
    _load(r_c, c, 3, "r_c")
    _load(R, r, 9, "R")
    _load(T, t, 9, "T")
    sc_J_varphi_normalized(nn, d, c, r, t, o)
    return _tup(o, 6)


def friction_coefficient(double mu_s, double mu_d, double inv_vs2, double s):
    return sc_friction_coefficient(mu_s, mu_d, inv_vs2, s)


def friction_unit_cs(fr, r_c, double nb0, double nb1, double nb2, double phid, v):
    cdef double f[4]
    cdef double c[3]
    cdef double w[6]
    cdef double o[7]
    _load(fr, f, 4, "fr")
    _load(r_c, c, 3, "r_c")
    _load(v, w, 6, "v")
    sc_friction_unit(f, c, nb0, nb1, nb2, phid, w, o, &o[6])
    return _tup(o, 7)


def hunt_crossley_cs(double k, double n, double phi, double phid, double chi):
    return sc_hunt_crossley(k, n, phi, phid, chi)


def restitution_alpha(double e):
    return sc_restitution_alpha(e)


def constraint_roots(double P, double D):
    cdef double re[2]
    cdef double im[2]
    sc_constraint_roots(P, D, re, im)
    return (complex(re[0], im[0]), complex(re[1], im[1]))


def varphi_tolerance(n, double d, r_c, double P, double D, pos, h):
    cdef double nn[3]
    cdef double c[3]
    cdef double q[3]
    _load(n, nn, 3, "n")
    _load(r_c, c, 3, "r_c")
    q[0] = pos[0]
    q[1] = pos[1]
    q[2] = pos[2]
    return sc_varphi_tolerance(nn, d, c, P, D, q, 0.0 if h is None else <double>h)


cdef class ConstraintErrorSolution:
    """Closed-form solution e(tau) of e1'' + D e1' + P e1 = 0 from e(0) = (e1, e2) (eq. (17)).

    kind REAL (1): e1 = c1 exp(s1 tau) + c2 exp(s2 tau); COMPLEX (2): e1 = exp(s1 tau) (c1 cos(s2 tau)
    + c2 sin(s2 tau)) with (s1, s2) = (sigma, omega); REPEATED (3): e1 = (c1 + c2 tau) exp(s1 tau);
    FREE (0, P = D = 0): e1 = c1 + c2 tau. ``rate`` is the mode's |s| (REAL: that of s2).
    """
    cdef sc_cerr s

    def __init__(self, double P, double D, double e1, double e2):
        sc_cerr_init(&self.s, P, D, e1, e2)

    @property
    def kind(self):
        return self.s.kind

    @property
    def P(self):
        return self.s.P

    @property
    def D(self):
        return self.s.D

    @property
    def s1(self):
        return self.s.s1

    @property
    def s2(self):
        return self.s.s2

    @property
    def c1(self):
        return self.s.c1

    @property
    def c2(self):
        return self.s.c2

    @property
    def rate(self):
        return self.s.rate

    def at(self, double tau):
        """(e1, e2) = (varphi, varphi_dot) at tau."""
        cdef double e1, e2
        sc_cerr_at(&self.s, tau, &e1, &e2)
        return e1, e2

    def forcing(self, double tau):
        """g(tau) = e1''(tau) = -D e2 - P e1: the stabilisation term of (18) along the solution."""
        return sc_cerr_forcing(&self.s, tau)

    def max_substep(self, double tau, double tol, double kappa):
        """The longest substep that resolves every mode still significant at tau (inf when none is)."""
        return sc_cerr_max_substep(&self.s, tau, tol, kappa)


# ---------------------------------------------------------------------------------------------------------
# the plant (sc_plant.h)
cdef class PlantKernel:
    """sc_plant_params of one plant and the calls on it. Built by core/plant.py (Plant.__init__) from
    the derived constants; E (7), x (12), u (6) are sequences of numbers."""
    cdef sc_plant_params p

    @staticmethod
    def from_config(**cfg):
        """sc_plant_derive of the sc_plant_config with these fields (the rest at sc_plant_config_defaults);
        the caller has validated them and gives the wall's unit normal."""
        cdef PlantKernel k = PlantKernel.__new__(PlantKernel)
        cdef sc_plant_config c
        cdef sc_current_params cp
        sc_plant_config_defaults(&c)
        _configure(&c, cfg)
        sc_plant_derive(&c, &k.p, &cp)
        return k

    @property
    def flags(self):
        """SC_FRICTION | SC_CURRENT | SC_COMPLIANT."""
        return self.p.flags

    @property
    def M(self):
        """M_v (row-major 36-tuple)."""
        return _tup(self.p.M, 36)

    @property
    def Mi(self):
        """M_v^{-1} (row-major 36-tuple): sc_plant_derive's Gauss-Jordan inverse, the one the kernels use."""
        return _tup(self.p.Mi, 36)

    def params_bytes(self):
        """The sc_plant_params struct as bytes (what a C caller would hold)."""
        return (<char *>&self.p)[:sizeof(sc_plant_params)]

    def xdot(self, E, x, u, double g, bint use_g, bint active):
        """(x_dot (12), lambda, varphi)."""
        cdef double e[7]
        cdef double xx[12]
        cdef double uu[6]
        cdef double o[14]
        _load(E, e, 7, "env")
        _load(x, xx, 12, "x")
        _load(u, uu, 6, "u")
        sc_plant_xdot(&self.p, e, xx, uu, g, use_g, active, o)
        return _tup(o, 14)

    def is_active(self, E, x, u, h):
        cdef double e[7]
        cdef double xx[12]
        cdef double uu[6]
        _load(E, e, 7, "env")
        _load(x, xx, 12, "x")
        _load(u, uu, 6, "u")
        return bool(sc_plant_is_active(&self.p, e, xx, uu, 0.0 if h is None else <double>h))

    cdef int _step(self, const double *e, const double *xx, const double *uu, double h, bint active,
                   double *o, double *chi) except -1:
        if sc_plant_step(&self.p, e, xx, uu, h, active, o, chi) == SC_ERR_SUBSTEPS_:
            raise RuntimeError(f"plant stepper exceeded {self.p.max_substeps} substeps in a step of {h} s")
        return 0

    def step(self, E, x, u, double h, active=None):
        """x(t + h) (12); active None: decided at x (sc_plant_is_active, tolerance for this h)."""
        cdef double e[7]
        cdef double xx[12]
        cdef double uu[6]
        cdef double o[12]
        cdef double chi
        cdef bint act
        _load(E, e, 7, "env")
        _load(x, xx, 12, "x")
        _load(u, uu, 6, "u")
        act = sc_plant_is_active(&self.p, e, xx, uu, h) if active is None else active
        self._step(e, xx, uu, h, act, o, &chi)
        return _tup(o, 12)

    def step_chi(self, E, x, u, double h, active=None):
        """x(t + h) and the Hunt-Crossley damping chi to hold after the step (13)."""
        cdef double e[7]
        cdef double xx[12]
        cdef double uu[6]
        cdef double o[13]
        cdef bint act
        _load(E, e, 7, "env")
        _load(x, xx, 12, "x")
        _load(u, uu, 6, "u")
        act = sc_plant_is_active(&self.p, e, xx, uu, h) if active is None else active
        self._step(e, xx, uu, h, act, o, &o[12])
        return _tup(o, 13)

    def outputs(self, E, x, u, active=None, h=None):
        """q_dot (6), lambda, varphi, F_c^(0) (6), friction force magnitude, slip speed (16)."""
        cdef double e[7]
        cdef double xx[12]
        cdef double uu[6]
        cdef double o[16]
        cdef bint act
        _load(E, e, 7, "env")
        _load(x, xx, 12, "x")
        _load(u, uu, 6, "u")
        act = sc_plant_is_active(&self.p, e, xx, uu, 0.0 if h is None else <double>h) if active is None \
            else active
        sc_plant_outputs(&self.p, e, xx, uu, act, o)
        return _tup(o, 16)

    def step_outputs(self, E, x, u, double h):
        """x(t + h) (12) and the outputs there (16), the activity decided at x and at x(t + h) for this h;
        the outputs NaN when x(t + h) is not finite."""
        cdef double e[7]
        cdef double xx[12]
        cdef double uu[6]
        cdef double o[28]
        cdef double chi
        cdef double s
        cdef int i
        _load(E, e, 7, "env")
        _load(x, xx, 12, "x")
        _load(u, uu, 6, "u")
        self._step(e, xx, uu, h, sc_plant_is_active(&self.p, e, xx, uu, h), o, &chi)
        s = 0.0
        for i in range(12):
            s += o[i]
        if s - s != 0.0:     # not finite: the caller reports it
            for i in range(16):
                o[12 + i] = float("nan")
        else:
            sc_plant_outputs(&self.p, e, o, uu, sc_plant_is_active(&self.p, e, o, uu, h), o + 12)
        return _tup(o, 28)

    def constraint_error(self, x):
        """(varphi, varphi_dot, m_a)."""
        cdef double xx[12]
        cdef double o[3]
        _load(x, xx, 12, "x")
        sc_plant_constraint_error(&self.p, xx, o)
        return _tup(o, 3)

    def normal(self, x):
        """The surface's unit normal (NED) at the contact point of x (sc_plant_normal)."""
        cdef double xx[12]
        cdef double o[3]
        _load(x, xx, 12, "x")
        sc_plant_normal(&self.p, xx, o)
        return _tup(o, 3)

    def contact_out(self, x, double lam):
        """(F_c^(0) (6), friction force magnitude, slip speed)."""
        cdef double xx[12]
        cdef double o[8]
        _load(x, xx, 12, "x")
        sc_plant_contact_out(&self.p, xx, lam, o)
        return _tup(o, 8)


def wrench_R(n, r_c, R, double lam):
    cdef double nn[3]
    cdef double c[3]
    cdef double r[9]
    cdef double o[6]
    _load(n, nn, 3, "n")
    _load(r_c, c, 3, "r_c")
    _load(R, r, 9, "R")
    sc_plant_wrench_R(nn, c, r, lam, o)
    return _tup(o, 6)


# ---------------------------------------------------------------------------------------------------------
# the generator and the current (sc_rng.h, sc_current.h)
cdef class Rng:
    """The project's seeded generator (sc_rng.h): xoshiro256** seeded by splitmix64, polar normals."""
    cdef sc_rng_state r

    def __init__(self, seed):
        sc_rng_seed(&self.r, <uint64_t>(int(seed) & 0xFFFFFFFFFFFFFFFF))

    def next_u64(self):
        return sc_rng_next(&self.r)

    def uniform(self):
        return sc_rng_uniform(&self.r)

    def normal(self):
        return sc_rng_normal(&self.r)

    def state(self):
        return (<char *>&self.r)[:sizeof(sc_rng_state)]

    def set_state(self, bytes b):
        if len(b) != sizeof(sc_rng_state):
            raise ValueError(f"an sc_rng state is {sizeof(sc_rng_state)} bytes, got {len(b)}")
        memcpy(&self.r, <const char *>b, sizeof(sc_rng_state))


cdef class CurrentKernel:
    """The Gauss-Markov current's knots and their interpolation (sc_current.h)."""
    cdef sc_current_params p
    cdef sc_current_state s

    def __init__(self, velocity, double tau, double sigma, double interval, seed):
        cdef double v[3]
        _load(velocity, v, 3, "velocity")
        sc_current_init(&self.p, v, tau, sigma, interval, <uint64_t>(int(seed) & 0xFFFFFFFFFFFFFFFF))
        sc_current_restart(&self.p, &self.s)

    def value_at(self, double t):
        """V(t) (NED, m/s), or None if t is not a finite time >= 0."""
        cdef double V[3]
        if sc_current_value_at(&self.p, &self.s, t, V) != 0:
            return None
        return _tup(V, 3)

    def over(self, double t, double h):
        """(V(t), A_c, V(t + h)) of the step [t, t + h], A_c = (V(t + h) - V(t)) / h; None if not defined."""
        cdef double V0[3]
        cdef double A[3]
        cdef double V1[3]
        if sc_current_over(&self.p, &self.s, t, h, V0, A, V1) != 0:
            return None
        return _tup(V0, 3), _tup(A, 3), _tup(V1, 3)

    def state(self):
        return (<char *>&self.s)[:sizeof(sc_current_state)]

    def set_state(self, bytes b):
        if len(b) != sizeof(sc_current_state):
            raise ValueError(f"a current state is {sizeof(sc_current_state)} bytes, got {len(b)}")
        memcpy(&self.s, <const char *>b, sizeof(sc_current_state))


# ---------------------------------------------------------------------------------------------------------
# the SubmarinePlant FMU's model in C (sc_plant.h: what a standalone FMU shell calls)
cdef class PlantModel:
    """sc_plant_config -> sc_plant_init -> sc_plant_start -> sc_plant_fmu_step / sc_plant_fmu_outputs.

    Keyword arguments: the sc_plant_config fields (vectors and matrices as flat sequences), defaults from
    sc_plant_config_defaults. Raises ValueError with sc_plant_init's message."""
    cdef sc_plant_config c
    cdef sc_plant_params p
    cdef sc_current_params cp
    cdef sc_plant_state s

    def __init__(self, **cfg):
        cdef char msg[512]
        sc_plant_config_defaults(&self.c)
        _configure(&self.c, cfg)
        msg[0] = 0
        if sc_plant_init(&self.c, &self.p, &self.cp, msg, sizeof(msg)) != 0:
            raise ValueError(msg.decode())

    def params_bytes(self):
        return (<char *>&self.p)[:sizeof(sc_plant_params)]

    def start(self, double t0):
        cdef char msg[512]
        if sc_plant_start(&self.p, &self.cp, &self.c, t0, &self.s, msg, sizeof(msg)) != 0:
            raise ValueError(msg.decode())

    def outputs(self, u):
        cdef double uu[6]
        cdef double o[28]
        _load(u, uu, 6, "u")
        sc_plant_fmu_outputs(&self.p, &self.s, uu, o)
        return _tup(o, 28)

    def do_step(self, u, double t, double h):
        """The 28 outputs at t + h; raises RuntimeError naming sc_plant_fmu_step's code."""
        cdef double uu[6]
        cdef double o[28]
        cdef int rc
        _load(u, uu, 6, "u")
        rc = sc_plant_fmu_step(&self.p, &self.cp, &self.s, uu, t, h, o)
        if rc != 0:
            raise RuntimeError({SC_ERR_SUBSTEPS_: "SC_ERR_SUBSTEPS", SC_ERR_DIVERGED_: "SC_ERR_DIVERGED",
                                SC_ERR_CURRENT_: "SC_ERR_CURRENT"}.get(rc, str(rc)))
        return _tup(o, 28)

    def state_bytes(self):
        return (<char *>&self.s)[:sizeof(sc_plant_state)]


def check_vehicle(**cfg):
    """sc_plant_check_vehicle of the sc_plant_config with these fields (the vehicle's: mass, volume, rho, g, r_g,
    r_b, inertia (9), added_mass (36), damping_linear, damping_quadratic): None, or the message, which names
    the parameters as the Python API does (mass, I_o_12, damping_linear.surge)."""
    cdef sc_plant_config c
    cdef char msg[512]
    sc_plant_config_defaults(&c)
    _configure(&c, cfg)
    msg[0] = 0
    if sc_plant_check_vehicle(&c, SC_NAMES_API_, msg, sizeof(msg)) != 0:
        return msg.decode()
    return None


def check_config(**cfg):
    """sc_plant_init's checks of the sc_plant_config with these fields (the rest at sc_plant_config_defaults),
    what the standalone plant FMU checks at exitInitializationMode: None, or the message, which names the
    FMU's parameters (vehicle.mass, wall.P, current.tau, q0.theta)."""
    cdef sc_plant_config c
    cdef sc_plant_params p
    cdef sc_current_params cp
    cdef char msg[512]
    sc_plant_config_defaults(&c)
    _configure(&c, cfg)
    msg[0] = 0
    if sc_plant_init(&c, &p, &cp, msg, sizeof(msg)) != 0:
        return msg.decode()
    return None


def check_current(velocity, double tau, double sigma, double interval):
    """sc_current_check: None, or the message naming the parameter as the Python API does (tau, velocity.n)."""
    cdef double v[3]
    cdef char msg[512]
    _load(velocity, v, 3, "velocity")
    msg[0] = 0
    if sc_current_check(v, tau, sigma, interval, SC_NAMES_API_, msg, sizeof(msg)) != 0:
        return msg.decode()
    return None


_VEC_FIELDS = {"r_g": 3, "r_b": 3, "n": 3, "r_c": 3, "surf_c": 3, "surf_axis": 3, "surf_semi": 3, "current_velocity": 3, "q0": 6, "v0": 6,
               "damping_linear": 6, "damping_quadratic": 6, "inertia": 9, "added_mass": 36}
_INT_FIELDS = ("mode", "max_substeps", "current_seed", "surface")
_DOUBLE_FIELDS = ("mass", "volume", "rho", "g", "d", "P", "D", "mu_s", "mu_d", "v_eps", "v_stribeck", "k",
                  "exponent", "restitution", "current_tau", "current_sigma", "current_interval", "kappa",
                  "force_tol", "h_max", "surf_radius")


cdef int _configure(sc_plant_config *c, dict cfg) except -1:
    """Set the sc_plant_config fields named in cfg (vectors and matrices as flat sequences)."""
    cdef double x
    for key, val in cfg.items():
        if key in _VEC_FIELDS:
            _load(val, _vec_field(c, key), _VEC_FIELDS[key], key)
        elif key == "mode":
            c.mode = val
        elif key == "max_substeps":
            c.max_substeps = val
        elif key == "surface":
            c.surface = val
        elif key == "current_seed":       # an integer seed modulo 2^64, as two's complement
            c.current_seed = <int64_t>(((int(val) + 2 ** 63) % 2 ** 64) - 2 ** 63)
        elif key in _DOUBLE_FIELDS:
            x = val
            _double_field(c, key)[0] = x
        else:
            raise TypeError(f"unknown sc_plant_config field {key!r}")
    return 0


cdef double *_vec_field(sc_plant_config *c, str key):
    if key == "r_g": return c.r_g
    if key == "r_b": return c.r_b
    if key == "n": return c.n
    if key == "r_c": return c.r_c
    if key == "current_velocity": return c.current_velocity
    if key == "surf_c": return c.surf_c
    if key == "surf_axis": return c.surf_axis
    if key == "surf_semi": return c.surf_semi
    if key == "q0": return c.q0
    if key == "v0": return c.v0
    if key == "damping_linear": return c.damping_linear
    if key == "damping_quadratic": return c.damping_quadratic
    if key == "inertia": return c.inertia
    return c.added_mass


cdef double *_double_field(sc_plant_config *c, str key):
    if key == "mass": return &c.mass
    if key == "volume": return &c.volume
    if key == "rho": return &c.rho
    if key == "g": return &c.g
    if key == "d": return &c.d
    if key == "P": return &c.P
    if key == "D": return &c.D
    if key == "mu_s": return &c.mu_s
    if key == "mu_d": return &c.mu_d
    if key == "v_eps": return &c.v_eps
    if key == "v_stribeck": return &c.v_stribeck
    if key == "k": return &c.k
    if key == "exponent": return &c.exponent
    if key == "restitution": return &c.restitution
    if key == "current_tau": return &c.current_tau
    if key == "current_sigma": return &c.current_sigma
    if key == "current_interval": return &c.current_interval
    if key == "kappa": return &c.kappa
    if key == "force_tol": return &c.force_tol
    if key == "surf_radius": return &c.surf_radius
    return &c.h_max
