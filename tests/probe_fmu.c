/* A small FMI 2.0 co-simulation FMU of the test suite's own (not the project's FMUs), for
 * checking the co-simulation master against libcosim: Real, Integer and Boolean inputs and
 * outputs, one output with direct feedthrough (also during initialisation), one state.
 *
 *   parameters  c (Real), gain (Real), k (Integer), threshold (Real)
 *   inputs      u (Real), i_in (Integer), b_in (Boolean)
 *   outputs     y   = c + gain * u           (direct feedthrough, at any time)
 *               x   = integral of u dt       (state, starts at c)
 *               n   = k + i_in + steps taken (Integer)
 *               b   = (u > threshold) xor b_in  (Boolean)
 *   k < -1000   every get after -1000 - k steps is refused (a component that fails mid-run)
 *
 * Value references: 0 c, 1 gain, 2 u, 3 y, 4 x, 5 threshold | Integer 0 k, 1 i_in, 2 n |
 * Boolean 0 b_in, 1 b. Compiled by tests/probe_fmu.py with fmpy's FMI 2.0 headers. */
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

typedef struct {
    double r[6];
    int i[3];
    int b[2];
    int steps;
    const fmi2CallbackFunctions *cb;
} Probe;

static void update(Probe *p) {
    p->r[3] = p->r[0] + p->r[1] * p->r[2];
    p->i[2] = p->i[0] + p->i[1] + p->steps;
    p->b[1] = (p->r[2] > p->r[5]) != (p->b[0] != 0);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean l, size_t n, const fmi2String s[]) { return fmi2OK; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    Probe *p = calloc(1, sizeof(Probe));
    if (!p) return NULL;
    p->r[1] = 1.0;
    p->r[5] = 0.5;
    p->cb = cb;
    update(p);
    return p;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean t, fmi2Real tol, fmi2Real start, fmi2Boolean s, fmi2Real stop) { return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { Probe *p = c; p->r[4] = p->r[0]; update(p); return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { update((Probe *)c); return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { return fmi2OK; }

#define GETSET(NAME, TYPE, FIELD, COUNT)                                                      \
fmi2Status fmi2Get##NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n, TYPE v[]) { \
    Probe *p = c; update(p);                                                                  \
    if (p->i[0] < -1000 && p->steps >= -1000 - p->i[0]) return fmi2Error;                    \
    for (size_t k = 0; k < n; k++) { if (vr[k] >= COUNT) return fmi2Error; v[k] = p->FIELD[vr[k]]; } \
    return fmi2OK; }                                                                          \
fmi2Status fmi2Set##NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n, const TYPE v[]) { \
    Probe *p = c;                                                                             \
    for (size_t k = 0; k < n; k++) { if (vr[k] >= COUNT) return fmi2Error; p->FIELD[vr[k]] = v[k]; } \
    update(p); return fmi2OK; }
GETSET(Real, fmi2Real, r, 6)
GETSET(Integer, fmi2Integer, i, 3)
GETSET(Boolean, fmi2Boolean, b, 2)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { return fmi2Error; }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { return fmi2Error; }

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSet) {
    Probe *p = c;
    p->r[4] += p->r[2] * h;
    p->steps += 1;
    update(p);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { return fmi2Error; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) { return fmi2Error; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { return fmi2Error; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) { return fmi2Error; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { return fmi2Error; }
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference a[], size_t na,
                                        const fmi2ValueReference b[], size_t nb, const fmi2Real dv[], fmi2Real r[]) { return fmi2Error; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer o[], const fmi2Real v[]) { return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer o[], fmi2Real v[]) { return fmi2Error; }
