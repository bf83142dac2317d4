"""Variable tables of our FMUs (registry.py): the public interface (names are stable; see each FMU README).

Pure data (no pythonfmu import): the FMU shells register these variables, the builder writes units,
ranges and dependencies into modelDescription.xml from them, and the master and docs read them.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..core.vehicle import DOF_NAMES

__all__ = ["Var", "Q_NAMES", "V_NAMES", "U_NAMES", "UNITS_SI", "plant_variables",
           "sliding_pd_variables", "pd_variables", "approach_push_variables", "reference_variables",
           "CONTACT_MODE_CODES", "SURFACE_CODES", "PROFILE_CODES", "ALGORITHM_CODES"]

Q_NAMES = ("x", "y", "z", "phi", "theta", "psi")
V_NAMES = ("u", "v", "w", "p", "q", "r")
U_NAMES = ("X", "Y", "Z", "K", "M", "N")
_LIN = ("m", "m", "m", "rad", "rad", "rad")
_VEL = ("m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")
_FRC = ("N", "N", "N", "N.m", "N.m", "N.m")

#: Integer codes of the plant's contact mode parameter.
CONTACT_MODE_CODES = {"bilateral": 0, "unilateral": 1, "none": 2, "compliant": 3}
#: Integer codes of the plant's contact surface parameter (core/contact.py SURFACES).
SURFACE_CODES = {"plane": 0, "pipe": 1, "hull": 2}
#: the contact normal at the contact point: the plant's outputs, the controllers' optional inputs
N_NAMES = ("n.x", "n.y", "n.z")
#: Integer codes of the reference generator's profile kinds.
PROFILE_CODES = {"constant": 0, "step": 1, "smooth_step": 2, "sinusoid": 3, "ramp": 4, "smooth_sinusoid": 5}

#: SI base-unit exponents of every unit used (kg, m, s, rad) for UnitDefinitions.
UNITS_SI = {
    "1": {}, "m": {"m": 1}, "rad": {"rad": 1}, "m/s": {"m": 1, "s": -1}, "rad/s": {"rad": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2}, "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2},
    "kg": {"kg": 1}, "kg.m": {"kg": 1, "m": 1}, "kg.m2": {"kg": 1, "m": 2}, "m3": {"m": 3},
    "kg/m3": {"kg": 1, "m": -3}, "s": {"s": 1}, "1/s": {"s": -1}, "1/s2": {"s": -2},
    "N.s": {"kg": 1, "m": 1, "s": -1},
    "N.s/m": {"kg": 1, "s": -1}, "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.s2/m2": {"kg": 1, "m": -1}, "N.m.s2/rad2": {"kg": 1, "m": 2, "rad": -2},
}


@dataclass(frozen=True)
class Var:
    """One scalar variable. causality: input | output | parameter; type: Real | Integer."""

    name: str
    causality: str
    unit: str | None = "1"          # None: not a Real (no unit)
    start: float = 0.0
    description: str = ""
    type: str = "Real"
    min: float | None = None
    max: float | None = None
    depends_on: tuple[str, ...] = ()   # outputs: the inputs with direct feedthrough
    variability: str | None = None     # a user's FMU: its variability (None: ours, from the causality)


def default_vehicle_file(resources, package: str, preset: str = "rexrov"):
    """The default vehicle's file inside an FMU's resources/ (read from the FMU's own copy, never from a
    package that another FMU imported); the preset name when not running inside an FMU."""
    from pathlib import Path
    if resources:
        p = Path(resources) / package / "vehicles" / f"{preset}.toml"
        if p.is_file():
            return p
    return preset


_TABLES: dict = {}


def variable_table(model: str, make):
    """The variable table of ``model``, made once per process by ``make()``.

    pythonfmu 0.7.0 executes an FMU's shell module again at every fmi2Instantiate (measured: one new
    class object per instance, ~40 KB of resident memory that is never returned), so a cache in the
    shell would be rebuilt, re-reading the vehicle file, per instance; this package module is imported
    once per process.
    """
    if model not in _TABLES:
        _TABLES[model] = make()
    return _TABLES[model]


def fmu_wall_message(exc) -> str:
    """A core WallError message with the FMU's parameter names (n -> wall.n.x/y/z, P -> wall.P, ...)."""
    msg = str(exc)
    for core, fmu in (("'n'", "'wall.n.x', 'wall.n.y', 'wall.n.z'"), ("'P'", "'wall.P'"), ("'D'", "'wall.D'"),
                      ("'d'", "'wall.d'"), ("'mode'", "'wall.mode'"), ("'mu_s'", "'wall.mu_s'"),
                      ("'mu_d'", "'wall.mu_d'"), ("'v_eps'", "'wall.v_eps'"), ("'v_stribeck'", "'wall.v_stribeck'"),
                      ("'k'", "'wall.k'"), ("'exponent'", "'wall.exponent'"),
                      ("'restitution'", "'wall.restitution'"), ("'surface'", "'wall.surface'"),
                      ("'radius'", "'wall.radius'"), ("'semi_axes[", "'wall.semi["),
                      ("'semi_axes'", "'wall.semi.x/y/z'"), ("'center[", "'wall.c["), ("'axis'", "'wall.axis.x/y/z'"),
                      ("'axis[", "'wall.axis[")):
        msg = msg.replace(core, fmu)
    return msg


