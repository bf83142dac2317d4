"""Stand-in for the ``cython`` module where Cython is not installed (docs/performance.md).

The core's hot modules ask one thing of it, ``cython.compiled``: False when they run as pure Python;
True, decided at compile time, in the extension modules the FMU build makes from the same files,
which then take the elementary functions from C's libm (the same functions Python's math calls).
The glue's fast paths also use ``cython.cclass`` (a cdef class when compiled; here the class unchanged),
``cython.cast`` (here the value unchanged) and ``cython.Py_ssize_t`` in annotations.
"""

compiled = False
Py_ssize_t = int


def cclass(cls):
    return cls


def cast(t, x):
    return x
