"""The native C of the Trajectory block (see native_codegen): traced RF, helix, hover and yaw.

The Taylor recursion of the Rabinovich-Fabrikant solution (``rf_taylor_coefficients``), the
dense-output polynomials and their evaluation, the Taylor sum, the helix, the hover point and
the yaw reference are traced from quadmodel.trajectory; the C hooks mirror fmus/trajectory.py:
the expansion schedule (re-expand once the dense output would be used beyond
``RF_DENSE_LIMIT``, Taylor sub-steps for a longer step, re-expansion after a tuned RF
parameter) and ``rf_advance``'s sub-step count with Python's float floor division.
"""
from __future__ import annotations

from quadmodel import trajectory as qtrajectory
from quadmodel.parameters import DESIRED_NAMES, TRAJECTORY_KINDS

from .native_trace import BlockCode, symbolic_math, trace

__all__ = ["trajectory"]

_ORDER = qtrajectory.RF_DENSE_ORDER


def _polynomial_lengths() -> list[int]:
    """The lengths of the 15 dense-output polynomials (independent of the coefficients' values)."""
    zeros = [0.0] * (_ORDER + 1)
    return [len(p) for p in qtrajectory.rf_dense_polynomials(zeros, zeros, zeros)]


def _split(values, lengths) -> list[list]:
    out, i = [], 0
    for n in lengths:
        out.append(list(values[i:i + n]))
        i += n
    return out


