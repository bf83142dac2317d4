/*
 * A small native FMI 3.0 co-simulation host (no Python in this program), used by tests/test_fmi3_native.py.
 * It loads the FMUs' shared libraries with dlopen (LoadLibrary in its win64 build) and
 *
 *   host3 run PLAN OUT       runs the co-simulation PLAN (written by the test: FMUs, start values, the
 *                            Gauss-Seidel call sequence per communication point, the recorded values) and
 *                            writes every sample to OUT (%.17g). A clocked FMU (the plan gives its clocks' value
 *                            references, "clocks J N VR...", or the instance line its one clock) is instantiated
 *                            with eventModeUsed = true; its clocks' intervals are read with fmi3GetIntervalDecimal
 *                            in initialization mode; at each step where some of its clocks tick (every interval / h
 *                            steps from the start): fmi3EnterEventMode, fmi3SetClock of the ticking clocks, set the
 *                            inputs of those clocks ("wclocks J c..." gives each written variable's clock index, -1
 *                            unclocked; default: all on the first clock), fmi3UpdateDiscreteStates, get the outputs,
 *                            fmi3EnterStepMode. Between activations its clocked inputs are not set and its held
 *                            outputs are read. "mult J M": an unclocked FMU stepped every M base steps (read and
 *                            written only then, fmi3DoStep(t_k, M h); docs/multirate.md). A clocked FMU (every
 *                            variable of ours it exchanges is clocked) is read and stepped from tick to tick: every
 *                            g base steps, g the gcd of its clocks' intervals / h and of the run's steps.
 *   host3 misuse PLAN        for each FMU of the plan, bad calls on a fresh instance (wrong state, unknown value
 *                            references, array size mismatch, NaN inputs, a clock set outside event mode, ...);
 *                            one line per call: FMU, case, returned status, error lines logged by that call, the
 *                            last one; then each FMU's fresh instance must still initialize and step ("alive").
 *
 * Messages the FMUs log go to stderr when HOST_VERBOSE is set.
 */
#define _GNU_SOURCE
#define HOST_NAME "host3"
#include "dlcompat.h"
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi3Instance;
typedef uint32_t fmi3ValueReference;
typedef enum { fmi3OK, fmi3Warning, fmi3Discard, fmi3Error, fmi3Fatal } fmi3Status;
typedef void (*fmi3LogMessageCallback)(void *env, fmi3Status status, const char *category, const char *message);

typedef struct {
    fmi3Instance (*instantiate)(const char *, const char *, const char *, bool, bool, bool, bool,
                                const fmi3ValueReference *, size_t, void *, fmi3LogMessageCallback, void *);
    void (*freeInstance)(fmi3Instance);
    fmi3Status (*enterInit)(fmi3Instance, bool, double, double, bool, double);
    fmi3Status (*exitInit)(fmi3Instance);
    fmi3Status (*enterEvent)(fmi3Instance);
    fmi3Status (*enterStep)(fmi3Instance);
    fmi3Status (*terminate)(fmi3Instance);
    fmi3Status (*reset)(fmi3Instance);
    fmi3Status (*getF64)(fmi3Instance, const fmi3ValueReference *, size_t, double *, size_t);
    fmi3Status (*setF64)(fmi3Instance, const fmi3ValueReference *, size_t, const double *, size_t);
    fmi3Status (*getI32)(fmi3Instance, const fmi3ValueReference *, size_t, int32_t *, size_t);
    fmi3Status (*setI32)(fmi3Instance, const fmi3ValueReference *, size_t, const int32_t *, size_t);
    fmi3Status (*setBool)(fmi3Instance, const fmi3ValueReference *, size_t, const bool *, size_t);
    fmi3Status (*setClock)(fmi3Instance, const fmi3ValueReference *, size_t, const bool *);
    fmi3Status (*getInterval)(fmi3Instance, const fmi3ValueReference *, size_t, double *, int *);
    fmi3Status (*update)(fmi3Instance, bool *, bool *, bool *, bool *, bool *, double *);
    fmi3Status (*doStep)(fmi3Instance, double, double, bool, bool *, bool *, bool *, double *);
    fmi3Status (*getState)(fmi3Instance, void **);
    fmi3Status (*setState)(fmi3Instance, void *);
    fmi3Status (*freeState)(fmi3Instance, void **);
    fmi3Status (*stateSize)(fmi3Instance, void *, size_t *);
    fmi3Status (*serialize)(fmi3Instance, void *, uint8_t *, size_t);
    fmi3Status (*deserialize)(fmi3Instance, const uint8_t *, size_t, void **);
    fmi3Status (*setDebugLogging)(fmi3Instance, bool, size_t, const char *const *);
} Api;

