"""The native C of the Controller block (see native_codegen): the law traced, its checks mirrored.

The gains (``controller_gains``), one evaluation of the law (``Controller.evaluate``: forces and
diagnostics) and one RK4 sub-step of ``Controller.state_rates`` are traced from
quadmodel.controller; the singularity predicates ``thrust_is_singular`` and
``tilt_is_singular`` are recorded while tracing (:func:`.native_trace.recorded_predicates`),
so the traced functions return the values they test, and the C hooks apply them in Python's
order, with the messages of ``thrust_error`` and ``tilt_error``.
"""
from __future__ import annotations

from quadmodel import controller as qcontroller
from quadmodel import integrators
from quadmodel.parameters import CONTROLLER, DESIRED_NAMES, FORCE_NAMES, STATE_NAMES

from .native_blocks import SUBSTEPS_C, gather_c, scatter_c
from .native_trace import BlockCode, recorded_predicates, symbolic_math, trace

__all__ = ["controller"]


def _gain_layout() -> list[tuple[str, int]]:
    """(name, size) of the derived gains in ``GAIN_NAMES`` order, from the default gains."""
    gains = qcontroller.controller_gains({name: entry[0] for name, entry in CONTROLLER.items()})
    return [(name, len(gains[name]) if isinstance(gains[name], tuple) else 1) for name in qcontroller.GAIN_NAMES]


def _unflatten(values, layout) -> dict:
    gains, i = {}, 0
    for name, size in layout:
        gains[name] = tuple(values[i:i + size]) if size > 1 else values[i]
        i += size
    return gains


def _flatten(gains, layout) -> list:
    out = []
    for name, size in layout:
        out += list(gains[name]) if size > 1 else [gains[name]]
    return out