def trajectory() -> BlockCode:
    """The Trajectory block (fmus/trajectory.py).

    Returns
    -------
    BlockCode
    """
    n = _ORDER + 1
    lengths = _polynomial_lengths()

    def coefficients(r, rf):
        X, Y, Z = qtrajectory.rf_taylor_coefficients(r[0], r[1], r[2], rf[0], rf[1], rf[2], _ORDER)
        return {"xyz": X + Y + Z}

    def polynomials(xyz, a_o):
        return {"polynomials": [c for p in qtrajectory.rf_dense_polynomials(xyz[:n], xyz[n:2 * n], xyz[2 * n:],
                                                                             a_o[0]) for c in p]}

    with symbolic_math([qtrajectory]):
        kernels = [
            trace("rf_coefficients", [("r", 3), ("rf", 3)], coefficients),
            trace("rf_polynomials", [("xyz", 3 * n), ("a_o", 1)], polynomials),
            trace("rf_dense_desired", [("polynomials", sum(lengths)), ("dt", 1), ("a_o", 1)],
                  lambda p, dt, a_o: {"out": qtrajectory.rf_dense_desired(_split(p, lengths), dt[0], a_o[0])}),
            trace("rf_taylor_sum", [("xyz", 3 * n), ("dt", 1)],
                  lambda xyz, dt: {"r": qtrajectory.rf_taylor_sum(xyz[:n], xyz[n:2 * n], xyz[2 * n:], dt[0])}),
            trace("helix_desired", [("t", 1), ("helix", 4)],
                  lambda t, p: {"out": qtrajectory.helix_desired(t[0], *p)}),
            trace("hover_desired", [("hover", 3)], lambda p: {"out": qtrajectory.hover_desired(*p)}),
            trace("yaw_desired", [("t", 1), ("yaw", 4)], lambda t, p: {"out": qtrajectory.yaw_desired(t[0], *p)}),
        ]
    kinds = sorted(TRAJECTORY_KINDS)
    kind_test = " || ".join(f"kind == {k}" for k in kinds)
    kind_text = f"parameter kind = %d is not one of {kinds} ({', '.join(TRAJECTORY_KINDS.values())})"
    hooks = """
/* CPython's float floor division (Objects/floatobject.c, _float_div_mod) */
static double python_floor_div(double vx, double wx)
{
    double mod = fmod(vx, wx), div = (vx - mod) / wx, floordiv;
    if (mod) {
        if ((wx < 0) != (mod < 0)) {
            mod += wx;
            div -= 1.0;
        }
    }
    if (div) {
        floordiv = floor(div);
        if (div - floordiv > 0.5)
            floordiv += 1.0;
    } else {
        floordiv = copysign(0.0, vx / wx);
    }
    return floordiv;
}

static void rf_parameters(qfmi_block_data *data, double *p)
{
    /* Trajectory._rf_parameters: (sigma_o, gamma, alpha, a_o) */
    p[0] = REAL(sigma_o);
    p[1] = REAL(gamma);
    p[2] = REAL(alpha);
    p[3] = REAL(a_o);
}

/* Trajectory._expand: make (r, time) the expansion point; coefficients NULL: compute them */
static void expand(qfmi_block_data *data, const double *r, double time, const double *coefficients)
{
    double rf[4];
    rf_parameters(data, rf);
    memcpy(STATE->r, r, sizeof STATE->r);
    if (coefficients != NULL)
        memcpy(STATE->coefficients, coefficients, sizeof STATE->coefficients);
    else
        rf_coefficients(STATE->r, rf, STATE->coefficients);
    rf_polynomials(STATE->coefficients, &REAL(a_o), STATE->polynomials);
    STATE->expansion_time = time;
    memcpy(STATE->expanded_with, rf, sizeof rf);
    STATE->expanded = 1;
}

static int apply_parameters(qfmi_block_data *data)
{
    char a[32];
    int32_t kind = INTEGER(kind);
    double rf[4], r[3], dt;
    int i, changed = 0;
    if (!(""" + kind_test + """))
        return qfmi_fail(data->error, QFMI_MODEL_ERROR, "bad kind", """ + _c(kind_text) + """, (int)kind);
    if (kind == 1 && !(REAL(zr0) > 0.0))
        return qfmi_fail(data->error, QFMI_MODEL_ERROR, "bad zr0",
                         "parameter zr0 = %s must be > 0 (zr = 0 is invariant and zr < 0 escapes, docs/model.md \\302\\24712.5)",
                         qfmi_repr(a, sizeof a, REAL(zr0)));
    rf_parameters(data, rf);
    for (i = 0; i < 4; i++)
        changed |= STATE->expanded_with[i] != rf[i];
    if (STATE->expanded && changed) {
        /* a tuned sigma_o, gamma, alpha or a_o: expand again at the current time with the new values */
        dt = STATE->time - STATE->expansion_time;
        rf_taylor_sum(STATE->coefficients, &dt, r);
        expand(data, r, STATE->time, NULL);
    }
    return 0;
}

static void publish(qfmi_block_data *data)
{
    double t = STATE->time, out[N_OUT], dt, p[4];
    int i;
    if (INTEGER(kind) == 1) {
        dt = t - STATE->expansion_time;
        rf_dense_desired(STATE->polynomials, &dt, &REAL(a_o), out);
    } else if (INTEGER(kind) == 2) {
        p[0] = REAL(helix_radius);
        p[1] = REAL(helix_rate);
        p[2] = REAL(helix_climb);
        p[3] = REAL(helix_z0);
        helix_desired(&t, p, out);
    } else {
        p[0] = REAL(x_hover);
        p[1] = REAL(y_hover);
        p[2] = REAL(z_hover);
        hover_desired(p, out);
    }
    p[0] = REAL(yaw_a1);
    p[1] = REAL(yaw_a2);
    p[2] = REAL(yaw_tau1);
    p[3] = REAL(yaw_tau2);
    yaw_desired(&t, p, out + N_OUT - 3);
    for (i = 0; i < N_OUT; i++)
        data->real[VRS_OUTPUTS[i]] = out[i];
}

static int initialize(qfmi_block_data *data)
{
    /* expand at the initial state (xr0, yr0, zr0) and the start time; publish */
    double r[3];
    r[0] = REAL(xr0);
    r[1] = REAL(yr0);
    r[2] = REAL(zr0);
    expand(data, r, data->start_time, NULL);
    STATE->time = data->start_time;
    publish(data);
    return 0;
}

/* quadmodel.trajectory.rf_advance from the expansion point: Taylor sub-steps over h */
static void rf_advance(qfmi_block_data *data, double h, double *r, double *coefficients)
{
    double rf[4], dt;
    long n = (long)(-python_floor_div(-h, RF_MAX_SUBSTEP)), k;
    if (n < 1)
        n = 1;
    dt = h / (double)n;
    rf_parameters(data, rf);
    memcpy(coefficients, STATE->coefficients, sizeof STATE->coefficients);
    memcpy(r, STATE->r, sizeof STATE->r);
    for (k = 0; k < n; k++) {
        rf_taylor_sum(coefficients, &dt, r);
        rf_coefficients(r, rf, coefficients);
    }
}

static int step(qfmi_block_data *data, double t, double h)
{
    /* re-expand the dense output when it would be used beyond RF_DENSE_LIMIT */
    double t_end = t + h, dt, r[3], coefficients[N_COEFFICIENTS];
    if (INTEGER(kind) == 1 && t_end - STATE->expansion_time > RF_DENSE_LIMIT) {
        /* expand again at the step start ... */
        dt = t - STATE->expansion_time;
        if (dt != 0.0) {
            rf_taylor_sum(STATE->coefficients, &dt, r);
            expand(data, r, t, NULL);
        }
        if (h > RF_DENSE_LIMIT) {
            /* ... and for a step longer than the interval, at its end, with Taylor sub-steps */
            rf_advance(data, h, r, coefficients);
            expand(data, r, t_end, coefficients);
        }
    }
    STATE->time = t_end;
    publish(data);
    return 0;
}
"""
    state = ("    double r[3];                 /* _r */\n"
             "    int32_t expanded;            /* _coefficients is not None */\n"
             "    double coefficients[N_COEFFICIENTS]; /* _coefficients: X, Y, Z */\n"
             "    double polynomials[N_POLYNOMIALS];   /* _polynomials, concatenated */\n"
             "    double expansion_time;       /* _expansion_time */\n"
             "    double expanded_with[4];     /* _expanded_with */\n"
             "    double time;                 /* _time */\n")
    return BlockCode(kernels, state, "", hooks, arrays={"OUTPUTS": list(DESIRED_NAMES)},
                     constants={"N_COEFFICIENTS": str(3 * n), "N_POLYNOMIALS": str(sum(lengths)),
                                "N_OUT": str(len(DESIRED_NAMES)), "RF_DENSE_LIMIT": qtrajectory.RF_DENSE_LIMIT,
                                "RF_MAX_SUBSTEP": qtrajectory.RF_MAX_SUBSTEP})


def _c(text: str) -> str:
    from .native_trace import c_string

    return c_string(text)
