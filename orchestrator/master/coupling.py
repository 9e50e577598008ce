"""The run-time view of the instances that every master algorithm steps: ``Coupling`` and its ops.

An op is a tuple, resolved once per instance, of the dll's own FMI functions and their argument
packs (fields indexed by ``SLAVE`` .. ``MULTIPLIER``), so that a master step makes no attribute
look-up and no Python-level argument packing. ``Coupling.propagate`` sets the inputs and reads
the outputs of the feedthrough instances at a communication point. Instances with connections
of the other FMI types get wrapped setters and getters (``with_typed_inputs``,
``with_typed_outputs``) that move those values too (``orchestrator.fmi.typed_values``).
"""
from __future__ import annotations

from ctypes import byref

import numpy as np

# op tuple fields (resolved once per instance by Coupling)
(SLAVE, SET_REAL, SET_ARGS, GET_REAL, GET_ARGS, DO_STEP, COMPONENT, TAIL, N_IN, IN_NP, IN_SRC, N_OUT, STOP,
 MULTIPLIER) = range(14)


class Coupling:
    """The run-time view of the instances that every algorithm steps.

    ``ops(names)``: per instance, in the order given, the tuple
    ``(slave, setReal, its arguments, getReal, its arguments (connected outputs), doStep,
    component, doStep's arguments after (component, t, h), n_in, input buffer, input sources,
    n_connected, terminateSimulation flag, multiplier)``; the functions are the dll's own, on
    which fmpy has set argtypes and restype. An instance with non-Real connections gets wrapped
    setter and getter functions instead (``with_typed_inputs``, ``with_typed_outputs``) and n_in,
    n_connected that count them; a Real-only instance gets the dll's own functions, unwrapped.
    ``read_all_outputs``: read every output after every step instead of the connected ones only
    (a check that the lean path changes nothing).

    Parameters
    ----------
    slaves : dict of str to Slave
        The instances, by name.
    y : numpy.ndarray
        The system-wide output buffer.
    check : callable
        ``check(status, slave, call)``: handles a non-OK status (``fmi_status.StatusCheck.check``).
    check_step : callable
        ``check_step(status, slave)``: the same after a doStep (``StatusCheck.check_step``).
    schedule : Schedule
        The calling order.
    t0 : float
        The start time, s.
    read_all_outputs : bool, default False
        Read every output after every step.
    """

    def __init__(self, slaves: dict, y: np.ndarray, check, check_step, schedule, t0: float,
                 read_all_outputs: bool = False):
        self.slaves = slaves
        self.read_all_outputs = read_all_outputs
        self.y = y
        self.check = check
        self.check_step = check_step
        self.schedule = schedule
        self.t0 = t0
        self._state_calls: dict = {}     # per instance, its StateCalls, resolved at first use

    def ops(self, names) -> list[tuple]:
        """The ops of the instances ``names`` (see the class docstring).

        Parameters
        ----------
        names : iterable of str
            The instances, in the order wanted.

        Returns
        -------
        list of tuple
            One op per instance, fields indexed by ``SLAVE`` .. ``MULTIPLIER``.
        """
        ops = []
        for n in names:
            s = self.slaves[n]
            dll, api = s.fmu.dll, s.api
            every = self.read_all_outputs
            set_real, get_real = getattr(dll, api.set_real), getattr(dll, api.get_real)
            n_in, n_out = s.n_in, s.n_out if every else s.n_connected
            if s.typed_inputs:
                set_real, n_in = with_typed_inputs(s, set_real, n_in, self.check), n_in + len(s.typed_inputs)
            if s.typed_connected:
                get_real, n_out = with_typed_outputs(s, get_real, n_out, self.check), n_out + 1
            ops.append((s, set_real, s.set_args, get_real,
                        s.get_args if every else s.get_connected_args, getattr(dll, api.do_step),
                        s.fmu.component, s.step_tail, n_in, s.in_np, s.in_src,
                        n_out, s.terminate_requested, s.multiplier))
        return ops

    def propagate(self, ops, k: int | None = None) -> None:
        """Set inputs and read outputs of the feedthrough instances at the communication point t_k.

        An instance with a step multiplier m only where k is a multiple of m (elsewhere it is
        between its own communication points and keeps its outputs).

        Parameters
        ----------
        ops : list of tuple
            The ops in the propagation order (``Schedule.propagation_order``), passes repeated.
        k : int, optional
            The master step index; None: every instance.
        """
        y, take, check = self.y, np.take, self.check
        for s, set_real, set_args, get_real, get_args, _, _, _, n_in, in_np, in_src, n_out, _, m in ops:
            if m != 1 and k is not None and k % m:
                continue
            if n_in:
                take(y, in_src, out=in_np, mode="clip")
                status = set_real(*set_args)
                if status:
                    check(status, s, s.api.set_real)
            if n_out:
                status = get_real(*get_args)
                if status:
                    check(status, s, s.api.get_real)


    def save_states(self, ops) -> None:
        """fmi2GetFMUstate (fmi3GetFMUState) of every instance of ``ops`` into its ``fmu_state``.

        The state saved before is freed first: pythonfmu allocates a new state at every get, also
        when given one to update (20 000 gets grew the process by 30 MB), so reusing the pointer
        would leak every state but the last.

        Parameters
        ----------
        ops : list of tuple
            The ops of the instances (``ops``).
        """
        check, known = self.check, self._state_calls
        for op in ops:
            s = op[SLAVE]
            calls = known.get(s.name) or known.setdefault(s.name, s.state_functions())
            if s.fmu_state:
                calls.free(op[COMPONENT], byref(s.fmu_state))
            status = calls.get(op[COMPONENT], byref(s.fmu_state))
            if status:
                check(status, s, s.api.state_names.get)

    def restore_states(self, ops) -> None:
        """fmi2SetFMUstate (fmi3SetFMUState) of every instance of ``ops`` from its ``fmu_state``.

        Parameters
        ----------
        ops : list of tuple
            The ops of the instances (``ops``).
        """
        check, known = self.check, self._state_calls
        for op in ops:
            s = op[SLAVE]
            calls = known.get(s.name) or known.setdefault(s.name, s.state_functions())
            status = calls.set(op[COMPONENT], s.fmu_state)
            if status:
                check(status, s, s.api.state_names.set)


