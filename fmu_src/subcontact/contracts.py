"""Role contracts (docs/interfaces.md): what an FMU needs to take the plant, controller or reference
role in a scenario's system, and what the runner gives it.

* ``required``: variables the FMU must have, with causality and unit (the default system connects
  them, and the results are summarized from them);
* ``optional``: connected or recorded only when the FMU has them;
* ``parameters``: the scenario's values the runner sets **only when the FMU has a variable of that
  name** (so a controller without ``alpha`` or ``wall.d`` is fine).

:func:`check_contract` compares an FMU's own modelDescription with a role's contract.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .fmu_glue.specs import Q_NAMES, U_NAMES, UNITS_SI, V_NAMES

__all__ = ["Signal", "Contract", "CONTRACTS", "check_contract", "ROLE_NAMES"]

_LIN = ("m", "m", "m", "rad", "rad", "rad")
_VEL = ("m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")
_FRC = ("N", "N", "N", "N.m", "N.m", "N.m")


@dataclass(frozen=True)
class Signal:
    name: str
    causality: str
    unit: str
    description: str = ""


def _vec(prefix, names, causality, units, desc):
    return tuple(Signal(f"{prefix}.{n}", causality, u, f"{desc} ({n})") for n, u in zip(names, units))


@dataclass(frozen=True)
class Contract:
    role: str
    summary: str
    required: tuple[Signal, ...]
    optional: tuple[Signal, ...]
    parameters: tuple[tuple[str, str], ...]      # (name or pattern, what the runner sets)


CONTRACTS = {
    "plant": Contract(
        "plant", "the vehicle in contact: thrust in, motion and contact force out",
        required=(_vec("u", U_NAMES, "input", _FRC, "thrust wrench, body frame")
                  + _vec("q", Q_NAMES, "output", _LIN, "NED position and roll-pitch-yaw")
                  + _vec("v", V_NAMES, "output", _VEL, "body-frame velocity")
                  + (Signal("lambda", "output", "N", "normal contact force, > 0 when the wall pushes"),)),
        optional=(_vec("q_dot", Q_NAMES, "output", _VEL, "time derivative of q")
                  + (Signal("varphi", "output", "m", "constraint value (> 0: off the wall)"),)),
        parameters=(("vehicle.<name>", "[vehicle] preset and overrides (VehicleParams.to_flat names)"),
                    ("wall.n.x, wall.n.y, wall.n.z, wall.d", "[wall] normal and offset"),
                    ("wall.r_c.x, wall.r_c.y, wall.r_c.z", "[wall] contact_point (body frame)"),
                    ("wall.P, wall.D, wall.mode", "[wall] P, D, mode (0 bilateral, 1 unilateral, 2 none)"),
                    ("q0.<x..psi>, v0.<u..r>", "[initial] position, attitude, velocity"))),
    "controller": Contract(
        "controller", "the control law: measurements and references in, thrust out",
        required=(_vec("q", Q_NAMES, "input", _LIN, "measured q")
                  + _vec("u", U_NAMES, "output", _FRC, "thrust wrench command, body frame")),
        optional=(_vec("v", V_NAMES, "input", _VEL, "measured body-frame velocity")
                  + (Signal("lambda", "input", "N", "measured contact force"),)
                  + _vec("q_d", Q_NAMES, "input", _LIN, "desired q")
                  + _vec("q_dot_d", Q_NAMES, "input", _VEL, "desired q_dot")
                  + (Signal("lambda_d", "input", "N", "desired contact force"),)
                  + _vec("S_qp", Q_NAMES, "output", _VEL, "position manifold (recorded)")
                  + (Signal("S_qF", "output", "N.s", "force manifold (recorded)"),
                     Signal("mode", "output", "1", "supervisor mode, 0 approach 1 push 2 back off (recorded)"))),
        parameters=(("M_hat.<x..psi>", "diagonal of the vehicle's inertia M_v (gain scaling)"),
                    ("wall.n.x, wall.n.y, wall.n.z, wall.d, wall.r_c.*", "[wall] geometry"),
                    ("expected_step", "experiment.step [s]"),
                    ("expected_algorithm", "experiment.algorithm: 0 gauss-seidel, 1 jacobi"),
                    ("expected_plant_step, expected_thruster_lag, expected_sensor_period, expected_sensor_delay",
                     "with a slower controller, Thrusters or Sensors: experiment.step [s], the thrusters' "
                     "time constant [s], the force sensor's period [s] and delay [samples]"),
                    ("alpha, beta, gamma1, gamma2, k_d, sigma, eta, mu, k_p",
                     "[[runs]] gains, for controller = \"sliding_pd\" / \"pd\" / \"approach_push\" only"),
                    ("k_p_app, k_d_app, v_far, v_contact, d_slow, lam_on, n_on, lam_off, n_off, standoff, "
                     "settle_tol, t_blend, t_force, tau_bumpless",
                     "[[runs]] gains, for controller = \"approach_push\" (controller_fmu/README.md)"))),
    "reference": Contract(
        "reference", "the desired motion and force",
        required=(_vec("q_d", Q_NAMES, "output", _LIN, "desired q")
                  + (Signal("lambda_d", "output", "N", "desired contact force"),)),
        optional=_vec("q_dot_d", Q_NAMES, "output", _VEL, "desired q_dot"),
        parameters=(("ref.<channel>.<kind|value|amplitude|t0|duration|period|phase>",
                     "[reference] profiles, channel x..psi or lambda"),)),
}
ROLE_NAMES = tuple(CONTRACTS)


def _same_unit(ours: str, theirs: str | None, info) -> bool:
    if not theirs or theirs == ours:
        return True
    red = info.units.get(theirs)
    if red is None:
        return False
    base = UNITS_SI.get(ours, {})
    mine = tuple(base.get(k, 0) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")) + (1.0, 0.0)
    return red == mine


def check_contract(fmu: str | Path, role: str) -> list[str]:
    """Problems of an FMU against a role's contract (empty: it fits). Raises KeyError for an unknown role."""
    from .cosim.system import InvalidSystem, model_info

    contract = CONTRACTS[role]
    try:
        info = model_info(fmu)
    except InvalidSystem as exc:
        return list(exc.problems)
    out = []
    for sig, required in [(s, True) for s in contract.required] + [(s, False) for s in contract.optional]:
        v = info.variables.get(sig.name)
        if v is None:
            if required:
                out.append(f"{sig.name}: missing (role {role} requires an {sig.causality} in {sig.unit})")
            continue
        if v.causality != sig.causality:
            out.append(f"{sig.name}: is {v.causality}, the {role} role expects an {sig.causality}")
        if v.type != "Real":
            out.append(f"{sig.name}: is {v.type}, the {role} role expects Real")
        elif not _same_unit(sig.unit, info.unit_of(sig.name), info):
            out.append(f"{sig.name}: unit '{info.unit_of(sig.name)}', the {role} role expects '{sig.unit}'")
    from .cosim.system import did_you_mean
    known = {s.name for s in contract.required + contract.optional}
    for v in info.md.modelVariables:
        if v.causality == "input" and v.name not in known:
            hint = did_you_mean(v.name, known - info.variables.keys())
            if hint:
                out.append(f"{v.name}: an input the {role} role does not know (nothing connects it){hint}")
    return out
