# cython: language_level=3, boundscheck=False, wraparound=False, initializedcheck=False
"""Python binding of the thrusters' and sensors' C kernels (core/c/sc_thrusters.h, core/c/sc_sensors.h).

No arithmetic here: the numbers are copied into the C structs, the C functions compute, the results are
copied back. subcontact.core.thrusters and subcontact.core.sensors wrap this module with the public API
(validation, messages, presets).
"""

from libc.stdint cimport int32_t, int64_t, uint64_t
from libc.string cimport memcpy, memset, strncpy

include "_sc_common.pxi"


cdef extern from "c/sc_rng.h":
    ctypedef struct sc_rng_state:
        uint64_t s[4]
        double spare
        int32_t has_spare


cdef extern from "c/sc_thrusters.h":
    enum: SC_THR_MAX
    enum: SC_THR_EINPUT
    ctypedef struct sc_thr_params:
        int32_t n
        int32_t method
        double B[6][SC_THR_MAX]
        double f_max[SC_THR_MAX]
        double f_min[SC_THR_MAX]
        double T[SC_THR_MAX]
        double weight[SC_THR_MAX]
        double dof_weight[6]
    ctypedef struct sc_thr_model:
        sc_thr_params p
        double B_pinv[SC_THR_MAX][6]
        int32_t k
        int32_t full_rank
        int32_t active[SC_THR_MAX]
        int32_t n_active
    ctypedef struct sc_thr_allocation:
        double f[SC_THR_MAX]
        double tau[6]
        double residual[6]
        double saturated_fraction
    ctypedef struct sc_thr_warm:
        double last[SC_THR_MAX]
        int32_t has_last
    ctypedef struct sc_thr_state:
        double f[SC_THR_MAX]
        sc_thr_warm warm
        int32_t stepped
    void sc_thr_axis_from_rpy(double roll, double pitch, double yaw, double *a) nogil
    void sc_thr_column(const double *r, const double *a, double *col) nogil
    int sc_thr_init(sc_thr_model *m, const sc_thr_params *p, char *msg, size_t msg_len) nogil
    int sc_thr_allocate(const sc_thr_model *m, sc_thr_warm *warm, const double *u, sc_thr_allocation *out,
                        char *msg, size_t msg_len) nogil
    double sc_thr_lag_factor(double h, double T) nogil
    void sc_thr_lag_step(int n, const double *f, const double *f_cmd, const double *factor, double *out) nogil
    void sc_thr_state_init(const sc_thr_model *m, sc_thr_state *s) nogil
    void sc_thr_state_forget(sc_thr_state *s) nogil
    int sc_thr_state_check(const sc_thr_model *m, const sc_thr_state *s, char *msg, size_t msg_len) nogil
    int sc_thr_outputs(const sc_thr_model *m, sc_thr_state *s, const double *u, int steady_start,
                       sc_thr_allocation *alloc, double *tau, char *msg, size_t msg_len) nogil
    int sc_thr_step(const sc_thr_model *m, sc_thr_state *s, const double *u, double h, int steady_start,
                    sc_thr_allocation *alloc, char *msg, size_t msg_len) nogil
    int sc_thr_lstsq(int m, int n, const double *A, int lda, const double *b, double *x) nogil
    int sc_thr_bvls(int m, int n, const double *A, int lda, const double *b, const double *lo, const double *hi,
                    const double *x0, double *x, char *msg, size_t msg_len) nogil
    int sc_thr_nnls(int m, int n, const double *E, int lde, const double *e, double *u, char *msg,
                    size_t msg_len) nogil


