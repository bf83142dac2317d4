/*
 * The FMI 3.0 co-simulation entry points of the layer for Python slaves: the same pythonfmu slave object the
 * FMI 2.0 entry points drive (fmi2c_entry.c), seen through an FMI 3 view of its variables.
 *
 * - The slave stays FMI-2 shaped: scalar variables on value references. resources/subcontact_fmi3.txt (written
 *   by the build from the same mapping as the standalone FMI 3 FMUs, build_fmi3.fmi3_table) lists the FMI 3
 *   variables: an array `base` of n elements is the slave's n contiguous scalars base.<elem> and has the value
 *   reference of its first element; a scalar keeps its value reference; beyond them come the independent
 *   variable time and the input clocks. fmi3Get/Set* expand the arrays into the slave's value references and
 *   call the slave (the compiled glue's C interface for Float64 when it has one, else its Python methods).
 * - Types: Float64 (Real), Int32 (Integer), Boolean, String. nValues must be the sum of the variables' sizes;
 *   unknown value references, wrong types, NaN/inf Float64 values, outputs, fixed parameters after
 *   initialization and clocked inputs outside their clock's activation are refused (fmi3Error, one log line
 *   naming the variable, nothing set).
 * - State machine (FMI 3.0 co-simulation with event mode) as the standalone FMI 3 layer (native/fmi3.c):
 *   Instantiated, ConfigurationMode, InitializationMode, EventMode, StepMode, Terminated, Error; a call not
 *   allowed in the current state is fmi3Error with one log line. Status semantics: a call's status is the worst
 *   of what the slave returned and logged; a Python exception is logged and becomes fmi3Error; a refused step
 *   (the slave's do_step returned False) is fmi3Error.
 * - Clocks: a sampled controller (one `clock` line) has the time-based periodic input clock of the standalone
 *   controllers, its interval the slave's fixed parameter named there (expected_step). At an activation,
 *   fmi3UpdateDiscreteStates runs the slave's do_step(t_k, interval): the sample for the inputs set at t_k
 *   (a sampled slave computes it, then commits it); fmi3DoStep then only advances the time. Unclocked slaves
 *   step in fmi3DoStep as in FMI 2.0.
 * - FMU state: the slave's state object with the instance's FMI state, time and active clocks; serialized as
 *   a fixed header (magic, format, FMI state, clocks, time, start time) followed by the slave's bytes.
 * - Logging: errors always while logging is on; other messages by category (logStatusOK ... logStatusFatal,
 *   logEvents for event mode, clock activations and samples, logAll); with logging off, nothing.
 *
 * Part of subcontact's FMI co-simulation layer for Python slaves (design and internal interface: fmi2c.h).
 */
#include "fmi2c.h"

#include "fmi3Functions.h"

#define STATE3_MAGIC 0x53435033u     /* "SCP3" */
#define STATE3_FORMAT 1u
#define MAX_CLOCKS 32

enum {
    S3_INSTANTIATED = 1u << 0,
    S3_CONFIG = 1u << 1,
    S3_INIT = 1u << 2,
    S3_EVENT = 1u << 3,
    S3_STEP = 1u << 4,
    S3_TERMINATED = 1u << 5,
    S3_ERROR = 1u << 6,
};
#define N_STATES3 7
static const char *const STATE3_NAME[N_STATES3] = {"Instantiated", "ConfigurationMode", "InitializationMode",
                                                   "EventMode", "StepMode", "Terminated", "Error"};
#define S3_ALL (S3_INSTANTIATED | S3_CONFIG | S3_INIT | S3_EVENT | S3_STEP | S3_TERMINATED | S3_ERROR)
#define IN_GET3 (S3_CONFIG | S3_INIT | S3_EVENT | S3_STEP | S3_TERMINATED | S3_ERROR)
#define IN_SET3 (S3_INSTANTIATED | S3_CONFIG | S3_INIT | S3_EVENT | S3_STEP)
#define IN_STATE_API3 (S3_INSTANTIATED | S3_INIT | S3_EVENT | S3_STEP | S3_TERMINATED | S3_ERROR)
#define CAT_EVENTS_BIT (1u << 5)

/* ---------------------------------------------------------------------------------------------- */
/* The FMI 3 view of the slave's variables                                                         */
/* ---------------------------------------------------------------------------------------------- */
typedef struct {
    unsigned int vr;                /* FMI 3 value reference */
    char kind;                      /* 'R' Float64, 'I' Int32, 'B' Boolean, 'S' String, 'T' time, 'C' clock */
    char causality;                 /* 'i' input, 'o' output, 'p' parameter, '-' (time, clocks) */
    char variability;               /* 'f' fixed, 't' tunable, 'c' continuous, 'd' discrete, '-' */
    unsigned int first, n;          /* the slave's value references first .. first + n - 1 */
    int clock;                      /* index of the clock it is clocked by, or -1 */
    char name[240];
} Var3;

typedef struct {
    unsigned int vr;                /* the clock's value reference */
    unsigned int interval_vr;       /* the slave's (fixed, Real) parameter whose value is the interval, s */
    double shift;
} Clock3;

struct View3 {
    unsigned int nvars, nvr, nclocks, total;   /* total: the slave elements of all variables */
    Var3 *vars;
    int *by_vr;                     /* FMI 3 value reference -> index in vars, or -1 */
    Clock3 clocks[MAX_CLOCKS];
    /* the instance's clock intervals, read from the slave's (fixed) parameters once they are fixed: at
     * fmi3ExitInitializationMode and at fmi3SetFMUState of a state after it; 0: not read */
    int intervals_known;
    double interval[MAX_CLOCKS];
};

/* resources/subcontact_fmi3.txt: "var <vr> <kind> <causality> <variability> <first> <n> <clock> <name>" and
 * "clock <vr> <interval value reference> <shift>" lines; NULL and *why when it is missing or not readable */
