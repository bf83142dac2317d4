/*
 * ApproachPushController, standalone (C): the approach-and-push supervisor of sc_supervisor around the
 * sliding PD (core/supervisor.py's modes: approach, push, back off) behind the FMU's variables
 * (fmu_glue/specs.py, approach_push_variables: the sliding PD's interface plus the output mode), the C twin
 * of approach_push_controller.py. A sampled controller, as the sliding PD (sc_controller_shell.h).
 */
#include "sc_controller_shell.h"
#include "sc_supervisor.h"

typedef struct {
    sc_controller_io io;
    int imode;
    sc_supervisor_params law;
    sc_supervisor_state state, next;
    int pending;
    double t_pending;
} Data;

static int configure(sc_ctx *ctx) {
    Data *d = (Data *)ctx->data;
    sc_supervisor_gains g;
    sc_control_wall w;
    SC_TRY(sc_controller_io_init(ctx, &d->io));
    SC_TRY(sc_vr_of(ctx, "", "mode", &d->imode));
    SC_TRY(sc_controller_wall(ctx, &w));
    sc_controller_m_hat(ctx, g.sliding.M_hat);
    g.sliding.alpha = sc_param(ctx, "alpha");
    g.sliding.beta = sc_param(ctx, "beta");
    g.sliding.gamma1 = sc_param(ctx, "gamma1");
    g.sliding.gamma2 = sc_param(ctx, "gamma2");
    g.sliding.k_d = sc_param(ctx, "k_d");
    g.sliding.sigma = sc_param(ctx, "sigma");
    g.sliding.eta = sc_param(ctx, "eta");
    g.sliding.mu = sc_param(ctx, "mu");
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
    d->pending = 0;
    return SCM_OK;
}

static int compute(sc_ctx *ctx) {
    Data *d = (Data *)ctx->data;
    sc_control_input in;
    sc_control_output out;
    sc_controller_read(ctx, &d->io, &in);
    sc_supervisor_output(&d->law, &d->state, ctx->time, &in, &out, &d->next);
    sc_controller_write(ctx, &d->io, &out);
    ctx->vals[d->imode] = (double)d->next.mode;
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
