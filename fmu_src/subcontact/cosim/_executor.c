/*
 * The master's step loop in C (cosim/_executor.py): runs a precomputed call plan (the master's CallPlan:
 * per phase k mod P, fmi2GetReal / fmi2SetReal calls on preallocated arrays, then one fmi2DoStep per due
 * component, then the recorded values copied out of the read buffers) through the FMI function pointers
 * that fmpy loaded. Any FMI 2.0 or 3.0 co-simulation FMU works: only the standard entry points are called
 * (FMI 3.0: fmi3GetFloat64 / fmi3SetFloat64 of scalars and arrays, fmi3DoStep, and at a clock's tick
 * fmi3EnterEventMode, fmi3SetClock, fmi3UpdateDiscreteStates, fmi3EnterStepMode).
 *
 * It makes the same calls with the same arguments in the same order as the Python loop, and computes
 * t_k = t0 + k h the same way (k converted to double, one multiplication, one addition: IEEE, no FMA;
 * a component's step m h is computed by the master in Python), so the results are bit-identical. It is
 * called through ctypes, which releases the GIL: the FMUs take it themselves, as for any native host.
 */
#include <stdbool.h>
#include <stddef.h>

typedef int (*get_real_fn)(void *, const unsigned int *, size_t, double *);
typedef int (*set_real_fn)(void *, const unsigned int *, size_t, const double *);
typedef int (*do_step_fn)(void *, double, double, int);
/* FMI 3.0 (fmi3Boolean is C99 bool, fmi3Clock too) */
typedef int (*get_f64_fn)(void *, const unsigned int *, size_t, double *, size_t);
typedef int (*set_f64_fn)(void *, const unsigned int *, size_t, const double *, size_t);
typedef int (*do_step3_fn)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*instance_fn)(void *);
typedef int (*set_clock_fn)(void *, const unsigned int *, size_t, const bool *);
typedef int (*update_fn)(void *, bool *, bool *, bool *, bool *, bool *, double *);

/* an op's kind */
enum { K_SET2, K_GET2, K_SET3, K_GET3, K_ENTER3, K_UPDATE3, K_LEAVE3 };

/* what a call returns when an FMI 3.0 FMU sets terminateSimulation (the master's Fmi3Calls.TERMINATED) */
#define TERMINATED 99
/* fmi3UpdateDiscreteStates calls of one event iteration at most */
#define MAX_ITERATIONS 100

typedef struct {
    int kind;               /* K_GET*: get into buf; K_SET*: fill buf from the copies, then set;
                               K_ENTER3: fmi3EnterEventMode (fn) then fmi3SetClock (fn2) of vr[0..n-1] to
                               clocks; K_UPDATE3: the event iteration (fn); K_LEAVE3: fmi3EnterStepMode (fn) */
    void *fn;
    void *comp;
    const unsigned int *vr;
    size_t n;
    double *buf;
    int ncopy;
    const int *copy_dst;           /* buf[copy_dst[j]] = *copy_src[j] */
    const double *const *copy_src;
    size_t nvalues;                /* FMI 3.0 get/set: the number of values */
    void *fn2;
    const bool *clocks;
} Op;

/* fmi3UpdateDiscreteStates until the FMU needs no further update */
static int event_iteration(void *fn, void *comp) {
    bool need = false, term = false, nom = false, val = false, ned = false;
    double next = 0.0;
    for (int i = 0; i < MAX_ITERATIONS; i++) {
        int st = ((update_fn)fn)(comp, &need, &term, &nom, &val, &ned, &next);
        if (st > 1) return st;
        if (term) return TERMINATED;
        if (!need) return st;
    }
    return 3;
}

typedef struct {
    void *fn;
    void *comp;
    double h;                      /* this component's communication step (m h) */
    int fmi3;                      /* 1: fmi3DoStep, with the event iteration it may ask for */
    void *enter_event, *update, *enter_step;
} StepOp;

typedef struct {
    int op0, nops;                 /* ops[op0 .. op0 + nops - 1] */
    int step0, nsteps;             /* steps[step0 .. step0 + nsteps - 1] */
} Phase;

typedef struct {
    const Op *ops;
    int nops;                      /* all phases */
    const StepOp *steps;
    int nsteps;                    /* all phases */
    const Phase *phases;
    int nphases;                   /* communication point k runs phases[k % nphases] */
    double t0, h;
    long n_steps;                  /* the last communication point is k = n_steps */
    long decimation;
    double *data;                  /* rows of 1 + nrec doubles */
    int nrec;
    const int *rec_dst;            /* column of each recorded value (>= 1) */
    const double *const *rec_src;  /* where it is read */
} Plan;

typedef struct {
    long k;                        /* communication point reached (the failing one, or the next to run) */
    long row;                      /* rows written */
    int where;                     /* failing op (0..nops-1), or nops + j for step j, -1: none */
    int status;
    int pending;                   /* 1: data[row] holds the last sample, finite, of a step not recorded */
    int cur;                       /* the op (or nops + step) being called now: read by a watchdog thread */
    long cur_k;                    /* the communication point being computed now */
} Progress;

