"""The FMI status of every call of a run: warnings counted, failures turned into SimulationError.

``StatusCheck`` is the master's handler of what its FMUs say, by return status and by log
message (``orchestrator.fmi.fmu_log`` routes each instance's messages to ``log_message``):

* a Warning status or message is logged with instance and time (the first
  ``slaves.MAX_WARNINGS_LOGGED`` per instance, the rest counted in ``warning_count``);
* a message of status Discard or worse is kept with its instance (``Slave.errors``) and reported
  by the SimulationError of the call that fails, or at the end of the run if no call failed;
  the condition it carries in its FMI log category (``slaves.condition_of_category``) is kept
  with it (``Slave.conditions``) and becomes ``SimulationError.condition``;
* a Discard, Error or Fatal status stops the run with a SimulationError naming instance, call,
  simulation time, status, the FMU's message and condition; the instance's state says which
  FMI calls are still allowed on it (``Slave.close``);
* after a doStep, an FMU's request to end the simulation (``Slave.requested_termination``) is a
  ``Termination``, not a failure.
"""
from __future__ import annotations

import logging
from typing import Callable

from fmpy.fmi1 import FMICallException

from ..core.errors import SimulationError
from .slaves import MAX_WARNINGS_LOGGED, STATUS_NAMES, Slave, SlaveState, Termination, condition_of_category

log = logging.getLogger(__name__)

__all__ = ["StatusCheck"]

_FAILED_STATE = {2: SlaveState.DISCARDED, 4: SlaveState.FATAL}       # else ERROR


class StatusCheck:
    """Checks the status of the FMI calls of one run and handles the FMUs' log messages.

    Parameters
    ----------
    slaves : dict of str to Slave
        The run's instances by name (the dict is kept: instances added later are seen).
    time : callable
        Returns the simulation time of the current communication point, s (for the messages
        and the SimulationError).

    Attributes
    ----------
    warning_count : int
        Warnings seen so far (statuses and log messages), shown or not.
    """

    def __init__(self, slaves: dict[str, Slave], time: Callable[[], float]):
        self.slaves = slaves
        self.time = time
        self.warning_count = 0

    def log_message(self, name: str, status: int, category: str, text: str) -> None:
        """Handle one log message of instance ``name`` (an ``fmi_logging`` handler; never raises).

        Parameters
        ----------
        name : str
            The instance that logged it.
        status : int
            Its FMI status (0 OK .. 4 Fatal).
        category : str
            Its FMI log category (``"logModelError:<condition>"`` carries a condition).
        text : str
            The message.
        """
        try:
            slave = self.slaves.get(name)
            if slave is not None:
                label = slave.api.status_name(status)
            else:
                label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else f"status {status}"
            if status >= 2 and slave is not None:
                # reported once, by the SimulationError of the failing call (or at the end of the run)
                slave.errors.append(f"{text}")
                condition = condition_of_category(category)
                if condition is not None:
                    slave.conditions.append(condition)
                log.debug("%s at t = %.6g s [%s]: %s", name, self.time(), label, text)
                return
            if status == 1:
                self.warning_count += 1
                if slave is not None:
                    slave.messages.append(text)
                    slave.logged += 1
                    if slave.logged > MAX_WARNINGS_LOGGED:
                        if slave.logged == MAX_WARNINGS_LOGGED + 1:
                            log.warning("%s: further FMU warnings are counted, not shown", name)
                        return
            level = logging.DEBUG if status == 0 else logging.WARNING if status == 1 else logging.ERROR
            log.log(level, "%s at t = %.6g s [%s]: %s", name, self.time(), label, text)
        except Exception:   # pragma: no cover - defensive: called from C
            pass

    def report_logged_errors(self) -> None:
        """Log the error messages of FMUs whose calls still returned OK (none of them failed)."""
        for slave in self.slaves.values():
            for text in slave.errors:
                log.error("%s logged an error: %s", slave.name, text)
            slave.errors.clear()
            slave.conditions.clear()

    def _failure(self, slave: Slave, call: str, status_label: str, default: str = "") -> SimulationError:
        """The SimulationError of a failed call, with the messages and condition logged for it."""
        said = " | ".join(slave.errors or slave.messages) or default
        condition = slave.conditions[0] if slave.conditions else None
        slave.errors.clear()
        slave.conditions.clear()
        return SimulationError(slave.name, call, self.time(), status_label, said, condition=condition)

    def check(self, status: int, slave: Slave, call: str) -> None:
        """Handle a non-OK status: log a warning, raise SimulationError for anything worse.

        Parameters
        ----------
        status : int
            What the call returned (non-zero).
        slave : Slave
            The instance called.
        call : str
            The FMI function's name, e.g. ``"fmi2GetReal"``.

        Raises
        ------
        SimulationError
            For Discard, Error and Fatal (the instance's state is set to match).
        """
        api = slave.api
        if status == 1:
            self.warning_count += 1
            slave.logged += 1
            if slave.logged <= MAX_WARNINGS_LOGGED:
                log.warning("%s: %s returned %s at t = %.6g s", slave.name, call, api.status_name(1), self.time())
            return
        slave.state = _FAILED_STATE.get(status, SlaveState.ERROR)
        raise self._failure(slave, call, api.status_name(status))

    def check_step(self, status: int, slave: Slave) -> None:
        """Handle a doStep that returned non-OK or (FMI 3.0) asked to end the simulation.

        Parameters
        ----------
        status : int
            What doStep returned.
        slave : Slave
            The instance stepped.

        Raises
        ------
        Termination
            If the FMU asks to end the simulation (``Slave.requested_termination``).
        SimulationError
            Otherwise as ``check`` does; FMI 3.0 terminateSimulation with Error or Fatal too.
        """
        if status >= 2 or slave.terminate_requested.value:
            end = slave.requested_termination(status)
            if end is not None:
                if status == 2:
                    slave.state = SlaveState.DISCARDED      # terminate and freeInstance are allowed (close)
                raise Termination(slave.name, end)
        if slave.terminate_requested.value:
            label = f"{slave.api.status_name(status)} with terminateSimulation = true"
            if status >= 2:
                slave.state = _FAILED_STATE.get(status, SlaveState.ERROR)
            raise self._failure(slave, slave.api.do_step, label, "the FMU asked to end the simulation")
        self.check(status, slave, slave.api.do_step)

    def call(self, slave: Slave, call: str, function, *args) -> None:
        """Make an initialization-time FMI call through fmpy (which raises on error) and check it.

        Parameters
        ----------
        slave : Slave
            The instance called.
        call : str
            The FMI function's name (for the error).
        function : callable
            The fmpy method or dll function.
        *args
            Its arguments.

        Raises
        ------
        SimulationError
            If it returned Discard, Error or Fatal.
        """
        try:
            status = function(*args)
        except FMICallException as exc:
            status = exc.status
        if status:
            self.check(status, slave, call)
