/* sc_current: Gauss-Markov knots (exact discretisation) and their linear interpolation. See sc_current.h. */
#include "sc_current.h"

#include <math.h>
#include <stdio.h>

int sc_current_check(const double velocity[3], double tau, double sigma, double interval, int names, char *msg,
                     unsigned long len)
{
    static const char *const fmu[3] = {"current.n", "current.e", "current.d"};
    static const char *const api[3] = {"velocity.n", "velocity.e", "velocity.d"};
    const char *pre = names == SC_NAMES_API ? "" : "current.";
    const char *what = NULL;
    double got = 0.0;
    int i;
    char name[40];
    for (i = 0; i < 3 && what == NULL; ++i)
        if (!isfinite(velocity[i])) {
            snprintf(name, sizeof name, "%s", names == SC_NAMES_API ? api[i] : fmu[i]);
            what = "must be a finite number (m/s)";
            got = velocity[i];
        }
    if (what == NULL) {
        snprintf(name, sizeof name, "%s%s", pre, "tau");
        if (!(isfinite(tau) && tau > 0.0)) {
            what = "(correlation time) must be a finite number > 0 s";
            got = tau;
        }
    }
    if (what == NULL) {
        snprintf(name, sizeof name, "%s%s", pre, "interval");
        if (!(isfinite(interval) && interval > 0.0)) {
            what = "(between the Gauss-Markov knots) must be a finite number > 0 s";
            got = interval;
        }
    }
    if (what == NULL) {
        snprintf(name, sizeof name, "%s%s", pre, "sigma");
        if (!(isfinite(sigma) && sigma >= 0.0)) {
            what = "must be a finite number >= 0 m/s";
            got = sigma;
        }
    }
    if (what == NULL)
        return 0;
    if (msg != NULL && len > 0)
        snprintf(msg, (size_t)len, "'%s' %s, got %.17g", name, what, got);
    return -1;
}

void sc_current_init(sc_current_params *p, const double velocity[3], double tau, double sigma, double interval,
                     uint64_t seed)
{
    int i;
    for (i = 0; i < 3; ++i)
        p->velocity[i] = velocity[i];
    p->tau = tau;
    p->sigma = sigma;
    p->interval = interval;
    p->a = exp(-interval / tau);
    p->b = sigma * sqrt(1.0 - p->a * p->a);
    p->seed = seed;
}

/* V_{j+1} = V_mean + a (V_j - V_mean) + b xi_j */
static void next_knot(const sc_current_params *p, sc_rng_state *r, const double v[3], double out[3])
{
    int i;
    for (i = 0; i < 3; ++i) {
        const double m = p->velocity[i];
        out[i] = m + p->a * (v[i] - m) + p->b * sc_rng_normal(r);
    }
}

void sc_current_restart(const sc_current_params *p, sc_current_state *s)
{
    int i;
    sc_rng_seed(&s->rng, p->seed);
    s->j = 0;
    for (i = 0; i < 3; ++i)
        s->left[i] = s->right[i] = p->velocity[i];
    if (p->sigma > 0.0) {   /* V_0: a sample of the stationary distribution N(V_mean, sigma^2) */
        for (i = 0; i < 3; ++i)
            s->left[i] = p->velocity[i] + p->sigma * sc_rng_normal(&s->rng);
        next_knot(p, &s->rng, s->left, s->right);
    }
}

int sc_current_value_at(const sc_current_params *p, sc_current_state *s, double t, double V[3])
{
    double q, f;
    int64_t j;
    int i;
    if (!(p->sigma > 0.0)) {
        for (i = 0; i < 3; ++i)
            V[i] = p->velocity[i];
        return 0;
    }
    q = t / p->interval;
    if (!(t >= 0.0 && q <= 0x1.0p52))   /* also NaN */
        return -1;
    f = floor(q);
    j = (int64_t)f;
    if (j < s->j)
        sc_current_restart(p, s);
    while (s->j < j) {
        double nxt[3];
        next_knot(p, &s->rng, s->right, nxt);
        for (i = 0; i < 3; ++i) {
            s->left[i] = s->right[i];
            s->right[i] = nxt[i];
        }
        s->j += 1;
    }
    f = q - f;
    for (i = 0; i < 3; ++i)
        V[i] = s->left[i] + f * (s->right[i] - s->left[i]);
    return 0;
}

int sc_current_over(const sc_current_params *p, sc_current_state *s, double t, double h, double V0[3],
                    double A[3], double V1[3])
{
    int i;
    if (sc_current_value_at(p, s, t, V0) != 0 || sc_current_value_at(p, s, t + h, V1) != 0)
        return -1;
    for (i = 0; i < 3; ++i)
        A[i] = (V1[i] - V0[i]) / h;
    return 0;
}
