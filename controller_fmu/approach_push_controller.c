/*
 * ApproachPushController, standalone (C): the approach-and-push supervisor of sc_supervisor around the
 * sliding PD (core/supervisor.py's modes: approach, push, back off) behind the FMU's variables
 * (fmu_glue/specs.py, approach_push_variables: the sliding PD's interface plus the output mode), the C twin
 * of approach_push_controller.py. A sampled controller, as the sliding PD (sc_controller_shell.h), with its
 * force loop's stability warning.
 */
#include "sc_controller_shell.h"
#include "sc_supervisor.h"

typedef struct {
    sc_controller_shell sh;
    int imode;
    sc_supervisor_params law;
    sc_supervisor_state state, next;
} Data;

static void sample(const void *law, const void *state, double t, const sc_control_input *in, sc_control_output *out,
                   void *next) {
    sc_supervisor_output((const sc_supervisor_params *)law, (const sc_supervisor_state *)state, t, in, out,
                         (sc_supervisor_state *)next);
}

static int configure(sc_ctx *ctx) {
    Data *d = (Data *)ctx->data;
    sc_supervisor_gains g;
    sc_control_wall w;
    SC_TRY(sc_controller_shell_init(ctx, &d->sh, &w, g.sliding.M_hat));
    SC_TRY(sc_vr_of(ctx, "", "mode", &d->imode));
    sc_controller_sliding_gains(ctx, &g.sliding);
    g.k_p_app = sc_param(ctx, "k_p_app");
    g.k_d_app = sc_param(ctx, "k_d_app");
    g.v_far = sc_param(ctx, "v_far");
    g.v_contact = sc_param(ctx, "v_contact");
    g.d_slow = sc_param(ctx, "d_slow");
    g.lam_on = sc_param(ctx, "lam_on");
    g.lam_off = sc_param(ctx, "lam_off");
    g.standoff = sc_param(ctx, "standoff");
    g.settle_tol = sc_param(ctx, "settle_tol");
    g.t_blend = sc_param(ctx, "t_blend");
    g.t_force = sc_param(ctx, "t_force");
    g.tau_bumpless = sc_param(ctx, "tau_bumpless");
    g.n_on = (int64_t)sc_param(ctx, "n_on");
    g.n_off = (int64_t)sc_param(ctx, "n_off");
    if (sc_supervisor_setup(&d->law, &g, &w, ctx->msg, sizeof ctx->msg) != SC_CONTROL_OK) return SCM_ERR_PARAMETER;
    sc_supervisor_state_init(&d->state);
    return sc_controller_force_bound(ctx, &d->sh, &d->law.sliding, g.sliding.M_hat);
}

static int compute(sc_ctx *ctx) {
    Data *d = (Data *)ctx->data;
    SC_TRY(sc_controller_compute(ctx, &d->sh, sample, &d->law, &d->state, &d->next));
    ctx->vals[d->imode] = (double)d->next.mode;
    return SCM_OK;
}

static int advance(sc_ctx *ctx, double t, double h) {
    (void)t;
    Data *d = (Data *)ctx->data;
    return sc_controller_advance(ctx, &d->sh, h, compute, &d->state, &d->next, sizeof d->state);
}

const sc_model_impl SC_IMPL = {sizeof(Data), 0, configure, compute, advance, NULL};
