/*
 * The FMI 2.0 entry points: instantiation (resource location, slave creation), the
 * initialization and termination calls, reset, get/set, doStep, the status and
 * derivative functions.
 *
 * Part of subcontact's FMI 2.0 co-simulation layer (design and internal interface: fmi2c.h).
 */
#include "fmi2c.h"

/* ---------------------------------------------------------------------------------------------- */
/* FMI 2.0: common functions                                                                       */
/* ---------------------------------------------------------------------------------------------- */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (!functions) return NULL;
    const char *name = instanceName ? instanceName : "";
    if (fmuType != fmi2CoSimulation) {
        log_early(functions, name, loggingOn, "%s: this FMU supports co-simulation only (fmuType = %d)", name, (int)fmuType);
        return NULL;
    }
    char model[256] = "";
    char *own = own_resources(model, sizeof model);
    const char *why = NULL;
    char *resources = NULL;
    if (fmuResourceLocation && *fmuResourceLocation) {
        /* a location that is given must be a local directory: never silently another one */
        resources = uri_to_path(fmuResourceLocation, &why);
        if (!resources) {
            log_early(functions, name, 1, "%s: fmuResourceLocation '%s' is refused: %s (FMI 2.0: a file URI of "
                      "this FMU's resources directory on this machine, file:///path)", name, fmuResourceLocation,
                      why);
            free(own);
            return NULL;
        }
        free(own);
    } else if (own) {
        resources = own;   /* none given: the FMU's own resources/ beside binaries/ */
    } else {
        log_early(functions, name, 1, "%s: no fmuResourceLocation given, and this library's own resources "
                  "directory was not found", name);
        return NULL;
    }
    Config *cfg = calloc(1, sizeof(Config));
    if (!cfg) {
        free(resources);
        return NULL;
    }
    int found = 0;
    read_config(resources, cfg, &found);
    if (!cfg->module[0]) {
        log_early(functions, name, 1, "%s: no slave module named in %s (subcontact_fmi2c.txt or slavemodule.txt): "
                  "is fmuResourceLocation (%s) this FMU's resources directory?", name, resources,
                  fmuResourceLocation ? fmuResourceLocation : "(null)");
        free(resources);
        free(cfg);
        return NULL;
    }
    if (cfg->guid[0] && fmuGUID && strcmp(cfg->guid, fmuGUID) != 0) {
        log_early(functions, name, loggingOn, "%s: fmuGUID %s does not match this FMU's GUID %s (modelDescription.xml of "
                  "another build?)", name, fmuGUID, cfg->guid);
        free(resources);
        free(cfg);
        return NULL;
    }
    if (!ensure_python(cfg)) {
        log_early(functions, name, 1, "%s: cannot start Python for this FMU; tried: %s. Set SUBCONTACT_LIBPYTHON to a "
                  "shared libpython3.X.so (with numpy installed for that Python), or put such a python3 on PATH",
                  name, g_failure);
        free(resources);
        free(cfg);
        return NULL;
    }
    Inst *c = calloc(1, sizeof(Inst));
    if (!c) {
        free(resources);
        free(cfg);
        return NULL;
    }
    c->magic = MAGIC;
    c->state = ST_INSTANTIATED;
    c->name = dupstr(name);
    c->logger = functions->logger;
    c->env = functions->componentEnvironment;
    c->logging_on = loggingOn ? 1 : 0;
    c->all_categories = 1;
    c->resources = resources;
    c->module = dupstr(cfg->module);
    c->cls = dupstr(cfg->cls[0] ? cfg->cls : model);
    c->visible = visible ? 1 : 0;
    free(cfg);
    if (!python_alive()) {
        log_early(functions, name, loggingOn, "%s: the host's Python is shutting down", name);
        free_inst(c);
        return NULL;
    }
    PyGILState_STATE g = gil();
    int ok = create_slave(c);
    if (ok && drain(c) >= fmi2Error) ok = 0;
    if (ok)
        logf_(c, fmi2OK, "%s: subcontact FMI layer: %s, Python slave %s.%s", c->name,
              c->c_get_real ? "getReal/setReal/doStep through the compiled glue's C interface"
                            : "every call through Python methods (pure-Python glue)", c->module, c->cls);
    if (!ok) release_python(c);
    ungil(g);
    if (!ok) {
        free_inst(c);
        return NULL;
    }
    return c;
}

