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

The equations and the stepper are in C, ``core/c/sc_plant.c`` (with sc_kinematics, sc_dynamics,
sc_contact), called through ``subcontact.core._plant_c``; the standalone plant FMU compiles the same files.
sc_plant_derive derives the plant's constants (M_v, M_v^{-1}, ...) from the vehicle, wall, current and options
into the kernel's parameter struct, for this module as for the standalone FMU; this module offers the Python API.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _plant_c as _c
from .contact import V0_MIN, Wall, restitution_alpha
from .current import Current
from .vehicle import VehicleParams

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


#: kinds of root pair of s^2 + D s + P = 0 (ConstraintErrorSolution.kind; SC_CERR_* in sc_contact.h)
FREE, REAL, COMPLEX, REPEATED = 0, 1, 2, 3

#: closed-form solution e(tau) of e1'' + D e1' + P e1 = 0 from e(0) = (e1, e2) (eq. (17)):
#: ConstraintErrorSolution(P, D, e1, e2) with .at(tau) -> (e1, e2), .forcing(tau) = e1''(tau),
#: .max_substep(tau, tol, kappa), and the attributes kind, s1, s2, c1, c2, rate (sc_cerr)
ConstraintErrorSolution = _c.ConstraintErrorSolution

#: flags of the plant's extra terms (SC_FRICTION, SC_CURRENT, SC_COMPLIANT in sc_plant.h)
FRICTION, CURRENT, COMPLIANT = 1, 2, 4
#: contact mode codes of sc_plant_params.mode (the FMU parameter wall.mode)
_MODE_CODES = {"bilateral": 0, "unilateral": 1, "none": 2, "compliant": 3}


