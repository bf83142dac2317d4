# Static types for compiling contact.py with Cython (subcontact.accel, docs/performance.md).
# Ignored by pure Python; the .py file is the source of every formula.

from .kinematics cimport vec3, vec6, mat3

ctypedef (double, double, double, double, double, double, double, double, double) geometry9

cpdef geometry9 contact_geometry_cs(vec3 n, double d, vec3 r_c, double x, double y, double z, vec6 v, mat3 R)
cpdef vec6 J_varphi_cs(vec3 n, double d, vec3 r_c, mat3 R, mat3 T)
cpdef vec6 J_varphi_normalized_cs(vec3 n, double d, vec3 r_c, mat3 R, mat3 T)
cpdef double friction_coefficient(double mu_s, double mu_d, double inv_vs2, double s)
cpdef (double, double, double, double, double, double, double) friction_unit_cs(
    (double, double, double, double) fr, vec3 r_c, double nb0, double nb1, double nb2, double phid, vec6 v)
cpdef double hunt_crossley_cs(double k, double n, double phi, double phid, double chi)
