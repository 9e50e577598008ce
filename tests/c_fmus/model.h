/* The behaviour shared by the FMI 2.0 and FMI 3.0 test FMUs (fmi2_test.c, fmi3_test.c).
 *
 * One model, three faces (each FMU's modelDescription.xml exposes one, tests/c_test_fmus.py):
 *   Terminator   output t (the time); asks to end the simulation at terminate_at, and returns
 *                Discard without asking (a model error) at discard_at;
 *   Passthrough  every *_out equals its *_in (direct feedthrough), one pair per scalar type;
 *   Bouncer      a ball dropped from h0 bouncing with restitution e: doStep integrates the
 *                parabolas exactly and handles every impact inside the step (solved in closed
 *                form), outputs h, v and the Integer bounces.
 */
#ifndef TEST_MODEL_H
#define TEST_MODEL_H

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define GRAVITY 9.81

enum {
    VR_TERMINATE_AT = 0, VR_DISCARD_AT = 1, VR_T = 2,
    VR_H = 60, VR_V = 61, VR_BOUNCES = 62, VR_H0 = 63, VR_E = 64,
    N_SLOTS = 100            /* value references 10 .. 59: pass-through pairs (in = even, out = in + 1) */
};

typedef struct {
    double time, terminate_at, discard_at;
    double h, v, h0, e;
    int bounces, terminated, initialized;
    double real[N_SLOTS];          /* pass-through storage by value reference, one array per C type */
    long long integer[N_SLOTS];
    unsigned long long uinteger[N_SLOTS];
    int boolean[N_SLOTS];
    char *string[N_SLOTS];
} Model;

static void model_reset(Model *m) {
    memset(m, 0, sizeof *m);
    m->terminate_at = 1e300;
    m->discard_at = 1e300;
    m->h0 = 1.0;
    m->e = 0.7;
    m->integer[50] = 1;           /* Enumeration_in: start="1" in modelDescription.xml (c_test_fmus.py) */
}

static void model_free(Model *m) {
    for (int i = 0; i < N_SLOTS; i++) free(m->string[i]);
}

static void model_set_string(Model *m, unsigned vr, const char *value) {
    if (vr >= N_SLOTS) return;
    free(m->string[vr]);
    m->string[vr] = NULL;
    if (value) {
        m->string[vr] = malloc(strlen(value) + 1);
        strcpy(m->string[vr], value);
    }
}

/* an output of the pass-through pairs reads its input */
static unsigned model_source(unsigned vr) {
    return (vr >= 10 && vr < 60 && vr % 2 == 1) ? vr - 1 : vr;
}

/* the ball over [0, dt]: parabolas, each impact found in closed form */
static void ball_advance(Model *m, double dt) {
    while (dt > 0) {
        if (m->h <= 0 && m->v <= 0) { m->h = 0; m->v = 0; return; }      /* at rest */
        double impact = (m->v + sqrt(m->v * m->v + 2 * GRAVITY * m->h)) / GRAVITY;
        if (impact > dt) {
            m->h += m->v * dt - 0.5 * GRAVITY * dt * dt;
            m->v -= GRAVITY * dt;
            return;
        }
        m->v = -m->e * (m->v - GRAVITY * impact);
        m->h = 0;
        m->bounces++;
        dt -= impact;
        if (m->v < 1e-9) { m->v = 0; return; }
    }
}

/* doStep: 0 done, 1 terminated at terminate_at (the state stands there), 2 discard (model error) */
static int model_step(Model *m, double t, double dt) {
    (void) t;
    double end = m->time + dt;
    if (m->discard_at <= end + 1e-12) return 2;
    if (m->terminate_at <= end + 1e-12) {
        ball_advance(m, m->terminate_at - m->time);
        m->time = m->terminate_at;
        m->terminated = 1;
        return 1;
    }
    ball_advance(m, dt);
    m->time = end;
    return 0;
}

static void model_initialize(Model *m, double start) {
    m->time = start;
    m->h = m->h0;
    m->v = 0;
    m->bounces = 0;
    m->initialized = 1;
}

static double model_real(Model *m, unsigned vr) {
    switch (vr) {
        case VR_TERMINATE_AT: return m->terminate_at;
        case VR_DISCARD_AT: return m->discard_at;
        case VR_T: return m->time;
        case VR_H: return m->h;
        case VR_V: return m->v;
        case VR_H0: return m->h0;
        case VR_E: return m->e;
        default: return vr < N_SLOTS ? m->real[model_source(vr)] : 0;
    }
}

static void model_set_real(Model *m, unsigned vr, double value) {
    switch (vr) {
        case VR_TERMINATE_AT: m->terminate_at = value; break;
        case VR_DISCARD_AT: m->discard_at = value; break;
        case VR_H0: m->h0 = value; break;
        case VR_E: m->e = value; break;
        default: if (vr < N_SLOTS) m->real[vr] = value;
    }
}

#endif