#define MAXI 16
#define MAXV 512
typedef struct {
    char so[4096], res[4096], token[128], name[128];
    Api api;
    int clocked;
    unsigned clock_vr;                   /* the first clock */
    int nclocks;
    unsigned clock_vrs[32];
    long ratios[32];                     /* each clock's interval / h */
    int write_clock[MAXV];               /* each written variable's clock index, -1: unclocked */
    long mult;                           /* unclocked: stepped every mult base steps */
    int nstart;                          /* start values: per FMI 3 variable, its values */
    char start_kind[MAXV];
    unsigned start_vr[MAXV], start_n[MAXV], start_off[MAXV];
    double start_val[4 * MAXV];
    int nread;                           /* the variables read: values laid out one after the other */
    unsigned read_vr[MAXV], read_n[MAXV];
    size_t nread_vals;
    int nwrite;                          /* the variables written, each element from (source, offset) */
    unsigned write_vr[MAXV], write_n[MAXV];
    int write_src[4 * MAXV], write_off[4 * MAXV];
    size_t nwrite_vals;
    unsigned bad_vr;                     /* a Float64 input array (misuse) and its size */
    unsigned bad_n;
    long ratio;                          /* clock interval / h */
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
    int rec_inst[4 * MAXV], rec_off[4 * MAXV];
} Plan;

static int g_verbose = 0;
static long g_errors = 0;
static char g_last_error[4096];

static void logger(void *env, fmi3Status st, const char *cat, const char *msg) {
    (void)env;
    if (st >= fmi3Error) {
        g_errors++;
        snprintf(g_last_error, sizeof g_last_error, "%s", msg ? msg : "");
    }
    if (g_verbose) fprintf(stderr, "[%d] (%s): %s\n", (int)st, cat ? cat : "", msg ? msg : "");
}

static void load(Unit *u) {
    void *h = dlopen(u->so, RTLD_NOW | RTLD_LOCAL);
    if (!h) die("dlopen %s: %s", u->so, dlerror());
    u->api.instantiate = sym(h, "fmi3InstantiateCoSimulation");
    u->api.freeInstance = sym(h, "fmi3FreeInstance");
    u->api.enterInit = sym(h, "fmi3EnterInitializationMode");
    u->api.exitInit = sym(h, "fmi3ExitInitializationMode");
    u->api.enterEvent = sym(h, "fmi3EnterEventMode");
    u->api.enterStep = sym(h, "fmi3EnterStepMode");
    u->api.terminate = sym(h, "fmi3Terminate");
    u->api.reset = sym(h, "fmi3Reset");
    u->api.getF64 = sym(h, "fmi3GetFloat64");
    u->api.setF64 = sym(h, "fmi3SetFloat64");
    u->api.getI32 = sym(h, "fmi3GetInt32");
    u->api.setI32 = sym(h, "fmi3SetInt32");
    u->api.setBool = sym(h, "fmi3SetBoolean");
    u->api.setClock = sym(h, "fmi3SetClock");
    u->api.getInterval = sym(h, "fmi3GetIntervalDecimal");
    u->api.update = sym(h, "fmi3UpdateDiscreteStates");
    u->api.doStep = sym(h, "fmi3DoStep");
    u->api.getState = sym(h, "fmi3GetFMUState");
    u->api.setState = sym(h, "fmi3SetFMUState");
    u->api.freeState = sym(h, "fmi3FreeFMUState");
    u->api.stateSize = sym(h, "fmi3SerializedFMUStateSize");
    u->api.serialize = sym(h, "fmi3SerializeFMUState");
    u->api.deserialize = sym(h, "fmi3DeserializeFMUState");
    u->api.setDebugLogging = sym(h, "fmi3SetDebugLogging");
}

