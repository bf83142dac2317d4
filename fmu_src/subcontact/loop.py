"""Monolithic sampled-data reference loop: reference + controller + plant stepper, no FMUs.

It has exactly the semantics of the co-simulation master's Gauss-Seidel mode (reference ->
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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .columns import COLUMNS
from .core.control import ControlOutput, ControllerState, Measurement
from .core.kinematics import q_dot_from_v
from .core.current import GaussMarkovCurrent
from .core.plant import COMPLIANT, CURRENT, Plant
from .core.reference import Reference
from .timegrid import whole_steps

__all__ = ["LoopResult", "run_loop", "COLUMNS"]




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
    for k in range(n_steps + 1):
        t = t0 + k * h
        q_d, qd_d, lam_d = reference.evaluate(t)
        q, v = x[:6], x[6:12]
        lam = plant.contact_force(x, u_held, env=env, h=None if k == 0 else h)   # as the plant FMU: the step just taken
        out, cstate = controller.output(cstate, t, Measurement(q, v, lam), q_d, qd_d, lam_d)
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
            V0, A, V1 = current.over(t, h)
            x, held = plant.step_env(x, u_apply, h, plant.environment(None, V0, env[3], A))
            env = plant.environment(None, V1, held[3], A)
        u_held = u_apply
    return LoopResult(rows)
