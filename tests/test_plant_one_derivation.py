"""One derivation of the plant's constants for the Python core and the standalone plant FMU.

The Python core's Plant holds the sc_plant_params that sc_plant_init, the standalone FMU's initialisation,
derives from the same parameters, byte for byte: M_v^{-1} by Gauss-Jordan elimination, the mobility bound G
by Jacobi rotations (no second derivation with LAPACK in Python), so that both run the same numbers.
"""

from __future__ import annotations

import numpy as np
import pytest

from subcontact.core import _plant_c
from subcontact.core.contact import Wall
from subcontact.core.current import Current
from subcontact.core.plant import Plant
from subcontact.core.vehicle import load_vehicle

MODES = {"bilateral": 0, "unilateral": 1, "none": 2, "compliant": 3}


def _config(veh, wall, cur):
    """The sc_plant_config fields of the FMU parameters that make this plant (q0, v0 at their defaults)."""
    return dict(
        mass=veh.mass, volume=veh.volume, rho=veh.rho, g=veh.g, r_g=veh.r_g, r_b=veh.r_b,
        inertia=[c for row in veh.inertia for c in row], added_mass=[c for row in veh.added_mass for c in row],
        damping_linear=veh.damping_linear, damping_quadratic=veh.damping_quadratic, n=wall.n, d=wall.d,
        r_c=wall.r_c, P=wall.P, D=wall.D, mode=MODES[wall.mode], mu_s=wall.mu_s, mu_d=wall.mu_d,
        v_eps=wall.v_eps, v_stribeck=wall.v_stribeck, k=wall.k, exponent=wall.exponent,
        restitution=wall.restitution, current_velocity=cur.velocity, current_tau=cur.tau,
        current_sigma=cur.sigma, current_interval=cur.interval, current_seed=cur.seed)


CASES = {
    "rexrov, the paper's wall": ("rexrov", Wall(), Current()),
    "rexrov, contact point off the origin, friction": (
        "rexrov", Wall(r_c=(0.8, -0.3, 0.2), mu_s=0.4, mu_d=0.3), Current()),
    "bluerov2_heavy, compliant, current": (
        "bluerov2_heavy", Wall(mode="compliant", r_c=(0.25, 0.0, 0.05)), Current(velocity=(0.2, -0.1, 0.0))),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_python_core_holds_the_standalone_fmus_constants(case):
    preset, wall, cur = CASES[case]
    veh = load_vehicle(preset)
    plant = Plant(veh, wall, current=cur)
    fmu = _plant_c.PlantModel(**_config(veh, wall, cur))      # what sc_plant_init derives in the standalone FMU
    assert plant.kernel.params_bytes() == fmu.params_bytes()
    # and that inverse is M_v's (independently: M_v^{-1} M_v = I, M_v = M_RB + M_A from the vehicle)
    M = veh.M_v()
    np.testing.assert_array_equal(plant.M, M)
    assert np.max(np.abs(plant.M_inv @ M - np.eye(6))) < 1e-12


def test_a_plant_step_is_the_standalone_models_step():
    """Python core Plant.step_outputs and the FMU model's step (sc_plant_fmu_step) from the same state: the same
    bits over 200 steps of the paper's loop pushed into the wall."""
    veh = load_vehicle("rexrov")
    wall = Wall(r_c=(0.8, -0.3, 0.2))
    plant = Plant(veh, wall)
    cfg = _config(veh, wall, Current())
    cfg["q0"] = (2.0 - 0.8, 0.3, 1.0 - 0.2, 0.0, 0.0, 0.0)
    fmu = _plant_c.PlantModel(**cfg)
    fmu.start(0.0)
    x = tuple(cfg["q0"]) + (0.0,) * 6
    u = (-300.0, 20.0, 50.0, 5.0, -8.0, 3.0)
    h = 1e-3
    for k in range(200):
        r = plant.step_outputs(x, u, h)
        assert r == fmu.do_step(u, k * h, h), k
        x = r[:12]
