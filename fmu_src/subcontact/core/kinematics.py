"""Kinematics of the 6-DOF vehicle (paper eq. (2); Fossen 2011 ch. 2).

q = (x, y, z, phi, theta, psi): position of the body origin in NED and roll-pitch-yaw (ZYX) angles.
v = (u, v, w, p, q, r): linear and angular velocity in the body frame.

Paper notation:   v = J_v(q) q_dot,   J_v = J_R^T J_q,   J_q = diag(I, J_theta),
                  J_R = diag(R, R) with R = R_v^0 (body -> NED), J_theta = R T^{-1}.
Hence             J_v = diag(R^T, T^{-1})   and   q_dot = J_v^{-1} v = diag(R, T) v   (Fossen's J(eta)).

Functions here work on plain floats (the per-step hot path); ``*_matrix`` variants return numpy
arrays for tests and analysis.
"""

from __future__ import annotations

import numpy as np

try:
    import cython
except ImportError:  # pure Python without Cython installed
    from . import _cython_pure as cython

if cython.compiled:  # the C library's functions: the same libm calls as Python's math module
    from cython.cimports.libc.math import cos, sin, tan
else:
    from math import cos, sin, tan

__all__ = [
    "rotation",
    "rotation_cs",
    "euler_rate_matrix",
    "euler_rate_matrix_cs",
    "pose_maps",
    "trig_cs",
    "q_dot_from_v",
    "q_dot_rt",
    "map_u_q_rt",
    "map_u_q_to_u",
    "J_v_matrix",
    "rotation_matrix",
]


def rotation(phi: float, theta: float, psi: float) -> tuple[float, ...]:
    """R = R_z(psi) R_y(theta) R_x(phi), body -> NED, row-major 9-tuple (Fossen 2011 eq. (2.18))."""
    return rotation_cs(cos(phi), sin(phi), cos(theta), sin(theta), cos(psi), sin(psi))


def rotation_cs(cph: float, sph: float, cth: float, sth: float, cps: float, sps: float):
    """R of eq. (2.18) from the cosines and sines of (phi, theta, psi) (the hot path computes them once)."""
    return (
        cps * cth, -sps * cph + cps * sth * sph, sps * sph + cps * cph * sth,
        sps * cth, cps * cph + sph * sth * sps, -cps * sph + sth * sps * cph,
        -sth, cth * sph, cth * cph,
    )


def euler_rate_matrix(phi: float, theta: float) -> tuple[float, ...]:
    """T(phi, theta) with (phi, theta, psi)_dot = T omega_b, row-major (Fossen 2011 eq. (2.29)).

    Singular at theta = +-pi/2 (the roll-pitch-yaw representation's gimbal lock).
    """
    return euler_rate_matrix_cs(cos(phi), sin(phi), cos(theta), tan(theta))


def euler_rate_matrix_cs(cph: float, sph: float, cth: float, tth: float):
    """T of eq. (2.29) from cos, sin of phi and cos, tan of theta."""
    return (
        1.0, sph * tth, cph * tth,
        0.0, cph, -sph,
        0.0, sph / cth, cph / cth,
    )


