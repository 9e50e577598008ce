/* qfmi_core.c: the FMI-version-independent core of the native FMUs (see qfmi_core.h).
 *
 * Line for line the behaviour of fmus/fmu_block.py (FmuBlock) and the do_step of
 * fmus/fmu_support.py / fmu_support3.py, with the same messages: a change there is a change
 * here (tests/test_native_layer.py runs both on the same calls and compares).
 */
#include "qfmi_core.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define TOUCH_INPUT 1
#define TOUCH_PARAMETER 2
#define LOG_SIZE (QFMI_FAILURE_SIZE + 512)

static const char *const MODE_NAMES[] = {"instantiated", "initialization", "stepping"};

/* ------------------------------------------------------------------ helpers */
static void copy_text(char *target, size_t size, const char *text) {
    size_t n = strlen(text);
    if (n >= size) n = size - 1;
    memcpy(target, text, n);
    target[n] = '\0';
}

/* A double as Python's repr writes it where the two differ (non-finite values). */
static void float_repr(char *buffer, size_t size, double value) {
    if (isnan(value)) snprintf(buffer, size, "nan");
    else if (isinf(value)) snprintf(buffer, size, value > 0 ? "inf" : "-inf");
    else snprintf(buffer, size, "%.17g", value);
}

/* "[1, 2, 3]", as Python prints a list of ints. */
static void vr_list(char *buffer, size_t size, const uint32_t vr[], size_t n) {
    size_t used = 0;
    buffer[0] = '\0';
    used += (size_t)snprintf(buffer, size, "[");
    for (size_t i = 0; i < n && used < size; i++)
        used += (size_t)snprintf(buffer + used, size - used, i ? ", %u" : "%u", (unsigned)vr[i]);
    if (used < size) snprintf(buffer + used, size - used, "]");
}

static int is_output(const qfmi_instance *q, int32_t b) {
    return q->cls->causalities[b] == QFMI_OUTPUT;
}

/* ------------------------------------------------------------------ life cycle */
static void set_fresh(qfmi_instance *q) {
    const qfmi_block_class *c = q->cls;
    for (int32_t i = 0; i < c->n_variables; i++) {
        q->real[i] = c->real_start[i];
        q->integer[i] = c->integer_start[i];
    }
    memset(q->data.state, 0, c->state_size ? c->state_size : 1);
    memset(q->data.derived, 0, c->derived_size ? c->derived_size : 1);
    q->data.time = q->data.start_time = 0.0;
    q->mode = QFMI_INSTANTIATED;
    q->params_dirty = 1;
    q->needs_initialize = 1;
    q->outputs_stale = 0;
    q->started = q->vr_offset == 0;  /* the first-step start check is FMI 3.0's (offset 1) only */
    q->failed = 0;
    q->failure[0] = '\0';
}

qfmi_instance *qfmi_new(const qfmi_block_class *cls, const char *instance_name, const char *real_type,
                        const char *integer_type, const char *do_step_name, uint32_t vr_offset,
                        qfmi_log_sink sink, void *layer) {
    qfmi_instance *q = calloc(1, sizeof *q);
    size_t n = cls->n_variables > 0 ? (size_t)cls->n_variables : 1;
    if (q == NULL) return NULL;
    q->cls = cls;
    q->real_type = real_type;
    q->integer_type = integer_type;
    q->do_step_name = do_step_name;
    q->vr_offset = vr_offset;
    q->sink = sink;
    q->layer = layer;
    q->instance_name = malloc(strlen(instance_name ? instance_name : "") + 1);
    q->real = calloc(n, sizeof(double));
    q->integer = calloc(n, sizeof(int32_t));
    q->saved_real = calloc(n, sizeof(double));
    q->saved_integer = calloc(n, sizeof(int32_t));
    q->data.state = calloc(1, cls->state_size ? cls->state_size : 1);
    q->data.derived = calloc(1, cls->derived_size ? cls->derived_size : 1);
    if (!q->instance_name || !q->real || !q->integer || !q->saved_real || !q->saved_integer || !q->data.state
        || !q->data.derived) {
        qfmi_free(q);
        return NULL;
    }
    strcpy(q->instance_name, instance_name ? instance_name : "");
    q->data.real = q->real;
    q->data.integer = q->integer;
    q->data.error = &q->error;
    set_fresh(q);
    return q;
}

