"""The TOML reader: a scenario file -> the raw scenario (``RawScenario``) the loader validates.

A scenario names FMU instances, their parameters and start values, the connections
``A.output -> B.input`` and the experiment (stop time, master step, algorithm, recording)::

    description = "Controller -> Quadrotor -> Controller"
    connections = ["plant.x -> controller.x", "controller.f1 -> plant.f1"]

    [experiment]
    stop_time = 300.0          # s
    step = 1e-3                # s, master (communication) step
    algorithm = "gauss-seidel" # or "jacobi", "predictor-corrector"
    output_interval = 0.01     # s, a multiple of step (default: step)
    # tolerance = 1e-4         # step-size control (predictor-corrector): the step adapts from `step`
    # min_step = 1e-6          # s, bounds of the adapted step (default: step / 1000, output_interval)
    # max_step = 0.01
    # corrector_iterations = 1 # predictor-corrector: corrector sweeps per step (0: the predictor alone)
    # predictor = "extrapolated"  # or "gauss-seidel" (predictor-corrector)
    # record = ["plant.x", ...] (default: every output of every instance, String ones excepted)

    [[instance]]
    name = "controller"
    fmu = "Controller.fmu"     # relative: the scenario's folder first, then the FMU build folder
    [instance.parameters]
    eps1 = 1.0
    [instance.start]           # start values of inputs (kept by inputs left unconnected)
    # step_multiplier = 10     # multi-rate: stepped every 10 master steps (or communication_step = 0.01, s)

``connections`` is a top-level key, so in TOML it must come before the first ``[table]``.
A scenario may name a ``base`` scenario (by name or path) and override parts of it:
instances are merged by name (parameters and start values key by key), ``connections``
replace the base's list, ``[experiment]`` is merged key by key, ``[sweep]`` is its own.

A ``[sweep]`` may also name ``cases``: named sets of parameter values, each applied on top of
the scenario; the grid is then run once per case (``sweep.run_sweep`` puts each case in its
own subfolder). E.g. both trajectories of one grid::

    [sweep]
    grid = {"controller.eps1" = [0.1, 1.0]}
    [sweep.cases.rf]
    "trajectory.kind" = 1
    [sweep.cases.helix]
    "trajectory.kind" = 2
    "plant.x0" = 1.7

This module reads and merges the file only (structural problems: unknown keys, malformed
tables); ``orchestrator.system.loader.load_system`` reads the FMUs and checks every value.
Above the model layer; below the loader.
"""
from __future__ import annotations

import difflib
import os
import tomllib
from pathlib import Path

from ..core.errors import ConfigurationError, Problem
from .model import NAME_RE, RawInstance, RawScenario

__all__ = ["SCENARIO_DIR", "shipped_scenarios", "resolve_scenario", "scenario_summary", "read_toml_scenario"]

#: The folder of the scenarios shipped with the package.
SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"

_TOP_KEYS = {"description", "base", "connections", "experiment", "instance", "sweep"}
_INSTANCE_KEYS = {"name", "fmu", "parameters", "start", "description", "step_multiplier", "communication_step"}
_EXPERIMENT_KEYS = {"start_time", "stop_time", "step", "algorithm", "output_interval", "record",
                    "tolerance", "min_step", "max_step", "corrector_iterations", "predictor"}
_SWEEP_KEYS = {"grid", "cases"}


def shipped_scenarios() -> dict[str, Path]:
    """The scenarios shipped with the package.

    Returns
    -------
    dict of str to pathlib.Path
        Their files (``SCENARIO_DIR/*.toml``) by name (the file's stem), sorted.
    """
    return {p.stem: p for p in sorted(SCENARIO_DIR.glob("*.toml"))}


def resolve_scenario(scenario: str | os.PathLike, relative_to: Path | None = None) -> Path:
    """A scenario given by shipped name (``paper-ideal``) or by path -> its file.

    A path is tried relative to ``relative_to`` (the folder of a scenario naming it as
    ``base``) first, then as given; a bare name is looked up among the shipped scenarios.

    Parameters
    ----------
    scenario : str or os.PathLike
        A shipped scenario's name or a file's path (with or without ``.toml`` when relative
        to ``relative_to``).
    relative_to : pathlib.Path, optional
        The folder a relative path is tried in first.

    Returns
    -------
    pathlib.Path
        The scenario file, resolved.

    Raises
    ------
    ConfigurationError
        If there is no such file or shipped scenario (suggesting the closest shipped name).
    """
    text = str(scenario)
    path = Path(text).expanduser()
    candidates = []
    if relative_to is not None and not path.is_absolute():
        candidates += [relative_to / path, relative_to / f"{text}.toml"]
    candidates.append(path)
    for candidate in candidates:
        if candidate.is_file():
            return candidate.resolve()
    shipped = shipped_scenarios()
    if text in shipped:
        return shipped[text]
    hint = difflib.get_close_matches(text, list(shipped), n=1)
    more = f"; did you mean '{hint[0]}'?" if hint else f"; shipped scenarios: {', '.join(shipped) or 'none'}"
    raise ConfigurationError(f"scenario '{text}' not found (neither a file nor a shipped scenario){more}")


