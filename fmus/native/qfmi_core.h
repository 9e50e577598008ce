/* qfmi_core.h: the FMI-version-independent core of the native FMUs' co-simulation layers.
 *
 * The C counterpart of fmus/fmu_block.py (FmuBlock): the variables of one block instance by
 * value reference, the FMI mode, lazy re-derivation after a parameter change, lazy refresh of
 * feedthrough outputs, the output finiteness check, the failure state with its messages, and
 * the FMU state (copy, restore, serialize). fmi2_layer.c and fmi3_layer.c wrap it in the FMI
 * 2.0 and 3.0 C APIs; they differ in type names, logging, value-reference offset (FMI 3.0
 * declares the independent variable "time" first, at value reference 0) and status codes.
 *
 * Status convention inside the core: QFMI_OK, QFMI_WARNING, QFMI_DISCARD, QFMI_ERROR; both
 * layers map them to their own enums (their numeric values coincide with fmi2Status and
 * fmi3Status for these four).
 */
#ifndef QFMI_CORE_H
#define QFMI_CORE_H

#include <stddef.h>
#include <stdint.h>

#include "qfmi_block.h"

enum qfmi_status { QFMI_OK = 0, QFMI_WARNING = 1, QFMI_DISCARD = 2, QFMI_ERROR = 3, QFMI_FATAL = 4 };
enum qfmi_mode { QFMI_INSTANTIATED = 0, QFMI_INITIALIZATION = 1, QFMI_STEPPING = 2 };

/* A log sink of a layer: status as enum qfmi_status, category NULL for the status's default. */
typedef void (*qfmi_log_sink)(void *layer, int status, const char *category, const char *message);

#define QFMI_MAX_CATEGORIES 16
#define QFMI_FAILURE_SIZE (2 * QFMI_MESSAGE_SIZE + 256)

typedef struct {
    /* what the layer sets */
    const char *real_type;       /* "Real" / "Float64" */
    const char *integer_type;    /* "Integer" / "Int32" */
    const char *do_step_name;    /* "fmi2DoStep" / "fmi3DoStep" */
    uint32_t vr_offset;          /* FMI value reference of the block's value reference 0 */
    qfmi_log_sink sink;
    void *layer;                 /* passed to sink */
    /* the instance */
    const qfmi_block_class *cls;
    char *instance_name;
    double *real;
    int32_t *integer;
    double *saved_real;          /* outputs saved at the start of a computation */
    int32_t *saved_integer;
    qfmi_error error;
    qfmi_block_data data;        /* time, start_time, state, derived live here */
    int mode;                    /* enum qfmi_mode */
    int params_dirty;
    int needs_initialize;
    int outputs_stale;
    int started;                 /* FMI 3.0: a step was taken (the start time is known) */
    int failed;
    char failure[QFMI_FAILURE_SIZE];
    /* fmiSetDebugLogging categories: none set = every message is passed on */
    int n_categories;
    char categories[QFMI_MAX_CATEGORIES][64];
} qfmi_instance;

/* A saved FMU state: the instance's values, the block's state struct and the internal flags. */
typedef struct {
    const qfmi_block_class *cls;
    double *real;
    int32_t *integer;
    void *state;
    double time, start_time;
    int mode, needs_initialize, outputs_stale, started, failed;
    char failure[QFMI_FAILURE_SIZE];
    char problem[256];           /* deserialized from bad bytes: why it cannot be set ("" if it can) */
} qfmi_saved_state;

/* Allocates an instance (NULL when out of memory); the caller sets the layer fields first. */
qfmi_instance *qfmi_new(const qfmi_block_class *cls, const char *instance_name, const char *real_type,
                        const char *integer_type, const char *do_step_name, uint32_t vr_offset,
                        qfmi_log_sink sink, void *layer);
void qfmi_free(qfmi_instance *q);
/* Back to the values of a fresh instance (fmiReset). */
void qfmi_reset(qfmi_instance *q);

void qfmi_log(qfmi_instance *q, int status, const char *category, const char *format, ...);
void qfmi_set_categories(qfmi_instance *q, int logging_on, size_t n, const char *const categories[]);

void qfmi_setup_experiment(qfmi_instance *q, double start_time);
void qfmi_enter_initialization_mode(qfmi_instance *q);
void qfmi_exit_initialization_mode(qfmi_instance *q);
/* fmiDoStep: QFMI_OK, or QFMI_DISCARD for a failed or refused step. */
int qfmi_do_step(qfmi_instance *q, double current_time, double step_size);

/* Getters and setters by FMI value reference: always QFMI_OK (errors are logged and fail the
 * instance, as the Python layer does: see fmus/fmu_support.py). */
int qfmi_get_reals(qfmi_instance *q, const uint32_t vr[], size_t n, double values[]);
int qfmi_get_integers(qfmi_instance *q, const uint32_t vr[], size_t n, int32_t values[]);
int qfmi_set_reals(qfmi_instance *q, const uint32_t vr[], size_t n, const double values[]);
int qfmi_set_integers(qfmi_instance *q, const uint32_t vr[], size_t n, const int32_t values[]);
/* A getter or setter of a type the blocks have none of ("Boolean", "String", ...). */
int qfmi_no_such_type(qfmi_instance *q, const uint32_t vr[], size_t n, const char *type_name, int readable);

/* FMU state. get: *state NULL allocates, else overwrites. QFMI_OK or QFMI_ERROR. */
int qfmi_get_state(qfmi_instance *q, qfmi_saved_state **state);
int qfmi_set_state(qfmi_instance *q, const qfmi_saved_state *state);
void qfmi_free_state(qfmi_saved_state *state);
size_t qfmi_serialized_size(const qfmi_instance *q);
int qfmi_serialize(qfmi_instance *q, const qfmi_saved_state *state, unsigned char *bytes, size_t size);
/* Deserializes into a new state. Bad bytes give a state that says what is wrong with them
 * (as the Python layer does): setting it logs that, and fails the instance. QFMI_ERROR only
 * when out of memory. */
int qfmi_deserialize(qfmi_instance *q, const unsigned char *bytes, size_t size, qfmi_saved_state **state);

#endif
