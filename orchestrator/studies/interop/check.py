"""``cross_check``: a system in another master and in this orchestrator, compared."""
from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import numpy as np

from ...results.recorder import Results
from .common import TOOL_CALLING_ORDER, TOOLS, all_outputs, position_columns, tool_results
from .replica import plain_jacobi
from .runners import TOOL_RUNNERS

@dataclass
class CrossCheck:
    """Outcome of ``cross_check``: differences in m (positions) and in the columns' units.

    Parameters
    ----------
    tool : str
        The tool the system ran in (one of ``TOOLS``).
    scenario : str
        The system's name.
    stop_time : float
        The experiment's stop time, s.
    step : float
        The communication step, s.
    columns : list of str
        The compared ``<instance>.<output>`` columns (the position columns included).
    position_columns : list of str
        The plant positions among them (``position_columns``).
    max_position_difference : float
        max |tool - orchestrator (Jacobi)| over the position columns and the communication
        points, m.
    max_difference : dict of str to float
        The same maximum per column, in the column's unit.
    max_position_difference_plain : float or None, optional
        max |tool - ``plain_jacobi`` in the tool's calling order| over the position columns, m;
        None when the replica was not run.
    wall_time_s : dict of str to float, optional
        Wall-clock time of each run, s, keyed ``"orchestrator"``, the tool's name and
        ``"plain Jacobi"`` (when the replica ran).
    tool_run : Results or None, optional
        The tool's trajectories (not in the repr).
    orchestrator_run : Results or None, optional
        The orchestrator's trajectories (not in the repr).
    """

    tool: str
    scenario: str
    stop_time: float
    step: float
    columns: list[str]
    position_columns: list[str]
    max_position_difference: float            # tool vs orchestrator (Jacobi), m
    max_difference: dict[str, float]          # per column, tool vs orchestrator
    max_position_difference_plain: float | None = None   # tool vs plain_jacobi replica of its calling order, m
    wall_time_s: dict[str, float] = field(default_factory=dict)
    tool_run: Results | None = field(default=None, repr=False)
    orchestrator_run: Results | None = field(default=None, repr=False)

    def max_position_difference_after(self, t: float) -> float:
        """max |position difference| over the communication points at or after ``t``, m.

        Parameters
        ----------
        t : float
            The first time included, s (points down to ``t - 1e-9 step`` count, so that a
            rounded communication point is not lost).

        Returns
        -------
        float
            max |tool - orchestrator| over the position columns at those points; 0.0 if no
            point is at or after ``t``.

        Raises
        ------
        AttributeError
            If ``tool_run`` or ``orchestrator_run`` is None (``cross_check`` always sets both).
        ValueError
            If there is no position column (numpy's "need at least one array").
        """
        keep = self.tool_run.time >= t - 1e-9 * self.step
        a = np.column_stack([self.tool_run[c][keep] for c in self.position_columns])
        b = np.column_stack([self.orchestrator_run[c][keep] for c in self.position_columns])
        return float(np.max(np.abs(a - b))) if a.size else 0.0

    def summary(self) -> str:
        """A few lines for the terminal: the position difference to the orchestrator, to the
        replica of the tool's calling order (when it ran) and the wall times.

        Returns
        -------
        str
            The lines, joined with newlines, without a trailing one.
        """
        lines = [f"{self.scenario}, {self.stop_time:g} s at a {self.step:g} s step, Jacobi:",
                 f"  {self.tool} vs orchestrator: max |position difference| = {self.max_position_difference:.3e} m"
                 f" ({', '.join(self.position_columns)})"]
        if self.max_position_difference_plain is not None:
            initial, clock, reread = TOOL_CALLING_ORDER[self.tool]
            lines.append(f"  {self.tool} vs plain Jacobi without feedthrough resolution (initial inputs {initial},"
                         f" {clock} time{', outputs read again after the inputs are set' if reread else ''}):"
                         f" {self.max_position_difference_plain:.3e} m")
        lines.append("  wall time: " + ", ".join(f"{k} {v:.2f} s" for k, v in self.wall_time_s.items()))
        return "\n".join(lines)



def run_orchestrator(system, columns: list[str]) -> Results:
    """This orchestrator's run of ``system`` (its experiment's algorithm), every step recorded.

    Parameters
    ----------
    system : System
        A validated system; it runs with its experiment's start time, stop time, step and
        algorithm, recording ``columns`` at every communication point.
    columns : list of str
        The ``<instance>.<variable>`` names to record.

    Returns
    -------
    Results
        The columns at t_1 .. t_n (the initial point t_0 left out, as in the tools' runs),
        source ``"orchestrator (<algorithm>)"``, with the run's wall time.

    Raises
    ------
    SimulationError
        On an FMU failure (from ``orchestrator.master.runner.run``).
    """
    from ...master.runner import run
    from ...system import Experiment
    from dataclasses import replace

    exp = system.experiment
    recorded = replace(system, experiment=Experiment(stop_time=exp.stop_time, start_time=exp.start_time,
                                                     step=exp.step, algorithm=exp.algorithm,
                                                     output_interval=None, record=list(columns)))
    results = run(recorded)
    return tool_results(f"orchestrator ({exp.algorithm})", results.time[1:], list(columns), results.data[1:],
                        results.metrics.get("wall_time_s", 0.0))



