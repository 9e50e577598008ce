"""The errors the project raises on purpose, under one base ``OrchestratorError``.

The lowest layer: the system readers, the FMI layer, the cross-tool runners and the
FMU build all raise these, and the command line turns any of them into a one-line message
(exit status 2 for a configuration, 1 for the rest) instead of a traceback.

* ``ConfigurationError``: a scenario, an SSP archive or an override that cannot run; it
  lists every ``Problem`` found, each naming its file, instance and variable.
* ``SimulationError``: an FMU failed during a run; the results recorded so far travel with it.
* ``ToolError``: another FMI tool (libcosim, ecos, fmpy.ssp) failed or did not apply the
  parameters it was given.
* ``BuildError``: an FMU cannot be built from its sources.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Iterable

if TYPE_CHECKING:                       # only for the annotation; recorder imports nothing of ours
    from ..results.recorder import Results

__all__ = ["OrchestratorError", "Problem", "ConfigurationError", "SimulationError", "ToolError", "BuildError"]


class OrchestratorError(Exception):
    """Base of every error the project raises on purpose (not a bug)."""


@dataclass(frozen=True)
class Problem:
    """One configuration problem, with where it is.

    Parameters
    ----------
    message : str
        What is wrong, e.g. ``"unknown parameter 'eps3'"``.
    file : pathlib.Path, optional
        The scenario, SSP or modelDescription file at fault.
    instance : str, optional
        The instance at fault.
    variable : str, optional
        The variable (parameter, input, output) of ``instance`` at fault.
    """

    message: str
    file: Path | None = None
    instance: str | None = None
    variable: str | None = None

    def __str__(self) -> str:
        return self.describe(with_file=True)

    def describe(self, with_file: bool = True) -> str:
        """The problem as one line, ``"file: instance.variable: message"``.

        Parameters
        ----------
        with_file : bool, default True
            Start with the file's name (when there is one).

        Returns
        -------
        str
            The line.
        """
        where = []
        if with_file and self.file is not None:
            where.append(self.file.name)
        if self.instance is not None:
            where.append(self.instance if self.variable is None else f"{self.instance}.{self.variable}")
        return ": ".join(where + [self.message])


class ConfigurationError(OrchestratorError):
    """A scenario (or an override of it) that cannot run.

    Parameters
    ----------
    problems : Problem, str or iterable of Problem
        Everything found wrong; a string is one problem in ``file``.
    file : pathlib.Path, optional
        The file the problems are in (default: that of the first problem).

    Attributes
    ----------
    problems : list of Problem
        All problems found, in the order found.
    file, instance, variable
        Where the first problem is.
    """

    def __init__(self, problems: Iterable[Problem] | Problem | str, file: Path | None = None):
        if isinstance(problems, str):
            problems = [Problem(problems, file)]
        elif isinstance(problems, Problem):
            problems = [problems]
        self.problems: list[Problem] = list(problems)
        first = self.problems[0] if self.problems else Problem("invalid configuration", file)
        self.file = first.file if file is None else file
        self.instance = first.instance
        self.variable = first.variable
        super().__init__(self._text())

    def _text(self) -> str:
        if len(self.problems) == 1:
            return str(self.problems[0])
        head = f"{len(self.problems)} problems" + (f" in {self.file.name}" if self.file else "")
        return head + ":\n" + "\n".join(f"  - {p.describe(p.file != self.file)}" for p in self.problems)


class SimulationError(OrchestratorError):
    """An FMU failed during a run.

    Parameters
    ----------
    instance : str
        The instance whose FMU failed.
    call : str
        The FMI function that failed, e.g. ``"fmi2DoStep"``.
    time : float or None
        The communication point, s (None before the first step).
    status : str
        The FMI status name, e.g. ``"fmi2Error"``.
    fmu_message : str, default ""
        What the FMU logged.
    results : Results, optional
        What was recorded up to the failure (it is kept, and written by the caller).
    condition : str, optional
        The short name of the violated condition (e.g. ``"mu1 <= 0"``) when the FMU reported it
        explicitly (the FMI log category of its error message, ``fmi.slaves.condition_of_category``);
        None for an FMU that does not.
    """

    def __init__(self, instance: str, call: str, time: float | None, status: str,
                 fmu_message: str = "", results: Results | None = None, condition: str | None = None):
        self.instance, self.call, self.time, self.status = instance, call, time, status
        self.fmu_message = fmu_message
        self.results = results
        self.condition = condition
        when = f" at t = {time:.6g} s" if time is not None else ""
        said = f": {fmu_message}" if fmu_message else " (the FMU logged no message)"
        super().__init__(f"{instance}: {call} returned {status}{when}{said}")


class ToolError(OrchestratorError):
    """Another FMI tool failed to load or run the system, or did not apply the parameters."""


class BuildError(OrchestratorError):
    """An FMU cannot be built; the message names the FMU and what is wrong."""
