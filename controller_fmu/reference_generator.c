/*
 * ReferenceGenerator, standalone (C): q_d(t), q_dot_d(t), lambda_d(t), one sc_reference profile per channel
 * (ref.<channel>.kind/value/amplitude/t0/duration/period/phase, fmu_glue/specs.py reference_variables),
 * the C twin of reference_generator.py. Constant profiles (the paper's set point) do not change with time:
 * nothing is recomputed after a step then.
 */
#include <stdio.h>

#include "sc_model.h"
#include "sc_reference.h"

static const char *const CHANNELS[7] = {"x", "y", "z", "phi", "theta", "psi", "lambda"};
static const char *const Q[6] = {"x", "y", "z", "phi", "theta", "psi"};

typedef struct {
    sc_reference_params ref;
    int q_d[6], q_dot_d[6], lam_d;
} Data;

static double param(sc_ctx *ctx, const char *ch, const char *field) {
    char name[64];
    snprintf(name, sizeof name, "ref.%s.%s", ch, field);
    int vr = sc_vr(name);
    return vr < 0 ? 0.0 : ctx->vals[vr];
}

static int configure(sc_ctx *ctx) {
    Data *d = (Data *)ctx->data;
    int varying = 0;
    for (int c = 0; c < 7; c++) {
        sc_profile *p = c < 6 ? &d->ref.q[c] : &d->ref.lam;
        p->kind = (int)param(ctx, CHANNELS[c], "kind");
        p->value = param(ctx, CHANNELS[c], "value");
        p->amplitude = param(ctx, CHANNELS[c], "amplitude");
        p->t0 = param(ctx, CHANNELS[c], "t0");
        p->duration = param(ctx, CHANNELS[c], "duration");
        p->period = param(ctx, CHANNELS[c], "period");
        p->phase = param(ctx, CHANNELS[c], "phase");
        char msg[512];
        if (sc_profile_check(p, msg, sizeof msg) != SC_REFERENCE_OK)
            return sc_fail(ctx, SCM_ERR_PARAMETER, "channel 'ref.%s': %s", CHANNELS[c], msg);
        varying |= p->kind != SC_PROFILE_CONSTANT;
    }
    ctx->outputs_change_on_step = varying;
    for (int i = 0; i < 6; i++) {
        char a[32], b[32];
        snprintf(a, sizeof a, "q_d.%s", Q[i]);
        snprintf(b, sizeof b, "q_dot_d.%s", Q[i]);
        d->q_d[i] = sc_vr(a);
        d->q_dot_d[i] = sc_vr(b);
        if (d->q_d[i] < 0 || d->q_dot_d[i] < 0) return sc_fail(ctx, SCM_ERR_FAILED, "the variable table lacks %s", a);
    }
    d->lam_d = sc_vr("lambda_d");
    return d->lam_d < 0 ? sc_fail(ctx, SCM_ERR_FAILED, "the variable table lacks lambda_d") : SCM_OK;
}

static int compute(sc_ctx *ctx) {
    Data *d = (Data *)ctx->data;
    double q_d[6], q_dot_d[6], lam_d;
    sc_reference_eval(&d->ref, ctx->time, q_d, q_dot_d, &lam_d);
    for (int i = 0; i < 6; i++) {
        ctx->vals[d->q_d[i]] = q_d[i];
        ctx->vals[d->q_dot_d[i]] = q_dot_d[i];
    }
    ctx->vals[d->lam_d] = lam_d;
    return SCM_OK;
}

static int advance(sc_ctx *ctx, double t, double h) {
    (void)ctx;
    (void)t;
    (void)h;
    return SCM_OK;
}

const sc_model_impl SC_IMPL = {sizeof(Data), 1, configure, compute, advance, NULL};