def with_typed_inputs(s, set_real, n_real: int, check):
    """``set_real`` of an instance with non-Real inputs: first each type's inputs from their sources'
    latest values (``slaves.TypedValues.write``), then the Real ones. Every algorithm sets them where it
    sets the Real inputs; the predictor-corrector holds them at their latest (end) values, no mean.

    Parameters
    ----------
    s : Slave
        The instance.
    set_real : callable
        Its dll's Real setter.
    n_real : int
        How many Real inputs it has (none: only the typed ones are set).
    check : callable
        ``check(status, slave, call)`` for a non-OK status of a typed setter.

    Returns
    -------
    callable
        The setter, called with ``set_real``'s arguments; returns its FMI status.
    """
    ports = s.typed_inputs

    def set_inputs(*args):
        for port in ports:
            status = port.write()
            if status:
                check(status, s, port.call)
        return set_real(*args) if n_real else 0
    return set_inputs


def with_typed_outputs(s, get_real, n_real: int, check):
    """``get_real`` of an instance with non-Real outputs that feed inputs: the Real ones, then each type's
    (``slaves.TypedValues.read``).

    Parameters
    ----------
    s : Slave
        The instance.
    get_real : callable
        Its dll's Real getter.
    n_real : int
        How many Real outputs it reads (none: only the typed ones are read).
    check : callable
        ``check(status, slave, call)`` for a non-OK status of a typed getter.

    Returns
    -------
    callable
        The getter, called with ``get_real``'s arguments; returns the Real getter's FMI status.
    """
    ports = s.typed_outputs

    def get_outputs(*args):
        status = get_real(*args) if n_real else 0
        for port in ports:
            typed = port.read()
            if typed:
                check(typed, s, port.call)
        return status
    return get_outputs
