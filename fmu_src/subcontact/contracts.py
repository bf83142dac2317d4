"""Role contracts (docs/interfaces.md): what an FMU needs to take the plant, controller or reference
role in a scenario's system, and what the runner gives it.

* ``required``: variables the FMU must have, with causality and unit (the default system connects
  them, and the results are summarized from them);
* ``optional``: connected or recorded only when the FMU has them;
* ``parameters``: the scenario's values the runner sets **only when the FMU has a variable of that
  name** (so a controller without ``alpha`` or ``wall.d`` is fine).

An output's ``depends_on`` is the role's direct feedthrough (the inputs it may depend on within a step;
``None``: every input, FMI 2.0's default): ``subcontact build-fmu --role R`` declares it in the FMU's
ModelStructure unless the script's ``dependencies`` attribute says otherwise.

:func:`check_contract` compares an FMU's own modelDescription with a role's contract;
:func:`markdown` renders a role's tables for docs/interfaces.md (``python -m subcontact.contracts``
rewrites them there).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from . import registry
from .core.vehicle import DOF_NAMES
from .fmu_glue.specs import Q_NAMES, U_NAMES, UNITS_SI, V_NAMES

__all__ = ["Signal", "Contract", "CONTRACTS", "check_contract", "ROLE_NAMES", "markdown", "role_dependencies"]

_LIN = ("m", "m", "m", "rad", "rad", "rad")
_VEL = ("m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")
_FRC = ("N", "N", "N", "N.m", "N.m", "N.m")


@dataclass(frozen=True)
class Signal:
    name: str
    causality: str
    unit: str
    description: str = ""
    depends_on: tuple[str, ...] | None = None    # outputs: the role's direct feedthrough (None: every input)


def _vec(prefix, names, causality, units, desc, depends_on=None):
    return tuple(Signal(f"{prefix}.{n}", causality, u, f"{desc} ({n})", depends_on) for n, u in zip(names, units))


#: the plant's thrust inputs: its contact force may depend on them within a step (the constraint force of
#: a rigid wall is algebraic in the thrust), its motion outputs do not (they are integrated states)
_U_IN = tuple(f"u.{n}" for n in U_NAMES)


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
                  + _vec("q", Q_NAMES, "output", _LIN, "NED position and roll-pitch-yaw", ())
                  + _vec("v", V_NAMES, "output", _VEL, "body-frame velocity", ())
                  + (Signal("lambda", "output", "N", "normal contact force, > 0 when the wall pushes", _U_IN),)),
        optional=(_vec("q_dot", Q_NAMES, "output", _VEL, "time derivative of q", ())
                  + (Signal("varphi", "output", "m", "constraint value (> 0: off the wall)", ()),)
                  + _vec("n", ("x", "y", "z"), "output", ("1",) * 3,
                         "unit surface normal at the contact point, NED (the direction of J_varphi)", ())),
        parameters=(("vehicle.<name>", "[vehicle] preset and overrides (VehicleParams.to_flat names)"),
                    ("wall.n.x, wall.n.y, wall.n.z, wall.d", "[wall] normal and offset"),
                    ("wall.r_c.x, wall.r_c.y, wall.r_c.z", "[wall] contact_point (body frame)"),
                    ("wall.P, wall.D, wall.mode", "[wall] P, D, mode (0 bilateral, 1 unilateral, 2 none)"),
                    ("wall.surface, wall.c.*, wall.axis.*, wall.radius, wall.semi.*",
                     "[wall] surface (0 plane, 1 pipe, 2 hull), center, axis, radius, semi_axes"),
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
                  + _vec("n", ("x", "y", "z"), "input", ("1",) * 3,
                         "the plant's contact normal (J_varphi on a curved surface; all 0: the wall's)")
                  + _vec("S_qp", Q_NAMES, "output", _VEL, "position manifold (recorded)")
                  + (Signal("S_qF", "output", "N.s", "force manifold (recorded)"),
                     Signal("mode", "output", "1", "supervisor mode, 0 approach 1 push 2 back off (recorded)"))),
        parameters=((f"M_hat.<{DOF_NAMES[0]}..{DOF_NAMES[-1]}>",
                     "diagonal of the vehicle's inertia M_v (gain scaling)"),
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


def role_dependencies(role: str) -> dict[str, tuple[str, ...]]:
    """The role's declared direct feedthrough: output name -> inputs (outputs with ``depends_on=None``,
    every input, are left out)."""
    c = CONTRACTS[role]
    return {s.name: s.depends_on for s in c.required + c.optional
            if s.causality == "output" and s.depends_on is not None}


def _feedthrough_text(s: Signal) -> str:
    if s.causality != "output":
        return ""
    if s.depends_on is None:
        return "inputs"
    if not s.depends_on:
        return "none"
    if s.depends_on == _U_IN:
        return "u.*"
    return ", ".join(s.depends_on)


def markdown(role: str) -> str:
    """docs/interfaces.md's tables of one role (signals, then parameters), from this module."""
    c = CONTRACTS[role]
    lines = ["| variable | causality | unit | required | depends on | meaning |",
             "|---|---|---|---|---|---|"]
    for s, req in [(s, "yes") for s in c.required] + [(s, "no") for s in c.optional]:
        lines.append(f"| `{s.name}` | {s.causality} | {s.unit} | {req} | {_feedthrough_text(s)} | {s.description} |")
    lines += ["", "Parameters set when present:", "", "| variable | from the scenario |", "|---|---|"]
    lines += [f"| `{name}` | {what} |" for name, what in c.parameters]
    return "\n".join(lines) + "\n"


