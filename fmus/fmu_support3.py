"""FMI 3.0 co-simulation base class of the FMU scripts in ``fmus/`` (pythonfmu3 0.3).

The FMI 3.0 twin of ``fmu_support.py``: the same :class:`QuadFmuSlave` with the same
declaration API (``real``, ``integer``, ``parameter_error``), the same hooks
(``apply_parameters``, ``initialize``, ``compute_outputs``, ``step``), the same class
attributes (``DIRECT_FEEDTHROUGH``, ``STATE_ATTRIBUTES``) and the same attributes a block
reads (``time``, ``start_time``), built on pythonfmu3's ``Fmi3Slave``. So an unchanged
``fmus/<block>.py`` becomes an FMI 3.0 FMU when its ``from fmu_support import`` is
rewritten to this module's shipped name (build_fmus.py ``--fmi 3`` does that). The
behaviour is the same as for FMI 2.0, call for call, so both FMUs give the same numbers.

What differs from the FMI 2.0 base class:

- Variables are ``Float64`` (``real``) and ``Int32`` (``integer``); the getters and
  setters are ``get_float64`` / ``set_float64`` / ``get_int32`` / ``set_int32``.
- An independent variable ``time`` [s] (FMI 3.0 requires exactly one) is declared first,
  value reference 0; reading it gives :attr:`time`. The block's variables follow from 1.
- Units are recorded in :attr:`variable_units` (pythonfmu3's ``units`` attribute holds its
  own Unit objects); the build writes the UnitDefinitions from them.
- ``do_step`` returns an ``Fmi3StepResult``: status ok, or status discard for a failed or
  refused step. ``terminateSimulation`` stays false: the instance can go on after an FMU
  state saved before the failure is set.
- Log messages are plain strings (FMI 3.0 does not treat them as printf formats).
- The start time. pythonfmu3's wrapper drops the ``startTime`` argument of
  ``fmi3EnterInitializationMode`` (and never calls ``setup_experiment``), so the start time
  is not known at initialization and is taken as 0. The first ``fmi3DoStep`` tells it:
  when its ``currentCommunicationPoint`` is not the assumed start time, the instance takes
  that point as its start time, initializes again there (states from their start values
  and parameters, as at exit of initialization mode; a warning says so) and then steps.
  Outputs read before that first step of a run that does not start at 0 are those for
  t = 0.

How pythonfmu3 0.3.4 turns Python behaviour into FMI statuses (read from its C++ wrapper,
``pythonfmu3/pythonfmu-export/src``, the same design as pythonfmu 0.7's):

- ``do_step`` returning an object with a ``status`` attribute gives that status; any other
  object gives fmi3OK when true and fmi3Discard when false. ``lastSuccessfulTime`` is the
  end of the step for fmi3OK and the start of the step otherwise.
- ``log(msg, status)`` only forwards the message to the importer's logMessage callback
  (without a NULL check: the importer must provide one); it never changes a status.
- Every other callback returns fmi3OK unless it raises. A Python exception in any callback
  gives fmi3Fatal, and the wrapper then releases its references to the instance, its class
  and its log queue without forgetting them; the ``fmi3FreeInstance`` that must follow
  releases them again and crashes the host process. The base class's getters and setters
  raise ``TypeError`` for a value reference of another type.

So, as in ``fmu_support.py``, no FMI callback of this class ever raises:

- An error in ``step`` (``quadmodel.ModelError`` or any other ``ArithmeticError``, a
  ``ParameterError``, a non-finite output; any other exception too, logged with its
  traceback): the outputs are put back to their values at the start of the step, the
  message ``"<instance>: step failed at t = <time> s: <reason>"`` is logged with status
  error, and ``do_step`` returns status discard.
- From then on the instance is *failed*: every later ``do_step`` logs why and returns
  discard, until an FMU state saved earlier is set or the instance is reset.
- An error found outside ``do_step`` (``apply_parameters`` or ``initialize`` at
  fmi3ExitInitializationMode, ``compute_outputs`` called by an output getter) is logged
  with status error, the outputs keep their last finite values and the instance becomes
  failed, so its next fmi3DoStep returns fmi3Discard.
- In initialization mode, outputs requested before all inputs are set may not be
  computable; such a failure is logged with status warning only, and
  fmi3ExitInitializationMode computes everything again.
- A value reference that is not a variable of the requested type, in any getter or setter
  of any FMI 3.0 type: logged with status error, the getter returns zeros (False, ""), and
  the instance becomes failed.
- No output is ever non-finite: NaN or infinity after ``step``, ``initialize`` or
  ``compute_outputs`` is such an error.

The version-independent part (everything above except ``do_step``) is
:class:`fmu_block.FmuBlock`, shared with ``fmu_support.py``; this module adds what is
specific to pythonfmu3 0.3: the variable classes and enums, the independent variable, the
getter/setter names (the other FMI 3.0 types included), the ``do_step`` result and the
first-step start time, and the FMU state's format name.
"""
from __future__ import annotations

