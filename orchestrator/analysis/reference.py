"""Monolithic reference: the ideal loop (paper Section 5) as one ODE, integrated by scipy.

The same plant, controller and trajectory mathematics as the FMUs (package ``quadmodel``),
but coupled exactly inside one right-hand side: no communication step, no input hold.
Integrated with scipy's DOP853 (rtol 1e-10, atol 1e-12 by default: tight enough that the
integration error is far below any co-simulation error of interest), so the difference between
a co-simulation and this reference is the co-simulation error. ``integrate_segment`` steps the
solver class as ``solve_ivp`` does and samples its dense output, bit for bit the samples of
``solve_ivp(..., dense_output=True)``, building a step's dense output only where a sample falls.
With ``rhs="c"`` the same method runs in C over the generated right-hand side
(``reference_c.CompiledLoop.integrate_segment``, ``dop853.c``): scipy's steps up to rounding.

The state is ``[plant (12), controller (9), RF trajectory (3)]``. Integration proceeds in
segments of ``segment`` seconds so that a singularity of the control law (quadmodel.ModelError)
stops the run with everything computed up to the last completed segment, and a progress
callback can follow it.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import DOP853

from quadmodel import ModelError
from quadmodel.controller import DIAGNOSTIC_NAMES, Controller
from quadmodel.parameters import (CONTROLLER, DESIRED_NAMES, FORCE_NAMES, PLANT, STATE_NAMES, TRAJECTORY,
                                  defaults)
from quadmodel.plant import Plant
from quadmodel import trajectory as traj

from ..core.names import CONTROLLER as CONTROLLER_INSTANCE, PLANT as PLANT_INSTANCE, TRAJECTORY as TRAJECTORY_INSTANCE
from ..results.recorder import Results
from .reference_c import RHS_C, RHS_PYTHON, CompiledLoop, available as c_unavailable, load as load_c

#: The right-hand sides a reference can run (``simulate``'s ``rhs``).
RHS_AUTO = "auto"
RHS_CHOICES = (RHS_PYTHON, RHS_C, RHS_AUTO)
from ..core.status import RunStatus


class IdealLoop:
    """Right-hand side of the closed ideal loop: Trajectory -> Controller -> Quadrotor -> Controller.

    Parameters
    ----------
    plant : dict, optional
        Quadrotor parameters (and initial states ``x0``, ``y0``, ...); the model's defaults for
        the others.
    controller : dict, optional
        Controller parameters (``eps1``, ``eps2``, gains).
    trajectory : dict, optional
        Trajectory parameters; ``kind`` 1 (Rabinovich-Fabrikant, default), 2 (helix), 3 (hover).
    instance_names : tuple of str, optional
        The instance names of the plant, controller and trajectory in the column names
        (default ``domain.PLANT``, ``domain.CONTROLLER``, ``domain.TRAJECTORY``).

    Raises
    ------
    ValueError
        The trajectory kind is not 1, 2 or 3.
    """

    def __init__(self, plant: dict | None = None, controller: dict | None = None,
                 trajectory: dict | None = None,
                 instance_names=(PLANT_INSTANCE, CONTROLLER_INSTANCE, TRAJECTORY_INSTANCE)):
        self.plant_params = defaults(PLANT) | {k: v for k, v in (plant or {}).items() if k in PLANT}
        self.controller_params = defaults(CONTROLLER) | dict(controller or {})
        self.trajectory_params = defaults(TRAJECTORY) | {"kind": 1} | dict(trajectory or {})
        self.plant = Plant(**self.plant_params)
        self.law = Controller(**self.controller_params)
        self.names = instance_names
        tp = self.trajectory_params
        self.trajectory_kind = int(tp["kind"])
        if self.trajectory_kind not in (1, 2, 3):
            raise ValueError(f"trajectory kind {self.trajectory_kind} is not 1, 2 or 3")
        self.rf = (tp["sigma_o"], tp["gamma"], tp["alpha"])
        self.initial_state = ([float((plant or {}).get(name + "0", 0.0)) for name in STATE_NAMES]
                              + [0.0] * 9 + [tp["xr0"], tp["yr0"], tp["zr0"]])

    def desired(self, t: float, r) -> list:
        """The desired position and yaw (and their derivatives) at a time.

        Parameters
        ----------
        t : float
            Time, s.
        r : sequence of float
            The state of the Rabinovich-Fabrikant reference system (used by kind 1).

        Returns
        -------
        list of float
            The Trajectory block's outputs, in ``DESIRED_NAMES`` order.
        """
        tp = self.trajectory_params
        if self.trajectory_kind == 1:
            position = traj.rf_desired(r[0], r[1], r[2], *self.rf, tp["a_o"])
        elif self.trajectory_kind == 2:
            position = traj.helix_desired(t, tp["helix_radius"], tp["helix_rate"], tp["helix_climb"], tp["helix_z0"])
        else:
            position = traj.hover_desired(tp["x_hover"], tp["y_hover"], tp["z_hover"])
        return position + traj.yaw_desired(t, tp["yaw_a1"], tp["yaw_a2"], tp["yaw_tau1"], tp["yaw_tau2"])

    def rhs(self, t: float, y) -> list:
        """The time derivative of the loop's state.

        Parameters
        ----------
        t : float
            Time, s.
        y : numpy.ndarray
            ``[plant (12), controller (9), RF trajectory (3)]``.

        Returns
        -------
        list of float
            dy/dt, in the same order.

        Raises
        ------
        quadmodel.ModelError
            The control law is singular at this state.
        """
        return self.derivatives(t, y.tolist())

    def derivatives(self, t, y: list) -> list:
        """The time derivative of the loop's state, on a list (what ``rhs`` computes).

        The generated C of ``reference_c`` is traced from this method, with CasADi symbols for
        ``t``, ``y`` and the parameters.

        Parameters
        ----------
        t : float
            Time, s.
        y : list of float
            ``[plant (12), controller (9), RF trajectory (3)]``.

        Returns
        -------
        list of float
            dy/dt, in the same order.

        Raises
        ------
        quadmodel.ModelError
            The control law is singular at this state.
        """
        s, c, r = y[:12], y[12:21], y[21:24]
        forces, dc, _ = self.law.evaluate(c, s, self.desired(t, r), True, t)
        dr = traj.rf_rhs(r, *self.rf) if self.trajectory_kind == 1 else [0.0, 0.0, 0.0]
        return self.plant.derivatives(s, *forces) + dc + dr

    def columns(self) -> list[str]:
        """The names of the outputs ``outputs`` returns, as the co-simulation records them.

        Returns
        -------
        list of str
            ``<plant>.<state>``, ``<controller>.<force or diagnostic>``, ``<trajectory>.<desired>``.
        """
        plant, controller, trajectory = self.names
        return ([f"{plant}.{n}" for n in STATE_NAMES]
                + [f"{controller}.{n}" for n in FORCE_NAMES + DIAGNOSTIC_NAMES]
                + [f"{trajectory}.{n}" for n in DESIRED_NAMES])

    def outputs(self, t: float, y) -> list:
        """The recorded outputs at a time and state.

        Parameters
        ----------
        t : float
            Time, s.
        y : sequence of float
            The loop's state.

        Returns
        -------
        list of float
            The values of ``columns()``.
        """
        y = list(y)
        s, c, r = y[:12], y[12:21], y[21:24]
        d = self.desired(t, r)
        forces, _, diagnostics = self.law.evaluate(c, s, d, True, t)
        return s + forces + diagnostics + d


def simulate(loop: IdealLoop, stop_time: float, output_interval: float = 0.01, rtol: float = 1e-10,
             atol: float = 1e-12, segment: float = 1.0, progress=None, rhs: str = RHS_PYTHON) -> Results:
    """Integrate the ideal loop from t = 0 to ``stop_time`` and sample it every ``output_interval``.

    Parameters
    ----------
    loop : IdealLoop
        The closed loop to integrate.
    stop_time : float
        End of the integration, s.
    output_interval : float, optional
        Sampling interval of the results, s (default 0.01).
    rtol, atol : float, optional
        Relative and absolute tolerances of DOP853 (default 1e-10 and 1e-12).
    segment : float, optional
        Length of the integration segments, s (default 1): a failure keeps every sample up to the
        last completed segment.
    progress : callable, optional
        Called with the time reached after each segment.
    rhs : str, optional
        ``"python"`` (default): the loop's own methods, stepped by scipy's DOP853 class;
        ``"c"``: its generated C (``reference_c.CompiledLoop``, bit-equal to them) stepped by
        the same method in C (scipy's steps up to rounding); ``"auto"``: the C where it can be
        built (a C compiler and CasADi), else Python.

    Returns
    -------
    Results
        The samples, with the co-simulation's column names (``plant.x``, ...), and in ``metrics``:
        ``status`` (``RunStatus.COMPLETED``, or ``RunStatus.FAILED`` when a ModelError, a singular
        control law, or the integrator ended the run early), ``error`` (the message, or None),
        ``failure_time`` (s, or None), ``rhs_evaluations``, ``rhs`` (``"python"`` or ``"c"``: the
        right-hand side that ran) and ``rhs_note`` (why ``"auto"`` ran Python, or None).

    Raises
    ------
    orchestrator.analysis.reference_c.ReferenceCUnavailable
        ``rhs="c"`` where the C cannot be built.
    ValueError
        ``rhs`` is none of the three.
    """
    rhs_used, note = choose_rhs(loop, rhs)
    if rhs_used == RHS_C:
        compiled = CompiledLoop(loop)
        segment_of = compiled.integrate_segment

        def sample(ts, states):
            return compiled.outputs_many(ts, states).tolist()
    else:
        def segment_of(t0, t1, y, segment_times, rtol, atol):
            return integrate_segment(loop.rhs, t0, t1, y, segment_times, rtol, atol)

        def sample(ts, states):
            return [loop.outputs(t, state) for t, state in zip(ts, states)]
    n_out = int(round(stop_time / output_interval))
    times = np.arange(n_out + 1) * output_interval
    rows, kept_times = [], []
    y = np.array(loop.initial_state, float)
    t0, nfev, index = 0.0, 0, 0
    status, message, failure_time = RunStatus.COMPLETED, None, None
    interrupt = None
    n_segments = max(1, int(np.ceil(stop_time / segment - 1e-12)))
    for k in range(n_segments):
        t1 = min(stop_time, (k + 1) * segment)
        first = index
        while index <= n_out and times[index] <= t1 + 1e-12:
            index += 1
        segment_times = times[first:index]
        try:
            y, states, evaluations, failed = segment_of(t0, t1, y, segment_times, rtol, atol)
        except ModelError as error:
            status, message, failure_time = RunStatus.FAILED, str(error), error.time
            break
        except KeyboardInterrupt as exc:      # SIGINT/SIGTERM/...: the segments done so far are kept
            interrupt = exc
            status, message = RunStatus.INTERRUPTED, f"interrupted by {getattr(exc, 'signal_name', 'SIGINT')}"
            break
        nfev += evaluations
        if failed is not None:
            status, message, failure_time = RunStatus.FAILED, failed[1], failed[0]
            break
        rows += sample(segment_times, states)
        kept_times += segment_times.tolist()
        t0 = t1
        if progress is not None:
            progress(t1)
    columns = loop.columns()
    metrics = {"status": status, "error": message, "failure_time": failure_time, "rhs_evaluations": nfev,
               "rhs": rhs_used, "rhs_note": note}
    results = Results(np.array(kept_times), columns, np.array(rows).reshape(len(rows), len(columns)), metrics)
    results.interrupt = interrupt       # the caller writes the rows, then raises it
    return results


# the values of scipy's OdeSolver.status (scipy's words, not a status of this project)
_SOLVER_RUNNING, _SOLVER_FAILED, _SOLVER_FINISHED = "running", "failed", "finished"


def integrate_segment(fun, t0: float, t1: float, y0, sample_times: np.ndarray, rtol: float, atol: float):
    """Integrate ``fun`` from ``t0`` to ``t1`` with scipy's DOP853 and sample it at ``sample_times``.

    The steps are those of ``solve_ivp(fun, (t0, t1), y0, method="DOP853", ...)`` (the same
    solver class, stepped the same way); each sample is the dense output of the step that holds
    it, as ``solve_ivp(..., dense_output=True).sol(t)`` gives it, bit for bit (a sample on a step
    boundary belongs to the step that ends there; one after ``t1`` to the last step). The dense
    output of a step is built only where a sample falls, which saves its three extra
    right-hand-side evaluations on the other steps.

    Parameters
    ----------
    fun : callable
        ``fun(t, y)``, the right-hand side.
    t0, t1 : float
        The interval, s.
    y0 : array_like
        The state at ``t0``.
    sample_times : numpy.ndarray
        Increasing times in [t0, t1] (or just after ``t1``), s.
    rtol, atol : float
        DOP853's tolerances.

    Returns
    -------
    y1 : numpy.ndarray
        The state at ``t1`` (the solver's own, not interpolated).
    states : numpy.ndarray
        (len(sample_times), n) the states at the samples.
    nfev : int
        Right-hand-side evaluations.
    failed : tuple of (float, str) or None
        The time and message of an integrator failure (step size too small), else None.
    """
    solver = DOP853(fun, t0, y0, t1, rtol=rtol, atol=atol)
    states = np.empty((len(sample_times), len(solver.y)))
    i, n = 0, len(sample_times)
    while solver.status == _SOLVER_RUNNING:
        message = solver.step()
        if solver.status == _SOLVER_FAILED:
            return solver.y, states[:i], solver.nfev, (float(solver.t), message)
        last = n if solver.status == _SOLVER_FINISHED else int(np.searchsorted(sample_times, solver.t, side="right"))
        if last > i:
            states[i:last] = solver.dense_output()(sample_times[i:last]).T
            i = last
    return solver.y, states, solver.nfev, None


def choose_rhs(loop: IdealLoop, rhs: str) -> tuple[str, str | None]:
    """The right-hand side a reference of ``loop`` runs for the request ``rhs``.

    Parameters
    ----------
    loop : IdealLoop
        The loop.
    rhs : str
        ``"python"``, ``"c"`` or ``"auto"`` (as for ``simulate``).

    Returns
    -------
    rhs : str
        ``"python"`` or ``"c"``.
    note : str or None
        For ``"auto"`` running Python: why the C could not be used.

    Raises
    ------
    orchestrator.analysis.reference_c.ReferenceCUnavailable
        ``rhs="c"`` where the C cannot be built (the message says why).
    ValueError
        ``rhs`` is none of the three.
    """
    if rhs not in RHS_CHOICES:
        raise ValueError(f"rhs {rhs!r} is not one of {', '.join(RHS_CHOICES)}")
    if rhs == RHS_PYTHON:
        return RHS_PYTHON, None
    if rhs == RHS_C:
        load_c(loop)
        return RHS_C, None
    reason = c_unavailable(loop)
    return (RHS_C, None) if reason is None else (RHS_PYTHON, f"the generated C right-hand side is unavailable: {reason}")


IDEAL_BLOCKS = {"Quadrotor": "plant", "Controller": "controller", "Trajectory": "trajectory"}


def loop_from_system(system) -> IdealLoop:
    """The ideal loop of a system: one Quadrotor, Controller and Trajectory instance each.

    With the parameters the scenario sets (and its overrides), and the instances' names.

    Parameters
    ----------
    system : orchestrator.system.System
        A loaded system.

    Returns
    -------
    IdealLoop
        Its loop.

    Raises
    ------
    orchestrator.system.ConfigurationError
        The system is not the ideal loop (a missing block, a second one, or an instance of a
        block the monolithic reference does not model), or its parameters do not fit.
    """
    from ..system import ConfigurationError, Problem

    roles, problems = {}, []
    for inst in system.instances.values():
        model = inst.model_description.modelName
        role = IDEAL_BLOCKS.get(model)
        if role is None:
            problems.append(Problem(f"instance '{inst.name}' ({model}): the monolithic reference models "
                                    "the ideal loop only (Quadrotor, Controller, Trajectory)", system.file,
                                    inst.name))
        elif role in roles:
            problems.append(Problem(f"a second {model}; the reference needs exactly one", system.file, inst.name))
        else:
            roles[role] = inst
    problems += [Problem(f"no {model} instance in the system", system.file)
                 for model, role in IDEAL_BLOCKS.items() if role not in roles]
    if problems:
        raise ConfigurationError(problems, file=system.file)
    plant, controller, trajectory = (roles[r] for r in ("plant", "controller", "trajectory"))
    controller_params = dict(controller.parameters)
    try:
        return IdealLoop(plant=dict(plant.parameters), controller=controller_params,
                         trajectory=dict(trajectory.parameters),
                         instance_names=(plant.name, controller.name, trajectory.name))
    except (KeyError, ValueError) as exc:
        raise ConfigurationError(f"the reference cannot use the scenario's parameters: {exc}",
                                 file=system.file) from None


def run_reference(system, out_dir=None, rtol: float = 1e-10, atol: float = 1e-12, progress=None,
                  rhs: str = RHS_PYTHON):
    """Integrate a system's ideal loop monolithically; return (and write) it as a run's Results.

    Sampled at the scenario's output interval (or master step), over its stop time, with the
    same columns as the co-simulation records; metrics.json gets the same domain metrics plus
    ``solver``, ``rhs_evaluations`` and ``wall_time_s``.

    Parameters
    ----------
    system : orchestrator.system.System
        A loaded system of the ideal loop.
    out_dir : str or os.PathLike, optional
        Write results and metrics.json here (default: write nothing).
    rtol, atol : float, optional
        Tolerances of DOP853 (default 1e-10 and 1e-12).
    progress : callable, optional
        Called with the time reached after each integration segment.
    rhs : str, optional
        The right-hand side: ``"python"`` (default), ``"c"`` or ``"auto"`` (as for ``simulate``);
        metrics.json says which ran (``rhs``) and, for ``"auto"`` running Python, why (``rhs_note``).

    Returns
    -------
    Results
        The run; ``metrics["status"]`` is ``RunStatus.FAILED`` when the loop broke down.

    Raises
    ------
    orchestrator.system.ConfigurationError
        The system is not the ideal loop.
    orchestrator.analysis.reference_c.ReferenceCUnavailable
        ``rhs="c"`` where the generated C cannot be built.
    KeyboardInterrupt
        On Ctrl-C, SIGTERM, SIGHUP or SIGQUIT, after writing the rows integrated so far (status
        ``interrupted``, ``metrics["signal"]``) into ``out_dir``.
    """
    import time as _time

    from .metrics import register_domain_metrics
    from ..results.recorder import add_domain_metrics

    exp = system.experiment
    loop = loop_from_system(system)
    interval = exp.output_interval or exp.step
    started = _time.perf_counter()
    ref = simulate(loop, exp.stop_time, interval, rtol=rtol, atol=atol, progress=progress, rhs=rhs)
    wall = _time.perf_counter() - started
    wanted = system.recorded
    # the co-simulation's columns, in its order (all the reference has if none match)
    keep = [ref.columns.index(c) for c in wanted if c in ref.columns] or list(range(len(ref.columns)))
    metrics = {
        "scenario": system.name, "status": ref.metrics["status"],
        "error": ref.metrics["error"] or None, "failure_time": ref.metrics["failure_time"],
        "solver": (f"scipy DOP853 stepped in C (dop853.c), rtol={rtol:g}, atol={atol:g}" if ref.metrics["rhs"] == RHS_C
                   else f"scipy DOP853 (as solve_ivp steps it), rtol={rtol:g}, atol={atol:g}"),
        "rhs_evaluations": ref.metrics["rhs_evaluations"], "rhs": ref.metrics["rhs"],
        "rhs_note": ref.metrics["rhs_note"],
        "wall_time_s": wall, "simulated_time_s": float(ref.time[-1]) if len(ref.time) else 0.0,
        "stop_time": exp.stop_time, "output_interval": interval,
    }
    results = Results(ref.time, [ref.columns[j] for j in keep], ref.data[:, keep], metrics)
    interrupt = getattr(ref, "interrupt", None)
    if interrupt is not None:
        results.metrics["signal"] = getattr(interrupt, "signal_name", "SIGINT")
    register_domain_metrics()
    add_domain_metrics(results, system)
    if out_dir is not None:
        results.write(out_dir)
    if interrupt is not None:           # as ``master.run``: the rows so far are written, then the interrupt
        raise interrupt
    return results
