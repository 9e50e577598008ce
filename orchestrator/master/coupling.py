"""The run-time view of the instances that every master algorithm steps: ``Coupling`` and its ops.

An op (``Op``, a named tuple) is resolved once per instance: the dll's own FMI functions and
their argument packs, so that a master step makes no attribute look-up and no Python-level
argument packing. ``Coupling.advance`` is the one set-inputs / doStep / read-outputs sequence
of an instance (statuses checked), ``Coupling.refresh`` the same without the doStep, and
``Coupling.propagate`` refreshes the feedthrough instances at a communication point. Instances with connections
of the other FMI types get wrapped setters and getters (``with_typed_inputs``,
``with_typed_outputs``) that move those values too (``orchestrator.fmi.typed_values``).
"""
from __future__ import annotations

from ctypes import byref
from typing import Any, Callable, NamedTuple

import numpy as np


class Op(NamedTuple):
    """One instance as the algorithms step it, resolved once (``Coupling.ops``).

    Attributes
    ----------
    unit : Slave
        The instance.
    set_real, get_real, do_step : callable
        The dll's setReal / getReal (FMI 3.0: setFloat64 / getFloat64) and doStep, or, for an
        instance with non-Real connections, wrapped setter and getter (``with_typed_inputs``,
        ``with_typed_outputs``).
    set_args, get_args : tuple
        Their argument packs (``get_args``: the connected outputs, or every output).
    component : int
        The FMI instance handle.
    step_tail : tuple
        doStep's arguments after (component, t, h).
    n_in, n_out : int
        Inputs set and outputs read (typed ones counted).
    in_np, in_src : numpy.ndarray
        The Real input buffer and, per input, its source's slot in ``y``.
    terminate : ctypes.c_bool
        fmi3DoStep's terminateSimulation flag (never set for FMI 2.0).
    multiplier : int
        Stepped every ``multiplier`` master steps.
    """

    unit: Any
    set_real: Callable
    set_args: tuple
    get_real: Callable
    get_args: tuple
    do_step: Callable
    component: int
    step_tail: tuple
    n_in: int
    in_np: np.ndarray
    in_src: np.ndarray
    n_out: int
    terminate: Any
    multiplier: int