import ctypes
from typing import Any

from fmu_block import (CAUSALITIES, MODEL_ERRORS, FmuBlock, Mode as _Mode, NonFiniteOutputError,  # noqa: F401
                       ParameterError)
from pythonfmu3 import Fmi3Causality, Fmi3Initial, Fmi3Slave, Fmi3Status, Fmi3StepResult, Fmi3Variability
from pythonfmu3 import Float64, Int32

#: Name and value reference of the independent variable.
TIME_NAME = "time"

# do_step results (immutable, so shared by every call).
_STEP_OK = Fmi3StepResult(status=Fmi3Status.ok)
_STEP_DISCARD = Fmi3StepResult(status=Fmi3Status.discard)

_STATE_MAGIC = b"quadrotor-fmi FMI 3 FMU state 2\n"
_STATE_FORMAT = "quadrotor-fmi FMI 3 FMU state 2"


class QuadFmuSlave(FmuBlock, Fmi3Slave):
    """Base class of the project's FMI 3.0 co-simulation FMUs (see the module docstring).

    Every variable is a plain instance attribute of its own name, created by ``real`` or
    ``integer``; a block reads and writes it as ``self.<name>``. The hooks are documented in
    :class:`fmu_block.FmuBlock`. The independent variable ``time`` is declared here, first.

    Class attributes a block sets: ``DIRECT_FEEDTHROUGH``, True when every output depends on
    every input at the same time instant (declared in ModelStructure; the output getters then
    call ``compute_outputs`` whenever inputs or parameters changed since the last call), and
    ``STATE_ATTRIBUTES``, the names of attributes that are not FMI variables but belong to the
    FMU state (lists of floats, ``random.Random``, ...): getting and setting the FMU state saves
    deep copies of them, and a ``random.Random`` is saved with ``getstate`` and restored in place
    with ``setstate``.

    Parameters
    ----------
    **kwargs
        Passed on to pythonfmu3's ``Fmi3Slave``, as its FMU wrapper gives them
        (``instance_name``, and optionally ``resources`` and ``visible``).

    Attributes
    ----------
    time : float
        The current communication point [s]: the start time until the first step, ``t`` during
        ``step(t, h)``, then the end of the last successful step.
    start_time : float
        The start time [s]: 0 until the first step, then the time of the first fmi3DoStep (see
        the module docstring).
    variable_units : dict of str to str
        ``{variable name: unit}`` of every Float64 that has a unit (read by the build).
    """

    _REAL_TYPE = "Float64"
    _INTEGER_TYPE = "Int32"
    _DO_STEP_NAME = "fmi3DoStep"
    _STEP_DISCARD = _STEP_DISCARD
    _LOG_ERROR = Fmi3Status.error
    _LOG_WARNING = Fmi3Status.warning
    _STATE_FORMAT = _STATE_FORMAT
    _STATE_MAGIC = _STATE_MAGIC
    _INTERNAL_STATE = FmuBlock._INTERNAL_STATE[:-1] + (("started", "_started"),) + FmuBlock._INTERNAL_STATE[-1:]

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.variable_units: dict[str, str] = {TIME_NAME: "s"}
        self._started = False                          # a step was taken (start time known)
        independent = Float64(TIME_NAME, causality=Fmi3Causality.independent,
                              variability=Fmi3Variability.continuous,
                              description="simulation time, the independent variable", unit="s")
        self.register_variable(independent)
        self._real_names[independent.value_reference] = TIME_NAME

    # ------------------------------------------------------------------ declaration
    def real(self, name: str, causality: str, unit: str, description: str, start: float = 0.0) -> None:
        """Declare a Float64 variable stored in ``self.<name>`` with initial value ``start``.

        Parameters
        ----------
        name : str
            Variable name, a Python identifier.
        causality : str
            ``"input"``, ``"output"``, ``"parameter"`` (tunable, initial exact) or ``"local"``.
        unit : str
            SI unit string such as ``"m/s2"`` or ``"N.m"``; ``""`` or ``"1"`` for none (then not
            recorded in ``variable_units``).
        description : str
            What the variable is, written to modelDescription.xml.
        start : float, optional
            Start value [unit] (default 0); written to the XML for inputs and parameters. Outputs
            are ``initial="calculated"`` and have no start value in the XML.
        """
        has_unit = unit not in ("", "1")
        self._declare(Float64, name, causality, description, float(start), unit if has_unit else None)
        if has_unit:
            self.variable_units[name] = unit

    def integer(self, name: str, causality: str, description: str, start: int = 0) -> None:
        """Declare an Int32 variable stored in ``self.<name>`` with initial value ``start``.

        Parameters
        ----------
        name : str
            Variable name, a Python identifier.
        causality : str
            ``"input"``, ``"output"``, ``"parameter"`` or ``"local"``.
        description : str
            What the variable is, written to modelDescription.xml.
        start : int, optional
            Start value (default 0).
        """
        self._declare(Int32, name, causality, description, int(start), None)

    def _declare(self, kind: type, name: str, causality: str, description: str, start: Any,
                 unit: str | None) -> None:
        self._check_declaration(name, causality)
        is_real = kind is Float64
        if causality == "parameter":
            variability, initial = Fmi3Variability.tunable, Fmi3Initial.exact
        else:
            # "continuous" is for floating-point variables only.
            variability = Fmi3Variability.continuous if is_real else Fmi3Variability.discrete
            initial = None if causality == "input" else Fmi3Initial.calculated
        setattr(self, name, start)
        extra = {"unit": unit} if is_real else {}
        variable = kind(name, causality=Fmi3Causality[causality], description=description,
                        variability=variability, initial=initial, **extra)
        self.register_variable(variable)
        self._record_declaration(variable.value_reference, name, causality, is_real)

    # ------------------------------------------------------------------ FMI: mode changes
    def setup_experiment(self, start_time: float) -> None:
        """Set the start time (pythonfmu3's wrapper never calls this; for Python use).

        Parameters
        ----------
        start_time : float
            The start time [s]; also the current time.
        """
        self.start_time = self.time = float(start_time)

    def do_step(self, current_time: float, step_size: float) -> Fmi3StepResult:
        # Kept here, not in FmuBlock, so the hot path has no extra call (FMI 3 result objects,
        # and the first step's start time).
        """fmi3DoStep: advance the block from ``current_time`` by ``step_size``.

        The first step of a run that does not start at the assumed start time initializes the
        block again there first (module docstring). Parameters changed since the last step are
        applied, then the block's ``step`` runs. On any error the outputs are put back, the error is
        logged and the instance becomes failed; a failed instance (or one not in step mode) refuses
        every step.

        Parameters
        ----------
        current_time : float
            The communication point the step starts at [s].
        step_size : float
            The communication step [s].

        Returns
        -------
        pythonfmu3.Fmi3StepResult
            Status ok, or status discard for a failed or refused step.
        """
        if self._mode is not _Mode.STEPPING or self._failure is not None:
            return self._refuse_step(current_time)
        if not self._started:
            self._started = True
            if current_time != self.start_time:
                self._restart_at(current_time)
                if self._failure is not None:
                    return self._refuse_step(current_time)
        self.time = current_time
        saved = self._output_values(self.__dict__)
        try:
            if self._params_dirty:
                self.apply_parameters()
                self._params_dirty = False
            self.step(current_time, step_size)
            if not self.DIRECT_FEEDTHROUGH:
                self._check_outputs()
        except Exception as error:  # noqa: BLE001 - an exception here would crash the host
            self._restore_outputs(saved)
            self._report("step", error, final=True)
            return _STEP_DISCARD
        self.time = current_time + step_size
        if self.DIRECT_FEEDTHROUGH:
            self._outputs_stale = True
        return _STEP_OK

    def _restart_at(self, start_time: float) -> None:
        """The first step starts at ``start_time``: initialize there (module docstring)."""
        self.log(f"{self.instance_name}: the first step starts at t = {start_time:.9g} s, not at the assumed "
                 f"start time {self.start_time:.9g} s (pythonfmu3 does not pass the startTime of "
                 "fmi3EnterInitializationMode): initialized again at that time", Fmi3Status.warning)
        self.start_time = self.time = float(start_time)
        self._initialize_block(final=True)

    def terminate(self) -> None:
        """fmi3Terminate: nothing to do."""
        pass

    # ------------------------------------------------------------------ FMI: getters and setters
    get_float64 = FmuBlock._get_reals
    get_int32 = FmuBlock._get_integers
    set_float64 = FmuBlock._set_reals
    set_int32 = FmuBlock._set_integers

    # The FMUs declare no variables of the other FMI 3.0 types; pythonfmu3's base class
    # would raise (and so crash the host) for a value reference of another type.
    def get_int64(self, vrs: list[int]) -> list[int]:
        """No Int64 variables: log the call as an error, fail the instance, return zeros.

        Parameters
        ----------
        vrs : list of int
            The value references asked for.

        Returns
        -------
        list of int
            ``0`` per value reference.
        """
        return self._get_no_such_type(vrs, "Int64", 0)

    def get_uint64(self, vrs: list[int]) -> list[ctypes.c_uint64]:
        """No UInt64 variables: log the call as an error, fail the instance, return zeros.

        Parameters
        ----------
        vrs : list of int
            The value references asked for.

        Returns
        -------
        list of ctypes.c_uint64
            ``c_uint64(0)`` per value reference.
        """
        return self._get_no_such_type(vrs, "UInt64", ctypes.c_uint64(0))

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        """No Boolean variables: log the call as an error, fail the instance, return False.

        Parameters
        ----------
        vrs : list of int
            The value references asked for.

        Returns
        -------
        list of bool
            ``False`` per value reference.
        """
        return self._get_no_such_type(vrs, "Boolean", False)

    def get_string(self, vrs: list[int]) -> list[str]:
        """No String variables: log the call as an error, fail the instance, return empty strings.

        Parameters
        ----------
        vrs : list of int
            The value references asked for.

        Returns
        -------
        list of str
            ``""`` per value reference.
        """
        return self._get_no_such_type(vrs, "String", "")

    def set_int64(self, vrs: list[int], values: list[int]) -> None:
        """No Int64 variables: log the call as an error and fail the instance; nothing is set.

        Parameters
        ----------
        vrs : list of int
            The value references given.
        values : list of int
            The values (ignored).
        """
        self._set_no_such_type(vrs, "Int64")

    def set_uint64(self, vrs: list[int], values: list[int]) -> None:
        """No UInt64 variables: log the call as an error and fail the instance; nothing is set.

        Parameters
        ----------
        vrs : list of int
            The value references given.
        values : list of int
            The values (ignored).
        """
        self._set_no_such_type(vrs, "UInt64")

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        """No Boolean variables: log the call as an error and fail the instance; nothing is set.

        Parameters
        ----------
        vrs : list of int
            The value references given.
        values : list of bool
            The values (ignored).
        """
        self._set_no_such_type(vrs, "Boolean")

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        """No String variables: log the call as an error and fail the instance; nothing is set.

        Parameters
        ----------
        vrs : list of int
            The value references given.
        values : list of str
            The values (ignored).
        """
        self._set_no_such_type(vrs, "String")

    def _get_no_such_type(self, vrs: list[int], type_name: str, default: Any) -> list:
        self._fail_call(f"valueReference(s) {list(vrs)} are not readable {type_name} variables of "
                        f"{type(self).__name__} (it has Float64 and Int32 variables only)")
        return [default] * len(vrs)

    def _set_no_such_type(self, vrs: list[int], type_name: str) -> None:
        self._fail_call(f"valueReference(s) {list(vrs)} are not settable {type_name} variables of "
                        f"{type(self).__name__} (it has Float64 and Int32 variables only)")
