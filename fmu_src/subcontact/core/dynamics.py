"""Free-vehicle dynamics terms of paper eq. (1): M_v v_dot + C_v(v) v + D_v(v) v + g_v(q) = u + F_c^(v).

Conventions follow Fossen (1994, 2011):

* C_v(v) = C_RB(v) + C_A(v), each built from its inertia matrix by the ``m2c`` construction
  (Fossen 2011 Thm. 3.2 / eq. (6.43)); since it is linear in the inertia matrix,
  C_v(v) = m2c(M_v, v):  with (a, b) = M_v v,   C = [[0, -S(a)], [-S(a), -S(b)]].
  C is skew-symmetric, so v^T C_v(v) v = 0 (the paper's passivity property, Sec. 2.1).
* D_v(v) = -diag(X_u, ..., N_r) - diag(X_u|u|, ..., N_r|r|) diag(|v|) (SNAME derivatives < 0).
* g_v(q): weight W at r_g, buoyancy B at r_b (Fossen 2011 eq. (4.6)).

The formulas are in C, ``core/c/sc_dynamics.c``, called through ``subcontact.core._plant_c``. The
``*_vector`` functions return the force 6-tuples on plain floats; the ``*_matrix`` functions assemble numpy
arrays from the same C functions for analysis and tests.
"""

from __future__ import annotations

import numpy as np

from . import _plant_c as _c
from .kinematics import trig_cs

__all__ = [
    "coriolis_vector",
    "damping_vector",
    "restoring_vector",
    "restoring_coefficients",
    "restoring_from_down",
    "coriolis_matrix",
    "damping_matrix",
    "potential_energy",
]

#: C(ab) x for ab = (a, b) = M_v v: (-a x x_2, -a x x_1 - b x x_2); C_v(v) v is coriolis_vector(M_v v, v)
coriolis_vector = _c.coriolis_vector
#: D_v(v) v = -(lin_i + quad_i |v_i|) v_i (diagonal linear + quadratic drag)
damping_vector = _c.damping_vector
#: (W - B, x_g W - x_b B, y_g W - y_b B, z_g W - z_b B): the constants of g_v(q)
restoring_coefficients = _c.restoring_coefficients
#: g_v from its constants and the body-frame "down" direction (d0, d1, d2) = R^T e_z, the third row of R:
#: g_v = -((W - B) d, (r_g W - r_b B) x d), Fossen 2011 eq. (4.6)
restoring_from_down = _c.restoring_from_down
#: U(q) = -W z_G + B z_B (NED, z down), whose gradient mapped to the body frame is g_v(q); z_G = z + (R r_g)_z
#: and z_B = z + (R r_b)_z are the depths of the centres of gravity and buoyancy
potential_energy = _c.potential_energy


def restoring_vector(W: float, B: float, r_g, r_b, phi: float, theta: float) -> tuple[float, ...]:
    """g_v(q), body frame (Fossen 2011 eq. (4.6)): weight W at r_g and buoyancy B at r_b."""
    cph, sph, cth, sth = trig_cs(phi, theta, 0.0)[:4]
    return restoring_from_down(restoring_coefficients(W, B, r_g, r_b), -sth, cth * sph, cth * cph)


def coriolis_matrix(M: np.ndarray, v) -> np.ndarray:
    """C_v(v) = m2c(M_v, v) as a 6x6 array (skew-symmetric): column j is C(M_v v) e_j."""
    ab = _c.mat6_vec([float(x) for x in np.asarray(M, dtype=float).ravel()], [float(x) for x in v])
    return np.column_stack([coriolis_vector(ab, tuple(1.0 if i == j else 0.0 for i in range(6)))
                            for j in range(6)])


def damping_matrix(lin, quad, v) -> np.ndarray:
    """D_v(v) as a 6x6 diagonal array."""
    return np.diag(_c.damping_diagonal(lin, quad, v))