EXPORT void fmi2FreeInstance(fmi2Component comp) {
    Inst *c = inst(comp);
    if (!c) return;
    if (python_alive()) {
        PyGILState_STATE g = gil();
        release_python(c);
        ungil(g);
    }
    /* else the interpreter is gone (a Python host at exit): its objects went with it */
    free_inst(c);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t n,
                                      const fmi2String categories[]) {
    Inst *c = inst(comp);
    if (!c) return fmi2Error;
    c->logging_on = loggingOn ? 1 : 0;
    c->all_categories = n == 0;
    c->categories = 0;
    if (n && !categories) {
        logf_(c, fmi2Error, "%s: fmi2SetDebugLogging with %zu categories but a NULL array", c->name, n);
        return fmi2Error;
    }
    for (size_t i = 0; i < n; i++) {
        const char *cat = categories[i];
        int known = 0;
        if (cat && !strcmp(cat, "logAll")) {
            c->all_categories = 1;
            known = 1;
        }
        for (int s = 0; s <= fmi2Fatal && cat; s++)
            if (!strcasecmp(cat, STATUS_CATEGORY[s])) {
                c->categories |= 1u << s;
                known = 1;
            }
        if (!known) {
            logf_(c, fmi2Error, "%s: fmi2SetDebugLogging: unknown log category '%s'", c->name, cat ? cat : "(null)");
            return fmi2Error;
        }
    }
    return fmi2OK;
}

static int finite_or_log(Inst *c, const char *fn, const char *what, double x) {
    if (isfinite(x)) return 1;
    logf_(c, fmi2Error, "%s: %s with %s = %g: it must be a finite number", c->name, fn, what, x);
    return 0;
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                      fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    ENTER_IN(fmi2SetupExperiment, IN_SETUP)
    if (!finite_or_log(c, "fmi2SetupExperiment", "startTime", startTime)) return fmi2Error;
    if (stopTimeDefined && (isnan(stopTime) || stopTime < startTime)) {
        logf_(c, fmi2Error, "%s: fmi2SetupExperiment with stopTime = %g before startTime = %g", c->name,
              stopTime, startTime);
        return fmi2Error;
    }
    PyGILState_STATE g = gil();
    PyObject *stop = stopTimeDefined ? py.PyFloat_FromDouble(stopTime) : new_none();
    PyObject *tol = toleranceDefined ? py.PyFloat_FromDouble(tolerance) : new_none();
    int st = status_of(call(c, "setup_experiment", tuple_of(3, py.PyFloat_FromDouble(startTime), stop, tol)),
                       fmi2OK);
    st = finish(c, "setup_experiment", st);
    ungil(g);
    return (fmi2Status)st;
}

/* A state change: the slave's method, then the new state (ok) or the error state (the call failed) */
static fmi2Status transition(fmi2Component comp, const char *fn, unsigned int allowed, const char *method,
                             unsigned int ok) {
    Inst *c = inst(comp);
    if (!c) return fmi2Error;
    if (!(c->state & allowed) && !wrong_state(c, fn, allowed)) return fmi2Error;
    if (!python_alive()) return fmi2Error;
    if (!c->slave) {
        logf_(c, fmi2Error, "%s: %s: the instance has no slave (a failed fmi2Reset): free it", c->name, fn);
        return fmi2Error;
    }
    PyGILState_STATE g = gil();
    int st = status_of(call(c, method, NULL), fmi2Error);
    st = finish(c, method, st);
    ungil(g);
    c->state = st >= fmi2Error ? ST_ERROR : ok;
    return (fmi2Status)st;
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    return transition(comp, "fmi2EnterInitializationMode", IN_ENTER_INIT, "enter_initialization_mode", ST_INIT);
}

