/*
 * subcontact's standalone FMI 2.0 co-simulation layer: every FMI function of the binary, for the one model
 * compiled in with it (sc_model.h: its variable table and configure / compute / advance). It needs only the
 * C runtime and libm: no Python, no globals (all state is per instance), no I/O but the host's logger.
 *
 * - State machine (FMI 2.0 section 4.2.4): each instance is in one of instantiated, initializationMode,
 *   stepComplete, stepFailed, terminated, error; a call the standard's table does not allow in that state
 *   returns fmi2Error with one log line naming the call, the state and where it is allowed; nothing is done.
 * - Variables: value references and types checked (fmi2Error and a log line naming the value reference);
 *   an output cannot be set; a parameter is fixed after exitInitializationMode (its new value ignored,
 *   fmi2Error); at exitInitializationMode every parameter must be a finite number within the table's
 *   min/max, then the model's configure checks the rest (fmi2Error naming the parameter; the instance then
 *   refuses to step). Inputs must be finite when the outputs are computed or a step is taken.
 * - Time: doStep must start at the instance's communication point; the new point is snapped to the grid
 *   t0 + n h when it is that up to rounding (the same rule as the Python FMUs' glue, fmu_glue/slave.py).
 * - FMU state: a copy of the values, the clock, the flags and the model's plain data behind a header (magic,
 *   format version, a hash of the GUID, sizes, a checksum): serialization is that block of bytes, and
 *   fmi2DeSerializeFMUstate refuses bytes that are not such a block of this FMU.
 * - Logging: with logging on, errors always; other messages by category (logStatusOK ... logStatusFatal,
 *   logAll). With logging off the logger is never called (FMI 2.0). '%' in a message is doubled, because the
 *   host's logger takes a printf format.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "sc_layer.h"
#include "sc_model.h"

#define MAGIC 0x53434e54u        /* "SCNT" */
#define STATE_FORMAT 0x20000002u /* FMI 2 layer, format 2 (sc_layer.c's header) */

/* The FMI 2.0 co-simulation states, one bit each (stepInProgress and stepCanceled never occur: doStep
 * always completes) */
enum {
    ST_INSTANTIATED = 1u << 0,
    ST_INIT = 1u << 1,
    ST_STEP_COMPLETE = 1u << 2,
    ST_STEP_FAILED = 1u << 3,
    ST_TERMINATED = 1u << 4,
    ST_ERROR = 1u << 5,
};
#define IN_SETUP ST_INSTANTIATED
#define IN_ENTER_INIT ST_INSTANTIATED
#define IN_EXIT_INIT ST_INIT
#define IN_TERMINATE (ST_STEP_COMPLETE | ST_STEP_FAILED)
#define IN_DO_STEP ST_STEP_COMPLETE
/* fmi2Get*: also in instantiated (the start values), as our Python FMUs allow */
#define IN_GET (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)
#define IN_SET (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE)
#define IN_ANY (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)
static const char *const STATE_NAME[] = {"instantiated", "initializationMode", "stepComplete", "stepFailed",
                                         "terminated", "error"};
static const char *const STATUS_CATEGORY[] = {"logStatusOK", "logStatusWarning", "logStatusDiscard",
                                              "logStatusError", "logStatusFatal", "logStatusPending"};
#define N_STATES 6

typedef struct {
    uint32_t magic;
    uint32_t state;
    char *name;
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory alloc;
    fmi2CallbackFreeMemory free_;
    fmi2ComponentEnvironment env;
    sc_log_filter log;
    int dirty, configured, failed;
    int worst;                   /* the worst status logged during the current call */
    sc_ctx ctx;
    sc_state_store states;       /* the instance's FMU states (sc_layer.c) */
} Inst;

/* ---------------------------------------------------------------------------------------------- */
/* Logging                                                                                         */
/* ---------------------------------------------------------------------------------------------- */
static void deliver(const Inst *c, int status, const char *text) {
    size_t n = strlen(text), extra = 0;
    for (size_t i = 0; i < n; i++) extra += text[i] == '%';
    char small[2048];
    char *buf = n + extra + 1 <= sizeof small ? small : (char *)malloc(n + extra + 1);
    if (!buf) return;
    char *o = buf;
    for (size_t i = 0; i < n; i++) {
        *o++ = text[i];
        if (text[i] == '%') *o++ = '%';
    }
    *o = 0;
    c->logger(c->env, c->name, (fmi2Status)status, STATUS_CATEGORY[status], buf);
    if (buf != small) free(buf);
}