def controller() -> BlockCode:
    """The Controller block (fmus/controller.py): gains, ``evaluate`` and an RK4 sub-step of ``state_rates``.

    The singularity predicates are recorded while tracing (native_trace.recorded_predicates):
    the traced functions return the values they test, and the C applies them in Python's order.

    Returns
    -------
    BlockCode
    """
    parameters = list(CONTROLLER)
    layout = _gain_layout()
    n_gains = sum(size for _, size in layout)
    offsets, position = {}, 0
    for name, size in layout:
        offsets[name] = position
        position += size
    predicates = ("thrust_is_singular", "tilt_is_singular")

    def law(gains):
        model = qcontroller.Controller.__new__(qcontroller.Controller)
        model.set_gains(_unflatten(gains, layout))
        return model

    def outputs(c, s, d, gains):
        record = {}
        with recorded_predicates(qcontroller, predicates, record):
            forces, _, diagnostics = law(gains).evaluate(c, s, d, True)
        return {"out": list(forces) + list(diagnostics), "thrust": [args[0] for args in record["thrust_is_singular"]],
                "tilt": list(record["tilt_is_singular"][0])}

    def substep(c, s, d, gains, dt):
        record = {}
        with recorded_predicates(qcontroller, predicates, record):
            rates = law(gains).state_rates(s, d)
            new = integrators.rk4_substep(rates, c, dt[0])
        return {"next": new, "thrust": [args[0] for args in record["thrust_is_singular"]],
                "tilt": list(record["tilt_is_singular"][0])}

    with symbolic_math([qcontroller, integrators]):
        gains = trace("controller_gains", [("p", len(parameters))],
                      lambda p: {"gains": _flatten(qcontroller.controller_gains(dict(zip(parameters, p))), layout)})
        evaluate = trace("controller_evaluate", [("c", 9), ("s", 12), ("d", 18), ("gains", n_gains)], outputs)
        rk4 = trace("controller_rk4_substep", [("c", 9), ("s", 12), ("d", 18), ("gains", n_gains), ("dt", 1)],
                    substep)
    n_out = len(FORCE_NAMES) + len(qcontroller.DIAGNOSTIC_NAMES)
    hooks = SUBSTEPS_C + """
/* quadmodel.controller.thrust_is_singular, thrust_error, tilt_is_singular, tilt_error */
static int thrust_is_singular(double x12)
{
    return !(x12 > 0.0);
}

static int thrust_error(qfmi_block_data *data, double m, double x12)
{
    char a[32];
    return qfmi_fail(data->error, QFMI_MODEL_ERROR, "mu1 <= 0",
                     "mu1 = m*xi13 = %s N <= 0: the desired-attitude construction of eq. (32) is singular "
                     "(commanded vertical acceleration <= -g)", qfmi_format_g(a, sizeof a, m * x12, 6));
}

static int tilt_is_singular(double cos_phi, double cos_theta)
{
    return cos_phi < TILT_LIMIT_COS || cos_theta < TILT_LIMIT_COS;
}

static int tilt_error(qfmi_block_data *data, double phi, double theta)
{
    char a[32], b[32];
    return qfmi_fail(data->error, QFMI_MODEL_ERROR, "tilt beyond 1.5 rad",
                     "measured attitude phi = %s rad, theta = %s rad is beyond 1.5 rad: "
                     "B(eta) and W(eta) are singular at cos(phi) = 0 or cos(theta) = 0",
                     qfmi_format_g(a, sizeof a, phi, 4), qfmi_format_g(b, sizeof b, theta, 4));
}

static int apply_parameters(qfmi_block_data *data)
{
    /* quadmodel.controller.Controller.set_parameters: check, derive, check the gains */
    char a[32], b[32];
    double p[N_PARAMETERS], gains[N_GAINS];
    int i;
    if (!(REAL(eps1) > 0) || !(REAL(eps2) > 0))
        return qfmi_fail(data->error, QFMI_PARAMETER_ERROR, "", "eps1 and eps2 must be > 0 (got eps1=%s, eps2=%s)",
                         qfmi_repr(a, sizeof a, REAL(eps1)), qfmi_repr(b, sizeof b, REAL(eps2)));
    if (REAL(m) <= 0 || REAL(Ixx) <= 0 || REAL(Iyy) <= 0 || REAL(Izz) <= 0)
        return qfmi_fail(data->error, QFMI_PARAMETER_ERROR, "", "mass and inertias must be positive");
    if (REAL(l) == 0 || REAL(kappa) == 0)
        return qfmi_fail(data->error, QFMI_PARAMETER_ERROR, "", "l and kappa must be non-zero (B(eta) needs them)");
""" + gather_c("p", "PARAMETERS", len(parameters)).replace(f"< {len(parameters)}", "< N_PARAMETERS") + """    controller_gains(p, gains);
    for (i = 0; i < 3; i++)
        if (gains[GAIN_KPW + i] == 0)
            return qfmi_fail(data->error, QFMI_PARAMETER_ERROR, "", "Kpw entries must be non-zero (y1 uses Kpw^-1 Kiw)");
    memcpy(DERIVED->gains, gains, sizeof gains);
    return 0;
}

static int initialize(qfmi_block_data *data)
{
    /* the 9 controller states start at zero */
    memset(STATE->c, 0, sizeof STATE->c);
    return 0;
}

static int compute_outputs(qfmi_block_data *data)
{
    /* rotor forces and diagnostics: one evaluation of the law; its checks in Python's order */
    double s[12], d[18], out[N_OUT], thrust[1], tilt[2];
    int i;
""" + gather_c("s", "MEASURED", 12) + gather_c("d", "DESIRED", 18) + """    controller_evaluate(STATE->c, s, d, DERIVED->gains, out, thrust, tilt);
    if (thrust_is_singular(thrust[0]))
        return thrust_error(data, DERIVED->gains[GAIN_M], thrust[0]);
    if (tilt_is_singular(tilt[0], tilt[1]))
        return tilt_error(data, s[6], s[7]);
""" + scatter_c("out", "OUTPUTS", n_out).replace(f"< {n_out}", "< N_OUT") + """    return 0;
}

static int step(qfmi_block_data *data, double t, double h)
{
    /* quadmodel.integrators.rk4 of Controller.state_rates, the inputs held; each of the four
       evaluations of the rates checks the thrust, then the tilt (Python's order) */
    double s[12], d[18], c[9], next[9], thrust[4], tilt[2], dt;
    long n, k;
    int i;
    (void)t;
""" + gather_c("s", "MEASURED", 12) + gather_c("d", "DESIRED", 18) + """    memcpy(c, STATE->c, sizeof c);
    substeps(h, MAX_SUBSTEP, &n, &dt);
    for (k = 0; k < n; k++) {
        controller_rk4_substep(c, s, d, DERIVED->gains, &dt, next, thrust, tilt);
        for (i = 0; i < 4; i++) {
            if (thrust_is_singular(thrust[i]))
                return thrust_error(data, DERIVED->gains[GAIN_M], thrust[i]);
            if (tilt_is_singular(tilt[0], tilt[1]))
                return tilt_error(data, s[6], s[7]);
        }
        memcpy(c, next, sizeof c);
    }
    memcpy(STATE->c, c, sizeof c);
    return 0;
}
"""
    output_names = list(FORCE_NAMES) + list(qcontroller.DIAGNOSTIC_NAMES)
    return BlockCode([gains, evaluate, rk4], "    double c[9];\n", "    double gains[N_GAINS];\n", hooks,
                     arrays={"PARAMETERS": parameters, "MEASURED": list(STATE_NAMES), "DESIRED": list(DESIRED_NAMES),
                             "OUTPUTS": output_names},
                     constants={"N_PARAMETERS": str(len(parameters)), "N_GAINS": str(n_gains), "N_OUT": str(n_out),
                                "GAIN_KPW": str(offsets["Kpw"]), "GAIN_M": str(offsets["m"]),
                                "MAX_SUBSTEP": integrators.DEFAULT_MAX_SUBSTEP,
                                "TILT_LIMIT_COS": qcontroller.TILT_LIMIT_COS})