/* An invalid parameter is logged by the slave (or raised): fmi2Error, as FMI 2.0 says */
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    return transition(comp, "fmi2ExitInitializationMode", IN_EXIT_INIT, "exit_initialization_mode",
                      ST_STEP_COMPLETE);
}

EXPORT fmi2Status fmi2Terminate(fmi2Component comp) {
    return transition(comp, "fmi2Terminate", IN_TERMINATE, "terminate", ST_TERMINATED);
}

/* Reset: back to the state after fmi2Instantiate. In place when the slave's class has a method
 * fmi2c_reset() that returns True (the glue's SubcontactSlave: its variable table, value references and
 * hot-path functions stay; ~0.1 ms instead of ~0.6 ms for building a new slave); otherwise, or if that
 * method raises, a new slave object. The instance's FMU states stay valid (FMI 2.0: the environment frees them
 * with fmi2FreeFMUstate, and may set one again after the reset; a state is plain data, not the slave's). */
EXPORT fmi2Status fmi2Reset(fmi2Component comp) {
    ENTER(fmi2Reset)
    PyGILState_STATE g = gil();
    int st = finish(c, "reset", fmi2OK);
    PyObject *r = call(c, "fmi2c_reset", NULL);
    int in_place = r && r != g_none && py.PyObject_IsTrue(r) > 0;
    if (r) py.Py_DecRef(r);
    py.PyErr_Clear();   /* no such method (another slave class), or it failed: a new slave */
    if (in_place) {
        st = worst(st, drain(c));
    } else {
        release_slave(c);
        if (!create_slave(c)) st = fmi2Error;
        else st = worst(st, drain(c));
    }
    ungil(g);
    c->state = c->slave ? ST_INSTANTIATED : ST_ERROR;
    if (st >= fmi2Error) logf_(c, fmi2Error, "%s: fmi2Reset failed: the instance can only be freed", c->name);
    return (fmi2Status)st;
}

/* ---------------------------------------------------------------------------------------------- */
/* Get / set                                                                                       */
/* ---------------------------------------------------------------------------------------------- */
EXPORT fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    ENTER_IN(fmi2GetReal, IN_GET)
    if (!check_vrs(c, "fmi2GetReal", vr, nvr, value, 'R')) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    PyGILState_STATE g = gil();
    int st;
    if (c->c_get_real) st = c->c_get_real(c->slave, vr, nvr, value);
    else st = get_values(c, "get_real", vr, nvr, value, 'R') ? fmi2OK : fmi2Error;
    st = finish(c, "fmi2GetReal", st < 0 ? fmi2Error : st);
    ungil(g);
    return (fmi2Status)st;
}

EXPORT fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                              const fmi2Real value[]) {
    ENTER_IN(fmi2SetReal, IN_SET)
    if (!check_vrs(c, "fmi2SetReal", vr, nvr, value, 'R')) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    PyGILState_STATE g = gil();
    int st;
    if (c->c_set_real) st = c->c_set_real(c->slave, vr, nvr, value);
    else st = set_values(c, "set_real", vr, nvr, value, 'R') ? fmi2OK : fmi2Error;
    st = finish(c, "fmi2SetReal", st < 0 ? fmi2Error : st);
    ungil(g);
    return (fmi2Status)st;
}

