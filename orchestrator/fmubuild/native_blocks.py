"""The native C of six blocks: their traced equations and their hooks (see native_codegen).

Each function returns the :class:`~orchestrator.fmubuild.native_codegen.BlockCode` of one
block: the quadmodel functions it calls, traced into C (:mod:`.native_trace`), and the C of
its hooks, which mirrors the Python block's hooks in fmus/<block>.py line for line (the same
checks with the same messages, the same control flow) and calls the traced functions for
every equation. The Controller is in :mod:`.native_controller`, the Trajectory in
:mod:`.native_trajectory`.
"""
from __future__ import annotations

from quadmodel import disturbances, integrators, plant
from quadmodel.parameters import FORCE_NAMES, PLANT, SENSOR_NOISE_GROUPS, STATE_NAMES

from .native_trace import BlockCode, symbolic_math, trace

__all__ = ["saturation", "wind", "actuatorlag", "sensor", "quadrotor", "SUBSTEPS_C", "gather_c", "scatter_c"]

_FORCES_IN = [name + "_in" for name in FORCE_NAMES]
_STATE_IN = [name + "_in" for name in STATE_NAMES]

#: quadmodel.integrators.substeps in C (its control flow; the RK4 arithmetic is traced)
SUBSTEPS_C = """
/* quadmodel.integrators.substeps: n equal sub-steps of at most max_substep covering h */
static void substeps(double h, double max_substep, long *n, double *dt)
{
    double m;
    if (h <= max_substep * (1.0 + 1e-9)) { /* the common case: one sub-step */
        *n = 1;
        *dt = h;
        return;
    }
    m = ceil(h / max_substep - 1e-9);
    *n = m > 1.0 ? (long)m : 1;
    *dt = h / (double)*n;
}
"""


def gather_c(target: str, array: str, n: int) -> str:
    """C lines copying the variables of ``VRS_<array>`` into the C array ``target``.

    Parameters
    ----------
    target : str
        The C array (``n`` doubles).
    array : str
        The value-reference array's name (a key of ``BlockCode.arrays``).
    n : int
        Its length.

    Returns
    -------
    str
    """
    return f"    for (i = 0; i < {n}; i++)\n        {target}[i] = data->real[VRS_{array}[i]];\n"


def scatter_c(source: str, array: str, n: int) -> str:
    """C lines copying the C array ``source`` into the variables of ``VRS_<array>``.

    Parameters
    ----------
    source : str
        The C array (``n`` doubles).
    array : str
        The value-reference array's name.
    n : int
        Its length.

    Returns
    -------
    str
    """
    return f"    for (i = 0; i < {n}; i++)\n        data->real[VRS_{array}[i]] = {source}[i];\n"


# ---------------------------------------------------------------- Saturation
def saturation() -> BlockCode:
    """The Saturation block (fmus/saturation.py).

    Returns
    -------
    BlockCode
        No traced function: the clip is a branch (NaN stays NaN, Python's min/max keep the
        first of equal values), mirrored in C.
    """
    hooks = """
static int apply_parameters(qfmi_block_data *data)
{
    /* quadmodel.disturbances.check_saturation */
    char a[32], b[32];
    double f_min = REAL(f_min), f_max = REAL(f_max);
    if (isnan(f_min))
        return qfmi_fail(data->error, QFMI_PARAMETER_ERROR, "", "parameter f_min = %s must be a number",
                         qfmi_repr(a, sizeof a, f_min));
    if (isnan(f_max))
        return qfmi_fail(data->error, QFMI_PARAMETER_ERROR, "", "parameter f_max = %s must be a number",
                         qfmi_repr(a, sizeof a, f_max));
    if (!(f_min <= f_max))
        return qfmi_fail(data->error, QFMI_PARAMETER_ERROR, "",
                         "parameters f_min = %s N and f_max = %s N: f_min must be <= f_max",
                         qfmi_repr(a, sizeof a, f_min), qfmi_repr(b, sizeof b, f_max));
    return 0;
}

static int compute_outputs(qfmi_block_data *data)
{
    /* quadmodel.disturbances.saturate: f if f != f else min(max(f, f_min), f_max), with Python's
       max (the first argument unless the second is greater) and min (unless the second is less) */
    int i;
    for (i = 0; i < 4; i++) {
        double f = data->real[VRS_INPUTS[i]], clipped = f;
        if (f == f) {
            clipped = REAL(f_min) > f ? REAL(f_min) : f;
            clipped = REAL(f_max) < clipped ? REAL(f_max) : clipped;
        }
        data->real[VRS_OUTPUTS[i]] = clipped;
    }
    return 0;
}

static int step(qfmi_block_data *data, double t, double h)
{
    /* nothing to advance: the block has no states */
    (void)data;
    (void)t;
    (void)h;
    return 0;
}
"""
    return BlockCode([], "", "", hooks, arrays={"INPUTS": _FORCES_IN, "OUTPUTS": list(FORCE_NAMES)})


