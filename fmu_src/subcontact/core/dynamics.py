"""Free-vehicle dynamics terms of paper eq. (1): M_v v_dot + C_v(v) v + D_v(v) v + g_v(q) = u + F_c^(v).

Conventions follow Fossen (1994, 2011):

* C_v(v) = C_RB(v) + C_A(v), each built from its inertia matrix by the ``m2c`` construction
  (Fossen 2011 Thm. 3.2 / eq. (6.43)); since it is linear in the inertia matrix,
  C_v(v) = m2c(M_v, v):  with (a, b) = M_v v,   C = [[0, -S(a)], [-S(a), -S(b)]].
  C is skew-symmetric, so v^T C_v(v) v = 0 (the paper's passivity property, Sec. 2.1).
* D_v(v) = -diag(X_u, ..., N_r) - diag(X_u|u|, ..., N_r|r|) diag(|v|) (SNAME derivatives < 0).
* g_v(q): weight W at r_g, buoyancy B at r_b (Fossen 2011 eq. (4.6)).

The ``*_vector`` functions return the force 6-tuples on plain floats (hot path); the ``*_matrix``
functions return numpy arrays for analysis and tests.
"""

from __future__ import annotations

from math import cos, sin

import numpy as np

from .vehicle import skew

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


def coriolis_vector(Mv, v):
    """C_v(v) v from (a, b) = M_v v: C v = (-a x v_2, -a x v_1 - b x v_2)."""
    a0: float; a1: float; a2: float; b0: float; b1: float; b2: float    # C doubles when compiled
    v0: float; v1: float; v2: float; w0: float; w1: float; w2: float
    a0, a1, a2, b0, b1, b2 = Mv
    v0, v1, v2, w0, w1, w2 = v
    return (
        -(a1 * w2 - a2 * w1),
        -(a2 * w0 - a0 * w2),
        -(a0 * w1 - a1 * w0),
        -(a1 * v2 - a2 * v1) - (b1 * w2 - b2 * w1),
        -(a2 * v0 - a0 * v2) - (b2 * w0 - b0 * w2),
        -(a0 * v1 - a1 * v0) - (b0 * w1 - b1 * w0),
    )


def damping_vector(lin, quad, v):
    """D_v(v) v = -(lin_i + quad_i |v_i|) v_i (diagonal linear + quadratic drag)."""
    l0: float; l1: float; l2: float; l3: float; l4: float; l5: float
    c0: float; c1: float; c2: float; c3: float; c4: float; c5: float
    v0: float; v1: float; v2: float; v3: float; v4: float; v5: float
    l0, l1, l2, l3, l4, l5 = lin
    c0, c1, c2, c3, c4, c5 = quad
    v0, v1, v2, v3, v4, v5 = v
    return (-(l0 + c0 * abs(v0)) * v0, -(l1 + c1 * abs(v1)) * v1, -(l2 + c2 * abs(v2)) * v2,
            -(l3 + c3 * abs(v3)) * v3, -(l4 + c4 * abs(v4)) * v4, -(l5 + c5 * abs(v5)) * v5)


def restoring_coefficients(W: float, B: float, r_g, r_b) -> tuple[float, float, float, float]:
    """(W - B, x_g W - x_b B, y_g W - y_b B, z_g W - z_b B): the constants of g_v(q)."""
    xg, yg, zg = r_g
    xb, yb, zb = r_b
    return W - B, xg * W - xb * B, yg * W - yb * B, zg * W - zb * B


def restoring_vector(W: float, B: float, r_g, r_b, phi: float, theta: float) -> tuple[float, ...]:
    """g_v(q), body frame (Fossen 2011 eq. (4.6)): weight W at r_g and buoyancy B at r_b."""
    cth = cos(theta)
    return restoring_from_down(restoring_coefficients(W, B, r_g, r_b), -sin(theta), cth * sin(phi),
                               cth * cos(phi))


def restoring_from_down(coef, d0: float, d1: float, d2: float):
    """g_v from its constants and the body-frame "down" direction (d0, d1, d2) = R^T e_z
    = (-sin theta, cos theta sin phi, cos theta cos phi), the third row of R (hot path):
    g_v = -( (W - B) d, (r_g W - r_b B) x d ), i.e. Fossen 2011 eq. (4.6)."""
    WB: float; xw: float; yw: float; zw: float
    WB, xw, yw, zw = coef
    return (
        -WB * d0,
        -WB * d1,
        -WB * d2,
        -(yw * d2 - zw * d1),
        -(zw * d0 - xw * d2),
        -(xw * d1 - yw * d0),
    )


def potential_energy(W: float, B: float, r_g, r_b, q) -> float:
    """U(q) whose gradient, mapped to the body frame, is g_v(q): U = -W z_G + B z_B (NED, z down).

    z_G = z + (R r_g)_z and z_B = z + (R r_b)_z are the depths of the centres of gravity and buoyancy.
    """
    phi, theta = q[3], q[4]
    # third row of R: (-s(theta), c(theta) s(phi), c(theta) c(phi))
    r3 = (-sin(theta), cos(theta) * sin(phi), cos(theta) * cos(phi))
    zG = q[2] + sum(a * b for a, b in zip(r3, r_g))
    zB = q[2] + sum(a * b for a, b in zip(r3, r_b))
    return -W * zG + B * zB


def coriolis_matrix(M: np.ndarray, v) -> np.ndarray:
    """C_v(v) = m2c(M_v, v) as a 6x6 array (skew-symmetric)."""
    v = np.asarray(v, dtype=float)
    ab = M @ v
    Sa, Sb = skew(ab[0:3]), skew(ab[3:6])
    C = np.zeros((6, 6))
    C[0:3, 3:6] = -Sa
    C[3:6, 0:3] = -Sa
    C[3:6, 3:6] = -Sb
    return C


def damping_matrix(lin, quad, v) -> np.ndarray:
    """D_v(v) as a 6x6 diagonal array."""
    return np.diag([-(l + c * abs(x)) for l, c, x in zip(lin, quad, v)])
