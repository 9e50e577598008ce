/* A Van der Pol oscillator as a small native FMI 2.0 co-simulation FMU, in the manner of the
 * Reference-FMUs' VanDerPol: the benchmark's "native FMU" and the kernel tests' coupled loop
 * (benchmarks/native.py builds it; the modelDescription is written there).
 *
 *   dx/dt = y,   dy/dt = mu (1 - x^2) y - x + k (u - x)
 *
 * integrated by forward Euler in sub-steps of at most 1 ms inside each doStep, with the input u
 * held. Value references: 0 x, 1 y (outputs), 2 mu, 3 k, 4 x0, 5 y0, 7 warn_above (parameters),
 * 6 u (input). A doStep that ends with |x| > warn_above returns fmi2Warning, with a log message (for
 * the tests of the master's status handling). The FMU state is a copy of the instance's variables.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

typedef struct {
    double x, y, mu, k, x0, y0, u, warn_above, time;
} State;

typedef struct {
    State s;
    fmi2CallbackFunctions cb;
    char name[64];
} Instance;

#define S(c) (&((Instance *) (c))->s)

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
    Instance *c = calloc(1, sizeof *c);
    if (!c) return NULL;
    c->s.mu = 1.0;
    c->s.x0 = 2.0;
    c->s.warn_above = 1e300;
    if (cb) c->cb = *cb;
    snprintf(c->name, sizeof c->name, "%s", name ? name : "");
    return c;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop) {
    (void) tolDefined; (void) tol; (void) stopDefined; (void) stop;
    S(c)->time = start;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void) c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    S(c)->x = S(c)->x0;
    S(c)->y = S(c)->y0;
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { (void) c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { (void) c; return fmi2Error; }

static double *slot(fmi2Component c, fmi2ValueReference vr) {
    State *s = S(c);
    double *slots[] = {&s->x, &s->y, &s->mu, &s->k, &s->x0, &s->y0, &s->u, &s->warn_above};
    return vr < 8 ? slots[vr] : NULL;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    for (size_t i = 0; i < n; i++) {
        double *p = slot(c, vr[i]);
        if (!p) return fmi2Error;
        value[i] = *p;
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    for (size_t i = 0; i < n; i++) {
        double *p = slot(c, vr[i]);
        if (!p) return fmi2Error;
        *p = value[i];
    }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
    (void) c; (void) vr; (void) value;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
    (void) c; (void) vr; (void) value;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    (void) c; (void) vr; (void) value;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[]) {
    (void) c; (void) vr; (void) value;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]) {
    (void) c; (void) vr; (void) value;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    (void) c; (void) vr; (void) value;
    return n ? fmi2Error : fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void) t; (void) noSetPrior;
    State *s = S(c);
    int n = (int) ceil(h / 1e-3 - 1e-9);
    if (n < 1) n = 1;
    double dt = h / n;
    for (int i = 0; i < n; i++) {
        double dx = s->y, dy = s->mu * (1.0 - s->x * s->x) * s->y - s->x + s->k * (s->u - s->x);
        s->x += dt * dx;
        s->y += dt * dy;
    }
    s->time += h;
    if (fabs(s->x) > s->warn_above) {
        Instance *self = (Instance *) c;
        if (self->cb.logger)
            self->cb.logger(self->cb.componentEnvironment, self->name, fmi2Warning, "logStatusWarning",
                            "|x| is above warn_above");
        return fmi2Warning;
    }
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void) c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *value) {
    (void) c; (void) k; (void) value;
    return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *value) {
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = S(c)->time;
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

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    if (!*state) *state = malloc(sizeof(State));
    if (!*state) return fmi2Error;
    memcpy(*state, S(c), sizeof(State));
    return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    memcpy(S(c), state, sizeof(State));
    return fmi2OK;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void) c;
    free(*state);
    *state = NULL;
    return fmi2OK;
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void) c; (void) state;
    *size = sizeof(State);
    return fmi2OK;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    (void) c;
    if (size < sizeof(State)) return fmi2Error;
    memcpy(bytes, state, sizeof(State));
    return fmi2OK;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    (void) c;
    if (size < sizeof(State)) return fmi2Error;
    if (!*state) *state = malloc(sizeof(State));
    if (!*state) return fmi2Error;
    memcpy(*state, bytes, sizeof(State));
    return fmi2OK;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[], size_t nUnknown,
                                        const fmi2ValueReference vKnown[], size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void) c; (void) vUnknown; (void) nUnknown; (void) vKnown; (void) nKnown; (void) dvKnown; (void) dvUnknown;
    return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void) c; (void) vr; (void) n; (void) order; (void) value;
    return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void) c; (void) vr; (void) n; (void) order; (void) value;
    return fmi2Error;
}
