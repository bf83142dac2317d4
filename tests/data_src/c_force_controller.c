/* CForceController: an FMI 2.0 co-simulation controller written in C against the standard headers
 * (fmi2Functions.h from fmpy's c-code folder), compiled by tests/test_plugin_c.py.
 *
 * The same law as examples/controller_template/pdpi_controller.py (PD on posture, PI on force with
 * lambda_d feed-forward), written with the same operation order, so the two FMUs should agree to
 * rounding. Value references: see VR_* below and the modelDescription written by the test. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

enum { VR_Q = 0, VR_V = 6, VR_LAMBDA = 12, VR_QD = 13, VR_LAMBDA_D = 19, VR_U = 20,
       VR_KP = 26, VR_KD = 27, VR_KF = 28, VR_KI = 29, VR_MHAT = 30, VR_N = 36, N_VARS = 39 };

typedef struct {
    double x[N_VARS];
    double S;
    int dirty;
    fmi2CallbackFunctions cb;
    char name[64];
} Ctrl;

static void compute(Ctrl *c) {
    double *x = c->x;
    double phi = x[VR_Q + 3], th = x[VR_Q + 4], psi = x[VR_Q + 5];
    double cf = cos(phi), sf = sin(phi), ct = cos(th), st = sin(th), cp = cos(psi), sp = sin(psi);
    double R[3][3] = {{cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf},
                      {sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf},
                      {-st, ct * sf, ct * cf}};
    double vb[3] = {x[VR_V], x[VR_V + 1], x[VR_V + 2]};
    double pdot[3], f[3], ub[3], n[3] = {x[VR_N], x[VR_N + 1], x[VR_N + 2]};
    double kp = x[VR_KP], kd = x[VR_KD];
    int i, j;
    for (i = 0; i < 3; i++) pdot[i] = (R[i][0] * vb[0] + R[i][1] * vb[1]) + R[i][2] * vb[2];
    for (i = 0; i < 3; i++)
        f[i] = x[VR_MHAT + i] * (kp * (x[VR_QD + i] - x[VR_Q + i]) + kd * (0.0 - pdot[i]));
    double fn = (f[0] * n[0] + f[1] * n[1]) + f[2] * n[2];
    for (i = 0; i < 3; i++) f[i] = f[i] - fn * n[i];
    double e = x[VR_LAMBDA_D] - x[VR_LAMBDA];
    double lam_c = (x[VR_LAMBDA_D] + x[VR_KF] * e) + x[VR_KI] * c->S;
    for (i = 0; i < 3; i++) f[i] = f[i] - n[i] * lam_c;
    for (i = 0; i < 3; i++) ub[i] = (R[0][i] * f[0] + R[1][i] * f[1]) + R[2][i] * f[2];
    for (i = 0; i < 3; i++) x[VR_U + i] = ub[i];
    for (j = 0; j < 3; j++)
        x[VR_U + 3 + j] = x[VR_MHAT + 3 + j] * (kp * (x[VR_QD + 3 + j] - x[VR_Q + 3 + j])
                                               + kd * (0.0 - x[VR_V + 3 + j]));
    c->dirty = 0;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) { return fmi2OK; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    if (type != fmi2CoSimulation) return NULL;
    Ctrl *c = calloc(1, sizeof(Ctrl));
    if (!c) return NULL;
    c->cb = *cb;
    strncpy(c->name, name ? name : "", sizeof c->name - 1);
    c->x[VR_KP] = 100.0; c->x[VR_KD] = 20.0; c->x[VR_KF] = 0.5; c->x[VR_KI] = 50.0;
    for (int i = 0; i < 6; i++) c->x[VR_MHAT + i] = i < 3 ? 1000.0 : 500.0;
    c->x[VR_N] = 1.0;
    c->dirty = 1;
    return c;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0, fmi2Boolean stopDef,
                               fmi2Real stop) { return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { ((Ctrl *)c)->dirty = 1; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { return fmi2Error; }

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Ctrl *c = comp;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_VARS) return fmi2Error;
        if (vr[i] >= VR_U && vr[i] < VR_U + 6 && c->dirty) compute(c);
        value[i] = c->x[vr[i]];
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Ctrl *c = comp;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_VARS || (vr[i] >= VR_U && vr[i] < VR_U + 6)) return fmi2Error;
        c->x[vr[i]] = value[i];
    }
    c->dirty = 1;
    return fmi2OK;
}
fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Ctrl *c = comp;
#ifdef FAIL_AT_TIME
    /* a test build (-DFAIL_AT_TIME=...): doStep fails from this time on, as a user's FMU may */
    if (t >= FAIL_AT_TIME) return fmi2Error;
#endif
    c->S += (c->x[VR_LAMBDA_D] - c->x[VR_LAMBDA]) * h;
    c->dirty = 1;
    return fmi2OK;
}

/* not supported: the rest of the FMI 2.0 API, present because importers bind every function */
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) { return fmi2Error; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer o[], const fmi2Real v[]) { return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer o[], fmi2Real v[]) { return fmi2Error; }
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) { return fmi2Error; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) { return fmi2Error; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) { return fmi2Error; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) { return fmi2Error; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) { return fmi2Error; }
