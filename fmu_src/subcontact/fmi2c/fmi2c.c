/*
 * subcontact's FMI 2.0 co-simulation layer (docs/performance.md, plant_fmu/README.md "Use in other tools").
 *
 * One shared library, copied into every FMU as binaries/linux64/<modelIdentifier>.so, that drives the
 * FMU's Python slave object (a pythonfmu Fmi2Slave subclass, found from resources/subcontact_fmi2c.txt
 * or resources/slavemodule.txt). It replaces pythonfmu 0.7.0's binary; see the toolchain notes for the
 * defects that made this necessary. Design:
 *
 * - No link against libpython: the few functions of Python's C API used here are looked up with dlsym,
 *   first in the process (a Python host has them), else from a libpython loaded with RTLD_GLOBAL:
 *   $SUBCONTACT_LIBPYTHON, then the one recorded at build time, then the one of `python3` on PATH.
 *   No Python.h: the functions used are declared here, and the one version-specific layout, PyConfig's,
 *   comes from the build's headers through resources/subcontact_fmi2c.txt (legacy flags for another
 *   version), so any CPython 3.8+ works. If none loads, fmi2Instantiate logs what it tried and returns NULL.
 * - A native host gets one interpreter for the process, started by the first instance and never finalised:
 *   no library destructor at all, hence no use after free at exit. It starts isolated (PyConfig, see
 *   init_isolated): no PYTHON* variable of the host's environment reaches it, and a failed start is a
 *   status that fmi2Instantiate logs before returning NULL. Python's signal handlers are not installed.
 * - FMI 2.0 state machine: each instance's state (instantiated, initializationMode, stepComplete, ...);
 *   a call the standard's table does not allow in that state is fmi2Error with a log line, nothing done.
 * - Threads: each host thread gets one persistent Python thread state the first time it calls in (the
 *   PyGILState counter is left at 1), so no call creates or destroys one; it is deleted when that host
 *   thread exits (a pthread key destructor). A Python host's threads already have theirs. Every call
 *   holds the GIL only while Python runs.
 * - Start-up: every FMU has its own copy of this library, so the interpreter start is serialised by a
 *   process-wide lock (an abstract Unix socket name holding the pid) and slave creation (imports with
 *   the FMU's resources on sys.path) by one Python lock shared through sys.modules: host threads may
 *   make the first instances of different FMUs at the same time.
 * - Hot path: when the slave's class exports a C interface (subcontact's compiled glue: capsules in
 *   its module's __pyx_capi__, signatures checked), fmi2GetReal/SetReal/DoStep call those C functions
 *   with the caller's arrays: no Python call, no list. Otherwise (pure-Python glue) they call the
 *   slave's get_real/set_real/do_step methods.
 * - Status: value references, types, NULL arrays and NaN/inf times are checked here (fmi2Error with a
 *   log line, before any Python runs). A call's status is the worst of what the slave returned and what
 *   it logged during the call; a Python exception is logged (type, message, traceback) and becomes
 *   fmi2Error: nothing here raises, aborts or frees twice. Errors are always logged; other messages
 *   when logging is on.
 */
#define _GNU_SOURCE
#include <ctype.h>
#include <dlfcn.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/types.h>
#include <sys/un.h>
#include <time.h>
#include <unistd.h>
#include <wchar.h>

#define EXPORT __attribute__((visibility("default")))

