/* fmi2_layer.c: the FMI 2.0 co-simulation API of a native quadrotor-fmi FMU.
 *
 * Block-independent: compiled with one block's C file (which defines QFMI_BLOCK) and
 * qfmi_core.c, the behaviour of fmus/fmu_support.py + fmus/fmu_block.py in C. As there:
 * getters and setters return fmi2OK, and an invalid call is logged with status error and fails
 * the instance (its next fmi2DoStep is a Discard); a model error in a step is a Discard with the
 * message logged under the category "logModelError:<condition>"; log messages are passed to the
 * host's logger as printf formats with "%" escaped.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "qfmi_core.h"

typedef struct {
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment environment;
    qfmi_instance *core;
} layer;

static void sink(void *self, int status, const char *category, const char *message) {
    layer *l = self;
    char escaped[2 * QFMI_FAILURE_SIZE + 1024];
    size_t j = 0;
    if (l->logger == NULL) return;
    for (size_t i = 0; message[i] != '\0' && j + 2 < sizeof escaped; i++) {
        if (message[i] == '%') escaped[j++] = '%';
        escaped[j++] = message[i];
    }
    escaped[j] = '\0';
    l->logger(l->environment, l->core->instance_name, (fmi2Status)status, category, escaped);
}

#define CORE(c) (((layer *)(c))->core)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    qfmi_set_categories(CORE(c), loggingOn, nCategories, categories);
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    layer *l;
    (void)fmuGUID; (void)fmuResourceLocation; (void)visible; (void)loggingOn;
    if (fmuType != fmi2CoSimulation) {
        if (functions != NULL && functions->logger != NULL)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "%s: fmi2Instantiate: %s is a co-simulation FMU only", instanceName ? instanceName : "",
                              QFMI_BLOCK.model_identifier);
        return NULL;
    }
    l = calloc(1, sizeof *l);
    if (l == NULL) return NULL;
    if (functions != NULL) {
        l->logger = functions->logger;
        l->environment = functions->componentEnvironment;
    }
    l->core = qfmi_new(&QFMI_BLOCK, instanceName, "Real", "Integer", "fmi2DoStep", 0, sink, l);
    if (l->core == NULL) {
        free(l);
        return NULL;
    }
    return l;
}

void fmi2FreeInstance(fmi2Component c) {
    if (c == NULL) return;
    qfmi_free(CORE(c));
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    qfmi_setup_experiment(CORE(c), startTime);
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    qfmi_enter_initialization_mode(CORE(c));
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    qfmi_exit_initialization_mode(CORE(c));
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    qfmi_reset(CORE(c));
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    return (fmi2Status)qfmi_get_reals(CORE(c), vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    return (fmi2Status)qfmi_get_integers(CORE(c), vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    for (size_t i = 0; i < nvr; i++) value[i] = fmi2False;
    return (fmi2Status)qfmi_no_such_type(CORE(c), vr, nvr, "Boolean", 1);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    for (size_t i = 0; i < nvr; i++) value[i] = "";
    return (fmi2Status)qfmi_no_such_type(CORE(c), vr, nvr, "String", 1);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    return (fmi2Status)qfmi_set_reals(CORE(c), vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    return (fmi2Status)qfmi_set_integers(CORE(c), vr, nvr, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)value;
    return (fmi2Status)qfmi_no_such_type(CORE(c), vr, nvr, "Boolean", 0);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)value;
    return (fmi2Status)qfmi_no_such_type(CORE(c), vr, nvr, "String", 0);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    return (fmi2Status)qfmi_get_state(CORE(c), (qfmi_saved_state **)FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    return (fmi2Status)qfmi_set_state(CORE(c), FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)c;
    if (FMUstate != NULL) {
        qfmi_free_state(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)FMUstate;
    *size = qfmi_serialized_size(CORE(c));
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    return (fmi2Status)qfmi_serialize(CORE(c), FMUstate, (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    qfmi_saved_state *state = NULL;
    int status = qfmi_deserialize(CORE(c), (const unsigned char *)serializedState, size, &state);
    if (*FMUstate != NULL) qfmi_free_state(*FMUstate);
    *FMUstate = state;
    return (fmi2Status)status;
}

static fmi2Status unsupported(fmi2Component c, const char *function) {
    qfmi_log(CORE(c), QFMI_ERROR, NULL, "%s: %s is not supported by %s", CORE(c)->instance_name, function,
             QFMI_BLOCK.model_identifier);
    return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)qfmi_do_step(CORE(c), currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    (void)c;
    return fmi2OK;  /* doStep never returns fmi2Pending: nothing to cancel */
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;  /* no asynchronous steps: no status to report */
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (s == fmi2LastSuccessfulTime) {
        *value = CORE(c)->data.time;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)c;
    if (s == fmi2Terminated) {
        *value = fmi2False;  /* a block never asks to end the simulation */
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}
