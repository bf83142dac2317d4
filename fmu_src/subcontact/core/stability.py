"""Sampled force-loop stability bound of the sliding PD under co-simulation (docs/force_loop_bound.md).

With a rigid constraint lambda responds to the thrust within the same instant:
d lambda / d u = -a^T M_v^{-1} / (a^T M_v^{-1} a) (eq. (18)). The part of u_q (34) that is driven by
S_F = int lambda~ dt is  [ (1 + gamma2 mu) I + beta K_d ] J^T S_F  (tanh linearised at 0), so

    G = a^T M_v^{-1} J_v^{-T} [ (1 + gamma2 mu) I + beta K_d ] J^T / (a^T M_v^{-1} a)      [1/s]

is the loop gain from S_F to -lambda. For the paper's wall (J = e_x, r_c = 0) it reduces to
G = 1 + gamma2 mu + beta K_d,x.

The controller samples lambda_k = lambda(x_k, u_{k-1}) (the plant's output at t_k, produced with the
input held over the previous step), and integrates S_F by the right-rectangle rule
S_F,k = S_F,k-1 + h lambda~_k. Linearised:

* Gauss-Seidel (the controller's output reaches the plant in the same step):
      S_F,k = (1 - h G) S_F,k-1 + ...        stable iff h < 2/G, without ringing iff h < 1/G.
* Jacobi (one more step of delay, as libcosim and ecos):
      S_F,k = S_F,k-1 - h G S_F,k-2 + ...    z^2 - z + h G = 0, stable iff h < 1/G,
      real (non-oscillating) roots iff h <= 1/(4G).

G, the bounds and the controller FMUs' warning are computed by the C kernel (core/c/sc_control.c,
sc_force_loop_bound and sc_force_bound_warning), which the standalone controller FMUs compile in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _control_c
from .contact import Wall
from .control import SlidingPDGains
from .vehicle import VehicleParams

__all__ = ["ForceLoopBound", "force_loop_gain", "force_loop_bound", "CompliantForceLoop", "compliant_force_loop",
           "hunt_crossley_linearised"]

ALGORITHMS = ("gauss-seidel", "jacobi")


@dataclass(frozen=True)
class ForceLoopBound:
    G: float              # loop gain, 1/s
    h_max: float          # largest stable communication step, s
    h_no_ringing: float   # largest step without oscillating transients (1/G GS, 1/(4G) Jacobi), s
    algorithm: str

    def message(self, h: float) -> str:
        return (f"communication step {h:.6g} s breaks the sampled force-loop stability bound "
                f"h < {self.h_max:.6g} s ({self.algorithm}, loop gain G = {self.G:.6g} 1/s)")


def _bound(gains: SlidingPDGains, vehicle: VehicleParams | np.ndarray, wall: Wall, q, algorithm: str):
    """(G, h_max, h_no_ringing) from the C kernel (sc_control's sc_force_loop_bound, the formula above), the
    one the standalone controller FMUs run."""
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
    M = vehicle.M_v() if isinstance(vehicle, VehicleParams) else np.asarray(vehicle, dtype=float)
    return _control_c.force_loop_bound(gains, wall, tuple(float(c) for c in M.ravel()),
                                       tuple(float(c) for c in q), ALGORITHMS.index(algorithm))


def force_loop_gain(gains: SlidingPDGains, vehicle: VehicleParams | np.ndarray, wall: Wall, q) -> float:
    """G (1/s) at pose q, the general formula above.

    ``vehicle`` is the plant's parameters, or a 6x6 inertia matrix (a controller that knows only
    M_hat passes diag(M_hat); for the paper's wall the result does not depend on M).
    """
    return _bound(gains, vehicle, wall, q, "gauss-seidel")[0]


def force_loop_bound(gains: SlidingPDGains, vehicle: VehicleParams | np.ndarray, wall: Wall, q,
                     algorithm: str = "gauss-seidel") -> ForceLoopBound:
    G, h_max, h_no_ringing = _bound(gains, vehicle, wall, q, algorithm)
    return ForceLoopBound(G=G, h_max=h_max, h_no_ringing=h_no_ringing, algorithm=algorithm)


# ------------------------------------------------------------------------------------------------
# Generalisation: the controller's own sample period, thruster lag, sensor rate and delay
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SampledForceLoop:
    """The linearised force loop on the base grid t_k = k h (docs/force_loop_bound.md, "Generalised"):

    controller every n_c steps (T_c = n_c h):  S_F <- S_F + T_c y_k,  u = S_F held;
    delivered (e = extra_delay steps later):   w_k = u_{k-e};
    thrusters (time constant T):               x_{k+1} = a x_k + (1 - a) w_k,  a = exp(-h/T)  (T = 0: x_{k+1} = w_k);
    plant (rigid contact):                     lambda~_k = -G x_k;
    force sensor every n_s steps, d samples:   y_k = lambda~ of the sample d samples back, held.

    ``rho``: spectral radius of the monodromy matrix over one common period lcm(n_c, n_s) (stable iff < 1);
    ``gain_margin``: the factor on G at which rho reaches 1 (inf if none below 1e6). Both computed by the C
    kernel (sc_control's sc_sampled_force_loop), as the standalone controller FMUs do.
    """

    G: float
    h: float
    n_c: int
    lag: float
    n_s: int
    sensor_delay: int
    extra_delay: int
    rho: float
    gain_margin: float

    @property
    def stable(self) -> bool:
        return self.rho < 1.0

    @property
    def T_c(self) -> float:
        return self.n_c * self.h

    def describe(self) -> str:
        """The loop and its verdict in words: one text for the scenario check and the controller FMU's
        warning (docs/force_loop_bound.md, "Generalised")."""
        return _control_c.sampled_loop_describe(self.G, self.h, self.lag, self.n_c, self.n_s, self.sensor_delay,
                                                self.extra_delay, self.rho, self.gain_margin)


def sampled_force_loop(G: float, h: float, n_c: int = 1, lag: float = 0.0, n_s: int = 1, sensor_delay: int = 0,
                       extra_delay: int = 0) -> SampledForceLoop:
    """Stability of the generalised sampled force loop (see :class:`SampledForceLoop`).

    With n_c = n_s = 1, no lag and no sensor delay it is the loop of :func:`force_loop_bound`:
    extra_delay = 0 is Gauss-Seidel (root 1 - hG), 1 is Jacobi (z^2 - z + hG).
    """
    for name, val in (("n_c", n_c), ("n_s", n_s), ("sensor_delay", sensor_delay), ("extra_delay", extra_delay)):
        if isinstance(val, bool) or not isinstance(val, int):
            raise ValueError(f"'{name}' must be an integer, got {val!r}")
    # the ranges; rho by Gelfand's formula, the gain margin by bisection: sc_control's sc_sampled_force_loop
    rho, margin = _control_c.sampled_force_loop(float(G), float(h), n_c, float(lag), n_s, sensor_delay, extra_delay)
    return SampledForceLoop(G=G, h=h, n_c=n_c, lag=lag, n_s=n_s, sensor_delay=sensor_delay,
                            extra_delay=extra_delay, rho=rho, gain_margin=margin)


# ------------------------------------------------------------------------------------------------
# The sliding PD's force loop on a compliant wall (docs/contact.md)

@dataclass(frozen=True)
class CompliantForceLoop:
    """Linearised force loop of the sliding PD pressing on a spring-damper wall, one degree of freedom along
    the normal (continuous time, the limit h -> 0 of the sampled loop):

        m x''' + (c + d_h) x'' + (k + G c) x' + G k x = 0          (x: penetration deviation)

    from m x'' = f - lambda - d_h x', lambda = k x + c x', f' = -G (lambda - lambda_d) (the force integral's
    loop gain G of force_loop_gain; the sliding PD has no velocity feedback along the normal, Q removes it).
    Routh-Hurwitz: stable iff (c + d_h)(k + G c) > m G k. ``margin`` = (c + d_h)(k + G c) / (m G k) (> 1:
    stable); ``roots`` of the cubic (1/s); ``zeta`` = c / (2 sqrt(k m)), the wall's damping ratio with the
    vehicle (for G c >> k the condition is zeta > 1/2 - d_h / (2 sqrt(k m)) approximately)."""

    G: float
    m: float
    k: float
    c: float
    d_h: float
    margin: float
    roots: tuple
    zeta: float

    @property
    def stable(self) -> bool:
        return self.margin > 1.0


def compliant_force_loop(G: float, m: float, k: float, c: float, d_h: float = 0.0) -> CompliantForceLoop:
    """The loop above for loop gain G (1/s), effective mass m (kg) along the normal, wall stiffness k (N/m)
    and damping c (N s/m) at the operating point, hydrodynamic damping d_h (N s/m)."""
    for name, val in (("G", G), ("m", m), ("k", k)):
        if not val > 0.0:
            raise ValueError(f"'{name}' must be > 0, got {val!r}")
    if c < 0.0 or d_h < 0.0:
        raise ValueError(f"damping must be >= 0, got c = {c!r}, d_h = {d_h!r}")
    margin = (c + d_h) * (k + G * c) / (m * G * k)
    roots = tuple(complex(r) for r in np.roots([m, c + d_h, k + G * c, G * k]))
    return CompliantForceLoop(G=G, m=m, k=k, c=c, d_h=d_h, margin=margin, roots=roots,
                              zeta=c / (2.0 * float(np.sqrt(k * m))))


def hunt_crossley_linearised(k: float, exponent: float, chi: float, lam0: float) -> tuple[float, float]:
    """(k_lin, c) of the Hunt-Crossley law lambda = k delta^n (1 + chi delta_dot) at rest under the force lam0:
    delta_0 = (lam0 / k)^(1/n), k_lin = n lam0 / delta_0, c = chi lam0 (N/m, N s/m). The damping is
    proportional to the force, not to the stiffness: a stiff wall is lightly damped."""
    delta0 = (lam0 / k) ** (1.0 / exponent)
    return exponent * lam0 / delta0, chi * lam0
