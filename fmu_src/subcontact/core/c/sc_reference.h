/* sc_reference: the reference generator's profiles (paper Sec. 4) and the quintic smooth step.
 *
 * Every channel is value + amplitude * shape(t) with an analytic time derivative (core/reference.py's
 * docstring lists the kinds). The paper's cases: Sec. 4.1 z_d = 1.5 m, theta_d = 0, lambda_d = 170 N;
 * Sec. 4.2 z_d = 1 + 0.5 sin(2 pi t / 5) m.
 *
 * C99, no globals, no allocation, no I/O; only libm (sin, cos). Parameters are plain data. */
#ifndef SC_REFERENCE_H
#define SC_REFERENCE_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* profile kinds: the ReferenceGenerator FMU's ref.<channel>.kind codes (fmu_glue/specs.py PROFILE_CODES) */
enum {
    SC_PROFILE_CONSTANT = 0,
    SC_PROFILE_STEP = 1,
    SC_PROFILE_SMOOTH_STEP = 2,
    SC_PROFILE_SINUSOID = 3,
    SC_PROFILE_RAMP = 4,
    /* the sinusoid on the smoothed time tau = t0 + duration s((t - t0) / duration), s the quintic step: the
       argument sweeps 2 pi duration / period from phase and stops, at rest at both ends. Two channels with the
       same t0, duration, period and phases 90 deg apart move a point along a circle's arc (a path over a
       hull, docs/physics.md) */
    SC_PROFILE_SMOOTH_SINUSOID = 5
};

#define SC_REFERENCE_OK 0
#define SC_REFERENCE_EINVAL (-1)

/* One channel: value + amplitude * shape(t). SI units of the channel (m, rad, N); times in s. */
typedef struct sc_profile {
    int32_t kind;       /* SC_PROFILE_* */
    int32_t pad_;       /* no implicit padding (memcpy) */
    double value;       /* constant / initial value / offset */
    double amplitude;   /* step height, sinusoid amplitude */
    double t0;          /* start of the step / smooth step / ramp; the sinusoid's time origin */
    double duration;    /* smooth_step, ramp (> 0) */
    double period;      /* sinusoid (> 0) */
    double phase;       /* sinusoid (rad) */
} sc_profile;

/* The ReferenceGenerator: q_d (six profiles: x, y, z, phi, theta, psi) and lambda_d. */
typedef struct sc_reference_params {
    sc_profile q[6];
    sc_profile lam;
} sc_reference_params;

/* 0, or SC_REFERENCE_EINVAL with a one-line message in msg (msg_len bytes, may be 0) naming the field:
 * kind outside 0-5, a non-finite number, duration <= 0 for smooth_step / ramp / smooth_sinusoid, period <= 0 for
 * a sinusoid or smooth_sinusoid. */
int sc_profile_check(const sc_profile *p, char *msg, size_t msg_len);

/* (value, rate) of one profile at t. */
void sc_profile_eval(const sc_profile *p, double t, double *value, double *rate);

/* q_d[6], q_dot_d[6], lambda_d at t (the ReferenceGenerator's outputs). */
void sc_reference_eval(const sc_reference_params *p, double t, double q_d[6], double q_dot_d[6],
                       double *lambda_d);

/* The quintic smooth step b(s) = 10 s^3 - 15 s^4 + 6 s^5 on [0, 1] (0 before, 1 after) and db/ds =
 * 30 s^2 (1 - s)^2: zero rate and acceleration at both ends. The smooth_step profile and the supervisor's
 * reference blends (B1) use it. */
void sc_quintic_step(double s, double *b, double *db);

#ifdef __cplusplus
}
#endif

#endif /* SC_REFERENCE_H */
