"""The reference loops the tests check the FMUs against: the closed loop computed directly from
:mod:`subcontact.core`, without FMUs or a master. Not a way to run a scenario (that is
:func:`subcontact.pipeline.simulate_run`): an independent second computation of the same numbers.

:func:`run_loop`, the paper loop (reference + controller + plant stepper), has exactly the semantics of the co-simulation master's Gauss-Seidel mode (reference ->
controller -> plant) and, with ``algorithm="jacobi"``, of its Jacobi mode, so FMU results can be
compared with it number for number:

* t_k = t0 + k h (integer-indexed, never accumulated);
* at t_k the controller reads the plant outputs q_k, v_k and lambda_k = lambda(x_k, u_prev), where
  u_prev is the input the plant held over the previous step (the initial input before the first);
* Gauss-Seidel: the plant holds u_k = controller(t_k) over [t_k, t_k + h);
  Jacobi (libcosim's and ecos's scheme): the plant holds the controller output of the previous sample,
  u_{k-1}, and over the first step the controller's initial output ``u_init`` (for our controller FMUs,
  whose inputs start at zero, that output is exactly 0).

A plant with a varying environment (a current, a compliant contact) is stepped as the plant FMU steps it:
the environment held over a step carries the current's knot interpolation at t_k and its acceleration up
to t_k + h (core/current.py) and the impact damping of the last impact.

Recorded at each t_k: the plant outputs as the controller saw them, the controller output u_k and
its diagnostics, and the references.

:func:`run_realistic_loop`, the multi-rate loop with thrusters and sensors, is the loop as a real
vehicle runs it: plant at the base step h, sensors on the base grid with their own
rates, the controller every ``n_c`` base steps (T_c = n_c h, its output held in between), the thrusters'
allocation and lag on the base grid. Semantics, at each base instant t_k = t0 + k h (integer-indexed):

1. the thrusters' state gives tau_k = B f_k (no thrusters: tau_k = the controller's held output);
2. the plant's outputs at t_k: q_k, v_k and lambda_k = lambda(x_k, tau_k) (with thrusters; without,
   lambda(x_k, u_prev) with u_prev the input held over the previous step, as in :func:`run_loop`);
3. the sensors measure (q_k, v_k, lambda_k);
4. if k is a multiple of n_c the controller samples the measurements and its output u is updated
   (held until its next sample);
5. the thrusters hold f_cmd(u) over [t_k, t_k+1) and advance f exactly; the plant holds tau_k
   (without thrusters: u) over [t_k, t_k+1) and steps; the sensors commit their samples.

This is the Gauss-Seidel order plant -> sensors -> controller -> thrusters, with the plant reading the
thrusters' output at t_k (the thrusters have no direct feedthrough). With n_c = 1 and neither thrusters
nor sensors it is exactly :func:`run_loop` in Gauss-Seidel mode (tested bit for bit).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .columns import COLUMNS
from .core.control import ControllerState, ControlOutput, Measurement
from .core.current import GaussMarkovCurrent
from .core.kinematics import q_dot_from_v
from .core.plant import COMPLIANT, CURRENT, Plant
from .core.reference import Reference
from .core.sensors import Sensors
from .core.thrusters import Allocator, lag_factor, lag_step, wrench
from .timegrid import whole_steps

__all__ = ["LoopResult", "run_loop", "COLUMNS", "RealisticResult", "run_realistic_loop"]

_Q = ("x", "y", "z", "phi", "theta", "psi")
_V = ("u", "v", "w", "p", "q", "r")
_U = ("X", "Y", "Z", "K", "M", "N")


@dataclass
class LoopResult:
    data: np.ndarray                 # rows x len(COLUMNS)
    columns: tuple[str, ...] = tuple(COLUMNS)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]

    def block(self, prefix: str) -> np.ndarray:
        idx = [i for i, c in enumerate(self.columns) if c.startswith(prefix + ".")]
        return self.data[:, idx]


def run_loop(plant: Plant, controller, reference: Reference, x0, t0: float, t_stop: float, h: float,
             algorithm: str = "gauss-seidel", u_init=(0.0,) * 6,
             state: ControllerState | None = None) -> LoopResult:
    """Run the closed loop from t0 to t_stop with communication step h; returns every sample."""
    if not h > 0.0:
        raise ValueError(f"step h must be > 0, got {h!r}")
    if algorithm not in ("gauss-seidel", "jacobi"):
        raise ValueError(f"algorithm must be 'gauss-seidel' or 'jacobi', got {algorithm!r}")
    n_steps = whole_steps(t0, t_stop, h)
    if n_steps is None:
        raise ValueError(f"(t_stop - t0) = {t_stop - t0} is not a whole number of steps h = {h}")
    cstate = state if state is not None else controller.initial_state()
    x = tuple(float(c) for c in x0)
    u_held = tuple(float(c) for c in u_init)
    rows = np.empty((n_steps + 1, len(COLUMNS)))
    jacobi = algorithm == "jacobi"
    current = GaussMarkovCurrent(plant.current) if plant.flags & (CURRENT | COMPLIANT) else None
    env = None if current is None else plant.environment(None, current.value_at(t0))
    shown_prev = None               # the controller's output of the previous sample (Jacobi)
    # a curved surface: the controller reads the plant's contact normal (the FMUs' n.x, n.y, n.z connection)
    curved = None if plant.wall.surface == "plane" else True
    for k in range(n_steps + 1):
        t = t0 + k * h
        q_d, qd_d, lam_d = reference.evaluate(t)
        q, v = x[:6], x[6:12]
        lam = plant.contact_force(x, u_held, env=env, h=None if k == 0 else h)   # as the plant FMU: the step just taken
        meas = Measurement(q, v, lam) if curved is None else Measurement(q, v, lam, plant.contact_normal(x))
        out, cstate = controller.output(cstate, t, meas, q_d, qd_d, lam_d)
        varphi = plant.constraint_error(x)[0]
        # the controller's output as read at t_k: under Jacobi the held output of the previous sample
        # (at t0: the initial output, u_init with zero diagnostics)
        if not jacobi:
            shown = out
        elif k == 0:
            shown = ControlOutput(u=u_held, u_q=(0.0,) * 6, S_qp=(0.0,) * 6, S_qF=0.0)
        else:
            shown = shown_prev
        rows[k, :] = ((t,) + q + v + q_dot_from_v(q, v) + (lam, varphi) + shown.u + shown.S_qp
                      + (shown.S_qF,) + q_d + qd_d + (lam_d,))
        shown_prev = out
        if k == n_steps:
            break
        u_apply = shown.u if jacobi else out.u
        if current is None:
            x = plant.step(x, u_apply, h)
        else:   # as the plant FMU: the current linear over the step, from its value at t to that at t + h
            assert env is not None              # set with the current
            V0, A, V1 = current.over(t, h)
            x, held = plant.step_env(x, u_apply, h, plant.environment(None, V0, env[3], A))
            env = plant.environment(None, V1, held[3], A)
        u_held = u_apply
    return LoopResult(rows)


@dataclass
class RealisticResult:
    columns: tuple[str, ...]
    data: np.ndarray

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]


def run_realistic_loop(plant: Plant, controller, reference: Reference, x0, t0: float, t_stop: float, h: float,
                       n_c: int = 1, allocator: Allocator | None = None, sensors: Sensors | None = None,
                       decimation: int = 1, steady_start: bool = False,
                       state: ControllerState | None = None) -> RealisticResult:
    """Run the loop above; returns every ``decimation``-th base instant (and the last).

    Columns: time, q.*, v.*, lambda (true), lambda_m (measured), varphi, u.* (commanded), tau.* (delivered),
    f.<i> (thrust), saturated_fraction, S_qF.
    """
    if not (isinstance(n_c, int) and n_c >= 1):
        raise ValueError(f"n_c must be an integer >= 1, got {n_c!r}")
    n_steps = whole_steps(t0, t_stop, h)
    if n_steps is None:
        raise ValueError(f"(t_stop - t0) = {t_stop - t0} is not a whole number of steps h = {h}")
    cstate = state if state is not None else controller.initial_state()
    x = tuple(float(c) for c in x0)
    n_thr = allocator.thrusters.n if allocator is not None else 0
    if allocator is not None:
        B = tuple(tuple(r) for r in allocator.B.tolist())
        factors = tuple(lag_factor(h, T) for T in allocator.thrusters.time_constant)
        f = (0.0,) * n_thr
    sst = sensors.initial_state() if sensors is not None else None
    if sensors is not None:
        sensors.set_step(h)
    columns = (("time",) + tuple(f"q.{c}" for c in _Q) + tuple(f"v.{c}" for c in _V) + ("lambda", "lambda_m", "varphi")
               + tuple(f"u.{c}" for c in _U) + tuple(f"tau.{c}" for c in _U) + tuple(f"f.{i}" for i in range(n_thr))
               + ("saturated_fraction", "S_qF"))
    rows = []
    u = (0.0,) * 6
    u_prev = (0.0,) * 6
    tau = u
    alloc = None
    S_qF = 0.0
    for k in range(n_steps + 1):
        t = t0 + k * h
        if allocator is not None:
            tau = wrench(B, f)
            lam = plant.contact_force(x, tau)
        else:
            lam = plant.contact_force(x, u_prev)
        q, v = x[:6], x[6:12]
        if sensors is not None:
            assert sst is not None              # set with the sensors
            y = sensors.measure(sst, q + v + (lam,))
            qm, vm, lam_m = y[:6], y[6:12], y[12]
        else:
            qm, vm, lam_m = q, v, lam
        if k % n_c == 0:
            q_d, qd_d, lam_d = reference.evaluate(t)
            out, cstate = controller.output(cstate, t, Measurement(qm, vm, lam_m), q_d, qd_d, lam_d)
            u = out.u
            S_qF = out.S_qF
            if allocator is not None:
                alloc = allocator.allocate(u)
                if steady_start and k == 0:
                    f = alloc.f
                    tau = wrench(B, f)
                    lam = plant.contact_force(x, tau)
        if allocator is None:
            tau = u
        if k % decimation == 0 or k == n_steps:
            rows.append((t,) + q + v + (lam, lam_m, plant.constraint_error(x)[0]) + u + tau
                        + (tuple(f) if n_thr else ()) + ((alloc.saturated_fraction if alloc else 0.0), S_qF))
        if k == n_steps:
            break
        x = plant.step(x, tau, h)
        if not np.isfinite(x).all():
            raise FloatingPointError(f"the state is no longer finite at t = {t + h:.6g} s")
        if allocator is not None:
            assert alloc is not None            # allocated at k = 0
            f = lag_step(f, alloc.f, factors)
        if sensors is not None:
            assert sst is not None
            sensors.advance(sst, q + v + (lam,), h)
        u_prev = tau
    return RealisticResult(columns=columns, data=np.array(rows))
