"""The parameter checks and the force-loop warning have one implementation, in C, for the Python core, the
Python FMUs and the standalone FMUs: the plant's checks (sc_plant_check_vehicle, sc_current_check,
sc_plant_check_start, in sc_plant_init) and the controllers' sampled force-loop bound and its warning
(sc_control's sc_force_loop_bound, sc_force_check). A Python FMU and a standalone FMU refuse the same
parameters with the same message, and warn about the same step with the same text.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from conftest_fmu import STATUS_ERROR, STATUS_FATAL, STATUS_WARNING, BuiltFmus, FmiLog, Slave
from subcontact.core.contact import Wall
from subcontact.core.control import SlidingPDGains
from subcontact.core.current import Current, CurrentError
from subcontact.core.stability import force_loop_bound, sampled_force_loop
from subcontact.core.vehicle import VehicleError, load_vehicle
from subcontact.registry import MODELS as ALL_MODELS

#: the models with parameter checks (every one but the reference generator)
MODELS = tuple(m for m in ALL_MODELS if m != "ReferenceGenerator")


_UNZIPPED: dict = {}


class StandaloneFmus(BuiltFmus):
    """BuiltFmus of the standalone FMUs, extracted beside them (the session's extraction directory holds the
    Python FMUs of the same model names)."""

    __slots__ = ()

    def unzip(self, model: str):
        if model not in _UNZIPPED:
            from fmpy import extract, read_model_description
            fmu = str(self.path[model])
            _UNZIPPED[model] = (str(extract(fmu, unzipdir=Path(self) / "_unzipped" / model)),
                                read_model_description(fmu))
        return _UNZIPPED[model]


@pytest.fixture(scope="module")
def standalone(tmp_path_factory) -> BuiltFmus:
    from subcontact.build import FMUS, build_standalone
    out = tmp_path_factory.mktemp("standalone_checks")
    for d in FMUS:
        if d.model in MODELS:
            build_standalone(d, out, platforms=["linux64"])
    return StandaloneFmus(out)


def _initialise(fmus, model, params, h=5e-5):
    """(error messages, warning messages) of instantiate, set params, exitInitializationMode, one doStep of h
    (if initialisation succeeded)."""
    from fmpy.fmi1 import FMICallException
    log = FmiLog()
    s = Slave(fmus, model, name="inst", log=log).instantiate()
    try:
        s.setup(params)
        s.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=h)
    except FMICallException:
        pass
    s.free(terminate=False)
    return log.with_status(STATUS_ERROR, STATUS_FATAL), log.with_status(STATUS_WARNING)


BAD_PLANT = [
    # values within the variables' declared min/max (the FMI layer refuses those before the model sees them)
    ({"vehicle.I_o_12": 5000.0}, "the inertia 'vehicle.I_o_ij' must be positive definite"),
    ({"vehicle.M_A_11": -1e5}, "M_v = M_RB + M_A must be positive definite"),
    ({"current.tau": 0.0}, "'current.tau' (correlation time) must be a finite number > 0 s"),
    ({"current.interval": 0.0}, "'current.interval' (between the Gauss-Markov knots) must be a finite number > 0 s"),
    ({"q0.theta": math.radians(89.5)}, "'q0.theta' = "),
    ({"wall.mu_s": 0.1, "wall.mu_d": 0.3}, "friction coefficients must satisfy 'wall.mu_s' >= 'wall.mu_d' >= 0"),
]


@pytest.mark.parametrize("params, text", BAD_PLANT, ids=[next(iter(p)) for p, _ in BAD_PLANT])
def test_plant_parameters_refused_with_the_same_message(fmus, standalone, params, text):
    py_err, _ = _initialise(fmus, "SubmarinePlant", params)
    sa_err, _ = _initialise(standalone, "SubmarinePlant", params)
    assert len(sa_err) == 1 and text in sa_err[0], sa_err
    assert py_err == sa_err                       # the whole log line, the kernel's message inside


BAD_IO = [
    # the standalone FMU's FMI layer refuses most of these first, by the variables' declared min/max
    # (sc_layer.c); the Python FMU has no such layer: its kernel check (sc_thr_init, sc_sensors_check) refuses them
    ("Thrusters", {"thruster3.f_min": 5.0}, "'thruster3.f_min' must be a finite number <= 0 N, got 5"),
    ("Thrusters", {"thruster1.f_max": -2.0}, "'thruster1.f_max' must be a finite number >= 0 N, got -2"),
    ("Thrusters", {"thruster2.f_max": math.nan}, "'thruster2.f_max' must be a finite number >= 0 N, got nan"),
    ("Thrusters", {"thruster0.T": -0.1}, "'thruster0.T' must be a finite number >= 0 s, got -0.1"),
    ("Thrusters", {"dof_weight.M": -1.0}, "'dof_weight.M' must be a finite number > 0, got -1"),
    ("Thrusters", {"allocation": 7}, "'allocation' must be 0 (pinv-clip), 1 (pinv-scale) or 2 (lsq), got 7"),
    # within the declared bounds: both FMUs' kernel check, the same line
    ("Thrusters", {"thruster6.weight": 0.0}, "'thruster6.weight' must be a finite number > 0, got 0"),
    ("Sensors", {"noise_std.lambda": -1.0}, "'noise_std.lambda' must be a finite number >= 0, got -1"),
    ("Sensors", {"quantum.q.x": -0.1}, "'quantum.q.x' must be a finite number >= 0, got -0.1"),
    ("Sensors", {"bias.v.u": math.nan}, "'bias.v.u' must be a finite number, got nan"),
    ("Sensors", {"position.period": -1.0}, "'position.period' must be a finite number >= 0 s, got -1"),
]


@pytest.mark.parametrize("model, params, text", BAD_IO, ids=[next(iter(p)) for _, p, _ in BAD_IO])
def test_thruster_and_sensor_parameters_refused_by_the_kernels_check(fmus, standalone, model, params, text):
    """The Python Thrusters and Sensors FMUs' value checks are the C kernels' (through core.thrusters and
    core.sensors), which the standalone FMUs run: where the standalone's declared bounds do not refuse first,
    the same log line."""
    py_err, _ = _initialise(fmus, model, params)
    sa_err, _ = _initialise(standalone, model, params)
    assert py_err == [f"inst: invalid parameter: {text}; the instance will not step"], py_err
    (name,) = params
    assert len(sa_err) == 1 and f"'{name}'" in sa_err[0] and "the instance will not step" in sa_err[0], sa_err
    if name.endswith(".weight"):
        assert py_err == sa_err


def test_the_python_api_names_its_own_fields():
    """The Python API keeps its error classes and names its fields (VehicleParams.damping_linear, Current.tau),
    the message from the same C check."""
    from dataclasses import replace
    veh = load_vehicle("rexrov")
    with pytest.raises(VehicleError, match=r"'damping_linear\.sway' must be a finite number <= 0"):
        replace(veh, damping_linear=(-1.0, 2.0, -1.0, -1.0, -1.0, -1.0))
    with pytest.raises(VehicleError, match=r"rexrov\.toml: 'mass' must be a finite number > 0, got -3"):
        replace(veh, mass=-3.0)
    with pytest.raises(CurrentError, match=r"^current 'tau' \(correlation time\) must be a finite number > 0 s"):
        Current(tau=-1.0)
    with pytest.raises(CurrentError, match=r"'velocity\.e' must be a finite number"):
        Current(velocity=(0.0, math.inf, 0.0))


# -- the force-loop bound and its warning ----------------------------------------------------------------

def test_bound_is_the_papers_closed_form():
    """For the paper's wall (J = e_x, r_c = 0) G = 1 + gamma2 mu + beta k_d M_hat_x, whatever the inertia."""
    veh = load_vehicle("rexrov")
    g = SlidingPDGains(M_hat=veh.M_hat())
    G = 1.0 + g.gamma2 * g.mu + g.beta * g.k_d * veh.M_hat()[0]
    for M in (veh, np.diag(veh.M_hat())):
        b = force_loop_bound(g, M, Wall(), (2.0, 0.0, 1.0, 0.0, 0.05, 0.0), "jacobi")
        assert b.G == pytest.approx(G, rel=1e-12)
        assert b.h_max == pytest.approx(1.0 / G, rel=1e-12) and b.h_no_ringing == pytest.approx(0.25 / G, rel=1e-12)


