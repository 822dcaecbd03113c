/* The benchmarks' C floor: a do-nothing FMI 2.0 co-simulation FMU written in C, with the variables
 * of one variable table of wcr/fmi/variables.py (no Python, no pythonfmu, nothing of this project
 * in it): what any FMU with that interface costs under a master such as fmpy, whatever language
 * it is written in. It is never shipped.
 *
 * benchmarks/run.py (c_null_fmu) writes variables.h from the table and compiles this file with
 * the system's C compiler against fmpy's FMI 2.0 headers, in a temporary folder:
 *
 *   N_VARIABLES       the number of variables; value reference = index in the table
 *   START_REAL[]      start value of each Real (0 for the others)
 *   START_BOOLEAN[]   start value of each Boolean
 *   START_STRING[]    start value of each String ("" for the others)
 *
 * Getters copy the values held, setters store them (Strings are not settable: the tables have no
 * String input or parameter), fmi2DoStep only moves the time. A value reference outside the
 * table is refused with fmi2Error. */
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"
#include "variables.h"

typedef struct {
    double r[N_VARIABLES];
    fmi2Integer i[N_VARIABLES];
    fmi2Boolean b[N_VARIABLES];
    double time;
} Null;

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean l, size_t n, const fmi2String s[]) { return fmi2OK; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    Null *p = calloc(1, sizeof(Null));
    if (!p) return NULL;
    for (size_t k = 0; k < N_VARIABLES; k++) {
        p->r[k] = START_REAL[k];
        p->b[k] = START_BOOLEAN[k];
    }
    return p;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean t, fmi2Real tol, fmi2Real start, fmi2Boolean s, fmi2Real stop) {
    ((Null *)c)->time = start;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { return fmi2Error; }

#define GETSET(NAME, TYPE, FIELD)                                                              \
fmi2Status fmi2Get##NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n, TYPE v[]) { \
    Null *p = c;                                                                               \
    for (size_t k = 0; k < n; k++) { if (vr[k] >= N_VARIABLES) return fmi2Error; v[k] = p->FIELD[vr[k]]; } \
    return fmi2OK; }                                                                           \
fmi2Status fmi2Set##NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n, const TYPE v[]) { \
    Null *p = c;                                                                               \
    for (size_t k = 0; k < n; k++) if (vr[k] >= N_VARIABLES) return fmi2Error;                 \
    for (size_t k = 0; k < n; k++) p->FIELD[vr[k]] = v[k];                                     \
    return fmi2OK; }
GETSET(Real, fmi2Real, r)
GETSET(Integer, fmi2Integer, i)
GETSET(Boolean, fmi2Boolean, b)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    for (size_t k = 0; k < n; k++) { if (vr[k] >= N_VARIABLES) return fmi2Error; v[k] = START_STRING[vr[k]]; }
    return fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { return fmi2Error; }

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSet) {
    ((Null *)c)->time = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { return fmi2Error; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    if (s != fmi2LastSuccessfulTime) return fmi2Error;
    *v = ((Null *)c)->time;
    return fmi2OK;
}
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