void qfmi_free(qfmi_instance *q) {
    if (q == NULL) return;
    free(q->instance_name);
    free(q->real);
    free(q->integer);
    free(q->saved_real);
    free(q->saved_integer);
    free(q->data.state);
    free(q->data.derived);
    free(q);
}

void qfmi_reset(qfmi_instance *q) { set_fresh(q); }

/* ------------------------------------------------------------------ logging */
void qfmi_set_categories(qfmi_instance *q, int logging_on, size_t n, const char *const categories[]) {
    (void)logging_on;  /* as pythonfmu: it switches debug messages only, and the blocks send none */
    q->n_categories = 0;
    for (size_t i = 0; i < n && q->n_categories < QFMI_MAX_CATEGORIES; i++)
        if (categories[i] != NULL) copy_text(q->categories[q->n_categories++], 64, categories[i]);
}

static const char *default_category(int status) {
    switch (status) {
        case QFMI_WARNING: return "logStatusWarning";
        case QFMI_DISCARD: return "logStatusDiscard";
        case QFMI_ERROR: return "logStatusError";
        case QFMI_FATAL: return "logStatusFatal";
        default: return "logAll";
    }
}

void qfmi_log(qfmi_instance *q, int status, const char *category, const char *format, ...) {
    char message[LOG_SIZE];
    va_list args;
    if (category == NULL) category = default_category(status);
    if (q->n_categories > 0) {
        int listed = 0;
        for (int i = 0; i < q->n_categories && !listed; i++) listed = strcmp(q->categories[i], category) == 0;
        if (!listed) return;
    }
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    if (q->sink != NULL) q->sink(q->layer, status, category, message);
}

/* FmuBlock._fail_call: an invalid call fails the instance (the first failure is kept). */
static void fail_call(qfmi_instance *q, const char *detail) {
    char message[QFMI_FAILURE_SIZE];
    snprintf(message, sizeof message, "%s: invalid call at t = %.9g s: %s", q->instance_name, q->data.time, detail);
    if (!q->failed) {
        q->failed = 1;
        copy_text(q->failure, sizeof q->failure, message);
    }
    qfmi_log(q, QFMI_ERROR, NULL, "%s", message);
}

/* FmuBlock._report: log an error of a hook; a final one fails the instance. */
static void report(qfmi_instance *q, const char *where, int final) {
    char message[QFMI_FAILURE_SIZE];
    const char *detail = q->error.message[0] ? q->error.message
                         : (q->error.kind == QFMI_PARAMETER_ERROR ? "ParameterError" : "ModelError");
    snprintf(message, sizeof message, "%s: %s failed at t = %.9g s: %s", q->instance_name, where, q->data.time,
             detail);
    if (final) {
        char category[QFMI_CONDITION_SIZE + 32];
        q->failed = 1;
        copy_text(q->failure, sizeof q->failure, message);
        snprintf(category, sizeof category, "logModelError:%s", q->error.condition);
        qfmi_log(q, QFMI_ERROR, q->error.condition[0] ? category : NULL, "%s", message);
    } else {
        qfmi_log(q, QFMI_WARNING, NULL, "%s (initialization mode: computed again at exit)", message);
    }
}

static void clear_error(qfmi_instance *q) {
    q->error.kind = QFMI_MODEL_ERROR;
    q->error.message[0] = '\0';
    q->error.condition[0] = '\0';
}

/* ------------------------------------------------------------------ outputs */
static void save_outputs(qfmi_instance *q) {
    for (int32_t b = 0; b < q->cls->n_variables; b++)
        if (is_output(q, b)) {
            q->saved_real[b] = q->real[b];
            q->saved_integer[b] = q->integer[b];
        }
}

static void restore_outputs(qfmi_instance *q) {
    for (int32_t b = 0; b < q->cls->n_variables; b++)
        if (is_output(q, b)) {
            q->real[b] = q->saved_real[b];
            q->integer[b] = q->saved_integer[b];
        }
}