def _vec(prefix, names, causality, units, desc, starts=None, **kw):
    starts = starts or (0.0,) * len(names)
    return [Var(f"{prefix}.{n}", causality, u, s, f"{desc} ({n})", **kw)
            for n, u, s in zip(names, units, starts)]


def _wall_geometry(wall) -> list[Var]:
    out = []
    out += [Var(f"wall.n.{c}", "parameter", "1", wall.n[i], f"Wall unit normal (NED), {c}; points into free space")
            for i, c in enumerate("xyz")]
    out.append(Var("wall.d", "parameter", "m", wall.d, "Wall offset: the wall is n.p = d"))
    out += [Var(f"wall.r_c.{c}", "parameter", "m", wall.r_c[i], f"Contact point in the body frame, {c}")
            for i, c in enumerate("xyz")]
    return out


def _vehicle_units(name: str) -> str:
    if name in ("mass",):
        return "kg"
    if name == "volume":
        return "m3"
    if name == "rho":
        return "kg/m3"
    if name == "g":
        return "m/s2"
    if name.startswith(("r_g.", "r_b.")):
        return "m"
    if name.startswith("I_o_"):
        return "kg.m2"
    if name.startswith("M_A_"):
        i, j = int(name[4]), int(name[5])
        return "kg" if i <= 3 and j <= 3 else ("kg.m2" if i > 3 and j > 3 else "kg.m")
    dof = name.split(".")[1]
    rot = DOF_NAMES.index(dof) >= 3
    if name.startswith("D_lin."):
        return "N.m.s/rad" if rot else "N.s/m"
    return "N.m.s2/rad2" if rot else "N.s2/m2"


