"""Control laws: the model-free second-order sliding "sliding PD" (paper Sec. 3) and the PD of Sec. 4.

Both are pure objects: ``law.output(state, t, meas, ref) -> (ControlOutput, next_state)``; all memory
lives in the explicit :class:`ControllerState` (no globals, nothing hidden). The controller knows the
wall geometry (n, d, r_c) through :class:`~subcontact.core.contact.Wall`, as the paper's controller
knows varphi(q).

Measured at each sample t_k: q (m, rad), v (body-frame velocity, m/s, rad/s), lambda (N).
References: q_d, q_dot_d, lambda_d.

Discrete-time form (sample k at t_k, Delta_k = t_k - t_{k-1}; every integral is a right-rectangle sum,
int_{t0}^{t_k} f dt ~ sum_{j=1..k} Delta_j f_j, so it is zero at t0 as the paper requires):

    q~   = q - q_d,   q_dot = J_v(q)^{-1} v,   q~dot = q_dot - q_dot_d
    S_p  = q~dot + sigma q~                                   (24)
    S_dp = S_p(t0) exp(-alpha (t_k - t0))                     (25)
    S_qp = S_p - S_dp                                          (26)   S_qp(t0) = 0
    S_F  = S_F,k-1 + Delta_k (lambda_k - lambda_d,k)           (27)   S_F(t0) = 0
    S_dF = S_F(t0) exp(-eta (t_k - t0)) = 0                    (28)
    S_qF = S_F - S_dF                                          (29)
    I_p  = I_p,k-1 + Delta_k sgn(S_qp),  I_F = I_F,k-1 + Delta_k sgn(S_qF)
    S_vp = S_qp + gamma1 I_p,   S_vF = S_qF + gamma2 I_F       (32), (33)
    J    = J_varphi / ||J_varphi||,  Q = I - J^T J              (20)
    u_q  = -K_d (Q S_vp - beta J^T S_vF) + J^T (-lambda_d + S_F)
           + gamma2 J^T (tanh(mu S_qF) + eta I_F)              (34)
    u    = J_v(q)^{-T} u_q                                     (35)

The output u_k is held by the plant over [t_k, t_k+1). The PD (Sec. 4) is
u_q = -K_p q~ - K_d q~dot, u = J_v^{-T} u_q; it reports the same S_qp and S_qF as diagnostics
(computed with the same sigma, alpha), which shows that it never drives S_qF to zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from .contact import J_varphi_normalized_cs, Wall
from .kinematics import euler_rate_matrix_cs, map_u_q_rt, map_u_q_to_u, pose_maps, q_dot_rt, rotation_cs, trig_cs
from .errors import SubcontactError

try:
    import cython
except ImportError:  # pure Python without Cython installed
    from . import _cython_pure as cython

if cython.compiled:  # the C library's functions: the same libm calls as Python's math module
    from cython.cimports.libc.math import exp, tanh
else:
    from math import exp, tanh

__all__ = [
    "SlidingPDGains",
    "PDGains",
    "ControllerState",
    "ControlOutput",
    "Measurement",
    "SlidingPD",
    "PD",
    "GainError",
]


class GainError(SubcontactError, ValueError):
    """Invalid controller gain (the message names it)."""


def _check_gains(obj, names_positive, names_nonneg):
    for name in names_positive + names_nonneg:
        val = getattr(obj, name)
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
            raise GainError(f"gain '{name}' must be a finite number, got {val!r}")
    for name in names_positive:
        if not getattr(obj, name) > 0.0:
            raise GainError(f"gain '{name}' must be > 0, got {getattr(obj, name)}")
    for name in names_nonneg:
        if getattr(obj, name) < 0.0:
            raise GainError(f"gain '{name}' must be >= 0, got {getattr(obj, name)}")
    if len(obj.M_hat) != 6:
        raise GainError(f"'M_hat' must have 6 entries, got {len(obj.M_hat)}")
    for i, m in enumerate(obj.M_hat):
        if isinstance(m, bool) or not isinstance(m, (int, float)) or not math.isfinite(m) or not m > 0.0:
            raise GainError(f"'M_hat[{i + 1}]' must be a finite number > 0 (kg or kg m^2), got {m!r}")


@dataclass(frozen=True)
class SlidingPDGains:
    """Sliding-PD parameters; defaults are the paper's table (Sec. 4). K_d = k_d * diag(M_hat).

    M_hat is the diagonal of the vehicle-frame inertia M_v (kg, kg m^2): the only model knowledge
    the controller uses, as a gain scaling.
    """

    M_hat: tuple[float, ...]
    alpha: float = 4.0
    beta: float = 0.025
    gamma1: float = 0.0025
    gamma2: float = 1e-3
    k_d: float = 200.0
    sigma: float = 5.0
    eta: float = 1000.0
    mu: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "M_hat", tuple(self.M_hat))
        _check_gains(self, ["alpha", "sigma", "eta", "mu"], ["beta", "gamma1", "gamma2", "k_d"])

    @property
    def K_d(self) -> tuple[float, ...]:
        return tuple(self.k_d * m for m in self.M_hat)


@dataclass(frozen=True)
class PDGains:
    """PD of Sec. 4: K_p = k_p diag(M_hat), K_d = k_d diag(M_hat); sigma, alpha only for diagnostics."""

    M_hat: tuple[float, ...]
    k_p: float = 100.0
    k_d: float = 20.0
    sigma: float = 5.0
    alpha: float = 4.0

    def __post_init__(self):
        object.__setattr__(self, "M_hat", tuple(self.M_hat))
        _check_gains(self, ["sigma", "alpha"], ["k_p", "k_d"])

    @property
    def K_p(self) -> tuple[float, ...]:
        return tuple(self.k_p * m for m in self.M_hat)

    @property
    def K_d(self) -> tuple[float, ...]:
        return tuple(self.k_d * m for m in self.M_hat)


class ControllerState(NamedTuple):
    """Everything a controller remembers between samples (JSON-safe numbers only; immutable).

    The three per-sample records (ControllerState, Measurement, ControlOutput) are named tuples: one is
    built per sample, and a named tuple costs a fifth of a frozen dataclass to construct.
    """

    k: int = 0                                   # number of committed samples
    t0: float = 0.0                              # time of the first sample
    t_prev: float = 0.0                          # time of the last committed sample
    S_p0: tuple[float, ...] = (0.0,) * 6         # S_p(t0), eq. (25)
    S_F: float = 0.0                             # int lambda~ dt, eq. (27)
    I_p: tuple[float, ...] = (0.0,) * 6          # int sgn(S_qp) dt
    I_F: float = 0.0                             # int sgn(S_qF) dt

    def to_dict(self) -> dict:
        return {"k": self.k, "t0": self.t0, "t_prev": self.t_prev, "S_p0": list(self.S_p0),
                "S_F": self.S_F, "I_p": list(self.I_p), "I_F": self.I_F}

    @classmethod
    def from_dict(cls, d: dict) -> "ControllerState":
        return cls(k=int(d["k"]), t0=float(d["t0"]), t_prev=float(d["t_prev"]),
                   S_p0=tuple(float(x) for x in d["S_p0"]), S_F=float(d["S_F"]),
                   I_p=tuple(float(x) for x in d["I_p"]), I_F=float(d["I_F"]))


class Measurement(NamedTuple):
    q: tuple[float, ...]
    v: tuple[float, ...]
    lam: float


class ControlOutput(NamedTuple):
    u: tuple[float, ...]        # body-frame thrust wrench (N, N m)
    u_q: tuple[float, ...]      # generalized force, eq. (34)
    S_qp: tuple[float, ...]     # eq. (26)
    S_qF: float                 # eq. (29)


#: a named tuple from a tuple of all its fields in order: tuple.__new__ is the C constructor that the
#: named tuple's own __new__ and _make call from a Python frame (per sample, that frame is the cost)
new_record = tuple.__new__


def _sgn(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def _errors(state: ControllerState, t: float, q, v, q_d, qd_d, alpha: float, sigma: float, RT=None):
    """(q~, q~dot, S_p0, S_qp) at sample time t (eqs. (24)-(26)); RT = pose_maps(q) if known."""
    if RT is None:
        RT = pose_maps(q[3], q[4], q[5])
    first = state.k == 0
    r = _errors_cs(q, v, q_d, qd_d, RT[0], RT[1], state.S_p0, first,
                   1.0 if first else exp(-alpha * (t - state.t0)), sigma)
    return r[0:6], r[6:12], r[12:18], r[18:24]


def _errors_cs(q, v, q_d, qd_d, R, T, S_p0, first: bool, decay: float, sigma: float):
    """Eqs. (24)-(26) on plain numbers: (q~, q~dot, S_p(t0), S_qp), 6 numbers each.

    S_p0: the stored S_p(t0); at the first sample (first, decay = 1) it is this sample's S_p, so S_qp = 0.
    decay = exp(-alpha (t - t0)).
    """
    # typed locals: C doubles when the module is compiled (docs/performance.md), plain floats otherwise
    q0: float; q1: float; q2: float; q3: float; q4: float; q5: float
    r0: float; r1: float; r2: float; r3: float; r4: float; r5: float
    e0: float; e1: float; e2: float; e3: float; e4: float; e5: float
    f0: float; f1: float; f2: float; f3: float; f4: float; f5: float
    p0: float; p1: float; p2: float; p3: float; p4: float; p5: float
    q0, q1, q2, q3, q4, q5 = q
    r0, r1, r2, r3, r4, r5 = q_d
    e0, e1, e2, e3, e4, e5 = q0 - r0, q1 - r1, q2 - r2, q3 - r3, q4 - r4, q5 - r5     # q~
    q0, q1, q2, q3, q4, q5 = q_dot_rt(R, T, v)
    r0, r1, r2, r3, r4, r5 = qd_d
    f0, f1, f2, f3, f4, f5 = q0 - r0, q1 - r1, q2 - r2, q3 - r3, q4 - r4, q5 - r5     # q~dot
    p0, p1, p2, p3, p4, p5 = (f0 + sigma * e0, f1 + sigma * e1, f2 + sigma * e2, f3 + sigma * e3,
                              f4 + sigma * e4, f5 + sigma * e5)                     # S_p (24)
    if first:
        r0, r1, r2, r3, r4, r5 = p0, p1, p2, p3, p4, p5
    else:
        r0, r1, r2, r3, r4, r5 = S_p0
    return (e0, e1, e2, e3, e4, e5, f0, f1, f2, f3, f4, f5, r0, r1, r2, r3, r4, r5,
            p0 - decay * r0, p1 - decay * r1, p2 - decay * r2, p3 - decay * r3, p4 - decay * r4,
            p5 - decay * r5)                                                        # S_qp (25), (26)


def _force_integral(state: ControllerState, t: float, lam: float, lam_d: float) -> tuple[float, float]:
    """(S_F, Delta) at sample t: right-rectangle sum of lambda~ (eq. (27)); S_F(t0) = 0."""
    return _force_integral_cs(state.k, state.t_prev, state.S_F, t, lam, lam_d)


def _force_integral_cs(k, t_prev: float, S_F: float, t: float, lam: float, lam_d: float):
    """_force_integral on the state's fields k, t_prev, S_F."""
    dt: float
    if k == 0:
        return 0.0, 0.0
    dt = t - t_prev
    return S_F + dt * (lam - lam_d), dt


