# Static types for compiling plant.py with Cython (subcontact.accel, docs/performance.md).
# Ignored by pure Python; the .py file is the source of every formula.

cimport cython

from .contact cimport contact_geometry_cs, friction_unit_cs, hunt_crossley_cs
from .dynamics cimport coriolis_vector, damping_vector, restoring_from_down
from .kinematics cimport euler_rate_matrix_cs, mat3, q_dot_rt, rotation_cs, trig_cs, vec3, vec6, vec12

ctypedef (double, double, double, double, double, double, double, double, double, double, double, double,
          double, double) xdot14
ctypedef (double, double, double, double) env4

cpdef vec6 _mat6_vec(tuple M, vec6 v)
cpdef (double, double, double, double, double, double, double) _w_ma(tuple MiA, vec6 a)

@cython.locals(M=tuple, Mi=tuple, lin=vec6, quad=vec6, gcoef=(double, double, double, double), MiA=tuple,
               n=vec3, r_c=vec3, R=mat3, v=vec6, qd=vec6, fr=tuple, cu=tuple, co=tuple)
cpdef xdot14 _xdot(tuple K, env4 E, vec12 x, vec6 u, double g, bint use_g, bint active)

@cython.locals(MRB=tuple, MA=tuple, vr=vec6, d=vec6)
cpdef (double, double, double, double, double, double, double, double, double, double, double, double) \
    _relative_terms(tuple cu, vec6 lin, vec6 quad, mat3 R, vec6 v, env4 E)

cpdef xdot14 _contact_accel(tuple Mi, tuple MiA, tuple fr, vec3 r_c, int flags, vec6 qd, vec6 e, vec6 a,
                            double phid, vec6 v, double rhs, double lam, double phi)

@cython.locals(M=tuple, Mi=tuple, MiA=tuple, n=vec3, r_c=vec3, R=mat3, v=vec6, fr=tuple, cu=tuple, co=tuple,
               lin=object, quad=object, gcoef=object, P=object, D=object, flags=int)
cpdef (double, double, double, double, double, double, double, double) _contact_out(tuple K, vec12 x, double lam)

@cython.locals(co=tuple, fr=tuple)
cpdef double _stiff_substep(tuple K, env4 E, vec12 x, vec6 u, double g, bint use_g, bint active, double rest,
                            double kappa)

cpdef vec12 _axpy12(vec12 x, double h, xdot14 k)

@cython.locals(k1=xdot14, k2=xdot14, k3=xdot14, k4=xdot14)
cpdef vec12 _rk4(tuple K, env4 E, vec12 x, vec6 u, double hs, double g1, double g2, double g4, bint use_g, bint active)

@cython.locals(M=tuple, Mi=tuple, lin=vec6, quad=vec6, gcoef=(double, double, double, double), MiA=tuple,
               n=vec3, r_c=vec3, R=mat3, v=vec6, P=double, D=double, fr=object, cu=object, co=object, flags=object)
cpdef vec12 _project(tuple K, vec12 x, double e1, double e2)

cdef class ConstraintErrorSolution:
    cdef public int kind
    cdef public double P, D, s1, s2, c1, c2, rate
    cpdef (double, double) at(self, double tau)
    cpdef double forcing(self, double tau)
    cpdef double max_substep(self, double tau, double tol, double kappa)

@cython.locals(M=tuple, Mi=tuple, lin=object, quad=object, gcoef=object, MiA=tuple, n=vec3, r_c=vec3,
               P=object, D=object, fr=object, cu=object, co=object, flags=object)
cpdef (double, double, double) _constraint_error(tuple K, vec12 x)

cpdef vec6 _wrench(tuple K, vec12 x, double lam)
cpdef vec6 _wrench_R(vec3 n, vec3 r_c, mat3 R, double lam)

@cython.locals(sol=ConstraintErrorSolution, n=int, max_substeps=int)
cpdef vec12 _step(tuple K, tuple S, env4 E, vec12 x, vec6 u, double h, bint active)

@cython.locals(f=xdot14, c=(double, double, double, double, double, double, double, double))
cpdef (double, double, double, double, double, double, double, double, double, double, double, double, double,
       double, double, double) _outputs(tuple K, env4 E, vec12 x, vec6 u, bint active)
