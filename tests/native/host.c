/*
 * A small native FMI 2.0 co-simulation host (no Python in this program: it links neither libpython nor
 * anything of ours), used by tests/test_native_host.py and benchmarks/run.py. It loads FMUs' shared
 * libraries with dlopen as Simulink, Dymola or OMSimulator would, and
 *
 *   host run PLAN OUT [THREADS]     runs the co-simulation PLAN (written by the test from a scenario: which
 *                                   FMUs, start values, the Gauss-Seidel call sequence, the recorded
 *                                   values, each FMU's step in base steps: "mult J M") and writes every
 *                                   sample to OUT (%.17g, exact); THREADS > 1
 *                                   runs that many copies at once, one per thread (OUT.0, OUT.1, ...)
 *   host misuse PLAN N              N bad calls of each class in this one process (every one must return
 *                                   fmi2Error), then checks that a fresh instance still steps
 *   host cycles PLAN N              N instantiate / initialize / free cycles of each FMU; prints the
 *                                   resident memory before and after (kB)
 *   host bench PLAN N               time per fmi2GetReal / fmi2SetReal / fmi2DoStep call (median of 5 x N;
 *                                   this thread's CPU time, or wall time with HOST_WALL_CLOCK set)
 *   host race PLAN N [late]         one thread per instance of the plan, released together, each makes the
 *                                   FIRST instance of its FMU in this process (so the FMUs' libraries start
 *                                   Python at the same time), initializes it and does N doSteps; "late":
 *                                   all but the first thread wait until Python reports itself initialized
 *                                   (Py_IsInitialized, looked up by name) while the first FMU is starting it
 *   host threads PLAN N             N host threads one after the other, each calling fmi2GetReal and
 *                                   fmi2DoStep of the same instances once and exiting; prints the resident
 *                                   memory (kB) after the first 50 and at the end
 *   host states PLAN                for each FMU of the plan, calls in the wrong state of the FMI 2.0
 *                                   co-simulation state machine, each on a fresh instance, and the right
 *                                   sequences (reset and re-initialization included); one line per call:
 *                                   FMU, case, returned status, error lines logged by that call, the last one
 *
 * Messages the FMUs log go to stderr when HOST_VERBOSE is set; errors are counted.
 */
#define _GNU_SOURCE
#define HOST_NAME "host"
#include "dlcompat.h"
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef void (*fmi2CallbackLogger)(void *, const char *, fmi2Status, const char *, const char *, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} fmi2CallbackFunctions;

typedef struct {
    fmi2Component (*instantiate)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *,
                                 int, int);
    void (*freeInstance)(fmi2Component);
    fmi2Status (*setupExperiment)(fmi2Component, int, double, double, int, double);
    fmi2Status (*enterInit)(fmi2Component);
    fmi2Status (*exitInit)(fmi2Component);
    fmi2Status (*terminate)(fmi2Component);
    fmi2Status (*reset)(fmi2Component);
    fmi2Status (*getReal)(fmi2Component, const fmi2ValueReference *, size_t, double *);
    fmi2Status (*setReal)(fmi2Component, const fmi2ValueReference *, size_t, const double *);
    fmi2Status (*setInteger)(fmi2Component, const fmi2ValueReference *, size_t, const int *);
    fmi2Status (*doStep)(fmi2Component, double, double, int);
    fmi2Status (*getFMUstate)(fmi2Component, void **);
    fmi2Status (*setFMUstate)(fmi2Component, void *);
    fmi2Status (*freeFMUstate)(fmi2Component, void **);
    fmi2Status (*deSerialize)(fmi2Component, const char *, size_t, void **);
} Api;

#define MAXI 16
#define MAXV 256
typedef struct {
    char so[4096], uri[4096], guid[128], name[128];
    Api api;
    int nstart;
    char start_kind[MAXV];
    unsigned start_vr[MAXV];
    double start_val[MAXV];
    int nread;
    unsigned read_vr[MAXV];
    int nwrite;
    unsigned write_vr[MAXV];
    int write_src[MAXV], write_idx[MAXV];
    int nvars;
    long mult;                   /* communication step in base steps (multi-rate; 1 by default) */
    int has_bad;                 /* an invalid parameter value (for misuse) */
    char bad_kind;
    unsigned bad_vr;
    double bad_val;
} Unit;

