/*
 * SlidingPDController, standalone (C): the sliding PD of sc_control (paper eqs. (20)-(35)) behind the
 * FMU's variables (fmu_glue/specs.py, sliding_pd_variables), the C twin of sliding_pd_controller.py.
 * A sampled controller: at each communication point the outputs u, S_qp, S_qF come from the committed
 * state and the inputs; doStep commits the sample (fmu_glue/controller_slave.py; sc_controller_shell.h).
 * At exitInitializationMode (expected_step) and at the first doStep it warns when the step breaks the
 * sampled force loop's stability bound (sc_force_loop_bound).
 */
#include "sc_controller_shell.h"

typedef struct {
    sc_controller_shell sh;
    sc_sliding_pd_params law;
    sc_control_state state, next;   /* committed; after the pending sample */
} Data;

static void sample(const void *law, const void *state, double t, const sc_control_input *in, sc_control_output *out,
                   void *next) {
    sc_sliding_pd_output((const sc_sliding_pd_params *)law, (const sc_control_state *)state, t, in, out,
                         (sc_control_state *)next);
}

static int configure(sc_ctx *ctx) {
    Data *d = (Data *)ctx->data;
    sc_sliding_pd_gains g;
    sc_control_wall w;
    SC_TRY(sc_controller_shell_init(ctx, &d->sh, &w, g.M_hat));
    sc_controller_sliding_gains(ctx, &g);
    if (sc_sliding_pd_setup(&d->law, &g, &w, ctx->msg, sizeof ctx->msg) != SC_CONTROL_OK) return SCM_ERR_PARAMETER;
    sc_control_state_init(&d->state);
    return sc_controller_force_bound(ctx, &d->sh, &d->law, g.M_hat);
}

static int compute(sc_ctx *ctx) {
    Data *d = (Data *)ctx->data;
    return sc_controller_compute(ctx, &d->sh, sample, &d->law, &d->state, &d->next);
}

static int advance(sc_ctx *ctx, double t, double h) {
    (void)t;
    Data *d = (Data *)ctx->data;
    return sc_controller_advance(ctx, &d->sh, h, compute, &d->state, &d->next, sizeof d->state);
}

const sc_model_impl SC_IMPL = {sizeof(Data), 0, configure, compute, advance, NULL};
