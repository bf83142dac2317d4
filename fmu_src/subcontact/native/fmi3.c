/*
 * subcontact's standalone FMI 3.0 co-simulation layer: every FMI 3.0 function of the binary, for the one model
 * compiled in with it (sc_model.h: its variable table and configure / compute / advance; sc_fmi3.h: the FMI 3
 * view of that table, arrays and clocks). It needs only the C runtime and libm: no Python, no globals (all
 * state is per instance), no I/O but the host's logger. What it shares with the FMI 2.0 layer is in sc_layer.c.
 *
 * - State machine (FMI 3.0, co-simulation with event mode): instantiated, configurationMode,
 *   initializationMode, eventMode, stepMode, terminated, error. A call not allowed in the current state returns
 *   fmi3Error with one log line naming the call, the state and where it is allowed; nothing is done.
 * - Variables: an FMI 3 variable is a run of the table's entries (arrays: `base` of n elements, value
 *   reference = the table index of its first element); nValues must equal the sum of the variables' sizes;
 *   unknown value references and wrong types are refused (fmi3Error naming them). Inputs must be finite numbers
 *   (NaN and inf are refused when set); parameters are fixed after initialization; outputs cannot be set.
 * - Clocks: a sampled model (controllers) has a time-based periodic input clock whose interval is a fixed
 *   parameter (fmi3GetIntervalDecimal, in initialization mode and after). Its inputs and outputs are clocked:
 *   the inputs can be set only in initialization mode or in event mode while the clock is active, and the
 *   outputs change only in fmi3UpdateDiscreteStates of an activation (the model's compute, then its advance:
 *   the sample is committed). fmi3DoStep of a clocked model only advances the time. A model without clocks
 *   (plant, thrusters, reference) steps as in FMI 2.0: fmi3DoStep runs advance, outputs follow the inputs.
 * - FMU state: the values, the time, the flags and the model's plain data (sc_layer.c), serializable.
 * - Logging: with logging on, errors always; other messages by category (logStatusOK ... logStatusFatal,
 *   logEvents for clock activations and mode changes). With logging off the logger is never called.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "sc_fmi3.h"
#include "sc_layer.h"
#include "sc_model.h"

#define MAGIC 0x53434e33u        /* "SCN3" */
#define STATE_FORMAT 0x30000001u /* FMI 3 layer, format 1 */
#define MAX_CLOCKS 32

enum {
    ST_INSTANTIATED = 1u << 0,
    ST_CONFIG = 1u << 1,
    ST_INIT = 1u << 2,
    ST_EVENT = 1u << 3,
    ST_STEP = 1u << 4,
    ST_TERMINATED = 1u << 5,
    ST_ERROR = 1u << 6,
};
#define N_STATES 7
static const char *const STATE_NAME[N_STATES] = {"Instantiated", "ConfigurationMode", "InitializationMode",
                                                 "EventMode", "StepMode", "Terminated", "Error"};
#define ST_ALL (ST_INSTANTIATED | ST_CONFIG | ST_INIT | ST_EVENT | ST_STEP | ST_TERMINATED | ST_ERROR)
#define IN_GET (ST_CONFIG | ST_INIT | ST_EVENT | ST_STEP | ST_TERMINATED | ST_ERROR)
#define IN_SET (ST_INSTANTIATED | ST_CONFIG | ST_INIT | ST_EVENT | ST_STEP)
#define IN_STATE_API (ST_INSTANTIATED | ST_INIT | ST_EVENT | ST_STEP | ST_TERMINATED | ST_ERROR)

/* log categories: the status ones (sc_layer), then logEvents */
#define CAT_EVENTS SC_NSTATUS_CATEGORIES
static const char *const CATEGORY[] = {"logStatusOK", "logStatusWarning", "logStatusDiscard", "logStatusError",
                                       "logStatusFatal", "logEvents"};
#define N_CATEGORIES 6

typedef struct {
    uint32_t magic;
    uint32_t state;
    char *name;
    fmi3LogMessageCallback logger;
    fmi3InstanceEnvironment env;
    sc_log_filter log;
    int event_mode_used;
    int dirty, configured, failed;
    int worst;                   /* the worst status logged during the current call */
    uint32_t active;             /* bit k: clock k is active (event mode) */
    uint32_t interval_told;      /* bit k: fmi3GetIntervalDecimal has given clock k's interval */
    uint64_t *structural;        /* the structural parameters' values, by index in SC_FMI3.vars */
    sc_ctx ctx;
    sc_state_store states;       /* the instance's FMU states (sc_layer.c) */
} Inst;

/* ---------------------------------------------------------------------------------------------- */
/* Logging                                                                                         */
/* ---------------------------------------------------------------------------------------------- */
static void vlog_cat(Inst *c, int status, int cat, const char *fmt, va_list ap) {
    if (status < 0 || status > fmi3Fatal) status = fmi3Error;
    if (status > c->worst) c->worst = status;
    if (!c->logger || !sc_log_wants(&c->log, status, cat)) return;
    char small[2048];
    const char *text;
    char *big = sc_vformat(small, sizeof small, &text, fmt, ap);
    c->logger(c->env, (fmi3Status)status, CATEGORY[cat < 0 ? status : cat], text);
    free(big);
}

