/* sc_dynamics: the free-vehicle terms of paper eq. (1), M_v v_dot + C_v(v) v + D_v(v) v + g_v(q) = u + F_c.
 *
 * C_v(v) = m2c(M_v, v) (Fossen 2011 Thm. 3.2 / eq. (6.43)): with (a, b) = M_v v,
 * C = [[0, -S(a)], [-S(a), -S(b)]], skew-symmetric (v^T C v = 0, the paper's passivity, Sec. 2.1).
 * D_v(v) = -diag(X_u, ..., N_r) - diag(X_u|u|, ..., N_r|r|) diag(|v|) (SNAME derivatives < 0).
 * g_v(q): weight W at r_g, buoyancy B at r_b (Fossen 2011 eq. (4.6)).
 * C99, libm only, no state. */
#ifndef SC_DYNAMICS_H
#define SC_DYNAMICS_H

#ifdef __cplusplus
extern "C" {
#endif

/* M_RB = [[m I, -m S(r_g)], [m S(r_g), I_o]] (Fossen 2011 eq. (3.44)): the rigid-body inertia about the
 * body origin, I_o the rotational inertia about it (row-major 3x3), row-major 6x6 out. */
/* weight W = m g and buoyancy B = rho g V, N (paper eq. (4), Fossen 2011 eq. (4.5)): the restoring forces' sizes */
double sc_weight(double m, double g);
double sc_buoyancy(double rho, double g, double V);

void sc_rigid_body_inertia(double m, const double r_g[3], const double I_o[9], double M_RB[36]);

/* Mi = M^{-1} of the row-major 6x6 matrix M (Gauss-Jordan elimination with partial pivoting): 0, or -1 if M
 * is singular (Mi undefined). The one M_v^{-1} of the plant (sc_plant_derive) and of the force-loop bound. */
int sc_mat6_inverse(const double M[36], double Mi[36]);

/* out = M v, M row-major 6x6. */
void sc_mat6_vec(const double M[36], const double v[6], double out[6]);

/* C(ab) x with ab = (a, b) = M_v v: (-a x x_2, -a x x_1 - b x x_2); C_v(v) v for x = v. */
void sc_coriolis_vector(const double ab[6], const double x[6], double out[6]);

/* The diagonal of D_v(v): -(lin_i + quad_i |v_i|). */
void sc_damping_diagonal(const double lin[6], const double quad[6], const double v[6], double out[6]);

/* D_v(v) v = -(lin_i + quad_i |v_i|) v_i. */
void sc_damping_vector(const double lin[6], const double quad[6], const double v[6], double out[6]);

/* (W - B, x_g W - x_b B, y_g W - y_b B, z_g W - z_b B): the constants of g_v(q). */
void sc_restoring_coefficients(double W, double B, const double r_g[3], const double r_b[3], double coef[4]);

/* g_v from its constants and the body-frame down direction d = R^T e_z = third row of R:
 * g_v = -((W - B) d, (r_g W - r_b B) x d) (Fossen 2011 eq. (4.6)). */
void sc_restoring_from_down(const double coef[4], double d0, double d1, double d2, double out[6]);

/* U(q) = -W z_G + B z_B (NED, z down), z_G = z + (R r_g)_z, z_B = z + (R r_b)_z: the potential whose
 * gradient, mapped to the body frame, is g_v(q). */
double sc_potential_energy(double W, double B, const double r_g[3], const double r_b[3], const double q[6]);

#ifdef __cplusplus
}
#endif

#endif /* SC_DYNAMICS_H */