static struct View3 *read_view(const char *resources, const char **why) {
    char path[4608];
    snprintf(path, sizeof path, "%s/subcontact_fmi3.txt", resources);
    FILE *f = fopen(path, "r");
    if (!f) {
        *why = "no resources/subcontact_fmi3.txt (this is not an FMI 3.0 build of a Python FMU)";
        return NULL;
    }
    unsigned int nvars = 0;
    char line[1024];
    while (fgets(line, sizeof line, f))
        nvars += strncmp(line, "var ", 4) == 0;
    struct View3 *v = calloc(1, sizeof(struct View3) + (nvars ? nvars : 1) * sizeof(Var3));
    if (!v) {
        fclose(f);
        *why = "out of memory";
        return NULL;
    }
    v->vars = (Var3 *)(v + 1);
    rewind(f);
    unsigned int maxvr = 0;
    int ok = 1;
    while (ok && fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = 0;
        if (!strncmp(line, "var ", 4)) {
            Var3 *x = &v->vars[v->nvars];
            int used = 0;
            ok = sscanf(line + 4, "%u %c %c %c %u %u %d %n", &x->vr, &x->kind, &x->causality, &x->variability,
                        &x->first, &x->n, &x->clock, &used) == 7 && used > 0;
            if (ok) {
                snprintf(x->name, sizeof x->name, "%s", line + 4 + used);
                if (x->vr > maxvr) maxvr = x->vr;
                if (x->kind != 'T' && x->kind != 'C' && x->kind != 'U') v->total += x->n;
                v->nvars++;
            }
        } else if (!strncmp(line, "clock ", 6)) {
            ok = v->nclocks < MAX_CLOCKS;
            if (ok) {
                Clock3 *k = &v->clocks[v->nclocks++];
                ok = sscanf(line + 6, "%u %u %lf", &k->vr, &k->interval_vr, &k->shift) == 3;
            }
        }
    }
    fclose(f);
    if (ok) {
        v->nvr = maxvr + 1;
        v->by_vr = malloc(v->nvr * sizeof(int));
        ok = v->by_vr != NULL;
        for (unsigned int i = 0; ok && i < v->nvr; i++) v->by_vr[i] = -1;
        for (unsigned int k = 0; ok && k < v->nvars; k++) {
            ok = v->by_vr[v->vars[k].vr] < 0;
            v->by_vr[v->vars[k].vr] = (int)k;
        }
    }
    if (!ok) {
        free(v->by_vr);
        free(v);
        *why = "resources/subcontact_fmi3.txt is damaged (a line that is not a variable or a clock, or a value "
               "reference given twice)";
        return NULL;
    }
    return v;
}

/* the view's own allocations (free_inst frees the view itself) */
static void free_view(struct View3 *v) {
    if (v) free(v->by_vr);
}

/* the view against the slave's variables: every element a variable of the slave of the view's type */
static const char *view_problem(const Inst *c) {
    const struct View3 *v = c->view3;
    for (unsigned int k = 0; k < v->nvars; k++) {
        const Var3 *x = &v->vars[k];
        if (x->kind == 'T' || x->kind == 'C' || x->kind == 'U') continue;
        for (unsigned int j = 0; j < x->n; j++)
            if (x->first + j >= c->nvars || c->kinds[x->first + j] != x->kind) return x->name;
    }
    for (unsigned int k = 0; k < v->nclocks; k++)
        if (v->clocks[k].interval_vr >= c->nvars || c->kinds[v->clocks[k].interval_vr] != 'R') return "(clock interval)";
    return NULL;
}

static const Var3 *var3(const Inst *c, unsigned int vr) {
    if (vr >= c->view3->nvr) return NULL;
    int k = c->view3->by_vr[vr];
    return k < 0 ? NULL : &c->view3->vars[k];
}

static int clocked(const Inst *c) { return c->view3->nclocks > 0; }

/* the name of the FMI 3 variable holding the slave's value reference vr2 (a clock's interval parameter) */
static const char *name_of_slave_vr(const Inst *c, unsigned int vr2) {
    for (unsigned int k = 0; k < c->view3->nvars; k++) {
        const Var3 *x = &c->view3->vars[k];
        if (x->kind != 'T' && x->kind != 'C' && x->kind != 'U' && x->first <= vr2 && vr2 < x->first + x->n)
            return x->name;
    }
    return "?";
}

static int clock_index(const Inst *c, unsigned int vr) {
    for (unsigned int k = 0; k < c->view3->nclocks; k++)
        if (c->view3->clocks[k].vr == vr) return (int)k;
    return -1;
}

/* ---------------------------------------------------------------------------------------------- */
/* Instances, states, logging                                                                      */
/* ---------------------------------------------------------------------------------------------- */
static Inst *inst3(fmi3Instance instance) {
    Inst *c = (Inst *)instance;
    if (!c || c->magic != MAGIC || !c->fmi3) return NULL;
    return c;
}

static const char *state3_name(unsigned int st) {
    for (int i = 0; i < N_STATES3; i++)
        if (st == 1u << i) return STATE3_NAME[i];
    return "unknown";
}

__attribute__((noinline, cold)) static fmi3Status wrong_state3(Inst *c, const char *fn, unsigned int allowed) {
    char where[256] = "";
    for (int i = 0; i < N_STATES3; i++)
        if (allowed & (1u << i)) {
            if (where[0]) strcat(where, ", ");
            strcat(where, STATE3_NAME[i]);
        }
    const char *hint = "";
    if (c->state == S3_TERMINATED) hint = " (after fmi3Terminate: fmi3Reset, then initialize again, or free it)";
    else if (c->state == S3_ERROR) hint = " (an earlier call failed: fmi3Reset or free the instance)";
    else if ((allowed & S3_EVENT) && !(allowed & S3_STEP) && c->state == S3_STEP)
        hint = c->event_mode_used ? " (call fmi3EnterEventMode first)"
                                  : " (the instance was made with eventModeUsed = false: no event mode)";
    logf_(c, fmi3Error, "%s: %s is not allowed in %s; FMI 3.0 allows it in: %s%s", c->name, fn, state3_name(c->state),
          where[0] ? where : "(no state of this FMU)", hint);
    return fmi3Error;
}

