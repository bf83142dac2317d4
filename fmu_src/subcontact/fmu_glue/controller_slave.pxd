# Static types for compiling controller_slave.py with Cython (subcontact.accel, docs/performance.md).
# Ignored by pure Python; the .py file is the source of every formula.

cimport cython

from ..core.control cimport _next_state, _sliding_pd_flat, flat33
from ..core.kinematics cimport vec6
from .slave cimport FastPath

ctypedef (Py_ssize_t, Py_ssize_t, Py_ssize_t, Py_ssize_t, Py_ssize_t, Py_ssize_t) idx6

cdef class SlidingPDSample(FastPath):
    cdef tuple K
    cdef double alpha
    cdef idx6 iq, iv, iqd, iqdd
    cdef Py_ssize_t ilam, ilamd, i0
    cdef bint pending
    cdef double t_pending
    cdef flat33 r
    cdef object st
    cdef long k
    cdef double t0, t_prev, S_F, I_F
    cdef vec6 S_p0, I_p

    @cython.locals(fields=tuple)
    cdef _load(self, object st)

    cpdef reset(self)
    @cython.locals(r=flat33, iq=idx6, iv=idx6, iqd=idx6, iqdd=idx6)
    cpdef compute(self, object slave, list vals, double t)
    cpdef advance(self, object slave, list vals, double t, double h)
