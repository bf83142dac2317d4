# cython: language_level=3, wraparound=False
"""The controllers' C kernels (core/c/sc_control, sc_reference, sc_supervisor) for the Python core.

The C files hold the one implementation of every control equation (the sliding PD, the PD, the reference
profiles, the approach-and-push supervisor); core/control.py, core/reference.py and core/supervisor.py
are thin wrappers over the objects here: parameter handling, validation of Python types, the records
(ControllerState, ControlOutput, SupervisorState) and the docs stay in Python.

* :class:`Law`: one control law's parameters (sliding PD, PD or supervisor), made by :func:`sliding_pd`,
  :func:`pd` or :func:`approach_push`; ``output`` runs one sample on the records.
* :class:`Sampler`: a law's sample on an FMU's value list (the controller FMUs' hot path), holding the
  law's state in C.
* :class:`ReferenceKernel`: the reference generator's profiles.
* ``check_*``: the gains' range checks (the message, or None).
"""

from libc.stdint cimport int64_t
from libc.string cimport memset

include "_sc_common.pxi"

cdef extern from "Python.h":
    # a tuple subclass's instance of n items, all NULL (what tuple.__new__(cls, items) allocates before it
    # copies the items in): the records are named tuples
    object PyType_GenericAlloc(type cls, Py_ssize_t n)

cdef extern from "sc_control.h" nogil:
    ctypedef struct sc_control_wall:
        double n[3]
        double d
        double r_c[3]
    ctypedef struct sc_sliding_pd_gains:
        double M_hat[6]
        double alpha, beta, gamma1, gamma2, k_d, sigma, eta, mu
    ctypedef struct sc_pd_gains:
        double M_hat[6]
        double k_p, k_d, sigma, alpha
    ctypedef struct sc_sliding_pd_params:
        pass
    ctypedef struct sc_pd_params:
        pass
    ctypedef struct sc_control_state:
        int64_t k
        double t0, t_prev
        double S_p0[6]
        double S_F
        double I_p[6]
        double I_F
    ctypedef struct sc_control_input:
        double q[6]
        double v[6]
        double _lambda "lambda"
        double q_d[6]
        double q_dot_d[6]
        double lambda_d
        double n_c[3]
    ctypedef struct sc_control_output:
        double u[6]
        double u_q[6]
        double S_qp[6]
        double S_qF
    int SC_CONTROL_OK
    int SC_CONTROL_EINVAL
    void sc_control_state_init(sc_control_state *s)
    int sc_sliding_pd_check(const sc_sliding_pd_gains *g, char *msg, size_t msg_len)
    int sc_pd_check(const sc_pd_gains *g, char *msg, size_t msg_len)
    int sc_sliding_pd_setup(sc_sliding_pd_params *p, const sc_sliding_pd_gains *g, const sc_control_wall *w,
                            char *msg, size_t msg_len)
    int sc_pd_setup(sc_pd_params *p, const sc_pd_gains *g, const sc_control_wall *w, char *msg, size_t msg_len)
    ctypedef struct sc_force_bound:
        double G, h_max, h_no_ringing
        int algorithm
    int sc_force_loop_bound(const sc_sliding_pd_params *p, const double *M, const double *q, int algorithm,
                            sc_force_bound *b, char *msg, size_t msg_len)
    ctypedef struct sc_sampled_loop:
        double G, h, lag
        int n_c, n_s, sensor_delay, extra_delay
        double rho, gain_margin
    int sc_sampled_force_loop(double G, double h, int n_c, double lag, int n_s, int sensor_delay, int extra_delay,
                              sc_sampled_loop *out, char *msg, size_t msg_len)
    void sc_sampled_loop_describe(const sc_sampled_loop *l, char *msg, size_t msg_len)
    ctypedef struct sc_force_check:
        sc_force_bound bound
    int sc_force_check_init(sc_force_check *c, const sc_force_bound *b, double h0, double lag, double T_s, double d,
                            char *msg, size_t msg_len)
    int sc_force_check_step(const sc_force_check *c, double h, const char *what, char *msg, size_t msg_len)
    void sc_sliding_pd_output(const sc_sliding_pd_params *p, const sc_control_state *s, double t,
                              const sc_control_input *inp, sc_control_output *out, sc_control_state *next)
    void sc_pd_output(const sc_pd_params *p, const sc_control_state *s, double t, const sc_control_input *inp,
                      sc_control_output *out, sc_control_state *next)
    double sc_sgn(double x)

