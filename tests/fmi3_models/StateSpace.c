/*
 * StateSpace: x' = A x + B u with x of size NX, u of size NU (compile with -DNX=.. -DNU=..; 2 and 6 by
 * default), every quantity an fmi3Float64 array: parameters A (NX x NX, row-major), B (NX x NU), x0 (NX),
 * input u (NU, held over each step), output x (NX). fmi3DoStep integrates with classical Runge-Kutta of
 * order 4, ceil(h / 1 ms) equal substeps.
 *
 * Variables: 0 time, 1 A, 2 B, 3 x0, 4 u, 5 x.
 */
#include "tm_fmi3.h"

#ifndef NX
#define NX 2
#endif
#ifndef NU
#define NU 6
#endif
#define TM_TOKEN "{0b7c9d3e-44aa-4bd2-8f0e-7d1e5a2b9303}"
enum { A0 = 1, B0 = A0 + NX * NX, X00 = B0 + NX * NU, U0 = X00 + NX, XO = U0 + NU };
#define TM_NVAL (XO + NX)

static const TmVar TM_VARS[] = {
    {0, "time", TM_INDEPENDENT, 0, 1, 0}, {1, "A", TM_PARAMETER, A0, NX * NX, 0},
    {2, "B", TM_PARAMETER, B0, NX * NU, 0}, {3, "x0", TM_PARAMETER, X00, NX, 0},
    {4, "u", TM_INPUT, U0, NU, 0},        {5, "x", TM_OUTPUT, XO, NX, 0},
};
#define TM_NVARS ((int)(sizeof TM_VARS / sizeof TM_VARS[0]))
static const TmClock TM_CLOCKS[1] = {{0, "", 0, 0.0}};
#define TM_NCLOCKS 0
static double TM_START[TM_NVAL];          /* zeros: the modelDescription's start values are zeros too */

typedef struct { int unused; } TmModel;

#include "tm_fmi3.c"

static const char *tm_configure(Inst *c) {
    for (int i = 0; i < TM_NVAL; i++)
        if (!isfinite(c->v[i])) return "A, B, x0 and u must be finite";
    for (int i = 0; i < NX; i++) c->v[XO + i] = c->v[X00 + i];
    return NULL;
}

static void rhs(const double *p, const double *x, double *dx) {
    for (int i = 0; i < NX; i++) {
        double s = 0.0;
        for (int j = 0; j < NX; j++) s += p[A0 + NX * i + j] * x[j];
        for (int j = 0; j < NU; j++) s += p[B0 + NU * i + j] * p[U0 + j];
        dx[i] = s;
    }
}

static void tm_step(Inst *c, double t, double h) {
    (void)t;
    int n = (int)ceil(h / 1e-3 - 1e-9);
    if (n < 1) n = 1;
    const double dt = h / n;
    double *x = c->v + XO, k1[NX], k2[NX], k3[NX], k4[NX], y[NX];
    for (int s = 0; s < n; s++) {
        rhs(c->v, x, k1);
        for (int i = 0; i < NX; i++) y[i] = x[i] + 0.5 * dt * k1[i];
        rhs(c->v, y, k2);
        for (int i = 0; i < NX; i++) y[i] = x[i] + 0.5 * dt * k2[i];
        rhs(c->v, y, k3);
        for (int i = 0; i < NX; i++) y[i] = x[i] + dt * k3[i];
        rhs(c->v, y, k4);
        for (int i = 0; i < NX; i++) x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}

static void tm_tick(Inst *c) { (void)c; }
