"""The FMI slave layer: one FMU instance at run time, driven through fmpy's ctypes functions.

"Slave" here names the FMI concept (an FMU instance driven by a master); elsewhere the
project says "instance". Used by every master algorithm (``orchestrator.master.algorithms``) through
``orchestrator.master.runner``; ``orchestrator.fmi.call_status`` checks the status of its calls.
``Slave`` holds the fmpy object, the value references and the preallocated buffers of one
instance, binds the argument packs of the stepping calls once (FMI 2.0 fmi2GetReal /
fmi2SetReal / fmi2DoStep or FMI 3.0 fmi3GetFloat64 / fmi3SetFloat64 / fmi3DoStep, chosen
from the modelDescription's ``fmiVersion``), saves and restores FMU states for the
algorithms that roll back, and ends the instance as the FMI state machine allows, on every
exit path. ``TypedValues`` carries the connected and recorded values of the other FMI types
(Integer, Boolean, String, Enumeration, FMI 3.0 Float32 and Int8 .. UInt64) in their C types;
``Slave.requested_termination`` tells an FMU's request to end the simulation from a failure.
``SimulationError`` is the one error type of a failed FMI call. ``condition_of_category`` reads
the condition of a model error from the FMI log category the project's FMUs give it
(``fmus/fmu_block.py``); ``release_pythonfmu`` is the work-around for pythonfmu's binaries at
process exit, used here and by the cross-tool runners (``orchestrator.studies.interop``).
"""
from __future__ import annotations

import ctypes
import logging
import os
import shutil
import sys
import tempfile
import zipfile
import zlib
from collections import deque
from ctypes import (byref, c_bool, c_char_p, c_double, c_float, c_int, c_int8, c_int16, c_int32, c_int64, c_uint,
                    c_uint8, c_uint16, c_uint32, c_uint64, c_void_p)
from dataclasses import dataclass
from typing import NamedTuple

import fmpy
import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave, fmi3IntermediateUpdateCallback

from . import fmu_log as fmi_logging, fmu_check
from ..core.errors import SimulationError
from .typed_values import TypedValues

log = logging.getLogger(__name__)

STATUS_NAMES = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")
STATUS_NAMES_3 = tuple(name.replace("fmi2", "fmi3") for name in STATUS_NAMES)
MAX_WARNINGS_LOGGED = 5      # per instance and source; the rest are counted

#: The FMI log category prefix with which the project's FMUs carry the condition of a model error
#: (``"logModelError:mu1 <= 0"``); the FMU side is ``CONDITION_CATEGORY`` of ``fmus/fmu_block.py``,
#: which cannot import this package (it runs inside the FMU).
CONDITION_CATEGORY = "logModelError"


def condition_of_category(category: str) -> str | None:
    """The condition a log message's FMI category carries, if it carries one.

    Parameters
    ----------
    category : str
        The category the FMU logged the message with.

    Returns
    -------
    str or None
        ``"mu1 <= 0"`` for the category ``"logModelError:mu1 <= 0"``; None for any other
        category (a foreign FMU's, or a message without a known condition).
    """
    head, sep, condition = (category or "").partition(":")
    if head == CONDITION_CATEGORY and sep and condition.strip():
        return condition.strip()
    return None


_EXTRACTION_PREFIX = "quadrotor-fmi-"
_swept = [False]


def extraction_folder() -> str:
    """A new folder to extract an FMU into, ``<temp>/quadrotor-fmi-<pid>-<random>``.

    The first call of a process also removes the extraction folders that killed runs left
    behind: those named after a process that no longer exists (SIGKILL, a crash: nobody removed
    them).

    Returns
    -------
    str
        The folder (created).
    """
    if not _swept[0]:
        _swept[0] = True
        remove_stale_extractions()
    return tempfile.mkdtemp(prefix=f"{_EXTRACTION_PREFIX}{os.getpid()}-")


