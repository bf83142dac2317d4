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
 *
 * This header is the layer's internal interface: its files are fmi2c_python.c (finding and starting
 * Python), fmi2c_calls.c (logging, calls into the slave, instance checks), fmi2c_slave.c (creating and
 * releasing the slave, get/set through its methods, the FMU-state store), fmi2c_entry.c (the FMI entry
 * points), fmi2c_state.c (FMU states) and the helper program fmi2c_helpers.py. The FMI 3.0 library for
 * Python slaves is the same files with fmi3c_entry.c (the FMI 3.0 entry points on an FMI 3 view of the
 * slave's variables) instead of fmi2c_entry.c and fmi2c_state.c; an Inst then has fmi3 set. Every function here has
 * hidden visibility (-fvisibility=hidden): only the fmi2* entry points (EXPORT) leave the library.
 */
#ifndef SUBCONTACT_FMI2C_H
#define SUBCONTACT_FMI2C_H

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

typedef struct {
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
} PyApi;
extern PyApi py;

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


/* ---------------------------------------------------------------------------------------------- */
/* Library state                                                                                   */
/* ---------------------------------------------------------------------------------------------- */
extern pthread_mutex_t g_lock;
extern int g_ready;                 /* symbols resolved, interpreter running, helpers loaded */
extern char g_failure[8192];            /* why not (what was tried), when g_ready stays 0 */
extern PyObject *g_helpers;      /* dict of the helper functions */
extern PyObject *g_none;         /* Python's None (borrowed from the helpers' namespace) */
extern __thread int tl_pinned;      /* this host thread has a persistent Python thread state */

#define MAGIC 0x53554243u               /* "SUBC" */
#define STATE_MAGIC 0x53544154u         /* "STAT" */

typedef struct State {
    unsigned int magic;
    struct State *next;
    PyObject *obj;                      /* the slave's state object */
    PyObject *bytes;                    /* its serialization (cached by SerializedFMUstateSize) */
    unsigned int fmi_state;             /* the instance's FMI state when it was taken; 0: deserialized */
    /* the FMI 3.0 layer's own part of a state (fmi3c_entry.c): time, start time, active clocks */
    double time, start_time;
    unsigned int active;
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
    /* FMI 3.0 (fmi3c_entry.c; zero for an FMI 2.0 instance) */
    int fmi3;                           /* 1: an FMI 3.0 instance: logger3, not logger */
    void *logger3;                      /* fmi3LogMessageCallback */
    struct View3 *view3;                /* the FMI 3 variables onto the slave's (resources/subcontact_fmi3.txt) */
    int event_mode_used;
    double time, start_time;            /* the communication point (the FMI 3 variable time) */
    unsigned int active;                /* bit k: clock k is active (event mode) */
    unsigned int interval_told;         /* bit k: fmi3GetIntervalDecimal has given clock k's interval */
    unsigned int *scratch_vr;           /* the slave's value references of one get/set call */
    double *scratch;                    /* values of one get/set call (conversions) */
    size_t nscratch;
} Inst;

static const char *const STATUS_CATEGORY[] = {"logStatusOK", "logStatusWarning", "logStatusDiscard",
                                        "logStatusError", "logStatusFatal", "logStatusPending"};


/* key=value lines of resources/subcontact_fmi2c.txt (written by `subcontact build`) */
typedef struct {
    char module[512], cls[256], guid[128], python[4096], libpython[4096], site[16384];
    char pyconfig[512], home[4096], paths[16384];   /* the build Python's PyConfig layout, home, stdlib paths */
} Config;

/* host threads' Python thread states (fmi2c_python.c) */
extern pthread_key_t g_tstate_key;
extern pthread_once_t g_tstate_once;
extern int g_tstate_key_ok;

/* fmi2c_python.c */
void read_config(const char *resources, Config *cfg, int *found);
int ensure_python(const Config *cfg);
void tstate_key_init(void);

/* fmi2c_calls.c */
void logf_(const Inst *c, int status, const char *fmt, ...);
void log_early(const fmi2CallbackFunctions *f, fmi2String name, int on, const char *fmt, ...);
int worst(int a, int b);
int report_exception(Inst *c, const char *call);
int drain(Inst *c);
PyObject *call(Inst *c, const char *method, PyObject *args);
PyObject *tuple_of(int n, ...);
int finish(Inst *c, const char *callname, int st);
int status_of(PyObject *r, int false_status);
PyObject *new_none(void);
int check_vrs(Inst *c, const char *fn, const fmi2ValueReference *vr, size_t n, const void *values,
                     int kind);
__attribute__((noinline, cold)) int wrong_state(Inst *c, const char *fn, unsigned int allowed);

/* fmi2c_slave.c: what the FMI 2.0 and FMI 3.0 entry points share */
char *uri_to_path(const char *uri, const char **why);
char *own_resources(char *model, size_t nmodel);
void release_states(Inst *c);
void release_slave(Inst *c);
void release_python(Inst *c);
void free_inst(Inst *c);
int create_slave(Inst *c);
char *dupstr(const char *s);
PyObject *vr_list(const fmi2ValueReference *vr, size_t n);
int get_values(Inst *c, const char *getter, const fmi2ValueReference *vr, size_t n, void *out, int kind);
int set_values(Inst *c, const char *setter, const fmi2ValueReference *vr, size_t n, const void *in, int kind);
State *find_state(Inst *c, fmi2FMUstate s);
State *new_state(Inst *c);
void unlink_state(Inst *c, State *s);
int slave_configured(Inst *c);
int state_bytes(Inst *c, State *s);

/* fmi2c_entry.c */
EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn);
EXPORT fmi2Status fmi2Terminate(fmi2Component comp);
EXPORT fmi2Status fmi2Reset(fmi2Component comp);

/* fmi2c_state.c */
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate);

/* the GIL for a call; Python is usable (hot path: inline in every file) */
/* The GIL for a call. A host thread without a Python thread state gets one that stays (PyGILState
 * counter left at 1 by this one-time Ensure + SaveThread), so later calls neither create nor delete. */
static inline int python_alive(void) { return g_ready && py.Py_IsInitialized(); }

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

static inline Inst *inst(fmi2Component comp) {
    Inst *c = (Inst *)comp;
    if (!c || c->magic != MAGIC) return NULL;
    return c;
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

#endif
