/* sc_kinematics: R (2.18), T (2.29), q_dot (2), the wrench map (35). See sc_kinematics.h. */
#include "sc_kinematics.h"

#include <math.h>

void sc_trig_cs(double phi, double theta, double psi, sc_trig *t)
{
    t->cph = cos(phi);
    t->sph = sin(phi);
    t->cth = cos(theta);
    t->sth = sin(theta);
    t->cps = cos(psi);
    t->sps = sin(psi);
    t->tth = tan(theta);
}

/* Fossen 2011 eq. (2.18) */
void sc_rotation_cs(double cph, double sph, double cth, double sth, double cps, double sps, double R[9])
{
    R[0] = cps * cth;
    R[1] = -sps * cph + cps * sth * sph;
    R[2] = sps * sph + cps * cph * sth;
    R[3] = sps * cth;
    R[4] = cps * cph + sph * sth * sps;
    R[5] = -cps * sph + sth * sps * cph;
    R[6] = -sth;
    R[7] = cth * sph;
    R[8] = cth * cph;
}

/* Fossen 2011 eq. (2.29) */
void sc_euler_rate_cs(double cph, double sph, double cth, double tth, double T[9])
{
    T[0] = 1.0;
    T[1] = sph * tth;
    T[2] = cph * tth;
    T[3] = 0.0;
    T[4] = cph;
    T[5] = -sph;
    T[6] = 0.0;
    T[7] = sph / cth;
    T[8] = cph / cth;
}

void sc_pose_maps(const sc_trig *t, double R[9], double T[9])
{
    sc_rotation_cs(t->cph, t->sph, t->cth, t->sth, t->cps, t->sps, R);
    sc_euler_rate_cs(t->cph, t->sph, t->cth, t->tth, T);
}

/* paper eq. (2): q_dot = J_v^{-1} v = diag(R, T) v */
void sc_q_dot_rt(const double R[9], const double T[9], const double v[6], double qd[6])
{
    const double v0 = v[0], v1 = v[1], v2 = v[2], v3 = v[3], v4 = v[4], v5 = v[5];
    qd[0] = R[0] * v0 + R[1] * v1 + R[2] * v2;
    qd[1] = R[3] * v0 + R[4] * v1 + R[5] * v2;
    qd[2] = R[6] * v0 + R[7] * v1 + R[8] * v2;
    qd[3] = v3 + T[1] * v4 + T[2] * v5;     /* T = [[1, ., .], [0, ., .], [0, ., .]] */
    qd[4] = T[4] * v4 + T[5] * v5;
    qd[5] = T[7] * v4 + T[8] * v5;
}

/* paper eq. (2): v = J_v q_dot, J_v = diag(R^T, T^{-1}),
 * T^{-1} = [[1, 0, -sth], [0, cph, cth sph], [0, -sph, cth cph]] */
void sc_v_from_q_dot(const double q[6], const double qd[6], double v[6])
{
    sc_trig t;
    double R[9];
    const double a = qd[0], b = qd[1], c = qd[2], d = qd[3], e = qd[4], f = qd[5];
    double cph, sph, cth, sth;
    sc_trig_cs(q[3], q[4], q[5], &t);
    sc_rotation_cs(t.cph, t.sph, t.cth, t.sth, t.cps, t.sps, R);
    cph = t.cph;
    sph = t.sph;
    cth = t.cth;
    sth = t.sth;
    v[0] = R[0] * a + R[3] * b + R[6] * c;
    v[1] = R[1] * a + R[4] * b + R[7] * c;
    v[2] = R[2] * a + R[5] * b + R[8] * c;
    v[3] = d - sth * f;
    v[4] = cph * e + cth * sph * f;
    v[5] = -sph * e + cth * cph * f;
}

/* paper eq. (35): u = J_v^{-T} u_q = (R^T u_q,1..3, T^T u_q,4..6) */
void sc_map_u_q_rt(const double R[9], const double T[9], const double u_q[6], double u[6])
{
    const double a = u_q[0], b = u_q[1], c = u_q[2], d = u_q[3], e = u_q[4], f = u_q[5];
    u[0] = R[0] * a + R[3] * b + R[6] * c;
    u[1] = R[1] * a + R[4] * b + R[7] * c;
    u[2] = R[2] * a + R[5] * b + R[8] * c;
    u[3] = d;   /* T[0] = 1, T[3] = T[6] = 0 */
    u[4] = T[1] * d + T[4] * e + T[7] * f;
    u[5] = T[2] * d + T[5] * e + T[8] * f;
}