cdef extern from "sc_supervisor.h" nogil:
    ctypedef struct sc_supervisor_gains:
        sc_sliding_pd_gains sliding
        double k_p_app, k_d_app, v_far, v_contact, d_slow, lam_on, lam_off, standoff, settle_tol
        double t_blend, t_force, tau_bumpless
        int64_t n_on, n_off
    ctypedef struct sc_supervisor_params:
        pass
    ctypedef struct sc_supervisor_state:
        int64_t mode, k, count, switches
        double t_s
        double q_s[6]
        double lam_s
        double u_off[6]
        double q_hold[6]
        sc_control_state inner
    void sc_supervisor_state_init(sc_supervisor_state *s)
    int sc_supervisor_check(const sc_supervisor_gains *g, char *msg, size_t msg_len)
    int sc_supervisor_setup(sc_supervisor_params *p, const sc_supervisor_gains *g, const sc_control_wall *w,
                            char *msg, size_t msg_len)
    double sc_supervisor_push_at_wall(const sc_supervisor_gains *g, const sc_control_wall *w)
    double sc_supervisor_approach_speed(const sc_supervisor_gains *g, double varphi)
    void sc_supervisor_output(const sc_supervisor_params *p, const sc_supervisor_state *s, double t,
                              const sc_control_input *inp, sc_control_output *out, sc_supervisor_state *next)
    void sc_supervisor_references(const sc_supervisor_params *p, const sc_supervisor_state *s, double t,
                                  const double *q_d, const double *q_dot_d, double lambda_d, double *q_ref,
                                  double *q_dot_ref, double *lambda_ref)

cdef extern from "sc_reference.h" nogil:
    ctypedef struct sc_profile:
        int kind
        double value, amplitude, t0, duration, period, phase
    ctypedef struct sc_reference_params:
        sc_profile q[6]
        sc_profile lam
    int sc_profile_check(const sc_profile *p, char *msg, size_t msg_len)
    void sc_profile_eval(const sc_profile *p, double t, double *value, double *rate)
    void sc_reference_eval(const sc_reference_params *p, double t, double *q_d, double *q_dot_d,
                           double *lambda_d)
    void sc_quintic_step(double s, double *b, double *db)

cdef enum:
    MSG = 512     # message buffer (bytes)

SLIDING_PD, PD_LAW, APPROACH_PUSH = 0, 1, 2

# the records of core/control.py and core/supervisor.py (registered by them: they import this module)
cdef object _State = None, _Output = None, _SupState = None
cdef object _new = tuple.__new__


def register_records(state=None, output=None, supervisor_state=None):
    """The named tuples ``output`` returns (core/control.py and core/supervisor.py register theirs)."""
    global _State, _Output, _SupState
    for cls, n in ((state, 7), (output, 4), (supervisor_state, 10)):
        if cls is not None and not (isinstance(cls, type) and issubclass(cls, tuple)
                                    and len(getattr(cls, "_fields", ())) == n and "__dict__" not in dir(cls)):
            raise TypeError(f"a record must be a named tuple of {n} fields, got {cls!r}")
    if state is not None:
        _State = state
    if output is not None:
        _Output = output
    if supervisor_state is not None:
        _SupState = supervisor_state


# -- conversions -----------------------------------------------------------------------------------
cdef inline tuple _tup6(const double *x):
    return (x[0], x[1], x[2], x[3], x[4], x[5])


cdef tuple _fields(object rec, Py_ssize_t n, str what):
    """A record (named tuple) as a tuple of its n fields."""
    if not isinstance(rec, tuple) or PyTuple_GET_SIZE(rec) != n:
        raise TypeError(f"expected a {what} ({n} fields), got {type(rec).__name__}")
    return <tuple>rec