/* ---------------------------------------------------------------------------------------------- */
/* FMI 2.0 types (platform "default")                                                              */
/* ---------------------------------------------------------------------------------------------- */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);
typedef struct {
    const fmi2CallbackLogger logger;
    const fmi2CallbackAllocateMemory allocateMemory;
    const fmi2CallbackFreeMemory freeMemory;
    const fmi2StepFinished stepFinished;
    const fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;
#define fmi2True 1
#define fmi2False 0

/* ---------------------------------------------------------------------------------------------- */
/* The Python C API functions used (resolved at run time)                                          */
/* ---------------------------------------------------------------------------------------------- */
typedef struct _object PyObject;
typedef ssize_t Py_ssize_t;
typedef int PyGILState_STATE;
#define PY_GILSTATE_UNLOCKED 1   /* PyGILState_UNLOCKED: stable since Python 2.3 */
#define PY_FILE_INPUT 257   /* Py_file_input: stable since Python 2 */
/* PyStatus and PyWideStringList: the same layout in every CPython since 3.8. PyPreConfig and PyConfig are
 * not: their sizes and the offsets of the few fields set here are recorded at build time from the build
 * Python's headers (resources/subcontact_fmi2c.txt, "pyconfig") and used only with that Python's version. */
typedef struct { int type; const char *func; const char *err_msg; int exitcode; } PyStatus;
typedef struct { Py_ssize_t length; wchar_t **items; } PyWideStringList;

static struct {
    int (*Py_IsInitialized)(void);
    void (*Py_InitializeEx)(int);
    void (*Py_SetProgramName)(const wchar_t *);          /* optional (deprecated in 3.11) */
    wchar_t *(*Py_DecodeLocale)(const char *, size_t *);
    void *(*PyEval_SaveThread)(void);
    void (*PyEval_RestoreThread)(void *);
    void (*PyThreadState_Clear)(void *);
    void (*PyThreadState_DeleteCurrent)(void);
    PyGILState_STATE (*PyGILState_Ensure)(void);
    void (*PyGILState_Release)(PyGILState_STATE);
    void *(*PyGILState_GetThisThreadState)(void);
    PyObject *(*PyImport_ImportModule)(const char *);
    PyObject *(*PyObject_GetAttrString)(PyObject *, const char *);
    PyObject *(*PyObject_CallObject)(PyObject *, PyObject *);
    PyObject *(*PyObject_Str)(PyObject *);
    int (*PyObject_IsTrue)(PyObject *);
    PyObject *(*PyTuple_New)(Py_ssize_t);
    int (*PyTuple_SetItem)(PyObject *, Py_ssize_t, PyObject *);
    PyObject *(*PyDict_New)(void);
    PyObject *(*PyDict_GetItemString)(PyObject *, const char *);
    PyObject *(*PyUnicode_FromString)(const char *);
    PyObject *(*PyUnicode_DecodeFSDefault)(const char *);
    const char *(*PyUnicode_AsUTF8AndSize)(PyObject *, Py_ssize_t *);
    PyObject *(*PyLong_FromUnsignedLong)(unsigned long);
    PyObject *(*PyLong_FromLong)(long);
    long (*PyLong_AsLong)(PyObject *);
    PyObject *(*PyFloat_FromDouble)(double);
    double (*PyFloat_AsDouble)(PyObject *);
    PyObject *(*PyBool_FromLong)(long);
    PyObject *(*PyList_New)(Py_ssize_t);
    int (*PyList_SetItem)(PyObject *, Py_ssize_t, PyObject *);
    Py_ssize_t (*PySequence_Size)(PyObject *);
    PyObject *(*PySequence_GetItem)(PyObject *, Py_ssize_t);
    PyObject *(*PyBytes_FromStringAndSize)(const char *, Py_ssize_t);
    int (*PyBytes_AsStringAndSize)(PyObject *, char **, Py_ssize_t *);
    PyObject *(*PyErr_Occurred)(void);
    void (*PyErr_Fetch)(PyObject **, PyObject **, PyObject **);
    void (*PyErr_NormalizeException)(PyObject **, PyObject **, PyObject **);
    void (*PyErr_Clear)(void);
    const char *(*PyCapsule_GetName)(PyObject *);
    void *(*PyCapsule_GetPointer)(PyObject *, const char *);
    PyObject *(*PyRun_String)(const char *, int, PyObject *, PyObject *);
    PyObject *(*PyEval_GetBuiltins)(void);
    int (*PyDict_SetItemString)(PyObject *, const char *, PyObject *);
    void (*Py_IncRef)(PyObject *);
    void (*Py_DecRef)(PyObject *);
    /* isolated start-up (3.8+): the PyConfig API, or the legacy flags where its layout is not known */
    const char *(*Py_GetVersion)(void);
    void (*PyPreConfig_InitIsolatedConfig)(void *);
    PyStatus (*Py_PreInitialize)(const void *);
    void (*PyConfig_InitIsolatedConfig)(void *);
    PyStatus (*PyConfig_SetBytesString)(void *, wchar_t **, const char *);
    PyStatus (*PyWideStringList_Append)(PyWideStringList *, const wchar_t *);
    PyStatus (*Py_InitializeFromConfig)(const void *);
    void (*PyConfig_Clear)(void *);
    void (*PyMem_RawFree)(void *);
    int (*PyStatus_Exception)(PyStatus);
    int *Py_IgnoreEnvironmentFlag;
    int *Py_NoUserSiteDirectory;
} py;

#define PY_REQUIRED(name) {#name, (void **)&py.name, 1}
#define PY_OPTIONAL(name) {#name, (void **)&py.name, 0}
static const struct { const char *name; void **slot; int required; } PY_SYMBOLS[] = {
    PY_REQUIRED(Py_IsInitialized), PY_REQUIRED(Py_InitializeEx), PY_OPTIONAL(Py_SetProgramName),
    PY_REQUIRED(Py_DecodeLocale), PY_REQUIRED(PyEval_SaveThread), PY_REQUIRED(PyEval_RestoreThread),
    PY_OPTIONAL(PyThreadState_Clear), PY_OPTIONAL(PyThreadState_DeleteCurrent),
    PY_REQUIRED(PyGILState_Ensure),
    PY_REQUIRED(PyGILState_Release), PY_REQUIRED(PyGILState_GetThisThreadState),
    PY_REQUIRED(PyImport_ImportModule), PY_REQUIRED(PyObject_GetAttrString), PY_REQUIRED(PyObject_CallObject),
    PY_REQUIRED(PyObject_Str), PY_REQUIRED(PyObject_IsTrue), PY_REQUIRED(PyTuple_New),
    PY_REQUIRED(PyTuple_SetItem), PY_REQUIRED(PyDict_New), PY_REQUIRED(PyDict_GetItemString),
    PY_REQUIRED(PyUnicode_FromString), PY_REQUIRED(PyUnicode_DecodeFSDefault), PY_REQUIRED(PyUnicode_AsUTF8AndSize), PY_REQUIRED(PyLong_FromUnsignedLong),
    PY_REQUIRED(PyLong_FromLong), PY_REQUIRED(PyLong_AsLong), PY_REQUIRED(PyFloat_FromDouble),
    PY_REQUIRED(PyFloat_AsDouble), PY_REQUIRED(PyBool_FromLong), PY_REQUIRED(PyList_New),
    PY_REQUIRED(PyList_SetItem), PY_REQUIRED(PySequence_Size), PY_REQUIRED(PySequence_GetItem),
    PY_REQUIRED(PyBytes_FromStringAndSize), PY_REQUIRED(PyBytes_AsStringAndSize), PY_REQUIRED(PyErr_Occurred),
    PY_REQUIRED(PyErr_Fetch), PY_REQUIRED(PyErr_NormalizeException), PY_REQUIRED(PyErr_Clear),
    PY_REQUIRED(PyCapsule_GetName), PY_REQUIRED(PyCapsule_GetPointer), PY_REQUIRED(PyRun_String),
    PY_REQUIRED(PyEval_GetBuiltins), PY_REQUIRED(PyDict_SetItemString), PY_REQUIRED(Py_IncRef),
    PY_REQUIRED(Py_DecRef), PY_OPTIONAL(Py_GetVersion), PY_OPTIONAL(PyPreConfig_InitIsolatedConfig),
    PY_OPTIONAL(Py_PreInitialize), PY_OPTIONAL(PyConfig_InitIsolatedConfig), PY_OPTIONAL(PyConfig_SetBytesString),
    PY_OPTIONAL(PyWideStringList_Append), PY_OPTIONAL(Py_InitializeFromConfig), PY_OPTIONAL(PyConfig_Clear), PY_OPTIONAL(PyMem_RawFree),
    PY_OPTIONAL(PyStatus_Exception), PY_OPTIONAL(Py_IgnoreEnvironmentFlag), PY_OPTIONAL(Py_NoUserSiteDirectory),
};
#define NSYM (sizeof(PY_SYMBOLS) / sizeof(PY_SYMBOLS[0]))

/* The C interface of a compiled slave (fmu_glue/slave.pxd); each returns an fmi2Status, or -1 with a
 * Python exception set. The capsule names are Cython's signature strings, checked before use. */
typedef int (*get_real_fn)(PyObject *, const unsigned int *, size_t, double *);
typedef int (*set_real_fn)(PyObject *, const unsigned int *, size_t, const double *);
typedef int (*do_step_fn)(PyObject *, double, double);
static const struct { const char *name; const char *signature; } CAPI[3] = {
    {"fmi2c_get_real", "int (PyObject *, unsigned int const *, size_t, double *)"},
    {"fmi2c_set_real", "int (PyObject *, unsigned int const *, size_t, double const *)"},
    {"fmi2c_do_step", "int (PyObject *, double, double)"},
};

/* Python helpers run once per process per library copy (kept in a private dict) */
static const char *HELPERS =
    "import sys as _sys, os as _os, importlib as _importlib, traceback as _traceback\n"
    "def describe(t, v, tb):\n"
    "    try:\n"
    "        return ''.join(_traceback.format_exception(t, v, tb)).rstrip()\n"
    "    except BaseException:\n"
    "        return repr(v)\n"
    "def setup_paths(exe, site_dirs):\n"
    "    import site\n"
    "    if exe and not _sys.executable:\n"
    "        _sys.executable = exe\n"
    "    for p in site_dirs.split(_os.pathsep):\n"
    "        if p and _os.path.isdir(p) and p not in _sys.path:\n"
    "            site.addsitedir(p)\n"
    "def _kind(var):\n"
    "    for c in type(var).__mro__:\n"
    "        k = {'Real': 'R', 'Integer': 'I', 'Boolean': 'B', 'String': 'S'}.get(c.__name__)\n"
    "        if k:\n"
    "            return k\n"
    "    return '?'\n"
    "def _find_class(mod, name):\n"
    "    cls = getattr(mod, name, None) if name else None\n"
    "    if isinstance(cls, type):\n"
    "        return cls\n"
    "    import inspect\n"
    "    found = [c for _, c in inspect.getmembers(mod, inspect.isclass)\n"
    "             if any(b.__name__ == 'Fmi2Slave' for b in c.__mro__[1:]) and not inspect.isabstract(c)]\n"
    "    if not found:\n"
    "        raise LookupError(f'module {mod.__name__} defines no Fmi2Slave subclass named {name!r}')\n"
    "    return max(found, key=lambda c: len(c.__mro__))\n"
    "def _capi(cls):\n"
    "    # the C functions of the class that defines them, unless a subclass overrides what they stand for\n"
    "    for base in cls.__mro__:\n"
    "        capi = base.__dict__.get('_fmi2c_capi')\n"
    "        if isinstance(capi, dict):\n"
    "            same = all(getattr(cls, m, None) is getattr(base, m, None)\n"
    "                       for m in base.__dict__.get('_fmi2c_methods', ()))\n"
    "            return capi if same else {}\n"
    "    return {}\n"
    "def _shared_lock():\n"
    "    # one lock for every copy of this library in the process (each FMU has its own copy and helpers):\n"
    "    # creating a slave puts the FMU's resources on sys.path for its imports, which must not interleave\n"
    "    import types, threading\n"
    "    m = types.ModuleType('_subcontact_fmi2c_shared', 'shared by the subcontact FMI layers of this process')\n"
    "    m.create_lock = threading.RLock()\n"
    "    return _sys.modules.setdefault(m.__name__, m).create_lock\n"
    "_CREATE_LOCK = _shared_lock()\n"
    "def create(resources, module, name, instance_name, visible):\n"
    "    res = _os.path.realpath(resources)\n"
    "    with _CREATE_LOCK:\n"
    "        added = res not in [_os.path.realpath(p) for p in _sys.path if p]\n"
    "        if added:\n"
    "            _sys.path.insert(0, res)\n"
    "        try:\n"
    "            cls = _find_class(_importlib.import_module(module), name)\n"
    "            slave = cls(instance_name=instance_name, resources=res, visible=bool(visible))\n"
    "        finally:\n"
    "            if added:\n"
    "                try:\n"
    "                    _sys.path.remove(res)\n"
    "                except ValueError:\n"
    "                    pass\n"
    "    n = max(slave.vars, default=-1) + 1\n"
    "    kinds = bytearray(b'\\0' * n)\n"
    "    for vr, var in slave.vars.items():\n"
    "        kinds[vr] = ord(_kind(var))\n"
    "    return slave, bytes(kinds), slave.log_queue, _capi(type(slave))\n"
    "NONE = None\n"
    "def drain(queue):\n"
    "    out = [(int(m.status), str(m.category or ''), str(m.msg)) for m in queue]\n"
    "    del queue[:len(out)]\n"
    "    return out\n"
    "def state_bytes(slave, state):\n"
    "    b = slave._fmu_state_to_bytes(state)\n"
    "    if not isinstance(b, (bytes, bytearray)):\n"
    "        raise TypeError(f'_fmu_state_to_bytes returned {type(b).__name__}, not bytes')\n"
    "    return bytes(b)\n"
    "def state_from_bytes(slave, data):\n"
    "    state = slave._fmu_state_from_bytes(data)\n"
    "    check = getattr(slave, '_check_fmu_state', None)\n"
    "    if check is not None:\n"
    "        check(state)\n"
    "    return state\n";

/* ---------------------------------------------------------------------------------------------- */
/* Library state                                                                                   */
/* ---------------------------------------------------------------------------------------------- */
static pthread_mutex_t g_lock = PTHREAD_MUTEX_INITIALIZER;
static int g_ready = 0;                 /* symbols resolved, interpreter running, helpers loaded */
static char g_failure[8192];            /* why not (what was tried), when g_ready stays 0 */
static PyObject *g_helpers = NULL;      /* dict of the helper functions */
static PyObject *g_none = NULL;         /* Python's None (borrowed from the helpers' namespace) */
static __thread int tl_pinned = 0;      /* this host thread has a persistent Python thread state */

#define MAGIC 0x53554243u               /* "SUBC" */
#define STATE_MAGIC 0x53544154u         /* "STAT" */

typedef struct State {
    unsigned int magic;
    struct State *next;
    PyObject *obj;                      /* the slave's state object */
    PyObject *bytes;                    /* its serialization (cached by SerializedFMUstateSize) */
    unsigned int fmi_state;             /* the instance's FMI state when it was taken; 0: deserialized */
} State;

/* The FMI 2.0 co-simulation states (the standard's section 4.2.4), one bit each; stepInProgress and
 * stepCanceled never occur (doStep always completes) */
enum {
    ST_INSTANTIATED = 1u << 0,
    ST_INIT = 1u << 1,                  /* initializationMode */
    ST_STEP_COMPLETE = 1u << 2,
    ST_STEP_FAILED = 1u << 3,           /* the last doStep returned fmi2Discard */
    ST_TERMINATED = 1u << 4,
    ST_ERROR = 1u << 5,                 /* initialization or fmi2Reset failed */
};
/* where each call is allowed (the standard's table; fmi2Reset, fmi2FreeInstance, fmi2SetDebugLogging and
 * the FMU state functions: in every state) */
#define IN_SETUP ST_INSTANTIATED
#define IN_ENTER_INIT ST_INSTANTIATED
#define IN_EXIT_INIT ST_INIT
#define IN_TERMINATE (ST_STEP_COMPLETE | ST_STEP_FAILED)
#define IN_DO_STEP ST_STEP_COMPLETE
/* fmi2Get*: the table has them from initializationMode on; here also in instantiated (the start values,
 * read-only: tools and the project's tests read them before initialization) */
#define IN_GET (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)
#define IN_SET (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE)
#define IN_ANY (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)
static const char *const STATE_NAME[] = {"instantiated", "initializationMode", "stepComplete", "stepFailed",
                                         "terminated", "error"};

typedef struct {
    unsigned int magic;
    unsigned int state;                 /* one of ST_* */
    char *name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    int logging_on;
    int all_categories;
    unsigned int categories;            /* bit per status: log messages of that status */
    PyObject *slave;
    PyObject *log_queue;
    unsigned int nvars;
    unsigned char *kinds;               /* 'R' 'I' 'B' 'S' per value reference, 0: no variable */
    get_real_fn c_get_real;
    set_real_fn c_set_real;
    do_step_fn c_do_step;
    State *states;
    char **strings;                     /* fmi2GetString's results, valid until the next call */
    size_t nstrings;
    char *resources;
    char *module;
    char *cls;
    int visible;
} Inst;

static const char *STATUS_CATEGORY[] = {"logStatusOK", "logStatusWarning", "logStatusDiscard",
                                        "logStatusError", "logStatusFatal", "logStatusPending"};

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
static void deliver(const Inst *c, int status, const char *category, const char *text) {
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

static void logf_(const Inst *c, int status, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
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

static void logf_(const Inst *c, int status, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, status, fmt, ap);
    va_end(ap);
}

/* Logging before an instance exists (fmi2Instantiate's failures): when logging is on, and always when
 * Python cannot be started (the only way to say why fmi2Instantiate returns NULL) */
static void log_early(const fmi2CallbackFunctions *f, fmi2String name, int on, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
static void log_early(const fmi2CallbackFunctions *f, fmi2String name, int on, const char *fmt, ...) {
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
/* Finding and starting Python                                                                     */
/* ---------------------------------------------------------------------------------------------- */
static void note(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static void note(const char *fmt, ...) {
    size_t used = strlen(g_failure);
    if (used + 2 >= sizeof g_failure) return;
    if (used) {
        strcat(g_failure, "; ");
        used += 2;
    }
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(g_failure + used, sizeof g_failure - used, fmt, ap);
    va_end(ap);
}

static int resolve(void *handle, const char **missing) {
    for (size_t i = 0; i < NSYM; i++) {
        void *p = dlsym(handle, PY_SYMBOLS[i].name);
        if (!p && PY_SYMBOLS[i].required) {
            *missing = PY_SYMBOLS[i].name;
            return 0;
        }
        *PY_SYMBOLS[i].slot = p;
    }
    return 1;
}

static char *dupstr_(const char *s) {
    size_t n = strlen(s) + 1;
    char *d = malloc(n);
    if (d) memcpy(d, s, n);
    return d;
}

/* key=value lines of resources/subcontact_fmi2c.txt (written by `subcontact build`) */
typedef struct {
    char module[512], cls[256], guid[128], python[4096], libpython[4096], site[16384];
    char pyconfig[512], home[4096], paths[16384];   /* the build Python's PyConfig layout, home, stdlib paths */
} Config;

static void read_config(const char *resources, Config *cfg, int *found) {
    memset(cfg, 0, sizeof *cfg);
    *found = 0;
    char path[4608];
    snprintf(path, sizeof path, "%s/subcontact_fmi2c.txt", resources);
    FILE *f = fopen(path, "r");
    if (f) {
        *found = 1;
        char line[16640];
        while (fgets(line, sizeof line, f)) {
            line[strcspn(line, "\r\n")] = 0;
            char *eq = strchr(line, '=');
            if (!eq) continue;
            *eq = 0;
            const char *k = line, *v = eq + 1;
            if (!strcmp(k, "module")) snprintf(cfg->module, sizeof cfg->module, "%s", v);
            else if (!strcmp(k, "class")) snprintf(cfg->cls, sizeof cfg->cls, "%s", v);
            else if (!strcmp(k, "guid")) snprintf(cfg->guid, sizeof cfg->guid, "%s", v);
            else if (!strcmp(k, "python")) snprintf(cfg->python, sizeof cfg->python, "%s", v);
            else if (!strcmp(k, "libpython")) snprintf(cfg->libpython, sizeof cfg->libpython, "%s", v);
            else if (!strcmp(k, "site")) snprintf(cfg->site, sizeof cfg->site, "%s", v);
            else if (!strcmp(k, "pyconfig")) snprintf(cfg->pyconfig, sizeof cfg->pyconfig, "%s", v);
            else if (!strcmp(k, "home")) snprintf(cfg->home, sizeof cfg->home, "%s", v);
            else if (!strcmp(k, "paths")) snprintf(cfg->paths, sizeof cfg->paths, "%s", v);
        }
        fclose(f);
    }
    if (!cfg->module[0]) {   /* a plain pythonfmu FMU: the module name only */
        snprintf(path, sizeof path, "%s/slavemodule.txt", resources);
        f = fopen(path, "r");
        if (f) {
            if (fgets(cfg->module, sizeof cfg->module, f)) cfg->module[strcspn(cfg->module, "\r\n \t")] = 0;
            fclose(f);
        }
    }
}

/* Ask an interpreter for its shared libpython, executable and site-packages (one line each). */
static int ask_python(const char *exe, char *lib, size_t nlib, char *real_exe, size_t nexe, char *site,
                      size_t nsite) {
    char cmd[4608];
    /* the interpreter's own answer: LIBDIR/INSTSONAME when Python was built shared */
    snprintf(cmd, sizeof cmd,
             "'%s' -I -c \"import os,sys,site,sysconfig as s;v=s.get_config_var;"
             "print(os.path.join(v('LIBDIR') or '', v('INSTSONAME') or v('LDLIBRARY') or '') "
             "if v('Py_ENABLE_SHARED') else '');print(sys.executable);"
             "print(os.pathsep.join(site.getsitepackages()))\" 2>/dev/null",
             exe);
    if (strchr(exe, '\'')) return 0;
    FILE *p = popen(cmd, "r");
    if (!p) return 0;
    int ok = fgets(lib, (int)nlib, p) && fgets(real_exe, (int)nexe, p) && fgets(site, (int)nsite, p);
    int rc = pclose(p);
    if (!ok || rc != 0) return 0;
    lib[strcspn(lib, "\r\n")] = 0;
    real_exe[strcspn(real_exe, "\r\n")] = 0;
    site[strcspn(site, "\r\n")] = 0;
    return 1;
}

static int try_lib(const char *what, const char *lib) {
    if (!lib || !*lib) return 0;
    void *h = dlopen(lib, RTLD_NOW | RTLD_GLOBAL);
    if (!h) {
        note("%s %s: %s", what, lib, dlerror());
        return 0;
    }
    const char *missing = NULL;
    if (!resolve(h, &missing)) {
        note("%s %s: no symbol %s", what, lib, missing);
        return 0;
    }
    return 1;
}

static int status_failed(PyStatus st) {
    return py.PyStatus_Exception ? py.PyStatus_Exception(st) : st.type != 0;
}

/* "3.11 <sizeof PyPreConfig> <utf8_mode> <sizeof PyConfig> <program_name> <home> <executable>
 * <module_search_paths_set> <module_search_paths> <install_signal_handlers>" (offsets in bytes) */
typedef struct {
    int major, minor;
    size_t pre_size, pre_utf8_mode, size, program_name, home, executable, paths_set, paths, signals;
} Layout;

static int layout_for_running_python(const Config *cfg, Layout *l) {
    if (!cfg->pyconfig[0] || !py.Py_GetVersion || !py.PyPreConfig_InitIsolatedConfig || !py.Py_PreInitialize ||
        !py.PyConfig_InitIsolatedConfig || !py.PyConfig_SetBytesString || !py.PyWideStringList_Append ||
        !py.Py_InitializeFromConfig || !py.PyConfig_Clear)
        return 0;
    if (sscanf(cfg->pyconfig, "%d.%d %zu %zu %zu %zu %zu %zu %zu %zu %zu", &l->major, &l->minor, &l->pre_size,
               &l->pre_utf8_mode, &l->size, &l->program_name, &l->home, &l->executable, &l->paths_set, &l->paths,
               &l->signals) != 11)
        return 0;
    int major = 0, minor = 0;
    if (sscanf(py.Py_GetVersion(), "%d.%d", &major, &minor) != 2 || major != l->major || minor != l->minor) return 0;
    size_t fields[] = {l->program_name, l->home, l->executable, l->paths, l->signals, l->paths_set};
    for (size_t i = 0; i < sizeof fields / sizeof fields[0]; i++)
        if (fields[i] + sizeof(PyWideStringList) > l->size) return 0;
    return l->pre_utf8_mode + sizeof(int) <= l->pre_size;
}

/* Start the interpreter of a native host, ignoring the host's environment (PYTHONHOME, PYTHONPATH,
 * PYTHONIOENCODING, PYTHONHASHSEED, PYTHONMALLOC, ... of another Python or of nobody: any of them could make
 * Python's start-up call exit() inside fmi2Instantiate). With the PyConfig layout of this Python's version
 * (recorded at build time): an isolated PyPreConfig (UTF-8 mode) and PyConfig, the program name and executable
 * the interpreter found, and with the build's own libpython its home and standard-library paths; a failure
 * is a status, logged. Another version: the legacy flags (environment ignored, no user site) and the program
 * name. Python's signal handlers are not installed: the host keeps its own. */
static int init_isolated(const Config *cfg, const char *exe, int recorded) {
    static int failed = 0;   /* a failed start leaves a half-initialized runtime: never a second attempt */
    if (failed) {
        note("Python failed to start earlier in this process");
        return 0;
    }
    failed = 1;
    Layout l;
    if (!layout_for_running_python(cfg, &l)) {
        if (py.Py_IgnoreEnvironmentFlag) *py.Py_IgnoreEnvironmentFlag = 1;
        if (py.Py_NoUserSiteDirectory) *py.Py_NoUserSiteDirectory = 1;
        if (exe[0] && py.Py_SetProgramName) {
            wchar_t *w = py.Py_DecodeLocale(exe, NULL);
            if (w) py.Py_SetProgramName(w);   /* must outlive the interpreter: never freed */
        }
        py.Py_InitializeEx(0);
        if (!py.Py_IsInitialized()) {
            note("Py_InitializeEx failed");
            return 0;
        }
        failed = 0;
        return 1;
    }
    /* generous buffers: the layout's sizes are the build's, the same version's */
    char *pre = calloc(1, l.pre_size + 256), *conf = calloc(1, l.size + 1024);
    if (!pre || !conf) {
        free(pre);
        free(conf);
        note("out of memory");
        return 0;
    }
    const char *step = "Py_PreInitialize";
    py.PyPreConfig_InitIsolatedConfig(pre);
    *(int *)(pre + l.pre_utf8_mode) = 1;
    PyStatus st = py.Py_PreInitialize(pre);
    free(pre);
    int ok = !status_failed(st);
    if (ok) {
        py.PyConfig_InitIsolatedConfig(conf);
        *(int *)(conf + l.signals) = 0;
        step = "PyConfig_SetBytesString";
        if (exe[0]) {
            st = py.PyConfig_SetBytesString(conf, (wchar_t **)(conf + l.program_name), exe);
            if ((ok = !status_failed(st))) st = py.PyConfig_SetBytesString(conf, (wchar_t **)(conf + l.executable), exe);
            ok = ok && !status_failed(st);
        }
        if (ok && recorded && cfg->home[0]) {
            st = py.PyConfig_SetBytesString(conf, (wchar_t **)(conf + l.home), cfg->home);
            ok = !status_failed(st);
        }
        if (ok && recorded && cfg->paths[0]) {
            step = "PyWideStringList_Append";
            *(int *)(conf + l.paths_set) = 1;
            char *paths = dupstr_(cfg->paths);
            for (char *save = NULL, *p = paths ? strtok_r(paths, ":", &save) : NULL; ok && p;
                 p = strtok_r(NULL, ":", &save)) {
                wchar_t *w = py.Py_DecodeLocale(p, NULL);
                if (!w) {
                    ok = 0;
                    st.err_msg = "a path that cannot be decoded";
                    st.func = p;
                    break;
                }
                st = py.PyWideStringList_Append((PyWideStringList *)(conf + l.paths), w);   /* copies w */
                if (py.PyMem_RawFree) py.PyMem_RawFree(w);
                ok = !status_failed(st);
            }
            free(paths);
        }
        if (ok) {
            step = "Py_InitializeFromConfig";
            st = py.Py_InitializeFromConfig(conf);
            ok = !status_failed(st);
        }
        py.PyConfig_Clear(conf);
    }
    free(conf);
    if (!ok || !py.Py_IsInitialized()) {
        note("Python %d.%d did not start (%s: %s%s%s)", l.major, l.minor, step,
             st.func ? st.func : "", st.func ? ": " : "", st.err_msg ? st.err_msg : "failed");
        return 0;
    }
    failed = 0;
    return 1;
}

static int start_python(const Config *cfg) {
    const char *missing = NULL;
    char exe[4096] = "", site[16384] = "";
    int recorded = 0;   /* the build's own libpython: its home and standard-library paths apply */
    if (resolve(RTLD_DEFAULT, &missing)) {
        /* the host already has Python (a Python host, or another FMU loaded it) */
    } else {
        int ok = 0;
        const char *env = getenv("SUBCONTACT_LIBPYTHON");
        const char *envexe = getenv("SUBCONTACT_PYTHON");
        if (env && *env) {
            ok = try_lib("$SUBCONTACT_LIBPYTHON =", env);
            if (ok && envexe && *envexe) snprintf(exe, sizeof exe, "%s", envexe);
            else if (ok && cfg->libpython[0] && !strcmp(strrchr(env, '/') ? strrchr(env, '/') : env,
                         strrchr(cfg->libpython, '/') ? strrchr(cfg->libpython, '/') : cfg->libpython)) {
                snprintf(exe, sizeof exe, "%s", cfg->python);   /* same Python version as the build */
                snprintf(site, sizeof site, "%s", cfg->site);
                recorded = !strcmp(env, cfg->libpython);
            }
        } else {
            note("$SUBCONTACT_LIBPYTHON is not set");
        }
        if (!ok && envexe && *envexe) {
            char lib[4096], real[4096], s2[16384];
            if (ask_python(envexe, lib, sizeof lib, real, sizeof real, s2, sizeof s2)) {
                ok = try_lib("the libpython of $SUBCONTACT_PYTHON", lib[0] ? lib : "(static)");
                if (ok) {
                    snprintf(exe, sizeof exe, "%s", real);
                    snprintf(site, sizeof site, "%s", s2);
                }
            } else {
                note("$SUBCONTACT_PYTHON = %s did not run", envexe);
            }
        }
        if (!ok) {
            if (cfg->libpython[0]) {
                ok = try_lib("the build's libpython", cfg->libpython);
                if (ok) {
                    snprintf(exe, sizeof exe, "%s", cfg->python);
                    snprintf(site, sizeof site, "%s", cfg->site);
                    recorded = 1;
                }
            } else {
                note("no libpython recorded at build time");
            }
        }
        if (!ok) {
            char lib[4096], real[4096], s2[16384];
            if (ask_python("python3", lib, sizeof lib, real, sizeof real, s2, sizeof s2)) {
                if (lib[0]) ok = try_lib("the libpython of python3 on PATH", lib);
                else note("python3 on PATH (%s) has no shared libpython", real);
                if (ok) {
                    snprintf(exe, sizeof exe, "%s", real);
                    snprintf(site, sizeof site, "%s", s2);
                }
            } else {
                note("no python3 on PATH");
            }
        }
        if (!ok) return 0;
    }
    PyObject *builtins;
    if (!py.Py_IsInitialized()) {
        /* a native host: one interpreter for the process, never finalised. The program name makes
         * Python find the venv (pyvenv.cfg beside the executable) and its standard library without
         * PYTHONHOME. Py_InitializeEx(0): the host keeps its signal handlers. */
        if (!init_isolated(cfg, exe, recorded)) return 0;
        /* this thread now holds the GIL with its thread state (PyGILState counter 1): release it */
        py.PyEval_SaveThread();
        tl_pinned = 1;
    }
    PyGILState_STATE g = py.PyGILState_Ensure();
    int ok = 0;
    g_helpers = py.PyDict_New();
    builtins = py.PyEval_GetBuiltins();
    if (g_helpers && builtins && py.PyDict_SetItemString(g_helpers, "__builtins__", builtins) == 0) {
        PyObject *r = py.PyRun_String(HELPERS, PY_FILE_INPUT, g_helpers, g_helpers);
        if (r) {
            py.Py_DecRef(r);
            g_none = py.PyDict_GetItemString(g_helpers, "NONE");
            ok = g_none != NULL;
        }
    }
    if (ok && (exe[0] || site[0])) {
        PyObject *f = py.PyDict_GetItemString(g_helpers, "setup_paths");
        PyObject *args = py.PyTuple_New(2);
        py.PyTuple_SetItem(args, 0, py.PyUnicode_FromString(exe));
        py.PyTuple_SetItem(args, 1, py.PyUnicode_FromString(site));
        PyObject *r = f ? py.PyObject_CallObject(f, args) : NULL;
        py.Py_DecRef(args);
        if (r) py.Py_DecRef(r);
        else py.PyErr_Clear();   /* the paths are a help, not a requirement */
    }
    if (!ok) {
        py.PyErr_Clear();
        note("the FMU's Python helpers did not load");
    }
    py.PyGILState_Release(g);
    return ok;
}

/* The process-wide start-up lock. Every FMU has its own copy of this library, with its own statics (g_lock,
 * g_ready), so two host threads that make the first instances of two different FMUs at the same time would
 * both find no interpreter and start one (a crash). This lock is shared by all copies: an abstract Unix
 * socket name (no file) that only one socket in the network namespace can be bound to; its pid makes it
 * this process's. Closing the socket, or the process ending, releases it. Returns the socket, or -1 when
 * sockets cannot be made (then start-up is serialised per FMU only, as before). */
static int startup_lock(void) {
    struct sockaddr_un a;
    memset(&a, 0, sizeof a);
    a.sun_family = AF_UNIX;
    int len = snprintf(a.sun_path + 1, sizeof a.sun_path - 1, "subcontact-fmi2c-startup-%ld", (long)getpid());
    socklen_t size = (socklen_t)(offsetof(struct sockaddr_un, sun_path) + 1 + (size_t)len);
    for (long waited_ms = 0; waited_ms < 600000; waited_ms++) {   /* a start-up takes well under a minute */
        int s = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
        if (s < 0) return -1;
        if (bind(s, (struct sockaddr *)&a, size) == 0) return s;
        int e = errno;
        close(s);
        if (e != EADDRINUSE) return -1;
        struct timespec ms = {0, 1000000};
        nanosleep(&ms, NULL);
    }
    return -1;
}

static int ensure_python(const Config *cfg) {
    pthread_mutex_lock(&g_lock);
    if (!g_ready) {
        /* no interpreter in the process yet (a native host): start it under the process-wide lock. With one
         * running, still wait for the lock, then release it at once: Py_IsInitialized() turns true before the
         * interpreter has run site (its site-packages and .pth paths not yet on sys.path) and before the copy
         * that starts it has loaded its paths, and that copy holds the lock until then (a thread making its
         * first instance meanwhile failed to import numpy). Only a start holds the lock while it waits for
         * the GIL, so a Python host's thread that calls in holding the GIL never waits here for long. */
        const char *missing = NULL;
        int running = resolve(RTLD_DEFAULT, &missing) && py.Py_IsInitialized();
        int lock = startup_lock();
        if (running && lock >= 0) {
            close(lock);
            lock = -1;
        }
        g_failure[0] = 0;
        g_ready = start_python(cfg);
        if (lock >= 0) close(lock);
    }
    int ok = g_ready;
    pthread_mutex_unlock(&g_lock);
    return ok;
}

/* The GIL for a call. A host thread without a Python thread state gets one that stays (PyGILState
 * counter left at 1 by this one-time Ensure + SaveThread), so later calls neither create nor delete. */
/* Python is usable (not finalised by a Python host that is exiting) */
static inline int python_alive(void) { return g_ready && py.Py_IsInitialized(); }

static pthread_key_t g_tstate_key;
static pthread_once_t g_tstate_once = PTHREAD_ONCE_INIT;
static int g_tstate_key_ok = 0;

/* A host thread that got its thread state here exits: delete the state (else every short-lived host thread
 * that called an FMU would leave one behind). glibc has already cleared Python's own thread-local slot for
 * it (keys are cleared in creation order, Python's first), so PyGILState_Release cannot find it: take the
 * GIL with the state, clear it and delete it as the current one (which drops the GIL). Never for the thread
 * that started the interpreter (its state is the main one). The library is never unmapped (-z nodelete),
 * so this function outlives every dlclose. */
static void tstate_gone(void *tstate) {
    if (!tstate || !python_alive()) return;
    py.PyEval_RestoreThread(tstate);
    py.PyThreadState_Clear(tstate);
    py.PyThreadState_DeleteCurrent();
}

static void tstate_key_init(void) {
    g_tstate_key_ok = py.PyThreadState_Clear && py.PyThreadState_DeleteCurrent &&
                      pthread_key_create(&g_tstate_key, tstate_gone) == 0;
}

static inline PyGILState_STATE gil(void) {
    if (__builtin_expect(!tl_pinned, 0)) {
        if (!py.PyGILState_GetThisThreadState()) {
            py.PyGILState_Ensure();
            void *tstate = py.PyEval_SaveThread();
            pthread_once(&g_tstate_once, tstate_key_init);
            if (g_tstate_key_ok) pthread_setspecific(g_tstate_key, tstate);
        }
        tl_pinned = 1;
    }
    return py.PyGILState_Ensure();
}
#define ungil(g) py.PyGILState_Release(g)


/* ---------------------------------------------------------------------------------------------- */
/* Calling the slave                                                                               */
/* ---------------------------------------------------------------------------------------------- */
static int worst(int a, int b) { return a > b ? a : b; }

/* The pending Python exception as an error message; returns fmi2Error. */
static int report_exception(Inst *c, const char *call) {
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
static int drain(Inst *c) {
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
static PyObject *call(Inst *c, const char *method, PyObject *args) {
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

static PyObject *tuple_of(int n, ...) {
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
static int finish(Inst *c, const char *callname, int st) {
    if (py.PyErr_Occurred()) st = worst(st, report_exception(c, callname));
    return worst(st, drain(c));
}

/* Status from a method's return value: False -> fmi2Discard (pythonfmu's convention for do_step and
 * exit_initialization_mode); None/True -> fmi2OK */
static int status_of(PyObject *r, int false_status) {
    if (!r) return fmi2Error;
    int ok = r == g_none || py.PyObject_IsTrue(r) > 0;
    py.PyErr_Clear();
    py.Py_DecRef(r);
    return ok ? fmi2OK : false_status;
}

static PyObject *new_none(void) {
    py.Py_IncRef(g_none);
    return g_none;
}

/* ---------------------------------------------------------------------------------------------- */
/* Instance checks                                                                                 */
/* ---------------------------------------------------------------------------------------------- */
static inline Inst *inst(fmi2Component comp) {
    Inst *c = (Inst *)comp;
    if (!c || c->magic != MAGIC) return NULL;
    return c;
}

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
static int check_vrs(Inst *c, const char *fn, const fmi2ValueReference *vr, size_t n, const void *values,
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
static __attribute__((noinline, cold)) int wrong_state(Inst *c, const char *fn, unsigned int allowed) {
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

/* a live instance whose slave exists (a failed fmi2Reset leaves none), in a live interpreter, in one of the
 * states `allowed` */
#define ENTER_IN(fn, allowed)                                                                          \
    Inst *c = inst(comp);                                                                              \
    if (!c) return fmi2Error;                                                                          \
    if (__builtin_expect(!(c->state & (allowed)), 0) && !wrong_state(c, #fn, (allowed)))               \
        return fmi2Error;                                                                              \
    if (!python_alive()) return fmi2Error;                                                             \
    if (!c->slave) {                                                                                   \
        logf_(c, fmi2Error, "%s: %s: the instance has no slave (a failed fmi2Reset): free it", c->name, \
              #fn);                                                                                    \
        return fmi2Error;                                                                              \
    }
#define ENTER(fn) ENTER_IN(fn, IN_ANY)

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

/* ---------------------------------------------------------------------------------------------- */
/* FMU state                                                                                       */
/* ---------------------------------------------------------------------------------------------- */
static State *find_state(Inst *c, fmi2FMUstate s) {
    for (State *p = c->states; p; p = p->next)
        if ((void *)p == s && p->magic == STATE_MAGIC) return p;
    return NULL;
}

static State *new_state(Inst *c) {
    State *s = calloc(1, sizeof(State));
    if (!s) return NULL;
    s->magic = STATE_MAGIC;
    s->next = c->states;
    c->states = s;
    return s;
}

static void unlink_state(Inst *c, State *s) {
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

/* the glue's slave: 1 initialized, 0 not; -1 another slave class (no such attribute) */
static int slave_configured(Inst *c) {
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

static int state_bytes(Inst *c, State *s) {
    if (s->bytes) return 1;
    PyObject *f = py.PyDict_GetItemString(g_helpers, "state_bytes");
    py.Py_IncRef(c->slave);
    py.Py_IncRef(s->obj);
    PyObject *args = tuple_of(2, c->slave, s->obj);
    s->bytes = py.PyObject_CallObject(f, args);
    py.Py_DecRef(args);
    return s->bytes != NULL;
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
