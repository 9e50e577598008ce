"""The FMI-version-independent core of :class:`QuadFmuSlave` (``fmu_support.py``, FMI 2.0 on
pythonfmu 0.7, and ``fmu_support3.py``, FMI 3.0 on pythonfmu3 0.3).

:class:`FmuBlock` is a mixin placed before pythonfmu's ``Fmi2Slave`` / pythonfmu3's
``Fmi3Slave`` in the bases of each ``QuadFmuSlave``. It holds what both versions do alike:
the declaration bookkeeping, the hooks a block implements, the lazy re-derivation after a
parameter change and the lazy refresh of feedthrough outputs, the output checks, the failure
handling (no FMI callback ever raises: see the support modules' docstrings for why) and the
FMU state (capture, restore, serialization).

What each support module keeps: the variable classes and enums of its pythonfmu, ``real`` /
``integer`` / ``_declare``, ``do_step`` (its return convention; FMI 3's first-step start
time), ``setup_experiment``, and the FMI getter/setter names, bound to this class's
``_get_reals`` ... ``_set_integers`` by plain class attribute assignment (``get_real =
FmuBlock._get_reals``), so a getter call costs what it did before. A support class also sets
the class attributes below marked "set by the support class".

This module imports no FMI package; build_fmus.py ships it into every FMU (both versions)
as ``qfmi_<Name>_<hash8>_fmu_block`` and rewrites the support module's import of it.
"""
from __future__ import annotations

import copy
import enum
import math
import pickle
import random
import traceback
from abc import ABC, abstractmethod
from operator import itemgetter
from typing import Any

CAUSALITIES = ("input", "output", "parameter", "local")

# Bits of what a setter call touched.
_INPUT = 1
_PARAMETER = 2


class Mode(enum.Enum):
    """The states of the FMI co-simulation state machine that matter here."""

    INSTANTIATED = "instantiated"
    INITIALIZATION = "initialization"
    STEPPING = "stepping"


class ParameterError(ValueError):
    """A parameter value the block cannot work with (raised from ``apply_parameters``)."""


# Errors a block raises on purpose (quadmodel.ModelError is an ArithmeticError) are reported
# by their message; any other exception, a ValueError from a math domain error included, also
# with its traceback, which says where it happened.
MODEL_ERRORS = (ArithmeticError, ParameterError)

#: FMI log category of the error message of a failure whose condition is known (an exception
#: with a non-empty ``condition`` attribute, such as ``quadmodel.ModelError``): the category is
#: ``"<CONDITION_CATEGORY>:<condition>"``, e.g. ``"logModelError:mu1 <= 0"``. The importer reads
#: the condition from the category (``orchestrator.fmi.slaves.condition_of_category``), never from
#: the message text. A category outside the modelDescription's LogCategories is allowed by
#: FMI 2.0 and 3.0 (they define only the declared ones).
CONDITION_CATEGORY = "logModelError"


class NonFiniteOutputError(ArithmeticError):
    """An output became NaN or infinite.

    Attributes
    ----------
    condition : str
        ``"non-finite output"``, the condition reported with the error (``CONDITION_CATEGORY``).
    """

    condition = "non-finite output"