def test_sampled_loop_is_the_closed_form_for_the_ideal_loop():
    """n_c = n_s = 1, no lag, no delay: Gauss-Seidel root 1 - hG, Jacobi z^2 - z + hG (|z| = sqrt(hG) for
    complex roots)."""
    G, h = 1000.0, 1.5e-3
    assert sampled_force_loop(G, h).rho == pytest.approx(abs(1.0 - h * G), rel=1e-9)
    assert sampled_force_loop(G, h, extra_delay=1).rho == pytest.approx(math.sqrt(h * G), rel=1e-9)
    assert sampled_force_loop(G, 1.9e-3).gain_margin == pytest.approx(2.0 / (1.9e-3 * G), rel=1e-9)


WARN_CASES = {
    # the closed-form bound on the expected step (Jacobi by default: h < 1/G, G ~ 1.2e4 1/s for RexROV)
    "expected_step over the bound": {"expected_step": 2e-4},
    # the step of the first doStep, when it is not the expected one
    "first doStep over the bound": {"expected_step": 5e-5, "_h": 3e-4},
    # the generalised loop: the controller at 1 ms on a 50 us base step, 50 ms thruster lag, 100 Hz sensor
    "generalised loop": {"expected_step": 1e-3, "_h": 1e-3, "expected_plant_step": 5e-5,
                         "expected_thruster_lag": 0.05, "expected_sensor_period": 1e-2, "expected_sensor_delay": 1},
    "not a multiple of the base step": {"expected_step": 1.03e-4, "_h": 1.03e-4, "expected_plant_step": 5e-5},
}


