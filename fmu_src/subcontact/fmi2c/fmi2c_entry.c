/*
 * The FMI 2.0 entry points: instantiation (resource location, slave creation), the
 * initialization and termination calls, reset, get/set, doStep, the status and
 * derivative functions.
 *
 * Part of subcontact's FMI 2.0 co-simulation layer (design and internal interface: fmi2c.h).
 */
#include "fmi2c.h"

/* ---------------------------------------------------------------------------------------------- */
/* Resource location (RFC 8089 file URIs as FMI 2.0 allows them)                                   */
/* ---------------------------------------------------------------------------------------------- */
static int hexval(int ch) {
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    return -1;
}

/* file:///p, file:/p, file://localhost/p (percent-encoded) -> /p; NULL and *why set if not a local path */
static char *uri_to_path(const char *uri, const char **why) {
    if (!uri || !*uri) {
        *why = "no resource location given";
        return NULL;
    }
    const char *p = uri;
    if (strncasecmp(p, "file:", 5) != 0) {
        if (uri[0] == '/') p = uri;   /* a plain path: accepted, not an URI */
        else {
            *why = "not a file: URI (this FMU reads its resources from a local directory only)";
            return NULL;
        }
    } else {
        p += 5;
        if (p[0] == '/' && p[1] == '/') {
            p += 2;                               /* authority */
            const char *slash = strchr(p, '/');
            size_t alen = slash ? (size_t)(slash - p) : strlen(p);
            if (alen != 0 && !(alen == 9 && strncasecmp(p, "localhost", 9) == 0)) {
                *why = "the URI names another host (only file:///path or file://localhost/path is local)";
                return NULL;
            }
            p += alen;
        }
        if (p[0] != '/') {
            *why = "the URI has no absolute path";
            return NULL;
        }
    }
    size_t n = strlen(p);
    char *out = malloc(n + 1), *o = out;
    if (!out) {
        *why = "out of memory";
        return NULL;
    }
    for (size_t i = 0; i < n; i++) {
        if (p[i] == '%' && i + 2 < n + 1 && hexval(p[i + 1]) >= 0 && hexval(p[i + 2]) >= 0) {
            int ch = hexval(p[i + 1]) * 16 + hexval(p[i + 2]);
            if (ch == 0) {
                free(out);
                *why = "the URI contains %00";
                return NULL;
            }
            *o++ = (char)ch;
            i += 2;
        } else if (p[i] == '?' || p[i] == '#') {
            break;                                /* query or fragment: not part of the path */
        } else {
            *o++ = p[i];
        }
    }
    *o = 0;
    while (o - out > 1 && o[-1] == '/') *--o = 0;   /* no trailing slash */
    return out;
}

/* <this library>/../../resources, and the model identifier (the library's file name) */
static char *own_resources(char *model, size_t nmodel) {
    Dl_info info;
    if (!dladdr((void *)&uri_to_path, &info) || !info.dli_fname) return NULL;
    char *real = realpath(info.dli_fname, NULL);
    if (!real) return NULL;
    char *base = strrchr(real, '/');
    if (model && base) {
        snprintf(model, nmodel, "%s", base + 1);
        char *dot = strrchr(model, '.');
        if (dot) *dot = 0;
    }
    size_t n = strlen(real) + 32;
    char *out = malloc(n);
    if (out) {
        snprintf(out, n, "%s", real);
        for (int up = 0; up < 3; up++) {          /* strip file name, linux64, binaries */
            char *s = strrchr(out, '/');
            if (s) *s = 0;
        }
        strcat(out, "/resources");
    }
    free(real);
    return out;
}

/* ---------------------------------------------------------------------------------------------- */
/* FMI 2.0: common functions                                                                       */
/* ---------------------------------------------------------------------------------------------- */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

static void release_states(Inst *c) {
    State *s = c->states;
    while (s) {
        State *next = s->next;
        if (s->obj) py.Py_DecRef(s->obj);
        if (s->bytes) py.Py_DecRef(s->bytes);
        s->magic = 0;
        free(s);
        s = next;
    }
    c->states = NULL;
}

