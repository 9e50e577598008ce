#define _DEFAULT_SOURCE
/* An FMI 2.0 co-simulation FMU that misbehaves on purpose, compiled by tests/faulty_fmus.py.
 *
 * Parameters: fault (Integer) and fault_at (Real, s). Input u, outputs y = u + time and
 * t = time. From the first doStep that ends at or after fault_at on, the fault is:
 *   0 none;  1 the doStep never returns (sleeps for ever, signals or not);
 *   2 y is NaN;  3 y is +inf;  4 y is -inf;  5 a segfault (a write through NULL);
 *   6 strict: the doStep returns fmi2Error when its input u is not finite (a consumer);
 *   7 the process exits (exit(3)) inside the doStep.
 */
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include "fmi2Functions.h"

enum { VR_FAULT = 0, VR_FAULT_AT = 1, VR_U = 2, VR_Y = 3, VR_T = 4 };

typedef struct {
    double time, fault_at, u;
    int fault, broken;
    fmi2CallbackFunctions cb;
    char name[64];
} Instance;

static void say(Instance *s, fmi2Status status, const char *text) {
    if (s->cb.logger) s->cb.logger(s->cb.componentEnvironment, s->name, status, "logStatusError", text);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]) {
    (void) c; (void) on; (void) n; (void) categories;
    return fmi2OK;
}
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void) guid; (void) resources; (void) visible; (void) loggingOn;
    if (type != fmi2CoSimulation) return NULL;
    Instance *s = calloc(1, sizeof *s);
    s->fault_at = 1e300;
    if (cb) s->cb = *cb;
    snprintf(s->name, sizeof s->name, "%s", name ? name : "");
    return s;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop) {
    (void) tolDefined; (void) tol; (void) stopDefined; (void) stop;
    ((Instance *) c)->time = start;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void) c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void) c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void) c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { (void) c; return fmi2OK; }

static double output_y(Instance *s) {
    if (s->broken) {
        if (s->fault == 2) return NAN;
        if (s->fault == 3) return INFINITY;
        if (s->fault == 4) return -INFINITY;
    }
    return s->u + s->time;
}
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Instance *s = c;
    for (size_t i = 0; i < n; i++)
        value[i] = vr[i] == VR_Y ? output_y(s) : vr[i] == VR_T ? s->time : vr[i] == VR_U ? s->u
                 : vr[i] == VR_FAULT_AT ? s->fault_at : 0;
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
    for (size_t i = 0; i < n; i++) value[i] = vr[i] == VR_FAULT ? ((Instance *) c)->fault : 0;
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
    (void) c; (void) vr; (void) n; (void) value;
    return fmi2Error;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    (void) c; (void) vr; (void) n; (void) value;
    return fmi2Error;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Instance *s = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_U) s->u = value[i];
        else if (vr[i] == VR_FAULT_AT) s->fault_at = value[i];
    }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[]) {
    for (size_t i = 0; i < n; i++) if (vr[i] == VR_FAULT) ((Instance *) c)->fault = value[i];
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]) {
    (void) c; (void) vr; (void) n; (void) value;
    return fmi2Error;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    (void) c; (void) vr; (void) n; (void) value;
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Instance *s = c;
    (void) noSetPrior;
    if (s->fault == 6 && !isfinite(s->u)) {
        say(s, fmi2Error, "input u is not finite");
        return fmi2Error;
    }
    if (t + h >= s->fault_at - 1e-12) {
        s->broken = 1;
        if (s->fault == 1) for (;;) sleep(1);          /* never returns, whatever signal comes */
        if (s->fault == 5) *(volatile int *) NULL = 1;
        if (s->fault == 7) exit(3);
    }
    s->time = t + h;
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void) c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *value) {
    (void) c; (void) k; (void) value;
    return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *value) {
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = ((Instance *) c)->time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *value) {
    (void) c; (void) k; (void) value;
    return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *value) {
    (void) c;
    if (k != fmi2Terminated) return fmi2Discard;
    *value = fmi2False;
    return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *value) {
    (void) c; (void) k; (void) value;
    return fmi2Discard;
}
/* FMU states: a copy of the instance */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    if (!*state) *state = malloc(sizeof(Instance));
    memcpy(*state, c, sizeof(Instance));
    return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    memcpy(c, state, sizeof(Instance));
    return fmi2OK;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void) c;
    free(*state);
    *state = NULL;
    return fmi2OK;
}

/* not used by a co-simulation master */
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t* size) { return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) { return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size, fmi2FMUstate* FMUstate) { return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) { return fmi2Error; }
fmi2Status fmi2EnterEventMode(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* fmi2eventInfo) { return fmi2Error; }
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint, fmi2Boolean* enterEventMode, fmi2Boolean* terminateSimulation) { return fmi2Error; }
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) { return fmi2Error; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) { return fmi2Error; }
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) { return fmi2Error; }
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) { return fmi2Error; }
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) { return fmi2Error; }
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) { return fmi2Error; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[], const fmi2Real value[]) { return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[], fmi2Real value[]) { return fmi2Error; }
