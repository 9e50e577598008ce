/* The compiled fixed-step stepping kernel of the orchestrator's master (issue 20).
 *
 * It runs whole stretches of master steps without returning to Python: at each communication
 * point t_k = t0 + k h it propagates the feedthrough instances (when the schedule asks), reads
 * the outputs that are only recorded and records a row at the recording instants, then
 * advances every instance to t_k+1 with the run's algorithm (Gauss-Seidel, Jacobi, or the
 * predictor-corrector with the extrapolated or Gauss-Seidel predictor and its corrector sweeps
 * from saved FMU states). It calls the FMUs' own FMI functions through the addresses the
 * Python side passes (those fmpy loaded), on the Python side's own buffers: the system-wide
 * output buffer y, each instance's input buffer, the recorder's arrays and the
 * predictor-corrector's y0 / yp / mean / y_previous and error arrays. So both loops compute the
 * same floating-point operations in the same order, and the results are equal bit for bit.
 *
 * The kernel is resumable: qk_run holds where it stands (master step, phase, position in the
 * phase's list, the call within one instance's sequence). It returns to Python
 *   QK_HOOK        at a communication point where Python has work (every hook_every steps,
 *                  and at the last one): progress, signals, real-time pacing, live view;
 *   QK_STATUS      after any FMI call that returned a status other than OK (and after a doStep
 *                  that set terminateSimulation): Python checks it exactly as its own loop does
 *                  (a warning is logged and the kernel resumes after the call; anything else
 *                  ends the run with today's message);
 *   QK_FULL        when the recorder's arrays are full (Python makes room, then resumes);
 *   QK_NONFINITE   when check_finite is set and a slot of y is NaN or infinite at a
 *                  communication point, after the propagation and the reading of the recorded
 *                  outputs, before the row is recorded (Python names the output and the time);
 *   QK_READ        at a recording instant, before the row is recorded, when python_reads is set
 *                  (Python reads the recorded outputs of the other FMI types into y).
 * The floating-point code is compiled with -ffp-contract=off (no fused multiply-add), as
 * numpy computes it.
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#define QK_VERSION 1

enum { QK_HOOK = 1, QK_STATUS = 2, QK_FULL = 3, QK_NONFINITE = 4, QK_READ = 5 };
enum { ALG_GAUSS_SEIDEL = 0, ALG_JACOBI = 1, ALG_PREDICTOR_CORRECTOR = 2 };
/* the FMI calls a QK_STATUS names (the Python side maps them to the FMI function names) */
enum { CALL_SET = 0, CALL_DO_STEP = 1, CALL_GET = 2, CALL_GET_RECORDED = 3, CALL_GET_STATE = 4,
       CALL_SET_STATE = 5 };
/* the roles of a predictor-corrector sweep entry (orchestrator's PredictorCorrector plans) */
enum { ROLE_PLAIN = 0, ROLE_HELD = 1, ROLE_RESTORED = 2, ROLE_REFRESH = 3 };
/* phases of one master step */
enum { PH_PROPAGATE = 0, PH_READ = 1, PH_CHECK = 2, PH_RECORD = 3, PH_HOOK = 4, PH_GS = 5, PH_JAC_SET = 6,
       PH_JAC_STEP = 7, PH_JAC_READ = 8, PH_PC_BEGIN = 9, PH_PC_SAVE = 10, PH_PC_PREDICT = 11,
       PH_PC_MIDDLE = 12, PH_PC_CORRECT_BEGIN = 13, PH_PC_CORRECT = 14, PH_PC_ESTIMATE = 15, PH_END = 16 };

typedef int (*fmi2_values_t)(void *, const uint32_t *, size_t, double *);
typedef int (*fmi3_values_t)(void *, const uint32_t *, size_t, double *, size_t);
typedef int (*fmi2_do_step_t)(void *, double, double, int);
typedef int (*fmi3_do_step_t)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*state_get_t)(void *, void **);
typedef int (*state_set_t)(void *, void *);

/* One instance, as the Python side's op (orchestrator's Coupling ops) */
typedef struct {
    int32_t fmi;                    /* 2 or 3 */
    int32_t multiplier;             /* stepped every multiplier master steps */
    void *component;
    void *set_real, *get_real, *do_step;     /* fmi2SetReal / fmi2GetReal / fmi2DoStep or the fmi3 ones */
    void *get_state, *set_state, *free_state;
    int64_t n_in;
    const uint32_t *in_vr;
    double *in_values;
    const int64_t *in_src;          /* per input, its source's slot in y */
    int64_t n_out;                  /* the outputs read after a step (the connected ones) */
    const uint32_t *out_vr;
    double *out_values;             /* a view into y */
    int64_t n_recorded;             /* the outputs only recorded, read before a record */
    const uint32_t *rec_vr;
    double *rec_values;
    bool *event_needed, *terminate, *early_return;    /* fmi3DoStep's flags (terminate also for FMI 2.0) */
    double *last_successful_time;
    void **fmu_state;               /* the instance's saved FMU state */
} qk_op;

