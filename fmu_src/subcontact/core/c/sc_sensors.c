/* sc_sensors: sample, hold, delay, noise, bias, quantisation (sc_sensors.h). */
#include "sc_sensors.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

static void set_msg(char *msg, size_t len, const char *fmt, ...)
{
    va_list ap;
    if (!msg || len == 0)
        return;
    va_start(ap, fmt);
    vsnprintf(msg, len, fmt, ap);
    va_end(ap);
}

/* first channel of group g */
static int first_channel(const sc_sensors_params *p, int g)
{
    int i, c = 0;
    for (i = 0; i < g; ++i)
        c += p->n_channels[i];
    return c;
}

int sc_sensors_check(const sc_sensors_params *p, char *msg, size_t msg_len)
{
    int g, c, total = 0;
    if (p->n_groups < 1 || p->n_groups > SC_SEN_MAX_GROUPS) {
        set_msg(msg, msg_len, "the number of sensor groups must be 1 to %d, got %d", SC_SEN_MAX_GROUPS,
                (int)p->n_groups);
        return SC_SEN_EPARAM;
    }
    for (g = 0; g < p->n_groups; ++g) {
        if (p->n_channels[g] < 1 || total + p->n_channels[g] > SC_SEN_MAX_CHANNELS) {
            set_msg(msg, msg_len, "sensor group '%.*s': %d channels (at most %d channels in all)",
                    SC_SEN_NAME_LEN, p->group_name[g], (int)p->n_channels[g], SC_SEN_MAX_CHANNELS);
            return SC_SEN_EPARAM;
        }
        total += p->n_channels[g];
        if (!isfinite(p->period[g]) || !(p->period[g] >= 0.0)) {
            set_msg(msg, msg_len, "'%.*s.period' must be a finite number >= 0 s, got %g", SC_SEN_NAME_LEN,
                    p->group_name[g], p->period[g]);
            return SC_SEN_EPARAM;
        }
        if (p->delay[g] < 0 || p->delay[g] > SC_SEN_MAX_DELAY) {
            set_msg(msg, msg_len, "'%.*s.delay' must be an integer from 0 to %d (samples), got %d",
                    SC_SEN_NAME_LEN, p->group_name[g], SC_SEN_MAX_DELAY, (int)p->delay[g]);
            return SC_SEN_EPARAM;
        }
    }
    for (c = 0; c < total; ++c) {
        const char *name = p->channel_name[c];
        if (!isfinite(p->noise_std[c]) || !(p->noise_std[c] >= 0.0)) {
            set_msg(msg, msg_len, "'noise_std.%.*s' must be a finite number >= 0, got %g", SC_SEN_NAME_LEN, name,
                    p->noise_std[c]);
            return SC_SEN_EPARAM;
        }
        if (!isfinite(p->bias[c])) {
            set_msg(msg, msg_len, "'bias.%.*s' must be a finite number, got %g", SC_SEN_NAME_LEN, name, p->bias[c]);
            return SC_SEN_EPARAM;
        }
        if (!isfinite(p->quantum[c]) || !(p->quantum[c] >= 0.0)) {
            set_msg(msg, msg_len, "'quantum.%.*s' must be a finite number >= 0, got %g", SC_SEN_NAME_LEN, name,
                    p->quantum[c]);
            return SC_SEN_EPARAM;
        }
    }
    return 0;
}

int sc_sensors_steps_per_sample(double period, double h, int32_t *steps)
{
    double n;
    if (period == 0.0) {
        *steps = 1;
        return 0;
    }
    n = nearbyint(period / h);          /* round half to even, as Python's round */
    if (!(n >= 1.0) || !(n <= 2147483647.0) || fabs(n * h - period) > 1e-9 * period)
        return SC_SEN_ESTEP;
    *steps = (int32_t)n;
    return 0;
}

