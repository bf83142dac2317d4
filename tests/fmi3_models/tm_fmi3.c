/*
 * The FMI 3.0 Co-Simulation layer of the master's test FMUs (BouncingBall.c, ClockedCounter.c,
 * StateSpace.c include it, as the Reference FMUs' models share one fmi3Functions.c): the state machine,
 * the checks (state, value references, sizes, clocks) with a log line for every refusal, Float64 scalars
 * and arrays held in one value vector, time-based input clocks, event mode. No allocation beyond the
 * instance, no globals, only libc and libm.
 *
 * A model file defines, before including this file:
 *   TM_NVAL                  the length of the value vector
 *   TM_VARS[] / TM_NVARS     its variables: {vr, name, causality, first, size, clock vr (0: none)}
 *   TM_CLOCKS[] / TM_NCLOCKS its input clocks: {vr, name, interval variable vr (fixed), constant interval}
 *   TM_START[TM_NVAL]        the start values
 *   TmModel                  its own state (a struct)
 * and after it the hooks (after tm_fmi3.h and the tables) tm_configure (at fmi3ExitInitializationMode: check the parameters, NULL or a
 * message), tm_step (fmi3DoStep over [t, t + h]) and tm_tick (the activation of the clocks in c->active,
 * in fmi3UpdateDiscreteStates).
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tm_fmi3.h"

enum { ST_INSTANTIATED = 1, ST_CONFIG = 2, ST_INIT = 4, ST_EVENT = 8, ST_STEP = 16, ST_TERMINATED = 32 };

typedef struct Inst {
    char name[128];
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    int logging;
    int state;
    int event_mode_used;
    double time;
    double v[TM_NVAL];
    unsigned int active;        /* bit k: clock k active in this event mode */
    long nsteps;
    int terminate;              /* the model asks the importer to end the simulation */
    TmModel m;
} Inst;

static const char *tm_configure(Inst *c);
static void tm_step(Inst *c, double t, double h);
static void tm_tick(Inst *c);

static void logf_(Inst *c, fmi3Status st, const char *fmt, ...) {
    char buf[512];
    va_list ap;
    if (!c->log || (st == fmi3OK && !c->logging)) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->log(c->env, st, st >= fmi3Error ? "logStatusError" : "logEvents", buf);
}

static const char *state_name(int s) {
    switch (s) {
    case ST_INSTANTIATED: return "instantiated";
    case ST_CONFIG: return "configuration mode";
    case ST_INIT: return "initialization mode";
    case ST_EVENT: return "event mode";
    case ST_STEP: return "step mode";
    default: return "terminated";
    }
}

