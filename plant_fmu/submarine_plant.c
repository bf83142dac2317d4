/*
 * SubmarinePlant, standalone (C): the constrained vehicle of sc_plant (paper Sec. 2, eqs. (1)-(19); the
 * stepper of docs/stepper.md) behind the FMU's variables (fmu_glue/specs.py, plant_variables), the C twin of
 * submarine_plant.py / fmu_glue/plant_slave.py. The FMU parameters fill sc_plant_config (kplant's mapping,
 * sc_plant.h); sc_plant_init checks them and derives the plant's constants at exitInitializationMode.
 * Outputs at t + h are written by the step itself (the input held), as the Python FMU does.
 */
#include <stdio.h>
#include <string.h>

#include "sc_model.h"
#include "sc_plant.h"

static const char *const Q[6] = {"x", "y", "z", "phi", "theta", "psi"};
static const char *const V[6] = {"u", "v", "w", "p", "q", "r"};
static const char *const U[6] = {"X", "Y", "Z", "K", "M", "N"};
static const char *const DOF[6] = {"surge", "sway", "heave", "roll", "pitch", "yaw"};
static const char *const FC[6] = {"fx", "fy", "fz", "mx", "my", "mz"};
static const char *const XYZ[3] = {"x", "y", "z"};

typedef struct {
    sc_plant_params p;
    sc_current_params cp;
    sc_plant_state s;
    int iu[6], iout[28], in[3];
} Data;

static double par(sc_ctx *ctx, const char *fmt, const char *a) {
    char name[64];
    snprintf(name, sizeof name, fmt, a);
    int vr = sc_vr(name);
    return vr < 0 ? 0.0 : ctx->vals[vr];
}

static int resolve(sc_ctx *ctx, int *vr, const char *fmt, const char *a) {
    char name[64];
    snprintf(name, sizeof name, fmt, a);
    *vr = sc_vr(name);
    return *vr < 0 ? sc_fail(ctx, SCM_ERR_FAILED, "the variable table lacks '%s'", name) : SCM_OK;
}

static int configure(sc_ctx *ctx) {
    Data *d = (Data *)ctx->data;
    sc_plant_config c;
    int r = SCM_OK;
    sc_plant_config_defaults(&c);
    c.mass = par(ctx, "vehicle.%s", "mass");
    c.volume = par(ctx, "vehicle.%s", "volume");
    c.rho = par(ctx, "vehicle.%s", "rho");
    c.g = par(ctx, "vehicle.%s", "g");
    for (int i = 0; i < 3; i++) {
        c.r_g[i] = par(ctx, "vehicle.r_g.%s", XYZ[i]);
        c.r_b[i] = par(ctx, "vehicle.r_b.%s", XYZ[i]);
        c.n[i] = par(ctx, "wall.n.%s", XYZ[i]);
        c.r_c[i] = par(ctx, "wall.r_c.%s", XYZ[i]);
    }
    for (int i = 0; i < 3; i++)
        for (int j = i; j < 3; j++) {
            char ij[8];
            snprintf(ij, sizeof ij, "%d%d", i + 1, j + 1);
            c.inertia[3 * i + j] = c.inertia[3 * j + i] = par(ctx, "vehicle.I_o_%s", ij);
        }
    for (int i = 0; i < 6; i++)
        for (int j = i; j < 6; j++) {
            char ij[8];
            snprintf(ij, sizeof ij, "%d%d", i + 1, j + 1);
            c.added_mass[6 * i + j] = c.added_mass[6 * j + i] = par(ctx, "vehicle.M_A_%s", ij);
        }
    for (int i = 0; i < 6; i++) {
        c.damping_linear[i] = par(ctx, "vehicle.D_lin.%s", DOF[i]);
        c.damping_quadratic[i] = par(ctx, "vehicle.D_quad.%s", DOF[i]);
        c.q0[i] = par(ctx, "q0.%s", Q[i]);
        c.v0[i] = par(ctx, "v0.%s", V[i]);
    }
    c.d = par(ctx, "wall.%s", "d");
    c.P = par(ctx, "wall.%s", "P");
    c.D = par(ctx, "wall.%s", "D");
    c.mu_s = par(ctx, "wall.%s", "mu_s");
    c.mu_d = par(ctx, "wall.%s", "mu_d");
    c.v_eps = par(ctx, "wall.%s", "v_eps");
    c.v_stribeck = par(ctx, "wall.%s", "v_stribeck");
    c.k = par(ctx, "wall.%s", "k");
    c.exponent = par(ctx, "wall.%s", "exponent");
    c.restitution = par(ctx, "wall.%s", "restitution");
    c.mode = (int32_t)par(ctx, "wall.%s", "mode");
    c.current_velocity[0] = par(ctx, "current.%s", "n");
    c.current_velocity[1] = par(ctx, "current.%s", "e");
    c.current_velocity[2] = par(ctx, "current.%s", "d");
    c.current_tau = par(ctx, "current.%s", "tau");
    c.current_sigma = par(ctx, "current.%s", "sigma");
    c.current_interval = par(ctx, "current.%s", "interval");
    c.current_seed = (int64_t)par(ctx, "current.%s", "seed");
    c.surface = (int32_t)par(ctx, "wall.%s", "surface");
    for (int i = 0; i < 3; i++) {
        c.surf_c[i] = par(ctx, "wall.c.%s", XYZ[i]);
        c.surf_axis[i] = par(ctx, "wall.axis.%s", XYZ[i]);
        c.surf_semi[i] = par(ctx, "wall.semi.%s", XYZ[i]);
    }
    c.surf_radius = par(ctx, "wall.%s", "radius");
    if (sc_plant_init(&c, &d->p, &d->cp, ctx->msg, sizeof ctx->msg) != 0) return SCM_ERR_PARAMETER;
    if (sc_plant_start(&d->p, &d->cp, &c, ctx->start_time, &d->s, ctx->msg, sizeof ctx->msg) != 0)
        return SCM_ERR_PARAMETER;
    /* the 28 outputs in sc_plant_fmu_outputs' order */
    int k = 0;
    for (int i = 0; i < 6 && r == SCM_OK; i++) r = resolve(ctx, &d->iout[k++], "q.%s", Q[i]);
    for (int i = 0; i < 6 && r == SCM_OK; i++) r = resolve(ctx, &d->iout[k++], "v.%s", V[i]);
    for (int i = 0; i < 6 && r == SCM_OK; i++) r = resolve(ctx, &d->iout[k++], "q_dot.%s", Q[i]);
    if (r == SCM_OK) r = resolve(ctx, &d->iout[k++], "%s", "lambda");
    if (r == SCM_OK) r = resolve(ctx, &d->iout[k++], "%s", "varphi");
    for (int i = 0; i < 6 && r == SCM_OK; i++) r = resolve(ctx, &d->iout[k++], "F_c.%s", FC[i]);
    if (r == SCM_OK) r = resolve(ctx, &d->iout[k++], "%s", "F_t");
    if (r == SCM_OK) r = resolve(ctx, &d->iout[k++], "%s", "slip");
    for (int i = 0; i < 6 && r == SCM_OK; i++) r = resolve(ctx, &d->iu[i], "u.%s", U[i]);
    for (int i = 0; i < 3 && r == SCM_OK; i++) r = resolve(ctx, &d->in[i], "n.%s", XYZ[i]);
    return r;
}

