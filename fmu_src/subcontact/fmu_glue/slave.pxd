# Static types for compiling slave.py with Cython (subcontact.accel, docs/performance.md): the C interface
# that the FMI layer (subcontact/fmi2c/fmi2c.c) calls through the capsules of __pyx_capi__. Its signature
# strings are checked by the C layer; change both together. Ignored by pure Python.

cimport cython

cdef class FastPath:
    cpdef compute(self, object slave, list vals, double t)
    cpdef advance(self, object slave, list vals, double t, double h)

@cython.locals(fast=FastPath, now=double)
cdef int _do_step(object self, double t, double h) except -1

@cython.locals(n=double, tg=double)
cdef double _grid_time(double t0, double t, double h)

@cython.locals(s=double, x=double, i=Py_ssize_t)
cdef bint _inputs_finite(list vals, list inputs) except -1

@cython.locals(i=Py_ssize_t, vals=list, fast=FastPath)
cdef int fmi2c_get_real(object slave, const unsigned int *vr, size_t nvr, double *value) except -1

@cython.locals(i=Py_ssize_t, j=Py_ssize_t, vals=list, first=Py_ssize_t)
cdef int fmi2c_set_real(object slave, const unsigned int *vr, size_t nvr, const double *value) except -1

cdef int fmi2c_do_step(object slave, double t, double h) except -1
