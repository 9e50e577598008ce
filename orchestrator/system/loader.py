"""``load_system``: a scenario (TOML, SSP) -> a validated ``System``, every problem reported at once.

Also where FMU files are looked for (``default_fmu_dirs``) and how ``--set`` assignments
are read (``parse_assignment``).

The top layer of ``orchestrator.system``: it uses every other one, and the SSP reader
(``orchestrator.ssp``, which builds on the layers below this one) when the scenario is an
``.ssp`` or ``.ssd`` file.
"""
from __future__ import annotations

import difflib
import logging
import os
import re
from pathlib import Path
from typing import Any, Iterable, Mapping

from ..fmi import fmu_check
from ..core.errors import ConfigurationError, Problem
from .preflight import recording_problem
from .capabilities import check_capabilities
from .checks import (check_algebraic_loops, check_connections, check_domains, check_sweep, check_sweep_cases,
                     set_parameter, suggest, unconnected_input_warnings, unknown_variable)
from .experiment import build_experiment, start_of, step_multiplier
from .interface import FMI_VERSIONS, convert_value, read_interface
from .model import RECORDABLE_TYPES, Connection, Instance, System
from .toml_reader import read_toml_scenario, resolve_scenario

__all__ = ["REPO_ROOT", "CONNECTION_RE", "default_fmu_dirs", "resolve_fmu", "closest_fmu", "parse_assignment",
           "load_system"]

log = logging.getLogger("orchestrator.system")

#: The repository a checkout of the package is in (its build folders hold the FMUs).
REPO_ROOT = Path(__file__).resolve().parents[2]
#: ``"a.output -> b.input"``: groups source, output, target, input.
CONNECTION_RE = re.compile(r"^\s*([^.\s]+)\.(\S+)\s*->\s*([^.\s]+)\.(\S+)\s*$")


def default_fmu_dirs(fmi: int = 2) -> list[Path]:
    """Where FMUs named by a relative path are looked for after the scenario's folder.

    Parameters
    ----------
    fmi : int, default 2
        2: ``$QUADROTOR_FMU_DIR`` (os.pathsep-separated) if set, else the build folder of
        build_fmus.py (``<repository>/build/fmus``); 3: ``$QUADROTOR_FMU3_DIR`` if set, else
        ``<repository>/build/fmus3`` (``build_fmus.py --fmi 3``).

    Returns
    -------
    list of pathlib.Path
        The folders, in search order.

    Raises
    ------
    ValueError
        If ``fmi`` is neither 2 nor 3.
    """
    if fmi not in (2, 3):
        raise ValueError(f"fmi must be 2 or 3, got {fmi!r}")
    env = os.environ.get("QUADROTOR_FMU_DIR" if fmi == 2 else "QUADROTOR_FMU3_DIR")
    if env:
        return [Path(p) for p in env.split(os.pathsep) if p]
    return [REPO_ROOT / "build" / ("fmus" if fmi == 2 else "fmus3")]


def resolve_fmu(text: str, folder: Path, fmu_dirs: list[Path]) -> tuple[Path | None, list[Path]]:
    """The FMU file a scenario names.

    Parameters
    ----------
    text : str
        The path as written (absolute, or relative to ``folder`` then to each of ``fmu_dirs``).
    folder : pathlib.Path
        The folder of the scenario file that names it.
    fmu_dirs : list of pathlib.Path
        The folders tried after ``folder``.

    Returns
    -------
    tuple
        ``(file, tried)``: the file found (resolved), or None, and every path tried.
    """
    path = Path(text).expanduser()
    if path.is_absolute():
        return (path if path.is_file() else None), [path]
    tried = [folder / path] + [d / path for d in fmu_dirs]
    for candidate in tried:
        if candidate.is_file():
            return candidate.resolve(), tried
    return None, tried