cdef extern from "c/sc_sensors.h":
    enum: SC_SEN_MAX_GROUPS
    enum: SC_SEN_MAX_CHANNELS
    enum: SC_SEN_MAX_DELAY
    enum: SC_SEN_NAME_LEN
    ctypedef struct sc_sensors_params:
        int32_t n_groups
        int32_t n_channels[SC_SEN_MAX_GROUPS]
        double period[SC_SEN_MAX_GROUPS]
        int32_t delay[SC_SEN_MAX_GROUPS]
        double noise_std[SC_SEN_MAX_CHANNELS]
        double bias[SC_SEN_MAX_CHANNELS]
        double quantum[SC_SEN_MAX_CHANNELS]
        uint64_t seed
        char group_name[SC_SEN_MAX_GROUPS][SC_SEN_NAME_LEN]
        char channel_name[SC_SEN_MAX_CHANNELS][SC_SEN_NAME_LEN]
    ctypedef struct sc_sensors_state:
        int64_t k
        double h
        int32_t has_h
        int32_t held_valid[SC_SEN_MAX_GROUPS]
        sc_rng_state rng
    int sc_sensors_check(const sc_sensors_params *p, char *msg, size_t msg_len) nogil
    int sc_sensors_steps_per_sample(double period, double h, int32_t *steps) nogil
    double sc_sensors_quantise(double y, double q) nogil
    int sc_sensors_init(const sc_sensors_params *p, sc_sensors_state *s, char *msg, size_t msg_len) nogil
    void sc_sensors_measure(const sc_sensors_params *p, const sc_sensors_state *s, const double *x,
                            double *y) nogil
    int sc_sensors_advance(const sc_sensors_params *p, sc_sensors_state *s, const double *x, double h,
                           char *msg, size_t msg_len) nogil
    int sc_sensors_state_check(const sc_sensors_params *p, const sc_sensors_state *s, char *msg,
                               size_t msg_len) nogil


THRUSTERS_MAX = SC_THR_MAX
SENSOR_GROUPS_MAX = SC_SEN_MAX_GROUPS
SENSOR_CHANNELS_MAX = SC_SEN_MAX_CHANNELS
SENSOR_DELAY_MAX = SC_SEN_MAX_DELAY
SENSOR_NAME_MAX = SC_SEN_NAME_LEN - 1

DEF MSG = 512


class KernelError(ValueError):
    """A C kernel refused its parameters or inputs, or did not converge; the message says which."""


class KernelInputError(KernelError):
    """An input is not finite or has the wrong length."""


cdef str _msg(char *buf):
    return buf.decode("utf-8", "replace")


cdef inline int _fill(double *dst, object src, int n, str what) except -1:
    return _load_as(src, dst, n, what, KernelInputError)


# ------------------------------------------------------------------------------------------------
# Thrusters
# ------------------------------------------------------------------------------------------------

cdef class ThrusterModel:
    """sc_thr_model: the configuration matrix B (6 rows of n), limits, time constants, weights, method."""

    cdef sc_thr_model m
    cdef sc_thr_warm warm

    def __cinit__(self, B_rows, f_min, f_max, T, weights, dof_weights, int method):
        cdef sc_thr_params p
        cdef char buf[MSG]
        cdef int r, n
        memset(&p, 0, sizeof(p))
        memset(&self.warm, 0, sizeof(self.warm))
        if len(B_rows) != 6:
            raise KernelError(f"the configuration matrix must have 6 rows, got {len(B_rows)}")
        n = len(B_rows[0])
        if n < 1 or n > SC_THR_MAX:
            raise KernelError(f"the number of thrusters must be 1 to {SC_THR_MAX}, got {n}")
        p.n = n
        p.method = method
        for r in range(6):
            _fill(&p.B[r][0], B_rows[r], n, "B row")
        _fill(p.f_min, f_min, n, "f_min")
        _fill(p.f_max, f_max, n, "f_max")
        _fill(p.T, T, n, "time_constant")
        _fill(p.weight, weights, n, "thruster_weights")
        _fill(p.dof_weight, dof_weights, 6, "dof_weights")
        buf[0] = 0
        if sc_thr_init(&self.m, &p, buf, MSG) != 0:
            raise KernelError(_msg(buf))

    @property
    def n(self):
        return self.m.p.n

    @property
    def full_rank(self):
        return bool(self.m.full_rank)

    @property
    def null_dim(self):
        return self.m.k

    @property
    def B_pinv(self):
        """The weighted pseudo-inverse as n rows of 6."""
        return tuple(_tup(&self.m.B_pinv[i][0], 6) for i in range(self.m.p.n))

    @property
    def active(self):
        return tuple(bool(self.m.active[i]) for i in range(self.m.p.n))

    def allocate(self, u):
        """(f, tau, residual, saturated_fraction) for the wrench u; updates the lsq warm start."""
        cdef double uu[6]
        cdef sc_thr_allocation a
        cdef char buf[MSG]
        cdef int rc
        _fill(uu, u, 6, "u")
        buf[0] = 0
        rc = sc_thr_allocate(&self.m, &self.warm, uu, &a, buf, MSG)
        if rc == SC_THR_EINPUT:
            raise KernelInputError(_msg(buf))
        if rc != 0:
            raise KernelError(_msg(buf))
        n = self.m.p.n
        return _tup(a.f, n), _tup(a.tau, 6), _tup(a.residual, 6), a.saturated_fraction

    def get_warm(self):
        """The lsq warm start (None: cold)."""
        return _tup(self.warm.last, self.m.p.n) if self.warm.has_last else None

    def set_warm(self, last):
        memset(&self.warm, 0, sizeof(self.warm))
        if last is not None:
            _fill(self.warm.last, last, self.m.p.n, "lsq warm start")
            self.warm.has_last = 1