def plant_variables(vehicle, wall) -> list[Var]:
    """SubmarinePlant: input u; outputs q, v, q_dot, lambda, varphi, F_c; vehicle/wall parameters."""
    fb = tuple(f"u.{n}" for n in U_NAMES)
    out: list[Var] = []
    out += _vec("u", U_NAMES, "input", _FRC, "Thrust wrench, body frame")
    out += _vec("q", Q_NAMES, "output", _LIN, "Generalized coordinates, NED position and roll-pitch-yaw")
    out += _vec("v", V_NAMES, "output", _VEL, "Body-frame velocity")
    out += _vec("q_dot", Q_NAMES, "output", _VEL, "Time derivative of q")
    out.append(Var("lambda", "output", "N", 0.0, "Normal contact force; > 0: the wall pushes the vehicle",
                   depends_on=fb))
    out.append(Var("varphi", "output", "m", 0.0, "Constraint value n.(p + R r_c) - d (> 0: off the wall)"))
    out += [Var(f"F_c.{c}", "output", u, 0.0, f"Contact wrench of the wall on the vehicle (normal force and "
                f"friction), NED, {c}", depends_on=fb)
            for c, u in zip(("fx", "fy", "fz", "mx", "my", "mz"), _FRC)]
    out.append(Var("F_t", "output", "N", 0.0, "Friction force magnitude at the contact point", depends_on=fb))
    out.append(Var("slip", "output", "m/s", 0.0, "Slip speed of the contact point along the wall (0 without "
                   "friction)"))
    out += [Var(name, "output", "1", wall.n[i], f"Unit normal of the surface at the contact point (NED, into free "
                f"space), {name[2]}: the direction of the contact force and of J_varphi") for i, name in
            enumerate(N_NAMES)]
    for k, val in vehicle.to_flat().items():
        lo = 0.0 if k in ("mass", "volume", "rho", "g") else None
        hi = 0.0 if k.startswith("D_") else None
        out.append(Var(f"vehicle.{k}", "parameter", _vehicle_units(k), val, f"Vehicle parameter {k} "
                       f"(default: {vehicle.name})", min=lo, max=hi))
    out += _wall_geometry(wall)
    out.append(Var("wall.P", "parameter", "1/s2", wall.P, "Constraint stabilization P of eq. (17)", min=0.0))
    out.append(Var("wall.D", "parameter", "1/s", wall.D, "Constraint stabilization D of eq. (17)", min=0.0))
    out.append(Var("wall.mode", "parameter", "1", CONTACT_MODE_CODES[wall.mode],
                   "Contact mode: 0 bilateral (paper), 1 unilateral, 2 none, 3 compliant (Hunt-Crossley, unilateral)",
                   type="Integer", min=0, max=3))
    out += _vec("q0", Q_NAMES, "parameter", _LIN, "Initial q", starts=(2.0, 0.0, 1.0, 0.0, 0.0, 0.0))
    out += _vec("v0", V_NAMES, "parameter", _VEL, "Initial v")
    out += [
        Var("wall.mu_s", "parameter", "1", wall.mu_s, "Static friction coefficient (0: frictionless wall)", min=0.0),
        Var("wall.mu_d", "parameter", "1", wall.mu_d, "Dynamic friction coefficient (<= wall.mu_s)", min=0.0),
        Var("wall.v_eps", "parameter", "m/s", wall.v_eps, "Friction regularisation velocity", min=0.0),
        Var("wall.v_stribeck", "parameter", "m/s", wall.v_stribeck, "Stribeck velocity of the static-to-dynamic "
            "transition, mu = mu_d + (mu_s - mu_d) / (1 + (s / v_s)^2)", min=0.0),
        Var("wall.k", "parameter", "1", wall.k, "Hunt-Crossley stiffness k (N/m^exponent), wall.mode = 3",
            min=0.0),
        Var("wall.exponent", "parameter", "1", wall.exponent, "Hunt-Crossley exponent n (>= 1)", min=1.0),
        Var("wall.restitution", "parameter", "1", wall.restitution, "Coefficient of restitution of the compliant "
            "contact", min=0.05, max=1.0),
    ]
    out += [Var(f"current.{c}", "parameter", "m/s", 0.0, f"Ocean current velocity, NED, {c}") for c in "ned"]
    out += [
        Var("current.tau", "parameter", "s", 60.0, "Correlation time of the current's Gauss-Markov variation",
            min=0.0),
        Var("current.sigma", "parameter", "m/s", 0.0, "Stationary standard deviation of the current's "
            "Gauss-Markov variation per NED component (0: constant current)", min=0.0),
        Var("current.seed", "parameter", "1", 0, "Seed of the Gauss-Markov variation", type="Integer"),
        Var("current.interval", "parameter", "s", 1.0, "Interval T between the knots of the current's "
            "Gauss-Markov variation (linear between them; > 0)", min=0.0),
    ]
    # the contact surface (docs/physics.md, "Curved contact surfaces") and its normal at the contact point
    out.append(Var("wall.surface", "parameter", "1", SURFACE_CODES[wall.surface],
                   "Contact surface: 0 plane (wall.n, wall.d), 1 pipe (cylinder about the axis through wall.c along "
                   "wall.axis, radius wall.radius, contact outside), 2 hull (sphere about wall.c, radius wall.radius, "
                   "or the ellipsoid about wall.c with the semi-axes wall.semi.*, contact outside)", type="Integer",
                   min=0, max=2))
    out += [Var(f"wall.c.{c}", "parameter", "m", wall.center[i], f"Pipe: a point of its axis; hull: its centre "
                f"(NED), {c}") for i, c in enumerate("xyz")]
    out += [Var(f"wall.axis.{c}", "parameter", "1", wall.axis[i], f"Pipe axis direction (NED, normalised), {c}")
            for i, c in enumerate("xyz")]
    out.append(Var("wall.radius", "parameter", "m", wall.radius, "Pipe or hull radius", min=0.0))
    out += [Var(f"wall.semi.{c}", "parameter", "m", wall.semi_axes[i], f"Hull: the ellipsoid's semi-axis along "
                f"NED {c} (0: wall.radius; three equal: the sphere)", min=0.0) for i, c in enumerate("xyz")]
    return out


