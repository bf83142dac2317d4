/*
 * FMU states: fmi2GetFMUstate / SetFMUstate / FreeFMUstate and their serialization
 * (the slave's own state objects, FMI state recorded with each).
 *
 * Part of subcontact's FMI 2.0 co-simulation layer (design and internal interface: fmi2c.h).
 */
#include "fmi2c.h"

/* ---------------------------------------------------------------------------------------------- */
/* FMU state                                                                                       */
/* ---------------------------------------------------------------------------------------------- */
EXPORT fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    ENTER(fmi2GetFMUstate)
    if (!FMUstate) {
        logf_(c, fmi2Error, "%s: fmi2GetFMUstate with a NULL FMUstate pointer", c->name);
        return fmi2Error;
    }
    State *s = NULL;
    if (*FMUstate) {
        s = find_state(c, *FMUstate);
        if (!s) {
            logf_(c, fmi2Error, "%s: fmi2GetFMUstate: *FMUstate is neither NULL nor a state of this instance",
                  c->name);
            return fmi2Error;
        }
    }
    PyGILState_STATE g = gil();
    int st = fmi2OK;
    PyObject *obj = call(c, "_get_fmu_state", NULL);
    if (obj) {
        if (!s) s = new_state(c);
        if (s) {
            if (s->obj) py.Py_DecRef(s->obj);
            if (s->bytes) py.Py_DecRef(s->bytes);
            s->obj = obj;
            s->bytes = NULL;
            s->fmi_state = c->state;
            *FMUstate = s;
        } else {
            py.Py_DecRef(obj);
            st = fmi2Error;
        }
    } else {
        st = fmi2Error;
    }
    st = finish(c, "fmi2GetFMUstate", st);
    ungil(g);
    return (fmi2Status)st;
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    ENTER(fmi2SetFMUstate)
    State *s = find_state(c, FMUstate);
    if (!s || !s->obj) {
        logf_(c, fmi2Error, "%s: fmi2SetFMUstate: not a state of this instance (from fmi2GetFMUstate or "
              "fmi2DeSerializeFMUstate, and not yet freed)", c->name);
        return fmi2Error;
    }
    PyGILState_STATE g = gil();
    py.Py_IncRef(s->obj);
    int st = status_of(call(c, "_set_fmu_state", tuple_of(1, s->obj)), fmi2OK);
    st = finish(c, "fmi2SetFMUstate", st);
    ungil(g);
    /* the instance is again what it was when the state was taken, its FMI state included (a state from
     * before initialization: instantiated, to be initialized again). A deserialized state carries none:
     * initialized if the slave says so, else the current state stays */
    if (st <= fmi2Warning) {
        int configured = s->fmi_state || !c->slave ? -1 : slave_configured(c);
        if (s->fmi_state) c->state = s->fmi_state;
        else if (configured >= 0) c->state = configured ? ST_STEP_COMPLETE : ST_INSTANTIATED;
    }
    return (fmi2Status)st;
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    Inst *c = inst(comp);
    if (!c) return fmi2Error;
    if (!FMUstate || !*FMUstate) return fmi2OK;
    State *s = find_state(c, *FMUstate);
    if (!s) {
        logf_(c, fmi2Error, "%s: fmi2FreeFMUstate: not a state of this instance", c->name);
        return fmi2Error;
    }
    if (python_alive()) {
        PyGILState_STATE g = gil();
        unlink_state(c, s);
        ungil(g);
    }
    *FMUstate = NULL;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    ENTER(fmi2SerializedFMUstateSize)
    State *s = find_state(c, FMUstate);
    if (!s || !s->obj || !size) {
        logf_(c, fmi2Error, "%s: fmi2SerializedFMUstateSize: %s", c->name,
              size ? "not a state of this instance" : "NULL size pointer");
        return fmi2Error;
    }
    PyGILState_STATE g = gil();
    int st = fmi2OK;
    char *buf;
    Py_ssize_t n;
    if (state_bytes(c, s) && py.PyBytes_AsStringAndSize(s->bytes, &buf, &n) == 0) *size = (size_t)n;
    else st = fmi2Error;
    st = finish(c, "fmi2SerializedFMUstateSize", st);
    ungil(g);
    return (fmi2Status)st;
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate, fmi2Byte out[], size_t size) {
    ENTER(fmi2SerializeFMUstate)
    State *s = find_state(c, FMUstate);
    if (!s || !s->obj || (!out && size)) {
        logf_(c, fmi2Error, "%s: fmi2SerializeFMUstate: %s", c->name,
              s ? "NULL buffer" : "not a state of this instance");
        return fmi2Error;
    }
    PyGILState_STATE g = gil();
    int st = fmi2OK;
    char *buf;
    Py_ssize_t n;
    if (state_bytes(c, s) && py.PyBytes_AsStringAndSize(s->bytes, &buf, &n) == 0) {
        if ((size_t)n > size) {
            logf_(c, fmi2Error, "%s: fmi2SerializeFMUstate: the buffer has %zu bytes, the state needs %zd "
                  "(fmi2SerializedFMUstateSize)", c->name, size, n);
            st = fmi2Error;
        } else {
            memcpy(out, buf, (size_t)n);
        }
    } else {
        st = fmi2Error;
    }
    st = finish(c, "fmi2SerializeFMUstate", st);
    ungil(g);
    return (fmi2Status)st;
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte data[], size_t size,
                                          fmi2FMUstate *FMUstate) {
    ENTER(fmi2DeSerializeFMUstate)
    if (!FMUstate || (!data && size)) {
        logf_(c, fmi2Error, "%s: fmi2DeSerializeFMUstate with a NULL %s", c->name, FMUstate ? "buffer" : "FMUstate");
        return fmi2Error;
    }
    State *target = NULL;
    if (*FMUstate) {
        target = find_state(c, *FMUstate);
        if (!target) {
            logf_(c, fmi2Error, "%s: fmi2DeSerializeFMUstate: *FMUstate is neither NULL nor a state of this "
                  "instance", c->name);
            return fmi2Error;
        }
    }
    PyGILState_STATE g = gil();
    int st = fmi2OK;
    PyObject *f = py.PyDict_GetItemString(g_helpers, "state_from_bytes");
    py.Py_IncRef(c->slave);
    PyObject *args = tuple_of(2, c->slave, py.PyBytes_FromStringAndSize(data ? data : "", (Py_ssize_t)size));
    PyObject *obj = py.PyObject_CallObject(f, args);
    py.Py_DecRef(args);
    if (!obj) {
        PyObject *t = NULL, *v = NULL, *tb = NULL;
        py.PyErr_Fetch(&t, &v, &tb);
        const char *text = NULL;
        PyObject *sv = v ? py.PyObject_Str(v) : NULL;
        if (sv) text = py.PyUnicode_AsUTF8AndSize(sv, NULL);
        py.PyErr_Clear();
        logf_(c, fmi2Error, "%s: fmi2DeSerializeFMUstate: %zu bytes that are not a state of this FMU (%s)", c->name,
              size, text ? text : "unreadable");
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
            *FMUstate = s;
        } else {
            py.Py_DecRef(obj);
            st = fmi2Error;
        }
    }
    st = finish(c, "fmi2DeSerializeFMUstate", st);
    ungil(g);
    return (fmi2Status)st;
}