def remove_stale_extractions(root: str | None = None) -> list[str]:
    """Remove the ``quadrotor-fmi-<pid>-*`` folders of ``root`` whose process has ended.

    Parameters
    ----------
    root : str, optional
        The folder to look in (default: the temp folder).

    Returns
    -------
    list of str
        The folders removed.
    """
    root = root or tempfile.gettempdir()
    removed = []
    try:
        names = os.listdir(root)
    except OSError:
        return removed
    for name in names:
        if not name.startswith(_EXTRACTION_PREFIX):
            continue
        pid = name[len(_EXTRACTION_PREFIX):].split("-", 1)[0]
        if not pid.isdigit() or _process_exists(int(pid)):
            continue
        path = os.path.join(root, name)
        shutil.rmtree(path, ignore_errors=True)
        if not os.path.exists(path):
            removed.append(path)
    if removed:
        log.info("removed %d extraction folders left by killed runs in %s", len(removed), root)
    return removed


def _process_exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


def forget_resources(unzipdir: str) -> None:
    """Take the extracted FMU's ``resources/`` folder off ``sys.path`` (and the importer cache).

    pythonfmu's binary puts every instance's ``resources/`` on ``sys.path`` and never takes it
    off: a process that flies hundreds of runs (a Dask worker, a notebook) would carry thousands
    of dead entries, scanned by every import. Only entries inside ``unzipdir`` are removed.

    Parameters
    ----------
    unzipdir : str
        The instance's extraction folder.
    """
    root = os.path.join(unzipdir, "")
    stale = [entry for entry in sys.path if isinstance(entry, str) and os.path.join(entry, "").startswith(root)]
    for entry in stale:
        while entry in sys.path:
            sys.path.remove(entry)          # undoes pythonfmu's own addition (tests/test_structure.py)
        sys.path_importer_cache.pop(entry, None)


def release_pythonfmu(dll, generation_tool: str | None = None) -> None:
    """Work around a use-after-free at process exit in pythonfmu 0.7's (and pythonfmu3 0.3's) binaries.

    Their shared library is never unloaded by dlclose, so at exit its static
    ``shared_ptr<PyState>`` is destroyed first and the library destructor then assigns to it
    (``finalizePythonInterpreter``), which corrupts the heap and aborts the process now and
    then ("corrupted double-linked list"). Calling that exported function once the last
    instance of the library is freed, before unloading it, releases the state while it is still
    valid; the destructor then finds it empty. Does nothing if the library has no such symbol.

    Parameters
    ----------
    dll : ctypes.CDLL
        The FMU's loaded shared library (``fmu.dll`` of an fmpy FMU object).
    generation_tool : str, optional
        The modelDescription's ``generationTool``; when given, the call is made only for FMUs
        generated by PythonFMU or pythonfmu3 (the name contains "pythonfmu", as in
        "PythonFMU 0.7.0" or "quadrotor-fmi ... (pythonfmu 0.7.0)").
    """
    if generation_tool is not None and "pythonfmu" not in generation_tool.lower():
        return
    finalize = getattr(dll, "finalizePythonInterpreter", None)
    if finalize is not None:
        finalize.restype = None
        finalize.argtypes = []
        finalize()


class Termination(Exception):
    """An FMU asked to end the simulation (not a failure): FMI 2.0 fmi2DoStep returned fmi2Discard
    with fmi2GetBooleanStatus(fmi2Terminated) true, or FMI 3.0 fmi3DoStep set terminateSimulation.

    Parameters
    ----------
    instance : str
        The instance that asked.
    time : float
        The FMU's last successful time, s (where its outputs stand).
    """

    def __init__(self, instance: str, time: float):
        self.instance, self.time = instance, time
        super().__init__(f"{instance} asked to end the simulation at t = {time:.6g} s")


class StateCalls(NamedTuple):
    """An instance's FMU-state functions (the dll's own), by what they do (``Slave.state_functions``).

    Attributes
    ----------
    get : callable or str
        fmi2GetFMUstate / fmi3GetFMUState, called as ``get(component, byref(slave.fmu_state))``
        (a str in ``_Api.state_names``: the function's name).
    set : callable or str
        fmi2SetFMUstate / fmi3SetFMUState, ``set(component, slave.fmu_state)``.
    free : callable or str
        fmi2FreeFMUstate / fmi3FreeFMUState, ``free(component, byref(slave.fmu_state))``.
    """

    get: object
    set: object
    free: object