def scenario_summary(scenario: str | os.PathLike) -> tuple[str, int]:
    """What ``list`` shows of a scenario, without validating it.

    Parameters
    ----------
    scenario : str or os.PathLike
        A shipped scenario's name or a file's path.

    Returns
    -------
    tuple of (str, int)
        The first line of its description (or ``"(unreadable: ...)"``) and its number of
        sweep points (0 without a sweep).
    """
    try:
        raw = read_toml_scenario(resolve_scenario(scenario))
    except ConfigurationError as exc:
        return f"(unreadable: {exc})", 0
    lines = raw.description.splitlines()
    points = 0
    grid = raw.sweep.get("grid")
    if isinstance(grid, dict) and grid:
        points = 1
        for values in grid.values():
            points *= len(values) if isinstance(values, list) else 1
    cases = raw.sweep.get("cases")
    if isinstance(cases, dict) and cases:
        points = max(points, 1) * len(cases)
    return (lines[0] if lines else ""), points


def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigurationError(f"invalid TOML: {exc}", path) from None
    except UnicodeDecodeError:
        raise ConfigurationError("not a scenario: the file is not UTF-8 text (a TOML file, an .ssp or an .ssd)",
                                 path) from None
    except OSError as exc:
        raise ConfigurationError(f"cannot read scenario: {exc.strerror}", path) from None




def read_toml_scenario(path: Path, chain: tuple[Path, ...] = ()) -> RawScenario:
    """Read one TOML scenario file, following ``base`` (merged), collecting structural problems.

    A ``base`` scenario is read first; the file's instances are merged into its instances by
    name (parameters and start values key by key), ``connections`` replace the base's,
    ``[experiment]`` is merged key by key and ``[sweep]`` is the file's own.

    Parameters
    ----------
    path : pathlib.Path
        The scenario file.
    chain : tuple of pathlib.Path, optional
        The files that named it as ``base`` (to refuse a chain that loops back).

    Returns
    -------
    RawScenario
        The merged scenario, its ``problems`` listing the structural problems found.

    Raises
    ------
    ConfigurationError
        If the file (or a base) cannot be read as TOML, or the ``base`` chain loops back.
    """
    problems: list[Problem] = []
    raw = _read_toml(path)

    def problem(message, instance=None, variable=None):
        problems.append(Problem(message, path, instance, variable))

    for key in raw:
        if key not in _TOP_KEYS:
            problem(f"unknown top-level key '{key}' (allowed: {', '.join(sorted(_TOP_KEYS))})")

    if "base" in raw:
        try:
            base_path = resolve_scenario(raw["base"], relative_to=path.parent)
        except ConfigurationError as exc:
            raise ConfigurationError(Problem(f"base: {exc.problems[0].message}", path)) from None
        if base_path in chain or base_path == path:
            raise ConfigurationError(f"'base' chain loops back to {base_path.name}", path)
        result = read_toml_scenario(base_path, chain + (path,))
        result.file = path
        result.description = ""
    else:
        result = RawScenario(path, "", [], None, {}, {}, problems=[])
    result.description = str(raw.get("description", result.description)).strip()

    by_name = {i.name: i for i in result.instances}
    entries = raw.get("instance", [])
    if not isinstance(entries, list):
        problem("'instance' must be an array of tables ([[instance]])")
        entries = []
    seen = set()
    for n, entry in enumerate(entries):
        if not isinstance(entry, dict):
            problem(f"[[instance]] #{n + 1} is not a table")
            continue
        name = entry.get("name")
        if not isinstance(name, str) or not NAME_RE.match(name):
            problem(f"[[instance]] #{n + 1}: 'name' must be an identifier (letters, digits, _), got {name!r}")
            continue
        if name in seen:
            problem("instance defined twice", name)
            continue
        seen.add(name)
        for key in entry:
            if key not in _INSTANCE_KEYS:
                extra = (" ('connections' is a top-level key: in TOML it must come before the first"
                         " [table] header)") if key == "connections" else ""
                problem(f"unknown key '{key}' in [[instance]]{extra}", name)
        params = entry.get("parameters", {})
        start = entry.get("start", {})
        if not isinstance(params, dict) or not isinstance(start, dict):
            problem("'parameters' and 'start' must be tables", name)
            params, start = {}, {}
        fmu = entry.get("fmu")
        if fmu is not None and not isinstance(fmu, str):
            problem(f"'fmu' must be a path string, got {fmu!r}", name)
            fmu = None
        if name in by_name:
            inst = by_name[name]
            if fmu is not None:
                inst.fmu, inst.folder = fmu, path.parent
            inst.file = path
            inst.parameters.update(params)
            inst.start.update(start)
        else:
            if fmu is None:
                problem("missing 'fmu' (path of the FMU file)", name)
            inst = RawInstance(name, fmu, path.parent, path, dict(params), dict(start))
            result.instances.append(inst)
            by_name[name] = inst
        rate = {key: entry[key] for key in ("step_multiplier", "communication_step") if key in entry}
        if rate:
            inst.rate = rate

    if "connections" in raw:
        result.connections = raw["connections"]
    experiment = raw.get("experiment", {})
    if isinstance(experiment, dict):
        for key in experiment:
            if key not in _EXPERIMENT_KEYS:
                problem(f"unknown key '{key}' in [experiment] (allowed: {', '.join(sorted(_EXPERIMENT_KEYS))})")
        result.experiment.update(experiment)
    else:
        problem("[experiment] must be a table")
    sweep = raw.get("sweep", {})
    if isinstance(sweep, dict):
        for key in sweep:
            if key not in _SWEEP_KEYS:
                problem(f"unknown key '{key}' in [sweep] (allowed: grid, cases)")
        if "grid" in sweep or "cases" in sweep:
            result.sweep = {key: sweep[key] for key in _SWEEP_KEYS if key in sweep}
    else:
        problem("[sweep] must be a table")
    result.problems.extend(problems)
    return result
