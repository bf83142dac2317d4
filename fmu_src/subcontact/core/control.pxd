# Static types for compiling control.py with Cython (subcontact.accel, docs/performance.md).
# Ignored by pure Python; the .py file is the source of every formula.

from .contact cimport J_varphi_normalized_cs
cimport cython

from .kinematics cimport euler_rate_matrix_cs, map_u_q_rt, mat3, q_dot_rt, rotation_cs, trig_cs, vec3, vec6

cpdef double _sgn(double x)
cpdef (double, double, double, double, double, double, double, double, double, double, double, double,
       double, double, double, double, double, double, double) _sliding_pd_cs(
    vec6 S_qp, vec6 I_p0, double I_F0, double S_F, double dt, double lam_d, vec6 J, vec6 Kd, double gamma1,
    double gamma2, double beta, double mu, double eta, mat3 R, mat3 T)

ctypedef (double, double, double, double, double, double, double, double, double, double, double, double,
          double, double, double, double, double, double, double, double, double, double, double, double) errors24

cpdef errors24 _errors_cs(vec6 q, vec6 v, vec6 q_d, vec6 qd_d, mat3 R, mat3 T, vec6 S_p0, bint first,
                          double decay, double sigma)

@cython.locals(n=vec3, r_c=vec3, Kd=vec6, R=mat3, T=mat3, e=errors24,
               s=(double, double, double, double, double, double, double, double, double, double, double, double,
                  double, double, double, double, double, double, double))
cpdef (double, double, double, double, double, double, double, double, double, double, double, double,
       double, double, double, double, double, double, double, double, double, double, double, double,
       double, double, double, double, double, double, double) _sliding_pd_sample(
    tuple K, vec6 q, vec6 v, vec6 q_d, vec6 qd_d, double lam_d, vec6 S_p0, bint first, double decay, vec6 I_p,
    double I_F, double S_F, double dt)

cpdef (double, double) _force_integral_cs(long k, double t_prev, double S_F, double t, double lam, double lam_d)

ctypedef (double, double, double, double, double, double, double, double, double, double, double, double,
          double, double, double, double, double, double, double, double, double, double, double, double,
          double, double, double, double, double, double, double, double, double) flat33

@cython.locals(first=bint, r=(double, double, double, double, double, double, double, double, double, double,
                               double, double, double, double, double, double, double, double, double, double,
                               double, double, double, double, double, double, double, double, double, double,
                               double))
cpdef flat33 _sliding_pd_flat(tuple K, double alpha, long k, double t0, double t_prev, vec6 S_p0, double S_F0,
                              vec6 I_p, double I_F, double t, vec6 q, vec6 v, double lam, vec6 q_d, vec6 qd_d,
                              double lam_d)

cpdef object _next_state(object state, double t, flat33 r)
