"""Rigid planar wall: holonomic constraint and its Jacobians (paper Sec. 2.2-2.3).

The wall is the plane { p : n . p = d } with unit normal n (NED) pointing into free space.
A body-fixed contact point r_c (body frame; the paper takes r_c = 0) gives the constraint

    varphi(q) = n . (p + R r_c) - d          varphi > 0: free side, varphi = 0: on the wall   (6), (48)

Sign convention for lambda (stated once, used everywhere): **lambda > 0 means the wall pushes the
vehicle (compression)**. The force of the wall on the vehicle is lambda n (NED), applied at the
contact point. The paper's case is n = (1, 0, 0), d = 2: varphi = x - 2 (eq. (48)).

Body-frame contact wrench direction (the paper's J_R^T J_phi+^T, eq. (10)):

    a(q) = (n_b, r_c x n_b),  n_b = R^T n,      F_c^(v) = a lambda,   varphi_dot = a^T v   (8)

The q-space constraint Jacobian is J_varphi = a^T J_v (eq. (8): varphi_dot = J_varphi q_dot).
With r_c = 0, ||J_varphi|| = 1 and a = J_R^T J_varphi^T exactly as in the paper. With r_c != 0 the
paper's normalisation of J_varphi (a row in mixed position/angle coordinates) is not a physical wrench;
we keep F_c^(0) = (n lambda, (R r_c) x n lambda), so lambda stays the normal force magnitude
(||force part of F_c|| = |lambda|), and the controller uses the normalised J_varphi for its
projector Q (eq. (20)) as the paper prescribes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .kinematics import pose_maps, rotation

__all__ = ["Wall", "WallError", "CONTACT_MODES", "contact_geometry", "contact_geometry_cs", "J_varphi",
           "J_varphi_cs", "J_varphi_normalized", "J_varphi_normalized_cs"]

#: "bilateral": the paper's holonomic constraint, always active (lambda of either sign);
#: "unilateral": active only while touching (varphi <= 0) and compressive (lambda >= 0);
#: "none": no wall.
CONTACT_MODES = ("bilateral", "unilateral", "none")


class WallError(ValueError):
    """Invalid wall or constraint-stabilization parameters (the message names the parameter)."""


@dataclass(frozen=True)
class Wall:
    """Plane n.p = d (NED), body contact point r_c, constraint stabilization P, D (eq. (17)).

    n is normalised on construction (d scaled with it); a zero or non-finite normal is an error.
    """

    n: tuple[float, float, float] = (1.0, 0.0, 0.0)
    d: float = 2.0
    r_c: tuple[float, float, float] = (0.0, 0.0, 0.0)
    P: float = 9.0e6
    D: float = 36.0e3
    mode: str = "bilateral"

    def __post_init__(self):
        vals = list(self.n) + [self.d] + list(self.r_c) + [self.P, self.D]
        names = ["n.x", "n.y", "n.z", "d", "r_c.x", "r_c.y", "r_c.z", "P", "D"]
        for name, val in zip(names, vals):
            if not isinstance(val, (int, float)) or isinstance(val, bool) or not math.isfinite(val):
                raise WallError(f"wall parameter '{name}' must be a finite number, got {val!r}")
        scale = max(abs(float(c)) for c in self.n)   # scaled first: |n|^2 of [1e200, 0, 0] overflows
        norm = scale * math.sqrt(sum((float(c) / scale) ** 2 for c in self.n)) if scale > 0.0 else 0.0
        if norm < 1e-12:
            raise WallError(f"wall normal 'n' must be non-zero, got {tuple(self.n)}")
        if self.P < 0.0:
            raise WallError(f"constraint stabilization 'P' must be >= 0 (1/s^2), got {self.P}")
        if self.D < 0.0:
            raise WallError(f"constraint stabilization 'D' must be >= 0 (1/s), got {self.D}")
        if self.mode not in CONTACT_MODES:
            raise WallError(f"contact 'mode' must be one of {', '.join(CONTACT_MODES)}, got {self.mode!r}")
        object.__setattr__(self, "n", tuple(float(c) / norm for c in self.n))
        object.__setattr__(self, "d", float(self.d) / norm)
        object.__setattr__(self, "r_c", tuple(float(c) for c in self.r_c))
        object.__setattr__(self, "P", float(self.P))
        object.__setattr__(self, "D", float(self.D))

    def eigenvalues(self):
        """Roots of s^2 + D s + P = 0, the constraint-error dynamics (17): a pair of complex numbers."""
        disc = complex(self.D * self.D - 4.0 * self.P) ** 0.5
        return ((-self.D + disc) / 2.0, (-self.D - disc) / 2.0)


def contact_geometry(wall: Wall, q, v, R=None):
    """(varphi, varphi_dot, a, adot_v) at (q, v); R = rotation(q) may be passed if already known.

    varphi = n.(p + R r_c) - d; a = (n_b, r_c x n_b); varphi_dot = a^T v;
    adot_v = (d a/dt)^T v = -(omega x n_b) . (v_1 + omega x r_c)   (from n_b_dot = -omega x n_b).
    """
    if R is None:
        R = rotation(q[3], q[4], q[5])
    phi, phid, a0, a1, a2, a3, a4, a5, adv = contact_geometry_cs(wall.n, wall.d, wall.r_c, q[0], q[1], q[2],
                                                                 v, R)
    return phi, phid, (a0, a1, a2, a3, a4, a5), adv


def contact_geometry_cs(n, d: float, r_c, x: float, y: float, z: float, v, R):
    """contact_geometry on plain numbers: (varphi, varphi_dot, a_1..a_6, adot_v) from the wall's n, d,
    r_c, the position (x, y, z), v and R (row-major 9-tuple) - the plant's per-stage hot path."""
    # typed locals: C doubles when the module is compiled (docs/performance.md), plain floats otherwise
    r0: float; r1: float; r2: float; r3: float; r4: float; r5: float; r6: float; r7: float; r8: float
    nx: float; ny: float; nz: float; cx: float; cy: float; cz: float
    v0: float; v1: float; v2: float; w0: float; w1: float; w2: float
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
    nx, ny, nz = n
    cx, cy, cz = r_c
    # n_b = R^T n
    nb0 = r0 * nx + r3 * ny + r6 * nz
    nb1 = r1 * nx + r4 * ny + r7 * nz
    nb2 = r2 * nx + r5 * ny + r8 * nz
    # r_c x n_b
    m0 = cy * nb2 - cz * nb1
    m1 = cz * nb0 - cx * nb2
    m2 = cx * nb1 - cy * nb0
    # n.(R r_c) = n_b . r_c
    varphi = nx * x + ny * y + nz * z + nb0 * cx + nb1 * cy + nb2 * cz - d
    v0, v1, v2, w0, w1, w2 = v
    varphi_dot = nb0 * v0 + nb1 * v1 + nb2 * v2 + m0 * w0 + m1 * w1 + m2 * w2
    # omega x n_b and v_1 + omega x r_c
    o0 = w1 * nb2 - w2 * nb1
    o1 = w2 * nb0 - w0 * nb2
    o2 = w0 * nb1 - w1 * nb0
    s0 = v0 + (w1 * cz - w2 * cy)
    s1 = v1 + (w2 * cx - w0 * cz)
    s2 = v2 + (w0 * cy - w1 * cx)
    adot_v = -(o0 * s0 + o1 * s1 + o2 * s2)
    return varphi, varphi_dot, nb0, nb1, nb2, m0, m1, m2, adot_v