cdef int _load_state(object st, sc_control_state *s) except -1:
    cdef tuple f = _fields(st, 7, "ControllerState")   # k, t0, t_prev, S_p0, S_F, I_p, I_F
    s.k = f[0]
    s.t0 = f[1]
    s.t_prev = f[2]
    _load(f[3], s.S_p0, 6, "S_p0")
    s.S_F = f[4]
    _load(f[5], s.I_p, 6, "I_p")
    s.I_F = f[6]
    return 0


cdef inline void _put(object rec, Py_ssize_t i, object x):
    Py_INCREF(x)                        # PyTuple_SET_ITEM steals the reference
    PyTuple_SET_ITEM(rec, i, x)


cdef object _state_record(const sc_control_state *s):
    cdef object r = PyType_GenericAlloc(<type>_State, 7)
    _put(r, 0, s.k)
    _put(r, 1, s.t0)
    _put(r, 2, s.t_prev)
    _put(r, 3, _tup6(s.S_p0))
    _put(r, 4, s.S_F)
    _put(r, 5, _tup6(s.I_p))
    _put(r, 6, s.I_F)
    return r


cdef int _load_sup_state(object st, sc_supervisor_state *s) except -1:
    # mode, k, count, t_s, q_s, lam_s, u_off, q_hold, switches, inner
    cdef tuple f = _fields(st, 10, "SupervisorState")
    s.mode = f[0]
    s.k = f[1]
    s.count = f[2]
    s.t_s = f[3]
    _load(f[4], s.q_s, 6, "q_s")
    s.lam_s = f[5]
    _load(f[6], s.u_off, 6, "u_off")
    _load(f[7], s.q_hold, 6, "q_hold")
    s.switches = f[8]
    _load_state(f[9], &s.inner)
    return 0


cdef object _sup_state_record(const sc_supervisor_state *s):
    return _new(_SupState, (s.mode, s.k, s.count, s.t_s, _tup6(s.q_s), s.lam_s, _tup6(s.u_off), _tup6(s.q_hold),
                            s.switches, _state_record(&s.inner)))


cdef object _output_record(const sc_control_output *o):
    cdef object r = PyType_GenericAlloc(<type>_Output, 4)
    _put(r, 0, _tup6(o.u))
    _put(r, 1, _tup6(o.u_q))
    _put(r, 2, _tup6(o.S_qp))
    _put(r, 3, o.S_qF)
    return r


cdef int _wall(object wall, sc_control_wall *w) except -1:
    _load(tuple(wall.n), w.n, 3, "n")
    w.d = wall.d
    _load(tuple(wall.r_c), w.r_c, 3, "r_c")
    return 0


cdef int _sliding_gains(object g, sc_sliding_pd_gains *c) except -1:
    _load(tuple(g.M_hat), c.M_hat, 6, "M_hat")
    c.alpha, c.beta, c.gamma1, c.gamma2 = g.alpha, g.beta, g.gamma1, g.gamma2
    c.k_d, c.sigma, c.eta, c.mu = g.k_d, g.sigma, g.eta, g.mu
    return 0


cdef int _pd_gains(object g, sc_pd_gains *c) except -1:
    _load(tuple(g.M_hat), c.M_hat, 6, "M_hat")
    c.k_p, c.k_d, c.sigma, c.alpha = g.k_p, g.k_d, g.sigma, g.alpha
    return 0


cdef int _supervisor_gains(object g, sc_supervisor_gains *c) except -1:
    _sliding_gains(g, &c.sliding)
    c.k_p_app, c.k_d_app, c.v_far, c.v_contact = g.k_p_app, g.k_d_app, g.v_far, g.v_contact
    c.d_slow, c.lam_on, c.lam_off, c.standoff = g.d_slow, g.lam_on, g.lam_off, g.standoff
    c.settle_tol, c.t_blend, c.t_force, c.tau_bumpless = g.settle_tol, g.t_blend, g.t_force, g.tau_bumpless
    c.n_on, c.n_off = g.n_on, g.n_off
    return 0