/* One entry of a predictor-corrector sweep */
typedef struct {
    int64_t op;
    int32_t role;
    int32_t feedthrough;
    int64_t seg_start, seg_stop;    /* its connected outputs in y whose mean later entries hold; start < 0: none */
} qk_entry;

typedef struct {
    int32_t version;
    int32_t algorithm;
    int32_t propagate_each;
    int32_t check_finite;
    int32_t python_reads;
    double t0, h;
    int64_t n_steps, record_every, hook_every;
    double *y;
    int64_t n_y;
    qk_op *ops;
    const int64_t *propagation; int64_t n_propagation;
    const int64_t *step; int64_t n_step;                  /* Gauss-Seidel order; Jacobi: every op */
    const int64_t *set_before; int64_t n_set_before;      /* Jacobi */
    const int64_t *read_after; int64_t n_read_after;      /* Jacobi */
    const int64_t *readers; int64_t n_readers;            /* ops with outputs only recorded */
    /* the recorder */
    double *rec_time, *rec_data;
    const int64_t *rec_index; int64_t n_columns;
    int64_t rec_capacity, rec_n;
    /* the predictor-corrector */
    int32_t extrapolated, iterations;
    const qk_entry *predictor; int64_t n_predictor;
    const qk_entry *corrector; int64_t n_corrector;
    const int64_t *corrected; int64_t n_corrected;        /* ops whose FMU state is saved */
    double *y0, *yp, *mean, *y_previous;
    double h_previous;                                    /* 0: none yet */
    const int64_t *connected; int64_t n_connected;        /* slots of the error estimate */
    const int64_t *starts; int64_t n_groups;              /* per instance, its first entry in connected */
    double *errors, *error_max, *error_sq;
    double last_error;
    int64_t error_steps;
    /* where the run stands */
    int64_t k;
    int32_t phase, sub;
    int64_t i, iteration;
    /* what stopped it (QK_STATUS, QK_NONFINITE) */
    int64_t stop_op;
    int32_t stop_call, stop_status;
    int64_t stop_slot;
} qk_run;

int qk_version(void) { return QK_VERSION; }
int64_t qk_sizeof_run(void) { return (int64_t) sizeof(qk_run); }
int64_t qk_sizeof_op(void) { return (int64_t) sizeof(qk_op); }
int64_t qk_sizeof_entry(void) { return (int64_t) sizeof(qk_entry); }

static int stop(qk_run *r, int64_t op, int call, int status) {
    r->stop_op = op;
    r->stop_call = call;
    r->stop_status = status;
    return QK_STATUS;
}

static int set_inputs(const qk_op *o, const double *from) {
    for (int64_t j = 0; j < o->n_in; j++) o->in_values[j] = from[o->in_src[j]];
    if (o->fmi == 3)
        return ((fmi3_values_t) o->set_real)(o->component, o->in_vr, (size_t) o->n_in, o->in_values,
                                             (size_t) o->n_in);
    return ((fmi2_values_t) o->set_real)(o->component, o->in_vr, (size_t) o->n_in, o->in_values);
}

static int get_values(const qk_op *o, const uint32_t *vr, int64_t n, double *values) {
    if (o->fmi == 3)
        return ((fmi3_values_t) o->get_real)(o->component, vr, (size_t) n, values, (size_t) n);
    return ((fmi2_values_t) o->get_real)(o->component, vr, (size_t) n, values);
}

static int do_step(const qk_op *o, double t, double h) {
    if (o->fmi == 3)
        return ((fmi3_do_step_t) o->do_step)(o->component, t, h, true, o->event_needed, o->terminate,
                                             o->early_return, o->last_successful_time);
    return ((fmi2_do_step_t) o->do_step)(o->component, t, h, 1);
}