class SlidingPD:
    """Model-free second-order sliding-mode force/posture controller, paper eqs. (20)-(35)."""

    name = "sliding_pd"

    def __init__(self, gains: SlidingPDGains, wall: Wall):
        self.gains = gains
        self.wall = wall
        g = gains
        self._K = (wall.n, wall.d, wall.r_c, g.K_d, g.sigma, g.gamma1, g.gamma2, g.beta, g.mu, g.eta)

    @staticmethod
    def initial_state() -> ControllerState:
        return ControllerState()

    def output(self, state: ControllerState, t: float, meas: Measurement, q_d, qd_d, lam_d: float):
        """Control at sample t: returns (ControlOutput, state after committing this sample)."""
        r = _sliding_pd_flat(self._K, self.gains.alpha, state.k, state.t0, state.t_prev, state.S_p0, state.S_F,
                             state.I_p, state.I_F, t, meas.q, meas.v, meas.lam, q_d, qd_d, lam_d)   # output_flat
        return new_record(ControlOutput, (r[0:6], r[13:19], r[6:12], r[12])), _next_state(state, t, r)

    def output_flat(self, state: ControllerState, t: float, q, v, lam: float, q_d, qd_d, lam_d: float):
        """:meth:`output` as 33 plain numbers (the FMU's hot path: no records): u (6), S_qp (6), S_qF, u_q (6),
        then what :meth:`next_state` keeps: S_p(t0) (6), I_p (6), I_F, t0."""
        return _sliding_pd_flat(self._K, self.gains.alpha, state.k, state.t0, state.t_prev, state.S_p0,
                                state.S_F, state.I_p, state.I_F, t, q, v, lam, q_d, qd_d, lam_d)

    @staticmethod
    def next_state(state: ControllerState, t: float, r) -> ControllerState:
        """The state after committing the sample at t whose :meth:`output_flat` is r."""
        return _next_state(state, t, r)