/* FmuBlock._check_outputs: non-zero (and the error filled in) if a Real output is not finite. */
static int check_outputs(qfmi_instance *q) {
    const qfmi_block_class *c = q->cls;
    size_t used = 0;
    int bad = 0;
    for (int32_t b = 0; b < c->n_variables; b++) {
        if (is_output(q, b) && c->types[b] == QFMI_REAL && !isfinite(q->real[b])) {
            char value[32];
            if (!bad) used = (size_t)snprintf(q->error.message, QFMI_MESSAGE_SIZE, "non-finite output(s): ");
            float_repr(value, sizeof value, q->real[b]);
            if (used < QFMI_MESSAGE_SIZE)
                used += (size_t)snprintf(q->error.message + used, QFMI_MESSAGE_SIZE - used, "%s%s = %s",
                                         bad ? ", " : "", c->names[b], value);
            bad = 1;
        }
    }
    if (bad) {
        q->error.kind = QFMI_MODEL_ERROR;
        copy_text(q->error.condition, QFMI_CONDITION_SIZE, "non-finite output");
    }
    return bad;
}

static int call(qfmi_hook hook, qfmi_instance *q) { return hook != NULL ? hook(&q->data) : 0; }

/* FmuBlock._initialize_block */
static void initialize_block(qfmi_instance *q, int final) {
    const char *where = "applying parameters";
    int failed;
    save_outputs(q);
    clear_error(q);
    failed = call(q->cls->apply_parameters, q);
    if (!failed) {
        q->params_dirty = 0;
        where = "initialization";
        failed = call(q->cls->initialize, q);
    }
    if (!failed && q->cls->direct_feedthrough) {
        where = "computing outputs";
        failed = call(q->cls->compute_outputs, q);
    }
    if (!failed) failed = check_outputs(q);
    if (failed) {
        restore_outputs(q);
        report(q, where, final);
    }
    q->needs_initialize = 0;
    q->outputs_stale = 0;
}

/* FmuBlock._compute */
static void compute(qfmi_instance *q, int final) {
    int failed = 0;
    save_outputs(q);
    clear_error(q);
    if (q->params_dirty) {
        failed = call(q->cls->apply_parameters, q);
        if (!failed) q->params_dirty = 0;
    }
    if (!failed) failed = call(q->cls->compute_outputs, q);
    if (!failed) failed = check_outputs(q);
    if (failed) {
        restore_outputs(q);
        report(q, "computing outputs", final);
    }
}

/* FmuBlock._refresh_outputs */
static void refresh_outputs(qfmi_instance *q) {
    if (q->mode == QFMI_INSTANTIATED) return;
    q->outputs_stale = 0;
    if (q->failed) return;
    if (q->mode == QFMI_INITIALIZATION) {
        if (q->needs_initialize) initialize_block(q, 0);
        else if (q->cls->direct_feedthrough) compute(q, 0);
    } else {
        compute(q, 1);
    }
}

/* ------------------------------------------------------------------ mode changes */
void qfmi_setup_experiment(qfmi_instance *q, double start_time) {
    q->data.start_time = q->data.time = start_time;
}

void qfmi_enter_initialization_mode(qfmi_instance *q) {
    q->mode = QFMI_INITIALIZATION;
    q->needs_initialize = 1;
    q->outputs_stale = 1;
}

void qfmi_exit_initialization_mode(qfmi_instance *q) {
    initialize_block(q, 1);
    q->mode = QFMI_STEPPING;
}

static int refuse_step(qfmi_instance *q, double current_time) {
    if (q->failed)
        qfmi_log(q, QFMI_ERROR, NULL, "%s: step at t = %.9g s refused: the instance failed earlier (%s); set an "
                 "FMU state saved before the failure, or reset the instance", q->instance_name, current_time,
                 q->failure);
    else
        qfmi_log(q, QFMI_ERROR, NULL, "%s: step at t = %.9g s refused: %s called in %s mode", q->instance_name,
                 current_time, q->do_step_name, MODE_NAMES[q->mode]);
    return QFMI_DISCARD;
}

