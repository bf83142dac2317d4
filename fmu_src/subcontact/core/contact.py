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

Friction at the contact point (the paper's Sec. 5.3 leaves it out; docs/physics.md). The contact point
moves with v_c = v_1 + omega x r_c (body frame); its slip is the part along the wall,
v_t = v_c - (n_b . v_c) n_b = v_c - varphi_dot n_b, s = |v_t|. The friction force opposes it:

    f_t = -mu(s) |lambda| v_t / sqrt(s^2 + v_eps^2),     moment r_c x f_t   (body frame)      (F1)
    mu(s) = mu_d + (mu_s - mu_d) / (1 + (s / v_s)^2)                                        (F2)

(F2) is Stonefish's Stribeck-like transition (mu(v) = (mu_s - mu_d) / (sigma v^2 + 1) + mu_d, sigma =
1 / v_s^2; Stonefish's sigma = 1000 s^2/m^2 is v_s = 0.0316 m/s); (F1) regularises Coulomb's sign(v_t)
over the velocity v_eps, so the force is a smooth function of the state (no events cross an FMU
boundary). A tangential push F below mu_s |lambda| creeps at s = v_eps F / sqrt((mu lambda)^2 - F^2).

Compliant normal contact (mode "compliant", unilateral): Hunt and Crossley (1975),

    lambda = max(0, k delta^n (1 + chi delta_dot)),   delta = -varphi (penetration)           (HC)

with chi = alpha(e) / v_0 for the impact velocity v_0; alpha(e) solves
(1 - e alpha) = (1 + alpha) exp(-(1 + e) alpha), the exact restitution relation of (HC) for one degree
of freedom (integrate m delta_dot d delta_dot = -k delta^n (1 + chi delta_dot) d delta from v_0 to -e v_0:
the result does not depend on m, k or n). The classic approximation chi = 3 (1 - e) / (2 v_0) is its
limit for e -> 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .kinematics import pose_maps, rotation
from .errors import SubcontactError

try:
    import cython
except ImportError:  # pure Python without Cython installed
    from . import _cython_pure as cython

if cython.compiled:  # the C library's pow: the same libm call as Python's math.pow
    from cython.cimports.libc.math import pow
else:
    from math import pow

__all__ = ["Wall", "WallError", "CONTACT_MODES", "contact_geometry", "contact_geometry_cs", "J_varphi",
           "J_varphi_cs", "J_varphi_normalized", "J_varphi_normalized_cs", "friction_unit_cs",
           "friction_coefficient", "hunt_crossley_cs", "restitution_alpha", "V0_MIN"]

#: "bilateral": the paper's holonomic constraint, always active (lambda of either sign);
#: "unilateral": active only while touching (varphi <= 0) and compressive (lambda >= 0);
#: "none": no wall;
#: "compliant": unilateral, the normal force from the Hunt-Crossley law (HC) instead of the constraint.
CONTACT_MODES = ("bilateral", "unilateral", "none", "compliant")

#: smallest impact velocity used in chi = alpha(e) / v_0 (m/s): a contact that starts at rest is damped
#: as one at 1 mm/s
V0_MIN = 1e-3


class WallError(SubcontactError, ValueError):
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
    #: friction (F1), (F2): static and dynamic coefficients, regularisation velocity v_eps (m/s),
    #: Stribeck velocity v_s (m/s). mu_s = mu_d = 0: no friction (the paper's wall)
    mu_s: float = 0.0
    mu_d: float = 0.0
    v_eps: float = 1.0e-3
    v_stribeck: float = 0.0316
    #: Hunt-Crossley contact (HC), mode "compliant": stiffness k (N/m^n), exponent n, restitution e
    k: float = 1.0e6
    exponent: float = 1.5
    restitution: float = 0.5

    @property
    def friction(self) -> bool:
        """Whether the wall has friction (mu_s > 0 or mu_d > 0)."""
        return self.mu_s > 0.0 or self.mu_d > 0.0

    def __post_init__(self):
        vals = (list(self.n) + [self.d] + list(self.r_c) + [self.P, self.D, self.mu_s, self.mu_d, self.v_eps,
                                                           self.v_stribeck, self.k, self.exponent, self.restitution])
        names = ["n.x", "n.y", "n.z", "d", "r_c.x", "r_c.y", "r_c.z", "P", "D", "mu_s", "mu_d", "v_eps",
                 "v_stribeck", "k", "exponent", "restitution"]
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
        if self.mu_d < 0.0 or self.mu_s < self.mu_d:
            raise WallError(f"friction coefficients must satisfy 'mu_s' >= 'mu_d' >= 0, got mu_s = {self.mu_s}, "
                            f"mu_d = {self.mu_d}")
        for name in ("v_eps", "v_stribeck", "k"):
            if not getattr(self, name) > 0.0:
                raise WallError(f"'{name}' must be > 0, got {getattr(self, name)}")
        if self.exponent < 1.0:
            raise WallError(f"Hunt-Crossley 'exponent' must be >= 1, got {self.exponent}")
        if not 0.05 <= self.restitution <= 1.0:
            raise WallError(f"coefficient of 'restitution' must be within [0.05, 1], got {self.restitution}")
        object.__setattr__(self, "n", tuple(float(c) / norm for c in self.n))
        object.__setattr__(self, "d", float(self.d) / norm)
        object.__setattr__(self, "r_c", tuple(float(c) for c in self.r_c))
        object.__setattr__(self, "P", float(self.P))
        object.__setattr__(self, "D", float(self.D))
        for name in ("mu_s", "mu_d", "v_eps", "v_stribeck", "k", "exponent", "restitution"):
            object.__setattr__(self, name, float(getattr(self, name)))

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


def friction_coefficient(mu_s: float, mu_d: float, inv_vs2: float, s: float) -> float:
    """mu(s) of (F2): mu_d + (mu_s - mu_d) / (1 + s^2 / v_s^2); inv_vs2 = 1 / v_s^2."""
    return mu_d + (mu_s - mu_d) / (1.0 + inv_vs2 * s * s)


def friction_unit_cs(fr, r_c, nb0: float, nb1: float, nb2: float, phid: float, v):
    """The friction wrench per unit normal force, body frame, and the slip speed: (beta_1..6, s).

    beta = (t, r_c x t), t = -mu(s) v_t / sqrt(s^2 + v_eps^2) (F1), (F2); the force is |lambda| beta.
    fr = (mu_s, mu_d, v_eps, 1 / v_s^2); n_b the body-frame normal, phid = varphi_dot = n_b . v_c.
    """
    mu_s: float; mu_d: float; v_eps: float; inv_vs2: float; cx: float; cy: float; cz: float
    v0: float; v1: float; v2: float; w0: float; w1: float; w2: float
    s: float; f: float; t0: float; t1: float; t2: float
    mu_s, mu_d, v_eps, inv_vs2 = fr
    cx, cy, cz = r_c
    v0, v1, v2, w0, w1, w2 = v
    # slip v_t = v_c - varphi_dot n_b, v_c = v_1 + omega x r_c
    st0 = v0 + (w1 * cz - w2 * cy) - phid * nb0
    st1 = v1 + (w2 * cx - w0 * cz) - phid * nb1
    st2 = v2 + (w0 * cy - w1 * cx) - phid * nb2
    s = math.sqrt(st0 * st0 + st1 * st1 + st2 * st2)
    f = -friction_coefficient(mu_s, mu_d, inv_vs2, s) / math.sqrt(s * s + v_eps * v_eps)
    t0, t1, t2 = f * st0, f * st1, f * st2
    return t0, t1, t2, cy * t2 - cz * t1, cz * t0 - cx * t2, cx * t1 - cy * t0, s


def hunt_crossley_cs(k: float, n: float, phi: float, phid: float, chi: float) -> float:
    """lambda of (HC): max(0, k delta^n (1 + chi delta_dot)), delta = -varphi; 0 off the wall."""
    delta: float; lam: float
    if phi >= 0.0:
        return 0.0
    delta = -phi
    lam = k * pow(delta, n) * (1.0 - chi * phid)
    return lam if lam > 0.0 else 0.0


def restitution_alpha(e: float) -> float:
    """alpha(e) > 0 with (1 - e alpha) = (1 + alpha) exp(-(1 + e) alpha): chi = alpha / v_0 in (HC) gives
    the coefficient of restitution e exactly for one degree of freedom (module docstring). 0 for e = 1."""
    if e >= 1.0:
        return 0.0

    def f(a):   # > 0 on (0, root), < 0 on (root, 1/e)
        return math.log1p(-e * a) - math.log1p(a) + (1.0 + e) * a

    lo, hi = 1e-12, (1.0 - 1e-15) / e
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(mid) > 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * hi:
            break
    return 0.5 * (lo + hi)
