"""The sampled force loop of a scenario's runs: which runs have the sliding PD's force loop, its bound
on the step (core/stability.py; docs/force_loop_bound.md), the compliant wall's loop and the generalised
loop of a system with a multi-rate controller, thrusters or sensors; :func:`check_step` refuses a
scenario that breaks them unless ``experiment.allow_unstable_step = true``."""

from __future__ import annotations

from ..core.control import SlidingPDGains
from ..core.stability import force_loop_bound
from ..reader import Reader
from .model import SLIDING_FORCE_LOOP, SLIDING_GAINS, RunSpec, Scenario, ScenarioError

__all__ = ["sliding_loop", "force_bound", "step_multiple", "compliant_loop", "check_step", "force_loop_inputs",
           "realistic_force_loop"]


def sliding_loop(scen: Scenario, run: RunSpec):
    """(gains, vehicle or inertia, wall) of a run whose force loop is the sliding PD's, else None: a run of our
    sliding-PD controllers (its gains, the scenario's vehicle and wall), or a system whose controller is our
    SlidingPDController or ApproachPushController FMU by identity (e.g. an SSP's): the gains, M_hat and wall
    geometry it is given (its parameter values over its defaults), as the FMU's own check takes them. The
    one source of the sampled force-loop bound for every path (check_step, runner.assess, sweeps)."""
    if run.controller in SLIDING_FORCE_LOOP and run.gains is not None:
        return run.gains, scen.vehicle, scen.wall
    if run.controller != "fmu":
        return None
    comp = scen.system_of(run).component("controller")
    if comp is None or comp.builtin:
        return None
    from ..contracts import builtin_model
    model = builtin_model(comp.fmu)
    if model not in ("SlidingPDController", "ApproachPushController"):
        return None
    import numpy as np

    from ..core.contact import Wall
    from ..core.vehicle import DOF_NAMES
    from ..cosim.system import model_info
    info = model_info(comp.fmu)

    def value(name):
        if name in comp.parameters:
            return float(comp.parameters[name])
        if name in info.variables:
            return float(info.variables[name].start)
        # an FMI 3.0 build holds M_hat.surge ... and wall.n.x ... as the arrays M_hat, wall.n (docs/fmi3.md)
        base, _, elem = name.rpartition(".")
        k = (DOF_NAMES.index(elem) if elem in DOF_NAMES else "xyz".index(elem)) + 1
        if f"{base}[{k}]" in comp.parameters:
            return float(comp.parameters[f"{base}[{k}]"])
        return float(str(info.variables[base].start).split()[k - 1])

    gains = SlidingPDGains(M_hat=tuple(value(f"M_hat.{d}") for d in DOF_NAMES),
                           **{k: value(k) for k in SLIDING_GAINS})
    wall = Wall(n=tuple(value(f"wall.n.{c}") for c in "xyz"), d=value("wall.d"),
                r_c=tuple(value(f"wall.r_c.{c}") for c in "xyz"), mode=scen.wall.mode)
    return gains, np.diag(gains.M_hat), wall


def force_bound(scen: Scenario, run: RunSpec):
    """The sampled force-loop bound of a sliding-PD run (see :func:`sliding_loop`; None if it has none)."""
    loop = sliding_loop(scen, run)
    if loop is None:
        return None
    gains, vehicle, wall = loop
    return force_loop_bound(gains, vehicle, wall, scen.q0, scen.algorithm)


def step_multiple(component_step: float | None, base_step: float) -> int | None:
    """component_step / base_step when it is an integer >= 1 (to 1e-9); 1 for None; else None."""
    if component_step is None:
        return 1
    m = round(component_step / base_step)
    return m if m >= 1 and abs(m * base_step - component_step) <= 1e-9 * component_step else None


def compliant_loop(scen: Scenario, run: RunSpec, G: float):
    """The sliding PD's force loop on the scenario's compliant wall, linearised at the largest force
    reference (core/stability.compliant_force_loop; docs/contact.md), or None for a rigid wall. The
    Hunt-Crossley damping is chi lambda with chi = alpha(e) / v_0: v_0 is the approach_push controller's
    contact speed, else the plant's floor for a contact that starts at rest (the most damped case)."""
    import numpy as np

    from ..core.contact import V0_MIN, contact_geometry, restitution_alpha
    from ..core.stability import compliant_force_loop, hunt_crossley_linearised
    from ..core.supervisor import ApproachPushGains
    w = scen.wall
    if w.mode != "compliant":
        return None
    lam0 = max(abs(scen.reference.lam.value) + abs(scen.reference.lam.amplitude), 1.0)
    v0 = run.gains.v_contact if isinstance(run.gains, ApproachPushGains) else V0_MIN
    k_lin, c = hunt_crossley_linearised(w.k, w.exponent, restitution_alpha(w.restitution) / max(v0, V0_MIN), lam0)
    _, _, a, _ = contact_geometry(w, scen.q0, (0.0,) * 6)
    a = np.array(a)
    m = float(1.0 / (a @ np.linalg.solve(scen.vehicle.M_v(), a)))
    d_h = float(sum(ai * ai * abs(d) for ai, d in zip(a[:3], scen.vehicle.damping_linear[:3])))
    return compliant_force_loop(G, m, k_lin, c, d_h), lam0


