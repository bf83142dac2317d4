"""Control laws: the model-free second-order sliding "sliding PD" (paper Sec. 3) and the PD of Sec. 4.

The laws' arithmetic is C (core/c/sc_control.c, the one implementation, which the standalone controller
FMUs compile in too), called through the Cython module ``subcontact.core._control_c``; this module keeps
the parameters, their validation, the records and the documentation.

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
           (J_varphi = (n, (r_c x n_b)^T T^{-1}) with n the measured contact normal, Measurement.n, when
           given: the paper's J_varphi(q) on a curved surface; else the wall's n)
    u_q  = -K_d (Q S_vp - beta J^T S_vF) + J^T (-lambda_d + S_F)
           + gamma2 J^T (tanh(mu S_qF) + eta I_F)              (34)
    u    = J_v(q)^{-T} u_q                                     (35)

(the equation numbers stand beside the code in sc_control.c). The output u_k is held by the plant over
[t_k, t_k+1). The PD (Sec. 4) is u_q = -K_p q~ - K_d q~dot, u = J_v^{-T} u_q; it reports the same S_qp and
S_qF as diagnostics (computed with the same sigma, alpha), which shows that it never drives S_qF to zero.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from . import _control_c
from .contact import Wall
from .errors import SubcontactError

__all__ = [
    "Sampler", "check_gain_types", "refuse_gains",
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


def _is_number(val) -> bool:
    return not isinstance(val, bool) and isinstance(val, (int, float))


def check_gain_types(obj, names):
    """The Python side of the gain checks: every gain, and each of the 6 M_hat entries, a real number (the
    ranges, finiteness included, are checked in C: sc_control's sc_*_check)."""
    for name in names:
        val = getattr(obj, name)
        if not _is_number(val):
            raise GainError(f"gain '{name}' must be a finite number, got {val!r}")
    if len(obj.M_hat) != 6:
        raise GainError(f"'M_hat' must have 6 entries, got {len(obj.M_hat)}")
    for i, m in enumerate(obj.M_hat):
        if not _is_number(m):
            raise GainError(f"'M_hat[{i + 1}]' must be a finite number > 0 (kg or kg m^2), got {m!r}")


#: the controller FMUs' sampler of a law on their value list (its state kept in C): core/_control_c.pyx
Sampler = _control_c.Sampler


def refuse_gains(msg):
    """Raise the C check's message (None: accepted)."""
    if msg is not None:
        raise GainError(msg)


#: the sliding PD's gains besides M_hat, in the FMU's order
SLIDING_PD_GAINS = ("alpha", "beta", "gamma1", "gamma2", "k_d", "sigma", "eta", "mu")


@dataclass(frozen=True)
class SlidingPDGains:
    """Sliding-PD parameters; defaults are the paper's table (Sec. 4). K_d = k_d * diag(M_hat).

    M_hat is the diagonal of the vehicle-frame inertia M_v (kg, kg m^2): the only model knowledge
    the controller uses, as a gain scaling. alpha, sigma, eta, mu > 0; beta, gamma1, gamma2, k_d >= 0.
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
        check_gain_types(self, SLIDING_PD_GAINS)
        refuse_gains(_control_c.check_sliding_pd(self))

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
        check_gain_types(self, ("k_p", "k_d", "sigma", "alpha"))
        refuse_gains(_control_c.check_pd(self))

    @property
    def K_p(self) -> tuple[float, ...]:
        return tuple(self.k_p * m for m in self.M_hat)

    @property
    def K_d(self) -> tuple[float, ...]:
        return tuple(self.k_d * m for m in self.M_hat)


class ControllerState(NamedTuple):
    """Everything a controller remembers between samples (JSON-safe numbers only; immutable): the fields
    of sc_control_state.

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
    def from_dict(cls, d: dict) -> ControllerState:
        return cls(k=int(d["k"]), t0=float(d["t0"]), t_prev=float(d["t_prev"]),
                   S_p0=tuple(float(x) for x in d["S_p0"]), S_F=float(d["S_F"]),
                   I_p=tuple(float(x) for x in d["I_p"]), I_F=float(d["I_F"]))


class Measurement(NamedTuple):
    q: tuple[float, ...]
    v: tuple[float, ...]
    lam: float
    #: the surface's unit normal (NED) at the contact point, from the plant (a curved surface); None: the
    #: wall's n. The sliding PD's J_varphi of (20) is built on it
    n: tuple[float, float, float] | None = None


class ControlOutput(NamedTuple):
    u: tuple[float, ...]        # body-frame thrust wrench (N, N m)
    u_q: tuple[float, ...]      # generalized force, eq. (34)
    S_qp: tuple[float, ...]     # eq. (26)
    S_qF: float                 # eq. (29)


_control_c.register_records(state=ControllerState, output=ControlOutput)

#: a named tuple from a tuple of all its fields in order: tuple.__new__ is the C constructor that the
#: named tuple's own __new__ and _make call from a Python frame (per sample, that frame is the cost)
new_record = tuple.__new__


class SlidingPD:
    """Model-free second-order sliding-mode force/posture controller, paper eqs. (20)-(35) (sc_control.c)."""

    name = "sliding_pd"

    def __init__(self, gains: SlidingPDGains, wall: Wall):
        self.gains = gains
        self.wall = wall
        #: the C parameters (sc_sliding_pd_params); the controller FMUs sample the same object
        self.kernel = _control_c.sliding_pd(gains, wall)
        # the C sample itself, without a Python frame per sample
        self.output = self.kernel.output  # type: ignore[method-assign]

    @staticmethod
    def initial_state() -> ControllerState:
        return ControllerState()

    def output(self, state: ControllerState, t: float, meas: Measurement, q_d, qd_d, lam_d: float):
        """Control at sample t: returns (ControlOutput, state after committing this sample)."""
        return self.kernel.output(state, t, meas, q_d, qd_d, lam_d)


class PD:
    """PD of Sec. 4: u_q = -K_p q~ - K_d q~dot, u = J_v^{-T} u_q. S_qp, S_qF as diagnostics only."""

    name = "pd"

    def __init__(self, gains: PDGains, wall: Wall | None = None):
        self.gains = gains
        self.wall = wall
        self.kernel = _control_c.pd(gains, wall)
        self.output = self.kernel.output  # type: ignore[method-assign]

    @staticmethod
    def initial_state() -> ControllerState:
        return ControllerState()

    def output(self, state: ControllerState, t: float, meas: Measurement, q_d, qd_d, lam_d: float):
        """Control at sample t: returns (ControlOutput, state after committing this sample)."""
        return self.kernel.output(state, t, meas, q_d, qd_d, lam_d)
