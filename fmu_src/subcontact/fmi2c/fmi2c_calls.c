/*
 * Logging to the host, calling the slave (exceptions and queued messages become statuses),
 * and the per-call instance checks (value references, the FMI 2.0 state machine).
 *
 * Part of subcontact's FMI 2.0 co-simulation layer (design and internal interface: fmi2c.h).
 */
#include "fmi2c.h"

/* ---------------------------------------------------------------------------------------------- */
/* Logging                                                                                         */
/* ---------------------------------------------------------------------------------------------- */
/* FMI 2.0: with logging off the logger is not called (errors included: the status says it). This also
 * matters in practice: fmpy's default callbacks go through one process-wide proxy whose Python target
 * the last fmpy.logging.addLoggerProxy call replaced, and that target may have been freed since. */
static int wants(const Inst *c, int status) {
    if (!c->logging_on) return 0;
    if (status >= fmi2Error) return 1;  /* with logging on, errors whatever the categories */
    return c->all_categories || (c->categories & (1u << status));
}

/* Deliver one message. The logger takes a printf format: '%' is escaped so that hosts which format
 * (fmpy's proxy, most C hosts) print the text as it is. */
typedef void (*logger3_fn)(void *, int, const char *, const char *);

static void deliver(const Inst *c, int status, const char *category, const char *text) {
    if (c->fmi3) {   /* FMI 3.0: the message is plain text, not a format */
        if (!c->logger3 || !wants(c, status)) return;
        if (status < 0 || status > fmi2Fatal) status = fmi2Error;
        ((logger3_fn)c->logger3)(c->env, status, category && *category ? category : STATUS_CATEGORY[status], text);
        return;
    }
    if (!c->logger || !wants(c, status)) return;
    size_t n = strlen(text), extra = 0;
    for (size_t i = 0; i < n; i++) extra += text[i] == '%';
    char small[1024];
    char *buf = n + extra + 1 <= sizeof small ? small : malloc(n + extra + 1);
    if (!buf) return;
    char *o = buf;
    for (size_t i = 0; i < n; i++) {
        *o++ = text[i];
        if (text[i] == '%') *o++ = '%';
    }
    *o = 0;
    if (status < 0 || status > fmi2Pending) status = fmi2Error;
    c->logger(c->env, c->name ? c->name : "", (fmi2Status)status,
              category && *category ? category : STATUS_CATEGORY[status], buf);
    if (buf != small) free(buf);
}

void logf_(const Inst *c, int status, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
/* The whole message, however long (a traceback with the exception last): formatted into a stack buffer, or
 * into an allocated one when it does not fit */
static void vlog(const Inst *c, int status, const char *fmt, va_list ap) {
    char small[2048];
    va_list again;
    va_copy(again, ap);
    int n = vsnprintf(small, sizeof small, fmt, ap);
    if (n >= (int)sizeof small) {
        char *big = malloc((size_t)n + 1);
        if (big) {
            vsnprintf(big, (size_t)n + 1, fmt, again);
            deliver(c, status, NULL, big);
            free(big);
            va_end(again);
            return;
        }
    }
    va_end(again);
    if (n >= 0) deliver(c, status, NULL, small);
}

void logf_(const Inst *c, int status, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, status, fmt, ap);
    va_end(ap);
}

/* Logging before an instance exists (fmi2Instantiate's failures): when logging is on, and always when
 * Python cannot be started (the only way to say why fmi2Instantiate returns NULL) */