#if defined(__GNUC__)
static void logf_(Inst *c, int status, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static void log_event(Inst *c, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
#endif
static void logf_(Inst *c, int status, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog_cat(c, status, -1, fmt, ap);
    va_end(ap);
}
static void log_event(Inst *c, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog_cat(c, fmi3OK, CAT_EVENTS, fmt, ap);
    va_end(ap);
}

void sc_layer_log(void *instance, int status, const char *line) {
    Inst *c = (Inst *)instance;
    logf_(c, status, "%s: %s", c->name, line);
}

/* ---------------------------------------------------------------------------------------------- */
/* Instances, states, checks                                                                       */
/* ---------------------------------------------------------------------------------------------- */
static Inst *inst(fmi3Instance instance) {
    Inst *c = (Inst *)instance;
    if (!c || c->magic != MAGIC) return NULL;
    c->worst = fmi3OK;
    return c;
}

static const char *state_name(unsigned int st) {
    for (int i = 0; i < N_STATES; i++)
        if (st == 1u << i) return STATE_NAME[i];
    return "unknown";
}

static fmi3Status wrong_state(Inst *c, const char *fn, unsigned int allowed) {
    char where[256];
    sc_state_list(where, sizeof where, allowed, STATE_NAME, N_STATES);
    const char *hint = "";
    if (c->state == ST_TERMINATED) hint = " (after fmi3Terminate: fmi3Reset, then initialize again, or free it)";
    else if (c->state == ST_ERROR) hint = " (an earlier call failed: fmi3Reset or free the instance)";
    else if ((allowed & ST_EVENT) && !(allowed & ST_STEP) && c->state == ST_STEP)
        hint = c->event_mode_used ? " (call fmi3EnterEventMode first)"
                                  : " (the instance was made with eventModeUsed = false: no event mode)";
    logf_(c, fmi3Error, "%s: %s is not allowed in %s; FMI 3.0 allows it in: %s%s", c->name, fn,
          state_name(c->state), where[0] ? where : "(no state of this FMU)", hint);
    return fmi3Error;
}

#define ENTER_IN(fn, allowed)                                                                          \
    Inst *c = inst(instance);                                                                          \
    if (!c) return fmi3Error;                                                                          \
    if (!(c->state & (allowed))) return wrong_state(c, #fn, (allowed));

static const sc3_var *var3(unsigned int vr) {
    if (vr >= SC_FMI3.nvr) return NULL;
    int k = SC_FMI3.by_vr[vr];
    return k < 0 ? NULL : &SC_FMI3.vars[k];
}

static size_t var_size(const Inst *c, const sc3_var *v) {
    if (v->size_param >= 0) return (size_t)c->structural[v->size_param];
    return v->kind == SC3_FLOAT64 || v->kind == SC3_INT32 ? v->n : 1;
}

static const char *kind_name(char k) {
    switch (k) {
    case SC3_FLOAT64: return "Float64";
    case SC3_INT32: return "Int32";
    case SC3_TIME: return "Float64 (time)";
    case SC3_CLOCK: return "Clock";
    case SC3_STRUCTURAL: return "UInt64";
    case 'B': return "Boolean";
    case 'S': return "String";
    case 'b': return "Binary";
    default: return "other";
    }
}

/* every value reference names a variable of this kind and nValues is the sum of their sizes; else log, 0 */
static int check_vrs(Inst *c, const char *fn, const fmi3ValueReference *vr, size_t n, const void *values,
                     size_t n_values, char kind) {
    if (n == 0) {
        if (n_values) {
            logf_(c, fmi3Error, "%s: %s with no value references but nValues = %lu", c->name, fn,
                  (unsigned long)n_values);
            return 0;
        }
        return 1;
    }
    if (!vr || !values) {
        logf_(c, fmi3Error, "%s: %s with %lu value references but a NULL %s array", c->name, fn, (unsigned long)n,
              vr ? "values" : "valueReferences");
        return 0;
    }
    size_t total = 0;
    for (size_t i = 0; i < n; i++) {
        const sc3_var *v = var3(vr[i]);
        if (!v) {
            logf_(c, fmi3Error, "%s: %s: value reference %u is not a variable of this FMU", c->name, fn, vr[i]);
            return 0;
        }
        char k = v->kind == SC3_TIME ? SC3_FLOAT64 : v->kind;
        if (k != kind) {
            logf_(c, fmi3Error, "%s: %s: value reference %u (%s) is a %s variable, not %s", c->name, fn, vr[i],
                  v->name, kind_name(v->kind), kind_name(kind));
            return 0;
        }
        total += var_size(c, v);
    }
    if (total != n_values) {
        logf_(c, fmi3Error, "%s: %s: nValues = %lu, but the %lu variable(s) have %lu value(s) in all (first: '%s', "
              "%lu)", c->name, fn, (unsigned long)n_values, (unsigned long)n, (unsigned long)total,
              var3(vr[0])->name, (unsigned long)var_size(c, var3(vr[0])));
        return 0;
    }
    return 1;
}

static int model_clocked(void) { return SC_FMI3.nclocks > 0; }

static void fresh_instance(Inst *c) {
    sc_start_values(c->ctx.vals);
    memset(c->ctx.data, 0, SC_MODEL.impl->data_size ? SC_MODEL.impl->data_size : 1);
    c->ctx.time = c->ctx.start_time = 0.0;
    c->ctx.outputs_change_on_step = SC_MODEL.impl->outputs_change_on_step;
    c->dirty = 1;
    c->configured = c->failed = 0;
    c->active = c->interval_told = 0;
    for (unsigned int k = 0; k < SC_FMI3.nvars; k++)
        if (SC_FMI3.vars[k].kind == SC3_STRUCTURAL) c->structural[k] = SC_FMI3.vars[k].n;
}

static void log_bad_input(Inst *c, int i, int status, const char *tail) {
    logf_(c, status, "%s: input '%s' is %g; inputs must be finite numbers%s", c->name, SC_MODEL.vars[i].name,
          c->ctx.vals[i], tail);
}

static void model_error(Inst *c, int code, const char *what) {
    const char *m = c->ctx.msg[0] ? c->ctx.msg : "(no message)";
    if (code == SCM_ERR_DIVERGED)
        logf_(c, fmi3Error, "%s: the simulation diverged in the step from t = %.17g: %s", c->name, c->ctx.time, m);
    else
        logf_(c, fmi3Error, "%s: %s failed: %s", c->name, what, m);
}

/* the outputs for the current inputs (unclocked models: when something changed) */
static int refresh(Inst *c, const char *tail) {
    if (!c->dirty || !c->configured || c->failed) return 1;
    int i = sc_bad_input(c->ctx.vals);
    if (i >= 0) {
        log_bad_input(c, i, fmi3Error, tail);
        return 0;
    }
    c->ctx.msg[0] = 0;
    int r = SC_MODEL.impl->compute(&c->ctx);
    if (r < 0) {
        if (r != SCM_ERR_INPUT) c->failed = 1;
        model_error(c, r, "computing the outputs");
        return 0;
    }
    c->dirty = 0;
    return 1;
}

static double clock_interval(const Inst *c, unsigned int k) {
    return c->ctx.vals[SC_FMI3.clocks[k].interval_param];
}

static int clock_index(unsigned int vr) {
    for (unsigned int k = 0; k < SC_FMI3.nclocks; k++)
        if (SC_FMI3.clocks[k].vr == vr) return (int)k;
    return -1;
}

/* ---------------------------------------------------------------------------------------------- */
/* Common functions                                                                                */
/* ---------------------------------------------------------------------------------------------- */
const char *fmi3GetVersion(void) { return fmi3Version; }

static void early_log(fmi3LogMessageCallback logger, fmi3InstanceEnvironment env, const char *fmt, ...) {
    if (!logger) return;
    char line[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(line, sizeof line, fmt, ap);
    va_end(ap);
    logger(env, fmi3Error, "logStatusError", line);
}

static fmi3Instance instantiate(const char *name, const char *token, int logging_on, int event_mode_used,
                                fmi3InstanceEnvironment env, fmi3LogMessageCallback logger) {
    if (!name) name = "";
    if (token && strcmp(token, SC_MODEL.guid) != 0) {
        if (logging_on) early_log(logger, env, "%s: instantiationToken %s does not match this FMU's %s "
                                  "(modelDescription.xml of another build?)", name, token, SC_MODEL.guid);
        return NULL;
    }
    if (model_clocked() && !event_mode_used) {
        if (logging_on) early_log(logger, env, "%s: %s has input clocks (its sample instants): instantiate it "
                                  "with eventModeUsed = true and activate the clocks in event mode, or use its "
                                  "unclocked build", name, SC_MODEL.identifier);
        return NULL;
    }
    Inst *c = (Inst *)calloc(1, sizeof(Inst));
    if (!c) return NULL;
    size_t nlen = strlen(name) + 1;
    c->name = (char *)malloc(nlen);
    c->ctx.vals = (double *)calloc(SC_MODEL.nvars ? SC_MODEL.nvars : 1, sizeof(double));
    c->ctx.data = calloc(1, SC_MODEL.impl->data_size ? SC_MODEL.impl->data_size : 1);
    c->structural = (uint64_t *)calloc(SC_FMI3.nvars ? SC_FMI3.nvars : 1, sizeof(uint64_t));
    if (!c->name || !c->ctx.vals || !c->ctx.data || !c->structural) {
        free(c->name);
        free(c->ctx.vals);
        free(c->ctx.data);
        free(c->structural);
        free(c);
        return NULL;
    }
    memcpy(c->name, name, nlen);
    c->states.alloc = calloc;
    c->states.free_ = free;
    c->magic = MAGIC;
    c->state = ST_INSTANTIATED;
    c->logger = logger;
    c->env = env;
    c->log.on = logging_on ? 1 : 0;
    c->log.all = 1;
    c->event_mode_used = event_mode_used ? 1 : 0;
    c->ctx.instance = c;
    fresh_instance(c);
    logf_(c, fmi3OK, "%s: subcontact standalone FMU %s (FMI 3.0, C, no Python)", c->name, SC_MODEL.identifier);
    return c;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath;   /* the standalone FMUs read no resources */
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (nRequiredIntermediateVariables) {
        if (loggingOn) early_log(logMessage, instanceEnvironment, "%s: no intermediate variables "
                                 "(providesIntermediateUpdate is false), %lu required", instanceName ? instanceName : "",
                                 (unsigned long)nRequiredIntermediateVariables);
        return NULL;
    }
    return instantiate(instanceName, instantiationToken, loggingOn, eventModeUsed, instanceEnvironment, logMessage);
}



void fmi3FreeInstance(fmi3Instance instance) {
    Inst *c = inst(instance);
    if (!c) return;
    sc_store_free_all(&c->states);
    c->magic = 0;
    free(c->ctx.vals);
    free(c->ctx.data);
    free(c->structural);
    free(c->name);
    free(c);
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t n, const fmi3String categories[]) {
    Inst *c = inst(instance);
    if (!c) return fmi3Error;
    if (n && !categories) {
        logf_(c, fmi3Error, "%s: fmi3SetDebugLogging with %lu categories but a NULL array", c->name, (unsigned long)n);
        return fmi3Error;
    }
    int bad = sc_log_set(&c->log, loggingOn ? 1 : 0, n, categories, CATEGORY, N_CATEGORIES);
    if (bad >= 0) {
        logf_(c, fmi3Error, "%s: fmi3SetDebugLogging: unknown log category '%s' (this FMU's: logStatusOK, "
              "logStatusWarning, logStatusDiscard, logStatusError, logStatusFatal, logEvents, logAll)", c->name,
              categories[bad] ? categories[bad] : "(null)");
        return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    ENTER_IN(fmi3EnterInitializationMode, ST_INSTANTIATED)
    if (!isfinite(startTime)) {
        logf_(c, fmi3Error, "%s: fmi3EnterInitializationMode with startTime = %g: it must be a finite number",
              c->name, startTime);
        return fmi3Error;
    }
    if (stopTimeDefined && (isnan(stopTime) || stopTime < startTime)) {
        logf_(c, fmi3Error, "%s: fmi3EnterInitializationMode with stopTime = %g before startTime = %g", c->name,
              stopTime, startTime);
        return fmi3Error;
    }
    c->ctx.start_time = c->ctx.time = startTime;
    c->state = ST_INIT;
    return fmi3OK;
}

/* the clocks' intervals: the parameters must be > 0 (a finite number within the table's range already) */
static int check_intervals(Inst *c) {
    for (unsigned int k = 0; k < SC_FMI3.nclocks; k++) {
        double T = clock_interval(c, k);
        if (!(T > 0.0) || !isfinite(T))
            return sc_fail(&c->ctx, 0, "'%s' = %g is the interval of the clock '%s': it must be > 0 s (a clock "
                           "needs its period in seconds; 0, every step, has no clock interval)",
                           SC_MODEL.vars[SC_FMI3.clocks[k].interval_param].name, T,
                           var3(SC_FMI3.clocks[k].vr)->name);
    }
    return 1;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    ENTER_IN(fmi3ExitInitializationMode, ST_INIT)
    c->ctx.msg[0] = 0;
    memset(c->ctx.data, 0, SC_MODEL.impl->data_size ? SC_MODEL.impl->data_size : 1);
    c->ctx.outputs_change_on_step = SC_MODEL.impl->outputs_change_on_step;
    int r = sc_check_parameters(&c->ctx) && check_intervals(c) ? SC_MODEL.impl->configure(&c->ctx)
                                                                : SCM_ERR_PARAMETER;
    if (r < 0) {
        c->failed = 1;
        logf_(c, fmi3Error, "%s: invalid parameter: %s; the instance will not step", c->name,
              c->ctx.msg[0] ? c->ctx.msg : "(no message)");
        for (unsigned int i = 0; i < SC_MODEL.nvars; i++)   /* no plausible-looking zeros */
            if (SC_MODEL.vars[i].causality == SC_OUTPUT) c->ctx.vals[i] = NAN;
        c->state = ST_ERROR;
        return fmi3Error;
    }
    c->configured = 1;
    c->dirty = 1;
    int i = sc_bad_input(c->ctx.vals);
    if (i >= 0) log_bad_input(c, i, fmi3Warning, " (at initialization)");
    else refresh(c, "");
    if (c->worst >= fmi3Error) c->state = ST_ERROR;
    else c->state = c->event_mode_used ? ST_EVENT : ST_STEP;
    c->active = 0;
    return (fmi3Status)c->worst;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    ENTER_IN(fmi3EnterEventMode, ST_STEP)
    if (!c->event_mode_used) {
        logf_(c, fmi3Error, "%s: fmi3EnterEventMode: the instance was made with eventModeUsed = false, so it has "
              "no event mode (instantiate with eventModeUsed = true to use it)", c->name);
        return fmi3Error;
    }
    c->state = ST_EVENT;
    c->active = 0;
    log_event(c, "%s: event mode at t = %.17g", c->name, c->ctx.time);
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    ENTER_IN(fmi3EnterStepMode, ST_EVENT)
    c->state = ST_STEP;
    c->active = 0;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    ENTER_IN(fmi3Terminate, ST_EVENT | ST_STEP)
    c->state = ST_TERMINATED;
    return fmi3OK;
}

/* back to the state after instantiation; the instance's FMU states stay valid (the importer frees them) */
fmi3Status fmi3Reset(fmi3Instance instance) {
    Inst *c = inst(instance);
    if (!c) return fmi3Error;
    fresh_instance(c);
    c->state = ST_INSTANTIATED;
    return fmi3OK;
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    ENTER_IN(fmi3EnterConfigurationMode, ST_INSTANTIATED)
    int any = 0;
    for (unsigned int k = 0; k < SC_FMI3.nvars; k++) any |= SC_FMI3.vars[k].kind == SC3_STRUCTURAL;
    if (!any) {
        logf_(c, fmi3Error, "%s: fmi3EnterConfigurationMode: this FMU has no structural parameters", c->name);
        return fmi3Error;
    }
    c->state = ST_CONFIG;
    return fmi3OK;
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    ENTER_IN(fmi3ExitConfigurationMode, ST_CONFIG)
    c->state = ST_INSTANTIATED;
    return fmi3OK;
}

/* ---------------------------------------------------------------------------------------------- */
/* Get / set                                                                                       */
/* ---------------------------------------------------------------------------------------------- */
static fmi3Status get_values(Inst *c, const char *fn, const fmi3ValueReference vr[], size_t nvr, void *values,
                             size_t nValues, char kind) {
    if (!check_vrs(c, fn, vr, nvr, values, nValues, kind)) return fmi3Error;
    if (c->dirty && !model_clocked() && c->state != ST_CONFIG)
        refresh(c, "; outputs keep their last valid values");
    size_t o = 0;
    for (size_t i = 0; i < nvr; i++) {
        const sc3_var *v = var3(vr[i]);
        size_t n = var_size(c, v);
        if (v->kind == SC3_FLOAT64) {          /* the table's values are the variable's, contiguous */
            memcpy((fmi3Float64 *)values + o, c->ctx.vals + v->first, n * sizeof(double));
            o += n;
            continue;
        }
        for (size_t j = 0; j < n; j++, o++) {
            double x = v->kind == SC3_TIME ? c->ctx.time : c->ctx.vals[v->first + j];
            if (kind == SC3_FLOAT64) ((fmi3Float64 *)values)[o] = x;
            else ((fmi3Int32 *)values)[o] = (fmi3Int32)x;
        }
    }
    return (fmi3Status)c->worst;
}

/* whether every variable may be set now; else log and 0 */
static int settable(Inst *c, const char *fn, const fmi3ValueReference vr[], size_t nvr) {
    for (size_t i = 0; i < nvr; i++) {
        const sc3_var *v = var3(vr[i]);
        const char *why = NULL;
        if (v->kind == SC3_TIME) why = "the independent variable: it cannot be set";
        else if (v->causality == SC_OUTPUT) why = "an output: it cannot be set";
        else if (c->state == ST_CONFIG) why = "not a structural parameter (configuration mode sets those only)";
        else if (v->causality == SC_PARAMETER && c->configured)
            why = "a fixed parameter: it cannot change after initialization";
        else if (v->causality == SC_PARAMETER && (c->state & (ST_EVENT | ST_STEP)))
            why = "a fixed parameter: it cannot change after initialization";
        else if (v->clock >= 0 && c->state == ST_STEP)
            why = "a clocked input: set it in event mode while its clock is active";
        else if (v->clock >= 0 && c->state == ST_EVENT && !(c->active & (1u << v->clock)))
            why = "a clocked input and its clock is not active (fmi3SetClock first)";
        else if (v->clock >= 0 && c->state == ST_INSTANTIATED)
            why = NULL;
        if (why) {
            logf_(c, fmi3Error, "%s: %s: value reference %u (%s) is %s; nothing was set", c->name, fn, vr[i],
                  v->name, why);
            return 0;
        }
    }
    return 1;
}

static fmi3Status set_values(Inst *c, const char *fn, const fmi3ValueReference vr[], size_t nvr, const void *values,
                             size_t nValues, char kind) {
    if (!check_vrs(c, fn, vr, nvr, values, nValues, kind) || !settable(c, fn, vr, nvr)) return fmi3Error;
    /* inputs must be finite numbers: check every value before setting any */
    if (kind == SC3_FLOAT64) {
        size_t o = 0;
        for (size_t i = 0; i < nvr; i++) {
            const sc3_var *v = var3(vr[i]);
            size_t n = var_size(c, v);
            for (size_t j = 0; j < n; j++, o++) {
                double x = ((const fmi3Float64 *)values)[o];
                if (!isfinite(x)) {
                    logf_(c, fmi3Error, "%s: %s: %s%s[%lu] = %g: values must be finite numbers; nothing was set",
                          c->name, fn, v->name, "", (unsigned long)j, x);
                    return fmi3Error;
                }
            }
        }
    }
    size_t o = 0;
    for (size_t i = 0; i < nvr; i++) {
        const sc3_var *v = var3(vr[i]);
        size_t n = var_size(c, v);
        if (kind == SC3_FLOAT64) {
            memcpy(c->ctx.vals + v->first, (const fmi3Float64 *)values + o, n * sizeof(double));
            o += n;
            continue;
        }
        for (size_t j = 0; j < n; j++, o++) c->ctx.vals[v->first + j] = (double)((const fmi3Int32 *)values)[o];
    }
    c->dirty = 1;
    return (fmi3Status)c->worst;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues) {
    ENTER_IN(fmi3GetFloat64, IN_GET)
    return get_values(c, "fmi3GetFloat64", vr, nvr, values, nValues, SC3_FLOAT64);
}
fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                        size_t nValues) {
    ENTER_IN(fmi3GetInt32, IN_GET)
    return get_values(c, "fmi3GetInt32", vr, nvr, values, nValues, SC3_INT32);
}
fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    ENTER_IN(fmi3SetFloat64, IN_SET)
    return set_values(c, "fmi3SetFloat64", vr, nvr, values, nValues, SC3_FLOAT64);
}
fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues) {
    ENTER_IN(fmi3SetInt32, IN_SET)
    return set_values(c, "fmi3SetInt32", vr, nvr, values, nValues, SC3_INT32);
}

fmi3Status fmi3GetUInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 values[],
                         size_t nValues) {
    ENTER_IN(fmi3GetUInt64, IN_GET | ST_INSTANTIATED)
    if (!check_vrs(c, "fmi3GetUInt64", vr, nvr, values, nValues, SC3_STRUCTURAL)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) values[i] = c->structural[SC_FMI3.by_vr[vr[i]]];
    return fmi3OK;
}

fmi3Status fmi3SetUInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 values[],
                         size_t nValues) {
    ENTER_IN(fmi3SetUInt64, ST_CONFIG)
    if (!check_vrs(c, "fmi3SetUInt64", vr, nvr, values, nValues, SC3_STRUCTURAL)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        const sc3_var *v = var3(vr[i]);
        if (values[i] != v->n) {
            logf_(c, fmi3Error, "%s: fmi3SetUInt64: structural parameter %s = %llu: this build has %u (its variable "
                  "table is fixed at build time; build with another size)", c->name, v->name,
                  (unsigned long long)values[i], v->n);
            return fmi3Error;
        }
    }
    return fmi3OK;
}