int qfmi_do_step(qfmi_instance *q, double current_time, double step_size) {
    int failed = 0;
    if (q->mode != QFMI_STEPPING || q->failed) return refuse_step(q, current_time);
    if (!q->started) {
        /* fmu_support3's first-step start time; the FMI 2.0 layer sets started at exit */
        q->started = 1;
        if (current_time != q->data.start_time) {
            qfmi_log(q, QFMI_WARNING, NULL, "%s: the first step starts at t = %.9g s, not at the start time "
                     "%.9g s of fmi3EnterInitializationMode: initialized again at that time", q->instance_name,
                     current_time, q->data.start_time);
            q->data.start_time = q->data.time = current_time;
            initialize_block(q, 1);
            if (q->failed) return refuse_step(q, current_time);
        }
    }
    q->data.time = current_time;
    save_outputs(q);
    clear_error(q);
    if (q->params_dirty) {
        failed = call(q->cls->apply_parameters, q);
        if (!failed) q->params_dirty = 0;
    }
    if (!failed) failed = q->cls->step != NULL ? q->cls->step(&q->data, current_time, step_size) : 0;
    if (!failed && !q->cls->direct_feedthrough) failed = check_outputs(q);
    if (failed) {
        restore_outputs(q);
        report(q, "step", 1);
        return QFMI_DISCARD;
    }
    q->data.time = current_time + step_size;
    if (q->cls->direct_feedthrough) q->outputs_stale = 1;
    return QFMI_OK;
}

/* ------------------------------------------------------------------ getters and setters */
/* The block's value reference of FMI value reference vr, or -1 for none. */
static int32_t block_vr(const qfmi_instance *q, uint32_t vr) {
    if (vr < q->vr_offset) return -1;
    vr -= q->vr_offset;
    return vr < (uint32_t)q->cls->n_variables ? (int32_t)vr : -1;
}

static int touches_output(qfmi_instance *q, const uint32_t vr[], size_t n) {
    for (size_t i = 0; i < n; i++) {
        int32_t b = block_vr(q, vr[i]);
        if (b >= 0 && is_output(q, b)) return 1;
    }
    return 0;
}

static void invalid_vrs(qfmi_instance *q, const uint32_t bad[], size_t n_bad, const char *what,
                        const char *type_name, const char *tail) {
    char list[QFMI_MESSAGE_SIZE], detail[QFMI_FAILURE_SIZE];
    vr_list(list, sizeof list, bad, n_bad);
    snprintf(detail, sizeof detail, "valueReference(s) %s are not %s %s variables%s of %s", list, what, type_name,
             tail, q->cls->model_identifier);
    fail_call(q, detail);
}

static int get_values(qfmi_instance *q, const uint32_t vr[], size_t n, double reals[], int32_t integers[]) {
    int want = reals != NULL ? QFMI_REAL : QFMI_INTEGER;
    uint32_t *bad = NULL;
    size_t n_bad = 0;
    if (q->outputs_stale && touches_output(q, vr, n)) refresh_outputs(q);
    for (size_t i = 0; i < n; i++) {
        int32_t b = block_vr(q, vr[i]);
        int ok = b >= 0 && q->cls->types[b] == want;
        if (reals != NULL) {
            if (q->vr_offset == 1 && vr[i] == 0) { reals[i] = q->data.time; continue; }  /* FMI 3.0 "time" */
            reals[i] = ok ? q->real[b] : 0.0;
        } else {
            integers[i] = ok ? q->integer[b] : 0;
        }
        if (!ok) {
            if (bad == NULL) bad = malloc(n * sizeof *bad);
            if (bad != NULL) bad[n_bad++] = vr[i];
        }
    }
    if (n_bad > 0)
        invalid_vrs(q, bad, n_bad, "readable", reals != NULL ? q->real_type : q->integer_type, "");
    free(bad);
    return QFMI_OK;
}

int qfmi_get_reals(qfmi_instance *q, const uint32_t vr[], size_t n, double values[]) {
    return get_values(q, vr, n, values, NULL);
}

int qfmi_get_integers(qfmi_instance *q, const uint32_t vr[], size_t n, int32_t values[]) {
    return get_values(q, vr, n, NULL, values);
}