def contact_normal_inputs() -> list[Var]:
    """The controllers' optional inputs n.x, n.y, n.z: the plant's contact normal (0, 0, 0: not connected, the
    wall parameter's normal is used)."""
    return [Var(name, "input", "1", 0.0, f"Surface normal at the contact point from the plant (NED), {name[2]}; "
                f"all 0: not connected (wall.n.*)") for name in N_NAMES]


def _controller_io() -> list[Var]:
    ins = []
    ins += _vec("q", Q_NAMES, "input", _LIN, "Measured q")
    ins += _vec("v", V_NAMES, "input", _VEL, "Measured body-frame velocity")
    ins.append(Var("lambda", "input", "N", 0.0, "Measured normal contact force"))
    ins += _vec("q_d", Q_NAMES, "input", _LIN, "Desired q")
    ins += _vec("q_dot_d", Q_NAMES, "input", _VEL, "Desired q_dot")
    ins.append(Var("lambda_d", "input", "N", 0.0, "Desired normal contact force"))
    ins += contact_normal_inputs()
    all_in = tuple(v.name for v in ins)
    outs = []
    outs += _vec("u", U_NAMES, "output", _FRC, "Thrust wrench command, body frame", depends_on=all_in)
    outs += _vec("S_qp", Q_NAMES, "output", _VEL, "Position manifold S_qp, eq. (26)", depends_on=all_in)
    outs.append(Var("S_qF", "output", "N.s", 0.0, "Force manifold S_qF, eq. (29)", depends_on=all_in))
    return ins + outs


def _m_hat(vehicle) -> list[Var]:
    units = ("kg", "kg", "kg", "kg.m2", "kg.m2", "kg.m2")
    return [Var(f"M_hat.{d}", "parameter", u, m, f"Diagonal of M_v used to scale the gains, {d} "
                f"(default: {vehicle.name})", min=0.0)
            for d, u, m in zip(DOF_NAMES, units, vehicle.M_hat())]


#: Integer codes of the controllers' ``expected_algorithm`` parameter.
ALGORITHM_CODES = {"gauss-seidel": 0, "jacobi": 1}