class FmuBlock(ABC):
    """FMI-independent part of ``QuadFmuSlave`` (see the module docstring).

    Must come before the pythonfmu slave class in the bases; its ``__init__`` passes the
    keyword arguments on to it.

    Parameters
    ----------
    **kwargs
        pythonfmu's slave arguments (``instance_name``, ``resources``, ...), passed on.
    """

    DIRECT_FEEDTHROUGH: bool = False
    STATE_ATTRIBUTES: tuple[str, ...] = ()

    # Set by the support class.
    _REAL_TYPE: str = "Real"                  # type names in error messages
    _INTEGER_TYPE: str = "Integer"
    _DO_STEP_NAME: str = "fmiDoStep"
    _STEP_DISCARD: Any = False                # what a refused do_step returns
    _LOG_ERROR: Any = None                    # the log statuses error and warning
    _LOG_WARNING: Any = None
    _STATE_FORMAT: str = ""
    _STATE_MAGIC: bytes = b""
    #: (key in the saved state's "internal" dict, attribute), in save/restore order.
    _INTERNAL_STATE: tuple[tuple[str, str], ...] = (
        ("time", "time"), ("start_time", "start_time"), ("mode", "_mode"),
        ("needs_initialize", "_needs_initialize"), ("outputs_stale", "_outputs_stale"),
        ("failure", "_failure"),
    )

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.start_time = 0.0
        self.time = 0.0
        # Look-up tables filled by real()/integer(), so that no call searches by string.
        self._real_names: dict[int, str] = {}          # every Real/Float64: vr -> attribute
        self._integer_names: dict[int, str] = {}       # every Integer/Int32: vr -> attribute
        self._settable_reals: dict[int, str] = {}      # inputs and parameters only
        self._settable_integers: dict[int, str] = {}
        self._touches: dict[int, int] = {}             # vr -> _INPUT or _PARAMETER
        self._output_vrs: set[int] = set()
        self._input_vrs: set[int] = set()
        self._output_names: list[str] = []             # Real and Integer outputs, in vr order
        self._variable_names: list[str] = []           # the block's variables, in vr order
        # getters of the output and variable values from self.__dict__, as tuples (C speed)
        self._output_values = _values_getter(())
        self._variable_values = _values_getter(())
        self._parameter_names: list[str] = []
        self._parameter_values = _values_getter(())
        self._mode = Mode.INSTANTIATED
        self._params_dirty = True
        self._needs_initialize = True
        self._outputs_stale = False
        self._failure: str | None = None

    # ------------------------------------------------------------------ declaration
    def _check_declaration(self, name: str, causality: str) -> None:
        if causality not in CAUSALITIES:
            raise ValueError(f"{type(self).__name__}.{name}: causality {causality!r} is not one of {CAUSALITIES}")
        if not name.isidentifier():
            raise ValueError(f"{type(self).__name__}: variable name {name!r} is not a Python identifier")
        if name in self.__dict__ or hasattr(type(self), name):
            raise ValueError(f"{type(self).__name__}: variable name {name!r} is already an attribute "
                             "(declared twice, or reserved by the base class)")

    def _record_declaration(self, vr: int, name: str, causality: str, is_real: bool) -> None:
        (self._real_names if is_real else self._integer_names)[vr] = name
        self._variable_names.append(name)
        if causality in ("input", "parameter"):
            (self._settable_reals if is_real else self._settable_integers)[vr] = name
            self._touches[vr] = _INPUT if causality == "input" else _PARAMETER
            if causality == "input":
                self._input_vrs.add(vr)
            if causality == "parameter":
                self._parameter_names.append(name)
                self._parameter_values = _values_getter(self._parameter_names)
        elif causality == "output":
            self._output_vrs.add(vr)
            self._output_names.append(name)
        self._output_values = _values_getter(self._output_names)
        self._variable_values = _values_getter(self._variable_names)

    def parameter_error(self, message: str) -> ParameterError:
        """Return the exception for ``apply_parameters`` to raise on an invalid parameter.

        Parameters
        ----------
        message : str
            What is wrong, naming the parameter and its value.

        Returns
        -------
        ParameterError
            The exception (logged by its message, without a traceback).
        """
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

        Called at exit_initialization_mode, in initialization mode whenever an output is read
        after a parameter was set, and (FMI 3.0) at the first step when that starts at another
        time than assumed (fmu_support3 docstring), so it must be idempotent. Default: nothing
        to set.
        """

    def compute_outputs(self) -> None:
        """Direct-feedthrough blocks: set the outputs from the current inputs, states and
        ``self.time``. Called lazily by the output getters after inputs or parameters changed
        and after each step."""

    @abstractmethod
    def step(self, t: float, h: float) -> None:
        """Advance the internal states over [t, t + h] with the inputs held.

        A block without direct feedthrough also sets its outputs at t + h. Raising
        ``quadmodel.ModelError`` (with its ``condition``) fails the instance with that condition.

        Parameters
        ----------
        t : float
            The communication point, s.
        h : float
            The communication step, s.
        """

    # ------------------------------------------------------------------ FMI: mode changes
    def enter_initialization_mode(self) -> None:
        """FMI enterInitializationMode: parameters and inputs may be set, outputs are computed anew."""
        self._mode = Mode.INITIALIZATION
        self._needs_initialize = True
        self._outputs_stale = True

    def exit_initialization_mode(self) -> None:
        """FMI exitInitializationMode: derive, initialize and check the outputs; step mode from now."""
        self._initialize_block(final=True)
        self._mode = Mode.STEPPING

    def _refuse_step(self, current_time: float) -> Any:
        if self._failure is not None:
            reason = (f"the instance failed earlier ({self._failure}); set an FMU state saved "
                      "before the failure, or reset the instance")
        else:
            reason = f"{self._DO_STEP_NAME} called in {self._mode.value} mode"
        self.log(f"{self.instance_name}: step at t = {current_time:.9g} s refused: {reason}", self._LOG_ERROR)
        return self._STEP_DISCARD

    # ------------------------------------------------------------------ FMI: getters and setters
    # The support class binds its FMI names to these (get_real = FmuBlock._get_reals, ...).
    def _get_reals(self, vrs: list[int]) -> list[float]:
        if self._outputs_stale and not self._output_vrs.isdisjoint(vrs):
            self._refresh_outputs()
        names = self._real_names
        try:
            # map, not a comprehension: the look-ups run in C (this is called every step)
            return list(map(self.__dict__.__getitem__, map(names.__getitem__, vrs)))
        except KeyError:
            return self._get_invalid(vrs, names, self._REAL_TYPE, 0.0)

    def _get_integers(self, vrs: list[int]) -> list[int]:
        if self._outputs_stale and not self._output_vrs.isdisjoint(vrs):
            self._refresh_outputs()
        d = self.__dict__
        names = self._integer_names
        try:
            return [int(d[names[vr]]) for vr in vrs]
        except (KeyError, TypeError, ValueError, OverflowError):
            return self._get_invalid(vrs, names, self._INTEGER_TYPE, 0)

    def _set_reals(self, vrs: list[int], values: list[float]) -> None:
        names = self._settable_reals
        try:
            keys = list(map(names.__getitem__, vrs))
        except KeyError:
            touched = self._set_invalid(vrs, values, names, self._REAL_TYPE)
        else:
            self.__dict__.update(zip(keys, values))
            # the common call sets inputs only: one C-level subset test instead of a loop
            touched = _INPUT if self._input_vrs.issuperset(vrs) else self._touched(vrs)
        if touched:
            self._after_set(touched)

    def _touched(self, vrs) -> int:
        touched = 0
        for vr in vrs:
            touched |= self._touches[vr]
        return touched

    def _set_integers(self, vrs: list[int], values: list[int]) -> None:
        d = self.__dict__
        names = self._settable_integers
        touches = self._touches
        touched = 0
        try:
            for vr, value in zip(vrs, values):
                d[names[vr]] = value
                touched |= touches[vr]
        except KeyError:
            touched = self._set_invalid(vrs, values, names, self._INTEGER_TYPE)
        if touched:
            self._after_set(touched)

    def _after_set(self, touched: int) -> None:
        if touched & _PARAMETER:
            self._params_dirty = True
            if self._mode is Mode.INITIALIZATION:
                self._needs_initialize = True
        if self._mode is Mode.INITIALIZATION or self.DIRECT_FEEDTHROUGH:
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
        self.log(message, self._LOG_ERROR)

    # ------------------------------------------------------------------ computing outputs
    def _refresh_outputs(self) -> None:
        """Bring stale outputs up to date before a getter returns them."""
        if self._mode is Mode.INSTANTIATED:
            return
        self._outputs_stale = False
        if self._failure is not None:
            return
        if self._mode is Mode.INITIALIZATION:
            if self._needs_initialize:
                self._initialize_block(final=False)
            elif self.DIRECT_FEEDTHROUGH:
                self._compute(final=False)
        else:
            self._compute(final=True)

    def _initialize_block(self, final: bool) -> None:
        saved = self._output_values(self.__dict__)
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
        saved = self._output_values(self.__dict__)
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
        # A sum of finite values is finite unless it overflows, so one sum checks them all; only
        # a non-finite sum needs the element-wise look (which also clears an overflow).
        d = self.__dict__
        try:
            if math.isfinite(sum(self._output_values(d))):
                return
        except TypeError:      # a non-number among the outputs: let the element-wise check name it
            pass
        names = self._output_names
        if not all(map(math.isfinite, [d[name] for name in names])):
            bad = ", ".join(f"{name} = {d[name]!r}" for name in names if not math.isfinite(d[name]))
            raise NonFiniteOutputError(f"non-finite output(s): {bad}")

    def _restore_outputs(self, saved: list) -> None:
        self.__dict__.update(zip(self._output_names, saved))

    def _report(self, where: str, error: Exception, final: bool) -> None:
        """Log an error of a hook; ``final`` failures fail the instance (see the support modules).

        The error's condition (``ModelError.condition``, ``NonFiniteOutputError.condition``)
        travels as the FMI log category of a final failure (``CONDITION_CATEGORY``).
        """
        condition = ""
        if isinstance(error, MODEL_ERRORS):
            # quadmodel.ModelError keeps the bare text in .message (its str() adds the time).
            detail = getattr(error, "message", None) or str(error) or type(error).__name__
            condition = getattr(error, "condition", "") or ""
        else:
            detail = "".join(traceback.format_exception(error)).rstrip()
        message = f"{self.instance_name}: {where} failed at t = {self.time:.9g} s: {detail}"
        if final:
            self._failure = message
            self.log(message, self._LOG_ERROR, condition_category(condition))
        else:
            self.log(f"{message} (initialization mode: computed again at exit)", self._LOG_WARNING)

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
                    attributes[name] = _copy(value)
            return {
                "format": self._STATE_FORMAT,
                "model": type(self).__name__,
                "names": self._variable_names,
                "values": self._variable_values(d),
                "attributes": attributes,
                "generators": generators,
                "internal": {key: getattr(self, attribute) for key, attribute in self._INTERNAL_STATE},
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
            names = state["names"]
            if names is not self._variable_names and names != self._variable_names:
                raise ValueError("the state's variables are not this FMU's (saved by another build?)")
            parameters = self._parameter_values(d)
            d.update(zip(names, state["values"]))
            for name, value in state["attributes"].items():
                setattr(self, name, _copy(value))
            for name, generator_state in state["generators"].items():
                generator = getattr(self, name, None)
                if not isinstance(generator, random.Random):
                    generator = random.Random()
                    setattr(self, name, generator)
                generator.setstate(generator_state)
            internal = state["internal"]
            for key, attribute in self._INTERNAL_STATE:
                setattr(self, attribute, internal[key])
            # Derived constants are not saved: re-derive them if the restored parameters differ
            # (apply_parameters derives from the parameters only; a pending change stays pending).
            if self._parameter_values(d) != parameters:
                self._params_dirty = True
        except Exception as error:  # noqa: BLE001 - an exception here would crash the host
            self._report("setting the FMU state", error, final=True)

    def _state_problem(self, state: Any) -> str | None:
        if not isinstance(state, dict):
            return "it is not a state of this FMU (saving it failed?)"
        if "error" in state:
            return state["error"]
        if state.get("format") != self._STATE_FORMAT:
            return f"unknown format {state.get('format')!r}"
        if state.get("model") != type(self).__name__:
            return f"it was saved by model {state.get('model')!r}, not {type(self).__name__!r}"
        return None

    # pythonfmu's slaves declare these two static; a classmethod is called the same way (on the
    # class or an instance, with the state or the bytes only) and reads the class's magic.
    @classmethod
    def _fmu_state_to_bytes(cls, state: Any) -> bytes:
        # The state is pickled: it holds arbitrary deep-copied attributes. Unpickling runs code
        # only from modules the host process already trusts (it runs the FMU in-process).
        try:
            return cls._STATE_MAGIC + pickle.dumps(state, protocol=4)
        except Exception:  # noqa: BLE001 - no logger here; the empty state is refused at set
            return b""

    @classmethod
    def _fmu_state_from_bytes(cls, data: bytes) -> dict[str, Any]:
        if not data.startswith(cls._STATE_MAGIC):
            return {"error": "the bytes are not a serialized quadrotor-fmi FMU state"}
        try:
            return pickle.loads(data[len(cls._STATE_MAGIC):])
        except Exception as error:  # noqa: BLE001 - an exception here would crash the host
            return {"error": f"the serialized FMU state is corrupt ({type(error).__name__}: {error})"}


def condition_category(condition: str) -> str | None:
    """The FMI log category that carries ``condition`` (None, the status's default, for none).

    Parameters
    ----------
    condition : str
        Short name of the violated condition, e.g. ``"mu1 <= 0"``; empty if unknown.

    Returns
    -------
    str or None
        ``"<CONDITION_CATEGORY>:<condition>"``, or None when ``condition`` is empty.
    """
    return f"{CONDITION_CATEGORY}:{condition}" if condition else None


def _values_getter(names):
    """``f(d)``: the values of ``names`` in the dict d, as a tuple (also for one name, or none)."""
    names = tuple(names)
    if len(names) > 1:
        return itemgetter(*names)
    if len(names) == 1:
        one = itemgetter(names[0])
        return lambda d: (one(d),)
    return lambda d: ()


_IMMUTABLE = (float, int, bool, str, bytes, type(None))


def _copy(value):
    """A deep copy, fast for what FMU states hold (floats, and lists and tuples of them)."""
    kind = type(value)
    if kind in _IMMUTABLE:
        return value
    if kind is list or kind is tuple:
        if all(type(v) is float for v in value):
            return value[:] if kind is list else value
        items = [_copy(v) for v in value]
        return items if kind is list else tuple(items)
    return copy.deepcopy(value)
