/* FMI 3.0 co-simulation test FMU (the model: model.h), compiled by tests/c_test_fmus.py. */
#include <stdio.h>
#include "fmi3Functions.h"
#include "model.h"

typedef struct {
    Model m;
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log;
} Instance;

#define M(c) (&((Instance *) (c))->m)

const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String categories[]) {
    (void) c; (void) on; (void) n; (void) categories;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed, const fmi3ValueReference required[],
                                         size_t nRequired, fmi3InstanceEnvironment environment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void) name; (void) token; (void) resources; (void) visible; (void) loggingOn; (void) eventModeUsed;
    (void) earlyReturnAllowed; (void) required; (void) nRequired; (void) intermediateUpdate;
    Instance *s = calloc(1, sizeof *s);
    model_reset(&s->m);
    s->environment = environment;
    s->log = logMessage;
    return s;
}

void fmi3FreeInstance(fmi3Instance c) {
    if (!c) return;
    model_free(M(c));
    free(c);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDefined, fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean stopDefined, fmi3Float64 stop) {
    (void) tolDefined; (void) tol; (void) stopDefined; (void) stop;
    M(c)->time = start;
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { model_initialize(M(c), M(c)->time); return fmi3OK; }
fmi3Status fmi3EnterStepMode(fmi3Instance c) { (void) c; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { (void) c; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { model_free(M(c)); model_reset(M(c)); return fmi3OK; }

/* Float32 and Float64 share the real storage; every integer type the (u)integer one, by value reference */
#define GET(NAME, TYPE, EXPR)                                                                              \
    fmi3Status fmi3Get##NAME(fmi3Instance c, const fmi3ValueReference vr[], size_t n, TYPE values[],      \
                             size_t nValues) {                                                           \
        (void) nValues;                                                                                  \
        for (size_t i = 0; i < n; i++) { unsigned r = vr[i]; values[i] = (TYPE) (EXPR); }               \
        return fmi3OK;                                                                                   \
    }
#define SET(NAME, TYPE, STMT)                                                                              \
    fmi3Status fmi3Set##NAME(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const TYPE values[],\
                             size_t nValues) {                                                           \
        (void) nValues;                                                                                  \
        for (size_t i = 0; i < n; i++) { unsigned r = vr[i]; if (r < N_SLOTS) { STMT; } }               \
        return fmi3OK;                                                                                   \
    }
#define SLOT(ARRAY) (r < N_SLOTS ? M(c)->ARRAY[model_source(r)] : 0)

GET(Float64, fmi3Float64, model_real(M(c), r))
GET(Float32, fmi3Float32, SLOT(real))
GET(Int8, fmi3Int8, SLOT(integer))
GET(Int16, fmi3Int16, SLOT(integer))
GET(Int32, fmi3Int32, r == VR_BOUNCES ? M(c)->bounces : SLOT(integer))
GET(Int64, fmi3Int64, SLOT(integer))
GET(UInt8, fmi3UInt8, SLOT(uinteger))
GET(UInt16, fmi3UInt16, SLOT(uinteger))
GET(UInt32, fmi3UInt32, SLOT(uinteger))
GET(UInt64, fmi3UInt64, SLOT(uinteger))
GET(Boolean, fmi3Boolean, SLOT(boolean))
SET(Float64, fmi3Float64, model_set_real(M(c), r, values[i]))
SET(Float32, fmi3Float32, M(c)->real[r] = values[i])
SET(Int8, fmi3Int8, M(c)->integer[r] = values[i])
SET(Int16, fmi3Int16, M(c)->integer[r] = values[i])
SET(Int32, fmi3Int32, M(c)->integer[r] = values[i])
SET(Int64, fmi3Int64, M(c)->integer[r] = values[i])
SET(UInt8, fmi3UInt8, M(c)->uinteger[r] = values[i])
SET(UInt16, fmi3UInt16, M(c)->uinteger[r] = values[i])
SET(UInt32, fmi3UInt32, M(c)->uinteger[r] = values[i])
SET(UInt64, fmi3UInt64, M(c)->uinteger[r] = values[i])
SET(Boolean, fmi3Boolean, M(c)->boolean[r] = values[i] ? 1 : 0)
SET(String, fmi3String, model_set_string(M(c), r, values[i]))

fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3String values[], size_t nValues) {
    (void) nValues;
    for (size_t i = 0; i < n; i++) {
        const char *v = vr[i] < N_SLOTS ? M(c)->string[model_source(vr[i])] : NULL;
        values[i] = v ? v : "";
    }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    (void) noSetPrior;
    Instance *s = (Instance *) c;
    int result = model_step(&s->m, t, h);
    *eventHandlingNeeded = fmi3False;
    *earlyReturn = fmi3False;
    *terminateSimulation = result == 1;
    *lastSuccessfulTime = s->m.time;
    if (result == 2) {
        if (s->log) s->log(s->environment, fmi3Discard, "logStatusError", "model error: discard_at reached");
        return fmi3Discard;
    }
    return fmi3OK;
}

/* FMU states: a deep copy of the model */
static Model *model_copy(const Model *from) {
    Model *to = malloc(sizeof *to);
    *to = *from;
    for (int i = 0; i < N_SLOTS; i++) {
        to->string[i] = NULL;
        if (from->string[i]) model_set_string(to, (unsigned) i, from->string[i]);
    }
    return to;
}
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    if (*state) { model_free(*state); free(*state); }
    *state = model_copy(M(c));
    return fmi3OK;
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    Model *copy = model_copy(state);
    model_free(M(c));
    *M(c) = *copy;
    free(copy);
    return fmi3OK;
}
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    (void) c;
    if (*state) { model_free(*state); free(*state); }
    *state = NULL;
    return fmi3OK;
}

/* not used by a co-simulation master: every other function of the API */
fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage) { return NULL; }
fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) { return NULL; }
fmi3Status fmi3EnterEventMode(fmi3Instance instance) { return fmi3Error; }
fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues) { return fmi3Error; }
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Clock values[]) { return fmi3Error; }
fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[], size_t nValues) { return fmi3Error; }
fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Clock values[]) { return fmi3Error; }
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference, size_t* nDependencies) { return fmi3Error; }
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndicesOfDependent[], fmi3ValueReference independents[], size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[], size_t nDependencies) { return fmi3Error; }
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t* size) { return fmi3Error; }
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) { return fmi3Error; }
fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size, fmi3FMUState* FMUState) { return fmi3Error; }
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) { return fmi3Error; }
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) { return fmi3Error; }
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) { return fmi3Error; }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) { return fmi3Error; }
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) { return fmi3Error; }
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) { return fmi3Error; }
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 shifts[]) { return fmi3Error; }
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) { return fmi3Error; }
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 intervals[]) { return fmi3Error; }
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) { return fmi3Error; }
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 shifts[]) { return fmi3Error; }
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) { return fmi3Error; }
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { return fmi3Error; }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate, fmi3Boolean* terminateSimulation, fmi3Boolean* nominalsOfContinuousStatesChanged, fmi3Boolean* valuesOfContinuousStatesChanged, fmi3Boolean* nextEventTimeDefined, fmi3Float64* nextEventTime) { return fmi3Error; }
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { return fmi3Error; }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation) { return fmi3Error; }
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) { return fmi3Error; }
fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[], size_t nContinuousStates) { return fmi3Error; }
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[], size_t nContinuousStates) { return fmi3Error; }
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) { return fmi3Error; }
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) { return fmi3Error; }
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) { return fmi3Error; }
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators) { return fmi3Error; }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates) { return fmi3Error; }
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) { return fmi3Error; }
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 activationTime) { return fmi3Error; }
