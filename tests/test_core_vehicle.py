"""Vehicle data (issue item 1): presets load, M_v is SPD, D(v) > 0, ROS->NED conversion, bad files."""

from __future__ import annotations

import re

import numpy as np
import pytest

from subcontact.core import dynamics
from subcontact.core.vehicle import VehicleError, load_vehicle, preset_names, preset_path

# T = diag(1,-1,-1,1,-1,-1): ROS/FLU body frame -> NED/FRD body frame
T6 = np.diag([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])

# The RexROV added-mass matrix exactly as published in the ROS frame (rexrov.toml, [Berg2012]).
MA_ROS = np.array([
    [779.79, -6.8773, -103.32, 8.5426, -165.54, -7.8033],
    [-6.8773, 1222.0, 51.29, 409.44, -5.8488, 62.726],
    [-103.32, 51.29, 3659.9, 6.1112, -386.42, 10.774],
    [8.5426, 409.44, 6.1112, 534.9, -10.027, 21.019],
    [-165.54, -5.8488, -386.42, -10.027, 842.69, -1.1162],
    [-7.8033, 62.726, 10.775, 21.019, -1.1162, 224.32],
])


def test_presets_listed():
    assert {"rexrov", "bluerov2_heavy"} <= set(preset_names())


def test_default_preset_is_rexrov():
    assert load_vehicle().name == "RexROV"
    assert load_vehicle("bluerov2_heavy").name == "BlueROV2 Heavy"


@pytest.mark.parametrize("name", ["rexrov", "bluerov2_heavy"])
def test_M_v_symmetric_positive_definite(name):
    veh = load_vehicle(name)
    M = veh.M_v()
    assert M.shape == (6, 6)
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-12 * np.abs(M).max())
    eig = np.linalg.eigvalsh(M)
    assert eig.min() > 0.0
    # rigid-body part: m I3 in the translational block, I_o in the rotational block (r_g = 0 here)
    np.testing.assert_allclose(veh.M_RB()[0:3, 0:3], veh.mass * np.eye(3), rtol=0, atol=0)
    np.testing.assert_allclose(M - veh.M_A(), veh.M_RB(), rtol=0, atol=1e-12)
    # M_hat is the diagonal of M_v (paper Sec. 4)
    np.testing.assert_allclose(veh.M_hat(), np.diag(M), rtol=0, atol=0)


@pytest.mark.parametrize("name", ["rexrov", "bluerov2_heavy"])
def test_damping_positive_definite_random_v(name):
    veh = load_vehicle(name)
    rng = np.random.default_rng(7)
    for _ in range(200):
        v = rng.normal(scale=[1.0, 1.0, 1.0, 0.5, 0.5, 0.5])
        D = dynamics.damping_matrix(veh.damping_linear, veh.damping_quadratic, v)
        Ds = 0.5 * (D + D.T)
        assert np.linalg.eigvalsh(Ds).min() > 0.0
        # dissipated power v^T D v > 0 and D v consistent with damping_vector
        np.testing.assert_allclose(D @ v, dynamics.damping_vector(veh.damping_linear,
                                                                  veh.damping_quadratic, v),
                                   rtol=1e-14, atol=1e-14)
        assert v @ D @ v > 0.0


def test_rexrov_frame_conversion(rexrov):
    MA = rexrov.M_A()
    # the explicitly requested entries
    assert MA[0, 2] == pytest.approx(103.32, abs=1e-12)        # ROS -103.32, flipped by t_x t_z = -1
    assert rexrov.r_b[2] == pytest.approx(-0.3, abs=1e-15)     # CB 0.3 m above origin: NED z = -0.3
    assert rexrov.r_b[0] == 0.0 and rexrov.r_b[1] == 0.0
    assert rexrov.inertia[0][2] == pytest.approx(-33.41, abs=1e-12)  # URDF ixz = +33.41 -> NED -33.41
    assert rexrov.inertia[0][1] == pytest.approx(-1.44, abs=1e-12)
    assert rexrov.inertia[1][2] == pytest.approx(2.6, abs=1e-12)     # t_y t_z = +1
    # the whole matrix: T (sym(MA_ros)) T, with the source's 10.774/10.775 asymmetry averaged
    expected = T6 @ (0.5 * (MA_ROS + MA_ROS.T)) @ T6
    np.testing.assert_allclose(MA, expected, rtol=0, atol=1e-12)
    assert MA[2, 5] == pytest.approx(0.5 * (10.774 + 10.775), abs=1e-12)
    # weight and buoyancy
    assert rexrov.weight == pytest.approx(1862.87 * 9.81, rel=1e-15)
    assert rexrov.buoyancy == pytest.approx(1028.0 * 9.81 * 1.83826, rel=1e-15)
    # diagonal damping derivatives are frame invariant and stay negative (dissipative)
    assert rexrov.damping_linear == (-74.82, -69.48, -728.4, -268.8, -309.77, -105.0)


