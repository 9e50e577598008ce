"""FMI 2.0 co-simulation base class of every FMU script in ``fmus/`` (pythonfmu 0.7).

A block script subclasses :class:`QuadFmuSlave`, declares its variables with
:meth:`QuadFmuSlave.real` / :meth:`QuadFmuSlave.integer` and implements the hooks
``apply_parameters``, ``initialize``, ``compute_outputs`` (direct-feedthrough blocks) and
``step``. This module adds what plain pythonfmu lacks: units recorded for the build, lazy
re-derivation after a parameter change, true direct feedthrough for Gauss-Seidel and Jacobi
masters, errors reported as FMI statuses, and a complete, serializable FMU state.

How pythonfmu 0.7 turns Python behaviour into FMI status codes (read from its C++ wrapper,
pythonfmu-export, and measured with fmpy):

- ``do_step`` returning True gives fmi2OK, returning False gives fmi2Discard (the wrapper's
  last successful time is then the start of the step).
- ``log(msg, status)`` only forwards the message to the master's logger callback; it never
  changes the status a call returns.
- Every other callback (getters, setters, initialization, FMU state) returns fmi2OK unless it
  raises. A Python exception in any callback gives fmi2Fatal, and the wrapper then releases
  its references to the instance, its class and its log queue; a later fmi2FreeInstance
  releases them a second time, which crashes the host process (a segmentation fault with
  fmpy). The exception text itself is often lost ("unknown error").

So no FMI callback of this class ever raises. What it does instead:

- An error in ``step`` (``quadmodel.ModelError`` or any other ``ArithmeticError``, a
  ``ParameterError``, a non-finite output; any other exception too, logged with its
  traceback): the outputs are put back to their values at the start of the step, the
  message ``"<instance>: step failed at t = <time> s: <reason>"`` is logged with status
  error, and ``do_step`` returns False, i.e. fmi2Discard. This is the FMI 2.0 meaning of Discard for
  fmi2DoStep: the step was not completed, and redoing it needs fmi2SetFMUstate with a state
  saved before it.
- From then on the instance is *failed*: every later ``do_step`` logs why and returns
  fmi2Discard, until an FMU state saved earlier is set or the instance is reset.
- An error found outside ``do_step`` (``apply_parameters`` or ``initialize`` at
  fmi2ExitInitializationMode, ``compute_outputs`` called by an output getter) cannot be
  returned by that call: it could only raise (fmi2Fatal, then a crash). It is logged with
  status error, the outputs keep their last finite values and the instance becomes failed,
  so its next fmi2DoStep returns fmi2Discard. A master must treat a log message of status
  error as the failure of that instance at that time, and check every fmi2DoStep status.
- In initialization mode, outputs requested before all inputs are set may not be
  computable; such a failure is logged with status warning only, and
  fmi2ExitInitializationMode computes everything again.
- No output is ever non-finite: NaN or infinity after ``step``, ``initialize`` or
  ``compute_outputs`` is such an error.

All of that except ``do_step`` lives in ``fmu_block.py`` (:class:`fmu_block.FmuBlock`, shared
with the FMI 3.0 twin ``fmu_support3.py``); this module adds what is specific to pythonfmu
0.7: the variable classes and enums, the getter/setter names, the log escaping, the
``do_step`` return convention and the FMU state's format name.
"""
from __future__ import annotations

from typing import Any

from fmu_block import (CAUSALITIES, MODEL_ERRORS, FmuBlock, Mode as _Mode, NonFiniteOutputError,  # noqa: F401
                       ParameterError)
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

_STATE_MAGIC = b"quadrotor-fmi FMU state 2\n"
_STATE_FORMAT = "quadrotor-fmi FMU state 2"