_BEGIN, _END = "<!-- contract {role}: generated by python -m subcontact.contracts -->", "<!-- end contract -->"


def rewrite_docs(text: str) -> str:
    """docs/interfaces.md's text with each role's generated block replaced by :func:`markdown`."""
    for role in CONTRACTS:
        begin = _BEGIN.format(role=role)
        head, sep, rest = text.partition(begin + "\n")
        if not sep:
            raise ValueError(f"docs/interfaces.md: no line '{begin}'")
        _, sep, tail = rest.partition(_END)
        if not sep:
            raise ValueError(f"docs/interfaces.md: no '{_END}' after '{begin}'")
        text = head + begin + "\n" + markdown(role) + _END + tail
    return text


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
        name = sig.name
        v = info.variables.get(name)
        if v is None and info.fmi == 3 and "." in name:
            # FMI 3.0: the element base.elem of the array base (an array of mixed units has none: its
            # description lists them, so only the causality and type are checked)
            name = name.rpartition(".")[0]
            v = info.variables.get(name)
            if v is not None and info.size(name) < 2:
                v = None
        if v is None:
            if required:
                out.append(f"{sig.name}: missing (role {role} requires an {sig.causality} in {sig.unit})")
            continue
        if v.causality != sig.causality:
            out.append(f"{sig.name}: is {v.causality}, the {role} role expects an {sig.causality}")
        if v.type not in ("Real", "Float64"):
            out.append(f"{sig.name}: is {v.type}, the {role} role expects Real")
        elif (name == sig.name or info.unit_of(name)) and not _same_unit(sig.unit, info.unit_of(name), info):
            out.append(f"{sig.name}: unit '{info.unit_of(name)}', the {role} role expects '{sig.unit}'")
    from .cosim.system import did_you_mean
    known = {s.name for s in contract.required + contract.optional}
    if info.fmi == 3:
        known |= {n.rpartition(".")[0] for n in known if "." in n}
    for v in info.md.modelVariables:
        if v.causality == "input" and v.name not in known:
            hint = did_you_mean(v.name, known - info.variables.keys())
            if hint:
                out.append(f"{v.name}: an input the {role} role does not know (nothing connects it){hint}")
    return out


#: the role each of our FMUs takes in the paper loop (by model name)
BUILTIN_ROLES = registry.ROLES


def builtin_model(fmu: str | Path) -> str | None:
    """The model name if ``fmu`` is one of our FMUs (its model name is ours, generated by subcontact, and its
    GUID is the one our build derives from the model name and the source digest in its version; an FMI 3.0
    build's instantiationToken, build_fmi3.fmi3_guid), else None.
    Any build of ours is recognised, not only one of the current sources."""
    import uuid

    from .cosim.system import InvalidSystem, model_info
    try:
        md = model_info(fmu).md
    except InvalidSystem:
        return None
    model, version = md.modelName, md.version or ""
    if model not in registry.MODELS or not (md.generationTool or "").startswith("subcontact") or "+" not in version:
        return None
    digest = version.rsplit("+", 1)[1]
    if md.fmiVersion == "3.0":                   # our FMI 3.0 build's instantiationToken
        from .build_fmi3 import fmi3_guid
        return model if md.guid == fmi3_guid(model, digest) else None
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"subcontact/{model}/{digest}")) + "}"
    return model if md.guid == guid else None


def role_by_identity(fmu: str | Path) -> tuple[str | None, str]:
    """(role, how) of an FMU without a declared role: ours by identity (:func:`builtin_model`), a user's when
    it fits exactly one role's contract; (None, why not) otherwise."""
    model = builtin_model(fmu)
    if model is not None:
        role = BUILTIN_ROLES.get(model)
        return role, (f"our {model}" if role else f"our {model} has no role in the paper loop")
    fits = [r for r in CONTRACTS if not check_contract(fmu, r)]
    if len(fits) == 1:
        return fits[0], f"fits the {fits[0]} role's contract"
    return None, ("fits no role's contract" if not fits else f"fits the contracts of {', '.join(fits)}")


if __name__ == "__main__":      # python -m subcontact.contracts [docs/interfaces.md]: rewrite the tables
    import sys
    target = Path(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).resolve().parents[2] / "docs" / "interfaces.md")
    target.write_text(rewrite_docs(target.read_text()))
    print(f"{target}: contract tables written")