def test_bluerov_added_mass_transported_to_origin(bluerov):
    """M_A is given at the CB r; at the origin it must give the same kinetic energy for every motion.

    Independent physics: the fluid kinetic energy 0.5 nu_r^T M_A(r) nu_r with the velocity of the point
    r, nu_r = (v_1 + omega x r, omega), must equal 0.5 nu^T M_A(origin) nu.
    """
    diag = np.array([6.3567, 7.1206, 18.6863, 0.1858, 0.1348, 0.2215])
    r = np.array([0.0, 0.0, -0.01])
    MA0 = bluerov.M_A()
    rng = np.random.default_rng(3)
    for _ in range(20):
        nu = rng.normal(size=6)
        nu_r = np.concatenate([nu[:3] + np.cross(nu[3:], r), nu[3:]])
        assert 0.5 * nu @ MA0 @ nu == pytest.approx(0.5 * nu_r @ np.diag(diag) @ nu_r, rel=1e-13)
    assert bluerov.weight == pytest.approx(13.5 * 9.81, rel=1e-15)
    assert bluerov.buoyancy == pytest.approx(999.7025 * 9.81 * 0.0134, rel=1e-15)


# ---------------------------------------------------------------------------------------------
# Bad files: VehicleError names the file and the key
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def rexrov_text():
    return preset_path("rexrov").read_text()


def _write(tmp_path, text, name="bad.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _sub(text, pattern, repl):
    new, n = re.subn(pattern, repl, text, count=1, flags=re.M)
    assert n == 1, f"pattern {pattern!r} not found in the preset text"
    return new


def test_unmodified_copy_loads(tmp_path, rexrov_text, rexrov):
    veh = load_vehicle(_write(tmp_path, rexrov_text, "ok.toml"))
    np.testing.assert_array_equal(veh.M_v(), rexrov.M_v())


@pytest.mark.parametrize(
    "case, pattern, repl, key_regex",
    [
        ("missing mass", r"^mass = .*$", "", r"physical\.mass"),
        ("missing ixz", r"^ixz = .*$", "", r"inertia\.ixz"),
        ("negative mass", r"^mass = 1862\.87", "mass = -1862.87", r"\bmass\b"),
        ("negative volume", r"^volume = 1\.83826", "volume = -1.83826", r"\bvolume\b"),
        ("positive damping", r"^linear = \[-74\.82", "linear = [74.82", r"damping[._]linear"),
        ("positive quadratic damping", r"^quadratic = \[-748\.22", "quadratic = [748.22",
         r"damping[._]quadratic"),
        # |ixy| > sqrt(ixx iyy) ~ 646: positive diagonal but not positive definite
        ("non-PD inertia", r"^ixy = 1\.44", "ixy = 1000.0", r"\binertia\b"),
        ("negative ixx", r"^ixx = 525\.39", "ixx = -525.39", r"\binertia\b"),
        ("unknown key in section", r"^\[physical\]$", "[physical]\ncolour = 1.0", r"physical\.colour"),
        ("unknown top-level key", r"^name = ", "paint = 'yellow'\nname = ", r"\bpaint\b"),
        ("bad frame", r'^source_frame = "ros_flu"', 'source_frame = "enu"', r"source_frame"),
    ],
)
def test_bad_vehicle_file(tmp_path, rexrov_text, case, pattern, repl, key_regex):
    path = _write(tmp_path, _sub(rexrov_text, pattern, repl))
    with pytest.raises(VehicleError) as exc:
        load_vehicle(path)
    msg = str(exc.value)
    assert str(path) in msg, f"{case}: message does not name the file: {msg}"
    assert re.search(key_regex, msg), f"{case}: message does not name the key: {msg}"


def test_positive_damping_names_dof(tmp_path, rexrov_text):
    text = _sub(rexrov_text, r"^linear = \[-74\.82, -69\.48", "linear = [-74.82, 69.48")
    with pytest.raises(VehicleError, match="sway"):
        load_vehicle(_write(tmp_path, text))


def test_missing_file_and_bad_toml(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(VehicleError, match=re.escape(str(missing))):
        load_vehicle(missing)
    bad = _write(tmp_path, "name = [unclosed\n", "syntax.toml")
    with pytest.raises(VehicleError, match=re.escape(str(bad))):
        load_vehicle(bad)
    with pytest.raises(VehicleError, match="no_such_vehicle"):
        load_vehicle("no_such_vehicle")
