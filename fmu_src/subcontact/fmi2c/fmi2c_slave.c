/*
 * What the FMI 2.0 and FMI 3.0 entry points share: the resource location, creating and releasing the
 * slave and the instance, get/set through the slave's Python methods, the FMU states' store (the slave's own
 * state objects, the instance's FMI state recorded with each) and their bytes.
 *
 * Part of subcontact's FMI co-simulation layer for Python slaves (design and internal interface: fmi2c.h).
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
char *uri_to_path(const char *uri, const char **why) {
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
char *own_resources(char *model, size_t nmodel) {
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


void release_states(Inst *c) {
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

void release_slave(Inst *c) {
    if (c->log_queue) py.Py_DecRef(c->log_queue);
    if (c->slave) py.Py_DecRef(c->slave);
    c->log_queue = c->slave = NULL;
}

void release_python(Inst *c) {
    release_states(c);
    release_slave(c);
}

void free_inst(Inst *c) {
    if (!c) return;
    c->magic = 0;
    for (size_t i = 0; i < c->nstrings; i++) free(c->strings[i]);
    free(c->strings);
    free(c->kinds);
    free(c->name);
    free(c->resources);
    free(c->module);
    free(c->cls);
    free(c->view3);
    free(c->scratch_vr);
    free(c->scratch);
    free(c);
}

/* Create the slave object (GIL held); 1 on success */
int create_slave(Inst *c) {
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

char *dupstr(const char *s) {
    if (!s) s = "";
    size_t n = strlen(s) + 1;
    char *d = malloc(n);
    if (d) memcpy(d, s, n);
    return d;
}


PyObject *vr_list(const fmi2ValueReference *vr, size_t n) {
    PyObject *l = py.PyList_New((Py_ssize_t)n);
    for (size_t i = 0; l && i < n; i++) py.PyList_SetItem(l, (Py_ssize_t)i, py.PyLong_FromUnsignedLong(vr[i]));
    return l;
}

/* slave.<getter>(vrs) -> C values through conv; 1 on success */
int get_values(Inst *c, const char *getter, const fmi2ValueReference *vr, size_t n, void *out,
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

int set_values(Inst *c, const char *setter, const fmi2ValueReference *vr, size_t n, const void *in,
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


/* ---------------------------------------------------------------------------------------------- */
/* FMU state store                                                                                 */
/* ---------------------------------------------------------------------------------------------- */
State *find_state(Inst *c, fmi2FMUstate s) {
    for (State *p = c->states; p; p = p->next)
        if ((void *)p == s && p->magic == STATE_MAGIC) return p;
    return NULL;
}

State *new_state(Inst *c) {
    State *s = calloc(1, sizeof(State));
    if (!s) return NULL;
    s->magic = STATE_MAGIC;
    s->next = c->states;
    c->states = s;
    return s;
}

void unlink_state(Inst *c, State *s) {
    for (State **p = &c->states; *p; p = &(*p)->next)
        if (*p == s) {
            *p = s->next;
            break;
        }
    if (s->obj) py.Py_DecRef(s->obj);
    if (s->bytes) py.Py_DecRef(s->bytes);
    s->magic = 0;
    free(s);
}

/* the glue's slave: 1 initialized, 0 not; -1 another slave class (no such attribute) */
int slave_configured(Inst *c) {
    PyGILState_STATE g = gil();
    PyObject *v = py.PyObject_GetAttrString(c->slave, "_configured");
    int r = -1;
    if (v) {
        r = py.PyObject_IsTrue(v) > 0;
        py.Py_DecRef(v);
    }
    py.PyErr_Clear();
    ungil(g);
    return r;
}

int state_bytes(Inst *c, State *s) {
    if (s->bytes) return 1;
    PyObject *f = py.PyDict_GetItemString(g_helpers, "state_bytes");
    py.Py_IncRef(c->slave);
    py.Py_IncRef(s->obj);
    PyObject *args = tuple_of(2, c->slave, s->obj);
    s->bytes = py.PyObject_CallObject(f, args);
    py.Py_DecRef(args);
    return s->bytes != NULL;
}