void log_early(const fmi2CallbackFunctions *f, fmi2String name, int on, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
void log_early(const fmi2CallbackFunctions *f, fmi2String name, int on, const char *fmt, ...) {
    if (!f || !f->logger) return;
    Inst tmp;
    memset(&tmp, 0, sizeof tmp);
    tmp.logger = f->logger;
    tmp.env = f->componentEnvironment;
    tmp.name = (char *)(name ? name : "");
    tmp.logging_on = on;
    tmp.all_categories = 1;
    va_list ap;
    va_start(ap, fmt);
    vlog(&tmp, fmi2Error, fmt, ap);
    va_end(ap);
}

/* ---------------------------------------------------------------------------------------------- */
/* Calling the slave                                                                               */
/* ---------------------------------------------------------------------------------------------- */
int worst(int a, int b) { return a > b ? a : b; }

/* The pending Python exception as an error message; returns fmi2Error. */
int report_exception(Inst *c, const char *call) {
    PyObject *t = NULL, *v = NULL, *tb = NULL;
    py.PyErr_Fetch(&t, &v, &tb);
    if (!t) return fmi2Error;
    py.PyErr_NormalizeException(&t, &v, &tb);
    const char *text = NULL;
    PyObject *msg = NULL, *f = py.PyDict_GetItemString(g_helpers, "describe");
    if (f) {
        PyObject *args = py.PyTuple_New(3);
        PyObject *items[3] = {t, v, tb};
        for (int i = 0; i < 3; i++) {
            PyObject *x = items[i] ? items[i] : g_none;
            py.Py_IncRef(x);
            py.PyTuple_SetItem(args, i, x);
        }
        msg = py.PyObject_CallObject(f, args);
        py.Py_DecRef(args);
    }
    if (msg) text = py.PyUnicode_AsUTF8AndSize(msg, NULL);
    if (!text) py.PyErr_Clear();
    logf_(c, fmi2Error, "%s: %s raised: %s", c->name, call, text ? text : "(an exception that cannot be shown)");
    if (msg) py.Py_DecRef(msg);
    if (t) py.Py_DecRef(t);
    if (v) py.Py_DecRef(v);
    if (tb) py.Py_DecRef(tb);
    return fmi2Error;
}

/* Pass the slave's queued log messages on; returns the worst status among them. */
int drain(Inst *c) {
    Py_ssize_t n = py.PySequence_Size(c->log_queue);
    if (n <= 0) {
        if (n < 0) py.PyErr_Clear();
        return fmi2OK;
    }
    int st = fmi2OK;
    PyObject *f = py.PyDict_GetItemString(g_helpers, "drain");
    PyObject *args = py.PyTuple_New(1);
    py.Py_IncRef(c->log_queue);
    py.PyTuple_SetItem(args, 0, c->log_queue);
    PyObject *items = py.PyObject_CallObject(f, args);
    py.Py_DecRef(args);
    if (!items) return report_exception(c, "reading the log queue");
    n = py.PySequence_Size(items);
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *it = py.PySequence_GetItem(items, i);
        PyObject *s = it ? py.PySequence_GetItem(it, 0) : NULL;
        PyObject *cat = it ? py.PySequence_GetItem(it, 1) : NULL;
        PyObject *msg = it ? py.PySequence_GetItem(it, 2) : NULL;
        if (s && cat && msg) {
            long status = py.PyLong_AsLong(s);
            if (status < 0 || status > fmi2Fatal) status = fmi2Error;
            const char *ct = py.PyUnicode_AsUTF8AndSize(cat, NULL);
            const char *mt = py.PyUnicode_AsUTF8AndSize(msg, NULL);
            if (mt) deliver(c, (int)status, ct, mt);
            st = worst(st, (int)status);
        }
        py.PyErr_Clear();
        if (s) py.Py_DecRef(s);
        if (cat) py.Py_DecRef(cat);
        if (msg) py.Py_DecRef(msg);
        if (it) py.Py_DecRef(it);
    }
    py.Py_DecRef(items);
    return st;
}

/* slave.<method>(*args) -> new reference or NULL (exception pending); args is consumed */
PyObject *call(Inst *c, const char *method, PyObject *args) {
    PyObject *m = py.PyObject_GetAttrString(c->slave, method);
    if (!m) {
        if (args) py.Py_DecRef(args);
        return NULL;
    }
    PyObject *r = py.PyObject_CallObject(m, args);
    py.Py_DecRef(m);
    if (args) py.Py_DecRef(args);
    return r;
}