def _timing() -> list[Var]:
    return [Var("expected_step", "parameter", "s", 5e-5,
                "Communication step the importer will use (for the stability-bound check at initialization)",
                min=0.0),
            Var("expected_algorithm", "parameter", "1", ALGORITHM_CODES["jacobi"],
                "Importer's master algorithm for the stability-bound check: 0 Gauss-Seidel (output used in the "
                "same step), 1 Jacobi (one step of delay: libcosim, ecos, most tools)", type="Integer",
                min=0, max=1),
            # the generalised bound (docs/force_loop_bound.md, "Generalised"): the rest of the loop, which the
            # controller cannot see; all at their defaults, the closed-form bound on expected_step applies
            Var("expected_plant_step", "parameter", "s", 0.0,
                "Base (plant) step of the importer's loop when the controller runs slower, at expected_step = "
                "n_c x this (0: the controller runs at the base step)", min=0.0),
            Var("expected_thruster_lag", "parameter", "s", 0.0,
                "Time constant of the thrusters between this controller and the plant (0: none)", min=0.0),
            Var("expected_sensor_period", "parameter", "s", 0.0,
                "Sample period of the contact-force sensor feeding lambda (0: every base step)", min=0.0),
            Var("expected_sensor_delay", "parameter", "1", 0,
                "Delay of the contact-force sensor in samples", type="Integer", min=0)]


def sliding_pd_variables(vehicle, wall, gains) -> list[Var]:
    g = gains
    params = [
        Var("alpha", "parameter", "1/s", g.alpha, "Decay rate of S_dp, eq. (25)", min=0.0),
        Var("beta", "parameter", "1", g.beta, "Force-manifold weight beta, eq. (30)", min=0.0),
        Var("gamma1", "parameter", "1", g.gamma1, "Sign-integral gain gamma1, eq. (32)", min=0.0),
        Var("gamma2", "parameter", "1", g.gamma2, "Sign-integral gain gamma2, eqs. (33)-(34)", min=0.0),
        Var("k_d", "parameter", "1/s", g.k_d, "K_d = k_d diag(M_hat), eq. (34)", min=0.0),
        Var("sigma", "parameter", "1/s", g.sigma, "Position error weight sigma, eq. (24)", min=0.0),
        Var("eta", "parameter", "1/s", g.eta, "Force integral gain eta, eq. (34)", min=0.0),
        Var("mu", "parameter", "1", g.mu, "tanh slope mu, eq. (34)", min=0.0),
    ]
    return _controller_io() + params + _m_hat(vehicle) + _wall_geometry(wall) + _timing()


def pd_variables(vehicle, wall, gains) -> list[Var]:
    g = gains
    params = [
        Var("k_p", "parameter", "1/s2", g.k_p, "K_p = k_p diag(M_hat)", min=0.0),
        Var("k_d", "parameter", "1/s", g.k_d, "K_d = k_d diag(M_hat)", min=0.0),
        Var("sigma", "parameter", "1/s", g.sigma, "sigma of the S_qp diagnostic, eq. (24)", min=0.0),
        Var("alpha", "parameter", "1/s", g.alpha, "alpha of the S_qp diagnostic, eq. (25)", min=0.0),
    ]
    return _controller_io() + params + _m_hat(vehicle) + _wall_geometry(wall) + _timing()


#: the approach-and-push supervisor's own parameters: (name, unit, description), defaults from the core
_SUPERVISOR_VARS = (
    ("k_p_app", "1/s2", "Approach/back-off posture PD: K_p = k_p_app diag(M_hat)"),
    ("k_d_app", "1/s", "Approach/back-off posture PD: K_d = k_d_app diag(M_hat)"),
    ("v_far", "m/s", "Approach speed of the contact point farther than d_slow from the wall"),
    ("v_contact", "m/s", "Approach speed at the wall (plastic impact below ~0.05 m/s)"),
    ("d_slow", "m", "Distance from the wall over which the approach slows from v_far to v_contact"),
    ("lam_on", "N", "Contact detected when lambda > lam_on for n_on consecutive samples"),
    ("n_on", "1", "Samples above lam_on that detect the contact"),
    ("lam_off", "N", "Contact lost when lambda < lam_off for n_off consecutive samples (push mode)"),
    ("n_off", "1", "Samples below lam_off that detect the loss of contact"),
    ("standoff", "m", "Distance from the wall the back-off goes to"),
    ("settle_tol", "m", "Back-off done within settle_tol (m) of the standoff and slower than settle_tol (m/s)"),
    ("t_blend", "s", "Posture reference blend q_s -> q_d after the switch (quintic smooth step)"),
    ("t_force", "s", "Force reference blend lambda_s -> lambda_d after the switch (quintic smooth step)"),
    ("tau_bumpless", "s", "Decay time of the switch offset (bumpless transfer)"),
)