#define IN_STATE(fn, allowed)                                                                       \
    Inst *c = (Inst *)instance;                                                                     \
    if (!c) return fmi3Error;                                                                       \
    if (!(c->state & (allowed))) {                                                                  \
        logf_(c, fmi3Error, "%s: %s is not allowed in %s", c->name, #fn, state_name(c->state));     \
        return fmi3Error;                                                                           \
    }

static const TmVar *find_var(unsigned int vr) {
    for (int i = 0; i < TM_NVARS; i++)
        if (TM_VARS[i].vr == vr) return &TM_VARS[i];
    return NULL;
}

static int clock_index(unsigned int vr) {
    for (int k = 0; k < TM_NCLOCKS; k++)
        if (TM_CLOCKS[k].vr == vr) return k;
    return -1;
}

static double clock_interval(const Inst *c, int k) {
    const TmClock *ck = &TM_CLOCKS[k];
    if (!ck->interval_vr) return ck->constant_interval;
    return c->v[find_var(ck->interval_vr)->first];
}

/* the values of nvr variables: their sizes must add up to nValues; NULL (logged) if not */
static int check_vrs(Inst *c, const char *fn, const fmi3ValueReference vr[], size_t nvr, size_t nValues) {
    size_t n = 0;
    for (size_t i = 0; i < nvr; i++) {
        const TmVar *v = find_var(vr[i]);
        if (!v) {
            logf_(c, fmi3Error, "%s: %s: no Float64 variable has value reference %u", c->name, fn, vr[i]);
            return 0;
        }
        n += (size_t)v->size;
    }
    if (n != nValues) {
        logf_(c, fmi3Error, "%s: %s: the %lu variables hold %lu values, nValues is %lu", c->name, fn,
              (unsigned long)nvr, (unsigned long)n, (unsigned long)nValues);
        return 0;
    }
    return 1;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (!instanceName || !instantiationToken || strcmp(instantiationToken, TM_TOKEN) != 0) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: wrong instantiation token");
        return NULL;
    }
    Inst *c = (Inst *)calloc(1, sizeof(Inst));
    if (!c) return NULL;
    snprintf(c->name, sizeof c->name, "%s", instanceName);
    c->env = instanceEnvironment;
    c->log = logMessage;
    c->logging = loggingOn ? 1 : 0;
    c->event_mode_used = eventModeUsed ? 1 : 0;
    c->state = ST_INSTANTIATED;
    memcpy(c->v, TM_START, sizeof c->v);
    return c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String a, fmi3String b, fmi3String d, fmi3Boolean e, fmi3Boolean f,
                                          fmi3InstanceEnvironment g, fmi3LogMessageCallback log) {
    (void)a; (void)b; (void)d; (void)e; (void)f;
    if (log) log(g, fmi3Error, "logStatusError", "this FMU is Co-Simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String a, fmi3String b, fmi3String d, fmi3Boolean e,
                                               fmi3Boolean f, fmi3InstanceEnvironment g, fmi3LogMessageCallback log,
                                               fmi3ClockUpdateCallback h, fmi3LockPreemptionCallback i,
                                               fmi3UnlockPreemptionCallback j) {
    (void)a; (void)b; (void)d; (void)e; (void)f; (void)h; (void)i; (void)j;
    if (log) log(g, fmi3Error, "logStatusError", "this FMU is Co-Simulation only");
    return NULL;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t n, const fmi3String cats[]) {
    (void)n; (void)cats;
    if (!instance) return fmi3Error;
    ((Inst *)instance)->logging = loggingOn ? 1 : 0;
    return fmi3OK;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    IN_STATE(fmi3EnterInitializationMode, ST_INSTANTIATED)
    if (!isfinite(startTime)) {
        logf_(c, fmi3Error, "%s: fmi3EnterInitializationMode: startTime = %g is not finite", c->name, startTime);
        return fmi3Error;
    }
    c->time = startTime;
    c->state = ST_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    IN_STATE(fmi3ExitInitializationMode, ST_INIT)
    for (int k = 0; k < TM_NCLOCKS; k++) {
        double T = clock_interval(c, k);
        if (!(T > 0.0) || !isfinite(T)) {
            logf_(c, fmi3Error, "%s: the interval of clock '%s' is %g: it must be > 0", c->name, TM_CLOCKS[k].name, T);
            return fmi3Error;
        }
    }
    const char *msg = tm_configure(c);
    if (msg) {
        logf_(c, fmi3Error, "%s: invalid parameter: %s", c->name, msg);
        return fmi3Error;
    }
    c->state = c->event_mode_used ? ST_EVENT : ST_STEP;
    c->active = 0;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    IN_STATE(fmi3EnterEventMode, ST_STEP)
    if (!c->event_mode_used) {
        logf_(c, fmi3Error, "%s: fmi3EnterEventMode: the instance was made with eventModeUsed = false", c->name);
        return fmi3Error;
    }
    c->state = ST_EVENT;
    c->active = 0;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    IN_STATE(fmi3EnterStepMode, ST_EVENT)
    c->state = ST_STEP;
    c->active = 0;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    IN_STATE(fmi3Terminate, ST_EVENT | ST_STEP)
    c->state = ST_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    Inst *c = (Inst *)instance;
    if (!c) return fmi3Error;
    c->state = ST_INSTANTIATED;
    c->time = 0.0;
    c->active = 0;
    c->nsteps = 0;
    c->terminate = 0;
    memset(&c->m, 0, sizeof c->m);
    memcpy(c->v, TM_START, sizeof c->v);
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues) {
    IN_STATE(fmi3GetFloat64, ST_INIT | ST_EVENT | ST_STEP | ST_TERMINATED)
    if (!check_vrs(c, "fmi3GetFloat64", vr, nvr, nValues)) return fmi3Error;
    size_t o = 0;
    for (size_t i = 0; i < nvr; i++) {
        const TmVar *v = find_var(vr[i]);
        for (int j = 0; j < v->size; j++)
            values[o++] = v->causality == TM_INDEPENDENT ? c->time : c->v[v->first + j];
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    IN_STATE(fmi3SetFloat64, ST_INSTANTIATED | ST_INIT | ST_EVENT | ST_STEP)
    if (!check_vrs(c, "fmi3SetFloat64", vr, nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        const TmVar *v = find_var(vr[i]);
        const char *why = NULL;
        if (v->causality == TM_OUTPUT || v->causality == TM_INDEPENDENT) why = "not an input or a parameter";
        else if (v->causality == TM_PARAMETER && !(c->state & (ST_INSTANTIATED | ST_INIT)))
            why = "a fixed parameter: set it before initialization ends";
        else if (v->clock && c->state == ST_STEP) why = "a clocked input: set it in event mode while its clock ticks";
        else if (v->clock && c->state == ST_EVENT && !(c->active & (1u << clock_index(v->clock))))
            why = "a clocked input and its clock is not active (fmi3SetClock first)";
        if (why) {
            logf_(c, fmi3Error, "%s: fmi3SetFloat64: '%s' (value reference %u) is %s; nothing was set", c->name,
                  v->name, vr[i], why);
            return fmi3Error;
        }
    }
    size_t o = 0;
    for (size_t i = 0; i < nvr; i++) {
        const TmVar *v = find_var(vr[i]);
        for (int j = 0; j < v->size; j++) c->v[v->first + j] = values[o++];
    }
    return fmi3OK;
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    IN_STATE(fmi3SetClock, ST_EVENT)
    for (size_t i = 0; i < nvr; i++) {
        int k = clock_index(vr[i]);
        if (k < 0) {
            logf_(c, fmi3Error, "%s: fmi3SetClock: value reference %u is not an input clock", c->name, vr[i]);
            return fmi3Error;
        }
        if (values[i]) c->active |= 1u << k;
        else c->active &= ~(1u << k);
    }
    return fmi3OK;
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    IN_STATE(fmi3GetClock, ST_EVENT)
    for (size_t i = 0; i < nvr; i++) {
        int k = clock_index(vr[i]);
        if (k < 0) {
            logf_(c, fmi3Error, "%s: fmi3GetClock: value reference %u is not a clock", c->name, vr[i]);
            return fmi3Error;
        }
        values[i] = (c->active >> k) & 1u;
    }
    return fmi3OK;
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    IN_STATE(fmi3GetIntervalDecimal, ST_INIT | ST_EVENT | ST_STEP)
    for (size_t i = 0; i < nvr; i++) {
        int k = clock_index(vr[i]);
        if (k < 0) {
            logf_(c, fmi3Error, "%s: fmi3GetIntervalDecimal: value reference %u is not a clock", c->name, vr[i]);
            return fmi3Error;
        }
        intervals[i] = clock_interval(c, k);
        qualifiers[i] = fmi3IntervalChanged;
    }
    return fmi3OK;
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    IN_STATE(fmi3GetShiftDecimal, ST_INIT | ST_EVENT | ST_STEP)
    for (size_t i = 0; i < nvr; i++) {
        if (clock_index(vr[i]) < 0) {
            logf_(c, fmi3Error, "%s: fmi3GetShiftDecimal: value reference %u is not a clock", c->name, vr[i]);
            return fmi3Error;
        }
        shifts[i] = 0.0;
    }
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *needUpdate, fmi3Boolean *terminate,
                                    fmi3Boolean *nominalsChanged, fmi3Boolean *valuesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime) {
    IN_STATE(fmi3UpdateDiscreteStates, ST_EVENT)
    if (needUpdate) *needUpdate = fmi3False;
    if (terminate) *terminate = fmi3False;
    if (nominalsChanged) *nominalsChanged = fmi3False;
    if (valuesChanged) *valuesChanged = fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = fmi3False;
    if (nextEventTime) *nextEventTime = 0.0;
    if (c->active) {
        tm_tick(c);
        c->active = 0;
    }
    if (terminate) *terminate = c->terminate ? fmi3True : fmi3False;
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminate, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    (void)noSetPrior;
    IN_STATE(fmi3DoStep, ST_STEP)
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminate) *terminate = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (!isfinite(t) || !(h > 0.0) || !isfinite(h)) {
        logf_(c, fmi3Error, "%s: fmi3DoStep(t = %g, h = %g): t must be finite and h > 0", c->name, t, h);
        return fmi3Error;
    }
    if (fabs(t - c->time) > 1e-9 * (1.0 + fabs(t))) {
        logf_(c, fmi3Error, "%s: fmi3DoStep at t = %.17g but the instance is at t = %.17g", c->name, t, c->time);
        return fmi3Error;
    }
    tm_step(c, t, h);
    c->nsteps++;
    c->time = t + h;
    if (lastSuccessfulTime) *lastSuccessfulTime = c->time;
    return fmi3OK;
}

/* ---- what these models do not offer: fmi3Error with a log line ---- */
#define TM_UNSUPPORTED(fn, ...)                                                                  \
    fmi3Status fn(fmi3Instance instance, __VA_ARGS__) {                                          \
        Inst *c = (Inst *)instance;                                                                \
        if (c) logf_(c, fmi3Error, "%s: %s is not supported by this FMU", c->name, #fn);         \
        return fmi3Error;                                                                          \
    }
#define TM_UNSUPPORTED0(fn)                                                                      \
    fmi3Status fn(fmi3Instance instance) {                                                       \
        Inst *c = (Inst *)instance;                                                                \
        if (c) logf_(c, fmi3Error, "%s: %s is not supported by this FMU", c->name, #fn);         \
        return fmi3Error;                                                                          \
    }
#define TM_NO_GET(fn, T) TM_UNSUPPORTED(fn, const fmi3ValueReference vr[], size_t nvr, T values[], size_t n)
#define TM_NO_SET(fn, T) TM_UNSUPPORTED(fn, const fmi3ValueReference vr[], size_t nvr, const T values[], size_t n)
TM_NO_GET(fmi3GetFloat32, fmi3Float32)
TM_NO_GET(fmi3GetInt8, fmi3Int8)
TM_NO_GET(fmi3GetUInt8, fmi3UInt8)
TM_NO_GET(fmi3GetInt16, fmi3Int16)
TM_NO_GET(fmi3GetUInt16, fmi3UInt16)
TM_NO_GET(fmi3GetInt32, fmi3Int32)
TM_NO_GET(fmi3GetUInt32, fmi3UInt32)
TM_NO_GET(fmi3GetInt64, fmi3Int64)
TM_NO_GET(fmi3GetUInt64, fmi3UInt64)
TM_NO_GET(fmi3GetBoolean, fmi3Boolean)
TM_NO_GET(fmi3GetString, fmi3String)
TM_NO_SET(fmi3SetFloat32, fmi3Float32)
TM_NO_SET(fmi3SetInt8, fmi3Int8)
TM_NO_SET(fmi3SetUInt8, fmi3UInt8)
TM_NO_SET(fmi3SetInt16, fmi3Int16)
TM_NO_SET(fmi3SetUInt16, fmi3UInt16)
TM_NO_SET(fmi3SetInt32, fmi3Int32)
TM_NO_SET(fmi3SetUInt32, fmi3UInt32)
TM_NO_SET(fmi3SetInt64, fmi3Int64)
TM_NO_SET(fmi3SetUInt64, fmi3UInt64)
TM_NO_SET(fmi3SetBoolean, fmi3Boolean)
TM_NO_SET(fmi3SetString, fmi3String)
TM_UNSUPPORTED(fmi3GetBinary, const fmi3ValueReference vr[], size_t nvr, size_t sizes[], fmi3Binary values[], size_t n)
TM_UNSUPPORTED(fmi3SetBinary, const fmi3ValueReference vr[], size_t nvr, const size_t sizes[],
               const fmi3Binary values[], size_t n)
TM_UNSUPPORTED(fmi3GetNumberOfVariableDependencies, fmi3ValueReference vr, size_t *n)
TM_UNSUPPORTED(fmi3GetVariableDependencies, fmi3ValueReference d, size_t e[], fmi3ValueReference f[], size_t g[],
               fmi3DependencyKind k[], size_t n)
TM_UNSUPPORTED(fmi3GetFMUState, fmi3FMUState *s)
TM_UNSUPPORTED(fmi3SetFMUState, fmi3FMUState s)
TM_UNSUPPORTED(fmi3FreeFMUState, fmi3FMUState *s)
TM_UNSUPPORTED(fmi3SerializedFMUStateSize, fmi3FMUState s, size_t *n)
TM_UNSUPPORTED(fmi3SerializeFMUState, fmi3FMUState s, fmi3Byte b[], size_t n)
TM_UNSUPPORTED(fmi3DeserializeFMUState, const fmi3Byte b[], size_t n, fmi3FMUState *s)
TM_UNSUPPORTED(fmi3GetDirectionalDerivative, const fmi3ValueReference u[], size_t nu, const fmi3ValueReference k[],
               size_t nk, const fmi3Float64 s[], size_t ns, fmi3Float64 r[], size_t nr)
TM_UNSUPPORTED(fmi3GetAdjointDerivative, const fmi3ValueReference u[], size_t nu, const fmi3ValueReference k[],
               size_t nk, const fmi3Float64 s[], size_t ns, fmi3Float64 r[], size_t nr)
TM_UNSUPPORTED0(fmi3EnterConfigurationMode)
TM_UNSUPPORTED0(fmi3ExitConfigurationMode)
TM_UNSUPPORTED(fmi3GetIntervalFraction, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 a[], fmi3UInt64 b[],
               fmi3IntervalQualifier q[])
TM_UNSUPPORTED(fmi3GetShiftFraction, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 a[], fmi3UInt64 b[])
TM_UNSUPPORTED(fmi3SetIntervalDecimal, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 a[])
TM_UNSUPPORTED(fmi3SetShiftDecimal, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 a[])
TM_UNSUPPORTED(fmi3SetIntervalFraction, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 a[],
               const fmi3UInt64 b[])
TM_UNSUPPORTED(fmi3SetShiftFraction, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 a[],
               const fmi3UInt64 b[])
TM_UNSUPPORTED0(fmi3EvaluateDiscreteStates)
TM_UNSUPPORTED0(fmi3EnterContinuousTimeMode)
TM_UNSUPPORTED(fmi3CompletedIntegratorStep, fmi3Boolean a, fmi3Boolean *b, fmi3Boolean *d)
TM_UNSUPPORTED(fmi3SetTime, fmi3Float64 t)
TM_UNSUPPORTED(fmi3SetContinuousStates, const fmi3Float64 x[], size_t n)
TM_UNSUPPORTED(fmi3GetContinuousStateDerivatives, fmi3Float64 x[], size_t n)
TM_UNSUPPORTED(fmi3GetEventIndicators, fmi3Float64 x[], size_t n)
TM_UNSUPPORTED(fmi3GetContinuousStates, fmi3Float64 x[], size_t n)
TM_UNSUPPORTED(fmi3GetNominalsOfContinuousStates, fmi3Float64 x[], size_t n)
TM_UNSUPPORTED(fmi3GetNumberOfEventIndicators, size_t *n)
TM_UNSUPPORTED(fmi3GetNumberOfContinuousStates, size_t *n)
TM_UNSUPPORTED(fmi3GetOutputDerivatives, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 o[],
               fmi3Float64 v[], size_t n)
TM_UNSUPPORTED(fmi3ActivateModelPartition, fmi3ValueReference clock, fmi3Float64 t)