double sc_sensors_quantise(double y, double q)
{
    return q > 0.0 ? q * nearbyint(y / q) : y;    /* mid-tread, round half to even */
}

static int has_noise(const sc_sensors_params *p, int g)
{
    int c, c0 = first_channel(p, g);
    for (c = c0; c < c0 + p->n_channels[g]; ++c)
        if (p->noise_std[c] != 0.0)
            return 1;
    return 0;
}

/* the next sample's noise of group g: n normals in channel order, or zeros (no draw) without noise */
static void draw(const sc_sensors_params *p, sc_sensors_state *s, int g)
{
    int c0 = first_channel(p, g), c;
    if (has_noise(p, g))
        sc_rng_normals(&s->rng, s->noise + c0, p->n_channels[g]);
    else
        for (c = c0; c < c0 + p->n_channels[g]; ++c)
            s->noise[c] = 0.0;
}

int sc_sensors_init(const sc_sensors_params *p, sc_sensors_state *s, char *msg, size_t msg_len)
{
    int g, rc = sc_sensors_check(p, msg, msg_len);
    if (rc != 0)
        return rc;
    memset(s, 0, sizeof *s);
    for (g = 0; g < p->n_groups; ++g)
        s->steps[g] = 1;
    sc_rng_seed(&s->rng, p->seed);
    for (g = 0; g < p->n_groups; ++g)
        draw(p, s, g);
    return 0;
}

/* m_j = Q(x + b + sigma n) of group g (no arithmetic where b, sigma or q is 0) */
static void sample(const sc_sensors_params *p, const sc_sensors_state *s, int g, const double *x, double *m)
{
    int c0 = first_channel(p, g), i;
    for (i = 0; i < p->n_channels[g]; ++i) {
        int c = c0 + i;
        double y = x[c];
        if (p->bias[c] != 0.0)
            y = y + p->bias[c];
        if (p->noise_std[c] != 0.0)
            y = y + p->noise_std[c] * s->noise[c];
        if (p->quantum[c] != 0.0)
            y = sc_sensors_quantise(y, p->quantum[c]);
        m[i] = y;
    }
}

/* the output of group g at one of its sample instants: the current sample, through the delay line */
static void sampled_output(const sc_sensors_params *p, const sc_sensors_state *s, int g, const double *x, double *y)
{
    int c0 = first_channel(p, g), nc = p->n_channels[g], d = p->delay[g], i;
    int len = s->fifo_len[g];
    if (d == 0 || len == 0) {
        sample(p, s, g, x, y);
        return;
    }
    {
        /* fifo[-d] when d samples exist, else the first, fifo[0] */
        int pos = len >= d ? len - d : 0;
        int slot = (s->fifo_head[g] + pos) % (SC_SEN_MAX_DELAY + 1);
        for (i = 0; i < nc; ++i)
            y[i] = s->fifo[slot][c0 + i];
    }
}

/* the output of group g at step k: at a sample instant from the current sample, else held */
static void group_output(const sc_sensors_params *p, const sc_sensors_state *s, int g, const double *x, double *y)
{
    int c0 = first_channel(p, g), nc = p->n_channels[g], i;
    if (s->k % s->steps[g] == 0 || !s->held_valid[g]) {
        sampled_output(p, s, g, x, y);
        return;
    }
    for (i = 0; i < nc; ++i)
        y[i] = s->held[c0 + i];
}

/* commit a sample of group g (inputs x, its output y): the sample joins the delay line (which keeps
 * delay + 1), y is held, the next sample's noise is drawn */
