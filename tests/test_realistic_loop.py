"""The monolithic multi-rate reference loop with thrusters and sensors (subcontact.oracle)."""

from __future__ import annotations

import math

import numpy as np

from subcontact.core.contact import Wall
from subcontact.core.control import SlidingPD, SlidingPDGains
from subcontact.core.plant import Plant
from subcontact.core.reference import Profile, Reference
from subcontact.core.sensors import SensorGroup, Sensors
from subcontact.core.thrusters import Allocator, load_thrusters
from subcontact.core.vehicle import load_vehicle
from subcontact.oracle import run_loop
from subcontact.oracle import run_realistic_loop

X0 = (2.0, 0.0, 1.0, 0.0, math.radians(5.0), 0.0) + (0.0,) * 6
REF = Reference(q=(Profile(value=2.0), Profile(), Profile(value=1.5), Profile(), Profile(), Profile()),
                lam=Profile(value=170.0))


def _objs():
    veh = load_vehicle("rexrov")
    wall = Wall()
    return veh, wall, Plant(veh, wall), SlidingPD(SlidingPDGains(M_hat=veh.M_hat()), wall)


def test_single_rate_ideal_is_run_loop_bit_for_bit():
    veh, wall, plant, ctrl = _objs()
    a = run_loop(plant, ctrl, REF, X0, 0.0, 0.01, 5e-5)
    ideal = Sensors((SensorGroup("q", tuple("xyzabc")), SensorGroup("v", tuple("uvwpqr")), SensorGroup("f", ("l",))))
    for sens in (None, ideal):
        b = run_realistic_loop(plant, ctrl, REF, X0, 0.0, 0.01, 5e-5, sensors=sens)
        for col in ("lambda", "q.z", "q.theta", "u.X", "u.Z", "u.M", "S_qF"):
            assert np.array_equal(a[col], b[col]), col
        assert np.array_equal(b["lambda"], b["lambda_m"])


def test_controller_rate_holds_its_output_and_thrusters_stay_within_limits():
    veh, wall, plant, ctrl = _objs()
    alloc = Allocator(load_thrusters("rexrov"), "lsq")
    r = run_realistic_loop(plant, ctrl, REF, X0, 0.0, 0.02, 5e-5, n_c=20, allocator=alloc)
    u = np.column_stack([r[f"u.{c}"] for c in "XYZKMN"])
    # u changes only at the controller's samples (every 20 base steps = 1 ms)
    changes = np.flatnonzero(np.any(np.diff(u, axis=0) != 0.0, axis=1)) + 1
    assert len(changes) > 5 and np.all(changes % 20 == 0)
    f = np.column_stack([r[f"f.{i}"] for i in range(8)])
    assert np.abs(f).max() <= 2000.0 + 1e-9
    assert r["saturated_fraction"].max() > 0.0            # the paper's sliding PD saturates RexROV's thrusters
    # delivered wrench = B f on every row
    B = alloc.B
    tau = np.column_stack([r[f"tau.{c}"] for c in "XYZKMN"])
    assert np.abs(tau - f @ B.T).max() < 1e-9