static void read_plan(const char *path, Plan *p) {
    FILE *f = fopen(path, "r");
    if (!f) die("cannot open %s", path);
    memset(p, 0, sizeof *p);
    char key[64];
    while (fscanf(f, "%63s", key) == 1) {
        int i;
        if (!strcmp(key, "instance")) {
            if (p->n >= MAXI) die("too many instances");
            Unit *u = &p->u[p->n++];
            if (fscanf(f, "%4095s %4095s %127s %127s %d %u %u %u", u->so, u->res, u->token, u->name, &u->clocked,
                       &u->clock_vr, &u->bad_vr, &u->bad_n) != 8)
                die("bad instance line");
            u->nclocks = u->clocked ? 1 : 0;
            u->clock_vrs[0] = u->clock_vr;
            u->mult = 1;
        } else if (!strcmp(key, "clocks")) {
            int n;
            if (fscanf(f, "%d %d", &i, &n) != 2 || i < 0 || i >= p->n || n < 1 || n > 32) die("bad clocks line");
            for (int k = 0; k < n; k++)
                if (fscanf(f, "%u", &p->u[i].clock_vrs[k]) != 1) die("bad clocks line");
            p->u[i].nclocks = n;
            p->u[i].clock_vr = p->u[i].clock_vrs[0];
        } else if (!strcmp(key, "wclocks")) {
            int n;
            if (fscanf(f, "%d %d", &i, &n) != 2 || i < 0 || i >= p->n || n > MAXV) die("bad wclocks line");
            for (int k = 0; k < n; k++)
                if (fscanf(f, "%d", &p->u[i].write_clock[k]) != 1) die("bad wclocks line");
        } else if (!strcmp(key, "mult")) {
            long m;
            if (fscanf(f, "%d %ld", &i, &m) != 2 || i < 0 || i >= p->n || m < 1) die("bad mult line");
            p->u[i].mult = m;
        } else if (!strcmp(key, "start")) {
            char kind[8];
            unsigned vr, n;
            if (fscanf(f, "%d %7s %u %u", &i, kind, &vr, &n) != 4 || i < 0 || i >= p->n) die("bad start line");
            Unit *u = &p->u[i];
            unsigned off = u->nstart ? u->start_off[u->nstart - 1] + u->start_n[u->nstart - 1] : 0;
            if (u->nstart >= MAXV || off + n > 4 * MAXV) die("too many start values");
            for (unsigned k = 0; k < n; k++)
                if (fscanf(f, "%lf", &u->start_val[off + k]) != 1) die("bad start value");
            u->start_kind[u->nstart] = kind[0];
            u->start_vr[u->nstart] = vr;
            u->start_n[u->nstart] = n;
            u->start_off[u->nstart++] = off;
        } else if (!strcmp(key, "time")) {
            if (fscanf(f, "%lf %lf %ld", &p->t0, &p->h, &p->nsteps) != 3) die("bad time line");
        } else if (!strcmp(key, "reads")) {
            int n;
            if (fscanf(f, "%d %d", &i, &n) != 2 || i < 0 || i >= p->n || n > MAXV) die("bad reads");
            Unit *u = &p->u[i];
            u->nread = n;
            u->nread_vals = 0;
            for (int k = 0; k < n; k++) {
                if (fscanf(f, "%u %u", &u->read_vr[k], &u->read_n[k]) != 2) die("bad reads");
                u->nread_vals += u->read_n[k];
            }
            if (u->nread_vals > 4 * MAXV) die("too many values read");
        } else if (!strcmp(key, "write")) {
            int n;
            if (fscanf(f, "%d %d", &i, &n) != 2 || i < 0 || i >= p->n || n > MAXV) die("bad write");
            Unit *u = &p->u[i];
            u->nwrite = n;
            size_t o = 0;
            for (int k = 0; k < n; k++) {
                if (fscanf(f, "%u %u", &u->write_vr[k], &u->write_n[k]) != 2) die("bad write");
                for (unsigned e = 0; e < u->write_n[k]; e++, o++)
                    if (o >= 4 * MAXV || fscanf(f, "%d %d", &u->write_src[o], &u->write_off[o]) != 2) die("bad write");
            }
            u->nwrite_vals = o;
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
                if (fscanf(f, "%d %d", &p->rec_inst[k], &p->rec_off[k]) != 2) die("bad record");
        } else {
            die("unknown plan key %s", key);
        }
    }
    fclose(f);
    for (int k = 0; k < p->n; k++) load(&p->u[k]);
}