static void commit(const sc_sensors_params *p, sc_sensors_state *s, int g, const double *x, const double *y)
{
    int c0 = first_channel(p, g), nc = p->n_channels[g], slot, i;
    double m[SC_SEN_MAX_CHANNELS];
    sample(p, s, g, x, m);
    if (s->fifo_len[g] == p->delay[g] + 1) {
        s->fifo_head[g] = (s->fifo_head[g] + 1) % (SC_SEN_MAX_DELAY + 1);
        s->fifo_len[g] -= 1;
    }
    slot = (s->fifo_head[g] + s->fifo_len[g]) % (SC_SEN_MAX_DELAY + 1);
    for (i = 0; i < nc; ++i)
        s->fifo[slot][c0 + i] = m[i];
    s->fifo_len[g] += 1;
    for (i = 0; i < nc; ++i)
        s->held[c0 + i] = y[i];
    s->held_valid[g] = 1;
    draw(p, s, g);
}

void sc_sensors_measure(const sc_sensors_params *p, const sc_sensors_state *s, const double *x, double *y)
{
    int g;
    for (g = 0; g < p->n_groups; ++g) {
        int c0 = first_channel(p, g);
        group_output(p, s, g, x, y + c0);
    }
}

int sc_sensors_advance(const sc_sensors_params *p, sc_sensors_state *s, const double *x, double h,
                       char *msg, size_t msg_len)
{
    int32_t steps[SC_SEN_MAX_GROUPS];
    int g;
    for (g = 0; g < p->n_groups; ++g)
        if (sc_sensors_steps_per_sample(p->period[g], h, &steps[g]) != 0) {
            set_msg(msg, msg_len, "'%.*s.period' = %.15g s is not an integer multiple of the communication step "
                    "%.15g s", SC_SEN_NAME_LEN, p->group_name[g], p->period[g], h);
            return SC_SEN_ESTEP;
        }
    for (g = 0; g < p->n_groups; ++g)
        s->steps[g] = steps[g];
    s->h = h;
    s->has_h = 1;
    for (g = 0; g < p->n_groups; ++g) {
        if (s->k % s->steps[g] == 0 || !s->held_valid[g]) {
            double y[SC_SEN_MAX_CHANNELS];
            sampled_output(p, s, g, x, y);
            commit(p, s, g, x, y);
        }
    }
    s->k += 1;
    return 0;
}

void sc_sensors_activate(const sc_sensors_params *p, sc_sensors_state *s, int g, const double *x, double *y)
{
    sampled_output(p, s, g, x, y + first_channel(p, g));
    commit(p, s, g, x, y + first_channel(p, g));
}

int sc_sensors_state_check(const sc_sensors_params *p, const sc_sensors_state *s, char *msg, size_t msg_len)
{
    int g, c, total = first_channel(p, p->n_groups);
    if (s->k < 0 || (s->has_h != 0 && s->has_h != 1) || (s->has_h && !(s->h > 0.0 && isfinite(s->h)))) {
        set_msg(msg, msg_len, "sensor state: step index or step invalid");
        return SC_SEN_EPARAM;
    }
    for (g = 0; g < p->n_groups; ++g)
        if (s->steps[g] < 1 || s->fifo_len[g] < 0 || s->fifo_len[g] > p->delay[g] + 1 || s->fifo_head[g] < 0
            || s->fifo_head[g] > SC_SEN_MAX_DELAY || (s->held_valid[g] != 0 && s->held_valid[g] != 1)) {
            set_msg(msg, msg_len, "sensor state: the delay line of group '%.*s' is invalid", SC_SEN_NAME_LEN,
                    p->group_name[g]);
            return SC_SEN_EPARAM;
        }
    for (c = 0; c < total; ++c)
        if (!isfinite(s->noise[c]) || !isfinite(s->held[c])) {
            set_msg(msg, msg_len, "sensor state: a non-finite value of channel '%.*s'", SC_SEN_NAME_LEN,
                    p->channel_name[c]);
            return SC_SEN_EPARAM;
        }
    if ((s->rng.s[0] | s->rng.s[1] | s->rng.s[2] | s->rng.s[3]) == 0) {
        set_msg(msg, msg_len, "sensor state: the generator's state is zero");
        return SC_SEN_EPARAM;
    }
    return 0;
}