def approach_push_variables(vehicle, wall, gains) -> list[Var]:
    """ApproachPushController: the sliding PD's interface, plus the output ``mode`` and the supervisor's
    parameters (core/supervisor.py)."""
    io = _controller_io()
    all_in = tuple(v.name for v in io if v.causality == "input")
    io.append(Var("mode", "output", "1", 0.0, "Supervisor mode: 0 approach, 1 push (sliding PD), 2 back off",
                  depends_on=all_in))
    sup = [Var(n, "parameter", u, getattr(gains, n), d, min=0.0,
               type="Integer" if n in ("n_on", "n_off") else "Real") for n, u, d in _SUPERVISOR_VARS]
    sliding = [v for v in sliding_pd_variables(vehicle, wall, gains) if v.causality == "parameter"
               and not v.name.startswith(("M_hat.", "wall.", "expected_"))]
    return io + sliding + sup + _m_hat(vehicle) + _wall_geometry(wall) + _timing()


REFERENCE_CHANNELS = Q_NAMES + ("lambda",)


def reference_variables(reference) -> list[Var]:
    """ReferenceGenerator: outputs q_d, q_dot_d, lambda_d; one profile per channel as parameters."""
    outs = []
    outs += _vec("q_d", Q_NAMES, "output", _LIN, "Desired q")
    outs += _vec("q_dot_d", Q_NAMES, "output", _VEL, "Desired q_dot")
    outs.append(Var("lambda_d", "output", "N", 0.0, "Desired normal contact force"))
    params = []
    profiles = tuple(reference.q) + (reference.lam,)
    units = _LIN + ("N",)
    for ch, prof, unit in zip(REFERENCE_CHANNELS, profiles, units):
        p = f"ref.{ch}"
        params += [
            Var(f"{p}.kind", "parameter", "1", PROFILE_CODES[prof.kind],
                "Profile: 0 constant, 1 step, 2 smooth_step, 3 sinusoid, 4 ramp, 5 smooth_sinusoid", type="Integer",
                min=0, max=5),
            Var(f"{p}.value", "parameter", unit, prof.value, "Constant / initial value / offset"),
            Var(f"{p}.amplitude", "parameter", unit, prof.amplitude, "Step height or sinusoid amplitude"),
            Var(f"{p}.t0", "parameter", "s", prof.t0, "Start time of the step / ramp; sinusoid time origin"),
            Var(f"{p}.duration", "parameter", "s", prof.duration, "Duration of smooth_step or ramp", min=0.0),
            Var(f"{p}.period", "parameter", "s", prof.period, "Sinusoid period", min=0.0),
            Var(f"{p}.phase", "parameter", "rad", prof.phase, "Sinusoid phase"),
        ]
    return outs + params


# ------------------------------------------------------------------------------------------------
# Thrusters FMU: commanded wrench -> allocation within limits -> first-order lag -> tau
# ------------------------------------------------------------------------------------------------

#: Integer codes of the Thrusters FMU's ``allocation`` parameter.
ALLOCATION_CODES = {"pinv-clip": 0, "pinv-scale": 1, "lsq": 2}
#: thruster slots of the Thrusters FMU (idle slots: zero column and zero limits)
THRUSTER_SLOTS = 8
_COL_UNITS = ("1", "1", "1", "m", "m", "m")