cdef class ThrusterUnit:
    """sc_thr_state with the FMU's output and step functions (the Thrusters FMU's behaviour)."""

    cdef ThrusterModel model
    cdef sc_thr_state s
    cdef sc_thr_allocation a

    def __cinit__(self, ThrusterModel model):
        self.model = model
        sc_thr_state_init(&model.m, &self.s)
        memset(&self.a, 0, sizeof(self.a))

    def outputs(self, u, bint steady_start):
        """(tau, f, f_cmd, tau of f_cmd, residual, saturated_fraction) at the current instant for u."""
        cdef double uu[6]
        cdef double tau[6]
        cdef char buf[MSG]
        _fill(uu, u, 6, "u")
        buf[0] = 0
        if sc_thr_outputs(&self.model.m, &self.s, uu, steady_start, &self.a, tau, buf, MSG) != 0:
            raise KernelError(_msg(buf))
        n = self.model.m.p.n
        return _tup(tau, 6), _tup(self.s.f, n), _tup(self.a.f, n), _tup(self.a.tau, 6), \
            _tup(self.a.residual, 6), self.a.saturated_fraction

    def step(self, u, double h, bint steady_start):
        cdef double uu[6]
        cdef char buf[MSG]
        _fill(uu, u, 6, "u")
        buf[0] = 0
        if sc_thr_step(&self.model.m, &self.s, uu, h, steady_start, &self.a, buf, MSG) != 0:
            raise KernelError(_msg(buf))

    @property
    def f(self):
        return _tup(self.s.f, self.model.m.p.n)

    def get_state(self):
        """The plain-data state as bytes."""
        return (<char *>&self.s)[:sizeof(sc_thr_state)]

    def forget(self):
        """Drop the cached allocation of the last input."""
        sc_thr_state_forget(&self.s)

    def set_state(self, bytes data):
        cdef sc_thr_state s
        cdef char buf[MSG]
        if len(data) != sizeof(sc_thr_state):
            raise KernelError(f"thruster state: {len(data)} bytes, expected {sizeof(sc_thr_state)}")
        memcpy(&s, <const char *>data, sizeof(sc_thr_state))
        buf[0] = 0
        if sc_thr_state_check(&self.model.m, &s, buf, MSG) != 0:
            raise KernelError(_msg(buf))
        self.s = s


def axis_from_rpy(double roll, double pitch, double yaw):
    """The thrust axis (local x) of a frame rotated by roll-pitch-yaw (URDF convention)."""
    cdef double a[3]
    sc_thr_axis_from_rpy(roll, pitch, yaw, a)
    return _tup(a, 3)


def column(r, a):
    """[a; r x a], the configuration-matrix column of a thruster at r pushing along a."""
    cdef double rr[3]
    cdef double aa[3]
    cdef double col[6]
    _fill(rr, r, 3, "position")
    _fill(aa, a, 3, "axis")
    sc_thr_column(rr, aa, col)
    return _tup(col, 6)


def lag_factor(double h, double T):
    """exp(-h/T) (0 for T = 0)."""
    return sc_thr_lag_factor(h, T)


def lag_step(f, f_cmd, factors):
    """f_cmd + (f - f_cmd) factor per thruster."""
    cdef double a[SC_THR_MAX]
    cdef double b[SC_THR_MAX]
    cdef double c[SC_THR_MAX]
    cdef double o[SC_THR_MAX]
    cdef int n = len(f)
    if n > SC_THR_MAX:
        raise KernelError(f"at most {SC_THR_MAX} thrusters, got {n}")
    _fill(a, f, n, "f")
    _fill(b, f_cmd, n, "f_cmd")
    _fill(c, factors, n, "factors")
    sc_thr_lag_step(n, a, b, c, o)
    return _tup(o, n)