def _next_state(state, t: float, r):
    """SlidingPD.next_state (r: the 33 numbers of _sliding_pd_flat)."""
    return new_record(ControllerState, (state.k + 1, r[32], t, (r[19], r[20], r[21], r[22], r[23], r[24]), r[12],
                                        (r[25], r[26], r[27], r[28], r[29], r[30]), r[31]))


def _sliding_pd_flat(K, alpha: float, k, t0: float, t_prev: float, S_p0, S_F0: float, I_p, I_F: float,
                     t: float, q, v, lam: float, q_d, qd_d, lam_d: float):
    """SlidingPD.output_flat on plain numbers (the state's fields k, t0, t_prev, S_p0, S_F0 = S_F, I_p, I_F):
    the force integral (27), the decay of (25), one sample (_sliding_pd_sample), reordered."""
    S_F: float; dt: float; decay: float
    first = k == 0
    S_F, dt = _force_integral_cs(k, t_prev, S_F0, t, lam, lam_d)
    decay = 1.0 if first else exp(-alpha * (t - t0))
    r = _sliding_pd_sample(K, q, v, q_d, qd_d, lam_d, S_p0, first, decay, I_p, I_F, S_F, dt)
    # r = (u, u_q, S_qp, S_p(t0), I_p, I_F)
    return (r[0], r[1], r[2], r[3], r[4], r[5], r[12], r[13], r[14], r[15], r[16], r[17], S_F,
            r[6], r[7], r[8], r[9], r[10], r[11], r[18], r[19], r[20], r[21], r[22], r[23],
            r[24], r[25], r[26], r[27], r[28], r[29], r[30], t if first else t0)


