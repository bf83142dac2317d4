/*
 * The master's step loop in C (cosim/_executor.py): runs a precomputed call plan (the master's CallPlan:
 * per phase k mod P, fmi2GetReal / fmi2SetReal calls on preallocated arrays, then one fmi2DoStep per due
 * component, then the recorded values copied out of the read buffers) through the FMI function pointers
 * that fmpy loaded. Any FMI 2.0 co-simulation FMU works: only the standard entry points are called.
 *
 * It makes the same calls with the same arguments in the same order as the Python loop, and computes
 * t_k = t0 + k h the same way (k converted to double, one multiplication, one addition: IEEE, no FMA;
 * a component's step m h is computed by the master in Python), so the results are bit-identical. It is
 * called through ctypes, which releases the GIL: the FMUs take it themselves, as for any native host.
 */
#include <stddef.h>

typedef int (*get_real_fn)(void *, const unsigned int *, size_t, double *);
typedef int (*set_real_fn)(void *, const unsigned int *, size_t, const double *);
typedef int (*do_step_fn)(void *, double, double, int);

typedef struct {
    int is_read;            /* 1: fmi2GetReal into buf; 0: fill buf from the copies, then fmi2SetReal */
    void *fn;
    void *comp;
    const unsigned int *vr;
    size_t n;
    double *buf;
    int ncopy;
    const int *copy_dst;           /* buf[copy_dst[j]] = *copy_src[j] */
    const double *const *copy_src;
} Op;

typedef struct {
    void *fn;
    void *comp;
    double h;                      /* this component's communication step (m h) */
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
        for (; op < op_end; op++) {
            int st;
            if (op->is_read) {
                st = ((get_real_fn)op->fn)(op->comp, op->vr, op->n, op->buf);
            } else {
                for (int j = 0; j < op->ncopy; j++) op->buf[op->copy_dst[j]] = *op->copy_src[j];
                st = ((set_real_fn)op->fn)(op->comp, op->vr, op->n, op->buf);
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
            int st = ((do_step_fn)s->fn)(s->comp, t, s->h, 1);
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