def wrench(B_rows, f):
    """tau = B f (B as 6 rows; each row summed left to right from 0.0)."""
    cdef double ff[SC_THR_MAX]
    cdef double out[6]
    cdef sc_thr_model m
    cdef int n = len(f), r
    if n > SC_THR_MAX or n < 1:
        raise KernelError(f"1 to {SC_THR_MAX} thrusters, got {n}")
    if len(B_rows) != 6:
        raise KernelError(f"the configuration matrix must have 6 rows, got {len(B_rows)}")
    m.p.n = n
    for r in range(6):
        _fill(&m.p.B[r][0], B_rows[r], n, "B row")
    _fill(ff, f, n, "f")
    _wrench(&m, ff, out)
    return _tup(out, 6)


cdef extern from "c/sc_thrusters.h":
    void _wrench "sc_thr_wrench"(const sc_thr_model *m, const double *f, double *tau) nogil


cdef int _matrix(object A, double *buf, int maxr, int maxc, int *m, int *n) except -1:
    rows = [list(map(float, r)) for r in A]
    m[0] = len(rows)
    n[0] = len(rows[0]) if rows else 0
    if m[0] < 1 or n[0] < 1 or m[0] > maxr or n[0] > maxc:
        raise KernelError(f"matrix of {m[0]} x {n[0]}: at most {maxr} x {maxc}")
    for i in range(m[0]):
        if len(rows[i]) != n[0]:
            raise KernelError("ragged matrix")
        for j in range(n[0]):
            buf[i * maxc + j] = rows[i][j]
    return 0


DEF LMAX = 34


def lstsq(A, b):
    """min ||A x - b|| (minimum norm), the kernels' least-squares solver."""
    cdef double Ab[LMAX * LMAX]
    cdef double bb[LMAX]
    cdef double x[LMAX]
    cdef int m, n
    _matrix(A, Ab, LMAX, LMAX, &m, &n)
    _fill(bb, b, m, "b")
    if sc_thr_lstsq(m, n, Ab, LMAX, bb, x) != 0:
        raise KernelError("least squares: the SVD did not converge")
    return _tup(x, n)


def bvls(A, b, lo, hi, x0=None):
    """min ||A x - b|| subject to lo <= x <= hi (A of full column rank)."""
    cdef double Ab[LMAX * SC_THR_MAX]
    cdef double bb[LMAX]
    cdef double l[SC_THR_MAX]
    cdef double h[SC_THR_MAX]
    cdef double x0b[SC_THR_MAX]
    cdef double x[SC_THR_MAX]
    cdef char buf[MSG]
    cdef int m, n
    _matrix(A, Ab, LMAX, SC_THR_MAX, &m, &n)
    _fill(bb, b, m, "b")
    _fill(l, lo, n, "lo")
    _fill(h, hi, n, "hi")
    if x0 is not None:
        _fill(x0b, x0, n, "x0")
    buf[0] = 0
    if sc_thr_bvls(m, n, Ab, SC_THR_MAX, bb, l, h, x0b if x0 is not None else NULL, x, buf, MSG) != 0:
        raise KernelError(_msg(buf))
    return _tup(x, n)


def nnls(E, e):
    """min ||E u - e|| subject to u >= 0 (Lawson and Hanson's NNLS)."""
    cdef double Eb[LMAX * LMAX]
    cdef double eb[LMAX]
    cdef double u[LMAX]
    cdef char buf[MSG]
    cdef int m, n
    _matrix(E, Eb, SC_THR_MAX + 1, 2 * SC_THR_MAX, &m, &n)
    # _matrix stored rows with the leading dimension 2 SC_THR_MAX
    _fill(eb, e, m, "e")
    buf[0] = 0
    if sc_thr_nnls(m, n, Eb, 2 * SC_THR_MAX, eb, u, buf, MSG) != 0:
        raise KernelError(_msg(buf))
    return _tup(u, n)


# ------------------------------------------------------------------------------------------------
# Sensors
# ------------------------------------------------------------------------------------------------

def quantise(double y, double q):
    """q round(y / q), half to even (q = 0: y)."""
    return sc_sensors_quantise(y, q)


def steps_per_sample(double period, double h):
    """N = period / h as an integer (1 for period 0), or None when it is not an integer multiple."""
    cdef int32_t n
    if sc_sensors_steps_per_sample(period, h, &n) != 0:
        return None
    return n


cdef void _name(char *dst, str name) except *:
    """A group's or channel's name for the kernel's messages (cut to SC_SEN_NAME_LEN - 1 bytes)."""
    b = name.encode("utf-8")[:SC_SEN_NAME_LEN - 1]
    strncpy(dst, b, SC_SEN_NAME_LEN - 1)
    dst[SC_SEN_NAME_LEN - 1] = 0