PyObject *tuple_of(int n, ...) {
    va_list ap;
    va_start(ap, n);
    PyObject *t = py.PyTuple_New(n);
    for (int i = 0; i < n; i++) {
        PyObject *x = va_arg(ap, PyObject *);
        if (!x) x = py.PyBool_FromLong(0);   /* never reached with valid inputs */
        py.PyTuple_SetItem(t, i, x);
    }
    va_end(ap);
    return t;
}

/* The end of every call into Python: exceptions -> fmi2Error, queued messages -> the logger. */
int finish(Inst *c, const char *callname, int st) {
    if (py.PyErr_Occurred()) st = worst(st, report_exception(c, callname));
    return worst(st, drain(c));
}

/* Status from a method's return value: False -> fmi2Discard (pythonfmu's convention for do_step and
 * exit_initialization_mode); None/True -> fmi2OK */
int status_of(PyObject *r, int false_status) {
    if (!r) return fmi2Error;
    int ok = r == g_none || py.PyObject_IsTrue(r) > 0;
    py.PyErr_Clear();
    py.Py_DecRef(r);
    return ok ? fmi2OK : false_status;
}

PyObject *new_none(void) {
    py.Py_IncRef(g_none);
    return g_none;
}

/* ---------------------------------------------------------------------------------------------- */
/* Instance checks                                                                                 */
/* ---------------------------------------------------------------------------------------------- */

static const char *kind_name(int k) {
    switch (k) {
    case 'R': return "Real";
    case 'I': return "Integer";
    case 'B': return "Boolean";
    case 'S': return "String";
    default: return "no";
    }
}

/* every value reference names a variable of this type; else log and return 0 */
int check_vrs(Inst *c, const char *fn, const fmi2ValueReference *vr, size_t n, const void *values,
                     int kind) {
    if (n == 0) return 1;
    if (!vr || !values) {
        logf_(c, fmi2Error, "%s: %s with %zu value references but a NULL %s array", c->name, fn, n,
              vr ? "value" : "value reference");
        return 0;
    }
    for (size_t i = 0; i < n; i++) {
        unsigned int r = vr[i];
        if (r >= c->nvars || c->kinds[r] != kind) {
            if (r >= c->nvars)
                logf_(c, fmi2Error, "%s: %s: value reference %u is not a variable of this FMU (it has %u, "
                      "value references 0-%u)", c->name, fn, r, c->nvars, c->nvars ? c->nvars - 1 : 0);
            else
                logf_(c, fmi2Error, "%s: %s: value reference %u is a%s %s variable, not a %s", c->name, fn, r,
                      c->kinds[r] == 'I' ? "n" : "", kind_name(c->kinds[r]), kind_name(kind));
            return 0;
        }
    }
    return 1;
}

static const char *state_name(unsigned int st) {
    for (int i = 0; i < 6; i++)
        if (st == 1u << i) return STATE_NAME[i];
    return "unknown";
}

/* a call in a state where the FMI 2.0 state machine does not allow it: fmi2Error, nothing done */
__attribute__((noinline, cold)) int wrong_state(Inst *c, const char *fn, unsigned int allowed) {
    char where[256] = "";
    for (int i = 0; i < 6; i++)
        if (allowed & (1u << i)) {
            if (where[0]) strcat(where, ", ");
            strcat(where, STATE_NAME[i]);
        }
    const char *hint = "";
    if (c->state == ST_TERMINATED) hint = " (after fmi2Terminate: fmi2Reset, then initialize again, or free it)";
    else if (c->state == ST_ERROR) hint = " (an earlier call failed: fmi2Reset or free the instance)";
    else if (c->state == ST_STEP_FAILED) hint = " (the last doStep returned fmi2Discard: terminate, reset or free)";
    logf_(c, fmi2Error, "%s: %s is not allowed in the state %s; FMI 2.0 allows it in: %s%s", c->name, fn,
          state_name(c->state), where, hint);
    return 0;
}