/* instantiate, enter initialization mode, set the start values, read the clock interval */
static fmi3Instance start(Unit *u, const Plan *p) {
    fmi3Instance c = u->api.instantiate(u->name, u->token, u->res, false, true, u->clocked ? true : false, false,
                                        NULL, 0, NULL, logger, NULL);
    if (!c) die("%s: fmi3InstantiateCoSimulation returned NULL", u->name);
    /* the standard's status categories only, as our master asks: no debug message per clock tick */
    static const char *const status_categories[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                                    "logStatusFatal"};
    if (u->api.setDebugLogging(c, true, 4, status_categories) > fmi3Warning) die("%s: fmi3SetDebugLogging", u->name);
    double t_stop = p->t0 + (double)p->nsteps * p->h;
    if (u->api.enterInit(c, false, 0.0, p->t0, true, t_stop) > fmi3Warning) die("%s: enterInitializationMode", u->name);
    for (int k = 0; k < u->nstart; k++) {
        fmi3Status st;
        if (u->start_kind[k] == 'I') {
            int32_t v[4 * MAXV];
            for (unsigned e = 0; e < u->start_n[k]; e++) v[e] = (int32_t)u->start_val[u->start_off[k] + e];
            st = u->api.setI32(c, &u->start_vr[k], 1, v, u->start_n[k]);
        } else {
            st = u->api.setF64(c, &u->start_vr[k], 1, &u->start_val[u->start_off[k]], u->start_n[k]);
        }
        if (st > fmi3Warning) die("%s: start value of vr %u: %s", u->name, u->start_vr[k], g_last_error);
    }
    for (int k = 0; k < u->nclocks; k++) {
        double T;
        int q;
        if (u->api.getInterval(c, &u->clock_vrs[k], 1, &T, &q) > fmi3Warning)
            die("%s: fmi3GetIntervalDecimal: %s", u->name, g_last_error);
        double r = T / p->h;
        u->ratios[k] = (long)floor(r + 0.5);
        if (u->ratios[k] < 1 || fabs(r - (double)u->ratios[k]) > 1e-9 * r)
            die("%s: clock interval %g is not a whole number of steps of %g", u->name, T, p->h);
    }
    u->ratio = u->nclocks ? u->ratios[0] : 1;
    if (u->nclocks && p->nsteps > 0) {   /* a clocked FMU steps from tick to tick (all its variables are clocked) */
        long g = p->nsteps;
        for (int k = 0; k < u->nclocks; k++) {
            long a = g, b = u->ratios[k];
            while (b) {
                long t = a % b;
                a = b;
                b = t;
            }
            g = a;
        }
        u->mult = g;
    }
    return c;
}

/* the clocks of u ticking at step k: their value references into vrs, their bits in *mask; how many */
static int ticking(const Unit *u, long k, fmi3ValueReference *vrs, uint32_t *mask) {
    int n = 0;
    *mask = 0;
    for (int j = 0; j < u->nclocks; j++)
        if (k % u->ratios[j] == 0) {
            vrs[n++] = u->clock_vrs[j];
            *mask |= 1u << j;
        }
    return n;
}

