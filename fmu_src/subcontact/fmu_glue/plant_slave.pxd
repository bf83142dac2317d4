# Static types for compiling plant_slave.py with Cython (subcontact.accel, docs/performance.md).
# Ignored by pure Python; the .py file is the source of every formula.

cimport cython

from ..core.kinematics cimport vec6, vec12
from ..core.plant cimport _outputs, _step, consts, env7
from .slave cimport FastPath

cdef class PlantStep(FastPath):
    cdef object plant
    cdef consts K
    cdef tuple S
    cdef env7 E
    cdef int active
    cdef (Py_ssize_t, Py_ssize_t, Py_ssize_t, Py_ssize_t, Py_ssize_t, Py_ssize_t) iu
    cdef Py_ssize_t i0

    cdef bint _is_active(self, vec12 x, vec6 u, double h) except -1

    cpdef compute(self, object slave, list vals, double t)

    @cython.locals(u=vec6, x=vec12, xt=tuple, o=tuple, iu=(Py_ssize_t, Py_ssize_t, Py_ssize_t, Py_ssize_t, Py_ssize_t, Py_ssize_t))
    cpdef advance(self, object slave, list vals, double t, double h)
