/* qfmi_block.h: the interface between one block's C code and the generic FMI layers.
 *
 * A native FMU of quadrotor-fmi is one block's C file (generated from the block's Python
 * declaration in fmus/<block>.py and from fmus/quadmodel, never written by hand) compiled
 * together with the hand-written, block-independent FMI 2.0 or FMI 3.0 co-simulation layer
 * (fmi2_layer.c / fmi3_layer.c) and the noise generator (qfmi_random.c).
 *
 * The layer owns the FMI state machine and everything FmuBlock (fmus/fmu_block.py) does for
 * the pythonfmu FMUs: the variables by value reference, lazy re-derivation after a parameter
 * change (params_dirty), lazy refresh of feedthrough outputs (outputs_stale), the output
 * finiteness check, restoring the outputs of a failed step, the failure state, the messages
 * "<instance>: <where> failed at t = <time> s: <detail>" with the condition as the log
 * category "logModelError:<condition>", and the FMU state (get/set/serialize).
 *
 * The block owns its mathematics: it fills in QFMI_BLOCK, and its hooks read and write the
 * variables through qfmi_block_data. A hook returns 0 on success; on failure it fills
 * data->error (the detail text exactly as the Python block's exception message, and the
 * condition as quadmodel.ModelError.condition) and returns non-zero.
 */
#ifndef QFMI_BLOCK_H
#define QFMI_BLOCK_H

#include <stddef.h>
#include <stdint.h>

enum qfmi_type { QFMI_REAL = 0, QFMI_INTEGER = 1 };
enum qfmi_causality { QFMI_PARAMETER = 0, QFMI_INPUT = 1, QFMI_OUTPUT = 2, QFMI_LOCAL = 3 };
/* what a failing hook raised in Python: a ModelError/ArithmeticError, or a ParameterError */
enum qfmi_error_kind { QFMI_MODEL_ERROR = 0, QFMI_PARAMETER_ERROR = 1 };

#define QFMI_MESSAGE_SIZE 1024
#define QFMI_CONDITION_SIZE 64

typedef struct {
    int kind;                                /* enum qfmi_error_kind */
    char message[QFMI_MESSAGE_SIZE];         /* the detail (Python: error.message or str(error)) */
    char condition[QFMI_CONDITION_SIZE];     /* "" when the error names no condition */
} qfmi_error;

typedef struct {
    double *real;            /* every Real variable, indexed by value reference (non-Reals unused) */
    int32_t *integer;        /* every Integer variable, indexed by value reference */
    double time;             /* FmuBlock.time: current communication point [s] */
    double start_time;       /* FmuBlock.start_time [s] */
    void *state;             /* block's internal state (its STATE_ATTRIBUTES), state_size bytes,
                                saved and restored with the FMU state; must be plain data */
    void *derived;           /* constants derived by apply_parameters, derived_size bytes; not
                                saved: the layer calls apply_parameters again when needed */
    qfmi_error *error;       /* filled in by a failing hook */
} qfmi_block_data;

typedef int (*qfmi_hook)(qfmi_block_data *data);
typedef int (*qfmi_step_hook)(qfmi_block_data *data, double t, double h);

typedef struct {
    const char *model_identifier;          /* e.g. "Controller" */
    int direct_feedthrough;                /* FmuBlock.DIRECT_FEEDTHROUGH */
    int32_t n_variables;                   /* value references are 0 .. n_variables - 1 */
    const char *const *names;              /* by value reference */
    const unsigned char *types;            /* enum qfmi_type, by value reference */
    const unsigned char *causalities;      /* enum qfmi_causality, by value reference */
    const double *real_start;              /* start values by value reference (0 for Integers) */
    const int32_t *integer_start;          /* start values by value reference (0 for Reals) */
    size_t state_size;
    size_t derived_size;
    qfmi_hook apply_parameters;            /* FmuBlock hooks; NULL where the block has none */
    qfmi_hook initialize;
    qfmi_hook compute_outputs;
    qfmi_step_hook step;
} qfmi_block_class;

/* Defined by each block's C file. */
extern const qfmi_block_class QFMI_BLOCK;

#endif
