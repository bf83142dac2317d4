/*
 * What the three controller FMUs' C shells share (sliding_pd_controller.c, pd_controller.c,
 * approach_push_controller.c): their common interface (fmu_glue/specs.py, _controller_io) mapped onto
 * sc_control's structs, the wall and M_hat parameters, the sampled-controller contract of the Python
 * glue (fmu_glue/controller_slave.py): at a communication point the outputs are computed from the committed
 * state (and held until an input changes); doStep commits that sample, and the sampled force loop's
 * stability warning (sc_control's sc_force_loop_bound) at exitInitializationMode and at the first doStep.
 * A shell keeps an sc_controller_shell at the start of its data and gives its law's sample as a
 * sc_controller_sample_fn on its own parameter and state structs.
 */
#ifndef SC_CONTROLLER_SHELL_H
#define SC_CONTROLLER_SHELL_H

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "sc_contact.h"
#include "sc_control.h"
#include "sc_model.h"

static const char *const SC_Q[6] = {"x", "y", "z", "phi", "theta", "psi"};
static const char *const SC_V[6] = {"u", "v", "w", "p", "q", "r"};
static const char *const SC_U[6] = {"X", "Y", "Z", "K", "M", "N"};
static const char *const SC_DOF[6] = {"surge", "sway", "heave", "roll", "pitch", "yaw"};

/* value references of the controllers' inputs and outputs */
typedef struct {
    int q[6], v[6], lam, q_d[6], q_dot_d[6], lam_d, n[3];
    int u[6], S_qp[6], S_qF;
} sc_controller_io;

static int sc_vr_of(sc_ctx *ctx, const char *prefix, const char *name, int *vr) {
    char full[64];
    snprintf(full, sizeof full, "%s%s", prefix, name);
    *vr = sc_vr(full);
    return *vr < 0 ? sc_fail(ctx, SCM_ERR_FAILED, "the variable table has no '%s'", full) : SCM_OK;
}

#define SC_TRY(expr)                                                                                   \
    do {                                                                                               \
        int r_ = (expr);                                                                               \
        if (r_ < 0) return r_;                                                                         \
    } while (0)

static int sc_controller_io_init(sc_ctx *ctx, sc_controller_io *io) {
    for (int i = 0; i < 6; i++) {
        SC_TRY(sc_vr_of(ctx, "q.", SC_Q[i], &io->q[i]));
        SC_TRY(sc_vr_of(ctx, "v.", SC_V[i], &io->v[i]));
        SC_TRY(sc_vr_of(ctx, "q_d.", SC_Q[i], &io->q_d[i]));
        SC_TRY(sc_vr_of(ctx, "q_dot_d.", SC_Q[i], &io->q_dot_d[i]));
        SC_TRY(sc_vr_of(ctx, "u.", SC_U[i], &io->u[i]));
        SC_TRY(sc_vr_of(ctx, "S_qp.", SC_Q[i], &io->S_qp[i]));
    }
    SC_TRY(sc_vr_of(ctx, "", "lambda", &io->lam));
    SC_TRY(sc_vr_of(ctx, "", "lambda_d", &io->lam_d));
    SC_TRY(sc_vr_of(ctx, "", "S_qF", &io->S_qF));
    SC_TRY(sc_vr_of(ctx, "n.", "x", &io->n[0]));
    SC_TRY(sc_vr_of(ctx, "n.", "y", &io->n[1]));
    SC_TRY(sc_vr_of(ctx, "n.", "z", &io->n[2]));
    return SCM_OK;
}

static double sc_param(sc_ctx *ctx, const char *name) {
    int vr = sc_vr(name);
    return vr < 0 ? 0.0 : ctx->vals[vr];
}

/* the wall (wall.n.*, wall.d, wall.r_c.*), its normal normalised as core/contact.py's Wall does */
static int sc_controller_wall(sc_ctx *ctx, sc_control_wall *w) {
    double n[3], r_c[3];
    const char *xyz[3] = {"x", "y", "z"};
    for (int i = 0; i < 3; i++) {
        char a[32], b[32];
        snprintf(a, sizeof a, "wall.n.%s", xyz[i]);
        snprintf(b, sizeof b, "wall.r_c.%s", xyz[i]);
        n[i] = sc_param(ctx, a);
        r_c[i] = sc_param(ctx, b);
    }
    if (sc_wall_normalize(n, sc_param(ctx, "wall.d"), w->n, &w->d) != 0)
        return sc_fail(ctx, SCM_ERR_PARAMETER, "wall normal 'wall.n.x', 'wall.n.y', 'wall.n.z' must be non-zero, "
                       "got (%g, %g, %g)", n[0], n[1], n[2]);
    for (int i = 0; i < 3; i++) w->r_c[i] = r_c[i];
    return SCM_OK;
}

static void sc_controller_m_hat(sc_ctx *ctx, double M_hat[6]) {
    for (int i = 0; i < 6; i++) {
        char a[32];
        snprintf(a, sizeof a, "M_hat.%s", SC_DOF[i]);
        M_hat[i] = sc_param(ctx, a);
    }
}

/* the sliding PD's gains (the SlidingPDController's and the ApproachPushController's parameters) besides M_hat */
static void sc_controller_sliding_gains(sc_ctx *ctx, sc_sliding_pd_gains *g) {
    g->alpha = sc_param(ctx, "alpha");
    g->beta = sc_param(ctx, "beta");
    g->gamma1 = sc_param(ctx, "gamma1");
    g->gamma2 = sc_param(ctx, "gamma2");
    g->k_d = sc_param(ctx, "k_d");
    g->sigma = sc_param(ctx, "sigma");
    g->eta = sc_param(ctx, "eta");
    g->mu = sc_param(ctx, "mu");
}