cdef inline object _message(int rc, char *msg):
    return None if rc == SC_CONTROL_OK else (<bytes>msg).decode("utf-8", "replace")


# -- gain checks -----------------------------------------------------------------------------------
def check_sliding_pd(gains):
    """The sliding PD's range checks (sc_sliding_pd_check) on an object with its gain attributes: the
    message naming the first bad gain, or None."""
    cdef sc_sliding_pd_gains g
    cdef char msg[MSG]
    _sliding_gains(gains, &g)
    return _message(sc_sliding_pd_check(&g, msg, MSG), msg)


def check_pd(gains):
    """The PD's range checks (sc_pd_check): the message, or None."""
    cdef sc_pd_gains g
    cdef char msg[MSG]
    _pd_gains(gains, &g)
    return _message(sc_pd_check(&g, msg, MSG), msg)


def check_supervisor(gains):
    """The supervisor's gain checks without the wall (sc_supervisor_check): the message, or None."""
    cdef sc_supervisor_gains g
    cdef char msg[MSG]
    _supervisor_gains(gains, &g)
    return _message(sc_supervisor_check(&g, msg, MSG), msg)


def force_loop_bound(gains, wall, M, q, int algorithm):
    """sc_force_loop_bound of the sliding PD with these gains (SlidingPDGains, or the ApproachPushGains that
    extend them) at the wall, for the inertia M (36, row-major) at pose q: (G, h_max, h_no_ringing)."""
    cdef sc_sliding_pd_gains g
    cdef sc_sliding_pd_params p
    cdef sc_control_wall w
    cdef sc_force_bound b
    cdef double m[36]
    cdef double qq[6]
    cdef char msg[MSG]
    _sliding_gains(gains, &g)
    _wall(wall, &w)
    _load(M, m, 36, "M")
    _load(q, qq, 6, "q")
    if sc_sliding_pd_setup(&p, &g, &w, msg, MSG) != SC_CONTROL_OK \
            or sc_force_loop_bound(&p, m, qq, algorithm, &b, msg, MSG) != SC_CONTROL_OK:
        raise LawError(_message(SC_CONTROL_EINVAL, msg))
    return b.G, b.h_max, b.h_no_ringing


def sampled_force_loop(double G, double h, int n_c, double lag, int n_s, int sensor_delay, int extra_delay):
    """sc_sampled_force_loop: (rho, gain_margin); ValueError with the kernel's message."""
    cdef sc_sampled_loop l
    cdef char msg[MSG]
    if sc_sampled_force_loop(G, h, n_c, lag, n_s, sensor_delay, extra_delay, &l, msg, MSG) != SC_CONTROL_OK:
        raise ValueError(_message(SC_CONTROL_EINVAL, msg))
    return l.rho, l.gain_margin


def sampled_loop_describe(double G, double h, double lag, int n_c, int n_s, int sensor_delay, int extra_delay,
                          double rho, double gain_margin):
    """sc_sampled_loop_describe: the loop and its verdict in words."""
    cdef sc_sampled_loop l
    cdef char msg[MSG]
    l.G, l.h, l.lag, l.n_c, l.n_s = G, h, lag, n_c, n_s
    l.sensor_delay, l.extra_delay, l.rho, l.gain_margin = sensor_delay, extra_delay, rho, gain_margin
    sc_sampled_loop_describe(&l, msg, MSG)
    return (<bytes>msg).decode("utf-8", "replace")


cdef class ForceCheck:
    """The controller FMUs' force-loop check (sc_force_check): from the bound (G, h_max, h_no_ringing,
    algorithm) and the expected_* parameters (h0, lag, T_s, d); ``step(h, what)``: the warning, or None."""
    cdef sc_force_check c

    def __init__(self, double G, double h_max, double h_no_ringing, int algorithm, double h0, double lag,
                 double T_s, double d):
        cdef sc_force_bound b
        cdef char msg[MSG]
        b.G, b.h_max, b.h_no_ringing, b.algorithm = G, h_max, h_no_ringing, algorithm
        if sc_force_check_init(&self.c, &b, h0, lag, T_s, d, msg, MSG) != SC_CONTROL_OK:
            raise LawError(_message(SC_CONTROL_EINVAL, msg))

    def step(self, double h, str what):
        cdef char msg[MSG]
        cdef bytes w = what.encode()
        if sc_force_check_step(&self.c, h, w, msg, MSG):
            return (<bytes>msg).decode("utf-8", "replace")
        return None