/* the types this FMU has no variables of: any value reference is an error naming its variable's type */
#define NO_VARIABLES(NAME, T, KIND, ALLOWED)                                                           \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, T values[], size_t nValues) { \
        ENTER_IN(NAME, ALLOWED)                                                                        \
        return check_vrs(c, #NAME, vr, nvr, values, nValues, KIND) ? fmi3OK : fmi3Error;               \
    }
NO_VARIABLES(fmi3GetFloat32, fmi3Float32, 'f', IN_GET)
NO_VARIABLES(fmi3GetInt8, fmi3Int8, '8', IN_GET)
NO_VARIABLES(fmi3GetUInt8, fmi3UInt8, '9', IN_GET)
NO_VARIABLES(fmi3GetInt16, fmi3Int16, 'h', IN_GET)
NO_VARIABLES(fmi3GetUInt16, fmi3UInt16, 'H', IN_GET)
NO_VARIABLES(fmi3GetUInt32, fmi3UInt32, 'u', IN_GET)
NO_VARIABLES(fmi3GetInt64, fmi3Int64, 'l', IN_GET)
NO_VARIABLES(fmi3GetBoolean, fmi3Boolean, 'B', IN_GET)
NO_VARIABLES(fmi3GetString, fmi3String, 'S', IN_GET)
NO_VARIABLES(fmi3SetFloat32, const fmi3Float32, 'f', IN_SET)
NO_VARIABLES(fmi3SetInt8, const fmi3Int8, '8', IN_SET)
NO_VARIABLES(fmi3SetUInt8, const fmi3UInt8, '9', IN_SET)
NO_VARIABLES(fmi3SetInt16, const fmi3Int16, 'h', IN_SET)
NO_VARIABLES(fmi3SetUInt16, const fmi3UInt16, 'H', IN_SET)
NO_VARIABLES(fmi3SetUInt32, const fmi3UInt32, 'u', IN_SET)
NO_VARIABLES(fmi3SetInt64, const fmi3Int64, 'l', IN_SET)
NO_VARIABLES(fmi3SetBoolean, const fmi3Boolean, 'B', IN_SET)
NO_VARIABLES(fmi3SetString, const fmi3String, 'S', IN_SET)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    ENTER_IN(fmi3GetBinary, IN_GET)
    (void)valueSizes;
    return check_vrs(c, "fmi3GetBinary", vr, nvr, values, nValues, 'b') ? fmi3OK : fmi3Error;
}
fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    ENTER_IN(fmi3SetBinary, IN_SET)
    (void)valueSizes;
    return check_vrs(c, "fmi3SetBinary", vr, nvr, values, nValues, 'b') ? fmi3OK : fmi3Error;
}

