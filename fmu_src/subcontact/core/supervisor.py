"""Approach and push: a supervisor around the sliding PD (the paper starts on the wall).

The paper's sliding PD (Sec. 3) assumes the contact is kept from t0: its force integral S_F acts at once.
Started off the wall it winds up while lambda = 0 and hits the wall fast (docs/physics.md). The
supervisor is one control law with the sliding PD's interface, ``output(state, t, meas, q_d, qd_d,
lam_d) -> (ControlOutput, next state)``, and three modes (``SupervisorState.mode``):

* APPROACH (0): a posture PD holds the posture q_hold it had when the mode began, in the wall's tangent
  space, and drives the contact point towards the wall at the speed v_cmd(varphi): ``v_far`` beyond
  ``d_slow`` of the wall, falling linearly to ``v_contact`` at the wall. With J = J_varphi / ||J_varphi||
  (eq. (20)), Q = I - J^T J:

      u_q = -K_p Q (q - q_hold) - K_d (q_dot + v_cmd J^T),    u = J_v^{-T} u_q                    (A1)

  (K_p = k_p_app M_hat, K_d = k_d_app M_hat). No force integral acts, so nothing winds up; at the wall
  the normal part pushes with about K_d,n v_contact.
* PUSH (1): after lambda > ``lam_on`` for ``n_on`` consecutive samples, the sliding PD (eqs. (20)-(35))
  starts fresh at the switch sample t_s, as at the paper's t0 (S_qp(t_s) = 0, S_F(t_s) = 0, every sign
  integral 0), with references that start where the vehicle and the force are:

      q_ref = q_s + b(t) (q_d(t) - q_s),  q_dot_ref = b q_dot_d + b' (q_d - q_s),
      lambda_ref = lambda_s + b_F(t) (lambda_d(t) - lambda_s)                                     (B1)

  b the quintic smooth step 10 s^3 - 15 s^4 + 6 s^5, s = (t - t_s) / t_blend (posture), b_F the same with
  s = (t - t_s) / t_force (force), q_s, lambda_s the measurement at t_s. The
  difference between the approach law and the sliding PD at t_s decays (bumpless transfer):

      u = u_slidingPD + exp(-(t - t_s) / tau_bumpless) (u_A1(t_s) - u_slidingPD(t_s))           (B2)

  so the output at t_s is exactly the approach law's, and it moves away from it smoothly.
* BACK_OFF (2): after lambda < ``lam_off`` for ``n_off`` consecutive samples in PUSH (contact lost), a
  posture PD holds the posture of that moment tangentially and the contact point at ``standoff`` off the
  wall:  u_q = -K_p (Q (q - q_hold) + J^T (varphi - standoff) / ||J_varphi||) - K_d q_dot.  Once there
  (|varphi - standoff| < ``settle_tol``, |varphi_dot| < ``settle_tol`` / s) the supervisor approaches again.

The supervisor's arithmetic is C (core/c/sc_supervisor.c, the one implementation, which the standalone
ApproachPushController FMU compiles in too) through ``subcontact.core._control_c``; this module keeps the
parameters, their validation, the state record and the documentation.

The wall geometry (n, d, r_c) is known to the controller, as the paper's controller knows varphi(q).
Everything the supervisor remembers is in :class:`SupervisorState` (immutable, JSON-safe).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import NamedTuple

from . import _control_c
from .contact import Wall
from .control import ControllerState, GainError, PDGains, SlidingPD, SlidingPDGains, check_gain_types, refuse_gains

__all__ = ["ApproachPushGains", "ApproachPush", "SupervisorState", "APPROACH", "PUSH", "BACK_OFF", "MODES"]

#: sc_supervisor.h's SC_MODE_* (the FMU's output ``mode``)
APPROACH, PUSH, BACK_OFF = 0, 1, 2
MODES = {APPROACH: "approach", PUSH: "push", BACK_OFF: "back_off"}

#: the supervisor's own parameters (beyond the sliding PD's gains), in the FMU's order
SUPERVISOR_PARAMETERS = ("k_p_app", "k_d_app", "v_far", "v_contact", "d_slow", "lam_on", "n_on", "lam_off",
                         "n_off", "standoff", "settle_tol", "t_blend", "t_force", "tau_bumpless")


@dataclass(frozen=True)
class ApproachPushGains(SlidingPDGains):
    """The sliding PD's gains (inherited: the paper's table) plus the supervisor's (module docstring).

    k_p_app (1/s^2), k_d_app (1/s): approach/back-off PD, x diag(M_hat). v_far, v_contact (m/s): approach
    speed far from the wall and at it; d_slow (m): distance over which it slows down. lam_on (N), n_on
    (samples): contact detection; lam_off (N), n_off (samples): loss of contact. standoff (m): back-off
    distance; settle_tol (m, m/s): when the back-off is done. t_blend, t_force (s): posture and force
    reference blends after the switch; tau_bumpless (s): decay of the switch offset.
    """

    k_p_app: float = 4.0
    k_d_app: float = 4.0
    v_far: float = 0.1
    v_contact: float = 0.02
    d_slow: float = 0.1
    lam_on: float = 20.0
    n_on: int = 20
    lam_off: float = 5.0
    n_off: int = 200
    standoff: float = 0.1
    settle_tol: float = 0.01
    t_blend: float = 2.0
    t_force: float = 0.25
    tau_bumpless: float = 0.2

    def __post_init__(self):
        super().__post_init__()                           # M_hat as a tuple; the sliding PD's gains validated
        check_gain_types(self, [n for n in SUPERVISOR_PARAMETERS if n not in ("n_on", "n_off")])
        for name in ("n_on", "n_off"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or v != int(v) or v < 1:
                raise GainError(f"'{name}' must be an integer >= 1 (samples), got {v!r}")
            object.__setattr__(self, name, int(v))
        refuse_gains(_control_c.check_supervisor(self))        # the ranges (sc_supervisor_check)

    @property
    def sliding(self) -> SlidingPDGains:
        return SlidingPDGains(M_hat=self.M_hat, **{f.name: getattr(self, f.name) for f in fields(SlidingPDGains)
                                                   if f.name != "M_hat"})

    @property
    def K_d(self) -> tuple[float, ...]:
        """The sliding PD's K_d (the force-loop bound, core/stability.py, reads it)."""
        return self.sliding.K_d

    @property
    def approach(self) -> PDGains:
        return PDGains(M_hat=self.M_hat, k_p=self.k_p_app, k_d=self.k_d_app, sigma=self.sigma, alpha=self.alpha)

    def approach_speed(self, phi: float) -> float:
        """v_cmd(varphi) (m/s): v_far beyond d_slow, linear down to v_contact at the wall (and inside it)."""
        return _control_c.approach_speed(self, phi)