def check_step(scen: Scenario):
    """Refuse a step that breaks the sampled force-loop bound, or a compliant wall on which the sliding
    PD's force loop is unstable, unless allow_unstable_step = true."""
    for r in scen.runs:
        b = force_bound(scen, r) if scen.wall.mode != "none" else None
        if b is None:
            continue
        cl = compliant_loop(scen, r, b.G) if r.gains is not None else None
        if cl is not None and not cl[0].stable and not scen.allow_unstable_step:
            L, lam0 = cl
            raise Reader(scen.path, scen.overrides, error=ScenarioError).err("wall.stiffness",
                         f"run '{r.name}': the sliding PD's force loop on this compliant wall is unstable at "
                         f"lambda = {lam0:.6g} N (linearised: stiffness {L.k:.4g} N/m, damping {L.c:.4g} N s/m, "
                         f"effective mass {L.m:.5g} kg, loop gain {L.G:.6g} 1/s: Routh margin {L.margin:.3g} < 1, "
                         f"growth {max(x.real for x in L.roots):.4g} 1/s; docs/contact.md); use wall.mode = "
                         f"\"unilateral\" (the stabilised rigid constraint), a softer or more damped wall, or set "
                         f"experiment.allow_unstable_step = true to study it")
        loop = realistic_force_loop(scen, r, b.G)
        if loop is not None:
            # a system with the controller at its own step and/or thrusters and sensors: the generalised
            # bound (docs/force_loop_bound.md, "Generalised"); the controller FMU warns with the same text
            if not loop.stable and not scen.allow_unstable_step:
                raise Reader(scen.path, scen.overrides, error=ScenarioError).err("experiment.step",
                             f"run '{r.name}': {loop.describe()}; lower the gains or set "
                             f"experiment.allow_unstable_step = true to study it")
            continue
        if scen.step >= b.h_max and not scen.allow_unstable_step:
            raise Reader(scen.path, scen.overrides, error=ScenarioError).err("experiment.step",
                         f"{b.message(scen.step)} for run '{r.name}'; choose step < {b.h_max:.6g} s or set "
                         f"experiment.allow_unstable_step = true to study the instability")


def force_loop_inputs(scen: Scenario, run: RunSpec) -> dict | None:
    """What the generalised force loop of a run's system takes besides G and the base step: the controller's
    steps per sample ``n_c``, the thruster ``lag`` (s), the force sensor's steps per sample ``n_s`` and its
    ``delay`` (samples); None for the paper loop (the controller at the base step, no Thrusters or Sensors
    component: the closed-form bound applies)."""
    system = scen.system_of(run) if hasattr(scen, "system_of") else scen.system
    if system is None:
        return None
    ctrl = system.component("controller")
    thr = [c for c in system.components if c.fmu == "Thrusters"]
    sen = [c for c in system.components if c.fmu == "Sensors"]
    n_c = step_multiple(ctrl.step, scen.step) if ctrl is not None else 1
    if n_c == 1 and not thr and not sen:
        return None
    lag = 0.0
    for c in thr:
        Ts = [float(v) for k, v in c.parameters.items() if k.startswith("thruster") and k.endswith(".T")]
        lag = max(Ts) if Ts else 0.05          # the Thrusters FMU's default (RexROV, uuv_simulator)
    n_s, delay = 1, 0
    for c in sen:
        n_s = step_multiple(float(c.parameters.get("force.period", 0.01)) or None, scen.step) or 1
        delay = int(c.parameters.get("force.delay", 0))
    return {"n_c": n_c or 1, "lag": lag, "n_s": max(n_s, 1), "delay": delay}


def realistic_force_loop(scen: Scenario, run: RunSpec, G: float):
    """The generalised sampled force loop of a run whose system has the controller at its own step, a
    Thrusters or a Sensors component (None for the paper loop: the closed-form bound applies)."""
    from ..core.stability import sampled_force_loop
    inp = force_loop_inputs(scen, run)
    if inp is None:
        return None
    return sampled_force_loop(G, scen.step, n_c=inp["n_c"], lag=inp["lag"], n_s=inp["n_s"],
                              sensor_delay=inp["delay"], extra_delay=1 if scen.algorithm == "jacobi" else 0)