/* ---------------------------------------------------------------------------------------------- */
/* Clocks                                                                                          */
/* ---------------------------------------------------------------------------------------------- */
static int check_clock_vrs(Inst *c, const char *fn, const fmi3ValueReference vr[], size_t n, const void *arr) {
    if (n && (!vr || !arr)) {
        logf_(c, fmi3Error, "%s: %s with %lu value references but a NULL array", c->name, fn, (unsigned long)n);
        return 0;
    }
    for (size_t i = 0; i < n; i++)
        if (clock_index(vr[i]) < 0) {
            const sc3_var *v = var3(vr[i]);
            if (v) logf_(c, fmi3Error, "%s: %s: value reference %u (%s) is a %s variable, not a clock", c->name, fn,
                         vr[i], v->name, kind_name(v->kind));
            else logf_(c, fmi3Error, "%s: %s: value reference %u is not a variable of this FMU%s", c->name, fn, vr[i],
                       SC_FMI3.nclocks ? "" : " (it has no clocks)");
            return 0;
        }
    return 1;
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    ENTER_IN(fmi3SetClock, ST_EVENT)
    if (!check_clock_vrs(c, "fmi3SetClock", vr, nvr, values)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        int k = clock_index(vr[i]);
        if (values[i]) {
            c->active |= 1u << k;
            log_event(c, "%s: clock %s active at t = %.17g", c->name, var3(vr[i])->name, c->ctx.time);
        } else {
            c->active &= ~(1u << k);
        }
    }
    return fmi3OK;
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    ENTER_IN(fmi3GetClock, ST_EVENT)
    if (!check_clock_vrs(c, "fmi3GetClock", vr, nvr, values)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) values[i] = (c->active >> clock_index(vr[i])) & 1u;
    return fmi3OK;
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    ENTER_IN(fmi3GetIntervalDecimal, ST_INIT | ST_EVENT | ST_STEP)
    if (!check_clock_vrs(c, "fmi3GetIntervalDecimal", vr, nvr, intervals) ||
        !check_clock_vrs(c, "fmi3GetIntervalDecimal", vr, nvr, qualifiers))
        return fmi3Error;
    if (c->state == ST_INIT && !check_intervals(c)) {
        logf_(c, fmi3Error, "%s: fmi3GetIntervalDecimal: %s", c->name, c->ctx.msg);
        return fmi3Error;
    }
    for (size_t i = 0; i < nvr; i++) {
        int k = clock_index(vr[i]);
        intervals[i] = clock_interval(c, (unsigned int)k);
        /* fixed clocks: the interval is new to the importer in initialization mode, unchanged after it */
        qualifiers[i] = c->state == ST_INIT || !(c->interval_told & (1u << k)) ? fmi3IntervalChanged
                                                                                : fmi3IntervalUnchanged;
        if (c->state != ST_INIT) qualifiers[i] = fmi3IntervalUnchanged;
        c->interval_told |= 1u << k;
    }
    return fmi3OK;
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[]) {
    ENTER_IN(fmi3GetShiftDecimal, ST_INIT | ST_EVENT | ST_STEP)
    if (!check_clock_vrs(c, "fmi3GetShiftDecimal", vr, nvr, shifts)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) shifts[i] = SC_FMI3.clocks[clock_index(vr[i])].shift;
    return fmi3OK;
}