/* a live FMI 3 instance whose slave exists, in a live interpreter, in one of the states `allowed` */
#define ENTER3(fn, allowed)                                                                            \
    Inst *c = inst3(instance);                                                                         \
    if (!c) return fmi3Error;                                                                          \
    if (__builtin_expect(!(c->state & (allowed)), 0)) return wrong_state3(c, #fn, (allowed));          \
    if (!python_alive()) return fmi3Error;                                                             \
    if (!c->slave) {                                                                                   \
        logf_(c, fmi3Error, "%s: %s: the instance has no slave (a failed fmi3Reset): free it", c->name, #fn); \
        return fmi3Error;                                                                              \
    }

static void log_event(Inst *c, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void log_event(Inst *c, const char *fmt, ...) {
    if (!c->logging_on || !c->logger3 || !(c->all_categories || (c->categories & CAT_EVENTS_BIT))) return;
    char line[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(line, sizeof line, fmt, ap);
    va_end(ap);
    ((fmi3LogMessageCallback)c->logger3)(c->env, fmi3OK, "logEvents", line);
}

static void early_log(fmi3LogMessageCallback logger, fmi3InstanceEnvironment env, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
static void early_log(fmi3LogMessageCallback logger, fmi3InstanceEnvironment env, const char *fmt, ...) {
    if (!logger) return;
    char line[9216];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(line, sizeof line, fmt, ap);
    va_end(ap);
    logger(env, fmi3Error, "logStatusError", line);
}

/* FMI 3 status of a slave call: fmi2Discard (the slave refused: do_step returned False) becomes fmi3Error */
static fmi3Status status3(Inst *c, const char *what, int st) {
    if (st == fmi2Discard) {
        logf_(c, fmi3Error, "%s: %s: the slave refused (returned False)", c->name, what);
        st = fmi3Error;
    }
    return (fmi3Status)(st < 0 ? fmi3Error : st > fmi3Fatal ? fmi3Fatal : st);
}

/* t + h, snapped to t0 + n h when it is that up to rounding (as the glue's _grid_time and sc_grid_time) */
static double grid_time(double t0, double t, double h) {
    double n = floor((t + h - t0) / h + 0.5);
    double tg = t0 + n * h;
    return fabs(tg - (t + h)) <= 1e-9 * h ? tg : t + h;
}

/* ---------------------------------------------------------------------------------------------- */
/* Common functions                                                                                */
/* ---------------------------------------------------------------------------------------------- */
const char *fmi3GetVersion(void) { return fmi3Version; }

/* the resource directory: resourcePath (FMI 3.0: a path with a trailing separator; a file: URI is accepted
 * too), else this library's own resources/ */
static char *resource_dir(fmi3String resourcePath, const char **why) {
    if (!resourcePath || !*resourcePath) {
        char *own = own_resources(NULL, 0);
        if (!own) *why = "no resourcePath given, and this library's own resources directory was not found";
        return own;
    }
    if (!strncasecmp(resourcePath, "file:", 5)) return uri_to_path(resourcePath, why);
    if (resourcePath[0] != '/') {
        *why = "not an absolute path";
        return NULL;
    }
    char *p = dupstr(resourcePath);
    if (!p) {
        *why = "out of memory";
        return NULL;
    }
    size_t n = strlen(p);
    while (n > 1 && p[n - 1] == '/') p[--n] = 0;
    return p;
}

static fmi3Instance instantiate3(const char *name, const char *token, const char *resourcePath, int visible,
                                 int logging_on, int event_mode_used, fmi3InstanceEnvironment env,
                                 fmi3LogMessageCallback logger) {
    const char *why = NULL;
    char *resources = resource_dir(resourcePath, &why);
    if (!resources) {
        early_log(logger, env, "%s: resourcePath '%s' is refused: %s (FMI 3.0: the absolute path of this FMU's "
                  "resources directory)", name, resourcePath ? resourcePath : "(null)", why);
        return NULL;
    }
    Config *cfg = calloc(1, sizeof(Config));
    if (!cfg) {
        free(resources);
        return NULL;
    }
    int found = 0;
    read_config(resources, cfg, &found);
    struct View3 *view = cfg->module[0] ? read_view(resources, &why) : NULL;
    const char *refuse = NULL;
    if (!cfg->module[0]) refuse = "no slave module named in its subcontact_fmi2c.txt";
    else if (!view) refuse = why;
    if (refuse) {
        early_log(logger, env, "%s: %s: is resourcePath (%s) this FMU's resources directory?", name, refuse, resources);
    } else if (cfg->guid[0] && token && strcmp(cfg->guid, token) != 0) {
        refuse = "token";
        if (logging_on)
            early_log(logger, env, "%s: instantiationToken %s does not match this FMU's %s (modelDescription.xml of "
                      "another build?)", name, token, cfg->guid);
    } else if (view->nclocks && !event_mode_used) {
        refuse = "event mode";
        if (logging_on)
            early_log(logger, env, "%s: this FMU has input clocks (its sample instants): instantiate it with "
                      "eventModeUsed = true and activate the clocks in event mode", name);
    } else if (!ensure_python(cfg)) {
        refuse = "python";
        early_log(logger, env, "%s: cannot start Python for this FMU; tried: %s. Set SUBCONTACT_LIBPYTHON to a shared "
                  "libpython3.X.so (with numpy installed for that Python), or put such a python3 on PATH", name,
                  g_failure);
    }
    Inst *c = refuse ? NULL : calloc(1, sizeof(Inst));
    if (!c) {
        free(resources);
        free(cfg);
        free_view(view);
        free(view);
        return NULL;
    }
    c->magic = MAGIC;
    c->fmi3 = 1;
    c->state = S3_INSTANTIATED;
    c->name = dupstr(name);
    c->logger3 = (void *)logger;
    c->env = env;
    c->logging_on = logging_on ? 1 : 0;
    c->all_categories = 1;
    c->resources = resources;
    c->module = dupstr(cfg->module);
    c->cls = dupstr(cfg->cls);
    c->visible = visible ? 1 : 0;
    c->view3 = view;
    c->event_mode_used = event_mode_used ? 1 : 0;
    c->nscratch = view->total ? view->total : 1;
    c->scratch_vr = calloc(c->nscratch, sizeof(unsigned int));
    c->scratch = calloc(c->nscratch, sizeof(double));
    free(cfg);
    if (!c->scratch_vr || !c->scratch || !python_alive()) {
        free_view(view);
        free_inst(c);
        return NULL;
    }
    PyGILState_STATE g = gil();
    int ok = create_slave(c);
    if (ok && drain(c) >= fmi3Error) ok = 0;
    const char *bad = ok ? view_problem(c) : NULL;
    if (bad) {
        logf_(c, fmi3Error, "%s: resources/subcontact_fmi3.txt does not match the slave's variables (%s): the FMU's "
              "files are from different builds", c->name, bad);
        ok = 0;
    }
    if (ok)
        logf_(c, fmi3OK, "%s: subcontact FMI 3.0 layer: %s, Python slave %s.%s", c->name,
              c->c_get_real ? "getFloat64/setFloat64/doStep through the compiled glue's C interface"
                            : "every call through Python methods (pure-Python glue)", c->module, c->cls);
    if (!ok) release_python(c);
    ungil(g);
    if (!ok) {
        free_view(view);
        free_inst(c);
        return NULL;
    }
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
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    const char *name = instanceName ? instanceName : "";
    if (nRequiredIntermediateVariables) {
        if (loggingOn) early_log(logMessage, instanceEnvironment, "%s: no intermediate variables "
                                 "(providesIntermediateUpdate is false), %lu required", name,
                                 (unsigned long)nRequiredIntermediateVariables);
        return NULL;
    }
    return instantiate3(name, instantiationToken, resourcePath, visible, loggingOn, eventModeUsed, instanceEnvironment,
                        logMessage);
}



void fmi3FreeInstance(fmi3Instance instance) {
    Inst *c = inst3(instance);
    if (!c) return;
    if (python_alive()) {
        PyGILState_STATE g = gil();
        release_python(c);
        ungil(g);
    }
    free_view(c->view3);
    free_inst(c);
}

static const char *const CATEGORY3[] = {"logStatusOK", "logStatusWarning", "logStatusDiscard", "logStatusError",
                                        "logStatusFatal", "logEvents"};

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t n, const fmi3String categories[]) {
    Inst *c = inst3(instance);
    if (!c) return fmi3Error;
    if (n && !categories) {
        logf_(c, fmi3Error, "%s: fmi3SetDebugLogging with %lu categories but a NULL array", c->name, (unsigned long)n);
        return fmi3Error;
    }
    unsigned int mask = 0;
    int all = n == 0;
    for (size_t i = 0; i < n; i++) {
        const char *cat = categories[i];
        int known = cat && !strcmp(cat, "logAll");
        all |= known;
        for (unsigned int k = 0; k < 6 && cat && !known; k++)
            if (!strcmp(cat, CATEGORY3[k])) {
                mask |= 1u << k;
                known = 1;
            }
        if (!known) {
            c->logging_on = loggingOn ? 1 : 0;
            c->all_categories = all;
            c->categories = mask;
            logf_(c, fmi3Error, "%s: fmi3SetDebugLogging: unknown log category '%s' (this FMU's: logStatusOK, "
                  "logStatusWarning, logStatusDiscard, logStatusError, logStatusFatal, logEvents, logAll)", c->name,
                  cat ? cat : "(null)");
            return fmi3Error;
        }
    }
    c->logging_on = loggingOn ? 1 : 0;
    c->all_categories = all;
    c->categories = mask;
    return fmi3OK;
}

/* slave.<method>() under the GIL: the slave's status (False: false_status) */
static int call0(Inst *c, const char *method, PyObject *args, int false_status) {
    PyGILState_STATE g = gil();
    int st = status_of(call(c, method, args), false_status);
    st = finish(c, method, st);
    ungil(g);
    return st;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    ENTER3(fmi3EnterInitializationMode, S3_INSTANTIATED)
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
    PyGILState_STATE g = gil();
    PyObject *stop = stopTimeDefined ? py.PyFloat_FromDouble(stopTime) : new_none();
    PyObject *tol = toleranceDefined ? py.PyFloat_FromDouble(tolerance) : new_none();
    int st = status_of(call(c, "setup_experiment", tuple_of(3, py.PyFloat_FromDouble(startTime), stop, tol)), fmi2OK);
    st = finish(c, "setup_experiment", st);
    ungil(g);
    if (st < fmi3Error) st = worst(st, call0(c, "enter_initialization_mode", NULL, fmi3Error));
    c->time = c->start_time = startTime;
    c->state = st >= fmi3Error ? S3_ERROR : S3_INIT;
    return (fmi3Status)st;
}

/* clock k's interval: the slave's parameter (1: a finite number > 0 in *T; else a log line, 0) */
static int clock_interval(Inst *c, const char *fn, unsigned int k, double *T) {
    unsigned int vr = c->view3->clocks[k].interval_vr;
    PyGILState_STATE g = gil();
    int st;
    if (c->c_get_real) st = c->c_get_real(c->slave, &vr, 1, T);
    else st = get_values(c, "get_real", &vr, 1, T, 'R') ? fmi2OK : fmi2Error;
    st = finish(c, fn, st < 0 ? fmi2Error : st);
    ungil(g);
    if (st >= fmi3Error) return 0;
    if (!(*T > 0.0) || !isfinite(*T)) {
        const Var3 *ck = var3(c, c->view3->clocks[k].vr);
        logf_(c, fmi3Error, "%s: %s: '%s' = %g is the interval of the clock '%s': it must be a finite number > 0",
              c->name, fn, name_of_slave_vr(c, vr), *T, ck ? ck->name : "?");
        return 0;
    }
    return 1;
}

/* every clock's interval into the view's cache (the parameters are fixed from now on); 0 and a log line if
 * one is not a finite number > 0 */
static int read_intervals(Inst *c, const char *fn) {
    c->view3->intervals_known = 0;
    for (unsigned int k = 0; k < c->view3->nclocks; k++)
        if (!clock_interval(c, fn, k, &c->view3->interval[k])) return 0;
    c->view3->intervals_known = 1;
    return 1;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    ENTER3(fmi3ExitInitializationMode, S3_INIT)
    int st = call0(c, "exit_initialization_mode", NULL, fmi3Error);
    if (st < fmi3Error && !read_intervals(c, "fmi3ExitInitializationMode")) st = fmi3Error;
    c->active = 0;
    c->state = st >= fmi3Error ? S3_ERROR : c->event_mode_used ? S3_EVENT : S3_STEP;
    return (fmi3Status)st;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    ENTER3(fmi3EnterEventMode, S3_STEP)
    if (!c->event_mode_used) {
        logf_(c, fmi3Error, "%s: fmi3EnterEventMode: the instance was made with eventModeUsed = false, so it has "
              "no event mode (instantiate with eventModeUsed = true to use it)", c->name);
        return fmi3Error;
    }
    c->state = S3_EVENT;
    c->active = 0;
    log_event(c, "%s: event mode at t = %.17g", c->name, c->time);
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    ENTER3(fmi3EnterStepMode, S3_EVENT)
    c->state = S3_STEP;
    c->active = 0;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    ENTER3(fmi3Terminate, S3_EVENT | S3_STEP)
    int st = call0(c, "terminate", NULL, fmi3Error);
    c->state = st >= fmi3Error ? S3_ERROR : S3_TERMINATED;
    return (fmi3Status)st;
}

/* Reset: back to the state after instantiation, in place when the slave can (fmi2c_reset, as fmi2Reset),
 * else with a new slave object; the instance's FMU states stay valid (the importer frees them) */
fmi3Status fmi3Reset(fmi3Instance instance) {
    ENTER3(fmi3Reset, S3_ALL)
    PyGILState_STATE g = gil();
    int st = finish(c, "reset", fmi2OK);
    PyObject *r = call(c, "fmi2c_reset", NULL);
    int in_place = r && r != g_none && py.PyObject_IsTrue(r) > 0;
    if (r) py.Py_DecRef(r);
    py.PyErr_Clear();
    if (in_place) {
        st = worst(st, drain(c));
    } else {
        release_slave(c);
        if (!create_slave(c)) st = fmi2Error;
        else st = worst(st, drain(c));
    }
    ungil(g);
    c->state = c->slave ? S3_INSTANTIATED : S3_ERROR;
    c->view3->intervals_known = 0;
    c->time = c->start_time = 0.0;
    c->active = c->interval_told = 0;
    if (st >= fmi3Error) logf_(c, fmi3Error, "%s: fmi3Reset failed: the instance can only be freed", c->name);
    return (fmi3Status)st;
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    ENTER3(fmi3EnterConfigurationMode, S3_INSTANTIATED)
    int any = 0;
    for (unsigned int k = 0; k < c->view3->nvars; k++) any |= c->view3->vars[k].kind == 'U';
    if (!any) {
        logf_(c, fmi3Error, "%s: fmi3EnterConfigurationMode: this FMU has no structural parameters", c->name);
        return fmi3Error;
    }
    c->state = S3_CONFIG;
    return fmi3OK;
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    ENTER3(fmi3ExitConfigurationMode, S3_CONFIG)
    c->state = S3_INSTANTIATED;
    return fmi3OK;
}

/* ---------------------------------------------------------------------------------------------- */
/* Get / set                                                                                       */
/* ---------------------------------------------------------------------------------------------- */
static const char *kind_name3(char k) {
    switch (k) {
    case 'R': return "Float64";
    case 'I': return "Int32";
    case 'B': return "Boolean";
    case 'S': return "String";
    case 'T': return "Float64 (time)";
    case 'C': return "Clock";
    case 'U': return "UInt64";
    case 'b': return "Binary";
    default: return "other";
    }
}

static size_t size3(const Var3 *v) { return v->kind == 'T' || v->kind == 'C' || v->kind == 'U' ? 1 : v->n; }

/* every value reference names a variable of this kind and nValues is the sum of their sizes; else log, 0 */
static int check_vrs3(Inst *c, const char *fn, const fmi3ValueReference *vr, size_t n, const void *values,
                      size_t n_values, char kind) {
    if (n == 0) {
        if (n_values) {
            logf_(c, fmi3Error, "%s: %s with no value references but nValues = %lu", c->name, fn, (unsigned long)n_values);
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
        const Var3 *v = var3(c, vr[i]);
        if (!v) {
            logf_(c, fmi3Error, "%s: %s: value reference %u is not a variable of this FMU", c->name, fn, vr[i]);
            return 0;
        }
        char k = v->kind == 'T' ? 'R' : v->kind;
        if (k != kind) {
            logf_(c, fmi3Error, "%s: %s: value reference %u (%s) is a %s variable, not %s", c->name, fn, vr[i], v->name,
                  kind_name3(v->kind), kind_name3(kind));
            return 0;
        }
        total += size3(v);
    }
    if (total != n_values) {
        logf_(c, fmi3Error, "%s: %s: nValues = %lu, but the %lu variable(s) have %lu value(s) in all (first: '%s', %lu)",
              c->name, fn, (unsigned long)n_values, (unsigned long)n, (unsigned long)total, var3(c, vr[0])->name,
              (unsigned long)size3(var3(c, vr[0])));
        return 0;
    }
    return 1;
}

/* the scratch values hold doubles, ints or string pointers */
_Static_assert(sizeof(const char *) <= sizeof(double) && sizeof(int) <= sizeof(double), "scratch value size");

/* room for n values in the scratch arrays (a call may name a variable more than once); 0 and a log line when
 * out of memory */
static int scratch_for(Inst *c, const char *fn, size_t n) {
    if (n <= c->nscratch) return 1;
    unsigned int *vr = realloc(c->scratch_vr, n * sizeof(unsigned int));
    if (vr) c->scratch_vr = vr;
    double *x = vr ? realloc(c->scratch, n * sizeof(double)) : NULL;
    if (x) c->scratch = x;
    if (!vr || !x) {
        logf_(c, fmi3Error, "%s: %s: out of memory for %lu values", c->name, fn, (unsigned long)n);
        return 0;
    }
    c->nscratch = n;
    return 1;
}

/* the slave's value references of the variables (time left out) into scratch_vr; their number */
static size_t expand(Inst *c, const fmi3ValueReference vr[], size_t nvr) {
    size_t o = 0;
    for (size_t i = 0; i < nvr; i++) {
        const Var3 *v = var3(c, vr[i]);
        if (v->kind == 'T' || v->kind == 'U') continue;
        for (unsigned int j = 0; j < v->n && o < c->nscratch; j++) c->scratch_vr[o++] = v->first + j;
    }
    return o;
}

static const char *const GETTER[] = {"get_real", "get_integer", "get_boolean", "get_string"};
static const char *const SETTER[] = {"set_real", "set_integer", "set_boolean", "set_string"};
static int kind_index(char kind) { return kind == 'R' ? 0 : kind == 'I' ? 1 : kind == 'B' ? 2 : 3; }

static fmi3Status get3(Inst *c, const char *fn, const fmi3ValueReference vr[], size_t nvr, void *values,
                       size_t nValues, char kind) {
    if (!check_vrs3(c, fn, vr, nvr, values, nValues, kind)) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    if (!scratch_for(c, fn, nValues)) return fmi3Error;
    size_t n = expand(c, vr, nvr);
    int st = fmi2OK;
    if (n) {
        PyGILState_STATE g = gil();
        if (kind == 'R' && c->c_get_real) st = c->c_get_real(c->slave, c->scratch_vr, n, c->scratch);
        else st = get_values(c, GETTER[kind_index(kind)], c->scratch_vr, n, c->scratch, kind) ? fmi2OK : fmi2Error;
        st = finish(c, fn, st < 0 ? fmi2Error : st);
        ungil(g);
        if (st >= fmi3Error) return (fmi3Status)st;
    }
    size_t o = 0, s = 0;
    for (size_t i = 0; i < nvr; i++) {
        const Var3 *v = var3(c, vr[i]);
        if (v->kind == 'T') {
            ((fmi3Float64 *)values)[o++] = c->time;
            continue;
        }
        for (unsigned int j = 0; j < v->n; j++, o++, s++) {
            if (kind == 'R') ((fmi3Float64 *)values)[o] = c->scratch[s];
            else if (kind == 'I') ((fmi3Int32 *)values)[o] = ((const int *)c->scratch)[s];
            else if (kind == 'B') ((fmi3Boolean *)values)[o] = ((const int *)c->scratch)[s] != 0;
            else ((fmi3String *)values)[o] = ((const char *const *)c->scratch)[s];
        }
    }
    return (fmi3Status)st;
}

/* whether every variable may be set now (as native/fmi3.c); else log and 0 */
static int settable3(Inst *c, const char *fn, const fmi3ValueReference vr[], size_t nvr) {
    for (size_t i = 0; i < nvr; i++) {
        const Var3 *v = var3(c, vr[i]);
        const char *why = NULL;
        int after_init = (c->state & (S3_EVENT | S3_STEP)) != 0;
        if (v->kind == 'T') why = "the independent variable: it cannot be set";
        else if (v->causality == 'o') why = "an output: it cannot be set";
        else if (c->state == S3_CONFIG) why = "not a structural parameter (configuration mode sets those only)";
        else if (v->causality == 'p' && v->variability != 't' && after_init)
            why = "a fixed parameter: it cannot change after initialization";
        else if (v->clock >= 0 && c->state == S3_STEP)
            why = "a clocked input: set it in event mode while its clock is active";
        else if (v->clock >= 0 && c->state == S3_EVENT && !(c->active & (1u << v->clock)))
            why = "a clocked input and its clock is not active (fmi3SetClock first)";
        if (why) {
            logf_(c, fmi3Error, "%s: %s: value reference %u (%s) is %s; nothing was set", c->name, fn, vr[i], v->name,
                  why);
            return 0;
        }
    }
    return 1;
}

static fmi3Status set3(Inst *c, const char *fn, const fmi3ValueReference vr[], size_t nvr, const void *values,
                       size_t nValues, char kind) {
    if (!check_vrs3(c, fn, vr, nvr, values, nValues, kind) || !settable3(c, fn, vr, nvr)) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    if (!scratch_for(c, fn, nValues)) return fmi3Error;
    size_t o = 0;
    for (size_t i = 0; i < nvr; i++) {
        const Var3 *v = var3(c, vr[i]);
        for (unsigned int j = 0; j < v->n; j++, o++) {
            if (kind == 'R') {
                double x = ((const fmi3Float64 *)values)[o];
                if (!isfinite(x)) {
                    logf_(c, fmi3Error, "%s: %s: %s[%u] = %g: values must be finite numbers; nothing was set", c->name,
                          fn, v->name, j, x);
                    return fmi3Error;
                }
                c->scratch[o] = x;
            } else if (kind == 'I') {
                ((int *)c->scratch)[o] = ((const fmi3Int32 *)values)[o];
            } else if (kind == 'B') {
                ((int *)c->scratch)[o] = ((const fmi3Boolean *)values)[o] ? 1 : 0;
            } else {
                ((const char **)c->scratch)[o] = ((const fmi3String *)values)[o];
            }
        }
    }
    size_t n = expand(c, vr, nvr);
    PyGILState_STATE g = gil();
    int st;
    if (kind == 'R' && c->c_set_real) st = c->c_set_real(c->slave, c->scratch_vr, n, c->scratch);
    else st = set_values(c, SETTER[kind_index(kind)], c->scratch_vr, n, c->scratch, kind) ? fmi2OK : fmi2Error;
    st = finish(c, fn, st < 0 ? fmi2Error : st);
    ungil(g);
    return (fmi3Status)st;
}

#define GET_SET3(Type, ctype, kind)                                                                    \
    fmi3Status fmi3Get##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, ctype values[], \
                             size_t nValues) {                                                         \
        ENTER3(fmi3Get##Type, IN_GET3)                                                                 \
        return get3(c, "fmi3Get" #Type, vr, nvr, (void *)values, nValues, kind);                       \
    }                                                                                                  \
    fmi3Status fmi3Set##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,         \
                             const ctype values[], size_t nValues) {                                   \
        ENTER3(fmi3Set##Type, IN_SET3)                                                                 \
        return set3(c, "fmi3Set" #Type, vr, nvr, (const void *)values, nValues, kind);                 \
    }
GET_SET3(Float64, fmi3Float64, 'R')
GET_SET3(Int32, fmi3Int32, 'I')
GET_SET3(Boolean, fmi3Boolean, 'B')
GET_SET3(String, fmi3String, 'S')

/* the types this FMU has no variables of: any value reference is an error naming its variable's type */
#define NO_VARIABLES3(NAME, T, KIND, ALLOWED)                                                          \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, T values[], size_t nValues) { \
        ENTER3(NAME, ALLOWED)                                                                          \
        return check_vrs3(c, #NAME, vr, nvr, values, nValues, KIND) ? fmi3OK : fmi3Error;              \
    }
NO_VARIABLES3(fmi3GetFloat32, fmi3Float32, 'f', IN_GET3)
NO_VARIABLES3(fmi3GetInt8, fmi3Int8, '8', IN_GET3)
NO_VARIABLES3(fmi3GetUInt8, fmi3UInt8, '9', IN_GET3)
NO_VARIABLES3(fmi3GetInt16, fmi3Int16, 'h', IN_GET3)
NO_VARIABLES3(fmi3GetUInt16, fmi3UInt16, 'H', IN_GET3)
NO_VARIABLES3(fmi3GetUInt32, fmi3UInt32, 'u', IN_GET3)
NO_VARIABLES3(fmi3GetInt64, fmi3Int64, 'l', IN_GET3)
NO_VARIABLES3(fmi3SetFloat32, const fmi3Float32, 'f', IN_SET3)
NO_VARIABLES3(fmi3SetInt8, const fmi3Int8, '8', IN_SET3)
NO_VARIABLES3(fmi3SetUInt8, const fmi3UInt8, '9', IN_SET3)
NO_VARIABLES3(fmi3SetInt16, const fmi3Int16, 'h', IN_SET3)
NO_VARIABLES3(fmi3SetUInt16, const fmi3UInt16, 'H', IN_SET3)
NO_VARIABLES3(fmi3SetUInt32, const fmi3UInt32, 'u', IN_SET3)
NO_VARIABLES3(fmi3SetInt64, const fmi3Int64, 'l', IN_SET3)

/* the structural parameters (the size of arrays): fixed at build, readable; configuration mode accepts only
 * the built value */
fmi3Status fmi3GetUInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 values[],
                         size_t nValues) {
    ENTER3(fmi3GetUInt64, IN_GET3 | S3_INSTANTIATED)
    if (!check_vrs3(c, "fmi3GetUInt64", vr, nvr, values, nValues, 'U')) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) values[i] = var3(c, vr[i])->n;
    return fmi3OK;
}

fmi3Status fmi3SetUInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 values[],
                         size_t nValues) {
    ENTER3(fmi3SetUInt64, S3_CONFIG)
    if (!check_vrs3(c, "fmi3SetUInt64", vr, nvr, values, nValues, 'U')) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        const Var3 *v = var3(c, vr[i]);
        if (values[i] != v->n) {
            logf_(c, fmi3Error, "%s: fmi3SetUInt64: structural parameter %s = %llu: this build has %u (its variable "
                  "table is fixed at build time; build with another size)", c->name, v->name,
                  (unsigned long long)values[i], v->n);
            return fmi3Error;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    ENTER3(fmi3GetBinary, IN_GET3)
    (void)valueSizes;
    return check_vrs3(c, "fmi3GetBinary", vr, nvr, values, nValues, 'b') ? fmi3OK : fmi3Error;
}
fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    ENTER3(fmi3SetBinary, IN_SET3)
    (void)valueSizes;
    return check_vrs3(c, "fmi3SetBinary", vr, nvr, values, nValues, 'b') ? fmi3OK : fmi3Error;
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
        if (clock_index(c, vr[i]) < 0) {
            const Var3 *v = var3(c, vr[i]);
            if (v) logf_(c, fmi3Error, "%s: %s: value reference %u (%s) is a %s variable, not a clock", c->name, fn,
                         vr[i], v->name, kind_name3(v->kind));
            else logf_(c, fmi3Error, "%s: %s: value reference %u is not a variable of this FMU%s", c->name, fn, vr[i],
                       clocked(c) ? "" : " (it has no clocks)");
            return 0;
        }
    return 1;
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    ENTER3(fmi3SetClock, S3_EVENT)
    if (!check_clock_vrs(c, "fmi3SetClock", vr, nvr, values)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        int k = clock_index(c, vr[i]);
        if (values[i]) {
            c->active |= 1u << k;
            log_event(c, "%s: clock %s active at t = %.17g", c->name, var3(c, vr[i])->name, c->time);
        } else {
            c->active &= ~(1u << k);
        }
    }
    return fmi3OK;
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    ENTER3(fmi3GetClock, S3_EVENT)
    if (!check_clock_vrs(c, "fmi3GetClock", vr, nvr, values)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) values[i] = (c->active >> clock_index(c, vr[i])) & 1u;
    return fmi3OK;
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    ENTER3(fmi3GetIntervalDecimal, S3_INIT | S3_EVENT | S3_STEP)
    if (!check_clock_vrs(c, "fmi3GetIntervalDecimal", vr, nvr, intervals) ||
        !check_clock_vrs(c, "fmi3GetIntervalDecimal", vr, nvr, qualifiers))
        return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        int k = clock_index(c, vr[i]);
        if (!clock_interval(c, "fmi3GetIntervalDecimal", (unsigned int)k, &intervals[i])) return fmi3Error;
        /* fixed clocks: the interval is new to the importer in initialization mode, unchanged after it */
        qualifiers[i] = c->state == S3_INIT ? fmi3IntervalChanged : fmi3IntervalUnchanged;
        c->interval_told |= 1u << k;
    }
    return fmi3OK;
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[]) {
    ENTER3(fmi3GetShiftDecimal, S3_INIT | S3_EVENT | S3_STEP)
    if (!check_clock_vrs(c, "fmi3GetShiftDecimal", vr, nvr, shifts)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) shifts[i] = c->view3->clocks[clock_index(c, vr[i])].shift;
    return fmi3OK;
}

static fmi3Status interval_set_by_fmu(fmi3Instance instance, const char *fn, const fmi3ValueReference vr[],
                                      size_t nvr) {
    Inst *c = inst3(instance);
    if (!c) return fmi3Error;
    if (!check_clock_vrs(c, fn, vr, nvr, vr)) return fmi3Error;
    const Var3 *k = nvr ? var3(c, vr[0]) : NULL;
    int ki = nvr ? clock_index(c, vr[0]) : -1;
    logf_(c, fmi3Error, "%s: %s: the clock %s has no intervalDecimal in the modelDescription: its interval is the "
          "parameter '%s' (set that in initialization mode, read it with fmi3GetIntervalDecimal)", c->name, fn,
          k ? k->name : "(none)", ki >= 0 ? name_of_slave_vr(c, c->view3->clocks[ki].interval_vr) : "(none)");
    return fmi3Error;
}

static fmi3Status unsupported(fmi3Instance instance, const char *fn, const char *why) {
    Inst *c = inst3(instance);
    if (!c) return fmi3Error;
    logf_(c, fmi3Error, "%s: %s is not supported: %s", c->name, fn, why);
    return fmi3Error;
}
#include "sc_fmi3_unsupported.h"  /* the unsupported functions, on unsupported() */

/* the slave's do_step(t, h): its status as an FMI 3 status */
static fmi3Status slave_step(Inst *c, const char *fn, double t, double h) {
    PyGILState_STATE g = gil();
    int st;
    if (c->c_do_step) st = c->c_do_step(c->slave, t, h);
    else st = status_of(call(c, "do_step", tuple_of(2, py.PyFloat_FromDouble(t), py.PyFloat_FromDouble(h))),
                        fmi2Discard);
    st = finish(c, fn, st < 0 ? fmi2Error : st);
    ungil(g);
    return status3(c, fn, st);
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    ENTER3(fmi3UpdateDiscreteStates, S3_EVENT)
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = fmi3False;   /* input clocks: the importer activates them */
    if (nextEventTime) *nextEventTime = 0.0;
    if (!clocked(c) || !c->active) return fmi3OK;
    /* an activation: the sample for the inputs set now, committed over the clock's interval */
    double T = c->view3->interval[0];
    if (!c->view3->intervals_known && !clock_interval(c, "fmi3UpdateDiscreteStates", 0, &T)) return fmi3Error;
    fmi3Status st = slave_step(c, "fmi3UpdateDiscreteStates", c->time, T);
    if (st < fmi3Error) log_event(c, "%s: sample at t = %.17g", c->name, c->time);
    c->active = 0;
    return st;
}

/* ---------------------------------------------------------------------------------------------- */
/* Co-simulation                                                                                   */
/* ---------------------------------------------------------------------------------------------- */
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    ENTER3(fmi3DoStep, S3_STEP)
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = c->time;
    if (!isfinite(t)) {
        logf_(c, fmi3Error, "%s: fmi3DoStep with currentCommunicationPoint = %g: it must be a finite number", c->name, t);
        return fmi3Error;
    }
    if (!(h > 0.0) || !isfinite(h)) {
        logf_(c, fmi3Error, "%s: fmi3DoStep with communicationStepSize = %g: it must be a finite number > 0", c->name, h);
        return fmi3Error;
    }
    double now = c->time;
    if (fabs(t - now) > 1e-6 * h + 1e-9 * fabs(t)) {
        logf_(c, fmi3Error, "%s: fmi3DoStep at currentCommunicationPoint = %.17g, but the instance is at t = %.17g "
              "(steps must follow each other; use fmi3SetFMUState to go back)", c->name, t, now);
        return fmi3Error;
    }
    fmi3Status st = fmi3OK;
    /* a clocked slave: its outputs change only at its clock's activations; the step only moves the time */
    if (!clocked(c)) st = slave_step(c, "fmi3DoStep", t, h);
    if (st >= fmi3Error) return st;
    c->time = grid_time(c->start_time, t, h);
    if (lastSuccessfulTime) *lastSuccessfulTime = c->time;
    return st;
}



/* ---------------------------------------------------------------------------------------------- */
/* FMU state: the slave's state object (the store of fmi2c_slave.c) with the FMI 3 instance's part  */
/* ---------------------------------------------------------------------------------------------- */
typedef struct {
    uint32_t magic, format, fmi_state, active;
    double time, start_time;
} Header3;

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    ENTER3(fmi3GetFMUState, IN_STATE_API3)
    if (!FMUState) {
        logf_(c, fmi3Error, "%s: fmi3GetFMUState with a NULL FMUState pointer", c->name);
        return fmi3Error;
    }
    State *s = NULL;
    if (*FMUState && !(s = find_state(c, *FMUState))) {
        logf_(c, fmi3Error, "%s: fmi3GetFMUState: *FMUState is neither NULL nor a state of this instance", c->name);
        return fmi3Error;
    }
    PyGILState_STATE g = gil();
    int st = fmi2OK;
    PyObject *obj = call(c, "_get_fmu_state", NULL);
    if (obj && (s || (s = new_state(c)))) {
        if (s->obj) py.Py_DecRef(s->obj);
        if (s->bytes) py.Py_DecRef(s->bytes);
        s->obj = obj;
        s->bytes = NULL;
        s->fmi_state = c->state;
        s->time = c->time;
        s->start_time = c->start_time;
        s->active = c->active;
        *FMUState = s;
    } else {
        if (obj) py.Py_DecRef(obj);
        st = fmi2Error;
    }
    st = finish(c, "fmi3GetFMUState", st);
    ungil(g);
    return (fmi3Status)st;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    ENTER3(fmi3SetFMUState, IN_STATE_API3)
    State *s = find_state(c, FMUState);
    if (!s || !s->obj) {
        logf_(c, fmi3Error, "%s: fmi3SetFMUState: not a state of this instance (from fmi3GetFMUState or "
              "fmi3DeserializeFMUState, and not yet freed)", c->name);
        return fmi3Error;
    }
    PyGILState_STATE g = gil();
    py.Py_IncRef(s->obj);
    int st = status_of(call(c, "_set_fmu_state", tuple_of(1, s->obj)), fmi2OK);
    st = finish(c, "fmi3SetFMUState", st);
    ungil(g);
    if (st <= fmi3Warning) {   /* the instance is again what it was when the state was taken */
        c->state = s->fmi_state;
        c->time = s->time;
        c->start_time = s->start_time;
        c->active = s->active;
        c->view3->intervals_known = 0;   /* the state's parameters: read again when they are fixed */
        if ((c->state & (S3_EVENT | S3_STEP)) && clocked(c) && !read_intervals(c, "fmi3SetFMUState")) st = fmi3Error;
    }
    return (fmi3Status)st;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    Inst *c = inst3(instance);
    if (!c) return fmi3Error;
    if (!FMUState || !*FMUState) return fmi3OK;
    State *s = find_state(c, *FMUState);
    if (!s) {
        logf_(c, fmi3Error, "%s: fmi3FreeFMUState: not a state of this instance", c->name);
        return fmi3Error;
    }
    if (python_alive()) {
        PyGILState_STATE g = gil();
        unlink_state(c, s);
        ungil(g);
    }
    *FMUState = NULL;
    return fmi3OK;
}

/* the slave's bytes of a state (cached); 1 with *buf, *n */
static int slave_bytes(Inst *c, State *s, char **buf, Py_ssize_t *n) {
    return state_bytes(c, s) && py.PyBytes_AsStringAndSize(s->bytes, buf, n) == 0;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    ENTER3(fmi3SerializedFMUStateSize, IN_STATE_API3)
    State *s = find_state(c, FMUState);
    if (!s || !s->obj || !size) {
        logf_(c, fmi3Error, "%s: fmi3SerializedFMUStateSize: %s", c->name,
              size ? "not a state of this instance" : "NULL size pointer");
        return fmi3Error;
    }
    PyGILState_STATE g = gil();
    char *buf;
    Py_ssize_t n;
    int st = fmi2OK;
    if (slave_bytes(c, s, &buf, &n)) *size = sizeof(Header3) + (size_t)n;
    else st = fmi2Error;
    st = finish(c, "fmi3SerializedFMUStateSize", st);
    ungil(g);
    return (fmi3Status)st;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte out[], size_t size) {
    ENTER3(fmi3SerializeFMUState, IN_STATE_API3)
    State *s = find_state(c, FMUState);
    if (!s || !s->obj || (!out && size)) {
        logf_(c, fmi3Error, "%s: fmi3SerializeFMUState: %s", c->name, s ? "NULL buffer" : "not a state of this instance");
        return fmi3Error;
    }
    PyGILState_STATE g = gil();
    char *buf;
    Py_ssize_t n;
    int st = fmi2OK;
    if (slave_bytes(c, s, &buf, &n)) {
        if (sizeof(Header3) + (size_t)n > size) {
            logf_(c, fmi3Error, "%s: fmi3SerializeFMUState: the buffer has %lu bytes, the state needs %lu "
                  "(fmi3SerializedFMUStateSize)", c->name, (unsigned long)size, (unsigned long)(sizeof(Header3) + n));
            st = fmi2Error;
        } else {
            Header3 hd = {STATE3_MAGIC, STATE3_FORMAT, s->fmi_state, s->active, s->time, s->start_time};
            memcpy(out, &hd, sizeof hd);
            memcpy(out + sizeof hd, buf, (size_t)n);
        }
    } else {
        st = fmi2Error;
    }
    st = finish(c, "fmi3SerializeFMUState", st);
    ungil(g);
    return (fmi3Status)st;
}

/* why the header of serialized bytes is not one of this layer's (NULL: it is) */
static const char *header_problem(const Inst *c, const fmi3Byte *data, size_t size, Header3 *hd) {
    if (!data || size < sizeof(Header3)) return "shorter than a state's header";
    memcpy(hd, data, sizeof *hd);
    if (hd->magic != STATE3_MAGIC) return "no state header (not bytes from the serialization of this FMU)";
    if (hd->format != STATE3_FORMAT) return "another version of the state format";
    int valid = 0;
    for (int i = 0; i < N_STATES3; i++) valid |= hd->fmi_state == 1u << i;
    if (!valid || hd->fmi_state == S3_CONFIG) return "an unknown FMI state";
    if (c->view3->nclocks < 32 && hd->active >> c->view3->nclocks) return "clock bits of clocks this FMU lacks";
    if (!isfinite(hd->time) || !isfinite(hd->start_time)) return "a time that is not a finite number";
    return NULL;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte data[], size_t size, fmi3FMUState *FMUState) {
    ENTER3(fmi3DeserializeFMUState, IN_STATE_API3)
    if (!FMUState || (!data && size)) {
        logf_(c, fmi3Error, "%s: fmi3DeserializeFMUState with a NULL %s", c->name, FMUState ? "buffer" : "FMUState");
        return fmi3Error;
    }
    State *target = NULL;
    if (*FMUState && !(target = find_state(c, *FMUState))) {
        logf_(c, fmi3Error, "%s: fmi3DeserializeFMUState: *FMUState is neither NULL nor a state of this instance",
              c->name);
        return fmi3Error;
    }
    Header3 hd;
    const char *why = header_problem(c, data, size, &hd);
    if (why) {
        logf_(c, fmi3Error, "%s: fmi3DeserializeFMUState: %lu bytes that are not a state of this FMU (%s)", c->name,
              (unsigned long)size, why);
        return fmi3Error;
    }
    PyGILState_STATE g = gil();
    int st = fmi2OK;
    PyObject *f = py.PyDict_GetItemString(g_helpers, "state_from_bytes");
    py.Py_IncRef(c->slave);
    PyObject *args = tuple_of(2, c->slave, py.PyBytes_FromStringAndSize((const char *)data + sizeof hd,
                                                                       (Py_ssize_t)(size - sizeof hd)));
    PyObject *obj = py.PyObject_CallObject(f, args);
    py.Py_DecRef(args);
    if (!obj) {
        PyObject *t = NULL, *v = NULL, *tb = NULL;
        py.PyErr_Fetch(&t, &v, &tb);
        PyObject *sv = v ? py.PyObject_Str(v) : NULL;
        const char *text = sv ? py.PyUnicode_AsUTF8AndSize(sv, NULL) : NULL;
        py.PyErr_Clear();
        logf_(c, fmi3Error, "%s: fmi3DeserializeFMUState: %lu bytes that are not a state of this FMU (%s)", c->name,
              (unsigned long)size, text ? text : "unreadable");
        if (sv) py.Py_DecRef(sv);
        if (t) py.Py_DecRef(t);
        if (v) py.Py_DecRef(v);
        if (tb) py.Py_DecRef(tb);
        st = fmi2Error;
    } else {
        State *s = target ? target : new_state(c);
        if (s) {
            if (s->obj) py.Py_DecRef(s->obj);
            if (s->bytes) py.Py_DecRef(s->bytes);
            s->obj = obj;
            s->bytes = NULL;
            s->fmi_state = hd.fmi_state;
            s->active = hd.active;
            s->time = hd.time;
            s->start_time = hd.start_time;
            *FMUState = s;
        } else {
            py.Py_DecRef(obj);
            st = fmi2Error;
        }
    }
    st = finish(c, "fmi3DeserializeFMUState", st);
    ungil(g);
    return (fmi3Status)st;
}
