"""Kinematics of the 6-DOF vehicle (paper eq. (2); Fossen 2011 ch. 2).

q = (x, y, z, phi, theta, psi): position of the body origin in NED and roll-pitch-yaw (ZYX) angles.
v = (u, v, w, p, q, r): linear and angular velocity in the body frame.

Paper notation:   v = J_v(q) q_dot,   J_v = J_R^T J_q,   J_q = diag(I, J_theta),
                  J_R = diag(R, R) with R = R_v^0 (body -> NED), J_theta = R T^{-1}.
Hence             J_v = diag(R^T, T^{-1})   and   q_dot = J_v^{-1} v = diag(R, T) v   (Fossen's J(eta)).

The formulas are in C, ``core/c/sc_kinematics.c`` (R: Fossen 2011 eq. (2.18), T: eq. (2.29)), called
through ``subcontact.core._plant_c``; this module is their Python API on plain floats (tuples, row-major
9-tuples for 3x3 matrices); the ``*_matrix`` variants return numpy arrays for tests and analysis.
"""

from __future__ import annotations

import numpy as np

from . import _plant_c as _c

__all__ = [
    "rotation",
    "rotation_cs",
    "euler_rate_matrix",
    "euler_rate_matrix_cs",
    "pose_maps",
    "trig_cs",
    "q_dot_from_v",
    "q_dot_rt",
    "v_from_q_dot",
    "map_u_q_rt",
    "map_u_q_to_u",
    "J_v_matrix",
    "rotation_matrix",
]

#: (cos phi, sin phi, cos theta, sin theta, cos psi, sin psi, tan theta): every trigonometric value that
#: R (2.18) and T (2.29) need, computed once
trig_cs = _c.trig_cs
#: R of eq. (2.18) from the cosines and sines of (phi, theta, psi), row-major 9-tuple
rotation_cs = _c.rotation_cs
#: T of eq. (2.29) from cos, sin of phi and cos, tan of theta
euler_rate_matrix_cs = _c.euler_rate_matrix_cs
#: q_dot = (R v_1, T v_2) from R and T (row-major 9-tuples) and v: eq. (2) solved for q_dot
q_dot_rt = _c.q_dot_rt
#: u = (R^T u_q,1..3 , T^T u_q,4..6) from R and T: eq. (35)
map_u_q_rt = _c.map_u_q_rt
#: v = J_v(q) q_dot = (R^T p_dot, T^{-1} Theta_dot) (paper eq. (2))
v_from_q_dot = _c.v_from_q_dot


def rotation(phi: float, theta: float, psi: float) -> tuple[float, ...]:
    """R = R_z(psi) R_y(theta) R_x(phi), body -> NED, row-major 9-tuple (Fossen 2011 eq. (2.18))."""
    c = trig_cs(phi, theta, psi)
    return rotation_cs(c[0], c[1], c[2], c[3], c[4], c[5])


def euler_rate_matrix(phi: float, theta: float) -> tuple[float, ...]:
    """T(phi, theta) with (phi, theta, psi)_dot = T omega_b, row-major (Fossen 2011 eq. (2.29)).

    Singular at theta = +-pi/2 (the roll-pitch-yaw representation's gimbal lock).
    """
    c = trig_cs(phi, theta, 0.0)
    return euler_rate_matrix_cs(c[0], c[1], c[2], c[6])


def pose_maps(phi: float, theta: float, psi: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(R, T) at one pose, from a single evaluation of the trigonometric functions."""
    cph, sph, cth, sth, cps, sps, tth = trig_cs(phi, theta, psi)
    return rotation_cs(cph, sph, cth, sth, cps, sps), euler_rate_matrix_cs(cph, sph, cth, tth)


def q_dot_from_v(q, v, RT=None) -> tuple[float, ...]:
    """q_dot = J_v(q)^{-1} v = (R v_1, T v_2) (paper eq. (2) solved for q_dot).

    RT: (R, T) = pose_maps(q[3], q[4], q[5]) if the caller already has them.
    """
    R, T = pose_maps(q[3], q[4], q[5]) if RT is None else RT
    return q_dot_rt(R, T, v)


def map_u_q_to_u(q, u_q, RT=None) -> tuple[float, ...]:
    """u = J_v(q)^{-T} u_q = (R^T u_q,1..3 , T^T u_q,4..6) (paper eq. (35)).

    Inverse of eq. (4), u_q = J_v^T u; J_v^{-1} = diag(R, T) so J_v^{-T} = diag(R^T, T^T).
    RT: (R, T) = pose_maps(q[3], q[4], q[5]) if the caller already has them.
    """
    R, T = pose_maps(q[3], q[4], q[5]) if RT is None else RT
    return map_u_q_rt(R, T, u_q)


def rotation_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    return np.array(rotation(phi, theta, psi)).reshape(3, 3)


def J_v_matrix(q) -> np.ndarray:
    """J_v(q) = J_R^T J_q = diag(R^T, T^{-1}) as a 6x6 array (paper eq. (2))."""
    J = np.zeros((6, 6))
    J[0:3, 0:3] = rotation_matrix(q[3], q[4], q[5]).T
    J[3:6, 3:6] = np.linalg.inv(np.array(euler_rate_matrix(q[3], q[4])).reshape(3, 3))
    return J