def max_difference(a: Results, b: Results, columns: Iterable[str] | None = None) -> float:
    """max |a - b| over the time points and the columns (default: all of a's).

    Parameters
    ----------
    a, b : Results
        The two runs, compared point by point (their times are not checked, only their number).
    columns : iterable of str, optional
        The columns to compare, present in both; default: all of ``a``'s.

    Returns
    -------
    float
        The maximum absolute difference; 0.0 for no columns.

    Raises
    ------
    ValueError
        If ``a`` and ``b`` have different numbers of time points (the message names their
        ``metrics["source"]``).
    KeyError
        If a column is missing in ``a`` or ``b``.
    """
    columns = list(columns) if columns is not None else a.columns
    if len(a.time) != len(b.time):
        raise ValueError(f"{a.metrics.get('source', 'a')} has {len(a.time)} points, "
                         f"{b.metrics.get('source', 'b')} {len(b.time)}")
    if not columns:
        return 0.0
    da = np.column_stack([a[c] for c in columns])
    db = np.column_stack([b[c] for c in columns])
    return float(np.max(np.abs(da - db)))


def cross_check(system, tool: str, *, columns: list[str] | None = None, replica: bool = True,
                work_dir: str | Path | None = None) -> CrossCheck:
    """Run ``system`` (a validated System; its algorithm is forced to Jacobi) in ``tool`` and in
    the orchestrator and compare; with ``replica`` also against ``plain_jacobi`` in the tool's
    calling order. The SSP archive goes into ``work_dir`` (default: a temporary folder).

    Parameters
    ----------
    system : System
        A validated system with Real connections only (``load_system``); a copy with the
        algorithm set to ``"jacobi"`` is run, ``system`` itself is not changed.
    tool : str
        One of ``TOOLS``: ``"libcosim"``, ``"ecos"`` or ``"fmpy-ssp"``.
    columns : list of str, optional
        The ``<instance>.<output>`` columns to compare; default: every Real output of every
        instance. The position columns (``position_columns``) are added if missing; the list
        passed is not changed.
    replica : bool, default True
        Also run ``plain_jacobi`` in the tool's calling order (``TOOL_CALLING_ORDER``) and
        report the tool's position difference to it.
    work_dir : str or pathlib.Path, optional
        Folder (created) where the archive ``<system name>.ssp`` is written and kept; default:
        a temporary folder removed afterwards.

    Returns
    -------
    CrossCheck
        The differences, the wall times and both runs.

    Raises
    ------
    ValueError
        If ``tool`` is not one of ``TOOLS``.
    ToolUnavailable
        If the tool cannot be loaded (the message says what to install).
    ToolError
        If a connection is not Real, or the tool fails to load or run the archive or does not
        apply the parameter values.
    SimulationError
        If the orchestrator's run hits an FMU failure.
    fmpy.fmi1.FMICallException
        If an FMI call of the replica (``plain_jacobi``) fails.
    """
    from dataclasses import replace

    from ...analysis.metrics import register_domain_metrics
    from ...ssp import export_ssp

    if tool not in TOOL_RUNNERS:
        raise ValueError(f"unknown tool {tool!r}; choose one of {', '.join(TOOLS)}")
    register_domain_metrics()
    system = replace(system, experiment=replace(system.experiment, algorithm="jacobi"))
    positions = position_columns(system)
    columns = list(columns) if columns is not None else all_outputs(system)
    for c in positions:
        if c not in columns:
            columns.append(c)
    with tempfile.TemporaryDirectory(prefix="quadrotor-fmi-interop-") as tmp:
        folder = Path(work_dir) if work_dir is not None else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        ssp_path = export_ssp(system, folder / f"{system.name}.ssp")
        ours = run_orchestrator(system, columns)
        theirs = TOOL_RUNNERS[tool](ssp_path, system, columns)
        plain = None
        if replica:
            initial, clock, reread = TOOL_CALLING_ORDER[tool]
            plain = plain_jacobi(system, columns, initial_inputs=initial, time=clock, reread=reread)
    result = CrossCheck(
        tool=tool, scenario=system.name, stop_time=system.experiment.stop_time, step=system.experiment.step,
        columns=columns, position_columns=positions,
        max_position_difference=max_difference(theirs, ours, positions),
        max_difference={c: max_difference(theirs, ours, [c]) for c in columns},
        max_position_difference_plain=max_difference(theirs, plain, positions) if plain is not None else None,
        wall_time_s={"orchestrator": ours.metrics["wall_time_s"], tool: theirs.metrics["wall_time_s"],
                     **({"plain Jacobi": plain.metrics["wall_time_s"]} if plain is not None else {})},
        tool_run=theirs, orchestrator_run=ours)
    return result