#define GET_SET(Type, ctype, kind, getter, setter)                                                    \
    EXPORT fmi2Status fmi2Get##Type(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,    \
                                    ctype value[]) {                                                  \
        ENTER_IN(fmi2Get##Type, IN_GET)                                                                        \
        if (!check_vrs(c, "fmi2Get" #Type, vr, nvr, value, kind)) return fmi2Error;                  \
        if (nvr == 0) return fmi2OK;                                                                  \
        PyGILState_STATE g = gil();                                                                   \
        int st = get_values(c, getter, vr, nvr, (void *)value, kind) ? fmi2OK : fmi2Error;            \
        st = finish(c, "fmi2Get" #Type, st);                                                          \
        ungil(g);                                                                                     \
        return (fmi2Status)st;                                                                        \
    }                                                                                                 \
    EXPORT fmi2Status fmi2Set##Type(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,    \
                                    const ctype value[]) {                                            \
        ENTER_IN(fmi2Set##Type, IN_SET)                                                                        \
        if (!check_vrs(c, "fmi2Set" #Type, vr, nvr, value, kind)) return fmi2Error;                  \
        if (nvr == 0) return fmi2OK;                                                                  \
        PyGILState_STATE g = gil();                                                                   \
        int st = set_values(c, setter, vr, nvr, (const void *)value, kind) ? fmi2OK : fmi2Error;      \
        st = finish(c, "fmi2Set" #Type, st);                                                          \
        ungil(g);                                                                                     \
        return (fmi2Status)st;                                                                        \
    }
GET_SET(Integer, fmi2Integer, 'I', "get_integer", "set_integer")
GET_SET(Boolean, fmi2Boolean, 'B', "get_boolean", "set_boolean")
GET_SET(String, fmi2String, 'S', "get_string", "set_string")

/* ---------------------------------------------------------------------------------------------- */
/* Co-simulation                                                                                   */
/* ---------------------------------------------------------------------------------------------- */
EXPORT fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    ENTER_IN(fmi2DoStep, IN_DO_STEP)
    if (!finite_or_log(c, "fmi2DoStep", "currentCommunicationPoint", t)) return fmi2Error;
    if (!(h > 0.0) || !isfinite(h)) {
        logf_(c, fmi2Error, "%s: fmi2DoStep with communicationStepSize = %g: it must be a finite number > 0",
              c->name, h);
        return fmi2Error;
    }
    PyGILState_STATE g = gil();
    int st;
    if (c->c_do_step) st = c->c_do_step(c->slave, t, h);
    else st = status_of(call(c, "do_step", tuple_of(2, py.PyFloat_FromDouble(t), py.PyFloat_FromDouble(h))),
                        fmi2Discard);
    st = finish(c, "fmi2DoStep", st < 0 ? fmi2Error : st);
    ungil(g);
    /* fmi2Discard: stepFailed. fmi2Error (an argument the slave refused: a step at the wrong time, a
     * non-finite input) leaves the instance in stepComplete: the slave has not stepped, and the next valid
     * doStep proceeds (a diverged model refuses every later step itself) */
    if (__builtin_expect(st == fmi2Discard, 0)) c->state = ST_STEP_FAILED;
    return (fmi2Status)st;
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component comp) {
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
EXPORT fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return no_status(comp, "fmi2GetStatus");
}
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    (void)s; (void)value;
    return no_status(comp, "fmi2GetRealStatus");
}
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return no_status(comp, "fmi2GetIntegerStatus");
}
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s; (void)value;
    return no_status(comp, "fmi2GetBooleanStatus");
}
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return no_status(comp, "fmi2GetStringStatus");
}

static fmi2Status unsupported(fmi2Component comp, const char *fn, const char *why) {
    Inst *c = inst(comp);
    if (!c) return fmi2Error;
    logf_(c, fmi2Error, "%s: %s is not supported: %s", c->name, fn, why);
    return fmi2Error;
}
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(comp, "fmi2SetRealInputDerivatives", "canInterpolateInputs is false");
}
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(comp, "fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder is 0");
}
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz, const fmi2Real du[],
                                               fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz;
    return unsupported(comp, "fmi2GetDirectionalDerivative", "providesDirectionalDerivative is false");
}
