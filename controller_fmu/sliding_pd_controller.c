/*
 * SlidingPDController, standalone (C): the sliding PD of sc_control (paper eqs. (20)-(35)) behind the
 * FMU's variables (fmu_glue/specs.py, sliding_pd_variables), the C twin of sliding_pd_controller.py.
 * A sampled controller: at each communication point the outputs u, S_qp, S_qF come from the committed
 * state and the inputs; doStep commits the sample (fmu_glue/controller_slave.py).
 */
#include "sc_controller_shell.h"

typedef struct {
    sc_controller_io io;
    sc_sliding_pd_params law;
    sc_control_state state, next;   /* committed; after the pending sample */
    int pending;                    /* a sample computed at t_pending, not yet committed */
    double t_pending;
} Data;

static int configure(sc_ctx *ctx) {
    Data *d = (Data *)ctx->data;
    sc_sliding_pd_gains g;
    sc_control_wall w;
    SC_TRY(sc_controller_io_init(ctx, &d->io));
    SC_TRY(sc_controller_wall(ctx, &w));
    sc_controller_m_hat(ctx, g.M_hat);
    g.alpha = sc_param(ctx, "alpha");
    g.beta = sc_param(ctx, "beta");
    g.gamma1 = sc_param(ctx, "gamma1");
    g.gamma2 = sc_param(ctx, "gamma2");
    g.k_d = sc_param(ctx, "k_d");
    g.sigma = sc_param(ctx, "sigma");
    g.eta = sc_param(ctx, "eta");
    g.mu = sc_param(ctx, "mu");
    if (sc_sliding_pd_setup(&d->law, &g, &w, ctx->msg, sizeof ctx->msg) != SC_CONTROL_OK) return SCM_ERR_PARAMETER;
    sc_control_state_init(&d->state);
    d->pending = 0;
    return SCM_OK;
}

static int compute(sc_ctx *ctx) {
    Data *d = (Data *)ctx->data;
    sc_control_input in;
    sc_control_output out;
    sc_controller_read(ctx, &d->io, &in);
    sc_sliding_pd_output(&d->law, &d->state, ctx->time, &in, &out, &d->next);
    sc_controller_write(ctx, &d->io, &out);
    d->pending = 1;
    d->t_pending = ctx->time;
    return SCM_OK;
}

static int advance(sc_ctx *ctx, double t, double h) {
    (void)t;
    (void)h;
    Data *d = (Data *)ctx->data;
    if (!d->pending || d->t_pending != ctx->time) compute(ctx);
    d->state = d->next;
    d->pending = 0;
    return SCM_OK;
}

const sc_model_impl SC_IMPL = {sizeof(Data), 0, configure, compute, advance, NULL};