static int cmd_run(Plan *p, const char *out_path) {
    fmi3Instance c[MAXI];
    static double rbuf[MAXI][4 * MAXV], wbuf[4 * MAXV];
    int in_event[MAXI];
    for (int i = 0; i < p->n; i++) {
        c[i] = start(&p->u[i], p);
        if (p->u[i].api.exitInit(c[i]) > fmi3Warning) die("%s: exitInitializationMode: %s", p->u[i].name, g_last_error);
        in_event[i] = p->u[i].clocked;   /* eventModeUsed: the instance is in event mode after initialization */
    }
    FILE *out = fopen(out_path, "w");
    if (!out) die("cannot write %s", out_path);
    int rc = 0;
    for (long k = 0; k <= p->nsteps; k++) {
        double t = p->t0 + (double)k * p->h;
        for (int s = 0; s < p->nseq; s++) {
            int i = p->seq_inst[s];
            Unit *u = &p->u[i];
            fmi3Status st = fmi3OK;
            if (k % u->mult) continue;   /* not due: its outputs held, its inputs kept (docs/multirate.md) */
            if (p->seq_kind[s] == 'r') {
                size_t o = 0;
                for (int v = 0; v < u->nread && st <= fmi3Warning; v++) {
                    st = u->api.getF64(c[i], &u->read_vr[v], 1, &rbuf[i][o], u->read_n[v]);
                    o += u->read_n[v];
                }
            } else {
                fmi3ValueReference tvr[32];
                uint32_t mask = 0;
                int nt = u->clocked ? ticking(u, k, tvr, &mask) : 0, tick = nt > 0;
                if (tick && !in_event[i]) st = u->api.enterEvent(c[i]);
                if (tick && st <= fmi3Warning) {
                    const bool on[32] = {true, true, true, true, true, true, true, true, true, true, true, true,
                                         true, true, true, true, true, true, true, true, true, true, true, true,
                                         true, true, true, true, true, true, true, true};
                    st = u->api.setClock(c[i], tvr, (size_t)nt, on);
                }
                for (size_t j = 0; j < u->nwrite_vals; j++) wbuf[j] = rbuf[u->write_src[j]][u->write_off[j]];
                size_t o = 0;
                for (int v = 0; v < u->nwrite && st <= fmi3Warning; v++) {
                    int ck = u->clocked ? u->write_clock[v] : -1;
                    if (ck < 0 || (mask >> ck) & 1u) st = u->api.setF64(c[i], &u->write_vr[v], 1, &wbuf[o], u->write_n[v]);
                    o += u->write_n[v];
                }
                if (tick && st <= fmi3Warning) st = u->api.update(c[i], NULL, NULL, NULL, NULL, NULL, NULL);
                if (tick && st <= fmi3Warning) {
                    st = u->api.enterStep(c[i]);
                    in_event[i] = 0;
                }
            }
            if (st > fmi3Warning) {
                fprintf(stderr, "host3: %s: %s at t = %g returned %d: %s\n", u->name,
                        p->seq_kind[s] == 'r' ? "reading" : "writing", t, (int)st, g_last_error);
                rc = 1;
                goto done;
            }
        }
        /* an instance still in event mode (its first activation had no inputs to set) goes to step mode */
        for (int i = 0; i < p->n; i++)
            if (in_event[i]) {
                fmi3ValueReference tvr[32];
                uint32_t mask;
                int nt = ticking(&p->u[i], k, tvr, &mask);
                if (nt) {
                    const bool on[32] = {true, true, true, true, true, true, true, true, true, true, true, true,
                                         true, true, true, true, true, true, true, true, true, true, true, true,
                                         true, true, true, true, true, true, true, true};
                    p->u[i].api.setClock(c[i], tvr, (size_t)nt, on);
                    p->u[i].api.update(c[i], NULL, NULL, NULL, NULL, NULL, NULL);
                }
                p->u[i].api.enterStep(c[i]);
                in_event[i] = 0;
            }
        fprintf(out, "%.17g", t);
        for (int r = 0; r < p->nrec; r++) fprintf(out, ",%.17g", rbuf[p->rec_inst[r]][p->rec_off[r]]);
        fputc('\n', out);
        if (k == p->nsteps) break;
        for (int i = 0; i < p->n; i++) {
            bool ev, term, early;
            double last;
            if (k % p->u[i].mult) continue;
            double h = p->u[i].mult == 1 ? p->h : (double)p->u[i].mult * p->h;
            fmi3Status st = p->u[i].api.doStep(c[i], t, h, true, &ev, &term, &early, &last);
            if (st > fmi3Warning) {
                fprintf(stderr, "host3: %s: fmi3DoStep at t = %g returned %d: %s\n", p->u[i].name, t, (int)st,
                        g_last_error);
                rc = 1;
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
    return rc;
}

/* one misuse case: the call's status, the error lines it logged and the last one */
static long g_err_before;
#define CASE(label, call)                                                                              \
    do {                                                                                               \
        g_err_before = g_errors;                                                                       \
        g_last_error[0] = 0;                                                                           \
        fmi3Status st_ = (call);                                                                       \
        printf("%s\t%s\t%d\t%ld\t%s\n", u->name, label, (int)st_, g_errors - g_err_before, g_last_error); \
    } while (0)

static int cmd_misuse(Plan *p) {
    for (int i = 0; i < p->n; i++) {
        Unit *u = &p->u[i];
        double x[64] = {0}, y[64];
        int32_t iv[4] = {0};
        bool on = true, ev, term, early;
        double last;
        fmi3ValueReference bad = 0x7fffffffu, vr = u->bad_vr;
        /* before initialization */
        fmi3Instance c = u->api.instantiate(u->name, u->token, u->res, false, true, u->clocked ? true : false, false,
                                            NULL, 0, NULL, logger, NULL);
        if (!c) die("%s: instantiate", u->name);
        CASE("doStep in Instantiated", u->api.doStep(c, p->t0, p->h, true, &ev, &term, &early, &last));
        CASE("exitInitializationMode in Instantiated", u->api.exitInit(c));
        CASE("enterEventMode in Instantiated", u->api.enterEvent(c));
        CASE("updateDiscreteStates in Instantiated", u->api.update(c, NULL, NULL, NULL, NULL, NULL, NULL));
        CASE("getFloat64 in Instantiated", u->api.getF64(c, &vr, 1, y, u->bad_n));
        u->api.enterInit(c, false, 0.0, p->t0, false, 0.0);
        CASE("enterInitializationMode twice", u->api.enterInit(c, false, 0.0, p->t0, false, 0.0));
        CASE("doStep in InitializationMode", u->api.doStep(c, p->t0, p->h, true, &ev, &term, &early, &last));
        CASE("setClock in InitializationMode", u->api.setClock(c, &u->clock_vr, 1, &on));
        CASE("getFloat64 unknown value reference", u->api.getF64(c, &bad, 1, y, 1));
        CASE("setFloat64 unknown value reference", u->api.setF64(c, &bad, 1, x, 1));
        CASE("getFloat64 nValues too small", u->api.getF64(c, &vr, 1, y, u->bad_n - 1));
        CASE("setFloat64 nValues too large", u->api.setF64(c, &vr, 1, x, u->bad_n + 1));
        CASE("getInt32 of a Float64 variable", u->api.getI32(c, &vr, 1, iv, u->bad_n));
        CASE("setBoolean (no Boolean variables)", u->api.setBool(c, &vr, 1, &on, 1));
        x[0] = NAN;
        CASE("setFloat64 NaN input", u->api.setF64(c, &vr, 1, x, u->bad_n));
        x[0] = INFINITY;
        CASE("setFloat64 inf input", u->api.setF64(c, &vr, 1, x, u->bad_n));
        x[0] = 0.0;
        if (u->api.exitInit(c) > fmi3Warning) die("%s: exitInitializationMode: %s", u->name, g_last_error);
        if (u->clocked) {
            u->api.setClock(c, &u->clock_vr, 1, &on);
            u->api.update(c, NULL, NULL, NULL, NULL, NULL, NULL);
            u->api.enterStep(c);
            CASE("setClock in StepMode", u->api.setClock(c, &u->clock_vr, 1, &on));
            CASE("setFloat64 clocked input in StepMode", u->api.setF64(c, &vr, 1, x, u->bad_n));
            CASE("updateDiscreteStates in StepMode", u->api.update(c, NULL, NULL, NULL, NULL, NULL, NULL));
            u->api.enterEvent(c);
            CASE("setFloat64 clocked input, clock inactive", u->api.setF64(c, &vr, 1, x, u->bad_n));
            CASE("doStep in EventMode", u->api.doStep(c, p->t0, p->h, true, &ev, &term, &early, &last));
            u->api.enterStep(c);
        } else {
            CASE("enterEventMode without eventModeUsed", u->api.enterEvent(c));
            CASE("setClock in StepMode", u->api.setClock(c, &u->clock_vr, 1, &on));
        }
        CASE("doStep not at the current time", u->api.doStep(c, p->t0 + 7 * p->h, p->h, true, &ev, &term, &early, &last));
        CASE("doStep h = NaN", u->api.doStep(c, p->t0, NAN, true, &ev, &term, &early, &last));
        CASE("ok: doStep", u->api.doStep(c, p->t0, p->h, true, &ev, &term, &early, &last));
        {
            uint8_t garbage[64];
            void *s = NULL;
            memset(garbage, 0x5a, sizeof garbage);
            CASE("deserialize garbage", u->api.deserialize(c, garbage, sizeof garbage, &s));
        }
        u->api.terminate(c);
        CASE("doStep after terminate", u->api.doStep(c, p->t0 + p->h, p->h, true, &ev, &term, &early, &last));
        CASE("ok: reset", u->api.reset(c));
        u->api.freeInstance(c);
        /* alive: a fresh instance of each FMU still initializes and steps, and a state round trip works */
        Plan one = *p;
        one.nsteps = 3;
        c = start(u, &one);
        if (u->api.exitInit(c) > fmi3Warning) die("%s: alive: exitInitializationMode", u->name);
        if (u->clocked) {
            u->api.setClock(c, &u->clock_vr, 1, &on);
            u->api.update(c, NULL, NULL, NULL, NULL, NULL, NULL);
            u->api.enterStep(c);
        }
        void *s = NULL;
        size_t size = 0;
        if (u->api.getState(c, &s) > fmi3Warning || u->api.stateSize(c, s, &size) > fmi3Warning) die("%s: state", u->name);
        uint8_t *bytes = malloc(size);
        void *s2 = NULL;
        if (!bytes || u->api.serialize(c, s, bytes, size) > fmi3Warning ||
            u->api.deserialize(c, bytes, size, &s2) > fmi3Warning)
            die("%s: serialize", u->name);
        for (int k = 0; k < 3; k++)
            if (u->api.doStep(c, p->t0 + k * p->h, p->h, true, &ev, &term, &early, &last) > fmi3Warning)
                die("%s: alive: doStep: %s", u->name, g_last_error);
        if (u->api.setState(c, s2) > fmi3Warning) die("%s: setFMUState", u->name);
        if (u->api.doStep(c, p->t0, p->h, true, &ev, &term, &early, &last) > fmi3Warning)
            die("%s: doStep after setFMUState: %s", u->name, g_last_error);
        u->api.freeState(c, &s);
        u->api.freeState(c, &s2);
        free(bytes);
        u->api.terminate(c);
        u->api.freeInstance(c);
        printf("%s\talive\t0\t0\t\n", u->name);
    }
    return 0;
}

int main(int argc, char **argv) {
    g_verbose = getenv("HOST_VERBOSE") != NULL;
    if (argc < 3) die("usage: host3 run PLAN OUT | host3 misuse PLAN");
    static Plan p;
    read_plan(argv[2], &p);
    if (!strcmp(argv[1], "run") && argc >= 4) return cmd_run(&p, argv[3]);
    if (!strcmp(argv[1], "misuse")) return cmd_misuse(&p);
    die("unknown command %s", argv[1]);
    return 2;
}