typedef struct {
    int n;
    Unit u[MAXI];
    double t0, h;
    long nsteps;
    int nseq;
    char seq_kind[4 * MAXI];
    int seq_inst[4 * MAXI];
    int nrec;
    int rec_inst[4 * MAXV], rec_idx[4 * MAXV];
} Plan;

static int g_verbose = 0;
static long g_errors = 0;
static char g_last_error[4096];   /* the last error message (its first 4095 bytes) */
static pthread_mutex_t g_log_lock = PTHREAD_MUTEX_INITIALIZER;

static void logger(void *env, const char *name, fmi2Status st, const char *cat, const char *msg, ...) {
    (void)env;
    pthread_mutex_lock(&g_log_lock);
    if (st >= fmi2Error) {
        g_errors++;
        va_list ap;
        va_start(ap, msg);
        vsnprintf(g_last_error, sizeof g_last_error, msg, ap);
        va_end(ap);
    }
    if (g_verbose) {
        va_list ap;
        va_start(ap, msg);
        fprintf(stderr, "[%d] %s (%s): ", (int)st, name ? name : "?", cat ? cat : "");
        vfprintf(stderr, msg, ap);
        fputc('\n', stderr);
        va_end(ap);
    }
    pthread_mutex_unlock(&g_log_lock);
}

static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};

static void load(Unit *u) {
    void *h = dlopen(u->so, RTLD_NOW | RTLD_LOCAL);
    if (!h) die("dlopen %s: %s", u->so, dlerror());
    u->api.instantiate = sym(h, "fmi2Instantiate");
    u->api.freeInstance = sym(h, "fmi2FreeInstance");
    u->api.setupExperiment = sym(h, "fmi2SetupExperiment");
    u->api.enterInit = sym(h, "fmi2EnterInitializationMode");
    u->api.exitInit = sym(h, "fmi2ExitInitializationMode");
    u->api.terminate = sym(h, "fmi2Terminate");
    u->api.reset = sym(h, "fmi2Reset");
    u->api.getReal = sym(h, "fmi2GetReal");
    u->api.setReal = sym(h, "fmi2SetReal");
    u->api.setInteger = sym(h, "fmi2SetInteger");
    u->api.doStep = sym(h, "fmi2DoStep");
    u->api.getFMUstate = sym(h, "fmi2GetFMUstate");
    u->api.setFMUstate = sym(h, "fmi2SetFMUstate");
    u->api.freeFMUstate = sym(h, "fmi2FreeFMUstate");
    u->api.deSerialize = sym(h, "fmi2DeSerializeFMUstate");
}

static void read_plan(const char *path, Plan *p) {
    FILE *f = fopen(path, "r");
    if (!f) die("cannot open %s", path);
    memset(p, 0, sizeof *p);
    char key[64];
    while (fscanf(f, "%63s", key) == 1) {
        if (!strcmp(key, "instance")) {
            if (p->n >= MAXI) die("too many instances");
            Unit *u = &p->u[p->n++];
            if (fscanf(f, "%4095s %4095s %127s %127s %d", u->so, u->uri, u->guid, u->name, &u->nvars) != 5)
                die("bad instance line");
            u->mult = 1;
        } else if (!strcmp(key, "mult")) {
            int i;
            long m;
            if (fscanf(f, "%d %ld", &i, &m) != 2 || i < 0 || i >= p->n || m < 1) die("bad mult line");
            p->u[i].mult = m;
        } else if (!strcmp(key, "start")) {
            int i;
            char kind[8];
            Unit *u;
            if (fscanf(f, "%d %7s", &i, kind) != 2 || i < 0 || i >= p->n) die("bad start line");
            u = &p->u[i];
            if (u->nstart >= MAXV) die("too many start values");
            if (fscanf(f, "%u %lf", &u->start_vr[u->nstart], &u->start_val[u->nstart]) != 2) die("bad start");
            u->start_kind[u->nstart++] = kind[0];
        } else if (!strcmp(key, "badparam")) {
            int i;
            char kind[8];
            if (fscanf(f, "%d %7s", &i, kind) != 2 || i < 0 || i >= p->n) die("bad badparam line");
            if (fscanf(f, "%u %lf", &p->u[i].bad_vr, &p->u[i].bad_val) != 2) die("bad badparam");
            p->u[i].bad_kind = kind[0];
            p->u[i].has_bad = 1;
        } else if (!strcmp(key, "time")) {
            if (fscanf(f, "%lf %lf %ld", &p->t0, &p->h, &p->nsteps) != 3) die("bad time line");
        } else if (!strcmp(key, "reads")) {
            int i, n;
            if (fscanf(f, "%d %d", &i, &n) != 2 || i < 0 || i >= p->n || n > MAXV) die("bad reads");
            p->u[i].nread = n;
            for (int k = 0; k < n; k++)
                if (fscanf(f, "%u", &p->u[i].read_vr[k]) != 1) die("bad reads");
        } else if (!strcmp(key, "write")) {
            int i, n;
            if (fscanf(f, "%d %d", &i, &n) != 2 || i < 0 || i >= p->n || n > MAXV) die("bad write");
            p->u[i].nwrite = n;
            for (int k = 0; k < n; k++)
                if (fscanf(f, "%u %d %d", &p->u[i].write_vr[k], &p->u[i].write_src[k], &p->u[i].write_idx[k]) != 3)
                    die("bad write");
        } else if (!strcmp(key, "seq")) {
            if (fscanf(f, "%d", &p->nseq) != 1 || p->nseq > 4 * MAXI) die("bad seq");
            for (int k = 0; k < p->nseq; k++) {
                char op[16];
                if (fscanf(f, "%15s", op) != 1 || (op[0] != 'r' && op[0] != 'w')) die("bad seq op");
                p->seq_kind[k] = op[0];
                p->seq_inst[k] = atoi(op + 1);
            }
        } else if (!strcmp(key, "record")) {
            if (fscanf(f, "%d", &p->nrec) != 1 || p->nrec > 4 * MAXV) die("bad record");
            for (int k = 0; k < p->nrec; k++)
                if (fscanf(f, "%d %d", &p->rec_inst[k], &p->rec_idx[k]) != 2) die("bad record");
        } else {
            die("unknown plan key %s", key);
        }
    }
    fclose(f);
    for (int i = 0; i < p->n; i++) load(&p->u[i]);
}

