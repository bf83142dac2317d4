/* sc_rng: the one seeded random generator of subcontact (every seeded noise: the ocean current's
 * Gauss-Markov knots, the sensors' noise). Python (through Cython) and the standalone FMUs run this file,
 * so the same seed gives the same sequence everywhere.
 *
 * Generator: xoshiro256** 1.0 (Blackman & Vigna, https://prng.di.unimi.it/xoshiro256starstar.c), its
 * 256-bit state filled from the 64-bit seed by four successive outputs of splitmix64 (the seeding the
 * authors recommend). A seed given as a signed integer is taken modulo 2^64 (two's complement: -1 is
 * 0xffffffffffffffff).
 *
 * Uniform: sc_rng_uniform = (x >> 11) * 2^-53, x the next 64-bit output: 53 random bits in [0, 1).
 * Normal: Marsaglia's polar method. Draw u = 2 U1 - 1, v = 2 U2 - 1 (two uniforms, in that order) until
 * 0 < s = u^2 + v^2 < 1; then f = sqrt(-2 log(s) / s), return u f and keep v f for the next call (the
 * state's spare). Only sqrt (correctly rounded) and log from libm.
 *
 * C99, no globals, no allocation, no I/O. The state is plain data: copying it (memcpy) copies the stream. */
#ifndef SC_RNG_H
#define SC_RNG_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct sc_rng_state {
    uint64_t s[4];      /* xoshiro256** state (never all zero) */
    double spare;       /* the polar method's second normal variate, valid when has_spare != 0 */
    int32_t has_spare;
    int32_t pad_;       /* keeps the struct free of implicit padding (memcpy / serialize) */
} sc_rng_state;

/* Seed the stream (splitmix64 -> xoshiro256**), no spare normal. */
void sc_rng_seed(sc_rng_state *r, uint64_t seed);

/* The next 64-bit output of xoshiro256**. */
uint64_t sc_rng_next(sc_rng_state *r);

/* A uniform double in [0, 1): (next >> 11) * 2^-53. */
double sc_rng_uniform(sc_rng_state *r);

/* A standard normal N(0, 1) variate (polar method; two per accepted pair, the second kept as spare). */
double sc_rng_normal(sc_rng_state *r);

/* n standard normal variates into out[0..n-1], in order (same as n calls of sc_rng_normal). */
void sc_rng_normals(sc_rng_state *r, double *out, int n);

#ifdef __cplusplus
}
#endif

#endif /* SC_RNG_H */
