"""The constrained vehicle as a system x_dot = f(t, x, u, params) and its communication-step stepper.

State x = (q, v), 12 floats: q = (x, y, z, phi, theta, psi) NED, v = (u, v, w, p, q, r) body frame.
Input u: body-frame thrust wrench (X, Y, Z in N; K, M, N in N m), held over a step.

Right-hand side (paper eqs. (1), (2), (10), (18)):

    q_dot = J_v(q)^{-1} v
    M_v v_dot = u - h_v(q, v) + a(q) lambda,          h_v = C_v(v) v + D_v(v) v + g_v(q)
    lambda = [a^T M_v^{-1} a]^{-1} ( a^T M_v^{-1} (h_v - u) - adot^T v - D varphi_dot - P varphi )   (18)

With lambda from (18) the constraint error obeys varphi'' + D varphi' + P varphi = 0 (17) exactly,
whatever u is. Its roots are s = -252 and -35748 1/s for the paper's P = 9e6, D = 36e3: the system is
stiff in one direction only, and that direction's motion is known in closed form.

Stepper ("constraint-split RK4", derivation in docs/stepper.md): over a step the constraint error
e(tau) = (varphi, varphi_dot) is the closed-form solution of (17) from its value at the step start;
the stabilisation term -D varphi_dot - P varphi in (18) is replaced by the known function
g(tau) = e_1''(tau). What remains is the ideal constrained dynamics plus a known forcing: not stiff.
Classical RK4 integrates it; substeps are shortened only while a constraint mode is excited
(resolution kappa/|s| per significant mode). At the next step the constraint error is measured
again from the state, so integration drift decays through (17) exactly as the paper intends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .contact import Wall, contact_geometry
from .dynamics import coriolis_vector, damping_vector, restoring_coefficients, restoring_from_down
from .kinematics import pose_maps, q_dot_from_v, rotation
from .vehicle import VehicleParams, skew

__all__ = ["Plant", "StepperOptions", "ConstraintErrorSolution"]


@dataclass(frozen=True)
class StepperOptions:
    """Numerical options of :meth:`Plant.step`.

    kappa: substep resolution of an excited constraint mode, h_sub <= kappa / |s_i|.
    force_tol: a constraint mode whose contribution to lambda is below this (N) is not resolved.
    h_max: largest RK4 substep (s); the accuracy against Radau is established up to 1e-2 s.
    max_substeps: safety cap on substeps per communication step.
    """

    kappa: float = 0.2
    force_tol: float = 1e-9
    h_max: float = 1e-2
    max_substeps: int = 100000


class ConstraintErrorSolution:
    """Closed-form solution e(tau) of e1'' + D e1' + P e1 = 0 from e(0) = (e1, e2) (eq. (17))."""

    __slots__ = ("kind", "s", "c", "P", "D", "rates")

    def __init__(self, P: float, D: float, e1: float, e2: float):
        self.P, self.D = P, D
        disc = D * D - 4.0 * P
        scale = max(D * D, 4.0 * P, 1e-300)
        if P == 0.0 and D == 0.0:
            self.kind, self.s, self.c, self.rates = "free", (), (e1, e2), ()
        elif disc > 1e-12 * scale:
            r = math.sqrt(disc)
            s1, s2 = (-D + r) / 2.0, (-D - r) / 2.0
            c2 = (e2 - s1 * e1) / (s2 - s1)
            c1 = e1 - c2
            self.kind, self.s, self.c = "real", (s1, s2), (c1, c2)
            self.rates = (abs(s1), abs(s2))
        elif disc < -1e-12 * scale:
            sig, om = -D / 2.0, math.sqrt(-disc) / 2.0
            self.kind, self.s, self.c = "complex", (sig, om), (e1, (e2 - sig * e1) / om)
            self.rates = (math.sqrt(P),)
        else:
            s = -D / 2.0
            self.kind, self.s, self.c = "repeated", (s,), (e1, e2 - s * e1)
            self.rates = (abs(s),)

    def at(self, tau: float) -> tuple[float, float]:
        """(e1, e2) = (varphi, varphi_dot) at tau."""
        k = self.kind
        if k == "real":
            s1, s2 = self.s
            c1, c2 = self.c
            x1, x2 = c1 * math.exp(s1 * tau), c2 * math.exp(s2 * tau)
            return x1 + x2, s1 * x1 + s2 * x2
        if k == "complex":
            sig, om = self.s
            c1, c2 = self.c
            ex, co, si = math.exp(sig * tau), math.cos(om * tau), math.sin(om * tau)
            e1 = ex * (c1 * co + c2 * si)
            return e1, sig * e1 + ex * om * (-c1 * si + c2 * co)
        if k == "repeated":
            (s,) = self.s
            c1, c2 = self.c
            ex = math.exp(s * tau)
            return (c1 + c2 * tau) * ex, (c2 + s * (c1 + c2 * tau)) * ex
        e1, e2 = self.c
        return e1 + e2 * tau, e2

    def forcing(self, tau: float) -> float:
        """g(tau) = e1''(tau) = -D e2 - P e1: the stabilisation term of (18) along the solution."""
        e1, e2 = self.at(tau)
        return -self.D * e2 - self.P * e1

    def mode_strengths(self, tau: float) -> list[tuple[float, float]]:
        """[(|contribution to e1''| in m/s^2, rate |s| in 1/s)] per mode at tau."""
        k = self.kind
        if k == "real":
            (s1, s2), (c1, c2) = self.s, self.c
            return [(abs(c1 * s1 * s1) * math.exp(s1 * tau), -s1),
                    (abs(c2 * s2 * s2) * math.exp(s2 * tau), -s2)]
        if k in ("complex", "repeated"):
            e1, e2 = self.at(tau)
            return [(self.P * abs(e1) + self.D * abs(e2), self.rates[0])]
        return []