static fmi2Component start(Unit *u, const char *suffix, double t0, double t_stop, int apply_start) {
    char name[256];
    snprintf(name, sizeof name, "%s%s", u->name, suffix);
    fmi2Component c = u->api.instantiate(name, 1, u->guid, u->uri, &CALLBACKS, 0, 1);
    if (!c) return NULL;
    if (u->api.setupExperiment(c, 0, 0.0, t0, 1, t_stop) > fmi2Warning) die("%s: setupExperiment", name);
    if (u->api.enterInit(c) > fmi2Warning) die("%s: enterInitializationMode", name);
    for (int k = 0; apply_start && k < u->nstart; k++) {
        fmi2Status st;
        if (u->start_kind[k] == 'I') {
            int v = (int)u->start_val[k];
            st = u->api.setInteger(c, &u->start_vr[k], 1, &v);
        } else {
            st = u->api.setReal(c, &u->start_vr[k], 1, &u->start_val[k]);
        }
        if (st > fmi2Warning) die("%s: start value of vr %u", name, u->start_vr[k]);
    }
    return c;
}

typedef struct {
    Plan *p;
    const char *out;
    const char *suffix;
    int rc;
} RunArgs;

static void *run_plan(void *arg) {
    RunArgs *a = arg;
    Plan *p = a->p;
    fmi2Component c[MAXI];
    static __thread double rbuf[MAXI][MAXV], wbuf[MAXI][MAXV];
    double t_stop = p->t0 + p->nsteps * p->h;
    for (int i = 0; i < p->n; i++) {
        c[i] = start(&p->u[i], a->suffix, p->t0, t_stop, 1);
        if (!c[i]) die("%s: fmi2Instantiate returned NULL", p->u[i].name);
        if (p->u[i].api.exitInit(c[i]) > fmi2Warning) die("%s: exitInitializationMode", p->u[i].name);
    }
    FILE *out = fopen(a->out, "w");
    if (!out) die("cannot write %s", a->out);
    a->rc = 0;
    for (long k = 0; k <= p->nsteps; k++) {
        double t = p->t0 + k * p->h;
        for (int s = 0; s < p->nseq; s++) {
            int i = p->seq_inst[s];
            Unit *u = &p->u[i];
            fmi2Status st;
            if (k % u->mult) continue;   /* not due: its outputs held, its inputs kept (docs/multirate.md) */
            if (p->seq_kind[s] == 'r') {
                st = u->api.getReal(c[i], u->read_vr, (size_t)u->nread, rbuf[i]);
            } else {
                for (int j = 0; j < u->nwrite; j++) wbuf[i][j] = rbuf[u->write_src[j]][u->write_idx[j]];
                st = u->api.setReal(c[i], u->write_vr, (size_t)u->nwrite, wbuf[i]);
            }
            if (st > fmi2Warning) {
                fprintf(stderr, "host: %s: %s at t = %g returned %d\n", u->name,
                        p->seq_kind[s] == 'r' ? "fmi2GetReal" : "fmi2SetReal", t, (int)st);
                a->rc = 1;
                goto done;
            }
        }
        fprintf(out, "%.17g", t);
        for (int r = 0; r < p->nrec; r++) fprintf(out, ",%.17g", rbuf[p->rec_inst[r]][p->rec_idx[r]]);
        fputc('\n', out);
        if (k == p->nsteps) break;
        for (int i = 0; i < p->n; i++) {
            if (k % p->u[i].mult) continue;
            fmi2Status st = p->u[i].api.doStep(c[i], t, p->u[i].mult == 1 ? p->h : (double)p->u[i].mult * p->h, 1);
            if (st > fmi2Warning) {
                fprintf(stderr, "host: %s: fmi2DoStep at t = %g returned %d\n", p->u[i].name, t, (int)st);
                a->rc = 1;
                goto done;
            }
        }
    }
done:
    fclose(out);
    for (int i = 0; i < p->n; i++) {
        p->u[i].api.terminate(c[i]);
        p->u[i].api.freeInstance(c[i]);
    }
    return NULL;
}

