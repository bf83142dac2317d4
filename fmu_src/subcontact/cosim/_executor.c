/*
 * The master's step loop in C (cosim/_executor.py): runs a precomputed call plan (the master's CallPlan:
 * fmi2GetReal / fmi2SetReal calls on preallocated arrays, then one fmi2DoStep per component, then the
 * recorded values copied out of the read buffers) through the FMI function pointers that fmpy loaded.
 *
 * It makes the same calls with the same arguments in the same order as the Python loop, and computes
 * t_k = t0 + k h the same way (k converted to double, one multiplication, one addition: IEEE, no FMA),
 * so the results are bit-identical. It is called through ctypes, which releases the GIL: the FMUs take it
 * themselves, as they do for any native host.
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
} StepOp;

typedef struct {
    const Op *ops;
    int nops;
    const StepOp *steps;
    int nsteps;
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
    int where;                     /* failing op (0..nops-1), or nops + j for component j's doStep, -1: none */
    int status;
} Progress;

/* Run communication points k = p->k .. k_end - 1 (or up to n_steps); returns 0, or the failing status. */
__attribute__((visibility("default"))) int subcontact_run_plan(const Plan *plan, long k_end, Progress *p) {
    const int ncols = 1 + plan->nrec;
    if (k_end > plan->n_steps + 1) k_end = plan->n_steps + 1;
    for (long k = p->k; k < k_end; k++) {
        const double t = plan->t0 + (double)k * plan->h;
        p->k = k;
        for (int s = 0; s < plan->nops; s++) {
            const Op *op = &plan->ops[s];
            int st;
            if (op->is_read) {
                st = ((get_real_fn)op->fn)(op->comp, op->vr, op->n, op->buf);
            } else {
                for (int j = 0; j < op->ncopy; j++) op->buf[op->copy_dst[j]] = *op->copy_src[j];
                st = ((set_real_fn)op->fn)(op->comp, op->vr, op->n, op->buf);
            }
            if (st > 1) {
                p->where = s;
                p->status = st;
                return st;
            }
        }
        if (k % plan->decimation == 0 || k == plan->n_steps) {   /* the last sample is always recorded */
            double *r = plan->data + p->row * ncols;
            r[0] = t;
            for (int j = 0; j < plan->nrec; j++) r[plan->rec_dst[j]] = *plan->rec_src[j];
            p->row++;
        }
        if (k == plan->n_steps) {
            p->k = k + 1;
            return 0;
        }
        for (int j = 0; j < plan->nsteps; j++) {
            int st = ((do_step_fn)plan->steps[j].fn)(plan->steps[j].comp, t, plan->h, 1);
            if (st > 1) {
                p->where = plan->nops + j;
                p->status = st;
                return st;
            }
        }
    }
    p->k = k_end;
    return 0;
}