@pytest.mark.parametrize("model", ["SlidingPDController", "ApproachPushController"])
@pytest.mark.parametrize("case", sorted(WARN_CASES))
def test_standalone_controller_warns_as_the_python_one(fmus, standalone, model, case):
    params = dict(WARN_CASES[case])
    h = params.pop("_h", params["expected_step"])
    py_err, py_warn = _initialise(fmus, model, params, h)
    sa_err, sa_warn = _initialise(standalone, model, params, h)
    assert py_err == [] and sa_err == [], (py_err, sa_err)
    py_warn = [m for m in py_warn if "force-loop" in m or "force loop" in m]
    sa_warn = [m for m in sa_warn if "force-loop" in m or "force loop" in m]
    assert len(py_warn) == 1, py_warn
    assert sa_warn == py_warn
    if case == "expected_step over the bound":
        veh = load_vehicle("rexrov")
        G = 1.0 + 1e-3 * 1.0 + 0.025 * 200.0 * veh.M_hat()[0]      # the paper's gains (defaults) at the paper's wall
        assert f"h < 1/G = {1.0 / G:.6g} s" in sa_warn[0] and f"G = {G:.6g} 1/s" in sa_warn[0]


def test_no_warning_within_the_bound(fmus, standalone):
    for f in (fmus, standalone):
        err, warn = _initialise(f, "SlidingPDController", {"expected_step": 5e-5})
        assert err == [] and [m for m in warn if "force" in m] == [], (err, warn)


def test_expected_parameters_refused_alike(fmus, standalone):
    """Both kinds refuse a bad expected_* parameter with a message naming it (the FMI layer's declared range,
    or sc_force_check_init's check behind it, whose text the Python API gives too)."""
    from subcontact.core._control_c import ForceCheck, LawError
    with pytest.raises(LawError, match=r"^'expected_thruster_lag' must be a finite number >= 0 s, got -1$"):
        ForceCheck(1000.0, 1e-3, 2.5e-4, 1, 5e-5, -1.0, 0.0, 0.0)
    with pytest.raises(LawError, match=r"^'expected_sensor_delay' must be an integer >= 0"):
        ForceCheck(1000.0, 1e-3, 2.5e-4, 1, 5e-5, 0.0, 0.0, -1.0)
    for params, name in (({"expected_algorithm": 2}, "'expected_algorithm'"),
                         ({"expected_thruster_lag": -1.0}, "'expected_thruster_lag'")):
        for f in (fmus, standalone):
            err, _ = _initialise(f, "SlidingPDController", params)
            assert any(name in m for m in err), (f, err)


def test_fmus_are_of_both_kinds(fmus, standalone):
    from subcontact.build import fmu_kind
    assert fmu_kind(Path(standalone) / "SlidingPDController.fmu") == "standalone"
    assert fmu_kind(Path(fmus) / "SlidingPDController.fmu") == "python"
