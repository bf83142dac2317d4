"""Ocean current (Fossen 2021, Sec. 10.3): a velocity of the water in NED, constant plus an optional
first-order Gauss-Markov variation, entering the plant in relative-velocity form.

With nu_r = nu - nu_c, nu_c = (R^T V_c, 0, 0, 0) for an irrotational current V_c (NED), the equations of
motion are (Fossen 2011, eq. (8.1); Fossen 2021, Sec. 10.3, the same equation; we could not check its
2021 number)

    M_RB nu_dot + C_RB(nu) nu + M_A nu_r_dot + C_A(nu_r) nu_r + D(nu_r) nu_r + g(eta) = tau

and, for a current constant in NED, nu_c_dot = (-omega x nu_c,1..3, 0) (the body frame rotates), so
nu_r_dot = nu_dot + (omega x nu_c,1..3, 0). The kinematics use the absolute nu. The formula is in
``core/plant.py`` (_xdot); this module holds the current's parameters and its random variation.

Gauss-Markov variation (per NED component, as uuv_simulator's GaussMarkovProcess), sampled at knots
t_j = j T of its own interval T (``interval``, s), in its exact discretisation:

    V_{j+1} = V_mean + a (V_j - V_mean) + sigma sqrt(1 - a^2) xi_j,   a = exp(-T / tau),  xi_j ~ N(0, 1)

sigma is the stationary standard deviation (m/s), tau the correlation time (s). The process starts from
its stationary distribution, V_0 = V_mean + sigma xi_0 (not at its mean), so its statistics do not depend
on t either. The noise comes from the project's seeded generator (core/c/sc_rng.h: xoshiro256** seeded by
splitmix64, Marsaglia's polar normals; three draws per knot in the order N, E, D): the same seed gives the
same knots on every platform, in Python and in the standalone FMUs, which run the same C code
(core/c/sc_current.c: the knots and their interpolation).

The current is the piecewise-linear interpolation of the knots, a function of absolute time t >= 0 only
(:meth:`GaussMarkovCurrent.value_at`): V(t) = V_j + (t / T - j) (V_{j+1} - V_j), j = floor(t / T). It does
not depend on the communication step h: the plant evaluates it at its communication points t and t + h
and holds the step's acceleration A_c = (V(t + h) - V(t)) / h, so the current is the knot interpolation at
every communication point, continuous, and its acceleration is bounded by the knot slopes. A current
that varies in NED adds two forces to the relative-velocity form (core/plant.py, _relative_terms):
M_A nu_c_dot with nu_c_dot = (R^T A_c - omega x nu_c, 0) (the added mass of the relative motion), and
the Froude-Krylov force of the pressure gradient that accelerates the water, m_d (R^T A_c, r_b x R^T A_c),
m_d = rho V the displaced mass, at the centre of buoyancy. A body held still in water accelerating at
A_c therefore feels (m_d + M_A) A_c (Morison's inertia term, C_M = 1 + C_a). Within a knot interval A_c is
the knot slope (V_{j+1} - V_j) / T, of RMS sigma sqrt(2 (1 - a)) / T ~ sigma sqrt(2 / (tau T)) per component
for T << tau, whatever h (docs/physics.md gives the sizes); the first-order Gauss-Markov path itself is not
differentiable, so sampling it at every step h instead would give an acceleration of RMS
sigma sqrt(2 / (tau h)), growing without bound as h shrinks.
"""

from __future__ import annotations

from dataclasses import dataclass

from . import _plant_c as _c
from .errors import SubcontactError

__all__ = ["Current", "CurrentError", "GaussMarkovCurrent"]


class CurrentError(SubcontactError, ValueError):
    """Invalid current parameter (the message names it)."""


@dataclass(frozen=True)
class Current:
    """V_c = velocity (NED, m/s) plus, if sigma > 0, a Gauss-Markov variation (tau s, sigma m/s, seed)
    sampled at knots every ``interval`` s and interpolated linearly between them."""

    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tau: float = 60.0
    sigma: float = 0.0
    seed: int = 0
    interval: float = 1.0

    def __post_init__(self):
        if len(self.velocity) != 3:
            raise CurrentError(f"current 'velocity' must have 3 components (NED), got {self.velocity!r}")
        for name, val in (("velocity.n", self.velocity[0]), ("velocity.e", self.velocity[1]),
                          ("velocity.d", self.velocity[2]), ("tau", self.tau), ("sigma", self.sigma),
                          ("interval", self.interval)):
            if isinstance(val, bool) or not isinstance(val, (int, float)):
                raise CurrentError(f"current '{name}' must be a finite number, got {val!r}")
        msg = _c.check_current(self.velocity, self.tau, self.sigma, self.interval)   # the values: sc_current_check
        if msg is not None:
            raise CurrentError(f"current {msg}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise CurrentError(f"current 'seed' must be an integer, got {self.seed!r}")
        object.__setattr__(self, "velocity", tuple(float(c) for c in self.velocity))

    @property
    def active(self) -> bool:
        """Whether there is any current (a zero current leaves the plant's equations as without one)."""
        return self.sigma > 0.0 or any(c != 0.0 for c in self.velocity)


class GaussMarkovCurrent:
    """The current's value over time: ``value_at(t)`` (NED, m/s) at absolute time t >= 0 s.

    Holds (in C, sc_current_state) the two knots around the last time asked for and the generator's state,
    and draws the knots forward as time passes (an earlier time restarts from the seed: the value is a
    function of t alone). ``state()`` / ``set_state()`` for FMU get/set state (JSON-safe).
    """

    def __init__(self, current: Current):
        self.current = current
        self._k = _c.CurrentKernel(current.velocity, current.tau, current.sigma, current.interval, current.seed)

    @property
    def value(self) -> tuple[float, float, float]:
        """V(0), the value at the first knot."""
        return self.value_at(0.0)

    def value_at(self, t: float) -> tuple[float, float, float]:
        """V(t): the linear interpolation of the knots at t (s); the constant velocity when sigma = 0."""
        V = self._k.value_at(t)
        if V is None:
            raise CurrentError(f"the current's Gauss-Markov variation is defined for times t >= 0 s, got {t!r}")
        return V

    def over(self, t: float, h: float):
        """(V(t), A_c, V(t + h)) of the step [t, t + h]: the current linear over it, A_c = (V(t + h) - V(t)) / h."""
        r = self._k.over(t, h)
        if r is None:
            raise CurrentError(f"the current's Gauss-Markov variation is defined for times t >= 0 s, got the "
                               f"step [{t!r}, {t!r} + {h!r}]")
        return r

    def state(self) -> dict:
        return {"sc_current_state": self._k.state().hex()}

    def set_state(self, state: dict):
        self._k.set_state(bytes.fromhex(state["sc_current_state"]))
