/* sc_current: the ocean current's velocity over time (Fossen 2021, Sec. 10.3; core/current.py has the
 * model): constant V_mean plus, if sigma > 0, a first-order Gauss-Markov variation per NED component
 * sampled at knots t_j = j T (T = interval) in its exact discretisation
 *     V_{j+1} = V_mean + a (V_j - V_mean) + b xi_j,   a = exp(-T / tau),  b = sigma sqrt(1 - a^2)
 * from its stationary distribution V_0 = V_mean + sigma xi_0, xi ~ N(0, 1) from sc_rng (seeded with the
 * current's seed, three normals per knot in the order N, E, D), and linear between the knots:
 *     V(t) = V_j + (t / T - j) (V_{j+1} - V_j),   j = floor(t / T).
 * A function of absolute time t >= 0 alone (an earlier t restarts from the seed), independent of the
 * communication step. C99, libm only; the state is plain data (memcpy = FMU get/set state). */
#ifndef SC_CURRENT_H
#define SC_CURRENT_H

#include <stdint.h>

#include "sc_rng.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct sc_current_params {
    double velocity[3];   /* V_mean (NED, m/s) */
    double tau;           /* correlation time (s), > 0 */
    double sigma;         /* stationary standard deviation per component (m/s), >= 0; 0: constant */
    double interval;      /* T, between the knots (s), > 0 */
    double a, b;          /* exp(-T / tau), sigma sqrt(1 - a^2) */
    uint64_t seed;
} sc_current_params;

typedef struct sc_current_state {
    int64_t j;            /* index of the left knot */
    double left[3];       /* V_j */
    double right[3];      /* V_{j+1} */
    sc_rng_state rng;
} sc_current_state;

/* how a check's message names the parameters: as the FMU's variables (current.tau, vehicle.D_lin.surge) or
 * as the Python API's fields (tau, damping_linear.surge) */
#define SC_NAMES_FMU 0
#define SC_NAMES_API 1

/* Check the current's parameters: velocity finite, tau > 0, interval > 0, sigma >= 0 (all finite). Returns 0,
 * or -1 with a one-line message naming the parameter in msg (at most len bytes). */
int sc_current_check(const double velocity[3], double tau, double sigma, double interval, int names, char *msg,
                     unsigned long len);

/* Fill p (a and b derived). The caller has checked the parameters (sc_current_check). */
void sc_current_init(sc_current_params *p, const double velocity[3], double tau, double sigma, double interval,
                     uint64_t seed);

/* The state at t = 0: the generator seeded, V_0 and V_1 drawn (sigma > 0). */
void sc_current_restart(const sc_current_params *p, sc_current_state *s);

/* V(t) into V[3]. Returns 0, or -1 if sigma > 0 and t is not a finite time in [0, 2^52 T]. */
int sc_current_value_at(const sc_current_params *p, sc_current_state *s, double t, double V[3]);

/* The current over the step [t, t + h]: V0 = V(t), V1 = V(t + h), A = (V1 - V0) / h. Returns 0 or -1. */
int sc_current_over(const sc_current_params *p, sc_current_state *s, double t, double h, double V0[3],
                    double A[3], double V1[3]);

#ifdef __cplusplus
}
#endif

#endif /* SC_CURRENT_H */
