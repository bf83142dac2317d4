# Static types for compiling contact.py with Cython (subcontact.accel, docs/performance.md).
# Ignored by pure Python; the .py file is the source of every formula.

from .kinematics cimport vec3, vec6, mat3

ctypedef (double, double, double, double, double, double, double, double, double) geometry9

cpdef geometry9 contact_geometry_cs(vec3 n, double d, vec3 r_c, double x, double y, double z, vec6 v, mat3 R)
cpdef vec6 J_varphi_cs(vec3 n, double d, vec3 r_c, mat3 R, mat3 T)
cpdef vec6 J_varphi_normalized_cs(vec3 n, double d, vec3 r_c, mat3 R, mat3 T)