def _mat6_vec(M, v0, v1, v2, v3, v4, v5) -> tuple[float, ...]:
    """M v for a row-major 36-tuple M (plain floats: ~30x faster than a 6x6 numpy product)."""
    return (
        M[0] * v0 + M[1] * v1 + M[2] * v2 + M[3] * v3 + M[4] * v4 + M[5] * v5,
        M[6] * v0 + M[7] * v1 + M[8] * v2 + M[9] * v3 + M[10] * v4 + M[11] * v5,
        M[12] * v0 + M[13] * v1 + M[14] * v2 + M[15] * v3 + M[16] * v4 + M[17] * v5,
        M[18] * v0 + M[19] * v1 + M[20] * v2 + M[21] * v3 + M[22] * v4 + M[23] * v5,
        M[24] * v0 + M[25] * v1 + M[26] * v2 + M[27] * v3 + M[28] * v4 + M[29] * v5,
        M[30] * v0 + M[31] * v1 + M[32] * v2 + M[33] * v3 + M[34] * v4 + M[35] * v5,
    )


class Plant:
    """Constrained 6-DOF vehicle (paper Sec. 2). Pure: no FMI, no I/O, no hidden state (the memo of the
    last state's u-independent terms, see ``_state_terms``, never changes a result).

    ``rhs(x, u)`` is f(x, u); ``step(x, u, h)`` advances one communication step with u held;
    ``contact_force(x, u)`` is lambda (N, > 0: the wall pushes the vehicle); ``outputs(x, u)`` is
    everything the FMU reports at (x, u) from one evaluation of the pose.

    Hot path: plain floats, every pose-dependent map (R, T) computed once per state and passed on, and
    the constants precomputed here: M_v, M_v^{-1}, the restoring-force constants and the constant factor
    of the constraint direction, a = A n_b with A = [I; S(r_c)] (6x3), so w = M_v^{-1} a = (M_v^{-1} A) n_b.
    """

    def __init__(self, vehicle: VehicleParams, wall: Wall | None = None,
                 options: StepperOptions | None = None):
        self.vehicle = vehicle
        self.wall = wall if wall is not None else Wall()
        self.options = options if options is not None else StepperOptions()
        M = vehicle.M_v()
        self.M = M
        self.M_inv = np.linalg.inv(M)
        self._M = tuple(float(x) for x in M.ravel())
        self._Mi = tuple(float(x) for x in self.M_inv.ravel())
        self._gcoef = restoring_coefficients(vehicle.weight, vehicle.buoyancy, vehicle.r_g, vehicle.r_b)
        self._lin, self._quad = vehicle.damping_linear, vehicle.damping_quadratic
        A = np.vstack([np.eye(3), skew(self.wall.r_c)])
        self._MiA = tuple(float(x) for x in (self.M_inv @ A).ravel())
        self._P, self._D = self.wall.P, self.wall.D
        self._mode = self.wall.mode
        self._last = None   # memo of _state_terms for the last state tuple

    # ------------------------------------------------------------------------------------------
    def _state_terms(self, x):
        """The parts of f(x, u) that do not depend on u: (x, (R, T), q_dot, h_v, constraint terms),
        h_v = C_v(v) v + D_v(v) v + g_v(q) (paper eq. (1)), q_dot = J_v^{-1} v (2).

        Memoised for the last state *tuple* (immutable; compared by identity): a master asks for the
        outputs at x_k with the old input and then steps from x_k with the new one, so the second call
        reuses the first's pose, drag, Coriolis and constraint terms. The result is the same either way.
        """
        last = self._last
        if last is not None and last[0] is x:
            return last
        RT = pose_maps(x[3], x[4], x[5])
        R = RT[0]
        v = x[6:12]
        v0, v1, v2, v3, v4, v5 = v
        c = coriolis_vector(_mat6_vec(self._M, v0, v1, v2, v3, v4, v5), v)
        d = damping_vector(self._lin, self._quad, v)
        g = restoring_from_down(self._gcoef, R[6], R[7], R[8])
        h_v = (c[0] + d[0] + g[0], c[1] + d[1] + g[1], c[2] + d[2] + g[2],
               c[3] + d[3] + g[3], c[4] + d[4] + g[4], c[5] + d[5] + g[5])
        terms = (x, RT, q_dot_from_v(x, v, RT), h_v, self._constraint_terms(x, R))
        if type(x) is tuple:
            self._last = terms
        return terms

    def _constraint_terms(self, x, R):
        """(varphi, varphi_dot, a, adot_v, w = M^-1 a, m_a = a^T M^-1 a) at x; R = R(q)."""
        phi, phid, a, adv = contact_geometry(self.wall, x, x[6:12], R)
        n0, n1, n2 = a[0], a[1], a[2]
        W = self._MiA
        w = (W[0] * n0 + W[1] * n1 + W[2] * n2, W[3] * n0 + W[4] * n1 + W[5] * n2,
             W[6] * n0 + W[7] * n1 + W[8] * n2, W[9] * n0 + W[10] * n1 + W[11] * n2,
             W[12] * n0 + W[13] * n1 + W[14] * n2, W[15] * n0 + W[16] * n1 + W[17] * n2)
        m_a = a[0] * w[0] + a[1] * w[1] + a[2] * w[2] + a[3] * w[3] + a[4] * w[4] + a[5] * w[5]
        return phi, phid, a, adv, w, m_a

    def _rhs(self, terms, u, forcing, active: bool):
        """(x_dot, lambda) from the state terms of x (``_state_terms``), the input and the contact decision.

        M_v v_dot = u - h_v + a lambda with lambda from (18): v_dot = acc + w lambda, acc = M_v^{-1}(u - h_v).
        """
        _, _, qd, h_v, con = terms
        acc = _mat6_vec(self._Mi, u[0] - h_v[0], u[1] - h_v[1], u[2] - h_v[2],
                        u[3] - h_v[3], u[4] - h_v[4], u[5] - h_v[5])
        if not active:
            return qd + acc, 0.0
        phi, phid, a, adv, w, m_a = con
        g = (-self._D * phid - self._P * phi) if forcing is None else forcing
        lam = (-(a[0] * acc[0] + a[1] * acc[1] + a[2] * acc[2] + a[3] * acc[3] + a[4] * acc[4]
                 + a[5] * acc[5]) - adv + g) / m_a
        return qd + (
            acc[0] + w[0] * lam, acc[1] + w[1] * lam, acc[2] + w[2] * lam,
            acc[3] + w[3] * lam, acc[4] + w[4] * lam, acc[5] + w[5] * lam,
        ), lam

    def rhs(self, x, u, forcing: float | None = None, active: bool | None = None):
        """f(x, u): returns (x_dot as a 12-tuple, lambda).

        forcing: if given, the value g of the stabilisation term -D varphi_dot - P varphi in (18)
        (the constraint-split stepper passes the closed-form value); otherwise it is computed from x.
        active: whether the constraint acts; default: by the contact mode at x (bilateral: always).
        """
        if active is None:
            active = self._is_active(x, u)
        return self._rhs(self._state_terms(x), u, forcing, active)

    def _is_active(self, x, u) -> bool:
        mode = self._mode
        if mode == "bilateral":
            return True
        if mode == "none":
            return False
        if self.constraint_error(x)[0] > 0.0:
            return False
        _, lam = self.rhs(x, u, active=True)
        return lam >= 0.0

    def contact_force(self, x, u) -> float:
        """lambda at (x, u), eq. (18) (0 when the constraint is inactive)."""
        return self.rhs(x, u)[1]

    def constraint_error(self, x) -> tuple[float, float]:
        """(varphi, varphi_dot) at x."""
        phi, phid, _, _ = contact_geometry(self.wall, x, x[6:12])
        return phi, phid

    def contact_wrench_inertial(self, x, lam: float, R=None) -> tuple[float, ...]:
        """F_c^(0) = (n lambda, (R r_c) x n lambda), the wall's wrench on the vehicle in NED (eq. (9))."""
        nx, ny, nz = self.wall.n
        if R is None:
            R = rotation(x[3], x[4], x[5])
        cx, cy, cz = self.wall.r_c
        rx = R[0] * cx + R[1] * cy + R[2] * cz
        ry = R[3] * cx + R[4] * cy + R[5] * cz
        rz = R[6] * cx + R[7] * cy + R[8] * cz
        return (nx * lam, ny * lam, nz * lam,
                (ry * nz - rz * ny) * lam, (rz * nx - rx * nz) * lam, (rx * ny - ry * nx) * lam)

    def outputs(self, x, u):
        """(q_dot, lambda, varphi, F_c^(0)) at (x, u): the same numbers as q_dot_from_v,
        contact_force, constraint_error and contact_wrench_inertial, from one evaluation of the pose."""
        terms = self._state_terms(x)
        xdot, lam = self._rhs(terms, u, None, self._is_active(x, u))
        return xdot[:6], lam, terms[4][0], self.contact_wrench_inertial(x, lam, terms[1][0])

    # ------------------------------------------------------------------------------------------
    def step(self, x, u, h: float) -> tuple[float, ...]:
        """Advance x over one communication step of length h with u held (constraint-split RK4)."""
        if not h > 0.0:
            raise ValueError(f"step size h must be > 0, got {h!r}")
        active = self._is_active(x, u)
        x = tuple(x)
        opts = self.options
        if not active:
            sol = None
        else:
            e1, e2, _, _, _, m_a = self._state_terms(x)[4]
            sol = ConstraintErrorSolution(self._P, self._D, e1, e2)
            # mode strength in lambda units (N): |e1'' contribution| / m_a
            tol = opts.force_tol * m_a
        tau = 0.0
        n = 0
        while tau < h:
            hs = h - tau
            if sol is not None:
                for strength, rate in sol.mode_strengths(tau):
                    if strength > tol:
                        hs = min(hs, opts.kappa / rate)
            hs = min(hs, opts.h_max)
            if h - tau - hs < 1e-12 * h:  # avoid a sliver of a last substep
                hs = h - tau
            x = self._rk4(x, u, tau, hs, sol, active)
            tau = h if hs == h - tau else tau + hs
            n += 1
            if n > opts.max_substeps:
                raise RuntimeError(f"plant stepper exceeded {opts.max_substeps} substeps in a step of {h} s")
        if sol is not None:
            x = self._project(x, *sol.at(h))
        return x

    def _project(self, x, e1: float, e2: float):
        """Put (varphi, varphi_dot) on their closed-form values e(h), in the M_v metric.

        The quadrature error of the forcing acts on v along w = M_v^{-1} a (and on q along
        J_v^{-1} w); correcting along those directions removes it without touching the motion
        the constraint does not see: v += w (e2 - a.v)/m_a, q += J_v^{-1} w (e1 - varphi)/m_a.
        """
        RT = pose_maps(x[3], x[4], x[5])
        phi, phid, a, adv, w, m_a = self._constraint_terms(x, RT[0])
        dq = (e1 - phi) / m_a
        wq = q_dot_from_v(x, w, RT)
        q = tuple([qi + dq * wi for qi, wi in zip(x[:6], wq)])
        # velocity correction at the corrected pose (a depends on q)
        xq = q + x[6:12]
        phi, phid, a, adv, w, m_a = self._constraint_terms(xq, rotation(q[3], q[4], q[5]))
        dv = (e2 - phid) / m_a
        return q + tuple([vi + dv * wi for vi, wi in zip(x[6:12], w)])

    def _rk4(self, x, u, tau, hs, sol, active):
        """One classical RK4 substep [tau, tau + hs] of the split system (forcing g(tau) known)."""
        if sol is None:
            g1 = g2 = g4 = None
        else:
            g1, g2, g4 = sol.forcing(tau), sol.forcing(tau + 0.5 * hs), sol.forcing(tau + hs)
        rhs, terms = self._rhs, self._state_terms
        hh = 0.5 * hs
        k1 = rhs(terms(x), u, g1, active)[0]
        y = [a + hh * b for a, b in zip(x, k1)]
        k2 = rhs(terms(y), u, g2, active)[0]
        y = [a + hh * b for a, b in zip(x, k2)]
        k3 = rhs(terms(y), u, g2, active)[0]
        y = [a + hs * b for a, b in zip(x, k3)]
        k4 = rhs(terms(y), u, g4, active)[0]
        h6 = hs / 6.0
        return tuple([a + h6 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)])