static void release_slave(Inst *c) {
    if (c->log_queue) py.Py_DecRef(c->log_queue);
    if (c->slave) py.Py_DecRef(c->slave);
    c->log_queue = c->slave = NULL;
}

static void release_python(Inst *c) {
    release_states(c);
    release_slave(c);
}

static void free_inst(Inst *c) {
    if (!c) return;
    c->magic = 0;
    for (size_t i = 0; i < c->nstrings; i++) free(c->strings[i]);
    free(c->strings);
    free(c->kinds);
    free(c->name);
    free(c->resources);
    free(c->module);
    free(c->cls);
    free(c);
}

/* Create the slave object (GIL held); 1 on success */
static int create_slave(Inst *c) {
    PyObject *f = py.PyDict_GetItemString(g_helpers, "create");
    /* the resources path is a file name: any bytes (surrogateescape, as Python decodes every file name) */
    PyObject *items[5] = {py.PyUnicode_DecodeFSDefault(c->resources), py.PyUnicode_FromString(c->module),
                          py.PyUnicode_FromString(c->cls), py.PyUnicode_FromString(c->name),
                          py.PyBool_FromLong(c->visible)};
    static const char *const WHAT[5] = {"the resources path", "the module name", "the class name",
                                        "the instance name", "visible"};
    for (int i = 0; i < 5; i++)
        if (!items[i]) {
            py.PyErr_Clear();
            logf_(c, fmi2Error, "%s: %s is not valid UTF-8 text: %s", c->name, WHAT[i],
                  i == 0 ? c->resources : i == 1 ? c->module : i == 2 ? c->cls : c->name);
            for (int k = 0; k < 5; k++)
                if (items[k]) py.Py_DecRef(items[k]);
            return 0;
        }
    PyObject *args = tuple_of(5, items[0], items[1], items[2], items[3], items[4]);
    PyObject *r = py.PyObject_CallObject(f, args);
    py.Py_DecRef(args);
    if (!r) {
        report_exception(c, "creating the slave");
        return 0;
    }
    PyObject *slave = py.PySequence_GetItem(r, 0), *kinds = py.PySequence_GetItem(r, 1);
    PyObject *queue = py.PySequence_GetItem(r, 2), *capi = py.PySequence_GetItem(r, 3);
    py.Py_DecRef(r);
    char *kb = NULL;
    Py_ssize_t nk = 0;
    int ok = slave && kinds && queue && capi && py.PyBytes_AsStringAndSize(kinds, &kb, &nk) == 0;
    if (ok) {
        free(c->kinds);
        c->kinds = malloc(nk > 0 ? (size_t)nk : 1);
        ok = c->kinds != NULL;
        if (ok) memcpy(c->kinds, kb, (size_t)nk);
        c->nvars = (unsigned int)nk;
    }
    c->c_get_real = NULL;
    c->c_set_real = NULL;
    c->c_do_step = NULL;
    if (ok && capi) {
        void *fns[3] = {NULL, NULL, NULL};
        int all = 1;
        for (int i = 0; i < 3; i++) {
            /* capi: dict name -> capsule (a borrowed item) */
            PyObject *d = py.PyDict_GetItemString(capi, CAPI[i].name);
            py.PyErr_Clear();
            const char *sig = d ? py.PyCapsule_GetName(d) : NULL;
            py.PyErr_Clear();
            if (!sig || strcmp(sig, CAPI[i].signature) != 0) {
                all = 0;
                continue;
            }
            fns[i] = py.PyCapsule_GetPointer(d, sig);
            py.PyErr_Clear();
            if (!fns[i]) all = 0;
        }
        if (all) {
            c->c_get_real = (get_real_fn)fns[0];
            c->c_set_real = (set_real_fn)fns[1];
            c->c_do_step = (do_step_fn)fns[2];
        }
    }
    if (kinds) py.Py_DecRef(kinds);
    if (capi) py.Py_DecRef(capi);
    if (!ok) {
        if (slave) py.Py_DecRef(slave);
        if (queue) py.Py_DecRef(queue);
        if (py.PyErr_Occurred()) report_exception(c, "creating the slave");
        else logf_(c, fmi2Error, "%s: the slave's variables could not be read", c->name);
        return 0;
    }
    c->slave = slave;
    c->log_queue = queue;
    return 1;
}

