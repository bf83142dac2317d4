/*
 * ClockedCounter: one time-based periodic input clock 'tick'; at each activation (fmi3UpdateDiscreteStates
 * in event mode with the clock set) count += increment, ticks += 1, t_tick = the activation's time.
 * 'increment' is an input of the clock, 'count', 'ticks' and 't_tick' its outputs: they change only at a
 * tick (fmi3DoStep leaves them alone). The clock's interval: 'fixed' from the parameter 'period' (read with
 * fmi3GetIntervalDecimal), or, compiled with -DTM_CONSTANT_INTERVAL=T, 'constant' T (the modelDescription's
 * intervalDecimal). Compiled with -DTM_STOP_AFTER=N it asks the importer to end the simulation
 * (terminateSimulation of fmi3UpdateDiscreteStates) at its N-th tick.
 *
 * Variables: 0 time, 1 tick (Clock), 2 period [s], 3 increment, 4 count, 5 ticks, 6 t_tick [s].
 */
#include "tm_fmi3.h"

#define TM_TOKEN "{5e2b7a34-1c0d-4f4e-9a61-0c6ad0f3c202}"
#define TM_NVAL 6
enum { PERIOD = 1, INCREMENT = 2, COUNT = 3, TICKS = 4, T_TICK = 5 };

static const TmVar TM_VARS[] = {
    {0, "time", TM_INDEPENDENT, 0, 1, 0},  {2, "period", TM_PARAMETER, PERIOD, 1, 0},
    {3, "increment", TM_INPUT, INCREMENT, 1, 1}, {4, "count", TM_OUTPUT, COUNT, 1, 1},
    {5, "ticks", TM_OUTPUT, TICKS, 1, 1},    {6, "t_tick", TM_OUTPUT, T_TICK, 1, 1},
};
#define TM_NVARS ((int)(sizeof TM_VARS / sizeof TM_VARS[0]))
#ifdef TM_CONSTANT_INTERVAL
static const TmClock TM_CLOCKS[] = {{1, "tick", 0, TM_CONSTANT_INTERVAL}};
#else
static const TmClock TM_CLOCKS[] = {{1, "tick", 2, 0.0}};
#endif
#define TM_NCLOCKS 1
static const double TM_START[TM_NVAL] = {0.0, 0.01, 1.0, 0.0, 0.0, -1.0};

typedef struct { int unused; } TmModel;

#include "tm_fmi3.c"

static const char *tm_configure(Inst *c) {
    c->v[COUNT] = 0.0;
    c->v[TICKS] = 0.0;
    c->v[T_TICK] = -1.0;
    return NULL;
}

static void tm_step(Inst *c, double t, double dt) { (void)c; (void)t; (void)dt; }

static void tm_tick(Inst *c) {
    c->v[COUNT] += c->v[INCREMENT];
    c->v[TICKS] += 1.0;
    c->v[T_TICK] = c->time;
#ifdef TM_STOP_AFTER
    if (c->v[TICKS] >= TM_STOP_AFTER) c->terminate = 1;
#endif
}