class Coupling:
    """The run-time view of the instances that every algorithm steps.

    ``ops(names)``: per instance, in the order given, its ``Op``; the functions are the dll's
    own, on which fmpy has set argtypes and restype. An instance with non-Real connections gets wrapped
    setter and getter functions instead (``with_typed_inputs``, ``with_typed_outputs``) and n_in,
    n_connected that count them; a Real-only instance gets the dll's own functions, unwrapped.
    ``read_all_outputs``: read every output after every step instead of the connected ones only
    (a check that the lean path changes nothing).

    Parameters
    ----------
    units : dict of str to Slave
        The instances, by name.
    y : numpy.ndarray
        The system-wide output buffer.
    check : callable
        ``check(status, unit, call)``: handles a non-OK status (``fmi_status.StatusCheck.check``).
    check_step : callable
        ``check_step(status, unit)``: the same after a doStep (``StatusCheck.check_step``).
    schedule : Schedule
        The calling order.
    t0 : float
        The start time, s.
    read_all_outputs : bool, default False
        Read every output after every step.
    """

    def __init__(self, units: dict, y: np.ndarray, check, check_step, schedule, t0: float,
                 read_all_outputs: bool = False):
        self.units = units
        self.read_all_outputs = read_all_outputs
        self.y = y
        self.check = check
        self.check_step = check_step
        self.schedule = schedule
        self.t0 = t0
        self._state_calls: dict = {}     # per instance, its StateCalls, resolved at first use

    def ops(self, names) -> list[Op]:
        """The ops of the instances ``names`` (see the class docstring).

        Parameters
        ----------
        names : iterable of str
            The instances, in the order wanted.

        Returns
        -------
        list of Op
            One per instance.
        """
        ops = []
        for n in names:
            s = self.units[n]
            dll, api = s.fmu.dll, s.api
            read_all = self.read_all_outputs
            set_real, get_real = getattr(dll, api.set_real), getattr(dll, api.get_real)
            n_in, n_out = s.n_in, s.n_out if read_all else s.n_connected
            if s.typed_inputs:
                set_real, n_in = with_typed_inputs(s, set_real, n_in, self.check), n_in + len(s.typed_inputs)
            if s.typed_connected:
                get_real, n_out = with_typed_outputs(s, get_real, n_out, self.check), n_out + 1
            ops.append(Op(s, set_real, s.set_args, get_real, s.get_args if read_all else s.get_connected_args,
                          getattr(dll, api.do_step), s.fmu.component, s.step_tail, n_in, s.in_np, s.in_src,
                          n_out, s.terminate_requested, s.multiplier))
        return ops

    def advance(self, op: Op, t: float, h: float, source: np.ndarray, read: bool = True) -> None:
        """The one set / doStep / get sequence of an instance, every status checked.

        Sets its inputs from their sources' slots in ``source`` (if it has inputs), steps it from t
        over h, and reads its outputs into ``y`` (if it has any and ``read``).

        Parameters
        ----------
        op : Op
            The instance.
        t, h : float
            Its step's start and length, s.
        source : numpy.ndarray
            Where the inputs come from: ``y``, or held values laid out as ``y`` (the
            predictor-corrector's means).
        read : bool, default True
            Read the outputs after the step.
        """
        s, set_real, set_args, get_real, get_args, do_step, comp, tail, n_in, in_np, in_src, n_out, stop, _ = op
        if n_in:
            source.take(in_src, out=in_np, mode="clip")   # the method: no Python dispatch
            status = set_real(*set_args)
            if status:
                self.check(status, s, s.api.set_real)
        status = do_step(comp, t, h, *tail)
        if status or stop.value:
            self.check_step(status, s)
        if read and n_out:
            status = get_real(*get_args)
            if status:
                self.check(status, s, s.api.get_real)

    def refresh(self, op: Op, source: np.ndarray) -> None:
        """Set an instance's inputs from ``source`` and read its outputs, without a step (its outputs
        follow its inputs: direct feedthrough), every status checked.

        Parameters
        ----------
        op : Op
            The instance.
        source : numpy.ndarray
            Where the inputs come from (laid out as ``y``).
        """
        s, set_real, set_args, get_real, get_args, _, _, _, n_in, in_np, in_src, n_out, _, _ = op
        if n_in:
            source.take(in_src, out=in_np, mode="clip")   # the method: no Python dispatch
            status = set_real(*set_args)
            if status:
                self.check(status, s, s.api.set_real)
        if n_out:
            status = get_real(*get_args)
            if status:
                self.check(status, s, s.api.get_real)

    def propagate(self, ops, k: int | None = None) -> None:
        """Set inputs and read outputs of the feedthrough instances at the communication point t_k.

        An instance with a step multiplier m only where k is a multiple of m (elsewhere it is
        between its own communication points and keeps its outputs).

        Parameters
        ----------
        ops : list of Op
            The ops in the propagation order (``Schedule.propagation_order``), passes repeated.
        k : int, optional
            The master step index; None: every instance.
        """
        y, refresh = self.y, self.refresh
        for op in ops:
            m = op.multiplier
            if m != 1 and k is not None and k % m:
                continue
            refresh(op, y)


    def save_states(self, ops) -> None:
        """fmi2GetFMUstate (fmi3GetFMUState) of every instance of ``ops`` into its ``fmu_state``.

        The state saved before is freed first: pythonfmu allocates a new state at every get, also
        when given one to update (20 000 gets grew the process by 30 MB), so reusing the pointer
        would leak every state but the last.

        Parameters
        ----------
        ops : list of Op
            The ops of the instances (``ops``).
        """
        check, known = self.check, self._state_calls
        for op in ops:
            s = op.unit
            calls = known.get(s.name) or known.setdefault(s.name, s.state_functions())
            if s.fmu_state:
                calls.free(op.component, byref(s.fmu_state))
            status = calls.get(op.component, byref(s.fmu_state))
            if status:
                check(status, s, s.api.state_names.get)

    def restore_states(self, ops) -> None:
        """fmi2SetFMUstate (fmi3SetFMUState) of every instance of ``ops`` from its ``fmu_state``.

        Parameters
        ----------
        ops : list of Op
            The ops of the instances (``ops``).
        """
        check, known = self.check, self._state_calls
        for op in ops:
            s = op.unit
            calls = known.get(s.name) or known.setdefault(s.name, s.state_functions())
            status = calls.set(op.component, s.fmu_state)
            if status:
                check(status, s, s.api.state_names.set)


def with_typed_inputs(s, set_real, n_real: int, check):
    """``set_real`` of an instance with non-Real inputs: first each type's inputs from their sources'
    latest values (``fmi.slaves.TypedValues.write``), then the Real ones. Every algorithm sets them where it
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
        ``check(status, unit, call)`` for a non-OK status of a typed setter.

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
    (``fmi.slaves.TypedValues.read``).

    Parameters
    ----------
    s : Slave
        The instance.
    get_real : callable
        Its dll's Real getter.
    n_real : int
        How many Real outputs it reads (none: only the typed ones are read).
    check : callable
        ``check(status, unit, call)`` for a non-OK status of a typed getter.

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