def push_at_wall(gains, wall):
    """The approach law's steady push on the wall (N), sc_supervisor_push_at_wall."""
    cdef sc_supervisor_gains g
    cdef sc_control_wall w
    _supervisor_gains(gains, &g)
    _wall(wall, &w)
    return sc_supervisor_push_at_wall(&g, &w)


def approach_speed(gains, double varphi):
    """The supervisor's v_cmd(varphi) (m/s), sc_supervisor_approach_speed, from ApproachPushGains."""
    cdef sc_supervisor_gains g
    _supervisor_gains(gains, &g)
    return sc_supervisor_approach_speed(&g, varphi)


def sgn(double x):
    """sgn(x) of the sign integrals: 1, -1 or 0."""
    return sc_sgn(x)


def quintic_step(double s):
    """(b, db/ds) of the quintic smooth step 10 s^3 - 15 s^4 + 6 s^5 on [0, 1] (sc_quintic_step)."""
    cdef double b, db
    sc_quintic_step(s, &b, &db)
    return b, db


# -- the laws --------------------------------------------------------------------------------------
class LawError(ValueError):
    """A law's parameters were refused by the C setup (the message names the parameter)."""


cdef class Law:
    """One control law's C parameters. ``kind``: SLIDING_PD, PD_LAW or APPROACH_PUSH."""

    cdef readonly int kind
    cdef readonly object gains, wall
    cdef sc_sliding_pd_params sp
    cdef sc_pd_params pp
    cdef sc_supervisor_params sv

    def __reduce__(self):
        return (_make_law, (self.kind, self.gains, self.wall))

    def output(self, state, double t, meas, q_d, qd_d, double lam_d):
        """One sample at t: (ControlOutput, the state after committing it); meas = (q, v, lambda)."""
        cdef sc_control_input inp
        cdef sc_control_output out
        cdef sc_control_state s, nxt
        cdef sc_supervisor_state ss, snx
        cdef tuple m = tuple(meas)
        if len(m) == 4 and m[3] is None:
            m = m[:3]
        m = _fields(m, 4 if len(m) == 4 else 3, "Measurement")
        _load(m[0], inp.q, 6, "q")
        _load(m[1], inp.v, 6, "v")
        inp._lambda = m[2]
        if len(m) == 4:     # the plant's contact normal (a curved surface)
            _load(m[3], inp.n_c, 3, "n")
        else:
            inp.n_c[0] = inp.n_c[1] = inp.n_c[2] = 0.0
        _load(q_d, inp.q_d, 6, "q_d")
        _load(qd_d, inp.q_dot_d, 6, "q_dot_d")
        inp.lambda_d = lam_d
        if self.kind == APPROACH_PUSH:
            _load_sup_state(state, &ss)
            sc_supervisor_output(&self.sv, &ss, t, &inp, &out, &snx)
            return _output_record(&out), _sup_state_record(&snx)
        _load_state(state, &s)
        if self.kind == SLIDING_PD:
            sc_sliding_pd_output(&self.sp, &s, t, &inp, &out, &nxt)
        else:
            sc_pd_output(&self.pp, &s, t, &inp, &out, &nxt)
        return _output_record(&out), _state_record(&nxt)

    def references(self, state, double t, q_d, qd_d, double lam_d):
        """The supervisor's (q_ref, q_dot_ref, lambda_ref) of (B1) in PUSH (sc_supervisor_references)."""
        cdef sc_supervisor_state ss
        cdef double a[6], b[6], r[6], rd[6], lr
        if self.kind != APPROACH_PUSH:
            raise TypeError("references() is the supervisor's")
        _load_sup_state(state, &ss)
        _load(q_d, a, 6, "q_d")
        _load(qd_d, b, 6, "q_dot_d")
        sc_supervisor_references(&self.sv, &ss, t, a, b, lam_d, r, rd, &lr)
        return _tup6(r), _tup6(rd), lr