static int cmd_run(Plan *p, const char *out, int threads) {
    if (threads <= 1) {
        RunArgs a = {p, out, "", 0};
        run_plan(&a);
        return a.rc;
    }
    pthread_t th[8];
    RunArgs a[8];
    char names[8][4200], sfx[8][16];
    if (threads > 8) threads = 8;
    for (int k = 0; k < threads; k++) {
        snprintf(names[k], sizeof names[k], "%s.%d", out, k);
        snprintf(sfx[k], sizeof sfx[k], "_t%d", k);
        a[k] = (RunArgs){p, names[k], sfx[k], 0};
        if (pthread_create(&th[k], NULL, run_plan, &a[k])) die("pthread_create");
    }
    int rc = 0;
    for (int k = 0; k < threads; k++) {
        pthread_join(th[k], NULL);
        rc |= a[k].rc;
    }
    return rc;
}

/* N bad calls of each class; every one must return fmi2Error and the process must live on */
static int cmd_misuse(Plan *p, long n) {
    int bad = 0;
    for (int i = 0; i < p->n; i++) {
        Unit *u = &p->u[i];
        fmi2Component c = start(u, "_misuse", p->t0, p->t0 + 1.0, 1);
        if (!c || u->api.exitInit(c) > fmi2Warning) die("%s: could not initialize", u->name);
        long counts[8] = {0};
        const char *what[8] = {"getReal vr 0xFFFFFFFF", "getReal vr = number of variables", "setReal bad vr",
                               "doStep t = NaN", "doStep h = NaN", "deserialize garbage",
                               "deserialize JSON of the wrong shape", "setFMUstate of a foreign pointer"};
        double v[2] = {1.0, 2.0};
        unsigned vr_bad[2] = {0xFFFFFFFFu, (unsigned)u->nvars};
        static const char garbage[] = "\x01\x02not json at all\xff";
        static const char wrong[] = "{\"vals\": [1, 2], \"surprise\": true}";
        for (long k = 0; k < n; k++) {
            void *s = NULL;
            double dummy = 0.0;
            counts[0] += u->api.getReal(c, &vr_bad[0], 1, v) == fmi2Error;
            counts[1] += u->api.getReal(c, &vr_bad[1], 1, v) == fmi2Error;
            counts[2] += u->api.setReal(c, vr_bad, 2, v) == fmi2Error;
            counts[3] += u->api.doStep(c, NAN, p->h, 1) == fmi2Error;
            counts[4] += u->api.doStep(c, p->t0, NAN, 1) == fmi2Error;
            counts[5] += u->api.deSerialize(c, garbage, sizeof garbage - 1, &s) == fmi2Error;
            if (s) u->api.freeFMUstate(c, &s);
            s = NULL;
            counts[6] += u->api.deSerialize(c, wrong, sizeof wrong - 1, &s) == fmi2Error;
            if (s) u->api.freeFMUstate(c, &s);
            counts[7] += u->api.setFMUstate(c, &dummy) == fmi2Error;
        }
        for (int k = 0; k < 8; k++) {
            printf("%s\t%s\t%ld/%ld\n", u->name, what[k], counts[k], n);
            if (counts[k] != n) bad = 1;
        }
        /* the instance is still usable: a real step from t0 */
        double out[MAXV];
        if (u->api.doStep(c, p->t0, p->h, 1) > fmi2Warning) {
            printf("%s\tstep after misuse failed\n", u->name);
            bad = 1;
        }
        if (u->nread && u->api.getReal(c, u->read_vr, (size_t)u->nread, out) > fmi2Warning) bad = 1;
        u->api.terminate(c);
        u->api.freeInstance(c);
        /* invalid parameters: fmi2Error from exitInitializationMode, n times */
        long inval = 0;
        for (long k = 0; k < n && u->has_bad; k++) {
            fmi2Component d = start(u, "_badparam", p->t0, p->t0 + 1.0, 1);
            if (!d) die("%s: instantiate", u->name);
            if (u->bad_kind == 'I') {
                int iv = (int)u->bad_val;
                u->api.setInteger(d, &u->bad_vr, 1, &iv);
            } else {
                u->api.setReal(d, &u->bad_vr, 1, &u->bad_val);
            }
            inval += u->api.exitInit(d) == fmi2Error;
            inval += u->api.doStep(d, p->t0, p->h, 1) >= fmi2Discard;
            u->api.terminate(d);
            u->api.freeInstance(d);
        }
        if (u->has_bad) {
            printf("%s\tinvalid parameter -> exitInitializationMode fmi2Error, doStep refused\t%ld/%ld\n", u->name,
                   inval, 2 * n);
            if (inval != 2 * n) bad = 1;
        }
    }
    printf("errors logged\t%ld\n", g_errors);
    return bad;
}