def J_varphi(wall: Wall, q, RT=None) -> tuple[float, ...]:
    """Constraint Jacobian d varphi / d q (eq. (8)), a 6-tuple: J_varphi = a^T J_v(q).

    Position part n; angle part (r_c x n_b)^T T^{-1}(phi, theta).
    RT: (R, T) = kinematics.pose_maps(q[3], q[4], q[5]) if the caller already has them.
    """
    if RT is None:
        RT = pose_maps(q[3], q[4], q[5])
    return J_varphi_cs(wall.n, wall.d, wall.r_c, RT[0], RT[1])


def J_varphi_cs(n, d: float, r_c, R, T):
    """J_varphi on plain numbers, from the wall's n, d, r_c and R, T (row-major 9-tuples)."""
    a0: float; a1: float; a2: float; m0: float; m1: float; m2: float; adv: float; phi: float; phid: float
    cph: float; sph: float; sth: float; cth_sph: float; cth_cph: float
    phi, phid, a0, a1, a2, m0, m1, m2, adv = contact_geometry_cs(n, d, r_c, 0.0, 0.0, 0.0,
                                                                 (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), R)
    # cos(phi) = T[4], sin(phi) = -T[5]; third row of R: (-sin(theta), cos(theta) sin(phi), cos(theta) cos(phi))
    cph, sph = T[4], -T[5]
    sth, cth_sph, cth_cph = -R[6], R[7], R[8]
    # row vector (m0, m1, m2) times T^{-1} = [[1, 0, -sth], [0, cph, cth sph], [0, -sph, cth cph]]
    return (
        n[0], n[1], n[2],
        m0,
        m1 * cph - m2 * sph,
        -m0 * sth + m1 * cth_sph + m2 * cth_cph,
    )


def J_varphi_normalized(wall: Wall, q, RT=None) -> tuple[float, ...]:
    """J = J_varphi / ||J_varphi||, the normalised Jacobian of eq. (9) used in Q = I - J^T J (20)."""
    if RT is None:
        RT = pose_maps(q[3], q[4], q[5])
    return J_varphi_normalized_cs(wall.n, wall.d, wall.r_c, RT[0], RT[1])


def J_varphi_normalized_cs(n, d: float, r_c, R, T):
    """J_varphi_normalized on plain numbers (see J_varphi_cs)."""
    j0: float; j1: float; j2: float; j3: float; j4: float; j5: float; norm: float
    j0, j1, j2, j3, j4, j5 = J_varphi_cs(n, d, r_c, R, T)
    norm = math.sqrt(j0 * j0 + j1 * j1 + j2 * j2 + j3 * j3 + j4 * j4 + j5 * j5)
    return j0 / norm, j1 / norm, j2 / norm, j3 / norm, j4 / norm, j5 / norm