/* The start time and length of op's step from t_k, or false if it does not step at k (multi-rate) */
static bool step_span(const qk_run *r, const qk_op *o, double t, double *ts, double *hs) {
    int64_t m = o->multiplier;
    if (m != 1) {
        if ((r->k + 1) % m) return false;
        *ts = r->t0 + (double) (r->k + 1 - m) * r->h;
        *hs = (double) m * r->h;
    } else {
        *ts = t;
        *hs = r->h;
    }
    return true;
}

/* One op of a Gauss-Seidel sweep: set inputs from y, doStep, read the connected outputs.
 * r->sub: where the op's sequence stands (0 set, 1 doStep, 2 get, 3 done). */
static int gauss_seidel_op(qk_run *r, int64_t index, double t) {
    const qk_op *o = &r->ops[index];
    double ts, hs;
    int status;
    if (!step_span(r, o, t, &ts, &hs)) {
        r->sub = 3;
        return 0;
    }
    switch (r->sub) {
    case 0:
        r->sub = 1;
        if (o->n_in && (status = set_inputs(o, r->y))) return stop(r, index, CALL_SET, status);
        /* fall through */
    case 1:
        r->sub = 2;
        status = do_step(o, ts, hs);
        if (status || *o->terminate) return stop(r, index, CALL_DO_STEP, status);
        /* fall through */
    case 2:
        r->sub = 3;
        if (o->n_out && (status = get_values(o, o->out_vr, o->n_out, o->out_values)))
            return stop(r, index, CALL_GET, status);
    }
    return 0;
}

/* One entry of a predictor-corrector sweep (PredictorCorrector._sweep).
 * r->sub: 0 set the saved state, 1 set inputs, 2 doStep, 3 set end inputs, 4 get, 5 means, 6 done. */
static int sweep_entry(qk_run *r, const qk_entry *e, double t) {
    const qk_op *o = &r->ops[e->op];
    double ts, hs;
    int status;
    int role = e->role;
    if (!step_span(r, o, t, &ts, &hs)) {
        r->sub = 6;
        return 0;
    }
    switch (r->sub) {
    case 0:
        r->sub = 1;
        if (role == ROLE_RESTORED && (status = ((state_set_t) o->set_state)(o->component, *o->fmu_state)))
            return stop(r, e->op, CALL_SET_STATE, status);
        /* fall through */
    case 1:
        r->sub = 2;
        if (role == ROLE_PLAIN) {
            if (o->n_in && (status = set_inputs(o, r->y))) return stop(r, e->op, CALL_SET, status);
        } else if (role != ROLE_REFRESH) {
            if ((status = set_inputs(o, r->mean))) return stop(r, e->op, CALL_SET, status);
        }
        /* fall through */
    case 2:
        r->sub = 3;
        if (role != ROLE_REFRESH) {
            status = do_step(o, ts, hs);
            if (status || *o->terminate) return stop(r, e->op, CALL_DO_STEP, status);
        }
        /* fall through */
    case 3:
        r->sub = 4;
        if (role == ROLE_REFRESH || (e->feedthrough && role != ROLE_PLAIN)) {
            /* a feedthrough instance's outputs at t_k+1 follow its inputs at t_k+1 */
            if ((status = set_inputs(o, r->y))) return stop(r, e->op, CALL_SET, status);
        }
        /* fall through */
    case 4:
        r->sub = 5;
        if (o->n_out && (status = get_values(o, o->out_vr, o->n_out, o->out_values)))
            return stop(r, e->op, CALL_GET, status);
        /* fall through */
    case 5:
        r->sub = 6;
        if (o->n_out) {
            if (e->seg_start >= 0) {
                /* later entries hold the mean with these end values */
                for (int64_t j = e->seg_start; j < e->seg_stop; j++) {
                    r->mean[j] = r->y0[j] + r->y[j];
                    r->mean[j] *= 0.5;
                }
            }
        }
    }
    return 0;
}

/* numpy's maximum: NaN if either is NaN */
static double np_maximum(double a, double b) {
    if (a != a) return a;
    if (b != b) return b;
    return a >= b ? a : b;
}

/* The error estimate of the step just taken (PredictorCorrector._estimate) */
static void estimate(qk_run *r) {
    if (!r->n_connected) {
        r->last_error = 0.0;
        return;
    }
    double overall = 0.0;
    for (int64_t g = 0; g < r->n_groups; g++) {
        int64_t first = r->starts[g], last = g + 1 < r->n_groups ? r->starts[g + 1] : r->n_connected;
        double e = 0.0;
        for (int64_t j = first; j < last; j++) {
            double yc = r->y[r->connected[j]], yq = r->yp[r->connected[j]];
            double q = fabs(yc - yq) / (fabs(yc) + 1.0);
            e = j == first ? q : np_maximum(e, q);
        }
        r->errors[g] = e;
        overall = g == 0 ? e : np_maximum(overall, e);
        r->error_max[g] = np_maximum(r->error_max[g], e);
        r->error_sq[g] += e * e;
    }
    r->last_error = overall;
    r->error_steps += 1;
}

