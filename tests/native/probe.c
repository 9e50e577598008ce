/* probe.c: a tiny block for testing the native FMI layers (the twin of tests/native/probe.py,
 * and of probe_feedthrough.py when compiled with -DPROBE_FEEDTHROUGH).
 *
 * Variables by value reference: 0 k, 1 n_sub (Integer), 2 x_max (parameters), 3 u (input),
 * 4 y, 5 count (Integer) (outputs). One integrator x' = k u in n_sub sub-steps per step.
 */
#include <math.h>
#include <stdio.h>

#include "qfmi_block.h"

enum { K, N_SUB, X_MAX, U, Y, COUNT, N_VARIABLES };

typedef struct { double x; int32_t steps; } probe_state;
typedef struct { double gain; } probe_derived;

static const char *const NAMES[N_VARIABLES] = {"k", "n_sub", "x_max", "u", "y", "count"};
static const unsigned char TYPES[N_VARIABLES] = {QFMI_REAL, QFMI_INTEGER, QFMI_REAL, QFMI_REAL, QFMI_REAL,
                                                 QFMI_INTEGER};
static const unsigned char CAUSALITIES[N_VARIABLES] = {QFMI_PARAMETER, QFMI_PARAMETER, QFMI_PARAMETER, QFMI_INPUT,
                                                       QFMI_OUTPUT, QFMI_OUTPUT};
static const double REAL_START[N_VARIABLES] = {1.0, 0.0, 10.0, 0.0, 0.0, 0.0};
static const int32_t INTEGER_START[N_VARIABLES] = {0, 2, 0, 0, 0, 0};

static int parameter_error(qfmi_block_data *d, const char *message) {
    d->error->kind = QFMI_PARAMETER_ERROR;
    snprintf(d->error->message, QFMI_MESSAGE_SIZE, "%s", message);
    d->error->condition[0] = '\0';
    return 1;
}

static int apply_parameters(qfmi_block_data *d) {
    char message[128];
    probe_derived *derived = d->derived;
    if (d->real[K] < 0) {
        snprintf(message, sizeof message, "k = %.6g must be >= 0", d->real[K]);
        return parameter_error(d, message);
    }
    if (d->integer[N_SUB] < 1) {
        snprintf(message, sizeof message, "n_sub = %d must be >= 1", (int)d->integer[N_SUB]);
        return parameter_error(d, message);
    }
    derived->gain = d->real[K] / d->integer[N_SUB];
    return 0;
}

static int initialize(qfmi_block_data *d) {
    probe_state *s = d->state;
    s->x = 0.0;
    s->steps = 0;
#ifndef PROBE_FEEDTHROUGH
    d->real[Y] = s->x;
    d->integer[COUNT] = 0;
#endif
    return 0;
}

#ifdef PROBE_FEEDTHROUGH
static int compute_outputs(qfmi_block_data *d) {
    probe_state *s = d->state;
    d->real[Y] = s->x + d->real[K] * d->real[U];
    d->integer[COUNT] = s->steps;
    return 0;
}
#endif

static int step(qfmi_block_data *d, double t, double h) {
    probe_state *s = d->state;
    const probe_derived *derived = d->derived;
    (void)t;
    for (int32_t i = 0; i < d->integer[N_SUB]; i++) s->x += derived->gain * d->real[U] * h;
    if (fabs(s->x) > d->real[X_MAX]) {
        d->error->kind = QFMI_MODEL_ERROR;
        snprintf(d->error->message, QFMI_MESSAGE_SIZE, "|x| = %.6g exceeds x_max = %.6g", fabs(s->x),
                 d->real[X_MAX]);
        snprintf(d->error->condition, QFMI_CONDITION_SIZE, "|x| > x_max");
        return 1;
    }
    s->steps += 1;
#ifndef PROBE_FEEDTHROUGH
    d->real[Y] = s->x;
    d->integer[COUNT] = s->steps;
#endif
    return 0;
}

const qfmi_block_class QFMI_BLOCK = {
#ifdef PROBE_FEEDTHROUGH
    "ProbeFeedthrough", 1,
#else
    "Probe", 0,
#endif
    N_VARIABLES, NAMES, TYPES, CAUSALITIES, REAL_START, INTEGER_START,
    sizeof(probe_state), sizeof(probe_derived),
    apply_parameters, initialize,
#ifdef PROBE_FEEDTHROUGH
    compute_outputs,
#else
    NULL,
#endif
    step,
};
