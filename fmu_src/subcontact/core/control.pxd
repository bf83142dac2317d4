# Static types for compiling control.py with Cython (subcontact.accel, docs/performance.md).
# Ignored by pure Python; the .py file is the source of every formula.

from .contact cimport J_varphi_normalized_cs
from .kinematics cimport map_u_q_rt, mat3, vec6

cpdef double _sgn(double x)
cpdef (double, double, double, double, double, double, double, double, double, double, double, double,
       double, double, double, double, double, double, double) _sliding_pd_cs(
    vec6 S_qp, vec6 I_p0, double I_F0, double S_F, double dt, double lam_d, vec6 J, vec6 Kd, double gamma1,
    double gamma2, double beta, double mu, double eta, mat3 R, mat3 T)