def _make_law(int kind, gains, wall):
    cdef Law law = Law.__new__(Law)
    cdef sc_control_wall w
    cdef sc_sliding_pd_gains g
    cdef sc_pd_gains gp
    cdef sc_supervisor_gains gs
    cdef char msg[MSG]
    cdef int rc
    law.kind, law.gains, law.wall = kind, gains, wall
    memset(&w, 0, sizeof(w))
    if wall is not None:
        _wall(wall, &w)
    if kind == SLIDING_PD:
        _sliding_gains(gains, &g)
        rc = sc_sliding_pd_setup(&law.sp, &g, &w, msg, MSG)
    elif kind == PD_LAW:
        _pd_gains(gains, &gp)
        rc = sc_pd_setup(&law.pp, &gp, &w, msg, MSG)
    elif kind == APPROACH_PUSH:
        _supervisor_gains(gains, &gs)
        rc = sc_supervisor_setup(&law.sv, &gs, &w, msg, MSG)
    else:
        raise ValueError(f"unknown law kind {kind!r}")
    if rc != SC_CONTROL_OK:
        raise LawError(_message(rc, msg))
    return law


def sliding_pd(gains, wall):
    """The sliding PD's parameters (sc_sliding_pd_setup) from SlidingPDGains and a Wall."""
    return _make_law(SLIDING_PD, gains, wall)


def pd(gains, wall=None):
    """The PD's parameters (sc_pd_setup) from PDGains (the wall is not used by the law)."""
    return _make_law(PD_LAW, gains, wall)


def approach_push(gains, wall):
    """The supervisor's parameters (sc_supervisor_setup) from ApproachPushGains and a Wall."""
    return _make_law(APPROACH_PUSH, gains, wall)


# -- the controller FMUs' sample on the value list -------------------------------------------------
cdef class Sampler:
    """A law's sample on an FMU's value list: ``compute(vals, t)`` reads the inputs (q, v, lambda, q_d,
    q_dot_d, lambda_d at the given positions), writes u, S_qp, S_qF (13 consecutive positions from i_out)
    and the supervisor's mode (at i_mode, if >= 0), and keeps the next state; ``commit()`` makes it the
    state (doStep). The state lives here, in C; ``state()`` / ``set_state()`` exchange it as a record."""

    cdef Law law
    cdef Py_ssize_t iq[6]
    cdef Py_ssize_t iv[6]
    cdef Py_ssize_t iqd[6]
    cdef Py_ssize_t iqdd[6]
    cdef Py_ssize_t ilam, ilamd, i_out, i_mode
    cdef Py_ssize_t in_[3]
    cdef sc_control_state s, nxt
    cdef sc_supervisor_state ss, snx
    cdef readonly bint pending
    cdef readonly double t_pending

    def __init__(self, Law law, iq, iv, Py_ssize_t ilam, iqd, iqdd, Py_ssize_t ilamd, Py_ssize_t i_out,
                 Py_ssize_t i_mode=-1, i_n=None):
        cdef Py_ssize_t i
        self.law = law
        for i in range(3):   # the contact normal's inputs n.x, n.y, n.z (-1: the FMU has none)
            self.in_[i] = -1 if i_n is None else i_n[i]
        for i in range(6):
            self.iq[i], self.iv[i], self.iqd[i], self.iqdd[i] = iq[i], iv[i], iqd[i], iqdd[i]
        self.ilam, self.ilamd, self.i_out, self.i_mode = ilam, ilamd, i_out, i_mode
        sc_control_state_init(&self.s)
        sc_supervisor_state_init(&self.ss)
        self.pending = False

    def compute(self, list vals, double t):
        """The sample at t from the committed state: the outputs into vals; the next state kept."""
        cdef sc_control_input inp
        cdef sc_control_output out
        cdef Py_ssize_t i, o = self.i_out
        for i in range(6):
            inp.q[i] = vals[self.iq[i]]
            inp.v[i] = vals[self.iv[i]]
            inp.q_d[i] = vals[self.iqd[i]]
            inp.q_dot_d[i] = vals[self.iqdd[i]]
        inp._lambda = vals[self.ilam]
        inp.lambda_d = vals[self.ilamd]
        for i in range(3):
            inp.n_c[i] = vals[self.in_[i]] if self.in_[i] >= 0 else 0.0
        if self.law.kind == SLIDING_PD:
            sc_sliding_pd_output(&self.law.sp, &self.s, t, &inp, &out, &self.nxt)
        elif self.law.kind == PD_LAW:
            sc_pd_output(&self.law.pp, &self.s, t, &inp, &out, &self.nxt)
        else:
            sc_supervisor_output(&self.law.sv, &self.ss, t, &inp, &out, &self.snx)
            if self.i_mode >= 0:
                vals[self.i_mode] = <double>self.snx.mode
        for i in range(6):
            vals[o + i] = out.u[i]
            vals[o + 6 + i] = out.S_qp[i]
        vals[o + 12] = out.S_qF
        self.t_pending = t
        self.pending = True

    def commit(self):
        """Make the computed sample's next state the state (at doStep)."""
        if self.law.kind == APPROACH_PUSH:
            self.ss = self.snx
        else:
            self.s = self.nxt
        self.pending = False

    def forget(self):
        """Drop the computed sample (the state was set)."""
        self.pending = False

    def state(self):
        """The committed state as a record (ControllerState, or SupervisorState for the supervisor)."""
        if self.law.kind == APPROACH_PUSH:
            return _sup_state_record(&self.ss)
        return _state_record(&self.s)

    def set_state(self, st):
        """Set the committed state from a record; the computed sample is dropped."""
        if self.law.kind == APPROACH_PUSH:
            _load_sup_state(st, &self.ss)
        else:
            _load_state(st, &self.s)
        self.pending = False