static void read_u(const sc_ctx *ctx, const Data *d, double u[6]) {
    for (int i = 0; i < 6; i++) u[i] = ctx->vals[d->iu[i]];
}

static void write_out(sc_ctx *ctx, const Data *d, const double out[28]) {
    double n[3];
    for (int i = 0; i < 28; i++) ctx->vals[d->iout[i]] = out[i];
    sc_plant_normal(&d->p, d->s.x, n);   /* the contact normal n.x, n.y, n.z (the plane: wall.n) */
    for (int i = 0; i < 3; i++) ctx->vals[d->in[i]] = n[i];
}

static int compute(sc_ctx *ctx) {
    Data *d = (Data *)ctx->data;
    double u[6], out[28];
    read_u(ctx, d, u);
    sc_plant_fmu_outputs(&d->p, &d->s, u, out);
    write_out(ctx, d, out);
    return SCM_OK;
}

static int advance(sc_ctx *ctx, double t, double h) {
    Data *d = (Data *)ctx->data;
    double u[6], out[28];
    read_u(ctx, d, u);
    int rc = sc_plant_fmu_step(&d->p, &d->cp, &d->s, u, t, h, out);
    if (rc == SC_OK) {
        write_out(ctx, d, out);
        return SCM_OUTPUTS_WRITTEN;
    }
    if (rc == SC_ERR_DIVERGED) {
        char q[400];
        size_t n = 0;
        q[0] = 0;
        for (int i = 0; i < 12 && n < sizeof q; i++) {
            int w = snprintf(q + n, sizeof q - n, "%s%.3g", i ? ", " : "", out[i]);
            if (w < 0) break;
            n += (size_t)w;
        }
        return sc_fail(ctx, SCM_ERR_DIVERGED, "the state is no longer finite (q, v = %s); a too large communication "
                       "step for the controller's gains, or an unbounded input, is the usual cause (with wall "
                       "friction also: a friction so large against the added-mass coupling that the rigid contact "
                       "has no solution, Painleve's paradox)", q);
    }
    if (rc == SC_ERR_SUBSTEPS)
        return sc_fail(ctx, SCM_ERR_FAILED, "plant stepper exceeded %d substeps in a step of %g s",
                       (int)d->p.max_substeps, h);
    if (rc == SC_ERR_CURRENT)
        return sc_fail(ctx, SCM_ERR_FAILED, "the ocean current is not defined at t = %.17g s (a varying current "
                       "needs t >= 0)", t);
    return sc_fail(ctx, SCM_ERR_FAILED, "the plant step failed (code %d)", rc);
}

const sc_model_impl SC_IMPL = {sizeof(Data), 1, configure, compute, advance, NULL};