def thrusters_variables(thrusters, method: str = "lsq", n_slots: int = THRUSTER_SLOTS) -> list[Var]:
    """Thrusters: input u; outputs tau, f, f_cmd, residual, saturated_fraction; per-thruster parameters."""
    fb = tuple(f"u.{n}" for n in U_NAMES)
    out: list[Var] = []
    out += _vec("u", U_NAMES, "input", _FRC, "Commanded body wrench (from the controller)")
    out += _vec("tau", U_NAMES, "output", _FRC, "Delivered body wrench B f (to the plant), SNAME body frame")
    out += [Var(f"f.{i}", "output", "N", 0.0, f"Thrust of thruster {i} after the first-order lag")
            for i in range(n_slots)]
    out += [Var(f"f_cmd.{i}", "output", "N", 0.0, f"Allocated thrust command of thruster {i} (within its limits)",
                depends_on=fb) for i in range(n_slots)]
    out += _vec("residual", U_NAMES, "output", _FRC, "Allocation residual u - B f_cmd (what the limits cut)",
                depends_on=fb)
    out.append(Var("saturated_fraction", "output", "1", 0.0, "Fraction of the active thrusters at a limit",
                   depends_on=fb))
    flat = thrusters.to_flat(n_slots)
    for i in range(n_slots):
        for c, unit in zip(U_NAMES, _COL_UNITS):
            out.append(Var(f"thruster{i}.{c}", "parameter", unit, flat[f"thruster{i}.{c}"],
                           f"Column {i} of the configuration matrix B, {c} per newton of thrust "
                           f"(default: {thrusters.name})"))
        out.append(Var(f"thruster{i}.f_max", "parameter", "N", flat[f"thruster{i}.f_max"],
                       f"Forward thrust limit of thruster {i}", min=0.0))
        out.append(Var(f"thruster{i}.f_min", "parameter", "N", flat[f"thruster{i}.f_min"],
                       f"Reverse thrust limit of thruster {i} (<= 0)", max=0.0))
        out.append(Var(f"thruster{i}.T", "parameter", "s", flat[f"thruster{i}.T"],
                       f"First-order time constant of thruster {i} (0: no lag)", min=0.0))
        out.append(Var(f"thruster{i}.weight", "parameter", "1", 1.0,
                       f"Weight of thruster {i} in the weighted pseudo-inverse / lsq tie-break", min=0.0))
    out += [Var(f"dof_weight.{c}", "parameter", "1", 1.0, f"Weight of the {c} residual in lsq", min=0.0)
            for c in U_NAMES]
    out.append(Var("allocation", "parameter", "1", ALLOCATION_CODES[method],
                   "Allocation: 0 pinv-clip (uuv_simulator), 1 pinv-scale (direction kept), 2 lsq (box-constrained "
                   "least squares)", type="Integer", min=0, max=2))
    out.append(Var("steady_start", "parameter", "1", 0,
                   "1: the thrusters start at the allocation of the initial u (no start-up transient); 0: at 0 N",
                   type="Integer", min=0, max=1))
    return out


# ------------------------------------------------------------------------------------------------
# Sensors FMU: plant outputs -> sampled, delayed, noisy, quantised measurements
# ------------------------------------------------------------------------------------------------

#: the longest delay of a sensor group, samples (the sensors kernel's delay line, core/c/sc_sensors.h)
SENSOR_MAX_DELAY = 255
#: (group, channels, units, default period s, source of the rate) of the Sensors FMU
SENSOR_GROUPS = (
    ("position", tuple(f"q.{n}" for n in Q_NAMES[:3]), _LIN[:3], 0.05, "pose 20 Hz (uuv_simulator default)"),
    ("attitude", tuple(f"q.{n}" for n in Q_NAMES[3:]), _LIN[3:], 0.02, "IMU 50 Hz (uuv_simulator default)"),
    ("velocity", tuple(f"v.{n}" for n in V_NAMES[:3]), _VEL[:3], 0.1, "DVL 10 Hz (Stonefish docs; uuv_simulator 7 Hz)"),
    ("rate", tuple(f"v.{n}" for n in V_NAMES[3:]), _VEL[3:], 0.02, "IMU gyro 50 Hz (uuv_simulator default)"),
    ("force", ("lambda",), ("N",), 0.01, "force/torque sensor 100 Hz (Stonefish docs)"),
)
#: default noise standard deviation and quantum per channel where a source gives one (else 0)
#: (sources: ../shared/reference/actuators-contact-sensors.md, uuv_simulator, gz-sim; sensors_fmu/README.md;
#: "~" marks an assumption that no published source gives)
_POS_XY = (0.01, "~ assumption (no published default: uuv_simulator's pose sensor is ground truth, noise_sigma 0): "
                 "a 1 cm fix near the wall")
