# Static types for compiling dynamics.py with Cython (subcontact.accel, docs/performance.md).
# Ignored by pure Python; the .py file is the source of every formula.

from .kinematics cimport vec6

cpdef vec6 coriolis_vector(vec6 Mv, vec6 v)
cpdef vec6 damping_vector(vec6 lin, vec6 quad, vec6 v)
cpdef vec6 restoring_from_down((double, double, double, double) coef, double d0, double d1, double d2)