static long rss_kb(void) {
    FILE *f = fopen("/proc/self/statm", "r");
    long pages = 0, resident = 0;
    if (f) {
        if (fscanf(f, "%ld %ld", &pages, &resident) != 2) resident = 0;
        fclose(f);
    }
    return resident * (sysconf(_SC_PAGESIZE) / 1024);
}

static int cmd_cycles(Plan *p, long n) {
    long warm = n / 10 > 20 ? n / 10 : 20;
    for (int i = 0; i < p->n; i++) {
        Unit *u = &p->u[i];
        long before = 0;
        for (long k = 0; k < n + warm; k++) {
            if (k == warm) before = rss_kb();
            fmi2Component c = start(u, "_cycle", p->t0, p->t0 + 1.0, 1);
            if (!c) die("%s: instantiate in cycle %ld", u->name, k);
            if (u->api.exitInit(c) > fmi2Warning) die("%s: exitInitializationMode in cycle %ld", u->name, k);
            if (u->api.doStep(c, p->t0, p->h, 1) > fmi2Warning) die("%s: doStep in cycle %ld", u->name, k);
            void *s = NULL;
            u->api.getFMUstate(c, &s);
            u->api.freeFMUstate(c, &s);
            u->api.terminate(c);
            u->api.freeInstance(c);
        }
        printf("%s\t%ld\t%ld\t%ld\n", u->name, n, before, rss_kb());
    }
    return 0;
}

typedef struct {
    Unit *u;
    long nsteps;
    double t0, h;
    pthread_barrier_t *go;
    int rc;
    int late;
} RaceArgs;

/* until the interpreter another thread's FMU is starting says it is initialized (at most 10 s) */
static void wait_for_python(void) {
    int (*is_init)(void) = NULL;
    struct timespec t0, now;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    do {
        if (!is_init) is_init = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
        if (is_init && is_init()) return;
        if (!is_init) {
            struct timespec t = {0, 50000};
            nanosleep(&t, NULL);
        } else {
            sched_yield();   /* spin, but leave the CPU to the thread starting Python on a loaded machine */
        }
        clock_gettime(CLOCK_MONOTONIC, &now);
    } while (now.tv_sec - t0.tv_sec < 10);
}

static void *race_one(void *arg) {
    RaceArgs *a = arg;
    Unit *u = a->u;
    double buf[MAXV];
    pthread_barrier_wait(a->go);
    if (a->late) wait_for_python();
    fmi2Component c = start(u, "_race", a->t0, a->t0 + (double)(a->nsteps + 1) * a->h, 1);
    if (!c || u->api.exitInit(c) > fmi2Warning) {
        fprintf(stderr, "host: %s: could not instantiate and initialize\n", u->name);
        a->rc = 1;
        return NULL;
    }
    for (long k = 0; k < a->nsteps && !a->rc; k++) {
        if (u->nread && u->api.getReal(c, u->read_vr, (size_t)u->nread, buf) > fmi2Warning) a->rc = 1;
        if (u->api.doStep(c, a->t0 + (double)k * a->h, a->h, 1) > fmi2Warning) a->rc = 1;
    }
    if (a->rc) fprintf(stderr, "host: %s: a call failed\n", u->name);
    u->api.terminate(c);
    u->api.freeInstance(c);
    return NULL;
}

