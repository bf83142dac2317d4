# Static types for compiling controller_slave.py with Cython (subcontact.accel, docs/performance.md).
# Ignored by pure Python.

from .slave cimport FastPath

cdef class ControllerSample(FastPath):
    cdef readonly object sampler

    cpdef compute(self, object slave, list vals, double t)
    cpdef advance(self, object slave, list vals, double t, double h)