def closest_fmu(text: str, tried: Iterable[Path]) -> str:
    """The hint after an FMU file that was not found: the closest existing FMU's name.

    Parameters
    ----------
    text : str
        The FMU's path as written.
    tried : iterable of pathlib.Path
        The paths tried (``resolve_fmu``); the ``.fmu`` files in their folders are the
        candidates.

    Returns
    -------
    str
        ``"; did you mean 'Controller.fmu'?"`` (the path as written with the closest file
        name in its place), or ``""`` when no FMU file name is close.
    """
    names: set[str] = set()
    for candidate in tried:
        try:
            names.update(p.name for p in candidate.parent.glob("*.fmu") if p.is_file())
        except OSError:
            continue
    written = Path(text)
    hint = difflib.get_close_matches(written.name, sorted(names), n=1)
    if not hint:
        return ""
    return f"; did you mean '{written.with_name(hint[0]) if written.parent != Path('.') else hint[0]}'?"


def parse_assignment(text: str) -> tuple[str, str, str]:
    """Read a ``--set`` assignment.

    Parameters
    ----------
    text : str
        ``"instance.variable=value"``.

    Returns
    -------
    tuple of (str, str, str)
        The instance, the variable and the value's text.

    Raises
    ------
    ConfigurationError
        If ``text`` is not of that form.
    """
    key, sep, value = text.partition("=")
    instance, dot, variable = key.strip().partition(".")
    if not sep or not dot or not instance or not variable or not value.strip():
        raise ConfigurationError(f"'{text}' is not of the form instance.parameter=value")
    return instance, variable, value