def pose_maps(phi: float, theta: float, psi: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(R, T) at one pose, from a single evaluation of the trigonometric functions (hot path)."""
    cph: float; sph: float; cth: float; sth: float; cps: float; sps: float; tth: float
    cph, sph, cth, sth, cps, sps, tth = trig_cs(phi, theta, psi)
    return rotation_cs(cph, sph, cth, sth, cps, sps), euler_rate_matrix_cs(cph, sph, cth, tth)


def trig_cs(phi: float, theta: float, psi: float):
    """(cos phi, sin phi, cos theta, sin theta, cos psi, sin psi, tan theta): every trigonometric value
    that R (2.18) and T (2.29) need, computed once."""
    return cos(phi), sin(phi), cos(theta), sin(theta), cos(psi), sin(psi), tan(theta)


def q_dot_from_v(q, v, RT=None) -> tuple[float, ...]:
    """q_dot = J_v(q)^{-1} v = (R v_1, T v_2) (paper eq. (2) solved for q_dot).

    RT: (R, T) = pose_maps(q[3], q[4], q[5]) if the caller already has them.
    """
    R, T = pose_maps(q[3], q[4], q[5]) if RT is None else RT
    return q_dot_rt(R, T, v)


def q_dot_rt(R, T, v):
    """q_dot = (R v_1, T v_2) from R and T (row-major 9-tuples) and v: eq. (2) solved for q_dot."""
    r0: float; r1: float; r2: float; r3: float; r4: float; r5: float; r6: float; r7: float; r8: float
    t0: float; t1: float; t2: float; t3: float; t4: float; t5: float; t6: float; t7: float; t8: float
    v0: float; v1: float; v2: float; v3: float; v4: float; v5: float
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
    t0, t1, t2, t3, t4, t5, t6, t7, t8 = T    # T = [[1, ., .], [0, ., .], [0, ., .]]
    v0, v1, v2, v3, v4, v5 = v
    return (
        r0 * v0 + r1 * v1 + r2 * v2,
        r3 * v0 + r4 * v1 + r5 * v2,
        r6 * v0 + r7 * v1 + r8 * v2,
        v3 + t1 * v4 + t2 * v5,
        t4 * v4 + t5 * v5,
        t7 * v4 + t8 * v5,
    )


def v_from_q_dot(q, qd) -> tuple[float, ...]:
    """v = J_v(q) q_dot = (R^T p_dot, T^{-1} Theta_dot) (paper eq. (2))."""
    R = rotation(q[3], q[4], q[5])
    cph, sph = cos(q[3]), sin(q[3])
    cth, sth = cos(q[4]), sin(q[4])
    a, b, c, d, e, f = qd
    return (
        R[0] * a + R[3] * b + R[6] * c,
        R[1] * a + R[4] * b + R[7] * c,
        R[2] * a + R[5] * b + R[8] * c,
        d - sth * f,
        cph * e + cth * sph * f,
        -sph * e + cth * cph * f,
    )


def map_u_q_to_u(q, u_q, RT=None) -> tuple[float, ...]:
    """u = J_v(q)^{-T} u_q = (R^T u_q,1..3 , T^T u_q,4..6) (paper eq. (35)).

    Inverse of eq. (4), u_q = J_v^T u; J_v^{-1} = diag(R, T) so J_v^{-T} = diag(R^T, T^T).
    RT: (R, T) = pose_maps(q[3], q[4], q[5]) if the caller already has them.
    """
    R, T = pose_maps(q[3], q[4], q[5]) if RT is None else RT
    return map_u_q_rt(R, T, u_q)


def map_u_q_rt(R, T, u_q):
    """u = (R^T u_q,1..3 , T^T u_q,4..6) from R and T (row-major 9-tuples): eq. (35)."""
    r0: float; r1: float; r2: float; r3: float; r4: float; r5: float; r6: float; r7: float; r8: float
    t0: float; t1: float; t2: float; t3: float; t4: float; t5: float; t6: float; t7: float; t8: float
    a: float; b: float; c: float; d: float; e: float; f: float
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
    t0, t1, t2, t3, t4, t5, t6, t7, t8 = T
    a, b, c, d, e, f = u_q
    return (
        r0 * a + r3 * b + r6 * c,
        r1 * a + r4 * b + r7 * c,
        r2 * a + r5 * b + r8 * c,
        d,  # T[0]=1, T[3]=T[6]=0
        t1 * d + t4 * e + t7 * f,
        t2 * d + t5 * e + t8 * f,
    )


def rotation_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    return np.array(rotation(phi, theta, psi)).reshape(3, 3)


def J_v_matrix(q) -> np.ndarray:
    """J_v(q) = J_R^T J_q = diag(R^T, T^{-1}) as a 6x6 array (paper eq. (2))."""
    J = np.zeros((6, 6))
    J[0:3, 0:3] = rotation_matrix(q[3], q[4], q[5]).T
    J[3:6, 3:6] = np.linalg.inv(np.array(euler_rate_matrix(q[3], q[4])).reshape(3, 3))
    return J