/* every FMU's first instance made at the same instant, one host thread each */
static int cmd_race(Plan *p, long nsteps, int late) {
    pthread_t th[MAXI];
    RaceArgs a[MAXI];
    pthread_barrier_t go;
    pthread_barrier_init(&go, NULL, (unsigned)p->n);
    for (int i = 0; i < p->n; i++) {
        a[i] = (RaceArgs){&p->u[i], nsteps, p->t0, p->h, &go, 0, late && i > 0};
        if (pthread_create(&th[i], NULL, race_one, &a[i])) die("pthread_create");
    }
    int rc = 0;
    for (int i = 0; i < p->n; i++) {
        pthread_join(th[i], NULL);
        rc |= a[i].rc;
    }
    pthread_barrier_destroy(&go);
    printf("race\t%d\t%s\n", p->n, rc ? "failed" : "ok");
    return rc;
}

typedef struct {
    Plan *p;
    fmi2Component *c;
    long k;
    int rc;
} ThreadArgs;

static void *short_lived(void *arg) {
    ThreadArgs *a = arg;
    double buf[MAXV];
    for (int i = 0; i < a->p->n; i++) {
        Unit *u = &a->p->u[i];
        if (u->nread && u->api.getReal(a->c[i], u->read_vr, (size_t)u->nread, buf) > fmi2Warning) a->rc = 1;
        if (u->api.doStep(a->c[i], a->p->t0 + (double)a->k * a->p->h, a->p->h, 1) > fmi2Warning) a->rc = 1;
    }
    return NULL;
}

/* n host threads, one after the other, each calling into the same instances once: the Python thread state
 * each gets must go when it exits */
static int cmd_threads(Plan *p, long n) {
    fmi2Component c[MAXI];
    for (int i = 0; i < p->n; i++) {
        c[i] = start(&p->u[i], "_threads", p->t0, p->t0 + (double)(n + 1) * p->h, 1);
        if (!c[i] || p->u[i].api.exitInit(c[i]) > fmi2Warning) die("%s: could not initialize", p->u[i].name);
    }
    long warm = 50, before = 0;
    int rc = 0;
    for (long k = 0; k < n + warm; k++) {
        if (k == warm) before = rss_kb();
        pthread_t th;
        ThreadArgs a = {p, c, k, 0};
        if (pthread_create(&th, NULL, short_lived, &a)) die("pthread_create");
        pthread_join(th, NULL);
        rc |= a.rc;
    }
    printf("threads\t%ld\t%ld\t%ld\n", n, before, rss_kb());
    for (int i = 0; i < p->n; i++) {
        p->u[i].api.terminate(c[i]);
        p->u[i].api.freeInstance(c[i]);
    }
    return rc;
}

/* One call in a given state: its status and the error lines it logged */
static void report(const char *fmu, const char *what, fmi2Status st, long errors_before) {
    long n = g_errors - errors_before;
    char last[4096];
    snprintf(last, sizeof last, "%s", n ? g_last_error : "");
    for (char *q = last; *q; q++)
        if (*q == '\t' || *q == '\n') *q = ' ';
    printf("%s\t%s\t%d\t%ld\t%s\n", fmu, what, (int)st, n, last);
}

#define CALL(what, expr)                                                                             \
    do {                                                                                             \
        long e_ = g_errors;                                                                          \
        fmi2Status st_ = (expr);                                                                     \
        report(u->name, what, st_, e_);                                                              \
    } while (0)

static fmi2Component fresh(Unit *u) {
    fmi2Component c = u->api.instantiate(u->name, 1, u->guid, u->uri, &CALLBACKS, 0, 1);
    if (!c) die("%s: fmi2Instantiate returned NULL", u->name);
    return c;
}

