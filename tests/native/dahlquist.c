/*
 * Dahlquist: the smallest model of the standalone FMI layer's tests (no physics of ours), in the spirit of
 * the Reference FMUs' Dahlquist: x' = -k x + u, one explicit Euler step per communication step,
 * x(t + h) = x(t) + h (u - k x(t)); output x, and y = u - k x (direct feedthrough of u).
 * Parameters k (>= 0, the table's min) and x0 (initial x); k > 1e6 is refused by configure (a model check
 * beyond the table's ranges). An input u = 1e300 makes x overflow: the step reports a diverged state.
 */
#include <math.h>

#include "sc_model.h"

typedef struct {
    int iu, ix, iy, ik, ix0;
    double k, x;
} Data;

static int configure(sc_ctx *ctx) {
    Data *d = (Data *)ctx->data;
    d->iu = sc_vr("u");
    d->ix = sc_vr("x");
    d->iy = sc_vr("y");
    d->ik = sc_vr("k");
    d->ix0 = sc_vr("x0");
    d->k = ctx->vals[d->ik];
    if (d->k > 1e6) return sc_fail(ctx, SCM_ERR_PARAMETER, "'k' = %g is too stiff for explicit Euler (at most 1e6)", d->k);
    d->x = ctx->vals[d->ix0];
    return SCM_OK;
}

static int compute(sc_ctx *ctx) {
    Data *d = (Data *)ctx->data;
    double *v = ctx->vals;
    v[d->ix] = d->x;
    v[d->iy] = v[d->iu] - d->k * d->x;
    return SCM_OK;
}

static int advance(sc_ctx *ctx, double t, double h) {
    (void)t;
    Data *d = (Data *)ctx->data;
    double x = d->x + h * (ctx->vals[d->iu] - d->k * d->x);
    if (!isfinite(x)) return sc_fail(ctx, SCM_ERR_DIVERGED, "x = %g", x);
    d->x = x;
    return compute(ctx) == SCM_OK ? SCM_OUTPUTS_WRITTEN : SCM_ERR_FAILED;
}

const sc_model_impl SC_IMPL = {sizeof(Data), 1, configure, compute, advance, NULL};