static fmi3Status interval_set_by_fmu(fmi3Instance instance, const char *fn, const fmi3ValueReference vr[],
                                      size_t nvr) {
    Inst *c = inst(instance);
    if (!c) return fmi3Error;
    if (!check_clock_vrs(c, fn, vr, nvr, vr)) return fmi3Error;
    const sc3_clock *k = nvr ? &SC_FMI3.clocks[clock_index(vr[0])] : NULL;
    logf_(c, fmi3Error, "%s: %s: the clock %s has no intervalDecimal in the modelDescription: its interval is the "
          "parameter '%s' (set that in initialization mode, read it with fmi3GetIntervalDecimal)", c->name, fn,
          k ? var3(k->vr)->name : "(none)", k ? SC_MODEL.vars[k->interval_param].name : "(none)");
    return fmi3Error;
}

static fmi3Status unsupported(fmi3Instance instance, const char *fn, const char *why) {
    Inst *c = inst(instance);
    if (!c) return fmi3Error;
    logf_(c, fmi3Error, "%s: %s is not supported: %s", c->name, fn, why);
    return fmi3Error;
}
#include "sc_fmi3_unsupported.h"  /* the unsupported functions, on unsupported() */


/* an activation of the clocks: the outputs of the sample at the current time, then the sample is committed
 * (a model with one clock: compute, then advance over the clock's interval; a model sampling per clock:
 * its activate with the active clocks) */