static void sc_controller_read(const sc_ctx *ctx, const sc_controller_io *io, sc_control_input *in) {
    const double *v = ctx->vals;
    for (int i = 0; i < 6; i++) {
        in->q[i] = v[io->q[i]];
        in->v[i] = v[io->v[i]];
        in->q_d[i] = v[io->q_d[i]];
        in->q_dot_d[i] = v[io->q_dot_d[i]];
    }
    in->lambda = v[io->lam];
    in->lambda_d = v[io->lam_d];
    for (int i = 0; i < 3; i++) in->n_c[i] = v[io->n[i]];   /* the plant's contact normal; 0: not connected */
}

static void sc_controller_write(sc_ctx *ctx, const sc_controller_io *io, const sc_control_output *out) {
    double *v = ctx->vals;
    for (int i = 0; i < 6; i++) {
        v[io->u[i]] = out->u[i];
        v[io->S_qp[i]] = out->S_qp[i];
    }
    v[io->S_qF] = out->S_qF;
}

/* one sample of the shell's law: from the committed state at t and the inputs, the outputs and the state after
 * committing the sample (law and states: the shell's own structs) */
typedef void (*sc_controller_sample_fn)(const void *law, const void *state, double t, const sc_control_input *in,
                                        sc_control_output *out, void *next);

/* what every controller shell keeps in its data (plain data: the FMU state is a copy of it) */
typedef struct {
    sc_controller_io io;
    int pending;                 /* a sample computed at t_pending, not yet committed */
    double t_pending;
    int has_bound, step_checked; /* the force loop's check (the sliding PD's laws), at the first doStep too */
    sc_force_check check;
    double expected_step;
} sc_controller_shell;

/* configure's common part: the io, the wall and M_hat */
static int sc_controller_shell_init(sc_ctx *ctx, sc_controller_shell *sh, sc_control_wall *w, double M_hat[6]) {
    SC_TRY(sc_controller_io_init(ctx, &sh->io));
    SC_TRY(sc_controller_wall(ctx, w));
    sc_controller_m_hat(ctx, M_hat);
    sh->pending = 0;
    sh->has_bound = 0;
    sh->step_checked = 0;
    return SCM_OK;
}

/* the warning if the communication step h (named what) breaks the force loop's bound */
static void sc_controller_check_step(const sc_ctx *ctx, const sc_controller_shell *sh, double h, const char *what) {
    char msg[SC_MSG_SIZE];
    if (sh->has_bound && sc_force_check_step(&sh->check, h, what, msg, sizeof msg))
        sc_log(ctx, SC_LOG_WARNING, "%s", msg);
}

/* the sliding PD p's force-loop check: the bound at the inputs' start pose for the inertia diag(M_hat) and the
 * importer's expected_algorithm, the rest of its loop from the expected_* parameters; expected_step checked
 * (core/stability.py, fmu_glue/controller_slave.py) */
static int sc_controller_force_bound(sc_ctx *ctx, sc_controller_shell *sh, const sc_sliding_pd_params *p,
                                     const double M_hat[6]) {
    double M[36], q[6];
    sc_force_bound b;
    int finite = 1;
    memset(M, 0, sizeof M);
    for (int i = 0; i < 6; i++) {
        M[7 * i] = M_hat[i];
        q[i] = ctx->vals[sh->io.q[i]];
        finite = finite && isfinite(q[i]);
    }
    if (!finite) memset(q, 0, sizeof q);
    if (sc_force_loop_bound(p, M, q, (int)sc_param(ctx, "expected_algorithm"), &b, ctx->msg, sizeof ctx->msg)
            != SC_CONTROL_OK
        || sc_force_check_init(&sh->check, &b, sc_param(ctx, "expected_plant_step"),
                               sc_param(ctx, "expected_thruster_lag"), sc_param(ctx, "expected_sensor_period"),
                               sc_param(ctx, "expected_sensor_delay"), ctx->msg, sizeof ctx->msg) != SC_CONTROL_OK)
        return SCM_ERR_PARAMETER;
    sh->has_bound = 1;
    sh->expected_step = sc_param(ctx, "expected_step");
    sc_controller_check_step(ctx, sh, sh->expected_step, "expected_step");
    return SCM_OK;
}

/* compute: the law's sample at ctx->time from the committed state and the inputs, the outputs written */
static int sc_controller_compute(sc_ctx *ctx, sc_controller_shell *sh, sc_controller_sample_fn sample,
                                 const void *law, const void *state, void *next) {
    sc_control_input in;
    sc_control_output out;
    sc_controller_read(ctx, &sh->io, &in);
    sample(law, state, ctx->time, &in, &out, next);
    sc_controller_write(ctx, &sh->io, &out);
    sh->pending = 1;
    sh->t_pending = ctx->time;
    return SCM_OK;
}

/* advance: at the first doStep the step's check (when it is not expected_step, which configure checked); the
 * sample at ctx->time computed if the inputs changed since (compute: the shell's), then committed (next into
 * state, size bytes) */
static int sc_controller_advance(sc_ctx *ctx, sc_controller_shell *sh, double h, int (*compute)(sc_ctx *ctx),
                                 void *state, const void *next, size_t size) {
    if (!sh->step_checked) {
        sh->step_checked = 1;
        if (fabs(h - sh->expected_step) > 1e-12 * h) sc_controller_check_step(ctx, sh, h, "the communication step");
    }
    if (!sh->pending || sh->t_pending != ctx->time) SC_TRY(compute(ctx));
    memcpy(state, next, size);
    sh->pending = 0;
    return SCM_OK;
}

#endif