/* status of a communication point whose recorded values are not all finite (p->where = -1) */
#define NON_FINITE (-1)

/* Run communication points k = p->k .. k_end - 1 (or up to n_steps); returns 0, or the failing status.
 * Every communication point's recorded values are copied into the next row; the row is kept (p->row
 * advanced) every decimation-th point and at the last, otherwise it stays pending (p->pending = 1), so
 * that a run that fails keeps its last finite sample. A point with a value that is not finite stops the
 * loop with NON_FINITE before it is copied (the pending row keeps the point before it). */
__attribute__((visibility("default"))) int subcontact_run_plan(const Plan *plan, long k_end, Progress *p) {
    const int ncols = 1 + plan->nrec;
    const long n_steps = plan->n_steps, decimation = plan->decimation;
    const double t0 = plan->t0, h = plan->h;
    const int nrec = plan->nrec;
    const int *rec_dst = plan->rec_dst;
    const double *const *rec_src = plan->rec_src;
    double *r = plan->data + p->row * ncols;
    if (k_end > n_steps + 1) k_end = n_steps + 1;
    long k = p->k;
    for (; k < k_end; k++) {
        const double t = t0 + (double)k * h;
        const Phase *ph = &plan->phases[plan->nphases == 1 ? 0 : k % plan->nphases];
        const Op *op = plan->ops + ph->op0, *op_end = op + ph->nops;
        p->cur_k = k;
        for (; op < op_end; op++) {
            int st;
            p->cur = (int)(op - plan->ops);
            switch (op->kind) {
            case K_GET2:
                st = ((get_real_fn)op->fn)(op->comp, op->vr, op->n, op->buf);
                break;
            case K_SET2:
                for (int j = 0; j < op->ncopy; j++) op->buf[op->copy_dst[j]] = *op->copy_src[j];
                st = ((set_real_fn)op->fn)(op->comp, op->vr, op->n, op->buf);
                break;
            case K_GET3:
                st = ((get_f64_fn)op->fn)(op->comp, op->vr, op->n, op->buf, op->nvalues);
                break;
            case K_SET3:
                for (int j = 0; j < op->ncopy; j++) op->buf[op->copy_dst[j]] = *op->copy_src[j];
                st = ((set_f64_fn)op->fn)(op->comp, op->vr, op->n, op->buf, op->nvalues);
                break;
            case K_ENTER3:
                st = ((instance_fn)op->fn)(op->comp);
                if (st <= 1) st = ((set_clock_fn)op->fn2)(op->comp, op->vr, op->n, op->clocks);
                break;
            case K_UPDATE3:
                st = event_iteration(op->fn, op->comp);
                break;
            default:
                st = ((instance_fn)op->fn)(op->comp);
                break;
            }
            if (__builtin_expect(st > 1, 0)) {
                p->k = k;
                p->where = (int)(op - plan->ops);
                p->status = st;
                return st;
            }
        }
        for (int j = 0; j < nrec; j++) {
            const double x = *rec_src[j];
            if (__builtin_expect(!__builtin_isfinite(x), 0)) {    /* NaN or +-inf */
                p->k = k;
                p->where = -1;
                p->status = NON_FINITE;
                return NON_FINITE;
            }
        }
        r[0] = t;
        for (int j = 0; j < nrec; j++) r[rec_dst[j]] = *rec_src[j];
        if (k % decimation == 0 || k == n_steps) {   /* the last sample is always recorded */
            r += ncols;
            p->row++;
            p->pending = 0;
        } else {
            p->pending = 1;
        }
        if (k == n_steps) {
            p->k = k + 1;
            return 0;
        }
        const StepOp *s = plan->steps + ph->step0, *s_end = s + ph->nsteps;
        for (; s < s_end; s++) {
            p->cur = plan->nops + (int)(s - plan->steps);
            int st;
            if (!s->fmi3) {
                st = ((do_step_fn)s->fn)(s->comp, t, s->h, 1);
            } else {
                bool ev = false, term = false, early = false;
                double last = 0.0;
                st = ((do_step3_fn)s->fn)(s->comp, t, s->h, true, &ev, &term, &early, &last);
                if (st <= 1 && term) st = TERMINATED;
                if (st <= 1 && ev) {       /* eventHandlingNeeded: the event iteration at the end of the step */
                    st = ((instance_fn)s->enter_event)(s->comp);
                    if (st <= 1) st = event_iteration(s->update, s->comp);
                    if (st <= 1) st = ((instance_fn)s->enter_step)(s->comp);
                }
            }
            if (__builtin_expect(st > 1, 0)) {
                p->k = k;
                p->where = plan->nops + (int)(s - plan->steps);
                p->status = st;
                return st;
            }
        }
    }
    p->k = k_end;
    return 0;
}