static char *dupstr(const char *s) {
    if (!s) s = "";
    size_t n = strlen(s) + 1;
    char *d = malloc(n);
    if (d) memcpy(d, s, n);
    return d;
}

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
static PyObject *vr_list(const fmi2ValueReference *vr, size_t n) {
    PyObject *l = py.PyList_New((Py_ssize_t)n);
    for (size_t i = 0; l && i < n; i++) py.PyList_SetItem(l, (Py_ssize_t)i, py.PyLong_FromUnsignedLong(vr[i]));
    return l;
}

/* slave.<getter>(vrs) -> C values through conv; 1 on success */
static int get_values(Inst *c, const char *getter, const fmi2ValueReference *vr, size_t n, void *out,
                      int kind) {
    PyObject *r = call(c, getter, tuple_of(1, vr_list(vr, n)));
    if (!r) return 0;
    Py_ssize_t len = py.PySequence_Size(r);
    if (len != (Py_ssize_t)n) {
        py.PyErr_Clear();
        logf_(c, fmi2Error, "%s: %s returned %zd values for %zu value references", c->name, getter, len, n);
        py.Py_DecRef(r);
        return 0;
    }
    int ok = 1;
    if (kind == 'S') {
        for (size_t i = 0; i < c->nstrings; i++) free(c->strings[i]);
        free(c->strings);
        c->strings = calloc(n ? n : 1, sizeof(char *));
        c->nstrings = c->strings ? n : 0;
    }
    for (size_t i = 0; ok && i < n; i++) {
        PyObject *x = py.PySequence_GetItem(r, (Py_ssize_t)i);
        if (!x) {
            ok = 0;
            break;
        }
        if (kind == 'R') ((double *)out)[i] = py.PyFloat_AsDouble(x);
        else if (kind == 'I') ((int *)out)[i] = (int)py.PyLong_AsLong(x);
        else if (kind == 'B') ((int *)out)[i] = py.PyObject_IsTrue(x) > 0 ? fmi2True : fmi2False;
        else {
            PyObject *s = py.PyObject_Str(x);
            const char *t = s ? py.PyUnicode_AsUTF8AndSize(s, NULL) : NULL;
            if (t && c->strings) {
                c->strings[i] = dupstr(t);
                ((const char **)out)[i] = c->strings[i];
            } else ok = 0;
            if (s) py.Py_DecRef(s);
        }
        if (py.PyErr_Occurred()) ok = 0;
        py.Py_DecRef(x);
    }
    py.Py_DecRef(r);
    return ok;
}

static int set_values(Inst *c, const char *setter, const fmi2ValueReference *vr, size_t n, const void *in,
                      int kind) {
    PyObject *vals = py.PyList_New((Py_ssize_t)n);
    for (size_t i = 0; vals && i < n; i++) {
        PyObject *x;
        if (kind == 'R') x = py.PyFloat_FromDouble(((const double *)in)[i]);
        else if (kind == 'I') x = py.PyLong_FromLong(((const int *)in)[i]);
        else if (kind == 'B') x = py.PyBool_FromLong(((const int *)in)[i] != 0);
        else {
            const char *s = ((const char *const *)in)[i];
            x = py.PyUnicode_FromString(s ? s : "");
        }
        py.PyList_SetItem(vals, (Py_ssize_t)i, x);
    }
    PyObject *r = call(c, setter, tuple_of(2, vr_list(vr, n), vals));
    if (!r) return 0;
    py.Py_DecRef(r);
    return 1;
}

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
