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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .contact import Wall, J_varphi_normalized, contact_geometry
from .control import SlidingPDGains
from .kinematics import J_v_matrix
from .vehicle import VehicleParams

__all__ = ["ForceLoopBound", "force_loop_gain", "force_loop_bound"]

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


def force_loop_gain(gains: SlidingPDGains, vehicle: VehicleParams | np.ndarray, wall: Wall, q) -> float:
    """G (1/s) at pose q, the general formula above.

    ``vehicle`` is the plant's parameters, or a 6x6 inertia matrix (a controller that knows only
    M_hat passes diag(M_hat); for the paper's wall the result does not depend on M).
    """
    M = vehicle.M_v() if isinstance(vehicle, VehicleParams) else np.asarray(vehicle, dtype=float)
    M_inv = np.linalg.inv(M)
    _, _, a, _ = contact_geometry(wall, q, (0.0,) * 6)
    a = np.array(a)
    J = np.array(J_varphi_normalized(wall, q))
    Jv_inv_T = np.linalg.inv(J_v_matrix(q)).T
    K = (1.0 + gains.gamma2 * gains.mu) * np.eye(6) + gains.beta * np.diag(gains.K_d)
    return float(a @ M_inv @ Jv_inv_T @ K @ J / (a @ M_inv @ a))


def force_loop_bound(gains: SlidingPDGains, vehicle: VehicleParams | np.ndarray, wall: Wall, q,
                     algorithm: str = "gauss-seidel") -> ForceLoopBound:
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
    G = force_loop_gain(gains, vehicle, wall, q)
    gs = algorithm == "gauss-seidel"
    h_max = (2.0 if gs else 1.0) / G
    # ringing-free: root 1 - hG >= 0 (Gauss-Seidel); real roots of z^2 - z + hG, hG <= 1/4 (Jacobi)
    h_no_ringing = (1.0 if gs else 0.25) / G
    return ForceLoopBound(G=G, h_max=h_max, h_no_ringing=h_no_ringing, algorithm=algorithm)