# -- the reference generator ------------------------------------------------------------------------
cdef int _profile(object prof, int kind, sc_profile *p) except -1:
    p.kind = kind
    p.value, p.amplitude, p.t0 = prof.value, prof.amplitude, prof.t0
    p.duration, p.period, p.phase = prof.duration, prof.period, prof.phase
    return 0


def check_profile(int kind, prof):
    """sc_profile_check of a Profile (kind: its integer code): the message, or None."""
    cdef sc_profile p
    cdef char msg[MSG]
    _profile(prof, kind, &p)
    return None if sc_profile_check(&p, msg, MSG) == 0 else (<bytes>msg).decode("utf-8", "replace")


cdef class ProfileKernel:
    """One profile's C parameters (sc_profile); ``evaluate(t)`` -> (value, rate)."""

    cdef sc_profile p
    cdef readonly object source
    cdef readonly int kind

    def __init__(self, int kind, prof):
        _profile(prof, kind, &self.p)
        self.source, self.kind = prof, kind

    def __reduce__(self):
        return (ProfileKernel, (self.kind, self.source))

    def evaluate(self, double t):
        cdef double v, r
        sc_profile_eval(&self.p, t, &v, &r)
        return v, r


cdef class ReferenceKernel:
    """The reference generator's C parameters (sc_reference_params); ``evaluate(t)`` -> (q_d, q_dot_d,
    lambda_d)."""

    cdef sc_reference_params p
    cdef readonly tuple source

    def __init__(self, kinds, profiles):
        cdef Py_ssize_t i
        if len(kinds) != 7 or len(profiles) != 7:
            raise ValueError("a reference has 7 profiles (q_d: 6, lambda_d: 1)")
        for i in range(6):
            _profile(profiles[i], kinds[i], &self.p.q[i])
        _profile(profiles[6], kinds[6], &self.p.lam)
        self.source = (tuple(kinds), tuple(profiles))

    def __reduce__(self):
        return (ReferenceKernel, self.source)

    def evaluate(self, double t):
        cdef double q[6], qd[6], lam
        sc_reference_eval(&self.p, t, q, qd, &lam)
        return _tup6(q), _tup6(qd), lam
