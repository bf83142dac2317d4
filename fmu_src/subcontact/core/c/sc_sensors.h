/* sc_sensors: sampling at a group's own rate, zero-order hold, delay in samples, noise, bias, quantisation.
 *
 * The one implementation: the Python core (subcontact.core.sensors, through subcontact.core._io_c) and the
 * standalone Sensors FMU both run this file. A measurement channel c of group g, sampled at
 * t_j = t_0 + j N_g h (h the communication step, N_g = period_g / h an integer, N_g = 1 for period 0):
 *
 *     m_j    = Q_c( x_c(t_j) + b_c + sigma_c n_j ),     n_j ~ N(0, 1) independent, from sc_rng
 *     Q_c(y) = q_c round(y / q_c)   (mid-tread quantiser, round half to even; q_c = 0: none)
 *     y(t)   = m_{j - d_g}  for t_j <= t < t_{j+1}     (zero-order hold, delay d_g samples;
 *                                                       before d_g samples exist: the first, m_0)
 *
 * With sigma = b = q = 0, period = h and d = 0 the output is x(t_k) itself, bit for bit (no arithmetic on
 * a channel without noise, bias or quantum).
 *
 * Noise: one sc_rng stream per sensor set, seeded with `seed`. The noise of a group's next sample is drawn
 * when the current one is committed (sc_sensors_advance), n_channels normals in channel order, groups in
 * order, and only for a group with a non-zero noise_std; the first samples' noise is drawn by
 * sc_sensors_init in the same order. The state holds the generator: restoring a state replays the noise;
 * measuring several times at one instant uses the same n_j.
 *
 * C99, fixed-size arrays, caller-owned plain-data structs (memcpy-able), no allocation, no globals, no I/O,
 * only libm. int functions return 0 or a negative SC_SEN_E* code with a one-line message in msg. */
#ifndef SC_SENSORS_H
#define SC_SENSORS_H

#include <stddef.h>
#include <stdint.h>

#include "sc_rng.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SC_SEN_MAX_GROUPS 8
#define SC_SEN_MAX_CHANNELS 16       /* over all groups */
#define SC_SEN_MAX_DELAY 255         /* samples */
#define SC_SEN_NAME_LEN 24           /* group and channel names, NUL included */

#define SC_SEN_EPARAM (-1)           /* an invalid parameter (msg names it) */
#define SC_SEN_ESTEP (-2)            /* a sample period that is not an integer multiple of the step */

typedef struct sc_sensors_params {
    int32_t n_groups;                             /* 1..SC_SEN_MAX_GROUPS */
    int32_t n_channels[SC_SEN_MAX_GROUPS];        /* channels of each group (>= 1) */
    double period[SC_SEN_MAX_GROUPS];             /* s, >= 0 (0: every step) */
    int32_t delay[SC_SEN_MAX_GROUPS];             /* samples, 0..SC_SEN_MAX_DELAY */
    double noise_std[SC_SEN_MAX_CHANNELS];        /* per channel in group order, >= 0 */
    double bias[SC_SEN_MAX_CHANNELS];
    double quantum[SC_SEN_MAX_CHANNELS];          /* >= 0, 0: none */
    uint64_t seed;
    char group_name[SC_SEN_MAX_GROUPS][SC_SEN_NAME_LEN];     /* for messages ("" allowed) */
    char channel_name[SC_SEN_MAX_CHANNELS][SC_SEN_NAME_LEN];
} sc_sensors_params;

typedef struct sc_sensors_state {
    int64_t k;                                    /* step index */
    double h;                                     /* the step of the last advance (valid if has_h) */
    int32_t has_h;
    int32_t steps[SC_SEN_MAX_GROUPS];             /* N_g for h (1 before the first advance) */
    int32_t held_valid[SC_SEN_MAX_GROUPS];
    int32_t fifo_len[SC_SEN_MAX_GROUPS];          /* committed samples kept, <= delay + 1 */
    int32_t fifo_head[SC_SEN_MAX_GROUPS];         /* ring index of the oldest */
    int32_t pad_;
    double held[SC_SEN_MAX_CHANNELS];             /* the held output */
    double noise[SC_SEN_MAX_CHANNELS];            /* n_j of the next sample */
    double fifo[SC_SEN_MAX_DELAY + 1][SC_SEN_MAX_CHANNELS];   /* ring of committed samples per group */
    sc_rng_state rng;
} sc_sensors_state;

/* Validate the parameters: 0 or SC_SEN_EPARAM, msg naming the parameter as the FMU does
 * ('<group>.period', 'noise_std.<channel>'). */
int sc_sensors_check(const sc_sensors_params *p, char *msg, size_t msg_len);

/* N_g = period / h (an integer to 1e-9 relative; 1 for period 0) for group g, or SC_SEN_ESTEP. */
int sc_sensors_steps_per_sample(double period, double h, int32_t *steps);

/* Q(y) = q round(y / q), round half to even (q = 0: y). */
double sc_sensors_quantise(double y, double q);

/* The initial state: k = 0, nothing committed, the generator seeded, the first samples' noise drawn. */
int sc_sensors_init(const sc_sensors_params *p, sc_sensors_state *s, char *msg, size_t msg_len);

/* y(t_k) for the inputs x(t_k) (all channels, group order); the state is not changed. */
void sc_sensors_measure(const sc_sensors_params *p, const sc_sensors_state *s, const double *x, double *y);

/* Commit step k (inputs x(t_k)) and move to k + 1 with step h: at a group's sample instant its sample
 * joins the delay line, its output is held and the next sample's noise is drawn. 0 or SC_SEN_ESTEP (msg
 * names '<group>.period'; the state is then unchanged). */
int sc_sensors_advance(const sc_sensors_params *p, sc_sensors_state *s, const double *x, double h,
                       char *msg, size_t msg_len);

/* An activation of group g (0 .. n_groups - 1) by the host instead of the step grid (the FMI 3.0 Sensors: one
 * input clock per group): y of group g's channels (y[c] for the channels c of g, in the all-channels layout of
 * sc_sensors_measure; the others are not written) is this sample, m_j through the delay line, and the sample is
 * committed as sc_sensors_advance commits one at a sample instant (delay line, held output, the next sample's
 * noise drawn). Activating the groups that sample at t_k in group order draws the noise that sc_sensors_advance
 * draws at step k, so the clocked and the stepped sensors give the same numbers. The step index k and the
 * other groups are not changed. */
void sc_sensors_activate(const sc_sensors_params *p, sc_sensors_state *s, int g, const double *x, double *y);

/* 0 if s is a state these parameters can have (a restored or deserialized one), else SC_SEN_EPARAM. */
int sc_sensors_state_check(const sc_sensors_params *p, const sc_sensors_state *s, char *msg, size_t msg_len);

#ifdef __cplusplus
}
#endif

#endif /* SC_SENSORS_H */