/* the FMI 2.0 co-simulation state machine: wrong-state calls, then the right sequences */
static int cmd_states(Plan *p) {
    for (int i = 0; i < p->n; i++) {
        Unit *u = &p->u[i];
        Api *a = &u->api;
        double t0 = p->t0, h = p->h, buf[MAXV];
        unsigned vr0 = u->nread ? u->read_vr[0] : 0;
        fmi2Component c;
        /* wrong state: each on a fresh instance, after the calls that lead to that state */
        c = fresh(u);
        CALL("exitInitializationMode without enterInitializationMode", a->exitInit(c));
        a->freeInstance(c);
        c = fresh(u);
        a->setupExperiment(c, 0, 0.0, t0, 0, 0.0);
        a->enterInit(c);
        CALL("enterInitializationMode twice", a->enterInit(c));
        a->freeInstance(c);
        c = fresh(u);
        a->setupExperiment(c, 0, 0.0, t0, 0, 0.0);
        a->enterInit(c);
        a->exitInit(c);
        CALL("exitInitializationMode twice", a->exitInit(c));
        CALL("enterInitializationMode after initialization", a->enterInit(c));
        CALL("setupExperiment after initialization", a->setupExperiment(c, 0, 0.0, t0, 0, 0.0));
        a->freeInstance(c);
        c = fresh(u);
        a->setupExperiment(c, 0, 0.0, t0, 0, 0.0);
        a->enterInit(c);
        CALL("setupExperiment in initialization mode", a->setupExperiment(c, 0, 0.0, t0, 0, 0.0));
        CALL("doStep in initialization mode", a->doStep(c, t0, h, 1));
        CALL("terminate in initialization mode", a->terminate(c));
        a->freeInstance(c);
        c = fresh(u);
        CALL("doStep before initialization", a->doStep(c, t0, h, 1));
        CALL("ok: getReal before initialization (the start values)", a->getReal(c, &vr0, 1, buf));
        CALL("terminate before initialization", a->terminate(c));
        a->freeInstance(c);
        c = fresh(u);
        a->setupExperiment(c, 0, 0.0, t0, 0, 0.0);
        a->enterInit(c);
        a->exitInit(c);
        a->doStep(c, t0, h, 1);
        a->terminate(c);
        CALL("doStep after terminate", a->doStep(c, t0 + h, h, 1));
        CALL("doStep after terminate, again", a->doStep(c, t0 + 2 * h, h, 1));
        CALL("terminate twice", a->terminate(c));
        if (u->nwrite) CALL("setReal after terminate", a->setReal(c, u->write_vr, 1, buf));
        CALL("enterInitializationMode after terminate", a->enterInit(c));
        a->freeInstance(c);
        /* right sequences: initialize (start values set in initialization mode), step, terminate, read
         * the final values, reset, initialize again and step */
        c = fresh(u);
        CALL("ok: setupExperiment", a->setupExperiment(c, 0, 0.0, t0, 1, t0 + 1.0));
        CALL("ok: enterInitializationMode", a->enterInit(c));
        if (u->nwrite) {
            a->getReal(c, u->write_vr, 1, buf);
            CALL("ok: setReal in initialization mode", a->setReal(c, u->write_vr, 1, buf));
        }
        CALL("ok: getReal in initialization mode", a->getReal(c, &vr0, 1, buf));
        CALL("ok: exitInitializationMode", a->exitInit(c));
        CALL("ok: doStep", a->doStep(c, t0, h, 1));
        CALL("ok: doStep again", a->doStep(c, t0 + h, h, 1));
        if (u->nwrite) CALL("ok: setReal after a step", a->setReal(c, u->write_vr, 1, buf));
        CALL("ok: terminate", a->terminate(c));
        CALL("ok: getReal after terminate", a->getReal(c, &vr0, 1, buf));
        CALL("ok: reset after terminate", a->reset(c));
        CALL("doStep after reset", a->doStep(c, t0, h, 1));
        CALL("ok: setupExperiment after reset", a->setupExperiment(c, 0, 0.0, t0, 1, t0 + 1.0));
        CALL("ok: enterInitializationMode after reset", a->enterInit(c));
        CALL("ok: exitInitializationMode after reset", a->exitInit(c));
        CALL("ok: doStep after reset and initialization", a->doStep(c, t0, h, 1));
        CALL("ok: reset while stepping", a->reset(c));
        CALL("ok: setupExperiment after the second reset", a->setupExperiment(c, 0, 0.0, t0, 0, 0.0));
        a->freeInstance(c);
    }
    return 0;
}