_ATT = (0.01, "uuv_simulator default IMU (ADIS16448), orientation_noise 0.01 rad (imu_snippets.xacro)")
_DVL = (0.002, "gz-sim DVL example (examples/worlds/dvl_world.sdf), bottom-tracking noise stddev 0.002 m/s")
_GYRO = (0.0024, "uuv_simulator default IMU (ADIS16448), gyroscope_noise_density 3.394e-4 rad/s/sqrt(Hz) "
                 "x sqrt(50 Hz) at the 50 Hz rate")
SENSOR_DEFAULTS = {
    "lambda": {"noise_std": (0.5, "Stonefish docs F/T example: sigma 0.5 N")},
    "q.x": {"noise_std": _POS_XY},
    "q.y": {"noise_std": _POS_XY},
    "q.z": {"quantum": (0.002, "MS5837-30BA (Bar30) 0.2 mbar resolution, about 2 mm of water"),
            "noise_std": (0.002, "MS5837-30BA (Bar30): 0.2 mbar RMS resolution, about 2 mm of water")},
    "q.phi": {"noise_std": _ATT},
    "q.theta": {"noise_std": _ATT},
    "q.psi": {"noise_std": _ATT},
    "v.u": {"noise_std": _DVL},
    "v.v": {"noise_std": _DVL},
    "v.w": {"noise_std": _DVL},
    "v.p": {"noise_std": _GYRO},
    "v.q": {"noise_std": _GYRO},
    "v.r": {"noise_std": _GYRO},
}


def measured_name(ch: str) -> str:
    """Output name of a measured channel: q.x -> q_m.x, lambda -> lambda_m."""
    head, _, tail = ch.partition(".")
    return f"{head}_m.{tail}" if tail else f"{head}_m"


def sensors_variables() -> list[Var]:
    """Sensors: inputs q, v, lambda (true); outputs q_m, v_m, lambda_m (measured); per-group rates and
    delays, per-channel noise, bias and quantum; seed."""
    ins, outs, params, chan_params = [], [], [], []
    for group, chans, units, period, source in SENSOR_GROUPS:
        for ch, unit in zip(chans, units):
            ins.append(Var(ch, "input", unit, 0.0, f"True value of {ch} (from the plant)"))
        for ch, unit in zip(chans, units):
            outs.append(Var(measured_name(ch), "output", unit, 0.0, f"Measured {ch} ({group} group)",
                            depends_on=(ch,)))
        params.append(Var(f"{group}.period", "parameter", "s", period,
                          f"Sample period of the {group} group (an integer multiple of the communication step; "
                          f"0: every step); default {source}", min=0.0))
        params.append(Var(f"{group}.delay", "parameter", "1", 0, f"Delay of the {group} group in samples",
                          type="Integer", min=0, max=SENSOR_MAX_DELAY))
        for ch, unit in zip(chans, units):
            d = SENSOR_DEFAULTS.get(ch, {})
            for key, what in (("noise_std", "Standard deviation of the Gaussian noise"), ("bias", "Constant bias"),
                              ("quantum", "Quantisation step (0: none)")):
                val, src = d.get(key, (0.0, ""))
                chan_params.append(Var(f"{key}.{ch}", "parameter", unit, val,
                                       f"{what} of {ch}" + (f" (default: {src})" if src else ""),
                                       min=None if key == "bias" else 0.0))
    params.append(Var("seed", "parameter", "1", 1,
                      "Seed of the noise generator (sc_rng: xoshiro256** seeded by splitmix64)", type="Integer",
                      min=0))
    return ins + outs + params + chan_params