class Plant:
    """Constrained 6-DOF vehicle (paper Sec. 2). Pure: no FMI, no I/O, no hidden state.

    ``rhs(x, u)`` is f(x, u); ``step(x, u, h)`` advances one communication step with u held;
    ``contact_force(x, u)`` is lambda (N, > 0: the wall pushes the vehicle); ``outputs(x, u)`` is
    everything the FMU reports at (x, u) from one evaluation of the pose.

    Beyond the paper (docs/physics.md): friction at the contact point (Wall.mu_s, mu_d, v_eps,
    v_stribeck), the compliant Hunt-Crossley contact (Wall.mode = "compliant") and an ocean current
    (``current``). What varies over a run, the current's value and the impact damping chi of (HC), is the
    environment ``env`` = (V_c,N, V_c,E, V_c,D, chi) that the caller holds and passes per step
    (:meth:`environment`); by default the constant current and the chi of an impact at V0_MIN.

    ``kernel`` (subcontact.core._plant_c.PlantKernel) holds the constants in C: M_v, M_v^{-1}, the
    restoring-force constants and the constant factor of the constraint direction, a = A n_b with
    A = [I; S(r_c)] (6x3), so w = M_v^{-1} a = (M_v^{-1} A) n_b.
    """

    def __init__(self, vehicle: VehicleParams, wall: Wall | None = None,
                 options: StepperOptions | None = None, current: Current | None = None):
        self.vehicle = vehicle
        self.wall = wall if wall is not None else Wall()
        self.options = options if options is not None else StepperOptions()
        self.current = current if current is not None else Current()
        wall = self.wall
        cur = self.current
        opts = self.options
        #: the plant's constants in C (sc_plant_derive: M_RB, M_v, restoring constants, flags, alpha(e), ...)
        self.kernel = _c.PlantKernel.from_config(
            mass=vehicle.mass, volume=vehicle.volume, rho=vehicle.rho, g=vehicle.g, r_g=vehicle.r_g,
            r_b=vehicle.r_b, inertia=[c for row in vehicle.inertia for c in row],
            added_mass=[c for row in vehicle.added_mass for c in row], damping_linear=vehicle.damping_linear,
            damping_quadratic=vehicle.damping_quadratic, n=wall.n, d=wall.d, r_c=wall.r_c, P=wall.P, D=wall.D,
            mode=_MODE_CODES[wall.mode], surface=wall.surface_code, surf_c=wall.center, surf_axis=wall.axis,
            surf_radius=wall.radius, surf_semi=wall.semi_axes, mu_s=wall.mu_s, mu_d=wall.mu_d, v_eps=wall.v_eps,
            v_stribeck=wall.v_stribeck, k=wall.k, exponent=wall.exponent, restitution=wall.restitution,
            current_velocity=cur.velocity, current_tau=cur.tau, current_sigma=cur.sigma,
            current_interval=cur.interval, current_seed=cur.seed, kappa=opts.kappa, force_tol=opts.force_tol,
            h_max=opts.h_max, max_substeps=opts.max_substeps)
        #: M_v and M_v^{-1} (6x6): the kernel's, sc_plant_derive's Gauss-Jordan inverse (one derivation for the
        #: Python core and the standalone FMU)
        self.M = np.array(self.kernel.M).reshape(6, 6)
        self.M_inv = np.array(self.kernel.Mi).reshape(6, 6)
        self.flags = self.kernel.flags
        self.alpha = restitution_alpha(wall.restitution)
        self._mode = wall.mode
        #: whether the constraint acts when that does not depend on the state (bilateral: always; none and
        #: compliant: never, the compliant force is not a constraint); None: unilateral, decided per state
        self.constant_active = {"bilateral": True, "none": False, "compliant": False}.get(wall.mode)
        #: the default environment: the constant current, the chi of an impact at V0_MIN, no acceleration
        self.default_env = self.current.velocity + (self.alpha / V0_MIN, 0.0, 0.0, 0.0)

    # ------------------------------------------------------------------------------------------
    def environment(self, x=None, current=None, chi: float | None = None, accel=None) -> tuple[float, ...]:
        """env for a step from x: (V_c (NED, m/s), chi, A_c (NED, m/s^2)), 7 numbers.

        current: the current's value now (default: the constant one). chi: the Hunt-Crossley damping
        held from the previous step (:meth:`step_env` sets it at each impact, from the speed at the
        contact instant), else the default, that of a contact starting at rest (V0_MIN). accel: the current's
        acceleration over the step, (V_c(t + h) - V_c(t)) / h for a current linear between the
        communication points (default 0: constant). x is not used (kept for callers that pass it).
        """
        V = self.current.velocity if current is None else tuple(float(c) for c in current)
        if chi is None:
            chi = self.default_env[3]
        A = (0.0, 0.0, 0.0) if accel is None else tuple(float(c) for c in accel)
        return V + (float(chi),) + A

    def _env(self, env):
        """The 7-number environment from env (None: the default; a 4-tuple (V_c, chi): no acceleration)."""
        if env is None:
            return self.default_env
        env = tuple(env)
        return env + (0.0, 0.0, 0.0) if len(env) == 4 else env

    def rhs(self, x, u, forcing: float | None = None, active: bool | None = None, env=None,
            h: float | None = None):
        """f(x, u): returns (x_dot as a 12-tuple, lambda).

        forcing: if given, the value g of the stabilisation term -D varphi_dot - P varphi in (18)
        (the constraint-split stepper passes the closed-form value); otherwise it is computed from x.
        active: whether the constraint acts; default: by the contact mode at x (bilateral: always;
        unilateral: with the tolerance of contact.varphi_tolerance for the communication step h, None
        before any step).
        """
        E = self._env(env)
        if active is None:
            active = self.kernel.is_active(E, x, u, h)
        f = self.kernel.xdot(E, x, u, 0.0 if forcing is None else forcing, forcing is not None, active)
        return f[:12], f[12]

    def is_active(self, x, u, env=None, h: float | None = None) -> bool:
        """Whether the constraint acts at (x, u): bilateral always; unilateral while the contact point is on
        the wall within the rounding that a kept contact can accumulate (contact.varphi_tolerance, for the
        communication step h) and the contact force is compressive."""
        return self.kernel.is_active(self._env(env), x, u, h)

    def contact_force(self, x, u, env=None, h: float | None = None) -> float:
        """lambda at (x, u), eq. (18) or (HC) (0 when the contact is inactive; h as in :meth:`rhs`)."""
        return self.rhs(x, u, env=env, h=h)[1]

    def constraint_error(self, x) -> tuple[float, float]:
        """(varphi, varphi_dot) at x."""
        return self.kernel.constraint_error(x)[:2]

    def contact_normal(self, x) -> tuple[float, float, float]:
        """The surface's unit normal (NED) at the contact point of x (the plant FMU's n.x, n.y, n.z)."""
        return self.kernel.normal(x)

    def contact_wrench_inertial(self, x, lam: float, R=None) -> tuple[float, ...]:
        """F_c^(0): the wall's wrench on the vehicle in NED, (n lambda, (R r_c) x n lambda) (eq. (9)),
        plus the friction (F1) at the contact point if the wall has friction. R: rotation(q) if known."""
        if R is not None and not self.flags & FRICTION and self.wall.surface == "plane":
            return _c.wrench_R(self.wall.n, self.wall.r_c, R, lam)
        return self.kernel.contact_out(x, lam)[:6]

    def outputs(self, x, u, env=None, h: float | None = None):
        """(q_dot, lambda, varphi, F_c^(0), friction force magnitude, slip speed) at (x, u): the same
        numbers as q_dot_from_v, contact_force, constraint_error and contact_wrench_inertial (h: the
        communication step just taken, for the unilateral contact's tolerance; None before any)."""
        o = self.kernel.outputs(self._env(env), x, u, None, h)
        return o[0:6], o[6], o[7], o[8:14], o[14], o[15]

    def step_outputs(self, x, u, h: float) -> tuple[float, ...]:
        """:meth:`step` and :meth:`outputs` at the new state (u held, the default environment) in one call,
        flat: x(t + h) (12), q_dot (6), lambda, varphi, F_c^(0) (6), friction force magnitude, slip speed:
        28 numbers, the plant FMU's output order. The outputs are NaN when x(t + h) is not finite."""
        if not h > 0.0:
            raise ValueError(f"step size h must be > 0, got {h!r}")
        return self.kernel.step_outputs(self.default_env, x, u, h)

    # ------------------------------------------------------------------------------------------
    def step_env(self, x, u, h: float, env=None):
        """(x(t + h), env'): :meth:`step`, and the environment to hold after it. In the compliant mode an
        impact within the step (varphi from > 0 to <= 0) is located in time, and env' carries its
        Hunt-Crossley damping chi = alpha(e) / max(v_0, V0_MIN), v_0 the normal approach speed of the
        contact point at the contact instant (so the restitution does not depend on h); otherwise
        env' = env."""
        if not h > 0.0:
            raise ValueError(f"step size h must be > 0, got {h!r}")
        E = self._env(env)
        r = self.kernel.step_chi(E, x, u, h)
        return r[:12], E[:3] + (r[12],) + E[4:]

    def step(self, x, u, h: float, env=None) -> tuple[float, ...]:
        """Advance x over one communication step of length h with u (and env) held (constraint-split RK4)."""
        if not h > 0.0:
            raise ValueError(f"step size h must be > 0, got {h!r}")
        return self.kernel.step(self._env(env), x, u, h)