# ---------------------------------------------------------------- Wind
def wind() -> BlockCode:
    """The Wind block (fmus/wind.py): ``disturbances.wind_forces`` traced.

    Returns
    -------
    BlockCode
    """
    with symbolic_math([disturbances]):
        kernel = trace("wind_forces", [("forces", 4), ("t", 1), ("wind", 2)],
                       lambda f, t, w: {"out": disturbances.wind_forces(f, t[0], w[0], w[1])})
    hooks = """
static int apply_parameters(qfmi_block_data *data)
{
    /* quadmodel.disturbances.check_wind */
    char a[32];
    double amplitude = REAL(amplitude), period = REAL(period);
    if (!(amplitude >= 0.0 && isfinite(amplitude)))
        return qfmi_fail(data->error, QFMI_PARAMETER_ERROR, "", "parameter amplitude = %s N must be finite and >= 0",
                         qfmi_repr(a, sizeof a, amplitude));
    if (!(period > 0.0 && isfinite(period)))
        return qfmi_fail(data->error, QFMI_PARAMETER_ERROR, "", "parameter period = %s s must be finite and > 0",
                         qfmi_repr(a, sizeof a, period));
    return 0;
}

static int compute_outputs(qfmi_block_data *data)
{
    double forces[4], out[4], parameters[2];
    int i;
""" + gather_c("forces", "INPUTS", 4) + """    parameters[0] = REAL(amplitude);
    parameters[1] = REAL(period);
    wind_forces(forces, &data->time, parameters, out);
""" + scatter_c("out", "OUTPUTS", 4) + """    return 0;
}

static int step(qfmi_block_data *data, double t, double h)
{
    /* nothing to advance: the block has no states (the outputs follow the new time) */
    (void)data;
    (void)t;
    (void)h;
    return 0;
}
"""
    return BlockCode([kernel], "", "", hooks, arrays={"INPUTS": _FORCES_IN, "OUTPUTS": list(FORCE_NAMES)})


# ---------------------------------------------------------------- ActuatorLag
def actuatorlag() -> BlockCode:
    """The ActuatorLag block (fmus/actuator_lag.py): ``disturbances.lag_step`` traced.

    Returns
    -------
    BlockCode
    """
    with symbolic_math([disturbances]):
        kernel = trace("lag_step", [("forces", 4), ("inputs", 4), ("a", 1), ("h", 1)],
                       lambda f, u, a, h: {"out": disturbances.lag_step(f, u, a[0], h[0])})
    hooks = """
static int apply_parameters(qfmi_block_data *data)
{
    /* quadmodel.disturbances.check_lag */
    char b[32];
    double a = REAL(a), f_start = REAL(f_start);
    if (!(a > 0.0 && isfinite(a)))
        return qfmi_fail(data->error, QFMI_PARAMETER_ERROR, "", "parameter a = %s 1/s must be finite and > 0",
                         qfmi_repr(b, sizeof b, a));
    if (!isfinite(f_start))
        return qfmi_fail(data->error, QFMI_PARAMETER_ERROR, "", "parameter f_start = %s N must be finite",
                         qfmi_repr(b, sizeof b, f_start));
    return 0;
}

static void publish(qfmi_block_data *data)
{
    int i;
""" + scatter_c("STATE->forces", "OUTPUTS", 4) + """}

static int initialize(qfmi_block_data *data)
{
    /* every rotor's output starts at f_start */
    int i;
    for (i = 0; i < 4; i++)
        STATE->forces[i] = REAL(f_start);
    publish(data);
    return 0;
}

static int step(qfmi_block_data *data, double t, double h)
{
    /* the four lags over the step with the inputs held (exact solution) */
    double inputs[4], next[4];
    int i;
    (void)t;
""" + gather_c("inputs", "INPUTS", 4) + """    lag_step(STATE->forces, inputs, &REAL(a), &h, next);
    memcpy(STATE->forces, next, sizeof next);
    publish(data);
    return 0;
}
"""
    return BlockCode([kernel], "    double forces[4];\n", "", hooks,
                     arrays={"INPUTS": _FORCES_IN, "OUTPUTS": list(FORCE_NAMES)})


