/*
 * Finding and starting Python: libpython discovery (process, $SUBCONTACT_LIBPYTHON, the
 * build's, python3 on PATH), the isolated interpreter start, the process-wide start-up lock,
 * the helper program (fmi2c_helpers.py) and the host threads' Python thread states.
 *
 * Part of subcontact's FMI 2.0 co-simulation layer (design and internal interface: fmi2c.h).
 */
#include "fmi2c.h"

PyApi py;
pthread_mutex_t g_lock = PTHREAD_MUTEX_INITIALIZER;
int g_ready = 0;                        /* symbols resolved, interpreter running, helpers loaded */
char g_failure[8192];                   /* why not (what was tried), when g_ready stays 0 */
PyObject *g_helpers = NULL;             /* dict of the helper functions */
PyObject *g_none = NULL;                /* Python's None (borrowed from the helpers' namespace) */
__thread int tl_pinned = 0;             /* this host thread has a persistent Python thread state */

/* the helper program, fmi2c_helpers.py, as a C string (fmi2c_helpers.h is generated at build time) */
#include "fmi2c_helpers.h"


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


void read_config(const char *resources, Config *cfg, int *found) {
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

int ensure_python(const Config *cfg) {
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

pthread_key_t g_tstate_key;
pthread_once_t g_tstate_once = PTHREAD_ONCE_INIT;
int g_tstate_key_ok = 0;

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

void tstate_key_init(void) {
    g_tstate_key_ok = py.PyThreadState_Clear && py.PyThreadState_DeleteCurrent &&
                      pthread_key_create(&g_tstate_key, tstate_gone) == 0;
}