/* the time of an activation: the tick t0 + shift + n T of the first active clock nearest to the communication
 * point (a sample of a clock of interval T at its n-th tick sees the time an FMI 2.0 model stepped by T sees,
 * t0 + n T, rather than the base grid's t0 + m h, which may differ in the last bit), or the communication point
 * when no tick is within 1e-9 T of it */
static double tick_time(const Inst *c) {
    for (unsigned int k = 0; k < SC_FMI3.nclocks; k++) {
        if (!(c->active & (1u << k))) continue;
        double T = clock_interval(c, k), t0 = c->ctx.start_time + SC_FMI3.clocks[k].shift;
        double tk = t0 + floor((c->ctx.time - t0) / T + 0.5) * T;
        return fabs(tk - c->ctx.time) <= 1e-9 * T ? tk : c->ctx.time;
    }
    return c->ctx.time;
}

static int tick(Inst *c) {
    c->dirty = 1;
    int r;
    double t_step = c->ctx.time;
    c->ctx.time = tick_time(c);
    if (SC_FMI3.activate) {
        int i = sc_bad_input(c->ctx.vals);
        if (i >= 0) {
            log_bad_input(c, i, fmi3Error, "");
            c->ctx.time = t_step;
            return 0;
        }
        c->ctx.msg[0] = 0;
        r = SC_FMI3.activate(&c->ctx, c->active);
    } else {
        if (!refresh(c, "")) {
            c->ctx.time = t_step;
            return 0;
        }
        double h = clock_interval(c, 0);
        c->ctx.msg[0] = 0;
        r = SC_MODEL.impl->advance(&c->ctx, c->ctx.time, h);
    }
    c->ctx.time = t_step;
    if (r < 0) {
        if (r != SCM_ERR_INPUT) c->failed = 1;
        model_error(c, r, "the clock activation");
        return 0;
    }
    c->dirty = 0;
    return 1;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    ENTER_IN(fmi3UpdateDiscreteStates, ST_EVENT)
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = fmi3False;   /* input clocks: the importer activates them */
    if (nextEventTime) *nextEventTime = 0.0;
    if (c->failed || !c->configured) {
        logf_(c, fmi3Error, "%s: fmi3UpdateDiscreteStates refused: the instance failed (see the earlier error)",
              c->name);
        return fmi3Error;
    }
    if (model_clocked() && c->active) {
        if (!tick(c)) return fmi3Error;
        log_event(c, "%s: sample at t = %.17g", c->name, c->ctx.time);
        c->active = 0;
    } else if (!model_clocked() && c->dirty) {
        refresh(c, "");
    }
    return (fmi3Status)c->worst;
}