# ---------------------------------------------------------------- Sensor
class _SymbolicGenerator:
    """Stands in for random.Random while unit_noise is traced: random() returns the next symbol."""

    def __init__(self, symbols):
        self._symbols = iter(symbols)

    def random(self):
        """The next symbol.

        Returns
        -------
        casadi.SX
        """
        return next(self._symbols)


def sensor() -> BlockCode:
    """The Sensor block (fmus/sensor.py): ``unit_noise`` and ``measurement`` traced.

    Returns
    -------
    BlockCode
        The noise comes from qfmi_random (CPython's MT19937).
    """
    count = disturbances.NOISE_COMPONENTS
    with symbolic_math([disturbances]):
        unit = trace("unit_noise", [("draws", count)],
                     lambda r: {"unit": disturbances.unit_noise(_SymbolicGenerator(r))})
        measured = trace("measurement", [("true_state", count), ("amplitudes", count), ("unit", count)],
                         lambda x, a, u: {"out": disturbances.measurement(x, a, u)})
    groups = list(SENSOR_NOISE_GROUPS)
    component_group = [next(i for i, g in enumerate(groups) if name in SENSOR_NOISE_GROUPS[g])
                       for name in STATE_NAMES]
    hooks = """
/* the noise group (index in VRS_GROUPS) of each component, from quadmodel.parameters.SENSOR_NOISE_GROUPS */
static const int COMPONENT_GROUP[NOISE_COMPONENTS] = {""" + ", ".join(map(str, component_group)) + """};

static int apply_parameters(qfmi_block_data *data)
{
    /* quadmodel.disturbances.check_sensor, then noise_amplitudes */
    char a[32];
    int i;
    for (i = 0; i < """ + str(len(groups)) + """; i++) {
        double value = data->real[VRS_GROUPS[i]];
        if (!(value >= 0.0 && isfinite(value)))
            return qfmi_fail(data->error, QFMI_PARAMETER_ERROR, "",
                             "parameter %s = %s must be finite and >= 0 (a noise amplitude)",
                             names[VRS_GROUPS[i]], qfmi_repr(a, sizeof a, value));
    }
    if (!(REAL(sample_rate) > 0.0 && isfinite(REAL(sample_rate))))
        return qfmi_fail(data->error, QFMI_PARAMETER_ERROR, "", "parameter sample_rate = %s Hz must be finite and > 0",
                         qfmi_repr(a, sizeof a, REAL(sample_rate)));
    for (i = 0; i < NOISE_COMPONENTS; i++)
        DERIVED->amplitudes[i] = data->real[VRS_GROUPS[COMPONENT_GROUP[i]]];
    return 0;
}

static int initialize(qfmi_block_data *data)
{
    /* the noise generator from seed; no sample held yet */
    qfmi_random_seed(&STATE->rng, (int64_t)INTEGER(seed));
    STATE->index = -1;
    STATE->taken = 0;
    STATE->taken_at = 0.0;
    memset(STATE->unit, 0, sizeof STATE->unit);
    return 0;
}

/* quadmodel.disturbances.advance_noise: draw `samples` samples, keep the unit draws of the last */
static void advance_noise(block_state *state, int64_t samples)
{
    double draws[NOISE_COMPONENTS];
    int64_t k;
    int i;
    for (k = 0; k < samples; k++)
        for (i = 0; i < NOISE_COMPONENTS; i++)
            draws[i] = qfmi_random_random(&state->rng);
    unit_noise(draws, state->unit);
}

/* Sensor._sample: take the sample due at the current communication point */
static void take_sample(qfmi_block_data *data, int retake)
{
    /* quadmodel.disturbances.sample_index */
    int64_t k = (int64_t)floor((data->time - data->start_time) * REAL(sample_rate) + SAMPLE_TOLERANCE);
    double true_state[NOISE_COMPONENTS], out[NOISE_COMPONENTS];
    int i;
    if (k > STATE->index) {
        advance_noise(STATE, k - STATE->index);
        STATE->index = k;
    } else if (!(retake && STATE->taken && data->time == STATE->taken_at)) {
        return;
    }
    STATE->taken = 1;
    STATE->taken_at = data->time;
""" + gather_c("true_state", "INPUTS", count) + """    measurement(true_state, DERIVED->amplitudes, STATE->unit, out);
""" + scatter_c("out", "OUTPUTS", count) + """}

static int compute_outputs(qfmi_block_data *data)
{
    take_sample(data, 1);
    return 0;
}

static int step(qfmi_block_data *data, double t, double h)
{
    (void)t;
    (void)h;
    take_sample(data, 0);
    return 0;
}
"""
    state = ("    qfmi_random rng;           /* _rng */\n"
             "    int64_t index;             /* _index: the held sample's k (-1: none yet) */\n"
             "    int32_t taken;             /* _taken_at is not None */\n"
             "    double taken_at;           /* _taken_at [s] */\n"
             "    double unit[NOISE_COMPONENTS]; /* _unit */\n")
    return BlockCode([unit, measured], state, "    double amplitudes[NOISE_COMPONENTS];\n", hooks,
                     arrays={"INPUTS": _STATE_IN, "OUTPUTS": list(STATE_NAMES), "GROUPS": groups},
                     constants={"NOISE_COMPONENTS": str(count), "SAMPLE_TOLERANCE": disturbances.SAMPLE_TOLERANCE},
                     helpers=("random",))