/* FmuBlock._after_set */
static void after_set(qfmi_instance *q, int touched) {
    if (touched & TOUCH_PARAMETER) {
        q->params_dirty = 1;
        if (q->mode == QFMI_INITIALIZATION) q->needs_initialize = 1;
    }
    if (q->mode == QFMI_INITIALIZATION || q->cls->direct_feedthrough) q->outputs_stale = 1;
}

static int set_values(qfmi_instance *q, const uint32_t vr[], size_t n, const double reals[],
                      const int32_t integers[]) {
    int want = reals != NULL ? QFMI_REAL : QFMI_INTEGER;
    int touched = 0;
    uint32_t *bad = NULL;
    size_t n_bad = 0;
    for (size_t i = 0; i < n; i++) {
        int32_t b = block_vr(q, vr[i]);
        int causality = b >= 0 ? q->cls->causalities[b] : -1;
        if (b >= 0 && q->cls->types[b] == want && (causality == QFMI_INPUT || causality == QFMI_PARAMETER)) {
            if (reals != NULL) q->real[b] = reals[i];
            else q->integer[b] = integers[i];
            touched |= causality == QFMI_INPUT ? TOUCH_INPUT : TOUCH_PARAMETER;
        } else {
            if (bad == NULL) bad = malloc(n * sizeof *bad);
            if (bad != NULL) bad[n_bad++] = vr[i];
        }
    }
    if (n_bad > 0)
        invalid_vrs(q, bad, n_bad, "settable", reals != NULL ? q->real_type : q->integer_type,
                    " (inputs or parameters)");
    free(bad);
    if (touched) after_set(q, touched);
    return QFMI_OK;
}

int qfmi_set_reals(qfmi_instance *q, const uint32_t vr[], size_t n, const double values[]) {
    return set_values(q, vr, n, values, NULL);
}

int qfmi_set_integers(qfmi_instance *q, const uint32_t vr[], size_t n, const int32_t values[]) {
    return set_values(q, vr, n, NULL, values);
}

int qfmi_no_such_type(qfmi_instance *q, const uint32_t vr[], size_t n, const char *type_name, int readable) {
    char list[QFMI_MESSAGE_SIZE], detail[QFMI_FAILURE_SIZE];
    vr_list(list, sizeof list, vr, n);
    snprintf(detail, sizeof detail, "valueReference(s) %s are not %s %s variables of %s (it has %s and %s "
             "variables only)", list, readable ? "readable" : "settable", type_name, q->cls->model_identifier,
             q->real_type, q->integer_type);
    fail_call(q, detail);
    return QFMI_OK;
}

/* ------------------------------------------------------------------ FMU state */
static qfmi_saved_state *new_state(const qfmi_block_class *c) {
    qfmi_saved_state *s = calloc(1, sizeof *s);
    size_t n = c->n_variables > 0 ? (size_t)c->n_variables : 1;
    if (s == NULL) return NULL;
    s->cls = c;
    s->real = calloc(n, sizeof(double));
    s->integer = calloc(n, sizeof(int32_t));
    s->state = calloc(1, c->state_size ? c->state_size : 1);
    if (!s->real || !s->integer || !s->state) {
        qfmi_free_state(s);
        return NULL;
    }
    return s;
}

void qfmi_free_state(qfmi_saved_state *s) {
    if (s == NULL) return;
    free(s->real);
    free(s->integer);
    free(s->state);
    free(s);
}

int qfmi_get_state(qfmi_instance *q, qfmi_saved_state **state) {
    const qfmi_block_class *c = q->cls;
    qfmi_saved_state *s = *state;
    if (s == NULL || s->cls != c) {
        qfmi_saved_state *fresh = new_state(c);
        if (fresh == NULL) {
            snprintf(q->error.message, QFMI_MESSAGE_SIZE, "out of memory");
            q->error.condition[0] = '\0';
            report(q, "getting the FMU state", 1);
            return QFMI_ERROR;
        }
        if (s != NULL) qfmi_free_state(s);
        s = *state = fresh;
    }
    memcpy(s->real, q->real, (size_t)c->n_variables * sizeof(double));
    memcpy(s->integer, q->integer, (size_t)c->n_variables * sizeof(int32_t));
    memcpy(s->state, q->data.state, c->state_size);
    s->time = q->data.time;
    s->start_time = q->data.start_time;
    s->mode = q->mode;
    s->needs_initialize = q->needs_initialize;
    s->outputs_stale = q->outputs_stale;
    s->started = q->started;
    s->failed = q->failed;
    memcpy(s->failure, q->failure, sizeof s->failure);
    s->problem[0] = '\0';
    return QFMI_OK;
}