def load_system(scenario: str | os.PathLike, *,
                parameters: Mapping[str, Any] | Iterable[str] | None = None,
                stop_time: float | None = None, step: float | None = None,
                algorithm: str | None = None, output_interval: float | None = None,
                record: list[str] | None = None,
                fmu_dirs: Iterable[os.PathLike] | None = None, fmi: int = 2,
                tolerance: float | None = None, min_step: float | None = None, max_step: float | None = None,
                corrector_iterations: int | None = None, predictor: str | None = None) -> System:
    """Read, merge and validate a scenario into a ``System``.

    The reader is chosen by the file's suffix: ``.ssp`` and ``.ssd`` are read by
    ``orchestrator.ssp.read_ssp``, anything else (``.toml``) by ``read_toml_scenario``. Every
    FMU's modelDescription.xml is then read and every value, connection and setting checked;
    every problem found is reported at once, in one ``ConfigurationError``.

    Parameters
    ----------
    scenario : str or os.PathLike
        A shipped scenario's name (``"paper-ideal"``), the path of a TOML file, or of an SSP
        1.0 ``.ssp`` archive / ``.ssd`` file.
    parameters : mapping or iterable of str, optional
        Overrides, ``{"instance.parameter": value}`` or ``["instance.parameter=value", ...]``
        (values may be text, as from ``--set``; converted by the variable's type).
    stop_time : float, optional
        Overrides ``experiment.stop_time``, s.
    step : float, optional
        Overrides ``experiment.step``, s.
    algorithm : str, optional
        Overrides ``experiment.algorithm``.
    output_interval : float, optional
        Overrides ``experiment.output_interval``, s.
    record : list of str, optional
        Overrides ``experiment.record`` (``"instance.output"`` names).
    fmu_dirs : iterable of os.PathLike, optional
        Folders searched for relative FMU paths after the scenario's folder (default:
        ``default_fmu_dirs(fmi)``).
    fmi : int, default 2
        2 or 3: which build folder ``default_fmu_dirs`` gives (build/fmus or build/fmus3);
        an FMU found elsewhere runs as the FMI version it is (FMI 2.0 and 3.0 co-simulation
        FMUs may be mixed in one system).
    tolerance : float, optional
        Overrides ``experiment.tolerance`` (step-size control).
    min_step : float, optional
        Overrides ``experiment.min_step``, s.
    max_step : float, optional
        Overrides ``experiment.max_step``, s.
    corrector_iterations : int, optional
        Overrides ``experiment.corrector_iterations``.
    predictor : str, optional
        Overrides ``experiment.predictor``.

    Returns
    -------
    System
        The validated system; its ``warnings`` (also logged) list what runs but is
        questionable.

    Raises
    ------
    ConfigurationError
        Listing every problem found, each naming its file, instance and variable (the
        warnings are logged first).
    """
    path = resolve_scenario(scenario)
    if path.suffix.lower() in (".ssp", ".ssd"):
        from ..ssp import read_ssp          # above this package: imported when an SSP is read
        raw = read_ssp(path)
    else:
        raw = read_toml_scenario(path)
    problems = list(raw.problems)
    dirs = [Path(d) for d in fmu_dirs] if fmu_dirs is not None else default_fmu_dirs(fmi)

    def problem(message, instance=None, variable=None, file=path):
        problems.append(Problem(message, file, instance, variable))

    # overrides -> per instance
    overrides: list[tuple[str, str, Any, str]] = []     # (instance, variable, value, label)
    if parameters is not None:
        items = parameters.items() if isinstance(parameters, Mapping) else [(p, None) for p in parameters]
        for key, value in items:
            if value is None:
                try:
                    inst_name, var_name, value = parse_assignment(key)
                except ConfigurationError as exc:
                    problem(str(exc.problems[0].message), file=None)
                    continue
                label = f"--set {key}"
            else:
                inst_name, dot, var_name = str(key).partition(".")
                if not dot:
                    problem(f"override '{key}' must be named instance.parameter", file=None)
                    continue
                label = f"override {key}"
            overrides.append((inst_name, var_name, value, label))

    # instances
    instances: dict[str, Instance] = {}
    origins: dict[str, dict[str, tuple]] = {}       # instance -> variable -> (file, override label)
    for ri in raw.instances:
        if ri.fmu is None:
            continue
        fmu, tried = resolve_fmu(ri.fmu, ri.folder, dirs)
        if fmu is None:
            problem(f"FMU file '{ri.fmu}' not found (tried {', '.join(str(t) for t in tried)})"
                    + closest_fmu(ri.fmu, tried), ri.name, file=ri.file)
            continue
        try:
            md, variables, dependencies = read_interface(fmu)
        except Exception as exc:    # fmpy raises plain Exceptions for bad zips and invalid XML
            problem(f"cannot read modelDescription of '{fmu}': {exc}", ri.name, file=ri.file)
            continue
        if md.fmiVersion not in FMI_VERSIONS:
            problem(f"'{fmu.name}' is an FMI {md.fmiVersion} FMU; this master runs FMI 2.0 and 3.0",
                    ri.name, file=ri.file)
            continue
        if md.coSimulation is None:
            problem(f"'{fmu.name}' has no Co-Simulation interface", ri.name, file=ri.file)
            continue
        broken = fmu_check.archive_problems(fmu, md)
        if broken:
            for message in broken:
                problem(message, ri.name, file=ri.file)
            continue
        inst = Instance(ri.name, fmu, {}, {}, md, variables, dependencies)
        instances[ri.name] = inst
        origins[ri.name] = {}
        for var_name, value in ri.parameters.items():
            if set_parameter(inst, var_name, value, lambda m, v=var_name, f=ri.file: problem(m, inst.name, v, f),
                              text=ri.text_values):
                origins[ri.name][var_name] = (ri.file, None)
        for var_name, value in ri.start.items():
            var = variables.get(var_name)
            if var is None:
                problem(unknown_variable(inst, var_name), ri.name, var_name, ri.file)
            elif var.causality != "input":
                problem(f"[instance.start] is for inputs, but '{var_name}' is a {var.causality}"
                        + (" (use [instance.parameters])" if var.causality == "parameter" else ""),
                        ri.name, var_name, ri.file)
            else:
                try:
                    inst.start_values[var_name] = convert_value(var, value, text=ri.text_values)
                    origins[ri.name][var_name] = (ri.file, None)
                except ValueError as exc:
                    problem(f"start value {exc}", ri.name, var_name, ri.file)
    known_names = {ri.name for ri in raw.instances}

    for inst_name, var_name, value, label in overrides:
        if inst_name not in instances:
            if inst_name not in known_names:
                problem(f"unknown instance{suggest(inst_name, known_names)} [{label}]", inst_name, var_name, None)
            continue
        inst = instances[inst_name]
        if set_parameter(inst, var_name, value,
                          lambda m, v=var_name, lb=label: problem(f"{m} [{lb}]", inst_name, v, None)):
            origins[inst_name][var_name] = (None, label)
    for inst_name, inst in instances.items():
        check_domains(inst, origins[inst_name], problem)

    # connections
    connections: list[Connection] = []
    raw_connections = raw.connections if raw.connections is not None else []
    if not isinstance(raw_connections, list):
        problem("'connections' must be a list of \"a.output -> b.input\" strings")
        raw_connections = []
    for text in raw_connections:
        match = CONNECTION_RE.match(text) if isinstance(text, str) else None
        if match is None:
            problem(f"connection {text!r} is not of the form \"instance.output -> instance.input\"")
            continue
        connections.append(Connection(*match.groups()))
    usable = check_connections(instances, known_names, connections, problem)

    # experiment
    experiment = build_experiment(raw.experiment, stop_time, step, algorithm, output_interval, record, problem,
                                   {"tolerance": tolerance, "min_step": min_step, "max_step": max_step,
                                    "corrector_iterations": corrector_iterations, "predictor": predictor})
    if experiment is not None and experiment.record is not None:
        for column in experiment.record:
            inst_name, dot, var_name = str(column).partition(".")
            if inst_name not in known_names:
                problem(f"recorded variable '{column}': unknown instance{suggest(inst_name, known_names)}",
                        inst_name, var_name or None)
            elif inst_name in instances:
                var = instances[inst_name].variables.get(var_name)
                if var is None:
                    problem(f"recorded variable: {unknown_variable(instances[inst_name], var_name)}",
                            inst_name, var_name)
                elif var.causality != "output" or var.type not in RECORDABLE_TYPES:
                    problem(f"recorded variable must be an output of a numeric or Boolean type, '{var_name}' is "
                            f"a {var.type} {var.causality}", inst_name, var_name)

    if experiment is not None:
        for ri in raw.instances:
            if ri.rate and ri.name in instances:
                inst = instances[ri.name]
                inst.multiplier = step_multiplier(ri.rate, experiment.step,
                                                   lambda m, r=ri: problem(m, r.name, file=r.file))
                rate = inst.parameters.get("sample_rate", start_of(inst, "sample_rate"))
                period = inst.multiplier * experiment.step
                if inst.multiplier > 1 and isinstance(rate, (int, float)) and rate > 0:
                    ratio = 1.0 / (rate * period)
                    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6 * ratio:
                        problem(f"its communication step ({period:g} s) does not divide its sample period "
                                f"(sample_rate = {rate:g} Hz): stepping it there would miss sample instants",
                                ri.name, "sample_rate", ri.file)
    if experiment is not None and not problems:
        columns = len(experiment.record) if experiment.record is not None else \
            sum(len(i.real_outputs) for i in instances.values())
        refusal, note = recording_problem(experiment.n_steps, experiment.steps_per_output, columns)
        if refusal is not None:
            problem(refusal)
        elif note is not None:
            log.warning("%s: %s", path.name, note)

    sweep = check_sweep(raw.sweep.get("grid"), instances, known_names, problem)
    sweep_cases = check_sweep_cases(raw.sweep.get("cases"), instances, known_names, problem)

    warnings = []
    if experiment is not None:
        check_capabilities(instances, experiment, problem, warnings)
    # whatever else is wrong: the loops among the connections that are right, and the inputs
    # no connection names
    check_algebraic_loops(instances, usable, problem)
    warnings += unconnected_input_warnings(instances, connections, path.name)
    for w in warnings:
        log.warning(w)
    if problems:
        raise ConfigurationError(problems, path)
    return System(raw.name or path.stem, raw.description, path, instances, connections, experiment, sweep, warnings,
                  sweep_cases)