static void vlog_(Inst *c, int status, const char *fmt, va_list ap) {
    if (status < 0 || status > fmi2Pending) status = fmi2Error;
    if (status > c->worst) c->worst = status;
    if (!c->logger || !sc_log_wants(&c->log, status, -1)) return;
    char small[2048];
    const char *text;
    char *big = sc_vformat(small, sizeof small, &text, fmt, ap);
    deliver(c, status, text);
    free(big);
}

#if defined(__GNUC__)
static void logf_(Inst *c, int status, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
#endif
static void logf_(Inst *c, int status, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog_(c, status, fmt, ap);
    va_end(ap);
}

void sc_layer_log(void *instance, int status, const char *line) {
    Inst *c = (Inst *)instance;
    logf_(c, status, "%s: %s", c->name, line);
}

/* ---------------------------------------------------------------------------------------------- */
/* Instances, states, checks                                                                       */
/* ---------------------------------------------------------------------------------------------- */
static Inst *inst(fmi2Component comp) {
    Inst *c = (Inst *)comp;
    if (!c || c->magic != MAGIC) return NULL;
    c->worst = fmi2OK;
    return c;
}

static const char *state_name(unsigned int st) {
    for (int i = 0; i < 6; i++)
        if (st == 1u << i) return STATE_NAME[i];
    return "unknown";
}

static fmi2Status wrong_state(Inst *c, const char *fn, unsigned int allowed) {
    char where[256];
    sc_state_list(where, sizeof where, allowed, STATE_NAME, N_STATES);
    const char *hint = "";
    if (c->state == ST_TERMINATED) hint = " (after fmi2Terminate: fmi2Reset, then initialize again, or free it)";
    else if (c->state == ST_ERROR) hint = " (an earlier call failed: fmi2Reset or free the instance)";
    else if (c->state == ST_STEP_FAILED) hint = " (the last doStep returned fmi2Discard: terminate, reset or free)";
    logf_(c, fmi2Error, "%s: %s is not allowed in the state %s; FMI 2.0 allows it in: %s%s", c->name, fn,
          state_name(c->state), where, hint);
    return fmi2Error;
}

#define ENTER_IN(fn, allowed)                                                                          \
    Inst *c = inst(comp);                                                                              \
    if (!c) return fmi2Error;                                                                          \
    if (!(c->state & (allowed))) return wrong_state(c, #fn, (allowed));

static const char *type_name(int k) {
    return k == SC_REAL ? "Real" : k == SC_INTEGER ? "Integer" : k == 'B' ? "Boolean" : "String";
}

/* every value reference names a variable of this type; else log and return 0 */
static int check_vrs(Inst *c, const char *fn, const fmi2ValueReference *vr, size_t n, const void *values,
                     int kind) {
    if (n == 0) return 1;
    if (!vr || !values) {
        logf_(c, fmi2Error, "%s: %s with %lu value references but a NULL %s array", c->name, fn,
              (unsigned long)n, vr ? "value" : "value reference");
        return 0;
    }
    for (size_t i = 0; i < n; i++) {
        unsigned int r = vr[i];
        if (r >= SC_MODEL.nvars) {
            logf_(c, fmi2Error, "%s: %s: value reference %u is not a variable of this FMU (it has %u, value "
                  "references 0-%u)", c->name, fn, r, SC_MODEL.nvars, SC_MODEL.nvars ? SC_MODEL.nvars - 1 : 0);
            return 0;
        }
        if (SC_MODEL.vars[r].type != kind) {
            int k = SC_MODEL.vars[r].type;
            logf_(c, fmi2Error, "%s: %s: value reference %u (%s) is a%s %s variable, not a %s", c->name, fn, r,
                  SC_MODEL.vars[r].name, k == SC_INTEGER ? "n" : "", type_name(k), type_name(kind));
            return 0;
        }
    }
    return 1;
}

static void fresh_instance(Inst *c) {
    sc_start_values(c->ctx.vals);
    memset(c->ctx.data, 0, SC_MODEL.impl->data_size ? SC_MODEL.impl->data_size : 1);
    c->ctx.time = c->ctx.start_time = 0.0;
    c->ctx.outputs_change_on_step = SC_MODEL.impl->outputs_change_on_step;
    c->dirty = 1;
    c->configured = c->failed = 0;
}

static void log_bad_input(Inst *c, int i, int status, const char *tail) {
    logf_(c, status, "%s: input '%s' is %g; inputs must be finite numbers%s", c->name, SC_MODEL.vars[i].name,
          c->ctx.vals[i], tail);
}

static void model_error(Inst *c, int code, const char *what) {
    const char *m = c->ctx.msg[0] ? c->ctx.msg : "(no message)";
    if (code == SCM_ERR_DIVERGED)
        logf_(c, fmi2Error, "%s: the simulation diverged in the step from t = %.17g: %s", c->name, c->ctx.time, m);
    else
        logf_(c, fmi2Error, "%s: %s failed: %s", c->name, what, m);
}

/* the outputs for the current inputs, when something changed (getReal, and the start of a sampled step) */
static int refresh(Inst *c, const char *tail) {
    if (!c->dirty || !c->configured || c->failed) return 1;
    int i = sc_bad_input(c->ctx.vals);
    if (i >= 0) {
        log_bad_input(c, i, fmi2Error, tail);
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

static void *alloc0(Inst *c, size_t n) { return c->alloc(1, n ? n : 1); }

/* ---------------------------------------------------------------------------------------------- */
/* Common functions                                                                                */
/* ---------------------------------------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

static void early_log(const fmi2CallbackFunctions *f, const char *name, const char *fmt, ...) {
    if (!f->logger) return;
    char line[2048], esc[4096];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(line, sizeof line, fmt, ap);
    va_end(ap);
    char *o = esc;
    for (const char *p = line; *p && o < esc + sizeof esc - 2; p++) {
        *o++ = *p;
        if (*p == '%') *o++ = '%';
    }
    *o = 0;
    f->logger(f->componentEnvironment, name, fmi2Error, "logStatusError", esc);
}

/* a resource location must be a local file URI or absolute path when given (the standalone FMUs read no
 * resources, but another location is a mistake worth saying, as the Python FMUs do); NULL if fine */
static const char *uri_problem(const char *uri) {
    if (!uri || !*uri || uri[0] == '/') return NULL;
    if (strncmp(uri, "file:", 5) != 0 && strncmp(uri, "FILE:", 5) != 0) {
        /* a Windows path (C:\..., C:/...) is a local path too */
        if (((uri[0] >= 'A' && uri[0] <= 'Z') || (uri[0] >= 'a' && uri[0] <= 'z')) && uri[1] == ':') return NULL;
        return "not a file: URI (this FMU's resources are a local directory)";
    }
    const char *p = uri + 5;
    if (p[0] == '/' && p[1] == '/') {
        p += 2;
        const char *slash = strchr(p, '/');
        size_t alen = slash ? (size_t)(slash - p) : strlen(p);
        if (alen != 0 && !(alen == 9 && (strncmp(p, "localhost", 9) == 0 || strncmp(p, "LOCALHOST", 9) == 0)))
            return "the URI names another host (only file:///path or file://localhost/path is local)";
    }
    return NULL;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)visible;
    if (!functions) return NULL;
    const char *name = instanceName ? instanceName : "";
    if (fmuType != fmi2CoSimulation) {
        if (loggingOn) early_log(functions, name, "%s: this FMU supports co-simulation only (fmuType = %d)", name,
                                 (int)fmuType);
        return NULL;
    }
    if (fmuGUID && strcmp(fmuGUID, SC_MODEL.guid) != 0) {
        if (loggingOn) early_log(functions, name, "%s: fmuGUID %s does not match this FMU's GUID %s "
                                 "(modelDescription.xml of another build?)", name, fmuGUID, SC_MODEL.guid);
        return NULL;
    }
    const char *why = uri_problem(fmuResourceLocation);
    if (why) {
        early_log(functions, name, "%s: fmuResourceLocation '%s' is refused: %s (FMI 2.0: a file URI of this "
                  "FMU's resources directory on this machine, file:///path)", name, fmuResourceLocation, why);
        return NULL;
    }
    fmi2CallbackAllocateMemory alloc = functions->allocateMemory ? functions->allocateMemory : calloc;
    fmi2CallbackFreeMemory free_ = functions->freeMemory ? functions->freeMemory : free;
    Inst *c = (Inst *)alloc(1, sizeof(Inst));
    if (!c) return NULL;
    c->alloc = alloc;
    c->free_ = free_;
    c->states.alloc = alloc;
    c->states.free_ = free_;
    size_t nlen = strlen(name) + 1;
    c->name = (char *)alloc0(c, nlen);
    c->ctx.vals = (double *)alloc0(c, SC_MODEL.nvars * sizeof(double));
    c->ctx.data = alloc0(c, SC_MODEL.impl->data_size);
    if (!c->name || !c->ctx.vals || !c->ctx.data) {
        if (c->name) free_(c->name);
        if (c->ctx.vals) free_(c->ctx.vals);
        if (c->ctx.data) free_(c->ctx.data);
        free_(c);
        return NULL;
    }
    memcpy(c->name, name, nlen);
    c->magic = MAGIC;
    c->state = ST_INSTANTIATED;
    c->logger = functions->logger;
    c->env = functions->componentEnvironment;
    c->log.on = loggingOn ? 1 : 0;
    c->log.all = 1;
    c->ctx.instance = c;
    fresh_instance(c);
    logf_(c, fmi2OK, "%s: subcontact standalone FMU %s (C, no Python)", c->name, SC_MODEL.identifier);
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Inst *c = inst(comp);
    if (!c) return;
    sc_store_free_all(&c->states);
    c->magic = 0;
    c->free_(c->ctx.vals);
    c->free_(c->ctx.data);
    c->free_(c->name);
    c->free_(c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t n, const fmi2String categories[]) {
    Inst *c = inst(comp);
    if (!c) return fmi2Error;
    if (n && !categories) {
        sc_log_set(&c->log, loggingOn ? 1 : 0, 0, NULL, STATUS_CATEGORY, 0);
        c->log.all = 0;
        logf_(c, fmi2Error, "%s: fmi2SetDebugLogging with %lu categories but a NULL array", c->name,
              (unsigned long)n);
        return fmi2Error;
    }
    int bad = sc_log_set(&c->log, loggingOn ? 1 : 0, n, categories, STATUS_CATEGORY, fmi2Fatal + 1);
    if (bad >= 0) {
        logf_(c, fmi2Error, "%s: fmi2SetDebugLogging: unknown log category '%s'", c->name,
              categories[bad] ? categories[bad] : "(null)");
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    ENTER_IN(fmi2SetupExperiment, IN_SETUP)
    if (!isfinite(startTime)) {
        logf_(c, fmi2Error, "%s: fmi2SetupExperiment with startTime = %g: it must be a finite number", c->name,
              startTime);
        return fmi2Error;
    }
    if (stopTimeDefined && (isnan(stopTime) || stopTime < startTime)) {
        logf_(c, fmi2Error, "%s: fmi2SetupExperiment with stopTime = %g before startTime = %g", c->name, stopTime,
              startTime);
        return fmi2Error;
    }
    c->ctx.start_time = c->ctx.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    ENTER_IN(fmi2EnterInitializationMode, IN_ENTER_INIT)
    c->state = ST_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    ENTER_IN(fmi2ExitInitializationMode, IN_EXIT_INIT)
    c->ctx.msg[0] = 0;
    memset(c->ctx.data, 0, SC_MODEL.impl->data_size ? SC_MODEL.impl->data_size : 1);
    c->ctx.outputs_change_on_step = SC_MODEL.impl->outputs_change_on_step;
    int r = sc_check_parameters(&c->ctx) ? SC_MODEL.impl->configure(&c->ctx) : SCM_ERR_PARAMETER;
    if (r < 0) {
        c->failed = 1;
        logf_(c, fmi2Error, "%s: invalid parameter: %s; the instance will not step", c->name,
              c->ctx.msg[0] ? c->ctx.msg : "(no message)");
        for (unsigned int i = 0; i < SC_MODEL.nvars; i++)   /* no plausible-looking zeros */
            if (SC_MODEL.vars[i].causality == SC_OUTPUT) c->ctx.vals[i] = NAN;
        c->state = ST_ERROR;
        return fmi2Error;
    }
    c->configured = 1;
    c->dirty = 1;
    int i = sc_bad_input(c->ctx.vals);
    if (i >= 0) log_bad_input(c, i, fmi2Warning, " (at initialization)");
    else refresh(c, "");
    c->state = c->worst >= fmi2Error ? ST_ERROR : ST_STEP_COMPLETE;
    return (fmi2Status)c->worst;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    ENTER_IN(fmi2Terminate, IN_TERMINATE)
    c->state = ST_TERMINATED;
    return fmi2OK;
}

/* back to the state after fmi2Instantiate; the instance's FMU states stay valid (the environment frees them) */
fmi2Status fmi2Reset(fmi2Component comp) {
    Inst *c = inst(comp);
    if (!c) return fmi2Error;
    fresh_instance(c);
    c->state = ST_INSTANTIATED;
    return fmi2OK;
}

/* ---------------------------------------------------------------------------------------------- */
/* Get / set                                                                                       */
/* ---------------------------------------------------------------------------------------------- */
fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    ENTER_IN(fmi2GetReal, IN_GET)
    if (!check_vrs(c, "fmi2GetReal", vr, nvr, value, SC_REAL)) return fmi2Error;
    if (c->dirty) refresh(c, "; outputs keep their last valid values");
    const double *v = c->ctx.vals;
    for (size_t i = 0; i < nvr; i++) value[i] = v[vr[i]];
    return (fmi2Status)c->worst;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    ENTER_IN(fmi2GetInteger, IN_GET)
    if (!check_vrs(c, "fmi2GetInteger", vr, nvr, value, SC_INTEGER)) return fmi2Error;
    if (c->dirty) refresh(c, "; outputs keep their last valid values");
    for (size_t i = 0; i < nvr; i++) value[i] = (fmi2Integer)c->ctx.vals[vr[i]];
    return (fmi2Status)c->worst;
}

/* the value references to set: an output never; a parameter only before exitInitializationMode (then it is
 * ignored, the others are set, fmi2Error) */
static int settable(Inst *c, const char *fn, const fmi2ValueReference *vr, size_t n) {
    for (size_t i = 0; i < n; i++)
        if (SC_MODEL.vars[vr[i]].causality == SC_OUTPUT) {
            logf_(c, fmi2Error, "%s: %s: value reference %u (%s) is an output: it cannot be set", c->name, fn,
                  vr[i], SC_MODEL.vars[vr[i]].name);
            return 0;
        }
    return 1;
}

static void fixed_parameters(Inst *c, const fmi2ValueReference *vr, size_t n) {
    char names[1024] = "";
    size_t len = 0;
    for (size_t i = 0; i < n; i++)
        if (SC_MODEL.vars[vr[i]].causality == SC_PARAMETER) {
            int k = snprintf(names + len, sizeof names - len, "%s%s", len ? ", " : "", SC_MODEL.vars[vr[i]].name);
            if (k < 0 || (size_t)k >= sizeof names - len) break;
            len += (size_t)k;
        }
    logf_(c, fmi2Error, "%s: parameter(s) %s are fixed after initialization; the new value(s) are ignored",
          c->name, names);
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    ENTER_IN(fmi2SetReal, IN_SET)
    if (!check_vrs(c, "fmi2SetReal", vr, nvr, value, SC_REAL) || !settable(c, "fmi2SetReal", vr, nvr))
        return fmi2Error;
    int fixed = 0;
    for (size_t i = 0; i < nvr; i++) {
        if (c->configured && SC_MODEL.vars[vr[i]].causality == SC_PARAMETER) fixed = 1;
        else c->ctx.vals[vr[i]] = value[i];
    }
    if (fixed) fixed_parameters(c, vr, nvr);
    c->dirty = 1;
    return (fmi2Status)c->worst;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    ENTER_IN(fmi2SetInteger, IN_SET)
    if (!check_vrs(c, "fmi2SetInteger", vr, nvr, value, SC_INTEGER) || !settable(c, "fmi2SetInteger", vr, nvr))
        return fmi2Error;
    int fixed = 0;
    for (size_t i = 0; i < nvr; i++) {
        if (c->configured && SC_MODEL.vars[vr[i]].causality == SC_PARAMETER) fixed = 1;
        else c->ctx.vals[vr[i]] = (double)value[i];
    }
    if (fixed) fixed_parameters(c, vr, nvr);
    c->dirty = 1;
    return (fmi2Status)c->worst;
}

/* no Boolean or String variables: any value reference is an error */
fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    ENTER_IN(fmi2GetBoolean, IN_GET)
    return check_vrs(c, "fmi2GetBoolean", vr, nvr, value, 'B') ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    ENTER_IN(fmi2SetBoolean, IN_SET)
    return check_vrs(c, "fmi2SetBoolean", vr, nvr, value, 'B') ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    ENTER_IN(fmi2GetString, IN_GET)
    return check_vrs(c, "fmi2GetString", vr, nvr, value, 'S') ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    ENTER_IN(fmi2SetString, IN_SET)
    return check_vrs(c, "fmi2SetString", vr, nvr, value, 'S') ? fmi2OK : fmi2Error;
}

/* ---------------------------------------------------------------------------------------------- */
/* Co-simulation                                                                                   */
/* ---------------------------------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    ENTER_IN(fmi2DoStep, IN_DO_STEP)
    if (!isfinite(t)) {
        logf_(c, fmi2Error, "%s: fmi2DoStep with currentCommunicationPoint = %g: it must be a finite number",
              c->name, t);
        return fmi2Error;
    }
    if (!(h > 0.0) || !isfinite(h)) {
        logf_(c, fmi2Error, "%s: fmi2DoStep with communicationStepSize = %g: it must be a finite number > 0",
              c->name, h);
        return fmi2Error;
    }
    if (c->failed || !c->configured) {
        logf_(c, fmi2Error, "%s: doStep refused: the instance failed or is not initialized (see the earlier error)",
              c->name);
        return fmi2Error;
    }
    double now = c->ctx.time;
    if (fabs(t - now) > 1e-6 * h + 1e-9 * fabs(t)) {
        logf_(c, fmi2Error, "%s: doStep at currentCommunicationPoint = %.17g, but the instance is at t = %.17g "
              "(steps must follow each other; use setFMUstate to go back)", c->name, t, now);
        return fmi2Error;
    }
    int changes = c->ctx.outputs_change_on_step;
    if (c->dirty) {
        if (changes) {
            int i = sc_bad_input(c->ctx.vals);
            if (i >= 0) {
                log_bad_input(c, i, fmi2Error, "");
                return fmi2Error;
            }
        } else if (!refresh(c, "")) {
            return fmi2Error;
        }
    }
    c->ctx.msg[0] = 0;
    int r = SC_MODEL.impl->advance(&c->ctx, t, h);
    if (r < 0) {
        if (r != SCM_ERR_INPUT) c->failed = 1;
        model_error(c, r, "doStep");
        return fmi2Error;
    }
    c->ctx.time = sc_grid_time(c->ctx.start_time, t, h);
    if (changes) c->dirty = r != SCM_OUTPUTS_WRITTEN;
    return (fmi2Status)c->worst;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    Inst *c = inst(comp);
    if (!c) return fmi2Error;
    logf_(c, fmi2Error, "%s: fmi2CancelStep: doStep always completes (no asynchronous steps)", c->name);
    return fmi2Error;
}

static fmi2Status no_status(fmi2Component comp, const char *fn) {
    Inst *c = inst(comp);
    if (!c) return fmi2Error;
    logf_(c, fmi2Discard, "%s: %s: no asynchronous steps, so no status to report", c->name, fn);
    return fmi2Discard;
}
fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    (void)value;
    return no_status(comp, "fmi2GetStatus");
}
fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    (void)s;
    (void)value;
    return no_status(comp, "fmi2GetRealStatus");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s;
    (void)value;
    return no_status(comp, "fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s;
    (void)value;
    return no_status(comp, "fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    (void)s;
    (void)value;
    return no_status(comp, "fmi2GetStringStatus");
}

static fmi2Status unsupported(fmi2Component comp, const char *fn, const char *why) {
    Inst *c = inst(comp);
    if (!c) return fmi2Error;
    logf_(c, fmi2Error, "%s: %s is not supported: %s", c->name, fn, why);
    return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(comp, "fmi2SetRealInputDerivatives", "canInterpolateInputs is false");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(comp, "fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder is 0");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return unsupported(comp, "fmi2GetDirectionalDerivative", "providesDirectionalDerivative is false");
}

/* ---------------------------------------------------------------------------------------------- */
/* FMU state                                                                                       */
/* ---------------------------------------------------------------------------------------------- */
static sc_state_flags flags_of(const Inst *c) {
    sc_state_flags f = {c->state, 0, c->dirty, c->configured, c->failed, c->ctx.outputs_change_on_step,
                        c->ctx.time, c->ctx.start_time};
    return f;
}

#define ALL_STATES (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    ENTER_IN(fmi2GetFMUstate, IN_ANY)
    if (!FMUstate) {
        logf_(c, fmi2Error, "%s: fmi2GetFMUstate with a NULL FMUstate pointer", c->name);
        return fmi2Error;
    }
    sc_state_flags f = flags_of(c);
    int r = sc_store_get(&c->states, FMUstate, &c->ctx, &f, STATE_FORMAT);
    if (r == SC_STORE_OK) return fmi2OK;
    logf_(c, fmi2Error, "%s: fmi2GetFMUstate: %s", c->name,
          r == SC_STORE_UNKNOWN ? "*FMUstate is neither NULL nor a state of this instance" : "out of memory");
    return fmi2Error;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    ENTER_IN(fmi2SetFMUstate, IN_ANY)
    sc_state_flags f;
    char why[SC_MSG_SIZE + 64];
    int r = sc_store_set(&c->states, FMUstate, &c->ctx, &f, why, sizeof why);
    if (r != SC_STORE_OK) {
        if (r == SC_STORE_UNKNOWN)
            logf_(c, fmi2Error, "%s: fmi2SetFMUstate: not a state of this instance (from fmi2GetFMUstate or "
                  "fmi2DeSerializeFMUstate, and not yet freed)", c->name);
        else logf_(c, fmi2Error, "%s: fmi2SetFMUstate: %s", c->name, why);
        return fmi2Error;
    }
    c->dirty = f.dirty;
    c->configured = f.configured;
    c->failed = f.failed;
    c->state = f.fmi_state;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    Inst *c = inst(comp);
    if (!c) return fmi2Error;
    if (sc_store_free(&c->states, FMUstate) == SC_STORE_OK) return fmi2OK;
    logf_(c, fmi2Error, "%s: fmi2FreeFMUstate: not a state of this instance", c->name);
    return fmi2Error;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    ENTER_IN(fmi2SerializedFMUstateSize, IN_ANY)
    if (!sc_store_find(&c->states, FMUstate) || !size) {
        logf_(c, fmi2Error, "%s: fmi2SerializedFMUstateSize: %s", c->name,
              size ? "not a state of this instance" : "NULL size pointer");
        return fmi2Error;
    }
    *size = sc_state_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    ENTER_IN(fmi2SerializeFMUstate, IN_ANY)
    char why[160];
    int r = sc_store_serialize(&c->states, FMUstate, (unsigned char *)serializedState, size, why, sizeof why);
    if (r == SC_STORE_OK) return fmi2OK;
    if (r == SC_STORE_UNKNOWN) logf_(c, fmi2Error, "%s: fmi2SerializeFMUstate: not a state of this instance", c->name);
    else logf_(c, fmi2Error, "%s: fmi2SerializeFMUstate: %s%s", c->name, why,
               serializedState ? " (fmi2SerializedFMUstateSize)" : "");
    return fmi2Error;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    ENTER_IN(fmi2DeSerializeFMUstate, IN_ANY)
    if (!FMUstate || (!serializedState && size)) {
        logf_(c, fmi2Error, "%s: fmi2DeSerializeFMUstate with a NULL %s", c->name, FMUstate ? "buffer" : "FMUstate");
        return fmi2Error;
    }
    char why[256];
    int r = sc_store_deserialize(&c->states, FMUstate, (const unsigned char *)serializedState, size, STATE_FORMAT,
                                 ALL_STATES, 32, why, sizeof why);
    if (r == SC_STORE_OK) return fmi2OK;
    logf_(c, fmi2Error, "%s: fmi2DeSerializeFMUstate: %s", c->name,
          r == SC_STORE_UNKNOWN ? "*FMUstate is neither NULL nor a state of this instance"
                                : r == SC_STORE_NO_MEMORY ? "out of memory" : why);
    return fmi2Error;
}