cdef class SensorModel:
    """sc_sensors_params: groups (name, channel names, period, delay, noise_std, bias, quantum) and the seed."""

    cdef sc_sensors_params p
    cdef public int n

    def __cinit__(self, groups, uint64_t seed):
        cdef int g, c = 0, i
        cdef char buf[MSG]
        memset(&self.p, 0, sizeof(self.p))
        if len(groups) < 1 or len(groups) > SC_SEN_MAX_GROUPS:
            raise KernelError(f"1 to {SC_SEN_MAX_GROUPS} sensor groups, got {len(groups)}")
        self.p.n_groups = len(groups)
        for g, (name, channels, period, delay, noise_std, bias, quantum) in enumerate(groups):
            nc = len(channels)
            if c + nc > SC_SEN_MAX_CHANNELS:
                raise KernelError(f"at most {SC_SEN_MAX_CHANNELS} sensor channels in all")
            _name(self.p.group_name[g], name)
            self.p.n_channels[g] = nc
            self.p.period[g] = period
            if delay > SC_SEN_MAX_DELAY:
                raise KernelError(f"sensor group '{name}': 'delay' must be at most {SC_SEN_MAX_DELAY} samples, "
                                  f"got {delay!r}")
            self.p.delay[g] = delay
            for i in range(nc):
                _name(self.p.channel_name[c + i], channels[i])
            _fill(&self.p.noise_std[c], noise_std, nc, "noise_std")
            _fill(&self.p.bias[c], bias, nc, "bias")
            _fill(&self.p.quantum[c], quantum, nc, "quantum")
            c += nc
        self.n = c
        self.p.seed = seed
        buf[0] = 0
        if sc_sensors_check(&self.p, buf, MSG) != 0:
            raise KernelError(_msg(buf))

    def initial_state(self):
        cdef SensorKernelState st = SensorKernelState.__new__(SensorKernelState)
        cdef char buf[MSG]
        buf[0] = 0
        if sc_sensors_init(&self.p, &st.s, buf, MSG) != 0:
            raise KernelError(_msg(buf))
        return st

    def measure(self, SensorKernelState st, x):
        cdef double xx[SC_SEN_MAX_CHANNELS]
        cdef double y[SC_SEN_MAX_CHANNELS]
        _fill(xx, x, self.n, "x")
        sc_sensors_measure(&self.p, &st.s, xx, y)
        return _tup(y, self.n)

    def advance(self, SensorKernelState st, x, double h):
        cdef double xx[SC_SEN_MAX_CHANNELS]
        cdef char buf[MSG]
        _fill(xx, x, self.n, "x")
        buf[0] = 0
        if sc_sensors_advance(&self.p, &st.s, xx, h, buf, MSG) != 0:
            raise KernelError(_msg(buf))

    def check_state(self, SensorKernelState st):
        cdef char buf[MSG]
        buf[0] = 0
        if sc_sensors_state_check(&self.p, &st.s, buf, MSG) != 0:
            raise KernelError(_msg(buf))


cdef class SensorKernelState:
    """sc_sensors_state (plain data: step index, delay lines, held outputs, next noise, generator)."""

    cdef sc_sensors_state s

    @property
    def k(self):
        return self.s.k

    @property
    def h(self):
        return self.s.h if self.s.has_h else None

    def to_bytes(self):
        return (<char *>&self.s)[:sizeof(sc_sensors_state)]

    @staticmethod
    def from_bytes(bytes data):
        cdef SensorKernelState st = SensorKernelState.__new__(SensorKernelState)
        if len(data) != sizeof(sc_sensors_state):
            raise KernelError(f"sensor state: {len(data)} bytes, expected {sizeof(sc_sensors_state)}")
        memcpy(&st.s, <const char *>data, sizeof(sc_sensors_state))
        return st

    def copy(self):
        cdef SensorKernelState st = SensorKernelState.__new__(SensorKernelState)
        st.s = self.s
        return st


def rng_normals(uint64_t seed, int n):
    """The first n normal variates of sc_rng seeded with seed (the sensors' noise stream)."""
    cdef sc_rng_state r
    cdef double x
    out = []
    sc_rng_seed(&r, seed)
    for _ in range(n):
        x = sc_rng_normal(&r)
        out.append(x)
    return out


cdef extern from "c/sc_rng.h":
    void sc_rng_seed(sc_rng_state *r, uint64_t seed) nogil
    double sc_rng_normal(sc_rng_state *r) nogil