int qfmi_set_state(qfmi_instance *q, const qfmi_saved_state *s) {
    const qfmi_block_class *c = q->cls;
    char detail[QFMI_FAILURE_SIZE];
    int parameters_differ = 0;
    if (s == NULL) {
        fail_call(q, "cannot set FMU state: it is not a state of this FMU (saving it failed?)");
        return QFMI_OK;
    }
    if (s->problem[0]) {
        snprintf(detail, sizeof detail, "cannot set FMU state: %s", s->problem);
        fail_call(q, detail);
        return QFMI_OK;
    }
    if (s->cls != c) {
        snprintf(detail, sizeof detail, "cannot set FMU state: it was saved by model '%s', not '%s'",
                 s->cls->model_identifier, c->model_identifier);
        fail_call(q, detail);
        return QFMI_OK;
    }
    for (int32_t b = 0; b < c->n_variables; b++)
        if (c->causalities[b] == QFMI_PARAMETER
            && (c->types[b] == QFMI_REAL ? memcmp(&q->real[b], &s->real[b], sizeof(double)) != 0
                                         : q->integer[b] != s->integer[b]))
            parameters_differ = 1;
    memcpy(q->real, s->real, (size_t)c->n_variables * sizeof(double));
    memcpy(q->integer, s->integer, (size_t)c->n_variables * sizeof(int32_t));
    memcpy(q->data.state, s->state, c->state_size);
    q->data.time = s->time;
    q->data.start_time = s->start_time;
    q->mode = s->mode;
    q->needs_initialize = s->needs_initialize;
    q->outputs_stale = s->outputs_stale;
    q->started = s->started;
    q->failed = s->failed;
    memcpy(q->failure, s->failure, sizeof q->failure);
    /* the derived constants are not saved: re-derive them if the restored parameters differ */
    if (parameters_differ) q->params_dirty = 1;
    return QFMI_OK;
}

/* The serialized form: magic, model identifier (NUL-terminated), n_variables and state_size
 * (uint32), the Reals, the Integers, the state struct, time and start time, five int32 flags,
 * the failure text (uint32 length, bytes). Native byte order: the bytes are for this platform. */
static const char MAGIC[] = "quadrotor-fmi native FMU state 1\n";
#define N_FLAGS 5

size_t qfmi_serialized_size(const qfmi_instance *q) {
    const qfmi_block_class *c = q->cls;
    return sizeof MAGIC - 1 + strlen(c->model_identifier) + 1 + 2 * sizeof(uint32_t)
           + (size_t)c->n_variables * (sizeof(double) + sizeof(int32_t)) + c->state_size + 2 * sizeof(double)
           + N_FLAGS * sizeof(int32_t) + sizeof(uint32_t) + QFMI_FAILURE_SIZE;
}

static unsigned char *put(unsigned char *p, const void *data, size_t n) {
    memcpy(p, data, n);
    return p + n;
}

int qfmi_serialize(qfmi_instance *q, const qfmi_saved_state *s, unsigned char *bytes, size_t size) {
    const qfmi_block_class *c = q->cls;
    unsigned char *p = bytes;
    uint32_t n_variables = (uint32_t)c->n_variables, state_size = (uint32_t)c->state_size;
    uint32_t failure_size = QFMI_FAILURE_SIZE;
    int32_t flags[N_FLAGS];
    if (s == NULL || s->cls != c || s->problem[0] || size < qfmi_serialized_size(q)) {
        fail_call(q, s == NULL || s->cls != c || s->problem[0]
                     ? "cannot serialize FMU state: it is not a state of this FMU"
                     : "cannot serialize FMU state: the buffer is smaller than fmiSerializedFMUstateSize says");
        return QFMI_ERROR;
    }
    flags[0] = s->mode; flags[1] = s->needs_initialize; flags[2] = s->outputs_stale; flags[3] = s->started;
    flags[4] = s->failed;
    p = put(p, MAGIC, sizeof MAGIC - 1);
    p = put(p, c->model_identifier, strlen(c->model_identifier) + 1);
    p = put(p, &n_variables, sizeof n_variables);
    p = put(p, &state_size, sizeof state_size);
    p = put(p, s->real, (size_t)c->n_variables * sizeof(double));
    p = put(p, s->integer, (size_t)c->n_variables * sizeof(int32_t));
    p = put(p, s->state, c->state_size);
    p = put(p, &s->time, sizeof(double));
    p = put(p, &s->start_time, sizeof(double));
    p = put(p, flags, sizeof flags);
    p = put(p, &failure_size, sizeof failure_size);
    put(p, s->failure, QFMI_FAILURE_SIZE);
    return QFMI_OK;
}

