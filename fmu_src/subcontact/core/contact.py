"""The contact surface: holonomic constraint and its Jacobians (paper Sec. 2.2-2.3).

The surface is the paper's plane (the default, below), a pipe (cylinder, contact outside) or a hull (sphere
or ellipsoid, contact outside): ``Wall.surface``. For every surface varphi is the signed distance of the contact point
from the surface, so a(q), F_c^(v) = a lambda and varphi_dot = a^T v keep the plane's form with n the unit
normal at the contact point, and adot^T v gains the curvature term (R v_c)^T H (R v_c), H the Hessian of the
distance (docs/physics.md, "Curved contact surfaces", (S1)-(S9)).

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

The formulas are in C, ``core/c/sc_contact.c`` (called through ``subcontact.core._plant_c``); this module
holds the wall's parameters, their validation, and the Python API on plain floats.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from . import _plant_c as _c
from .errors import SubcontactError
from .kinematics import pose_maps, rotation

__all__ = ["Wall", "WallError", "CONTACT_MODES", "SURFACES", "contact_geometry", "surface_geometry",
           "contact_normal", "contact_geometry_cs", "J_varphi",
           "J_varphi_cs", "J_varphi_normalized", "J_varphi_normalized_cs", "friction_unit_cs",
           "friction_coefficient", "hunt_crossley_cs", "restitution_alpha", "varphi_tolerance", "V0_MIN",
           "VARPHI_ROUNDINGS"]

#: "bilateral": the paper's holonomic constraint, always active (lambda of either sign);
#: "unilateral": active only while touching (varphi <= varphi_tolerance) and compressive (lambda >= 0);
#: "none": no wall;
#: "compliant": unilateral, the normal force from the Hunt-Crossley law (HC) instead of the constraint.
CONTACT_MODES = ("bilateral", "unilateral", "none", "compliant")

#: contact surfaces, in the order of their codes (the FMU parameter wall.surface; SC_SURFACE_* in sc_contact.h):
#: "plane" {p : n.p = d}; "pipe": the cylinder of radius `radius` about the axis through `center` along
#: `axis`, contact outside; "hull": the sphere of radius `radius` about `center`, or the ellipsoid about
#: `center` with the semi-axes `semi_axes` along NED x, y, z (each 0: `radius`), contact outside
SURFACES = ("plane", "pipe", "hull")

#: smallest impact velocity used in chi = alpha(e) / v_0 (m/s): a contact that starts at rest is damped
#: as one at 1 mm/s (SC_V0_MIN)
V0_MIN = _c.V0_MIN

#: roundings in the longest chain of the computed varphi (contact_geometry_cs): R's entries from the trig
#: values (up to 5), n_b = R^T n (3 more), n_b r_c (1), the sum of the 7 terms of varphi (6), and the
#: stored position's own half ulp (1) (SC_VARPHI_ROUNDINGS)
VARPHI_ROUNDINGS = _c.VARPHI_ROUNDINGS


class WallError(SubcontactError, ValueError):
    """Invalid wall or constraint-stabilization parameters (the message names the parameter)."""


@dataclass(frozen=True)
class Wall:
    """Plane n.p = d (NED), or a pipe or hull (``surface``); body contact point r_c, constraint
    stabilization P, D (eq. (17)).

    n is normalised on construction (d scaled with it); a zero or non-finite normal is an error. Pipe:
    ``center`` a point of its axis, ``axis`` its direction (normalised), ``radius``; hull: ``center``,
    ``radius`` and ``semi_axes``, the ellipsoid's semi-axes along NED x, y, z (each 0, the default: ``radius``;
    three equal: the sphere of that radius). n and d are not used by a pipe or hull (the controller's fallback
    J_varphi when it is not given the plant's contact normal).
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
    #: the contact surface (SURFACES) and a pipe's or hull's geometry (NED, m)
    surface: str = "plane"
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (0.0, 1.0, 0.0)
    radius: float = 1.0
    semi_axes: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def surface_code(self) -> int:
        """The surface's code (the FMU parameter wall.surface)."""
        return SURFACES.index(self.surface)

    @property
    def surface_spec(self) -> tuple:
        """(code, n, d, center, axis, radius, semi_axes): the kernel's surface (sc_surface_init)."""
        return (self.surface_code, self.n, self.d, self.center, self.axis, self.radius, self.semi_axes)

    @property
    def hull_semi_axes(self) -> tuple[float, float, float]:
        """The hull's semi-axes along NED x, y, z (m), each 0 of ``semi_axes`` replaced by ``radius``."""
        return tuple(s if s > 0.0 else self.radius for s in self.semi_axes)  # type: ignore[return-value]

    @property
    def ellipsoid(self) -> bool:
        """A hull whose semi-axes differ (an ellipsoid; equal ones are the sphere)."""
        return self.surface == "hull" and len(set(self.hull_semi_axes)) > 1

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
        unit = _c.wall_normalize(tuple(float(c) for c in self.n), float(self.d)) if len(self.n) == 3 else None
        if unit is None:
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
        if self.surface not in SURFACES:
            raise WallError(f"contact 'surface' must be one of {', '.join(SURFACES)}, got {self.surface!r}")
        geo = list(self.center) + list(self.axis) + [self.radius]
        for name, val in zip(["center[0]", "center[1]", "center[2]", "axis[0]", "axis[1]", "axis[2]", "radius"],
                             geo):
            if not isinstance(val, (int, float)) or isinstance(val, bool) or not math.isfinite(val):
                raise WallError(f"wall parameter '{name}' must be a finite number, got {val!r}")
        if len(self.center) != 3 or len(self.axis) != 3:
            raise WallError(f"wall 'center' and 'axis' must have 3 entries, got {tuple(self.center)}, "
                            f"{tuple(self.axis)}")
        if not self.radius > 0.0:
            raise WallError(f"wall 'radius' must be > 0 (m), got {self.radius}")
        if len(self.semi_axes) != 3:
            raise WallError(f"hull 'semi_axes' must have 3 entries, got {tuple(self.semi_axes)}")
        for i, val in enumerate(self.semi_axes):
            if not isinstance(val, (int, float)) or isinstance(val, bool) or not math.isfinite(val) or val < 0.0:
                raise WallError(f"hull 'semi_axes[{i}]' must be a finite number >= 0 (m; 0: the radius), got "
                                f"{val!r}")
        axis_unit = _c.wall_normalize(tuple(float(c) for c in self.axis), 0.0)
        if axis_unit is None and self.surface == "pipe":
            raise WallError(f"pipe 'axis' must be non-zero, got {tuple(self.axis)}")
        if self.exponent < 1.0:
            raise WallError(f"Hunt-Crossley 'exponent' must be >= 1, got {self.exponent}")
        if not 0.05 <= self.restitution <= 1.0:
            raise WallError(f"coefficient of 'restitution' must be within [0.05, 1], got {self.restitution}")
        object.__setattr__(self, "n", unit[0])
        object.__setattr__(self, "d", unit[1])
        object.__setattr__(self, "r_c", tuple(float(c) for c in self.r_c))
        object.__setattr__(self, "center", tuple(float(c) for c in self.center))
        object.__setattr__(self, "axis", axis_unit[0] if axis_unit is not None else (0.0, 1.0, 0.0))
        object.__setattr__(self, "radius", float(self.radius))
        object.__setattr__(self, "semi_axes", tuple(float(c) for c in self.semi_axes))
        object.__setattr__(self, "P", float(self.P))
        object.__setattr__(self, "D", float(self.D))
        for name in ("mu_s", "mu_d", "v_eps", "v_stribeck", "k", "exponent", "restitution"):
            object.__setattr__(self, name, float(getattr(self, name)))

    def eigenvalues(self):
        """Roots of s^2 + D s + P = 0, the constraint-error dynamics (17): a pair of complex numbers."""
        return _c.constraint_roots(self.P, self.D)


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


def surface_geometry(wall: Wall, q, v, R=None):
    """(varphi, varphi_dot, a, adot_v, n) at (q, v) for any surface (S1)-(S5): n the unit normal (NED) at
    the contact point p + R r_c, a = (n_b, r_c x n_b), adot_v = -(omega x n_b) . v_c + (R v_c)^T H (R v_c).
    The plane: the numbers of contact_geometry, n the wall's normal."""
    if R is None:
        R = rotation(q[3], q[4], q[5])
    g = _c.surface_geometry_cs(wall.surface_spec, wall.r_c, q[0], q[1], q[2], v, R)
    return g[0], g[1], g[2:8], g[8], g[9:12]


def contact_normal(wall: Wall, q) -> tuple[float, float, float]:
    """The unit normal (NED) of the surface at the contact point of q (the plant's outputs n.x, n.y, n.z)."""
    return surface_geometry(wall, q, (0.0,) * 6)[4]


#: contact_geometry on plain numbers: (varphi, varphi_dot, a_1..a_6, adot_v) from the wall's n, d, r_c, the
#: position (x, y, z), v and R (row-major 9-tuple)
contact_geometry_cs = _c.contact_geometry_cs


def varphi_tolerance(wall: Wall, q, h: float | None = None) -> float:
    """The largest varphi (m) that is still contact in the unilateral mode: active iff varphi <= this
    and lambda >= 0 (docs/physics.md, "Unilateral contact: when is the body on the wall").

    delta = VARPHI_ROUNDINGS u S bounds the rounding of the computed varphi, u = 2^-53 and S the sum of
    the magnitudes entering it, |n_x x| + |n_y y| + |n_z z| + |r_c| + |d| (|n_b . r_c| <= |r_c|). Held on
    the wall, each communication step injects up to delta while the stabilisation (17) restores only
    1 - rho of what is there, rho = exp(sigma h), sigma the slowest root's real part (-252 1/s for the
    paper's P, D): the error of a contact kept stays within delta / (1 - rho). h = None (no step taken
    yet): delta. Without position stabilisation (P = 0, sigma = 0) nothing restores varphi: delta.
    """
    if wall.surface != "plane":
        return _c.surface_tolerance(wall.surface_spec, wall.r_c, wall.P, wall.D, q, h)
    return _c.varphi_tolerance(wall.n, wall.d, wall.r_c, wall.P, wall.D, q, h)


def J_varphi(wall: Wall, q, RT=None) -> tuple[float, ...]:
    """Constraint Jacobian d varphi / d q (eq. (8)), a 6-tuple: J_varphi = a^T J_v(q).

    Position part n; angle part (r_c x n_b)^T T^{-1}(phi, theta).
    RT: (R, T) = kinematics.pose_maps(q[3], q[4], q[5]) if the caller already has them.
    """
    if RT is None:
        RT = pose_maps(q[3], q[4], q[5])
    return J_varphi_cs(wall.n, wall.d, wall.r_c, RT[0], RT[1])


#: J_varphi on plain numbers, from the wall's n, d, r_c and R, T (row-major 9-tuples): position part n,
#: angle part (r_c x n_b)^T T^{-1}
J_varphi_cs = _c.J_varphi_cs


def J_varphi_normalized(wall: Wall, q, RT=None) -> tuple[float, ...]:
    """J = J_varphi / ||J_varphi||, the normalised Jacobian of eq. (9) used in Q = I - J^T J (20)."""
    if RT is None:
        RT = pose_maps(q[3], q[4], q[5])
    return J_varphi_normalized_cs(wall.n, wall.d, wall.r_c, RT[0], RT[1])


#: J_varphi_normalized on plain numbers (see J_varphi_cs)
J_varphi_normalized_cs = _c.J_varphi_normalized_cs
#: mu(s) of (F2): mu_d + (mu_s - mu_d) / (1 + s^2 / v_s^2), arguments (mu_s, mu_d, 1 / v_s^2, s)
friction_coefficient = _c.friction_coefficient
#: the friction wrench per unit normal force, body frame, and the slip speed: (beta_1..6, s), beta = (t, r_c x t),
#: t = -mu(s) v_t / sqrt(s^2 + v_eps^2) (F1), (F2); arguments (fr, r_c, n_b (3), varphi_dot, v),
#: fr = (mu_s, mu_d, v_eps, 1 / v_s^2); the force is |lambda| beta
friction_unit_cs = _c.friction_unit_cs
#: lambda of (HC): max(0, k delta^n (1 + chi delta_dot)), delta = -varphi; 0 off the wall; arguments
#: (k, n, varphi, varphi_dot, chi)
hunt_crossley_cs = _c.hunt_crossley_cs


def restitution_alpha(e: float) -> float:
    """alpha(e) > 0 with (1 - e alpha) = (1 + alpha) exp(-(1 + e) alpha): chi = alpha / v_0 in (HC) gives
    the coefficient of restitution e exactly for one degree of freedom (module docstring). 0 for e = 1."""
    return _c.restitution_alpha(e)
