/*
 * Thrusters, standalone (C): commanded wrench -> allocation within the thrusters' limits -> first-order lag
 * -> delivered wrench tau = B f (sc_thrusters), behind the FMU's variables (fmu_glue/specs.py,
 * thrusters_variables: 8 slots, idle slots with a zero column and zero limits), the C twin of thrusters.py /
 * fmu_glue/thrusters_slave.py. tau and f follow the lag state (no feedthrough from u); f_cmd, residual and
 * saturated_fraction are the allocation of the current u.
 */
#include <stdio.h>

#include "sc_model.h"
#include "sc_thrusters.h"

#define SLOTS 8
static const char *const U[6] = {"X", "Y", "Z", "K", "M", "N"};

typedef struct {
    sc_thr_model m;
    sc_thr_state s;
    int steady;
    int iu[6], itau[6], iresidual[6], if_[SLOTS], if_cmd[SLOTS], isat;
} Data;

static int vr_of(sc_ctx *ctx, int *vr, const char *fmt, const char *a, int i) {
    char name[64];
    if (a) snprintf(name, sizeof name, fmt, a);
    else snprintf(name, sizeof name, fmt, i);
    *vr = sc_vr(name);
    return *vr < 0 ? sc_fail(ctx, SCM_ERR_FAILED, "the variable table lacks '%s'", name) : SCM_OK;
}

static double par(sc_ctx *ctx, int i, const char *field) {
    char name[64];
    snprintf(name, sizeof name, "thruster%d.%s", i, field);
    int vr = sc_vr(name);
    return vr < 0 ? 0.0 : ctx->vals[vr];
}

static int configure(sc_ctx *ctx) {
    Data *d = (Data *)ctx->data;
    sc_thr_params p;
    int r = SCM_OK;
    p.n = SLOTS;
    p.method = (int32_t)ctx->vals[sc_vr("allocation")];
    for (int i = 0; i < SLOTS; i++) {
        for (int k = 0; k < 6; k++) p.B[k][i] = par(ctx, i, U[k]);
        p.f_max[i] = par(ctx, i, "f_max");
        p.f_min[i] = par(ctx, i, "f_min");
        p.T[i] = par(ctx, i, "T");
        p.weight[i] = par(ctx, i, "weight");
    }
    for (int k = 0; k < 6; k++) {
        char name[32];
        snprintf(name, sizeof name, "dof_weight.%s", U[k]);
        p.dof_weight[k] = ctx->vals[sc_vr(name)];
    }
    if (sc_thr_init(&d->m, &p, ctx->msg, sizeof ctx->msg) != 0) return SCM_ERR_PARAMETER;
    sc_thr_state_init(&d->m, &d->s);
    d->steady = ctx->vals[sc_vr("steady_start")] == 1.0;
    for (int k = 0; k < 6 && r == SCM_OK; k++) {
        r = vr_of(ctx, &d->iu[k], "u.%s", U[k], 0);
        if (r == SCM_OK) r = vr_of(ctx, &d->itau[k], "tau.%s", U[k], 0);
        if (r == SCM_OK) r = vr_of(ctx, &d->iresidual[k], "residual.%s", U[k], 0);
    }
    for (int i = 0; i < SLOTS && r == SCM_OK; i++) {
        r = vr_of(ctx, &d->if_[i], "f.%d", NULL, i);
        if (r == SCM_OK) r = vr_of(ctx, &d->if_cmd[i], "f_cmd.%d", NULL, i);
    }
    if (r == SCM_OK) r = vr_of(ctx, &d->isat, "saturated_fraction", NULL, 0);
    return r;
}

static void write_out(sc_ctx *ctx, const Data *d, const sc_thr_allocation *a) {
    double tau[6];
    sc_thr_wrench(&d->m, d->s.f, tau);
    for (int k = 0; k < 6; k++) {
        ctx->vals[d->itau[k]] = tau[k];
        ctx->vals[d->iresidual[k]] = a->residual[k];
    }
    for (int i = 0; i < SLOTS; i++) {
        ctx->vals[d->if_[i]] = d->s.f[i];
        ctx->vals[d->if_cmd[i]] = a->f[i];
    }
    ctx->vals[d->isat] = a->saturated_fraction;
}

static void read_u(const sc_ctx *ctx, const Data *d, double u[6]) {
    for (int k = 0; k < 6; k++) u[k] = ctx->vals[d->iu[k]];
}

static int compute(sc_ctx *ctx) {
    Data *d = (Data *)ctx->data;
    double u[6], tau[6];
    sc_thr_allocation a;
    read_u(ctx, d, u);
    int rc = sc_thr_outputs(&d->m, &d->s, u, d->steady, &a, tau, ctx->msg, sizeof ctx->msg);
    if (rc == SC_THR_EINPUT) return SCM_ERR_INPUT;
    if (rc != 0) return SCM_ERR_FAILED;
    write_out(ctx, d, &a);
    return SCM_OK;
}

static int advance(sc_ctx *ctx, double t, double h) {
    (void)t;
    Data *d = (Data *)ctx->data;
    double u[6];
    sc_thr_allocation a;
    read_u(ctx, d, u);
    int rc = sc_thr_step(&d->m, &d->s, u, h, d->steady, &a, ctx->msg, sizeof ctx->msg);
    if (rc == SC_THR_EINPUT) return SCM_ERR_INPUT;
    if (rc != 0) return SCM_ERR_FAILED;
    write_out(ctx, d, &a);
    return SCM_OUTPUTS_WRITTEN;
}

static int check_state(sc_ctx *ctx, const void *data) {
    const Data *d = (const Data *)data;
    return sc_thr_state_check(&d->m, &d->s, ctx->msg, sizeof ctx->msg) == 0 ? SCM_OK : SCM_ERR_FAILED;
}

const sc_model_impl SC_IMPL = {sizeof(Data), 1, configure, compute, advance, check_state};
