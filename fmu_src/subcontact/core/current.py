"""Ocean current (Fossen 2021, Sec. 10.3): a velocity of the water in NED, constant plus an optional
first-order Gauss-Markov variation, entering the plant in relative-velocity form.

With nu_r = nu - nu_c, nu_c = (R^T V_c, 0, 0, 0) for an irrotational current V_c (NED), the equations of
motion are (Fossen 2011, eq. (8.1); Fossen 2021, Sec. 10.3, the same equation; we could not check its
2021 number)

    M_RB nu_dot + C_RB(nu) nu + M_A nu_r_dot + C_A(nu_r) nu_r + D(nu_r) nu_r + g(eta) = tau

and, for a current constant in NED, nu_c_dot = (-omega x nu_c,1..3, 0) (the body frame rotates), so
nu_r_dot = nu_dot + (omega x nu_c,1..3, 0). The kinematics use the absolute nu. The formula is in
``core/plant.py`` (_xdot); this module holds the current's parameters and its random variation.

Gauss-Markov variation (per NED component, as uuv_simulator's GaussMarkovProcess, here in its exact
discretisation so that its statistics do not depend on the step h):

    V_{k+1} = V_mean + a (V_k - V_mean) + sigma sqrt(1 - a^2) xi_k,   a = exp(-h / tau),  xi_k ~ N(0, 1)

sigma is the stationary standard deviation (m/s), tau the correlation time (s). The noise comes from
Python's seeded Mersenne Twister (``random.Random(seed)``): the same seed and steps give the same current
on every platform. The current is held over a communication step; the force of the water's own
acceleration (the Froude-Krylov term of a time-varying current) is neglected, as in Fossen's
relative-velocity model.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from .errors import SubcontactError

__all__ = ["Current", "CurrentError", "GaussMarkovCurrent"]


class CurrentError(SubcontactError, ValueError):
    """Invalid current parameter (the message names it)."""


@dataclass(frozen=True)
class Current:
    """V_c = velocity (NED, m/s) plus, if sigma > 0, a Gauss-Markov variation (tau s, sigma m/s, seed)."""

    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tau: float = 60.0
    sigma: float = 0.0
    seed: int = 0

    def __post_init__(self):
        if len(self.velocity) != 3:
            raise CurrentError(f"current 'velocity' must have 3 components (NED), got {self.velocity!r}")
        for name, val in (("velocity.n", self.velocity[0]), ("velocity.e", self.velocity[1]),
                          ("velocity.d", self.velocity[2]), ("tau", self.tau), ("sigma", self.sigma)):
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
                raise CurrentError(f"current '{name}' must be a finite number, got {val!r}")
        if not self.tau > 0.0:
            raise CurrentError(f"current 'tau' (correlation time) must be > 0 s, got {self.tau}")
        if self.sigma < 0.0:
            raise CurrentError(f"current 'sigma' must be >= 0 m/s, got {self.sigma}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise CurrentError(f"current 'seed' must be an integer, got {self.seed!r}")
        object.__setattr__(self, "velocity", tuple(float(c) for c in self.velocity))

    @property
    def active(self) -> bool:
        """Whether there is any current (a zero current leaves the plant's equations as without one)."""
        return self.sigma > 0.0 or any(c != 0.0 for c in self.velocity)


class GaussMarkovCurrent:
    """The current's value over time: ``value`` (NED) now, ``advance(h)`` to the next communication point.

    Its whole state is (value, the generator's state): ``state()`` / ``from_state()`` for FMU get/set state.
    """

    def __init__(self, current: Current):
        self.current = current
        self.value = current.velocity
        self._rng = random.Random(current.seed)

    def advance(self, h: float) -> tuple[float, float, float]:
        c = self.current
        if c.sigma > 0.0:
            a = math.exp(-h / c.tau)
            b = c.sigma * math.sqrt(1.0 - a * a)
            g = self._rng.gauss
            self.value = tuple(m + a * (x - m) + b * g(0.0, 1.0) for m, x in zip(c.velocity, self.value))
        return self.value

    def state(self) -> dict:
        st = self._rng.getstate()
        return {"value": list(self.value), "rng": [st[0], list(st[1]), st[2]]}

    def set_state(self, state: dict):
        self.value = tuple(state["value"])
        v, internal, gauss_next = state["rng"]
        self._rng.setstate((v, tuple(internal), gauss_next))