@dataclass(frozen=True)
class _Api:
    """The FMI functions one instance is driven with, by FMI version (chosen at load time).

    ``setup_experiment``: FMI 2.0's fmi2SetupExperiment (None for FMI 3.0, whose start and stop
    time go to fmi3EnterInitializationMode); ``state_names``: the FMU-state functions' names, as
    get / set / free.
    """

    fmi: int
    slave_class: type
    instantiate: str
    enter_initialization: str
    exit_initialization: str
    get_real: str                    # reads Real (FMI 2.0) / Float64 (FMI 3.0) values
    set_real: str
    do_step: str
    terminate: str
    free_instance: str
    setters: dict                    # Variable.type -> (setter, ctypes element type)
    with_counts: bool                # FMI 3.0: getters and setters take nValues after the values
    status_names: tuple
    typed: dict                      # Variable.type (not Real) -> (getter, setter, ctypes element type)
    setup_experiment: str | None
    state_names: StateCalls          # of the names

    def status_name(self, status: int) -> str:
        return self.status_names[status] if 0 <= status < len(self.status_names) else f"status {status}"


_FMI2 = _Api(2, FMU2Slave, "fmi2Instantiate", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode",
             "fmi2GetReal", "fmi2SetReal", "fmi2DoStep", "fmi2Terminate", "fmi2FreeInstance",
             {"Real": ("fmi2SetReal", c_double), "Integer": ("fmi2SetInteger", c_int),
              "Enumeration": ("fmi2SetInteger", c_int), "Boolean": ("fmi2SetBoolean", c_int),
              "String": ("fmi2SetString", c_char_p)},
             False, STATUS_NAMES,
             {"Integer": ("fmi2GetInteger", "fmi2SetInteger", c_int),
              "Enumeration": ("fmi2GetInteger", "fmi2SetInteger", c_int),
              "Boolean": ("fmi2GetBoolean", "fmi2SetBoolean", c_int),
              "String": ("fmi2GetString", "fmi2SetString", c_char_p)},
             "fmi2SetupExperiment", StateCalls("fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate"))
_TYPED_3 = {"Integer": ("Int32", c_int32), "Enumeration": ("Int64", c_int64), "Float32": ("Float32", c_float),
            "Int8": ("Int8", c_int8), "UInt8": ("UInt8", c_uint8), "Int16": ("Int16", c_int16),
            "UInt16": ("UInt16", c_uint16), "UInt32": ("UInt32", c_uint32), "Int64": ("Int64", c_int64),
            "UInt64": ("UInt64", c_uint64), "Boolean": ("Boolean", c_bool), "String": ("String", c_char_p)}
_FMI3 = _Api(3, FMU3Slave, "fmi3InstantiateCoSimulation", "fmi3EnterInitializationMode",
             "fmi3ExitInitializationMode", "fmi3GetFloat64", "fmi3SetFloat64", "fmi3DoStep", "fmi3Terminate",
             "fmi3FreeInstance",
             {"Real": ("fmi3SetFloat64", c_double),
              **{kind: (f"fmi3Set{name}", ctype) for kind, (name, ctype) in _TYPED_3.items()}},
             True, STATUS_NAMES_3,
             {kind: (f"fmi3Get{name}", f"fmi3Set{name}", ctype) for kind, (name, ctype) in _TYPED_3.items()},
             None, StateCalls("fmi3GetFMUState", "fmi3SetFMUState", "fmi3FreeFMUState"))
_NO_INTERMEDIATE_UPDATE = fmi3IntermediateUpdateCallback()   # NULL: not used (earlyReturnAllowed false)


def _api_of(model_description) -> _Api:
    version = getattr(model_description, "fmiVersion", None) or "2.0"
    return _FMI3 if version.startswith("3.") else _FMI2


