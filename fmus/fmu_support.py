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
"""
from __future__ import annotations

import copy
import enum
import math
import pickle
import random
import traceback
from abc import abstractmethod
from typing import Any

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

CAUSALITIES = ("input", "output", "parameter", "local")

# Bits of what a set_real/set_integer call touched.
_INPUT = 1
_PARAMETER = 2


class _Mode(enum.Enum):
    """The states of the FMI 2.0 co-simulation state machine that matter here."""

    INSTANTIATED = "instantiated"
    INITIALIZATION = "initialization"
    STEPPING = "stepping"


_STATE_MAGIC = b"quadrotor-fmi FMU state 1\n"
_STATE_FORMAT = "quadrotor-fmi FMU state 1"


class ParameterError(ValueError):
    """A parameter value the block cannot work with (raised from ``apply_parameters``)."""


# Errors a block raises on purpose (quadmodel.ModelError is an ArithmeticError) are reported
# by their message; any other exception, a ValueError from a math domain error included, also
# with its traceback, which says where it happened.
MODEL_ERRORS = (ArithmeticError, ParameterError)


class NonFiniteOutputError(ArithmeticError):
    """An output became NaN or infinite."""


class QuadFmuSlave(Fmi2Slave):
    """Base class of the project's co-simulation FMUs (see the module docstring).

    Class attributes a block sets:
        DIRECT_FEEDTHROUGH: True when outputs depend on inputs at the same time instant
            (declared in ModelStructure); the output getters then call ``compute_outputs``
            whenever inputs or parameters changed since the last call.
        OUTPUT_DEPENDENCIES: optional, with DIRECT_FEEDTHROUGH: ``{output: (input, ...)}``, the
            inputs each output depends on (build_fmus declares them; default: every input).
        STATE_ATTRIBUTES: names of attributes that are not FMI variables but belong to the
            FMU state (lists of floats, ``random.Random``, ...). Get/set FMU state saves deep
            copies of them; a ``random.Random`` is saved with ``getstate`` and restored in
            place with ``setstate``.

    Attributes a block may read:
        time: the current communication point [s]: the start time until the first step,
            ``t`` during ``step(t, h)``, then the end of the last successful step.
        start_time: the start time given by fmi2SetupExperiment [s].
        units: ``{variable name: unit}`` of every Real that has a unit (read by the build).

    Every variable is a plain instance attribute of its own name, created by ``real`` or
    ``integer``; a block reads and writes it as ``self.<name>``.
    """

    DIRECT_FEEDTHROUGH: bool = False
    STATE_ATTRIBUTES: tuple[str, ...] = ()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.units: dict[str, str] = {}
        self.start_time = 0.0
        self.time = 0.0
        # Look-up tables filled by real()/integer(), so that no call searches by string.
        self._real_names: dict[int, str] = {}          # every Real: vr -> attribute
        self._integer_names: dict[int, str] = {}       # every Integer: vr -> attribute
        self._settable_reals: dict[int, str] = {}      # inputs and parameters only
        self._settable_integers: dict[int, str] = {}
        self._touches: dict[int, int] = {}             # vr -> _INPUT or _PARAMETER
        self._output_vrs: set[int] = set()
        self._output_names: list[str] = []             # Real and Integer outputs, in vr order
        self._variable_names: list[str] = []           # all variables, in vr order
        self._mode = _Mode.INSTANTIATED
        self._params_dirty = True
        self._needs_initialize = True
        self._outputs_stale = False
        self._failure: str | None = None

    # ------------------------------------------------------------------ declaration
    def real(self, name: str, causality: str, unit: str, description: str, start: float = 0.0) -> None:
        """Declare a Real variable stored in ``self.<name>`` with initial value ``start``.

        Args:
            name: variable name, a Python identifier (the interface spec's exact name).
            causality: ``"input"``, ``"output"``, ``"parameter"`` (tunable, initial exact)
                or ``"local"``.
            unit: SI unit string such as ``"m/s2"`` or ``"N.m"``; ``""`` or ``"1"`` for none.
            description: what the variable is, written to modelDescription.xml.
            start: start value [unit]; written to the XML for inputs and parameters. Outputs
                are ``initial="calculated"`` and have no start value in the XML.
        """
        self._declare(Real, name, causality, description, float(start))
        if unit not in ("", "1"):
            self.units[name] = unit

    def integer(self, name: str, causality: str, description: str, start: int = 0) -> None:
        """Declare an Integer variable stored in ``self.<name>``; arguments as for ``real``."""
        self._declare(Integer, name, causality, description, int(start))

    def _declare(self, kind: type, name: str, causality: str, description: str, start: Any) -> None:
        if causality not in CAUSALITIES:
            raise ValueError(f"{type(self).__name__}.{name}: causality {causality!r} is not one of {CAUSALITIES}")
        if not name.isidentifier():
            raise ValueError(f"{type(self).__name__}: variable name {name!r} is not a Python identifier")
        if name in self.__dict__ or hasattr(type(self), name):
            raise ValueError(f"{type(self).__name__}: variable name {name!r} is already an attribute "
                             "(declared twice, or reserved by the base class)")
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
        vr = variable.value_reference
        (self._real_names if is_real else self._integer_names)[vr] = name
        self._variable_names.append(name)
        if causality in ("input", "parameter"):
            (self._settable_reals if is_real else self._settable_integers)[vr] = name
            self._touches[vr] = _INPUT if causality == "input" else _PARAMETER
        elif causality == "output":
            self._output_vrs.add(vr)
            self._output_names.append(name)

    def log(self, msg: str, status: Fmi2Status = Fmi2Status.ok, category: str | None = None, debug=None) -> None:
        """Queue a message for the master's logger, as pythonfmu's ``log`` (``debug`` is ignored).

        FMI 2.0 hands the message to the logger as a printf format string, so ``%`` is
        escaped here; an unescaped ``%s`` would make the master's logger read garbage.
        """
        super().log(msg.replace("%", "%%"), status, category)

    def parameter_error(self, message: str) -> ParameterError:
        """Return the exception for ``apply_parameters`` to raise on an invalid parameter."""
        return ParameterError(message)

    # ------------------------------------------------------------------ hooks
    def apply_parameters(self) -> None:
        """Derive internal constants from the parameters.

        Called at exit_initialization_mode and, after any parameter was set, before the next
        step or output computation. Must not change states. Default: nothing to derive.
        """

    def initialize(self) -> None:
        """Set the internal states from start values and parameters, and set the outputs at
        the start time (a direct-feedthrough block may leave its outputs to
        ``compute_outputs``, which the base class calls right after).

        Called at exit_initialization_mode, and in initialization mode whenever an output is
        read after a parameter was set, so it must be idempotent. Default: nothing to set.
        """

    def compute_outputs(self) -> None:
        """Direct-feedthrough blocks: set the outputs from the current inputs, states and
        ``self.time``. Called lazily by the output getters after inputs or parameters changed
        and after each step."""

    @abstractmethod
    def step(self, t: float, h: float) -> None:
        """Advance the internal states over [t, t + h] [s] with the inputs held; a block
        without direct feedthrough also sets its outputs at t + h."""

    # ------------------------------------------------------------------ FMI: mode changes
    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        self.start_time = self.time = float(start_time)

    def enter_initialization_mode(self) -> None:
        self._mode = _Mode.INITIALIZATION
        self._needs_initialize = True
        self._outputs_stale = True

    def exit_initialization_mode(self) -> None:
        self._initialize_block(final=True)
        self._mode = _Mode.STEPPING

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._mode is not _Mode.STEPPING or self._failure is not None:
            return self._refuse_step(current_time)
        self.time = current_time
        d = self.__dict__
        saved = [d[name] for name in self._output_names]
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

    def _refuse_step(self, current_time: float) -> bool:
        if self._failure is not None:
            reason = (f"the instance failed earlier ({self._failure}); set an FMU state saved "
                      "before the failure, or reset the instance")
        else:
            reason = f"fmi2DoStep called in {self._mode.value} mode"
        self.log(f"{self.instance_name}: step at t = {current_time:.9g} s refused: {reason}", Fmi2Status.error)
        return False

    # ------------------------------------------------------------------ FMI: getters and setters
    def get_real(self, vrs: list[int]) -> list[float]:
        if self._outputs_stale and not self._output_vrs.isdisjoint(vrs):
            self._refresh_outputs()
        d = self.__dict__
        names = self._real_names
        try:
            return [d[names[vr]] for vr in vrs]
        except KeyError:
            return self._get_invalid(vrs, names, "Real", 0.0)

    def get_integer(self, vrs: list[int]) -> list[int]:
        if self._outputs_stale and not self._output_vrs.isdisjoint(vrs):
            self._refresh_outputs()
        d = self.__dict__
        names = self._integer_names
        try:
            return [int(d[names[vr]]) for vr in vrs]
        except (KeyError, TypeError, ValueError, OverflowError):
            return self._get_invalid(vrs, names, "Integer", 0)

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        d = self.__dict__
        names = self._settable_reals
        touches = self._touches
        touched = 0
        try:
            for vr, value in zip(vrs, values):
                d[names[vr]] = value
                touched |= touches[vr]
        except KeyError:
            touched = self._set_invalid(vrs, values, names, "Real")
        if touched:
            self._after_set(touched)

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        d = self.__dict__
        names = self._settable_integers
        touches = self._touches
        touched = 0
        try:
            for vr, value in zip(vrs, values):
                d[names[vr]] = value
                touched |= touches[vr]
        except KeyError:
            touched = self._set_invalid(vrs, values, names, "Integer")
        if touched:
            self._after_set(touched)

    def _after_set(self, touched: int) -> None:
        if touched & _PARAMETER:
            self._params_dirty = True
            if self._mode is _Mode.INITIALIZATION:
                self._needs_initialize = True
        if self._mode is _Mode.INITIALIZATION or self.DIRECT_FEEDTHROUGH:
            self._outputs_stale = True

    def _get_invalid(self, vrs: list[int], names: dict[int, str], type_name: str, default: Any) -> list:
        """Slow path of a getter: log what is wrong, return ``default`` for it."""
        d = self.__dict__
        convert = type(default)
        values, bad = [], []
        for vr in vrs:
            try:
                values.append(convert(d[names[vr]]))
            except (KeyError, TypeError, ValueError, OverflowError):
                values.append(default)
                bad.append(vr if vr not in names else f"{vr} ({names[vr]} = {d.get(names[vr])!r})")
        self._fail_call(f"valueReference(s) {bad} are not readable {type_name} variables of {type(self).__name__}")
        return values

    def _set_invalid(self, vrs: list[int], values: list, names: dict[int, str], type_name: str) -> int:
        touched = 0
        bad = []
        for vr, value in zip(vrs, values):
            if vr in names:
                self.__dict__[names[vr]] = value
                touched |= self._touches[vr]
            else:
                bad.append(vr)
        self._fail_call(f"valueReference(s) {bad} are not settable {type_name} variables "
                        f"(inputs or parameters) of {type(self).__name__}")
        return touched

    def _fail_call(self, message: str) -> None:
        message = f"{self.instance_name}: invalid call at t = {self.time:.9g} s: {message}"
        self._failure = self._failure or message
        self.log(message, Fmi2Status.error)

    # ------------------------------------------------------------------ computing outputs
    def _refresh_outputs(self) -> None:
        """Bring stale outputs up to date before a getter returns them."""
        if self._mode is _Mode.INSTANTIATED:
            return
        self._outputs_stale = False
        if self._failure is not None:
            return
        if self._mode is _Mode.INITIALIZATION:
            if self._needs_initialize:
                self._initialize_block(final=False)
            elif self.DIRECT_FEEDTHROUGH:
                self._compute(final=False)
        else:
            self._compute(final=True)

    def _initialize_block(self, final: bool) -> None:
        d = self.__dict__
        saved = [d[name] for name in self._output_names]
        where = "applying parameters"
        try:
            self.apply_parameters()
            self._params_dirty = False
            where = "initialization"
            self.initialize()
            if self.DIRECT_FEEDTHROUGH:
                where = "computing outputs"
                self.compute_outputs()
            self._check_outputs()
        except Exception as error:  # noqa: BLE001 - an exception here would crash the host
            self._restore_outputs(saved)
            self._report(where, error, final)
        self._needs_initialize = False
        self._outputs_stale = False

    def _compute(self, final: bool) -> None:
        d = self.__dict__
        saved = [d[name] for name in self._output_names]
        try:
            if self._params_dirty:
                self.apply_parameters()
                self._params_dirty = False
            self.compute_outputs()
            self._check_outputs()
        except Exception as error:  # noqa: BLE001 - an exception here would crash the host
            self._restore_outputs(saved)
            self._report("computing outputs", error, final)

    def _check_outputs(self) -> None:
        d = self.__dict__
        names = self._output_names
        if not all(map(math.isfinite, [d[name] for name in names])):
            bad = ", ".join(f"{name} = {d[name]!r}" for name in names if not math.isfinite(d[name]))
            raise NonFiniteOutputError(f"non-finite output(s): {bad}")

    def _restore_outputs(self, saved: list) -> None:
        self.__dict__.update(zip(self._output_names, saved))

    def _report(self, where: str, error: Exception, final: bool) -> None:
        """Log an error of a hook; ``final`` failures fail the instance (see module docstring)."""
        if isinstance(error, MODEL_ERRORS):
            # quadmodel.ModelError keeps the bare text in .message (its str() adds the time).
            detail = getattr(error, "message", None) or str(error) or type(error).__name__
        else:
            detail = "".join(traceback.format_exception(error)).rstrip()
        message = f"{self.instance_name}: {where} failed at t = {self.time:.9g} s: {detail}"
        if final:
            self._failure = message
            self.log(message, Fmi2Status.error)
        else:
            self.log(f"{message} (initialization mode: computed again at exit)", Fmi2Status.warning)

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self) -> dict[str, Any] | None:
        try:
            d = self.__dict__
            attributes, generators = {}, {}
            for name in self.STATE_ATTRIBUTES:
                value = getattr(self, name)
                if isinstance(value, random.Random):
                    generators[name] = value.getstate()
                else:
                    attributes[name] = copy.deepcopy(value)
            return {
                "format": _STATE_FORMAT,
                "model": type(self).__name__,
                "variables": {name: d[name] for name in self._variable_names},
                "attributes": attributes,
                "generators": generators,
                "internal": {
                    "time": self.time, "start_time": self.start_time, "mode": self._mode,
                    "needs_initialize": self._needs_initialize, "outputs_stale": self._outputs_stale,
                    "failure": self._failure,
                },
            }
        except Exception as error:  # noqa: BLE001 - an exception here would crash the host
            self._report("getting the FMU state", error, final=True)
            return None

    def _set_fmu_state(self, state: Any) -> None:
        problem = self._state_problem(state)
        if problem is not None:
            self._fail_call(f"cannot set FMU state: {problem}")
            return
        try:
            d = self.__dict__
            known = set(self._variable_names)
            d.update((name, value) for name, value in state["variables"].items() if name in known)
            for name, value in state["attributes"].items():
                setattr(self, name, copy.deepcopy(value))
            for name, generator_state in state["generators"].items():
                generator = getattr(self, name, None)
                if not isinstance(generator, random.Random):
                    generator = random.Random()
                    setattr(self, name, generator)
                generator.setstate(generator_state)
            internal = state["internal"]
            self.time = internal["time"]
            self.start_time = internal["start_time"]
            self._mode = internal["mode"]
            self._needs_initialize = internal["needs_initialize"]
            self._outputs_stale = internal["outputs_stale"]
            self._failure = internal["failure"]
            # Derived constants are not saved: re-derive them from the restored parameters.
            self._params_dirty = True
        except Exception as error:  # noqa: BLE001 - an exception here would crash the host
            self._report("setting the FMU state", error, final=True)

    def _state_problem(self, state: Any) -> str | None:
        if not isinstance(state, dict):
            return "it is not a state of this FMU (saving it failed?)"
        if "error" in state:
            return state["error"]
        if state.get("format") != _STATE_FORMAT:
            return f"unknown format {state.get('format')!r}"
        if state.get("model") != type(self).__name__:
            return f"it was saved by model {state.get('model')!r}, not {type(self).__name__!r}"
        return None

    @staticmethod
    def _fmu_state_to_bytes(state: Any) -> bytes:
        # The state is pickled: it holds arbitrary deep-copied attributes. Unpickling runs code
        # only from modules the host process already trusts (it runs the FMU in-process).
        try:
            return _STATE_MAGIC + pickle.dumps(state, protocol=4)
        except Exception:  # noqa: BLE001 - static, no logger; the empty state is refused at set
            return b""

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> dict[str, Any]:
        if not data.startswith(_STATE_MAGIC):
            return {"error": "the bytes are not a serialized quadrotor-fmi FMU state"}
        try:
            return pickle.loads(data[len(_STATE_MAGIC):])
        except Exception as error:  # noqa: BLE001 - an exception here would crash the host
            return {"error": f"the serialized FMU state is corrupt ({type(error).__name__}: {error})"}