/* ---------------------------------------------------------------------------------------------- */
/* Co-simulation                                                                                   */
/* ---------------------------------------------------------------------------------------------- */
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    ENTER_IN(fmi3DoStep, ST_STEP)
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = c->ctx.time;
    if (!isfinite(t)) {
        logf_(c, fmi3Error, "%s: fmi3DoStep with currentCommunicationPoint = %g: it must be a finite number", c->name, t);
        return fmi3Error;
    }
    if (!(h > 0.0) || !isfinite(h)) {
        logf_(c, fmi3Error, "%s: fmi3DoStep with communicationStepSize = %g: it must be a finite number > 0", c->name, h);
        return fmi3Error;
    }
    if (c->failed || !c->configured) {
        logf_(c, fmi3Error, "%s: fmi3DoStep refused: the instance failed or is not initialized (see the earlier "
              "error)", c->name);
        return fmi3Error;
    }
    double now = c->ctx.time;
    if (fabs(t - now) > 1e-6 * h + 1e-9 * fabs(t)) {
        logf_(c, fmi3Error, "%s: fmi3DoStep at currentCommunicationPoint = %.17g, but the instance is at t = %.17g "
              "(steps must follow each other; use fmi3SetFMUState to go back)", c->name, t, now);
        return fmi3Error;
    }
    if (!model_clocked()) {
        int changes = c->ctx.outputs_change_on_step;
        if (c->dirty) {
            if (changes) {
                int i = sc_bad_input(c->ctx.vals);
                if (i >= 0) {
                    log_bad_input(c, i, fmi3Error, "");
                    return fmi3Error;
                }
            } else if (!refresh(c, "")) {
                return fmi3Error;
            }
        }
        c->ctx.msg[0] = 0;
        int r = SC_MODEL.impl->advance(&c->ctx, t, h);
        if (r < 0) {
            if (r != SCM_ERR_INPUT) c->failed = 1;
            model_error(c, r, "fmi3DoStep");
            return fmi3Error;
        }
        if (changes) c->dirty = r != SCM_OUTPUTS_WRITTEN;
    }
    /* a clocked model: its outputs change only at its clock's activations; the step only moves the time */
    c->ctx.time = sc_grid_time(c->ctx.start_time, t, h);
    if (lastSuccessfulTime) *lastSuccessfulTime = c->ctx.time;
    return (fmi3Status)c->worst;
}




