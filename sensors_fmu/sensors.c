/*
 * Sensors, standalone (C): the plant's true q, v, lambda -> sampled, delayed, noisy, quantised measurements
 * (sc_sensors, noise from sc_rng), behind the FMU's variables (fmu_glue/specs.py, sensors_variables; groups
 * position, attitude, velocity, rate, force), the C twin of sensors.py / fmu_glue/sensors_slave.py. The
 * outputs at t + h depend on the inputs then: computed when read.
 *
 * FMI 2.0 (and the Python FMU): the groups sample on their own grid, '<group>.period' a multiple of the
 * communication step (sc_sensors_advance at doStep). FMI 3.0: one input clock per group (the interval is
 * '<group>.period'), and the FMI 3 layer calls sc_sensors_fmu_activate with the groups whose clocks are
 * active; doStep only moves the time.
 */
#include <stdio.h>
#include <string.h>

#include "sc_model.h"
#include "sc_sensors.h"

#define NCH 13
static const char *const GROUP[5] = {"position", "attitude", "velocity", "rate", "force"};
static const int NCHAN[5] = {3, 3, 3, 3, 1};
static const char *const CHANNEL[NCH] = {"q.x", "q.y", "q.z", "q.phi", "q.theta", "q.psi", "v.u", "v.v",
                                         "v.w", "v.p", "v.q", "v.r", "lambda"};
static const char *const MEASURED[NCH] = {"q_m.x", "q_m.y", "q_m.z", "q_m.phi", "q_m.theta", "q_m.psi", "v_m.u",
                                          "v_m.v", "v_m.w", "v_m.p", "v_m.q", "v_m.r", "lambda_m"};

typedef struct {
    sc_sensors_params p;
    sc_sensors_state s;
    int iin[NCH], iout[NCH];
} Data;

static double par(sc_ctx *ctx, const char *a, const char *b) {
    char name[64];
    snprintf(name, sizeof name, "%s.%s", a, b);
    int vr = sc_vr(name);
    return vr < 0 ? 0.0 : ctx->vals[vr];
}

static int configure(sc_ctx *ctx) {
    Data *d = (Data *)ctx->data;
    sc_sensors_params *p = &d->p;
    memset(p, 0, sizeof *p);
    p->n_groups = 5;
    for (int g = 0; g < 5; g++) {
        p->n_channels[g] = NCHAN[g];
        p->period[g] = par(ctx, GROUP[g], "period");
        p->delay[g] = (int32_t)par(ctx, GROUP[g], "delay");
        snprintf(p->group_name[g], SC_SEN_NAME_LEN, "%s", GROUP[g]);
    }
    for (int c = 0; c < NCH; c++) {
        p->noise_std[c] = par(ctx, "noise_std", CHANNEL[c]);
        p->bias[c] = par(ctx, "bias", CHANNEL[c]);
        p->quantum[c] = par(ctx, "quantum", CHANNEL[c]);
        snprintf(p->channel_name[c], SC_SEN_NAME_LEN, "%s", CHANNEL[c]);
        d->iin[c] = sc_vr(CHANNEL[c]);
        d->iout[c] = sc_vr(MEASURED[c]);
        if (d->iin[c] < 0 || d->iout[c] < 0)
            return sc_fail(ctx, SCM_ERR_FAILED, "the variable table lacks %s or %s", CHANNEL[c], MEASURED[c]);
    }
    p->seed = (uint64_t)(int64_t)ctx->vals[sc_vr("seed")];
    if (sc_sensors_init(p, &d->s, ctx->msg, sizeof ctx->msg) != 0) return SCM_ERR_PARAMETER;
    return SCM_OK;
}

static void read_x(const sc_ctx *ctx, const Data *d, double x[NCH]) {
    for (int c = 0; c < NCH; c++) x[c] = ctx->vals[d->iin[c]];
}

static int compute(sc_ctx *ctx) {
    Data *d = (Data *)ctx->data;
    double x[NCH], y[NCH];
    read_x(ctx, d, x);
    sc_sensors_measure(&d->p, &d->s, x, y);
    for (int c = 0; c < NCH; c++) ctx->vals[d->iout[c]] = y[c];
    return SCM_OK;
}

static int advance(sc_ctx *ctx, double t, double h) {
    (void)t;
    Data *d = (Data *)ctx->data;
    double x[NCH];
    read_x(ctx, d, x);
    if (sc_sensors_advance(&d->p, &d->s, x, h, ctx->msg, sizeof ctx->msg) != 0) {
        size_t n = strlen(ctx->msg);
        snprintf(ctx->msg + n, sizeof ctx->msg - n, "; the instance will not step");
        return SCM_ERR_FAILED;
    }
    return SCM_OK;
}

static int check_state(sc_ctx *ctx, const void *data) {
    const Data *d = (const Data *)data;
    if (sc_sensors_check(&d->p, ctx->msg, sizeof ctx->msg) != 0) return SCM_ERR_FAILED;
    return sc_sensors_state_check(&d->p, &d->s, ctx->msg, sizeof ctx->msg) == 0 ? SCM_OK : SCM_ERR_FAILED;
}

/* FMI 3.0 (native/sc_fmi3.h, the generated table's activate): the activations of the groups whose clocks are
 * set in `active` (bit g: the clock of group g, the clocks in GROUP order), in group order, so the noise is
 * drawn as sc_sensors_advance draws it at a step where those groups sample. Writes those groups' outputs. */
int sc_sensors_fmu_activate(sc_ctx *ctx, unsigned int active);
int sc_sensors_fmu_activate(sc_ctx *ctx, unsigned int active) {
    Data *d = (Data *)ctx->data;
    double x[NCH], y[NCH];
    int c0 = 0;
    read_x(ctx, d, x);
    for (int g = 0; g < 5; g++) {
        if (active & (1u << g)) {
            sc_sensors_activate(&d->p, &d->s, g, x, y);
            for (int c = c0; c < c0 + NCHAN[g]; c++) ctx->vals[d->iout[c]] = y[c];
        }
        c0 += NCHAN[g];
    }
    return SCM_OK;
}

const sc_model_impl SC_IMPL = {sizeof(Data), 1, configure, compute, advance, check_state};
