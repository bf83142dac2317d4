/* sc_kinematics: kinematics of the 6-DOF vehicle (paper eq. (2); Fossen 2011 ch. 2).
 *
 * q = (x, y, z, phi, theta, psi): NED position of the body origin and roll-pitch-yaw (ZYX) angles;
 * v = (u, v, w, p, q, r): body-frame linear and angular velocity.
 * J_v = J_R^T J_q = diag(R^T, T^{-1}), so q_dot = J_v^{-1} v = diag(R, T) v (Fossen's J(eta)).
 * Matrices are row-major double[9]. C99, libm only (cos, sin, tan), no state. */
#ifndef SC_KINEMATICS_H
#define SC_KINEMATICS_H

#ifdef __cplusplus
extern "C" {
#endif

/* Every trigonometric value that R (2.18) and T (2.29) need, computed once. */
typedef struct sc_trig {
    double cph, sph, cth, sth, cps, sps, tth;
} sc_trig;

/* (cos phi, sin phi, cos theta, sin theta, cos psi, sin psi, tan theta). */
void sc_trig_cs(double phi, double theta, double psi, sc_trig *t);

/* R = R_z(psi) R_y(theta) R_x(phi), body -> NED (Fossen 2011 eq. (2.18)). */
void sc_rotation_cs(double cph, double sph, double cth, double sth, double cps, double sps, double R[9]);

/* T(phi, theta), (phi, theta, psi)_dot = T omega_b (Fossen 2011 eq. (2.29)); singular at theta = +-pi/2. */
void sc_euler_rate_cs(double cph, double sph, double cth, double tth, double T[9]);

/* R and T of one pose from t. */
void sc_pose_maps(const sc_trig *t, double R[9], double T[9]);

/* q_dot = (R v_1, T v_2): paper eq. (2) solved for q_dot. */
void sc_q_dot_rt(const double R[9], const double T[9], const double v[6], double qd[6]);

/* v = J_v(q) q_dot = (R^T p_dot, T^{-1} Theta_dot) (paper eq. (2)). */
void sc_v_from_q_dot(const double q[6], const double qd[6], double v[6]);

/* u = J_v^{-T} u_q = (R^T u_q,1..3, T^T u_q,4..6) (paper eq. (35), the inverse of eq. (4)). */
void sc_map_u_q_rt(const double R[9], const double T[9], const double u_q[6], double u[6]);

#ifdef __cplusplus
}
#endif

#endif /* SC_KINEMATICS_H */
