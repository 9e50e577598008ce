"""The ``[experiment]`` of a scenario -> ``Experiment``, and the step multipliers of instances.

Every problem found is reported through the ``problem`` callback (``problem(message)``),
all of them, not the first only.

Above the model layer; below the loader.
"""
from __future__ import annotations

import math
from typing import Any, Callable

from .model import ALGORITHMS, DEFAULT_STEP, PREDICTORS, Experiment, Instance

__all__ = ["build_experiment", "start_of", "step_multiplier"]


#: More master steps than this are refused (at a few microseconds each, a 1e9-step run takes hours).
MAX_MASTER_STEPS = 1e9


def build_experiment(raw: dict, stop_time: float | None, step: float | None, algorithm: str | None,
                     output_interval: float | None, record: list[str] | None, problem: Callable[[str], None],
                     control: dict | None = None) -> Experiment | None:
    """The experiment of a scenario with the caller's overrides, checked.

    Parameters
    ----------
    raw : dict
        The ``[experiment]`` keys as written.
    stop_time, step, algorithm, output_interval, record : optional
        Overrides (s, s, name, s, column names); None keeps the scenario's.
    problem : callable
        ``problem(message)``.
    control : dict, optional
        Overrides of ``tolerance``, ``min_step``, ``max_step``, ``corrector_iterations`` and
        ``predictor`` (a None value keeps the scenario's).

    Returns
    -------
    Experiment or None
        None when a problem was reported.
    """
    values = dict(raw)
    for key, value in (("stop_time", stop_time), ("step", step), ("algorithm", algorithm),
                       ("output_interval", output_interval), ("record", record)):
        if value is not None:
            values[key] = value
    for key, value in (control or {}).items():
        if value is not None:
            values[key] = value
    ok = True
    numbers = {}
    for key, default in (("start_time", 0.0), ("stop_time", None), ("step", DEFAULT_STEP), ("output_interval", None)):
        value = values.get(key, default)
        if value is None:
            if key == "stop_time":
                problem("experiment.stop_time is missing (s)")
                ok = False
            numbers[key] = None
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            problem(f"experiment.{key} must be a finite number of seconds, got {value!r}")
            ok = False
            continue
        numbers[key] = float(value)
    alg = values.get("algorithm", "gauss-seidel")
    if alg not in ALGORITHMS:
        problem(f"experiment.algorithm must be one of {', '.join(ALGORITHMS)}, got {alg!r}")
        ok = False
    rec = values.get("record")
    if rec is not None and (not isinstance(rec, list) or not all(isinstance(r, str) for r in rec)):
        problem("experiment.record must be a list of \"instance.output\" names")
        ok = False
        rec = None
    control_values = {}
    for key in ("tolerance", "min_step", "max_step"):
        value = values.get(key)
        if value is None:
            control_values[key] = None
        elif isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            problem(f"experiment.{key} must be a positive finite number, got {value!r}")
            ok = False
        else:
            control_values[key] = float(value)
    iterations = values.get("corrector_iterations", 1)
    if isinstance(iterations, bool) or not isinstance(iterations, int) or not 0 <= iterations <= 100:
        problem(f"experiment.corrector_iterations must be a whole number from 0 to 100, got {iterations!r}")
        ok = False
    predictor = values.get("predictor", "extrapolated")
    if predictor not in PREDICTORS:
        problem(f"experiment.predictor must be one of {', '.join(PREDICTORS)}, got {predictor!r}")
        ok = False
    elif control_values.get("tolerance") is not None and iterations == 0:
        problem("experiment.tolerance (step-size control) needs an error estimate: corrector_iterations >= 1 "
                "(--corrector-iterations 1)")
        ok = False
    if control_values.get("tolerance") is not None and alg != "predictor-corrector":
        problem(f"experiment.tolerance (step-size control) needs algorithm = \"predictor-corrector\", not {alg!r}")
        ok = False
    if not ok:
        return None
    start, stop, h, dt = numbers["start_time"], numbers["stop_time"], numbers["step"], numbers["output_interval"]
    lo, hi = control_values["min_step"], control_values["max_step"]
    if lo is not None and hi is not None and lo > hi:
        problem(f"experiment.min_step ({lo} s) is larger than max_step ({hi} s)")
        return None
    if h <= 0:
        problem(f"experiment.step must be > 0, got {h}")
        return None
    if stop < start:
        problem(f"experiment.stop_time ({stop}) is before start_time ({start})")
        return None
    n = (stop - start) / h
    if n > MAX_MASTER_STEPS and control_values["tolerance"] is None:
        problem(f"experiment: (stop_time - start_time) / step = {stop - start:g} s / {h:g} s = {n:,.0f} master "
                f"steps, more than {MAX_MASTER_STEPS:.0e} (years of wall time); shorten stop_time or raise step")
        return None
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        problem(f"experiment.stop_time - start_time ({stop - start} s) is not a whole number of steps of {h} s")
        return None
    if dt is not None:
        m = dt / h
        if dt <= 0 or round(m) < 1 or abs(m - round(m)) > 1e-9 * max(1.0, m):
            problem(f"experiment.output_interval ({dt} s) must be a positive multiple of the step ({h} s)")
            return None
    return Experiment(stop_time=stop, start_time=start, step=h, algorithm=alg, output_interval=dt, record=rec,
                      tolerance=control_values["tolerance"], min_step=lo, max_step=hi,
                      corrector_iterations=iterations, predictor=predictor)


def start_of(inst: Instance, name: str) -> float | None:
    """The modelDescription start value of a variable, as a number.

    Parameters
    ----------
    inst : Instance
        The instance.
    name : str
        The variable's name.

    Returns
    -------
    float or None
        Its start value, None if it has none or none that is a number.
    """
    var = inst.variables.get(name)
    if var is None or var.start is None:
        return None
    try:
        return float(var.start)
    except (TypeError, ValueError):
        return None


def step_multiplier(rate: dict[str, Any], step: float, problem: Callable[[str], None]) -> int:
    """The step multiplier of an instance (multi-rate).

    Parameters
    ----------
    rate : dict
        ``{"step_multiplier": n}`` (whole) or ``{"communication_step": h}`` (s, a whole
        multiple of the master step), as written.
    step : float
        The master step, s.
    problem : callable
        ``problem(message)``.

    Returns
    -------
    int
        The multiplier; 1 after a problem.
    """
    if len(rate) > 1:
        problem("give step_multiplier or communication_step, not both")
        return 1
    (key, value), = rate.items()
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        problem(f"{key} must be a positive number, got {value!r}")
        return 1
    if key == "step_multiplier":
        if not isinstance(value, int):
            problem(f"step_multiplier must be a whole number, got {value!r}")
            return 1
        return value
    m = value / step
    if round(m) < 1 or abs(m - round(m)) > 1e-9 * max(1.0, m):
        problem(f"communication_step ({value} s) must be a whole multiple of the master step ({step} s)")
        return 1
    return round(m)