static double now(void) {
    struct timespec ts;
    clock_gettime(getenv("HOST_WALL_CLOCK") ? CLOCK_MONOTONIC : CLOCK_THREAD_CPUTIME_ID, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static __attribute__((noinline)) fmi2Status noop_call(fmi2Component c, const fmi2ValueReference *vr, size_t n,
                                                      double *v) {
    __asm__ volatile("" : : "r"(c), "r"(vr), "r"(n), "r"(v) : "memory");
    return fmi2OK;
}

/* median of 5 timings of n calls, in ns per call */
#define TIME5(expr, result)                                                                          \
    do {                                                                                             \
        double ts_[5];                                                                               \
        for (int r_ = 0; r_ < 5; r_++) {                                                             \
            double t0_ = now();                                                                      \
            for (long k_ = 0; k_ < n; k_++) { expr; }                                                \
            ts_[r_] = (now() - t0_) / n * 1e9;                                                       \
        }                                                                                            \
        qsort(ts_, 5, sizeof(double), cmp_double);                                                   \
        result = ts_[2];                                                                             \
    } while (0)

static int cmd_bench(Plan *p, long n) {
    fmi2Status (*volatile noop)(fmi2Component, const fmi2ValueReference *, size_t, double *) = noop_call;
    double buf[MAXV], tn;
    TIME5(noop(NULL, NULL, 1, buf), tn);
    printf("noop\t-\t%.1f\n", tn);
    for (int i = 0; i < p->n; i++) {
        Unit *u = &p->u[i];
        fmi2Component c = start(u, "_bench", p->t0, p->t0 + 1e6, 1);
        if (!c || u->api.exitInit(c) > fmi2Warning) die("%s: could not initialize", u->name);
        double tg1, tgn, ts1, tsn, td;
        unsigned vr0 = u->read_vr[0];
        u->api.getReal(c, u->read_vr, (size_t)u->nread, buf);
        TIME5(u->api.getReal(c, &vr0, 1, buf), tg1);
        TIME5(u->api.getReal(c, u->read_vr, (size_t)u->nread, buf), tgn);
        printf("%s\tgetReal(1)\t%.1f\n%s\tgetReal(%d)\t%.1f\n", u->name, tg1, u->name, u->nread, tgn);
        if (u->nwrite) {
            double w[MAXV];
            u->api.getReal(c, u->write_vr, (size_t)u->nwrite, w);   /* the inputs' current values */
            TIME5(u->api.setReal(c, u->write_vr, 1, w), ts1);
            TIME5(u->api.setReal(c, u->write_vr, (size_t)u->nwrite, w), tsn);
            printf("%s\tsetReal(1)\t%.1f\n%s\tsetReal(%d)\t%.1f\n", u->name, ts1, u->name, u->nwrite, tsn);
        }
        long step = 0;
        double t0 = p->t0;
        TIME5((u->api.doStep(c, t0 + (double)step * p->h, p->h, 1), step++), td);
        printf("%s\tdoStep\t%.1f\n", u->name, td);
        u->api.terminate(c);
        u->api.freeInstance(c);
    }
    return 0;
}

int main(int argc, char **argv) {
    g_verbose = getenv("HOST_VERBOSE") != NULL;
    if (argc < 4 && !(argc == 3 && !strcmp(argv[1], "states"))) {
        fprintf(stderr, "usage: host run PLAN OUT [THREADS] | misuse PLAN N | cycles PLAN N | bench PLAN N | "
                        "race PLAN N [late] | threads PLAN N | states PLAN\n");
        return 2;
    }
    static Plan plan;
    read_plan(argv[2], &plan);
    int rc;
    if (!strcmp(argv[1], "run")) rc = cmd_run(&plan, argv[3], argc > 4 ? atoi(argv[4]) : 1);
    else if (!strcmp(argv[1], "misuse")) rc = cmd_misuse(&plan, atol(argv[3]));
    else if (!strcmp(argv[1], "cycles")) rc = cmd_cycles(&plan, atol(argv[3]));
    else if (!strcmp(argv[1], "bench")) rc = cmd_bench(&plan, atol(argv[3]));
    else if (!strcmp(argv[1], "race")) rc = cmd_race(&plan, atol(argv[3]), argc > 4 && !strcmp(argv[4], "late"));
    else if (!strcmp(argv[1], "threads")) rc = cmd_threads(&plan, atol(argv[3]));
    else if (!strcmp(argv[1], "states")) rc = cmd_states(&plan);
    else {
        fprintf(stderr, "host: unknown command %s\n", argv[1]);
        return 2;
    }
    fflush(stdout);
    return rc;
}
