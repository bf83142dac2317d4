# Static types for compiling controller_slave.py with Cython (subcontact.accel, docs/performance.md).
# Ignored by pure Python; the .py file is the source of every formula.

cimport cython

from ..core.control cimport _next_state, _sliding_pd_flat, flat33
from .slave cimport FastPath

cdef class SlidingPDSample(FastPath):
    cdef tuple K
    cdef double alpha
    cdef (Py_ssize_t, Py_ssize_t, Py_ssize_t, Py_ssize_t, Py_ssize_t, Py_ssize_t) iq, iv, iqd, iqdd
    cdef Py_ssize_t ilam, ilamd, i0
    cdef bint pending
    cdef double t_pending
    cdef flat33 r

    cpdef reset(self)
    @cython.locals(r=flat33)
    cpdef compute(self, object slave, list vals, double t)
    cpdef advance(self, object slave, list vals, double t, double h)