# ---------------------------------------------------------------- Quadrotor
def quadrotor() -> BlockCode:
    """The Quadrotor block (fmus/quadrotor.py): one RK4 sub-step of ``Plant.derivatives`` traced.

    Returns
    -------
    BlockCode
    """
    names = list(PLANT)

    def substep(y, forces, parameters, dt):
        model = plant.Plant.__new__(plant.Plant)
        for name, value in zip(names, parameters):
            setattr(model, name, value)
        return {"next": integrators.rk4_substep(model.derivatives, y, dt[0], tuple(forces))}

    with symbolic_math([plant, integrators]):
        kernel = trace("plant_rk4_substep", [("y", 12), ("forces", 4), ("plant", len(names)), ("dt", 1)], substep)
    hooks = SUBSTEPS_C + """
static int apply_parameters(qfmi_block_data *data)
{
    /* quadmodel.plant.Plant.set_parameters */
    char a[32], b[32], c[32], d[32];
    int i;
    for (i = 0; i < N_PLANT; i++) {
        double value = data->real[VRS_PLANT[i]];
        if (!isfinite(value))
            return qfmi_fail(data->error, QFMI_PARAMETER_ERROR, "", "parameter %s = %s must be finite",
                             names[VRS_PLANT[i]], qfmi_repr(a, sizeof a, value));
    }
    if (REAL(m) <= 0 || REAL(Ixx) <= 0 || REAL(Iyy) <= 0 || REAL(Izz) <= 0)
        return qfmi_fail(data->error, QFMI_PARAMETER_ERROR, "",
                         "mass and inertias must be positive (m = %s, Ixx = %s, Iyy = %s, Izz = %s)",
                         qfmi_repr(a, sizeof a, REAL(m)), qfmi_repr(b, sizeof b, REAL(Ixx)),
                         qfmi_repr(c, sizeof c, REAL(Iyy)), qfmi_repr(d, sizeof d, REAL(Izz)));
    for (i = 0; i < N_PLANT; i++)
        DERIVED->plant[i] = data->real[VRS_PLANT[i]];
    return 0;
}

static void publish(qfmi_block_data *data)
{
    int i;
""" + scatter_c("STATE->y", "OUTPUTS", 12) + """}

static int initialize(qfmi_block_data *data)
{
    /* the state starts at the initial values x0 .. wz0 */
    int i;
""" + gather_c("STATE->y", "INITIAL", 12) + """    publish(data);
    return 0;
}

static int step(qfmi_block_data *data, double t, double h)
{
    /* quadmodel.integrators.rk4 of Plant.derivatives, the rotor forces held */
    double forces[4], y[12], next[12], dt;
    long n, k;
    int i;
    (void)t;
""" + gather_c("forces", "FORCES", 4) + """    memcpy(y, STATE->y, sizeof y);
    substeps(h, MAX_SUBSTEP, &n, &dt);
    for (k = 0; k < n; k++) {
        plant_rk4_substep(y, forces, DERIVED->plant, &dt, next);
        memcpy(y, next, sizeof y);
    }
    memcpy(STATE->y, y, sizeof y);
    publish(data);
    return 0;
}
"""
    return BlockCode([kernel], "    double y[12];\n", "    double plant[N_PLANT];\n", hooks,
                     arrays={"PLANT": names, "INITIAL": [name + "0" for name in STATE_NAMES],
                             "FORCES": list(FORCE_NAMES), "OUTPUTS": list(STATE_NAMES)},
                     constants={"N_PLANT": str(len(names)), "MAX_SUBSTEP": integrators.DEFAULT_MAX_SUBSTEP})
