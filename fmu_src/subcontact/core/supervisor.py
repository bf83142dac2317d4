"""Approach and push: a supervisor around the sliding PD (issue 14; the paper starts on the wall).

Modes (``SupervisorState.mode``):

* APPROACH (0): a posture PD holds every coordinate but the wall's normal at q_d, and drives the
  contact point towards the wall at ``v_approach``: with J = J_varphi / ||J_varphi|| (eq. (20)),
  e_t = (I - J^T J)(q - q_d) and u_q = -K_p e_t - K_d (q_dot - (I - J^T J) q_dot_d + v_approach J^T).
  It carries no force integral, so nothing winds up before contact (docs/physics.md).
* PUSH (1): after lambda > ``lam_on`` for ``n_on`` consecutive samples, the sliding PD (eqs. (20)-(35))
  starts fresh (its integrals zero and S_qp(t_s) = 0, as at the paper's t0), with references that start
  where the vehicle is: q_ref = q_s + b(t) (q_d - q_s), lambda_ref = lambda_s + b(t) (lambda_d - lambda_s),
  b a smooth step (3 s^2 - 2 s^3, s = (t - t_s)/t_blend); the jump between the approach command and the
  sliding PD's first command decays as exp(-(t - t_s)/tau_bumpless) (bumpless transfer).
* BACK_OFF (2): after lambda < ``lam_off`` for ``n_off`` consecutive samples in PUSH (contact lost), the
  posture PD holds q_d tangentially and the contact point at ``standoff`` off the wall; once there
  (within 1 cm, slower than 1 cm/s) the supervisor approaches again.

The supervisor is a control law with the sliding PD's interface (``output(state, t, meas, q_d, qd_d,
lam_d)``), so it replaces the controller in the paper's loop unchanged (ApproachPushController FMU).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

from .contact import J_varphi, J_varphi_normalized, Wall, contact_geometry
from .control import ControllerState, ControlOutput, GainError, PDGains, SlidingPD, SlidingPDGains, _check_gains
from .kinematics import map_u_q_to_u, pose_maps, q_dot_rt

__all__ = ["ApproachPushGains", "ApproachPush", "SupervisorState", "APPROACH", "PUSH", "BACK_OFF"]

APPROACH, PUSH, BACK_OFF = 0, 1, 2


@dataclass(frozen=True)
class ApproachPushGains:
    """The sliding PD's gains (paper table) plus the supervisor's: approach PD k_p, k_d (x M_hat),
    approach speed (m/s), contact thresholds (N, samples), standoff (m), blend and bumpless times (s)."""

    M_hat: tuple[float, ...]
    alpha: float = 4.0
    beta: float = 0.025
    gamma1: float = 0.0025
    gamma2: float = 1e-3
    k_d: float = 200.0
    sigma: float = 5.0
    eta: float = 1000.0
    mu: float = 1.0
    approach_k_p: float = 4.0
    approach_k_d: float = 4.0
    v_approach: float = 0.1
    lam_on: float = 20.0
    n_on: int = 20
    lam_off: float = 5.0
    n_off: int = 200
    standoff: float = 0.1
    t_blend: float = 1.0
    tau_bumpless: float = 0.2

    def __post_init__(self):
        object.__setattr__(self, "M_hat", tuple(self.M_hat))
        _check_gains(self, ["v_approach", "t_blend", "tau_bumpless", "standoff"],
                     ["approach_k_p", "approach_k_d", "lam_on", "lam_off"])
        for name in ("n_on", "n_off"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or v != int(v) or v < 1:
                raise GainError(f"'{name}' must be an integer >= 1 (samples), got {v!r}")
            object.__setattr__(self, name, int(v))
        if self.lam_off > self.lam_on:
            raise GainError(f"'lam_off' ({self.lam_off}) must not exceed 'lam_on' ({self.lam_on})")
        self.sliding                                      # validates the sliding PD's gains

    @property
    def sliding(self) -> SlidingPDGains:
        return SlidingPDGains(M_hat=self.M_hat, **{f.name: getattr(self, f.name) for f in fields(SlidingPDGains)
                                                   if f.name != "M_hat"})

    @property
    def approach(self) -> PDGains:
        return PDGains(M_hat=self.M_hat, k_p=self.approach_k_p, k_d=self.approach_k_d, sigma=self.sigma,
                       alpha=self.alpha)


class SupervisorState(NamedTuple):
    mode: int = APPROACH
    count: int = 0                               # consecutive samples beyond the active threshold
    t_s: float = 0.0                             # time of the switch to PUSH
    q_s: tuple[float, ...] = (0.0,) * 6          # posture at the switch
    lam_s: float = 0.0                           # contact force at the switch
    u_off: tuple[float, ...] = (0.0,) * 6        # bumpless offset at the switch
    u_prev: tuple[float, ...] = (0.0,) * 6       # last committed command
    inner: ControllerState = ControllerState()   # the sliding PD's memory

    def to_dict(self) -> dict:
        return {"mode": self.mode, "count": self.count, "t_s": self.t_s, "q_s": list(self.q_s),
                "lam_s": self.lam_s, "u_off": list(self.u_off), "u_prev": list(self.u_prev),
                "inner": self.inner.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> "SupervisorState":
        return cls(mode=int(d["mode"]), count=int(d["count"]), t_s=float(d["t_s"]),
                   q_s=tuple(map(float, d["q_s"])), lam_s=float(d["lam_s"]), u_off=tuple(map(float, d["u_off"])),
                   u_prev=tuple(map(float, d["u_prev"])), inner=ControllerState.from_dict(d["inner"]))


def _blend(s: float) -> tuple[float, float]:
    """(b, db/ds) of the smooth step 3 s^2 - 2 s^3 on [0, 1]."""
    if s >= 1.0:
        return 1.0, 0.0
    return s * s * (3.0 - 2.0 * s), 6.0 * s * (1.0 - s)


class ApproachPush:
    """The supervisor (module docstring). ``output`` returns (ControlOutput, next state); ``mode_of(state)``."""

    name = "approach_push"

    def __init__(self, gains: ApproachPushGains, wall: Wall):
        self.gains = gains
        self.wall = wall
        self.sliding = SlidingPD(gains.sliding, wall)
        ap = gains.approach
        self._Kp, self._Kd = ap.K_p, ap.K_d

    @staticmethod
    def initial_state() -> SupervisorState:
        return SupervisorState()

    def _posture(self, q, v, q_d, qd_d, normal_rate: float, normal_err: float):
        """Posture PD with the wall-normal direction replaced: u_q = -K_p (e_t + J^T normal_err)
        - K_d (q_dot - q_dot_d,t - J^T normal_rate)."""
        RT = pose_maps(q[3], q[4], q[5])
        J = J_varphi_normalized(self.wall, q, RT)
        qd = q_dot_rt(RT[0], RT[1], v)
        e = [a - b for a, b in zip(q, q_d)]
        Je = sum(j * x for j, x in zip(J, e))
        Jr = sum(j * x for j, x in zip(J, qd_d))
        u_q = tuple(-kp * (x - j * Je + j * normal_err) - kd * (w - (r - j * Jr) - j * normal_rate)
                    for kp, kd, x, j, w, r in zip(self._Kp, self._Kd, e, J, qd, qd_d))
        return map_u_q_to_u(q, u_q, RT), u_q

    def output(self, state: SupervisorState, t: float, meas, q_d, qd_d, lam_d: float):
        g = self.gains
        mode, count = state.mode, state.count
        lam = meas.lam
        if mode == APPROACH:
            count = count + 1 if lam > g.lam_on else 0
            if count >= g.n_on:
                return self._start_push(state, t, meas, q_d, qd_d, lam_d)
        elif mode == PUSH:
            count = count + 1 if lam < g.lam_off else 0
            if count >= g.n_off:
                mode, count = BACK_OFF, 0
        else:
            phi, phid, _, _ = contact_geometry(self.wall, meas.q, meas.v)
            if abs(phi - g.standoff) < 0.01 and abs(phid) < 0.01:
                mode, count = APPROACH, 0
        if mode == PUSH:
            return self._push(state._replace(count=count), t, meas, q_d, qd_d, lam_d)
        if mode == APPROACH:
            u, u_q = self._posture(meas.q, meas.v, q_d, qd_d, -g.v_approach, 0.0)
        else:   # back off: the contact point to the standoff, along J (q units: varphi / ||J_varphi||)
            phi, _, _, _ = contact_geometry(self.wall, meas.q, meas.v)
            scale = math.sqrt(sum(c * c for c in J_varphi(self.wall, meas.q)))
            u, u_q = self._posture(meas.q, meas.v, q_d, qd_d, 0.0, (phi - g.standoff) / scale)
        out = ControlOutput(u=u, u_q=u_q, S_qp=(0.0,) * 6, S_qF=0.0)
        return out, state._replace(mode=mode, count=count, u_prev=u)

    def _start_push(self, state, t, meas, q_d, qd_d, lam_d):
        inner0 = self.sliding.initial_state()
        first, _ = self.sliding.output(inner0, t, meas, meas.q, (0.0,) * 6, meas.lam)
        off = tuple(a - b for a, b in zip(state.u_prev, first.u))
        st = state._replace(mode=PUSH, count=0, t_s=t, q_s=tuple(meas.q), lam_s=meas.lam, u_off=off,
                            inner=inner0)
        return self._push(st, t, meas, q_d, qd_d, lam_d)

    def _push(self, state, t, meas, q_d, qd_d, lam_d):
        g = self.gains
        s = (t - state.t_s) / g.t_blend
        b, db = _blend(s)
        q_ref = tuple(a + b * (c - a) for a, c in zip(state.q_s, q_d))
        qd_ref = tuple(b * r + db / g.t_blend * (c - a) for r, a, c in zip(qd_d, state.q_s, q_d))
        lam_ref = state.lam_s + b * (lam_d - state.lam_s)
        out, inner = self.sliding.output(state.inner, t, meas, q_ref, qd_ref, lam_ref)
        decay = math.exp(-(t - state.t_s) / g.tau_bumpless)
        u = tuple(a + decay * o for a, o in zip(out.u, state.u_off))
        return out._replace(u=u), state._replace(inner=inner, u_prev=u)

    @staticmethod
    def mode_of(state: SupervisorState) -> int:
        return state.mode
