/*
 * BouncingBall: a ball dropped from h0 with velocity v0 under gravity g, bouncing on the floor h = 0 with
 * restitution e (v -> -e v at an impact). The impact is a state event handled inside fmi3DoStep: the
 * flight between impacts is ballistic, h(t) = h + v t - g t^2 / 2, so each impact instant is the positive
 * root of that quadratic, taken in closed form, and one step may contain several impacts. Outputs: h, v
 * and the number of impacts so far. Once the rebound speed is below 1e-9 m/s the ball rests on the floor.
 *
 * Variables (value reference: name): 0 time, 1 h [m], 2 v [m/s], 3 bounces, 4 g [m/s2], 5 e, 6 h0 [m],
 * 7 v0 [m/s].
 */
#include "tm_fmi3.h"

#define TM_TOKEN "{8c4e810f-3df3-4a00-8276-176fa3c91101}"
#define TM_NVAL 8
enum { H = 1, V = 2, BOUNCES = 3, G = 4, E = 5, H0 = 6, V0 = 7 };

static const TmVar TM_VARS[] = {
    {0, "time", TM_INDEPENDENT, 0, 1, 0}, {1, "h", TM_OUTPUT, H, 1, 0},         {2, "v", TM_OUTPUT, V, 1, 0},
    {3, "bounces", TM_OUTPUT, BOUNCES, 1, 0}, {4, "g", TM_PARAMETER, G, 1, 0}, {5, "e", TM_PARAMETER, E, 1, 0},
    {6, "h0", TM_PARAMETER, H0, 1, 0},      {7, "v0", TM_PARAMETER, V0, 1, 0},
};
#define TM_NVARS ((int)(sizeof TM_VARS / sizeof TM_VARS[0]))
static const TmClock TM_CLOCKS[1] = {{0, "", 0, 0.0}};
#define TM_NCLOCKS 0
static const double TM_START[TM_NVAL] = {0.0, 1.0, 0.0, 0.0, 9.81, 0.7, 1.0, 0.0};

typedef struct { int resting; } TmModel;

#include "tm_fmi3.c"

static const char *tm_configure(Inst *c) {
    double *x = c->v;
    if (!(x[G] > 0.0) || !isfinite(x[G])) return "g must be > 0";
    if (!(x[E] >= 0.0 && x[E] < 1.0)) return "e must be in [0, 1)";
    if (!(x[H0] >= 0.0) || !isfinite(x[H0]) || !isfinite(x[V0])) return "h0 must be >= 0 and v0 finite";
    x[H] = x[H0];
    x[V] = x[V0];
    x[BOUNCES] = 0.0;
    c->m.resting = 0;
    return NULL;
}

static void tm_step(Inst *c, double t, double dt) {
    (void)t;
    double *x = c->v;
    const double g = x[G], e = x[E];
    double h = x[H], v = x[V], left = dt;
    while (left > 0.0 && !c->m.resting) {
        double disc = v * v + 2.0 * g * h;
        double tau = disc > 0.0 ? (v + sqrt(disc)) / g : 0.0;   /* the next impact, from now */
        if (tau < 0.0) tau = 0.0;
        if (tau > left) {                                       /* no impact in what is left of the step */
            h = h + v * left - 0.5 * g * left * left;
            v = v - g * left;
            left = 0.0;
        } else {
            v = -e * (v - g * tau);
            h = 0.0;
            left -= tau;
            x[BOUNCES] += 1.0;
            if (v < 1e-9) {
                v = 0.0;
                c->m.resting = 1;
            }
        }
    }
    x[H] = h;
    x[V] = v;
}

static void tm_tick(Inst *c) { (void)c; }
