# Static types for compiling plant.py with Cython (subcontact.accel, docs/performance.md).
# Ignored by pure Python; the .py file is the source of every formula.

cimport cython

from .contact cimport contact_geometry_cs, friction_unit_cs, hunt_crossley_cs
from .dynamics cimport coriolis_vector, damping_vector, restoring_from_down
from .kinematics cimport euler_rate_matrix_cs, mat3, q_dot_rt, rotation_cs, trig_cs, vec3, vec6, vec12

ctypedef (double, double, double, double, double, double, double, double, double, double, double, double,
          double, double) xdot14
ctypedef (double, double, double, double, double, double, double) env7
ctypedef (double, double, double, double) vec4
ctypedef (double, double, double, double, double, double, double, double, double, double, double, double,
          double) vec13
ctypedef (double, double, double, double, double, double, double, double, double, double, double, double,
          double, double, double, double, double, double, double, double, double, double, double, double,
          double, double, double, double, double, double, double, double, double, double, double, double) mat36
ctypedef (double, double, double, double, double, double, double, double, double, double, double, double,
          double, double, double, double, double, double) mat18
# Plant._K, the plant's constants (plant.py): unboxed into C once per call from Python, then passed by value
ctypedef (mat36, mat36, vec6, vec6, (double, double, double, double), mat18, vec3, double, vec3, double, double, int, (double, double, double, double), (mat36, mat36, vec4),
          vec4) consts

cpdef vec6 _mat6_vec(mat36 M, vec6 v)
cpdef (double, double, double, double, double, double, double) _w_ma(mat18 MiA, vec6 a)

@cython.locals(M=mat36, Mi=mat36, lin=vec6, quad=vec6, gcoef=(double, double, double, double), MiA=mat18,
               n=vec3, r_c=vec3, R=mat3, v=vec6, qd=vec6, fr=(double, double, double, double), cu=(mat36, mat36, vec4), co=vec4, flags=int)
cpdef xdot14 _xdot(consts K, env7 E, vec12 x, vec6 u, double g, bint use_g, bint active)

@cython.locals(MRB=mat36, MA=mat36, fk=vec4, vr=vec6, d=vec6)
cpdef (double, double, double, double, double, double, double, double, double, double, double, double) \
    _relative_terms((mat36, mat36, vec4) cu, vec6 lin, vec6 quad, mat3 R, vec6 v, env7 E)

cpdef xdot14 _contact_accel(mat36 Mi, mat18 MiA, (double, double, double, double) fr, vec3 r_c, int flags, vec6 qd, vec6 e, vec6 a,
                            double phid, vec6 v, double rhs, double lam, double phi)

@cython.locals(M=mat36, Mi=mat36, MiA=mat18, n=vec3, r_c=vec3, R=mat3, v=vec6, fr=(double, double, double, double), cu=(mat36, mat36, vec4), co=vec4,
               lin=vec6, quad=vec6, gcoef=(double, double, double, double), P=double, D=double, flags=int)
cpdef (double, double, double, double, double, double, double, double) _contact_out(consts K, vec12 x, double lam)

@cython.locals(co=vec4, fr=(double, double, double, double))
cpdef double _stiff_substep(consts K, env7 E, vec12 x, vec6 u, double g, bint use_g, bint active, double rest,
                            double kappa)

cpdef vec12 _axpy12(vec12 x, double h, xdot14 k)

@cython.locals(k1=xdot14, k2=xdot14, k3=xdot14, k4=xdot14)
cpdef vec12 _rk4(consts K, env7 E1, env7 E2, env7 E4, vec12 x, vec6 u, double hs, double g1, double g2, double g4, bint use_g, bint active)

@cython.locals(M=mat36, Mi=mat36, lin=vec6, quad=vec6, gcoef=(double, double, double, double), MiA=mat18,
               n=vec3, r_c=vec3, R=mat3, v=vec6, P=double, D=double, fr=(double, double, double, double), cu=(mat36, mat36, vec4), co=vec4, flags=int)
cpdef vec12 _project(consts K, vec12 x, double e1, double e2)

cdef class ConstraintErrorSolution:
    cdef public int kind
    cdef public double P, D, s1, s2, c1, c2, rate
    cpdef (double, double) at(self, double tau)
    cpdef double forcing(self, double tau)
    cpdef double max_substep(self, double tau, double tol, double kappa)

@cython.locals(M=mat36, Mi=mat36, lin=vec6, quad=vec6, gcoef=(double, double, double, double), MiA=mat18, n=vec3, r_c=vec3,
               P=double, D=double, fr=(double, double, double, double), cu=(mat36, mat36, vec4), co=vec4, flags=int)
cpdef (double, double, double) _constraint_error(consts K, vec12 x)

cpdef vec6 _wrench(consts K, vec12 x, double lam)
cpdef vec6 _wrench_R(vec3 n, vec3 r_c, mat3 R, double lam)

@cython.locals(r=vec13)
cpdef vec12 _step(consts K, tuple S, env7 E, vec12 x, vec6 u, double h, bint active)

@cython.locals(sol=ConstraintErrorSolution, n=int, max_substeps=int, x1=vec12)
cpdef vec13 _step_chi(consts K, tuple S, env7 E, vec12 x, vec6 u, double h, bint active)

cpdef env7 _env_at(env7 E, double tau)
cpdef vec12 _rk4_at(consts K, env7 E, double tau, vec12 x, vec6 u, double hs, double g1, double g2, double g4,
                    bint use_g, bint active)
cpdef double _contact_instant(consts K, env7 E, double tau, vec12 x, vec6 u, double hs, double pa, double pb)

@cython.locals(f=xdot14, c=(double, double, double, double, double, double, double, double))
cpdef (double, double, double, double, double, double, double, double, double, double, double, double, double,
       double, double, double) _outputs(consts K, env7 E, vec12 x, vec6 u, bint active)

cdef class _Constants:
    cdef consts K
    cpdef vec12 step(self, tuple S, env7 E, vec12 x, vec6 u, double h, bint active)
    cpdef vec13 step_chi(self, tuple S, env7 E, vec12 x, vec6 u, double h, bint active)
    cpdef (double, double, double, double, double, double, double, double, double, double, double, double, double,
           double, double, double) outputs(self, env7 E, vec12 x, vec6 u, bint active)
