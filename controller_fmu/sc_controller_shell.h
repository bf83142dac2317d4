/*
 * What the three controller FMUs' C shells share (sliding_pd_controller.c, pd_controller.c,
 * approach_push_controller.c): their common interface (fmu_glue/specs.py, _controller_io) mapped onto
 * sc_control's structs, the wall and M_hat parameters, and the sampled-controller contract of the Python
 * glue (fmu_glue/controller_slave.py): at a communication point the outputs are computed from the committed
 * state (and held until an input changes); doStep commits that sample.
 */
#ifndef SC_CONTROLLER_SHELL_H
#define SC_CONTROLLER_SHELL_H

#include <stdio.h>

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

#endif