class QuadFmuSlave(FmuBlock, Fmi2Slave):
    """Base class of the project's co-simulation FMUs (see the module docstring).

    Every variable is a plain instance attribute of its own name, created by ``real`` or
    ``integer``; a block reads and writes it as ``self.<name>``. The hooks (``apply_parameters``,
    ``initialize``, ``compute_outputs``, ``step``) are documented in :class:`fmu_block.FmuBlock`.

    Class attributes a block sets: ``DIRECT_FEEDTHROUGH``, True when outputs depend on inputs at
    the same time instant (declared in ModelStructure; the output getters then call
    ``compute_outputs`` whenever inputs or parameters changed since the last call);
    ``OUTPUT_DEPENDENCIES``, optional with ``DIRECT_FEEDTHROUGH``, ``{output: (input, ...)}``, the
    inputs each output depends on (build_fmus declares them; default: every input); and
    ``STATE_ATTRIBUTES``, the names of attributes that are not FMI variables but belong to the
    FMU state (lists of floats, ``random.Random``, ...): getting and setting the FMU state saves
    deep copies of them, and a ``random.Random`` is saved with ``getstate`` and restored in place
    with ``setstate``.

    Parameters
    ----------
    **kwargs
        Passed on to pythonfmu's ``Fmi2Slave``, as its FMU wrapper gives them
        (``instance_name``, and optionally ``resources`` and ``visible``).

    Attributes
    ----------
    time : float
        The current communication point [s]: the start time until the first step, ``t`` during
        ``step(t, h)``, then the end of the last successful step.
    start_time : float
        The start time given by fmi2SetupExperiment [s].
    units : dict of str to str
        ``{variable name: unit}`` of every Real that has a unit (read by the build).
    """

    _REAL_TYPE = "Real"
    _INTEGER_TYPE = "Integer"
    _DO_STEP_NAME = "fmi2DoStep"
    _STEP_DISCARD = False
    _LOG_ERROR = Fmi2Status.error
    _LOG_WARNING = Fmi2Status.warning
    _STATE_FORMAT = _STATE_FORMAT
    _STATE_MAGIC = _STATE_MAGIC

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.units: dict[str, str] = {}

    # ------------------------------------------------------------------ declaration
    def real(self, name: str, causality: str, unit: str, description: str, start: float = 0.0) -> None:
        """Declare a Real variable stored in ``self.<name>`` with initial value ``start``.

        Parameters
        ----------
        name : str
            Variable name, a Python identifier.
        causality : str
            ``"input"``, ``"output"``, ``"parameter"`` (tunable, initial exact) or ``"local"``.
        unit : str
            SI unit string such as ``"m/s2"`` or ``"N.m"``; ``""`` or ``"1"`` for none (then not
            recorded in ``units``).
        description : str
            What the variable is, written to modelDescription.xml.
        start : float, optional
            Start value [unit] (default 0); written to the XML for inputs and parameters. Outputs
            are ``initial="calculated"`` and have no start value in the XML.
        """
        self._declare(Real, name, causality, description, float(start))
        if unit not in ("", "1"):
            self.units[name] = unit

    def integer(self, name: str, causality: str, description: str, start: int = 0) -> None:
        """Declare an Integer variable stored in ``self.<name>`` with initial value ``start``.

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
        self._declare(Integer, name, causality, description, int(start))

    def _declare(self, kind: type, name: str, causality: str, description: str, start: Any) -> None:
        self._check_declaration(name, causality)
        is_real = kind is Real
        if causality == "parameter":
            variability, initial = Fmi2Variability.tunable, Fmi2Initial.exact
        else:
            # FMI 2.0 allows "continuous" for Reals only.
            variability = Fmi2Variability.continuous if is_real else Fmi2Variability.discrete
            initial = None if causality == "input" else Fmi2Initial.calculated
        setattr(self, name, start)
        variable = kind(name, causality=Fmi2Causality[causality], description=description,
                        variability=variability, initial=initial)
        self.register_variable(variable)
        self._record_declaration(variable.value_reference, name, causality, is_real)

    def log(self, msg: str, status: Fmi2Status = Fmi2Status.ok, category: str | None = None, debug=None) -> None:
        """Queue a message for the master's logger, as pythonfmu's ``log``.

        FMI 2.0 hands the message to the logger as a printf format string, so ``%`` is escaped
        here; an unescaped ``%s`` would make the master's logger read garbage.

        Parameters
        ----------
        msg : str
            The message.
        status : pythonfmu.enums.Fmi2Status, optional
            Its status (default ok).
        category : str, optional
            Its log category.
        debug : object, optional
            Ignored.
        """
        super().log(msg.replace("%", "%%"), status, category)

    # ------------------------------------------------------------------ FMI: mode changes
    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        """fmi2SetupExperiment: set the start time, which is also the current time.

        Parameters
        ----------
        start_time : float
            The start time [s].
        stop_time : float, optional
            Ignored.
        tolerance : float, optional
            Ignored.
        """
        self.start_time = self.time = float(start_time)

    def do_step(self, current_time: float, step_size: float) -> bool:
        # Kept here, not in FmuBlock, so the hot path has no extra call: True is fmi2OK,
        # False fmi2Discard.
        """fmi2DoStep: advance the block from ``current_time`` by ``step_size``.

        Parameters changed since the last step are applied, then the block's ``step`` runs. On any
        error the outputs are put back, the error is logged and the instance becomes failed; a
        failed instance (or one not in step mode) refuses every step.

        Parameters
        ----------
        current_time : float
            The communication point the step starts at [s].
        step_size : float
            The communication step [s].

        Returns
        -------
        bool
            True (fmi2OK), or False (fmi2Discard) for a failed or refused step.
        """
        if self._mode is not _Mode.STEPPING or self._failure is not None:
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
            return False
        self.time = current_time + step_size
        if self.DIRECT_FEEDTHROUGH:
            self._outputs_stale = True
        return True

    # ------------------------------------------------------------------ FMI: getters and setters
    get_real = FmuBlock._get_reals
    get_integer = FmuBlock._get_integers
    set_real = FmuBlock._set_reals
    set_integer = FmuBlock._set_integers