def _sliding_pd_sample(K, q, v, q_d, qd_d, lam_d: float, S_p0, first: bool, decay: float, I_p, I_F: float,
                       S_F: float, dt: float):
    """One sample of the sliding PD on plain numbers, eqs. (20)-(35): (u, u_q, S_qp, S_p(t0), I_p) (6
    numbers each) and I_F. K = (n, d, r_c, K_d, sigma, gamma1, gamma2, beta, mu, eta), SlidingPD._K."""
    cph: float; sph: float; cth: float; sth: float; cps: float; sps: float; tth: float
    d: float; sigma: float; gamma1: float; gamma2: float; beta: float; mu: float; eta: float
    n, d, r_c, Kd, sigma, gamma1, gamma2, beta, mu, eta = K
    cph, sph, cth, sth, cps, sps, tth = trig_cs(q[3], q[4], q[5])
    R = rotation_cs(cph, sph, cth, sth, cps, sps)          # R and T at q, shared by (2), (8) and (35)
    T = euler_rate_matrix_cs(cph, sph, cth, tth)
    e = _errors_cs(q, v, q_d, qd_d, R, T, S_p0, first, decay, sigma)
    s = _sliding_pd_cs((e[18], e[19], e[20], e[21], e[22], e[23]), I_p, I_F, S_F, dt, lam_d,
                       J_varphi_normalized_cs(n, d, r_c, R, T), Kd, gamma1, gamma2, beta, mu, eta, R, T)
    return (s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10], s[11],
            e[18], e[19], e[20], e[21], e[22], e[23], e[12], e[13], e[14], e[15], e[16], e[17],
            s[12], s[13], s[14], s[15], s[16], s[17], s[18])