static int propagate_op(qk_run *r, int64_t index) {
    const qk_op *o = &r->ops[index];
    int status;
    if (o->multiplier != 1 && r->k % o->multiplier) {
        r->sub = 2;
        return 0;
    }
    switch (r->sub) {
    case 0:
        r->sub = 1;
        if (o->n_in && (status = set_inputs(o, r->y))) return stop(r, index, CALL_SET, status);
        /* fall through */
    case 1:
        r->sub = 2;
        if (o->n_out && (status = get_values(o, o->out_vr, o->n_out, o->out_values)))
            return stop(r, index, CALL_GET, status);
    }
    return 0;
}

/* the loops over a list: r->i the position, r->sub the call within the entry */
#define EACH(list, n, body, done)                                  \
    for (; r->i < (n); r->i++, r->sub = 0) {                       \
        int code_ = (body);                                        \
        if (code_) return code_;                                   \
        (void) (list);                                             \
    }                                                              \
    r->i = 0;                                                      \
    r->sub = 0;                                                    \
    r->phase = (done);

/* a recording instant: every `record_every` steps, and the last point */
static bool recording(const qk_run *r) { return r->k % r->record_every == 0 || r->k == r->n_steps; }

static int next_step_phase(const qk_run *r) {
    return r->algorithm == ALG_JACOBI ? PH_JAC_SET : r->algorithm == ALG_PREDICTOR_CORRECTOR ? PH_PC_BEGIN : PH_GS;
}