class SupervisorState(NamedTuple):
    """The fields of sc_supervisor_state."""

    mode: int = APPROACH
    k: int = 0                                   # committed samples
    # consecutive samples beyond the active threshold (the C struct's name; it shadows tuple.count)
    count: int = 0  # type: ignore[assignment]
    t_s: float = 0.0                             # time of the last switch to PUSH
    q_s: tuple[float, ...] = (0.0,) * 6          # posture at that switch
    lam_s: float = 0.0                           # contact force at that switch
    u_off: tuple[float, ...] = (0.0,) * 6        # bumpless offset (B2)
    q_hold: tuple[float, ...] = (0.0,) * 6       # posture held by the approach/back-off PD
    switches: int = 0                            # number of switches to PUSH so far
    inner: ControllerState = ControllerState()   # the sliding PD's memory

    def to_dict(self) -> dict:
        return {"mode": self.mode, "k": self.k, "count": self.count, "t_s": self.t_s, "q_s": list(self.q_s),
                "lam_s": self.lam_s, "u_off": list(self.u_off), "q_hold": list(self.q_hold),
                "switches": self.switches, "inner": self.inner.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> SupervisorState:
        return cls(mode=int(d["mode"]), k=int(d["k"]), count=int(d["count"]), t_s=float(d["t_s"]),
                   q_s=tuple(map(float, d["q_s"])), lam_s=float(d["lam_s"]), u_off=tuple(map(float, d["u_off"])),
                   q_hold=tuple(map(float, d["q_hold"])), switches=int(d["switches"]),
                   inner=ControllerState.from_dict(d["inner"]))


_control_c.register_records(supervisor_state=SupervisorState)


def blend(s: float) -> tuple[float, float]:
    """(b, db/ds) of the quintic smooth step 10 s^3 - 15 s^4 + 6 s^5 on [0, 1] (0 before, 1 after): its
    first and second derivatives vanish at both ends, so the reference's acceleration starts at zero and
    the command leaves the switch without a ramp of its own (sc_quintic_step)."""
    return _control_c.quintic_step(s)


class ApproachPush:
    """The supervisor (module docstring). ``output`` returns (ControlOutput, next state)."""

    name = "approach_push"

    def __init__(self, gains: ApproachPushGains, wall: Wall):
        self.gains = gains
        self.wall = wall
        try:
            #: the C parameters (sc_supervisor_params); the ApproachPushController FMU samples the same object
            self.kernel = _control_c.approach_push(gains, wall)
        except _control_c.LawError as exc:                # lam_on against the push at the wall
            raise GainError(str(exc)) from None
        self.sliding = SlidingPD(gains.sliding, wall)
        self.output = self.kernel.output  # type: ignore[method-assign]  # the C sample itself, without a Python frame

    @staticmethod
    def initial_state() -> SupervisorState:
        return SupervisorState()

    @staticmethod
    def push_at_wall(gains: ApproachPushGains, wall: Wall) -> float:
        """The approach law's steady push on the wall (N), k_d_app M_hat_n v_contact, M_hat_n = sum n_i^2 M_hat_i
        (translational; with the vehicle at rest on the wall the normal velocity error is v_contact)."""
        return _control_c.push_at_wall(gains, wall)

    def output(self, state: SupervisorState, t: float, meas, q_d, qd_d, lam_d: float):
        """Control at sample t: returns (ControlOutput, state after committing this sample)."""
        return self.kernel.output(state, t, meas, q_d, qd_d, lam_d)

    def references(self, state: SupervisorState, t: float, q_d, qd_d, lam_d: float):
        """(q_ref, q_dot_ref, lambda_ref) of (B1) in PUSH."""
        return self.kernel.references(state, t, q_d, qd_d, lam_d)

    @staticmethod
    def mode_of(state: SupervisorState) -> int:
        return state.mode