def _sliding_pd_cs(S_qp, I_p0, I_F0: float, S_F: float, dt: float, lam_d: float, J, Kd, gamma1: float,
                   gamma2: float, beta: float, mu: float, eta: float, R, T):
    """The sliding PD's arithmetic on plain numbers, eqs. (29)-(35): (u (6), u_q (6), I_p (6), I_F).

    S_qF = S_F (S_dF = S_F(t0) exp(-eta (t - t0)) = 0 since S_F(t0) = 0, eqs. (28)-(29));
    I_p = I_p0 + dt sgn(S_qp), I_F = I_F0 + dt sgn(S_qF); S_vp = S_qp + gamma1 I_p (32),
    S_vF = S_qF + gamma2 I_F (33); s = Q S_vp - beta J^T S_vF with Q = I - J^T J (20), (31);
    u_q = -K_d s + J^T (-lambda_d + S_F + gamma2 (tanh(mu S_qF) + eta I_F)) (34); u = J_v^{-T} u_q (35).
    """
    s0: float; s1: float; s2: float; s3: float; s4: float; s5: float
    i0: float; i1: float; i2: float; i3: float; i4: float; i5: float
    j0: float; j1: float; j2: float; j3: float; j4: float; j5: float
    k0: float; k1: float; k2: float; k3: float; k4: float; k5: float
    I_F: float; S_vF: float; JS: float; f: float
    u0: float; u1: float; u2: float; u3: float; u4: float; u5: float
    s0, s1, s2, s3, s4, s5 = S_qp
    i0, i1, i2, i3, i4, i5 = I_p0
    i0, i1, i2 = i0 + dt * _sgn(s0), i1 + dt * _sgn(s1), i2 + dt * _sgn(s2)
    i3, i4, i5 = i3 + dt * _sgn(s3), i4 + dt * _sgn(s4), i5 + dt * _sgn(s5)
    I_F = I_F0 + dt * _sgn(S_F)
    j0, j1, j2, j3, j4, j5 = J
    k0, k1, k2, k3, k4, k5 = Kd
    # S_vp; then s = S_vp - J (J.S_vp) - beta J S_vF in u_q
    s0, s1, s2 = s0 + gamma1 * i0, s1 + gamma1 * i1, s2 + gamma1 * i2
    s3, s4, s5 = s3 + gamma1 * i3, s4 + gamma1 * i4, s5 + gamma1 * i5
    S_vF = S_F + gamma2 * I_F
    JS = j0 * s0 + j1 * s1 + j2 * s2 + j3 * s3 + j4 * s4 + j5 * s5
    f = -lam_d + S_F + gamma2 * (tanh(mu * S_F) + eta * I_F)
    u0 = -k0 * (s0 - j0 * JS - beta * j0 * S_vF) + j0 * f
    u1 = -k1 * (s1 - j1 * JS - beta * j1 * S_vF) + j1 * f
    u2 = -k2 * (s2 - j2 * JS - beta * j2 * S_vF) + j2 * f
    u3 = -k3 * (s3 - j3 * JS - beta * j3 * S_vF) + j3 * f
    u4 = -k4 * (s4 - j4 * JS - beta * j4 * S_vF) + j4 * f
    u5 = -k5 * (s5 - j5 * JS - beta * j5 * S_vF) + j5 * f
    k0, k1, k2, k3, k4, k5 = map_u_q_rt(R, T, (u0, u1, u2, u3, u4, u5))     # u (35)
    return k0, k1, k2, k3, k4, k5, u0, u1, u2, u3, u4, u5, i0, i1, i2, i3, i4, i5, I_F


class PD:
    """PD of Sec. 4: u_q = -K_p q~ - K_d q~dot, u = J_v^{-T} u_q. S_qp, S_qF as diagnostics only."""

    name = "pd"

    def __init__(self, gains: PDGains, wall: Wall | None = None):
        self.gains = gains
        self.wall = wall
        self._Kp, self._Kd = gains.K_p, gains.K_d

    @staticmethod
    def initial_state() -> ControllerState:
        return ControllerState()

    def output(self, state: ControllerState, t: float, meas: Measurement, q_d, qd_d, lam_d: float):
        g = self.gains
        q = meas.q
        RT = pose_maps(q[3], q[4], q[5])
        qe, qde, S_p0, S_qp = _errors(state, t, q, meas.v, q_d, qd_d, g.alpha, g.sigma, RT)
        S_F, dt = _force_integral(state, t, meas.lam, lam_d)
        u_q = tuple([-kp * e - kd * ed for kp, kd, e, ed in zip(self._Kp, self._Kd, qe, qde)])
        u = map_u_q_to_u(q, u_q, RT)
        nxt = ControllerState(k=state.k + 1, t0=(t if state.k == 0 else state.t0), t_prev=t,
                              S_p0=S_p0, S_F=S_F, I_p=state.I_p, I_F=state.I_F)
        return ControlOutput(u=u, u_q=u_q, S_qp=S_qp, S_qF=S_F), nxt