/* ---------------------------------------------------------------------------------------------- */
/* FMU state                                                                                       */
/* ---------------------------------------------------------------------------------------------- */
static sc_state_flags flags_of(const Inst *c) {
    sc_state_flags f = {c->state, c->active, c->dirty, c->configured, c->failed, c->ctx.outputs_change_on_step,
                        c->ctx.time, c->ctx.start_time};
    return f;
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    ENTER_IN(fmi3GetFMUState, IN_STATE_API)
    if (!FMUState) {
        logf_(c, fmi3Error, "%s: fmi3GetFMUState with a NULL FMUState pointer", c->name);
        return fmi3Error;
    }
    sc_state_flags f = flags_of(c);
    int r = sc_store_get(&c->states, FMUState, &c->ctx, &f, STATE_FORMAT);
    if (r == SC_STORE_OK) return fmi3OK;
    logf_(c, fmi3Error, "%s: fmi3GetFMUState: %s", c->name,
          r == SC_STORE_UNKNOWN ? "*FMUState is neither NULL nor a state of this instance" : "out of memory");
    return fmi3Error;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    ENTER_IN(fmi3SetFMUState, IN_STATE_API)
    sc_state_flags f;
    char why[SC_MSG_SIZE + 64];
    int r = sc_store_set(&c->states, FMUState, &c->ctx, &f, why, sizeof why);
    if (r != SC_STORE_OK) {
        if (r == SC_STORE_UNKNOWN)
            logf_(c, fmi3Error, "%s: fmi3SetFMUState: not a state of this instance (from fmi3GetFMUState or "
                  "fmi3DeserializeFMUState, and not yet freed)", c->name);
        else logf_(c, fmi3Error, "%s: fmi3SetFMUState: %s", c->name, why);
        return fmi3Error;
    }
    c->state = f.fmi_state;
    c->active = f.extra;
    c->dirty = f.dirty;
    c->configured = f.configured;
    c->failed = f.failed;
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    Inst *c = inst(instance);
    if (!c) return fmi3Error;
    if (sc_store_free(&c->states, FMUState) == SC_STORE_OK) return fmi3OK;
    logf_(c, fmi3Error, "%s: fmi3FreeFMUState: not a state of this instance", c->name);
    return fmi3Error;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    ENTER_IN(fmi3SerializedFMUStateSize, IN_STATE_API)
    if (!sc_store_find(&c->states, FMUState) || !size) {
        logf_(c, fmi3Error, "%s: fmi3SerializedFMUStateSize: %s", c->name,
              size ? "not a state of this instance" : "NULL size pointer");
        return fmi3Error;
    }
    *size = sc_state_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    ENTER_IN(fmi3SerializeFMUState, IN_STATE_API)
    char why[160];
    int r = sc_store_serialize(&c->states, FMUState, serializedState, size, why, sizeof why);
    if (r == SC_STORE_OK) return fmi3OK;
    if (r == SC_STORE_UNKNOWN) logf_(c, fmi3Error, "%s: fmi3SerializeFMUState: not a state of this instance", c->name);
    else logf_(c, fmi3Error, "%s: fmi3SerializeFMUState: %s%s", c->name, why,
               serializedState ? " (fmi3SerializedFMUStateSize)" : "");
    return fmi3Error;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    ENTER_IN(fmi3DeserializeFMUState, IN_STATE_API)
    if (!FMUState || (!serializedState && size)) {
        logf_(c, fmi3Error, "%s: fmi3DeserializeFMUState with a NULL %s", c->name, FMUState ? "buffer" : "FMUState");
        return fmi3Error;
    }
    char why[256];
    int r = sc_store_deserialize(&c->states, FMUState, serializedState, size, STATE_FORMAT, ST_ALL, SC_FMI3.nclocks,
                                 why, sizeof why);
    if (r == SC_STORE_OK) return fmi3OK;
    logf_(c, fmi3Error, "%s: fmi3DeserializeFMUState: %s", c->name,
          r == SC_STORE_UNKNOWN ? "*FMUState is neither NULL nor a state of this instance"
                                : r == SC_STORE_NO_MEMORY ? "out of memory" : why);
    return fmi3Error;
}
