# What the C kernels' Cython modules (_plant_c.pyx, _io_c.pyx, _control_c.pyx) share: the sources' digest
# and the conversions between Python sequences and C double arrays (include "_sc_common.pxi").

from cpython.float cimport PyFloat_FromDouble
from cpython.ref cimport Py_INCREF
from cpython.tuple cimport PyTuple_GET_ITEM, PyTuple_GET_SIZE, PyTuple_New, PyTuple_SET_ITEM


cdef extern from *:
    """
    #ifndef SC_SOURCES_DIGEST
    #define SC_SOURCES_DIGEST "unknown"
    #endif
    """
    const char *SC_SOURCES_DIGEST

#: digest of the C sources and this file when the module was built (core/kernel_files.py)
SOURCES_DIGEST = SC_SOURCES_DIGEST.decode()


cdef int _load_as(object seq, double *out, Py_ssize_t n, str what, object err) except -1:
    """out[0..n-1] = seq (a tuple fast, any sequence of n numbers otherwise); err(message) if its length is not n."""
    cdef Py_ssize_t i
    if type(seq) is tuple:          # the common case: no generic indexing
        if PyTuple_GET_SIZE(seq) != n:
            raise err(f"'{what}' must be {n} numbers, got {PyTuple_GET_SIZE(seq)}")
        for i in range(n):
            out[i] = <double><object>PyTuple_GET_ITEM(seq, i)
        return 0
    if len(seq) != n:
        raise err(f"'{what}' must be {n} numbers, got {len(seq)}")
    for i in range(n):
        out[i] = seq[i]
    return 0


cdef inline int _load(object seq, double *out, Py_ssize_t n, str what) except -1:
    """_load_as with ValueError."""
    return _load_as(seq, out, n, what, ValueError)


cdef inline tuple _tup(const double *a, Py_ssize_t n):
    """a[0..n-1] as a tuple of floats."""
    cdef tuple t = PyTuple_New(n)
    cdef Py_ssize_t i
    cdef object f
    for i in range(n):
        f = PyFloat_FromDouble(a[i])
        Py_INCREF(f)                # PyTuple_SET_ITEM steals the reference
        PyTuple_SET_ITEM(t, i, f)
    return t
