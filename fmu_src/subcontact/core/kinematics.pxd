# Static types for compiling kinematics.py with Cython (subcontact.accel, docs/performance.md).
# Ignored by pure Python; the .py file is the source of every formula.

ctypedef (double, double, double) vec3
ctypedef (double, double, double, double, double, double) vec6
ctypedef (double, double, double, double, double, double, double, double, double) mat3
ctypedef (double, double, double, double, double, double, double, double, double, double, double, double) vec12

cpdef mat3 rotation_cs(double cph, double sph, double cth, double sth, double cps, double sps)
cpdef mat3 euler_rate_matrix_cs(double cph, double sph, double cth, double tth)
cpdef vec6 q_dot_rt(mat3 R, mat3 T, vec6 v)
cpdef vec6 map_u_q_rt(mat3 R, mat3 T, vec6 u_q)
cpdef (double, double, double, double, double, double, double) trig_cs(double phi, double theta, double psi)
