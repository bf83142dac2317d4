"""The two readings of RexROV's added-mass matrix differ exactly by the ROS->NED sign flips, and nothing else."""

import numpy as np

from subcontact.core.vehicle import load_vehicle


def test_rexrov_presets_differ_only_in_the_added_mass_frame():
    a, b = load_vehicle("rexrov"), load_vehicle("rexrov_berg_ned")
    T = np.diag([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])
    np.testing.assert_array_equal(np.array(a.added_mass), T @ np.array(b.added_mass) @ T)
    assert np.array(a.added_mass)[0, 2] == -np.array(b.added_mass)[0, 2] != 0.0
    assert a.inertia == b.inertia and a.r_b == b.r_b and a.mass == b.mass
    assert a.damping_linear == b.damping_linear and a.damping_quadratic == b.damping_quadratic
    # the implied centre of added mass (from the surge-pitch coupling M_15 = m_11 z) is below the origin
    # (z > 0 in NED) in the ROS reading and above it (z < 0) in the NED reading, where the CB is (z_b = -0.3)
    for v, sign in ((a, +1.0), (b, -1.0)):
        M = np.array(v.added_mass)
        z = M[0, 4] / M[0, 0]
        assert np.sign(z) == sign and 0.15 < abs(z) < 0.35
    assert a.r_b[2] == -0.3