/* Run until Python has work (the QK_* codes). */
int qk_run_steps(qk_run *r) {
    int status;
    for (;;) {
        double t = r->t0 + (double) r->k * r->h;
        switch (r->phase) {
        case PH_PROPAGATE:
            if (r->k == 0 || r->propagate_each) {
                EACH(r->propagation, r->n_propagation, propagate_op(r, r->propagation[r->i]), PH_READ);
            } else {
                r->phase = PH_READ;
            }
            break;
        case PH_READ:
            r->phase = PH_CHECK;
            if (recording(r)) {
                for (; r->i < r->n_readers; r->i++, r->sub = 0) {
                    const qk_op *o = &r->ops[r->readers[r->i]];
                    if (r->sub == 0) {
                        r->sub = 1;
                        if ((status = get_values(o, o->rec_vr, o->n_recorded, o->rec_values))) {
                            r->phase = PH_READ;
                            return stop(r, r->readers[r->i], CALL_GET_RECORDED, status);
                        }
                    }
                }
                r->i = 0;
                r->sub = 0;
                if (r->python_reads) return QK_READ;
            }
            break;
        case PH_CHECK:
            r->phase = recording(r) ? PH_RECORD : PH_HOOK;
            if (r->check_finite) {
                for (int64_t j = 0; j < r->n_y; j++) {
                    if (!isfinite(r->y[j])) {
                        r->stop_slot = j;
                        return QK_NONFINITE;
                    }
                }
            }
            break;
        case PH_RECORD:
            if (r->rec_n >= r->rec_capacity) return QK_FULL;
            r->rec_time[r->rec_n] = t;
            for (int64_t j = 0; j < r->n_columns; j++)
                r->rec_data[r->rec_n * r->n_columns + j] = r->y[r->rec_index[j]];
            r->rec_n += 1;
            r->phase = PH_HOOK;
            break;
        case PH_HOOK:
            r->phase = next_step_phase(r);
            if (r->k == r->n_steps || r->k % r->hook_every == 0) return QK_HOOK;
            break;
        case PH_GS:
            EACH(r->step, r->n_step, gauss_seidel_op(r, r->step[r->i], t), PH_END);
            break;
        case PH_JAC_SET:
            for (; r->i < r->n_set_before; r->i++, r->sub = 0) {
                const qk_op *o = &r->ops[r->set_before[r->i]];
                if (r->sub == 0 && (o->multiplier == 1 || (r->k + 1) % o->multiplier == 0)) {
                    r->sub = 1;
                    if ((status = set_inputs(o, r->y))) return stop(r, r->set_before[r->i], CALL_SET, status);
                }
            }
            r->i = 0;
            r->sub = 0;
            r->phase = PH_JAC_STEP;
            break;
        case PH_JAC_STEP:
            for (; r->i < r->n_step; r->i++, r->sub = 0) {
                const qk_op *o = &r->ops[r->step[r->i]];
                double ts, hs;
                if (r->sub == 0 && step_span(r, o, t, &ts, &hs)) {
                    r->sub = 1;
                    status = do_step(o, ts, hs);
                    if (status || *o->terminate) return stop(r, r->step[r->i], CALL_DO_STEP, status);
                }
            }
            r->i = 0;
            r->sub = 0;
            r->phase = PH_JAC_READ;
            break;
        case PH_JAC_READ:
            for (; r->i < r->n_read_after; r->i++, r->sub = 0) {
                int64_t index = r->read_after[r->i];
                const qk_op *o = &r->ops[index];
                if (!(o->multiplier == 1 || (r->k + 1) % o->multiplier == 0)) continue;
                if (r->sub == 0) {
                    r->sub = 1;
                    if ((status = get_values(o, o->out_vr, o->n_out, o->out_values)))
                        return stop(r, index, CALL_GET, status);
                }
            }
            r->i = 0;
            r->sub = 0;
            r->phase = PH_END;
            break;
        case PH_PC_BEGIN:
            memcpy(r->y0, r->y, (size_t) r->n_y * sizeof(double));
            if (r->extrapolated) {
                if (r->h_previous != 0.0) {
                    /* mean over [t_k, t_k + h] of the line through (t_k-1, y_k-1) and (t_k, y_k) */
                    double scale = 0.5 * r->h / r->h_previous;
                    for (int64_t j = 0; j < r->n_y; j++) {
                        r->mean[j] = r->y0[j] - r->y_previous[j];
                        r->mean[j] *= scale;
                        r->mean[j] += r->y0[j];
                    }
                } else {
                    memcpy(r->mean, r->y0, (size_t) r->n_y * sizeof(double));
                }
            }
            r->phase = PH_PC_SAVE;
            break;
        case PH_PC_SAVE:
            for (; r->i < r->n_corrected; r->i++, r->sub = 0) {
                int64_t index = r->corrected[r->i];
                const qk_op *o = &r->ops[index];
                if (r->sub == 0) {
                    r->sub = 1;
                    /* the state saved before is freed first: pythonfmu allocates a new one at every get */
                    if (*o->fmu_state) ((state_get_t) o->free_state)(o->component, o->fmu_state);
                    if ((status = ((state_get_t) o->get_state)(o->component, o->fmu_state)))
                        return stop(r, index, CALL_GET_STATE, status);
                }
            }
            r->i = 0;
            r->sub = 0;
            r->phase = PH_PC_PREDICT;
            break;
        case PH_PC_PREDICT:
            if (r->extrapolated) {
                EACH(r->predictor, r->n_predictor, sweep_entry(r, &r->predictor[r->i], t), PH_PC_MIDDLE);
            } else {
                EACH(r->step, r->n_step, gauss_seidel_op(r, r->step[r->i], t), PH_PC_MIDDLE);
            }
            break;
        case PH_PC_MIDDLE:
            if (!r->iterations) {
                r->last_error = 0.0;
                memcpy(r->y_previous, r->y0, (size_t) r->n_y * sizeof(double));
                r->h_previous = r->h;
                r->phase = PH_END;
            } else {
                memcpy(r->yp, r->y, (size_t) r->n_y * sizeof(double));
                r->iteration = 0;
                r->phase = PH_PC_CORRECT_BEGIN;
            }
            break;
        case PH_PC_CORRECT_BEGIN:
            for (int64_t j = 0; j < r->n_y; j++) {
                r->mean[j] = r->y0[j] + r->y[j];
                r->mean[j] *= 0.5;
            }
            r->phase = PH_PC_CORRECT;
            break;
        case PH_PC_CORRECT:
            EACH(r->corrector, r->n_corrector, sweep_entry(r, &r->corrector[r->i], t), PH_PC_CORRECT_BEGIN);
            r->iteration += 1;
            if (r->iteration >= r->iterations) r->phase = PH_PC_ESTIMATE;
            break;
        case PH_PC_ESTIMATE:
            estimate(r);
            memcpy(r->y_previous, r->y0, (size_t) r->n_y * sizeof(double));
            r->h_previous = r->h;
            r->phase = PH_END;
            break;
        case PH_END:
            r->k += 1;
            r->phase = PH_PROPAGATE;
            break;
        default:
            return -1;
        }
    }
}