class Slave:
    """One FMU instance at run time: fmpy object, value references, preallocated buffers.

    ``outputs`` are the instance's Real outputs in buffer order: the ``n_connected`` outputs that
    feed other instances first (read after every step), then the ``n_recorded`` ones only
    recorded (read at recording instants), then the rest (read at initialization only). The
    values live in a view into the system-wide output buffer ``y_buffer`` at ``offset``.
    ``multiplier``: the instance is stepped every ``multiplier`` master steps (multi-rate).

    Parameters
    ----------
    name : str
        The instance's name.
    instance : Instance
        Its description in the system (FMU file, modelDescription, variables, values).
    y_buffer : ctypes array of c_double
        The system-wide output buffer.
    offset : int
        Where the instance's outputs start in ``y_buffer``.
    outputs : list of str, optional
        Its Real outputs in buffer order (default: all, in the modelDescription's order).
    n_connected : int, optional
        How many of ``outputs`` (the first) feed an input (default: all).
    n_recorded : int, default 0
        How many after those are only recorded.
    multiplier : int, default 1
        Step every ``multiplier`` master steps.
    """

    def __init__(self, name: str, instance, y_buffer, offset: int, outputs: list[str] | None = None,
                 n_connected: int | None = None, n_recorded: int = 0, multiplier: int = 1):
        self.name = name
        self.instance = instance
        self.api = _api_of(instance.model_description)
        self.unzipdir: str | None = None
        self.fmu: FMU2Slave | FMU3Slave | None = None
        self.environment: int | None = None            # FMI 3.0 instanceEnvironment token (fmi_logging)
        self.state = "new"   # new -> instantiated -> initialized -> terminated | discarded | error | fatal
        outputs = list(instance.real_outputs if outputs is None else outputs)
        self.output_names = outputs
        self.offset = offset
        self.n_out = len(outputs)
        self.n_connected = self.n_out if n_connected is None else n_connected
        self.n_recorded = n_recorded
        self.multiplier = multiplier
        self.out_vr = (c_uint * max(1, self.n_out))(*[instance.variables[o].value_reference for o in outputs])
        # a view into the system-wide output buffer: getReal writes straight into it
        if self.n_out:
            self.out_values = (c_double * self.n_out).from_buffer(y_buffer, offset * ctypes.sizeof(c_double))
        else:
            self.out_values = (c_double * 1)()
        self.n_in = 0
        self.in_vr = (c_uint * 1)()
        self.in_values = (c_double * 1)()
        self.in_np = np.zeros(0)
        self.in_src = np.zeros(0, dtype=np.intp)
        # non-Real connections (empty for a Real-only system, which then runs exactly as before)
        self.typed_outputs: list[TypedValues] = []     # read after each step if any feeds an input
        self.typed_connected = False                   # some typed output feeds an input
        self.typed_inputs: list[TypedValues] = []
        # fmi3DoStep's output flags; terminate_requested is never set for FMI 2.0 (one loop for both)
        self.event_needed, self.terminate_requested, self.early_return = c_bool(), c_bool(), c_bool()
        self.last_successful_time = c_double()
        self.messages: deque[str] = deque(maxlen=5)    # recent warning messages of the FMU
        self.errors: list[str] = []                    # error messages not yet reported
        self.conditions: list[str] = []                # their conditions (CONDITION_CATEGORY)
        self.logged = 0
        self.set_args: tuple = ()
        self.get_args: tuple = ()          # every output (initialization)
        self.get_connected_args: tuple = ()
        self.get_recorded_args: tuple = ()
        self.step_tail: tuple = ()
        self.fmu_state = c_void_p()        # the saved FMU state (fmi2FMUstate / fmi3FMUState), or NULL
        cs = getattr(instance.model_description, "coSimulation", None)
        self.can_get_and_set_state = bool(getattr(cs, "canGetAndSetFMUstate", False))
        self.can_vary_step = bool(getattr(cs, "canHandleVariableCommunicationStepSize", False))

    def connect_inputs(self, inputs: list[str], sources: list[int]) -> None:
        """Set up the Real inputs and where their values come from.

        Parameters
        ----------
        inputs : list of str
            The connected Real inputs.
        sources : list of int
            Per input, the slot of its source output in the output buffer.
        """
        self.n_in = len(inputs)
        self.in_vr = (c_uint * max(1, self.n_in))(*[self.instance.variables[i].value_reference for i in inputs])
        self.in_values = (c_double * max(1, self.n_in))()
        self.in_np = np.frombuffer(self.in_values, dtype=np.float64, count=self.n_in)
        self.in_src = np.array(sources, dtype=np.intp)

    def add_typed_outputs(self, names_by_type: dict[str, list[str]], connected: bool) -> dict:
        """Set up the non-Real outputs the master reads (connected or recorded), one ``TypedValues`` per type.

        Parameters
        ----------
        names_by_type : dict of str to list of str
            The outputs, by FMI type.
        connected : bool
            Some of them feed an input (then they are read after every step).

        Returns
        -------
        dict
            ``{name: (TypedValues, position)}``.
        """
        where = {}
        for kind, names in names_by_type.items():
            port = TypedValues(self, kind, names, setting=False)
            self.typed_outputs.append(port)
            where.update({name: (port, j) for j, name in enumerate(names)})
        self.typed_connected = connected and bool(self.typed_outputs)
        return where

    def connect_typed_inputs(self, kind: str, names: list[str], sources: list[tuple[TypedValues, int]]) -> None:
        """Set up the connected inputs of one non-Real type.

        Parameters
        ----------
        kind : str
            Their FMI type.
        names : list of str
            The inputs.
        sources : list of tuple
            Per input, the ``(TypedValues, position)`` of its source output.
        """
        port = TypedValues(self, kind, names, setting=True)
        port.sources = list(sources)
        self.typed_inputs.append(port)

    def load(self) -> None:
        """Extract the FMU and load its shared library (raises what fmpy raises).

        The archive is extracted into a fresh ``quadrotor-fmi-<pid>-*`` folder of the temp folder
        (``extraction_folder``); a broken archive (a damaged member, an unsupported compression)
        raises ``fmu_check.BrokenFmu`` and leaves no partial extraction.
        """
        md = self.instance.model_description
        fmu_check.check_before_load(self.instance.fmu, md)      # GUID, binary, pythonfmu resources
        folder = extraction_folder()
        try:
            fmpy.extract(str(self.instance.fmu), unzipdir=folder)
        except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, ValueError) as exc:
            shutil.rmtree(folder, ignore_errors=True)
            raise fmu_check.BrokenFmu(f"{self.instance.fmu}: the archive cannot be extracted: {exc}") from None
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)
            raise
        self.unzipdir = folder
        with fmu_check.kept_working_directory():                 # fmpy does not chdir back on failure
            self.fmu = self.api.slave_class(guid=md.guid, unzipDirectory=self.unzipdir,
                                            modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)

    def instantiate(self) -> None:
        """Instantiate with logging on, through the process-wide callbacks of ``fmi_logging``;
        raises if the FMU returns NULL. Logging is on for every category: restricting it to the
        logStatus* categories drops pythonfmu's fatal messages (which come without a category)."""
        fmu = self.fmu
        if self.api.fmi == 2:
            fmu.instantiate(callbacks=fmi_logging.callbacks(), loggingOn=True)
            return
        # not FMU3Slave.instantiate: it passes no instanceEnvironment and a callback owned by fmu
        self.environment = fmi_logging.environment(self.name)
        fmu.logMessage, fmu.intermediateUpdate = fmi_logging.LOG_MESSAGE_3, _NO_INTERMEDIATE_UPDATE
        resources = os.path.join(self.unzipdir, "resources") + os.path.sep     # as fmpy passes it
        fmu.component = fmu.fmi3InstantiateCoSimulation(
            self.name.encode(), self.instance.model_description.guid.encode(), resources.encode(),
            False, True, False, False, (c_uint * 0)(), 0,      # visible, loggingOn, eventModeUsed, earlyReturnAllowed
            self.environment, fmi_logging.LOG_MESSAGE_3, _NO_INTERMEDIATE_UPDATE)
        if not fmu.component:
            fmu.component = None
            raise RuntimeError("fmi3InstantiateCoSimulation returned NULL")

    def bind(self) -> None:
        """The argument packs of the stepping calls, fixed once the instance exists:
        ``set_real(*set_args)``, ``get_real(*get_args)`` (also ``get_connected_args``,
        ``get_recorded_args``: the two leading segments of the outputs),
        ``do_step(component, t, h, *step_tail)``."""
        c = self.fmu.component
        counts = self.api.with_counts
        n_c, n_r = self.n_connected, self.n_recorded

        def getter(first: int, n: int) -> tuple:
            vr = (c_uint * max(1, n)).from_buffer(self.out_vr, first * ctypes.sizeof(c_uint)) if n else self.out_vr
            values = (c_double * max(1, n)).from_buffer(self.out_values, first * ctypes.sizeof(c_double)) \
                if n else self.out_values
            return (c, vr, n, values, n) if counts else (c, vr, n, values)

        for port in self.typed_outputs + self.typed_inputs:
            port.bind(self.fmu, counts)
        self.get_args = getter(0, self.n_out)
        self.get_connected_args = getter(0, n_c)
        self.get_recorded_args = getter(n_c, n_r)
        if counts:
            self.set_args = (c, self.in_vr, self.n_in, self.in_values, self.n_in)
            self.step_tail = (True, byref(self.event_needed), byref(self.terminate_requested),
                              byref(self.early_return), byref(self.last_successful_time))
        else:
            self.set_args = (c, self.in_vr, self.n_in, self.in_values)
            self.step_tail = (1,)      # noSetFMUStatePriorToCurrentPoint

    def requested_termination(self, status: int) -> float | None:
        """After a doStep that returned ``status`` (not OK, or FMI 3.0 with terminateSimulation set):
        the FMU's last successful time if it asks to end the simulation, else None.

        FMI 2.0: only after fmi2Discard, and only if the FMU has
        fmi2GetBooleanStatus(fmi2Terminated) and fmi2GetRealStatus(fmi2LastSuccessfulTime) and both
        return fmi2OK with terminated true. FMI 3.0: terminateSimulation = true with
        fmi3OK, fmi3Warning or fmi3Discard, and lastSuccessfulTime from the same call.

        Not if the FMU logged an error (a message with status Discard or worse) that is not reported
        yet: that is a model error, not a request. FMUs made with pythonfmu (cppfmu) need this: their
        do_step returning False gives fmi2Discard with fmi2Terminated always true, and the project's
        FMUs report model errors that way, with a message. What the FMU logs while being asked is
        dropped, so a plain Discard is reported exactly as before.

        Parameters
        ----------
        status : int
            What doStep returned.

        Returns
        -------
        float or None
            The FMU's last successful time, s, if it asks to end the simulation, else None.
        """
        if self.errors:
            return None
        if self.api.fmi == 3:
            if self.terminate_requested.value and status <= 2:
                return float(self.last_successful_time.value)
            return None
        if status != 2:
            return None
        dll, c = self.fmu.dll, self.fmu.component
        get_boolean = getattr(dll, "fmi2GetBooleanStatus", None)
        get_real = getattr(dll, "fmi2GetRealStatus", None)
        if get_boolean is None or get_real is None:
            return None
        errors, conditions, messages = list(self.errors), list(self.conditions), list(self.messages)
        terminated, last = c_int(), c_double()
        try:
            get_boolean.argtypes, get_boolean.restype = [c_void_p, c_int, ctypes.POINTER(c_int)], c_int
            get_real.argtypes, get_real.restype = [c_void_p, c_int, ctypes.POINTER(c_double)], c_int
            if get_boolean(c, 3, byref(terminated)) != 0 or not terminated.value:   # fmi2Terminated = 3
                return None
            if get_real(c, 2, byref(last)) != 0:                                    # fmi2LastSuccessfulTime = 2
                return None
            return float(last.value)
        finally:
            self.errors[:] = errors
            self.conditions[:] = conditions
            self.messages.clear()
            self.messages.extend(messages)

    def state_functions(self) -> StateCalls:
        """The dll's fmi2GetFMUstate / fmi2SetFMUstate / fmi2FreeFMUstate (FMI 3.0: fmi3*FMUState).

        Returns
        -------
        StateCalls
            ``get``, ``set`` and ``free`` (names in ``api.state_names``).
        """
        dll = self.fmu.dll
        return StateCalls(*(getattr(dll, n) for n in self.api.state_names))

    def initialization_calls(self, start_time: float, stop_time: float) -> list[tuple]:
        """The calls that start initialization mode: FMI 2.0 fmi2SetupExperiment and
        fmi2EnterInitializationMode, FMI 3.0 fmi3EnterInitializationMode with the times.

        Parameters
        ----------
        start_time, stop_time : float
            The experiment's, s (no tolerance is given).

        Returns
        -------
        list of tuple
            ``(name, fmpy function, arguments)`` per call, in order.
        """
        fmu, api = self.fmu, self.api
        if api.setup_experiment is not None:      # (toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime)
            return [(api.setup_experiment, getattr(fmu, api.setup_experiment),
                     (fmu.component, 0, 0.0, start_time, 1, stop_time)),
                    (api.enter_initialization, getattr(fmu, api.enter_initialization), (fmu.component,))]
        return [(api.enter_initialization, getattr(fmu, api.enter_initialization),
                 (fmu.component, False, 0.0, start_time, True, stop_time))]

    def free_fmu_state(self) -> None:
        """Free the saved FMU state, if any (never raises)."""
        if self.fmu_state and self.fmu is not None and self.fmu.component is not None:
            try:
                self.state_functions().free(self.fmu.component, byref(self.fmu_state))
            except Exception as exc:       # noqa: BLE001 - cleanup goes on
                log.warning("%s: freeing the FMU state failed: %s", self.name, exc)
        self.fmu_state = c_void_p()

    def close(self) -> None:
        """End the instance as the FMI state machine allows, remove the extracted folder; never raises.

        Step mode or after Discard: terminate, then freeInstance. After Error: freeInstance
        only. After Fatal no function of the instance may be called at all, so the instance is
        left as it is (for pythonfmu and pythonfmu3, freeing it then would release its Python
        objects a second time and corrupt the interpreter). The same for FMI 2.0 and 3.0.
        """
        fmu, api = self.fmu, self.api
        tool = getattr(self.instance.model_description, "generationTool", None) or ""
        try:
            if fmu is None:
                pass
            elif self.state == "fatal":
                release_pythonfmu(fmu.dll, tool)
            else:
                if fmu.component is not None:
                    if self.state != "error":
                        self.free_fmu_state()
                    if self.state in ("initialized", "discarded"):
                        try:
                            status = getattr(fmu, api.terminate)(fmu.component)
                            if status == 1:
                                log.warning("%s: %s returned %s", self.name, api.terminate, api.status_name(1))
                        except FMICallException as exc:
                            log.warning("%s: %s failed: %s", self.name, api.terminate, exc)
                        self.state = "terminated"
                    getattr(fmu, api.free_instance)(fmu.component)
                    fmu.component = None
                release_pythonfmu(fmu.dll, tool)
                fmu.freeLibrary()
        except Exception as exc:       # cleanup must go on for the other instances
            log.warning("%s: freeing the instance failed: %s", self.name, exc)
        finally:
            self.fmu = None
            fmi_logging.release_environment(self.environment)
            self.environment = None
            if self.unzipdir is not None:
                forget_resources(self.unzipdir)
                shutil.rmtree(self.unzipdir, ignore_errors=True)
                self.unzipdir = None