int qfmi_deserialize(qfmi_instance *q, const unsigned char *bytes, size_t size, qfmi_saved_state **state) {
    const qfmi_block_class *c = q->cls;
    qfmi_saved_state *s = new_state(c);
    const unsigned char *p = bytes;
    size_t id_size = strlen(c->model_identifier) + 1;
    uint32_t n_variables, state_size, failure_size;
    int32_t flags[N_FLAGS];
    *state = s;
    if (s == NULL) return QFMI_ERROR;
    if (bytes == NULL || size < sizeof MAGIC - 1 || memcmp(p, MAGIC, sizeof MAGIC - 1) != 0) {
        snprintf(s->problem, sizeof s->problem, "the bytes are not a serialized quadrotor-fmi FMU state");
        return QFMI_OK;
    }
    p += sizeof MAGIC - 1;
    if (memchr(p, '\0', size - (size_t)(p - bytes)) == NULL) {
        snprintf(s->problem, sizeof s->problem, "the serialized FMU state is corrupt (no model name)");
        return QFMI_OK;
    }
    if (strcmp((const char *)p, c->model_identifier) != 0) {
        snprintf(s->problem, sizeof s->problem, "it was saved by model '%.64s', not '%s'", (const char *)p,
                 c->model_identifier);
        return QFMI_OK;
    }
    if (size != qfmi_serialized_size(q)) {
        snprintf(s->problem, sizeof s->problem, "the serialized FMU state is corrupt (%zu bytes, expected %zu)",
                 size, qfmi_serialized_size(q));
        return QFMI_OK;
    }
    p += id_size;
    memcpy(&n_variables, p, sizeof n_variables); p += sizeof n_variables;
    memcpy(&state_size, p, sizeof state_size); p += sizeof state_size;
    if (n_variables != (uint32_t)c->n_variables || state_size != (uint32_t)c->state_size) {
        snprintf(s->problem, sizeof s->problem, "the state's variables are not this FMU's (saved by another "
                 "build?)");
        return QFMI_OK;
    }
    memcpy(s->real, p, (size_t)c->n_variables * sizeof(double)); p += (size_t)c->n_variables * sizeof(double);
    memcpy(s->integer, p, (size_t)c->n_variables * sizeof(int32_t)); p += (size_t)c->n_variables * sizeof(int32_t);
    memcpy(s->state, p, c->state_size); p += c->state_size;
    memcpy(&s->time, p, sizeof(double)); p += sizeof(double);
    memcpy(&s->start_time, p, sizeof(double)); p += sizeof(double);
    memcpy(flags, p, sizeof flags); p += sizeof flags;
    memcpy(&failure_size, p, sizeof failure_size); p += sizeof failure_size;
    if (failure_size != QFMI_FAILURE_SIZE || flags[0] < QFMI_INSTANTIATED || flags[0] > QFMI_STEPPING) {
        snprintf(s->problem, sizeof s->problem, "the serialized FMU state is corrupt (bad flags)");
        return QFMI_OK;
    }
    memcpy(s->failure, p, QFMI_FAILURE_SIZE);
    s->failure[QFMI_FAILURE_SIZE - 1] = '\0';
    s->mode = flags[0]; s->needs_initialize = flags[1]; s->outputs_stale = flags[2]; s->started = flags[3];
    s->failed = flags[4];
    return QFMI_OK;
}
