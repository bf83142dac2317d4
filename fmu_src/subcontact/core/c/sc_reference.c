/* sc_reference: see sc_reference.h. */
#include "sc_reference.h"

#include <math.h>
#include <stdio.h>

/* math.pi (the double nearest pi) */
static const double SC_PI = 3.141592653589793238462643383279502884;

static int fail(char *msg, size_t msg_len, const char *what, const char *field, double got)
{
    if (msg != NULL && msg_len > 0)
        snprintf(msg, msg_len, "profile '%s' %s, got %g", field, what, got);
    return SC_REFERENCE_EINVAL;
}

int sc_profile_check(const sc_profile *p, char *msg, size_t msg_len)
{
    const double vals[6] = {p->value, p->amplitude, p->t0, p->duration, p->period, p->phase};
    static const char *const names[6] = {"value", "amplitude", "t0", "duration", "period", "phase"};
    int i;
    if (p->kind < SC_PROFILE_CONSTANT || p->kind > SC_PROFILE_SMOOTH_SINUSOID) {
        if (msg != NULL && msg_len > 0)
            snprintf(msg, msg_len, "profile 'kind' must be one of 0 (constant), 1 (step), 2 (smooth_step), "
                     "3 (sinusoid), 4 (ramp), 5 (smooth_sinusoid), got %ld", (long)p->kind);
        return SC_REFERENCE_EINVAL;
    }
    for (i = 0; i < 6; i++)
        if (!isfinite(vals[i]))
            return fail(msg, msg_len, "must be a finite number", names[i], vals[i]);
    if ((p->kind == SC_PROFILE_SMOOTH_STEP || p->kind == SC_PROFILE_RAMP) && !(p->duration > 0.0))
        return fail(msg, msg_len, p->kind == SC_PROFILE_RAMP ? "must be > 0 for ramp"
                                                             : "must be > 0 for smooth_step", "duration", p->duration);
    if (p->kind == SC_PROFILE_SINUSOID && !(p->period > 0.0))
        return fail(msg, msg_len, "must be > 0 for a sinusoid", "period", p->period);
    if (p->kind == SC_PROFILE_SMOOTH_SINUSOID && !(p->period > 0.0))
        return fail(msg, msg_len, "must be > 0 for smooth_sinusoid", "period", p->period);
    if (p->kind == SC_PROFILE_SMOOTH_SINUSOID && !(p->duration > 0.0))
        return fail(msg, msg_len, "must be > 0 for smooth_sinusoid", "duration", p->duration);
    return SC_REFERENCE_OK;
}

void sc_quintic_step(double s, double *b, double *db)
{
    if (s >= 1.0) {
        *b = 1.0;
        *db = 0.0;
    } else if (s <= 0.0) {
        *b = 0.0;
        *db = 0.0;
    } else {
        *b = s * s * s * (10.0 + s * (-15.0 + 6.0 * s));        /* 10 s^3 - 15 s^4 + 6 s^5 */
        *db = 30.0 * s * s * (1.0 - s) * (1.0 - s);             /* 30 s^2 (1 - s)^2 */
    }
}

void sc_profile_eval(const sc_profile *p, double t, double *value, double *rate)
{
    double w, arg, x, s, ds;
    switch (p->kind) {
    case SC_PROFILE_CONSTANT:
        *value = p->value;
        *rate = 0.0;
        return;
    case SC_PROFILE_STEP:                                       /* the impulse of the rate is not reported */
        *value = t >= p->t0 ? p->value + p->amplitude : p->value;
        *rate = 0.0;
        return;
    case SC_PROFILE_SINUSOID:                   /* value + amplitude sin(2 pi (t - t0) / period + phase) */
        w = 2.0 * SC_PI / p->period;
        arg = w * (t - p->t0) + p->phase;
        *value = p->value + p->amplitude * sin(arg);
        *rate = p->amplitude * w * cos(arg);
        return;
    case SC_PROFILE_SMOOTH_SINUSOID:    /* value + amplitude sin(2 pi duration s(x) / period + phase) */
        w = 2.0 * SC_PI / p->period;
        sc_quintic_step((t - p->t0) / p->duration, &s, &ds);
        arg = w * p->duration * s + p->phase;
        *value = p->value + p->amplitude * sin(arg);
        *rate = p->amplitude * w * ds * cos(arg);
        return;
    default:
        break;
    }
    x = (t - p->t0) / p->duration;                              /* smooth_step and ramp */
    if (x <= 0.0) {
        *value = p->value;
        *rate = 0.0;
    } else if (x >= 1.0) {
        *value = p->value + p->amplitude;
        *rate = 0.0;
    } else if (p->kind == SC_PROFILE_RAMP) {                    /* value + amplitude clip(x, 0, 1) */
        *value = p->value + p->amplitude * x;
        *rate = p->amplitude / p->duration;
    } else {                                                    /* value + amplitude s(x), quintic */
        sc_quintic_step(x, &s, &ds);
        *value = p->value + p->amplitude * s;
        *rate = p->amplitude * ds / p->duration;
    }
}

void sc_reference_eval(const sc_reference_params *p, double t, double q_d[6], double q_dot_d[6],
                       double *lambda_d)
{
    double rate;
    int i;
    for (i = 0; i < 6; i++)
        sc_profile_eval(&p->q[i], t, &q_d[i], &q_dot_d[i]);
    sc_profile_eval(&p->lam, t, lambda_d, &rate);
}
