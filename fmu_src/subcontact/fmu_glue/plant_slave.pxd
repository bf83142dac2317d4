# Static types for compiling plant_slave.py with Cython (subcontact.accel, docs/performance.md).
# Ignored by pure Python; the .py file is the source of every formula.

cimport cython

from .slave cimport FastPath

cdef class PlantStep(FastPath):
    cdef object kernel
    cdef tuple E
    cdef tuple iu
    cdef Py_ssize_t i0

    cpdef compute(self, object slave, list vals, double t)

    @cython.locals(xt=tuple, r=tuple, iu=tuple)
    cpdef advance(self, object slave, list vals, double t, double h)
