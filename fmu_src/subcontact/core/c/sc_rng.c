/* sc_rng: xoshiro256** seeded by splitmix64, uniform and polar-method normal variates (sc_rng.h). */
#include "sc_rng.h"

#include <math.h>

static uint64_t splitmix64_next(uint64_t *x)
{
    uint64_t z = (*x += UINT64_C(0x9e3779b97f4a7c15));
    z = (z ^ (z >> 30)) * UINT64_C(0xbf58476d1ce4e5b9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94d049bb133111eb);
    return z ^ (z >> 31);
}

static uint64_t rotl(uint64_t x, int k)
{
    return (x << k) | (x >> (64 - k));
}

void sc_rng_seed(sc_rng_state *r, uint64_t seed)
{
    uint64_t x = seed;
    int i;
    for (i = 0; i < 4; ++i)
        r->s[i] = splitmix64_next(&x);
    r->spare = 0.0;
    r->has_spare = 0;
    r->pad_ = 0;
}

uint64_t sc_rng_next(sc_rng_state *r)
{
    uint64_t *s = r->s;
    const uint64_t result = rotl(s[1] * 5, 7) * 9;
    const uint64_t t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return result;
}

double sc_rng_uniform(sc_rng_state *r)
{
    return (double)(sc_rng_next(r) >> 11) * 0x1.0p-53;
}

double sc_rng_normal(sc_rng_state *r)
{
    double u, v, s, f;
    if (r->has_spare) {
        r->has_spare = 0;
        return r->spare;
    }
    do {
        u = 2.0 * sc_rng_uniform(r) - 1.0;
        v = 2.0 * sc_rng_uniform(r) - 1.0;
        s = u * u + v * v;
    } while (!(s > 0.0 && s < 1.0));
    f = sqrt(-2.0 * log(s) / s);
    r->spare = v * f;
    r->has_spare = 1;
    return u * f;
}

void sc_rng_normals(sc_rng_state *r, double *out, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        out[i] = sc_rng_normal(r);
}
