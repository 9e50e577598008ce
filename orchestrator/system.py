"""Declarative system description: scenario TOML -> validated ``System``.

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

Validation reads every FMU's modelDescription.xml (fmpy, cached per file) before anything
runs and reports every problem at once in one ``ConfigurationError``.
"""
from __future__ import annotations

import difflib
import logging
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

from fmpy import read_model_description

from .errors import ConfigurationError, Problem
from . import domains, fmu_check
from .preflight import recording_problem

log = logging.getLogger(__name__)

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
REPO_ROOT = Path(__file__).resolve().parents[1]
ALGORITHMS = ("gauss-seidel", "jacobi", "predictor-corrector")
PREDICTORS = ("extrapolated", "gauss-seidel")      # of the predictor-corrector
DEFAULT_STEP = 1e-3

_TOP_KEYS = {"description", "base", "connections", "experiment", "instance", "sweep"}
_INSTANCE_KEYS = {"name", "fmu", "parameters", "start", "description", "step_multiplier", "communication_step"}
_EXPERIMENT_KEYS = {"start_time", "stop_time", "step", "algorithm", "output_interval", "record",
                    "tolerance", "min_step", "max_step", "corrector_iterations", "predictor"}
_SWEEP_KEYS = {"grid", "cases"}
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_CONNECTION_RE = re.compile(r"^\s*([^.\s]+)\.(\S+)\s*->\s*([^.\s]+)\.(\S+)\s*$")


# --------------------------------------------------------------------------- errors

# Problem and ConfigurationError live in orchestrator.errors (imported above).


# --------------------------------------------------------------------------- data model

@dataclass(frozen=True)
class Variable:
    """A model variable as declared in modelDescription.xml."""

    name: str
    value_reference: int
    type: str                       # "Real" | "Integer" | "Boolean" | "String" | "Enumeration"
                                    # (FMI 3.0 Float64 -> "Real", Int32 -> "Integer"; see read_interface)
    causality: str                  # "input" | "output" | "parameter" | "local" | ...
    variability: str
    unit: str | None
    start: Any
    description: str | None
    min: float | None = None        # FMI min / max (of the variable, else of its declared type)
    max: float | None = None
    declared_type: str | None = None   # the name of its type definition (Enumeration: which one)


# The scalar types a connection may carry (Variable.type; FMI 3.0 Float64 and Int32 are read as Real
# and Integer). Binary and Clock are not connected. Strings are connected but not recorded.
CONNECTABLE_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Float32", "Int8", "UInt8", "Int16",
                     "UInt16", "UInt32", "Int64", "UInt64")
RECORDABLE_TYPES = tuple(t for t in CONNECTABLE_TYPES if t != "String")


@dataclass
class Instance:
    """One FMU instance of the system, with its interface read from the FMU."""

    name: str
    fmu: Path
    parameters: dict[str, Any]
    start_values: dict[str, Any]
    model_description: Any          # fmpy.model_description.ModelDescription
    variables: dict[str, Variable]
    dependencies: dict[str, tuple[str, ...]]   # output -> inputs it depends on directly (FMI ModelStructure)
    multiplier: int = 1             # multi-rate: stepped every `multiplier` master steps

    @property
    def inputs(self) -> list[str]:
        return [v.name for v in self.variables.values() if v.causality == "input"]

    @property
    def outputs(self) -> list[str]:
        return [v.name for v in self.variables.values() if v.causality == "output"]

    @property
    def real_outputs(self) -> list[str]:
        return [v.name for v in self.variables.values() if v.causality == "output" and v.type == "Real"]

    def recordable_outputs(self) -> list[str]:
        """Every output the master can record: Real ones and those of the other ``RECORDABLE_TYPES``."""
        return [v.name for v in self.variables.values() if v.causality == "output" and v.type in RECORDABLE_TYPES]

    @property
    def feedthrough(self) -> bool:
        """True if any output depends directly on an input (the master must order its calls)."""
        return any(self.dependencies.values())


@dataclass(frozen=True)
class Connection:
    """``source.source_variable -> target.target_variable``; the target input takes the source output."""

    source: str
    source_variable: str
    target: str
    target_variable: str

    def __str__(self) -> str:
        return f"{self.source}.{self.source_variable} -> {self.target}.{self.target_variable}"


@dataclass
class Experiment:
    """Master settings; times in s."""

    stop_time: float
    start_time: float = 0.0
    step: float = DEFAULT_STEP
    algorithm: str = "gauss-seidel"
    output_interval: float | None = None    # None: every master step
    record: list[str] | None = None         # None: every output of a recordable type (System.recorded)
    tolerance: float | None = None          # step-size control (predictor-corrector); None: fixed step
    min_step: float | None = None           # bounds of the adapted step, s (None: step / 1000, output_interval)
    max_step: float | None = None
    corrector_iterations: int = 1           # predictor-corrector: corrector sweeps per step (0: predictor only)
    predictor: str = "extrapolated"         # predictor-corrector: "extrapolated" or "gauss-seidel"

    @property
    def n_steps(self) -> int:
        """Number of master steps from start_time to stop_time (validated to be whole)."""
        return round((self.stop_time - self.start_time) / self.step)

    @property
    def steps_per_output(self) -> int:
        if self.output_interval is None:
            return 1
        return max(1, round(self.output_interval / self.step))


@dataclass
class System:
    """A validated system: instances (in declaration order), connections and experiment."""

    name: str
    description: str
    file: Path | None
    instances: dict[str, Instance]
    connections: list[Connection]
    experiment: Experiment
    sweep: dict[str, list] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    sweep_cases: dict[str, dict[str, Any]] = field(default_factory=dict)   # case name -> {"i.p": value}

    def source_of(self, instance: str, input_name: str) -> Connection | None:
        for c in self.connections:
            if c.target == instance and c.target_variable == input_name:
                return c
        return None

    @property
    def recorded(self) -> list[str]:
        """Recorded columns ``<instance>.<variable>``, in order (default: every output of a recordable
        type, ``RECORDABLE_TYPES``: Real and the integer, Enumeration and Boolean ones; not String)."""
        if self.experiment.record is not None:
            return list(self.experiment.record)
        return [f"{i.name}.{o}" for i in self.instances.values() for o in i.recordable_outputs()]

    @property
    def parameter_values(self) -> dict[str, Any]:
        """Every parameter the scenario (and its overrides) sets, as ``{"instance.name": value}``."""
        return {f"{i.name}.{p}": v for i in self.instances.values() for p, v in i.parameters.items()}


# --------------------------------------------------------------------------- scenario files

def shipped_scenarios() -> dict[str, Path]:
    """Scenarios shipped with the package, by name."""
    return {p.stem: p for p in sorted(SCENARIO_DIR.glob("*.toml"))}


def resolve_scenario(scenario: str | os.PathLike, relative_to: Path | None = None) -> Path:
    """A scenario given by shipped name (``paper-ideal``) or by path -> its file.

    A path is tried relative to ``relative_to`` (the folder of a scenario naming it as
    ``base``) first, then as given; a bare name is looked up among the shipped scenarios.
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
    """(first line of the description, number of sweep points or 0), without validating (for ``list``)."""
    try:
        raw = _load_raw(resolve_scenario(scenario))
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


@dataclass
class _RawInstance:
    name: str
    fmu: str | None
    folder: Path            # the folder of the file that named the FMU (relative paths resolve here)
    file: Path
    parameters: dict[str, Any]
    start: dict[str, Any]
    rate: dict[str, Any] = field(default_factory=dict)    # step_multiplier / communication_step, as written
    text_values: bool = False   # values given as text to parse; a TOML file's and an SSP's are typed


@dataclass
class _RawScenario:
    file: Path
    description: str
    instances: list[_RawInstance]
    connections: list | None
    experiment: dict
    sweep: dict
    problems: list[Problem]
    name: str | None = None     # the system's name if the file gives one (SSP), else the file's stem


def _load_raw(path: Path, chain: tuple[Path, ...] = ()) -> _RawScenario:
    """Read one scenario file, following ``base`` (merged), collecting structural problems."""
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
        result = _load_raw(base_path, chain + (path,))
        result.file = path
        result.description = ""
    else:
        result = _RawScenario(path, "", [], None, {}, {}, problems=[])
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
        if not isinstance(name, str) or not _NAME_RE.match(name):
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
            inst = _RawInstance(name, fmu, path.parent, path, dict(params), dict(start))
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


# --------------------------------------------------------------------------- FMU interface

_md_cache: dict[tuple[str, int, int], tuple[Any, dict[str, Variable], dict[str, tuple[str, ...]]]] = {}

FMI_VERSIONS = ("2.0", "3.0")       # modelDescription fmiVersion values the master runs
#: FMI 3.0 type -> the FMI 2.0 type of the same C type (fmi3Float64 = fmi2Real = double, fmi3Int32 =
#: fmi2Integer = int); Boolean, String and Enumeration keep their names.
FMI3_TYPES = {"Float64": "Real", "Int32": "Integer"}


def read_interface(fmu: Path):
    """modelDescription of an FMU file -> (model_description, variables by name, output dependencies).

    Cached per file (path, size, modification time). An output without a ``dependencies``
    attribute depends on every input (FMI 2.0, section 2.2.8; FMI 3.0, section 2.4.8), so an
    FMU that declares nothing is treated as direct feedthrough.

    FMI 3.0 types are given the FMI 2.0 names of the same C types (``FMI3_TYPES``: Float64 ->
    Real, Int32 -> Integer), so that connections, units, parameter values and recording
    validate as for FMI 2.0 and the master knows which getter and setter to call; the other
    FMI 3.0 types keep their names: Float32, Int8 .. UInt64 are connected, recorded and set like
    Real and Integer; Binary and Clock take part in nothing. The independent variable ``time`` of an FMI 3.0 FMU has
    causality "independent" and takes part in nothing.
    """
    stat = fmu.stat()
    key = (str(fmu.resolve()), stat.st_size, stat.st_mtime_ns)
    if key in _md_cache:
        return _md_cache[key]
    md = read_model_description(str(fmu))
    variables = {}
    for v in md.modelVariables:
        unit = v.unit
        if unit is None and v.declaredType is not None:
            unit = getattr(v.declaredType, "unit", None)
        kind = FMI3_TYPES.get(v.type, v.type) if md.fmiVersion.startswith("3.") else v.type
        declared = getattr(v.declaredType, "name", None) if v.declaredType is not None else None
        variables[v.name] = Variable(v.name, v.valueReference, kind, v.causality, v.variability,
                                     unit, v.start, v.description, *domains.bounds_of(v), declared_type=declared)
    inputs = tuple(v.name for v in md.modelVariables if v.causality == "input")
    dependencies = {}
    declared = {u.variable.name: u for u in md.outputs}
    for v in md.modelVariables:
        if v.causality != "output":
            continue
        unknown = declared.get(v.name)
        if unknown is None or unknown.dependencies is None:
            dependencies[v.name] = inputs
        else:
            dependencies[v.name] = tuple(d.name for d in unknown.dependencies if d.causality == "input")
    _md_cache[key] = (md, variables, dependencies)
    return _md_cache[key]


def default_fmu_dirs(fmi: int = 2) -> list[Path]:
    """Where FMUs named by a relative path are looked for after the scenario's folder.

    FMI 2.0 (``fmi=2``): ``$QUADROTOR_FMU_DIR`` (os.pathsep-separated) if set, else the build
    folder of build_fmus.py (``<repository>/build/fmus``). FMI 3.0 (``fmi=3``):
    ``$QUADROTOR_FMU3_DIR`` if set, else ``<repository>/build/fmus3`` (``build_fmus.py --fmi 3``).
    """
    if fmi not in (2, 3):
        raise ValueError(f"fmi must be 2 or 3, got {fmi!r}")
    env = os.environ.get("QUADROTOR_FMU_DIR" if fmi == 2 else "QUADROTOR_FMU3_DIR")
    if env:
        return [Path(p) for p in env.split(os.pathsep) if p]
    return [REPO_ROOT / "build" / ("fmus" if fmi == 2 else "fmus3")]


def _resolve_fmu(text: str, folder: Path, fmu_dirs: list[Path]) -> tuple[Path | None, list[Path]]:
    path = Path(text).expanduser()
    if path.is_absolute():
        return (path if path.is_file() else None), [path]
    tried = [folder / path] + [d / path for d in fmu_dirs]
    for candidate in tried:
        if candidate.is_file():
            return candidate.resolve(), tried
    return None, tried


# --------------------------------------------------------------------------- values

def convert_value(variable: Variable, value: Any, text: bool = True) -> Any:
    """A scenario value (TOML value or --set text) -> the Python value for the variable's type.

    text    True: a string is parsed by the variable's type (``--set``, ``--grid``: text is
            all a command line has); False: a string is refused for every type but String
            (a scenario file says ``eps1 = 0.4``; ``eps1 = "0.4"`` is refused, like
            ``stop_time = "300"``)

    Raises ValueError with a user-facing message. Range checks are ``domains.check_value``'s.
    """
    kind = variable.type
    if kind == "Float32":
        kind = "Real"
    elif kind in _INTEGER_RANGES:
        low, high = _INTEGER_RANGES[kind]
        value = convert_value(Variable(variable.name, 0, "Integer", "", "", None, None, None), value, text)
        if not low <= value <= high:
            raise ValueError(f"expects {'an' if kind.startswith('I') else 'a'} {kind} in [{low}, {high}], got {value}")
        return value
    if kind not in ("Real", "Integer", "Enumeration", "Boolean", "String"):
        raise ValueError(f"has type {kind}, which cannot be set from a scenario")
    if isinstance(value, str) and not text and kind != "String":
        article = "an" if kind[0] in "IE" else "a"
        raise ValueError(f"expects {article} {kind}{' number' if kind == 'Real' else ''}, got the string "
                         f"{value!r} (write the value without quotes)")
    if isinstance(value, str):
        text = value.strip()
        if kind == "Real":
            try:
                return float(text)
            except ValueError:
                raise ValueError(f"expects a Real number, got {value!r}") from None
        if kind in ("Integer", "Enumeration"):
            try:
                return int(text)
            except ValueError:
                raise ValueError(f"expects an Integer, got {value!r}") from None
        if kind == "Boolean":
            lowered = text.lower()
            if lowered in ("true", "1", "yes", "on"):
                return True
            if lowered in ("false", "0", "no", "off"):
                return False
            raise ValueError(f"expects a Boolean (true/false), got {value!r}")
        return value
    if kind == "Real":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"expects a Real number, got {value!r}")
        return float(value)
    if kind in ("Integer", "Enumeration"):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"expects an Integer, got {value!r}")
        return value
    if kind == "Boolean":
        if not isinstance(value, bool):
            raise ValueError(f"expects a Boolean, got {value!r}")
        return value
    if not isinstance(value, str):
        raise ValueError(f"expects a String, got {value!r}")
    return value


_INTEGER_RANGES = {"Int8": (-2**7, 2**7 - 1), "UInt8": (0, 2**8 - 1), "Int16": (-2**15, 2**15 - 1),
                   "UInt16": (0, 2**16 - 1), "UInt32": (0, 2**32 - 1), "Int64": (-2**63, 2**63 - 1),
                   "UInt64": (0, 2**64 - 1)}


def parse_assignment(text: str) -> tuple[str, str, str]:
    """``"instance.variable=value"`` -> (instance, variable, value text). Raises ConfigurationError."""
    key, sep, value = text.partition("=")
    instance, dot, variable = key.strip().partition(".")
    if not sep or not dot or not instance or not variable or not value.strip():
        raise ConfigurationError(f"'{text}' is not of the form instance.parameter=value")
    return instance, variable, value


# --------------------------------------------------------------------------- loading + validation

def load_system(scenario: str | os.PathLike, *,
                parameters: Mapping[str, Any] | Iterable[str] | None = None,
                stop_time: float | None = None, step: float | None = None,
                algorithm: str | None = None, output_interval: float | None = None,
                record: list[str] | None = None,
                fmu_dirs: Iterable[os.PathLike] | None = None, fmi: int = 2,
                tolerance: float | None = None, min_step: float | None = None, max_step: float | None = None,
                corrector_iterations: int | None = None, predictor: str | None = None) -> System:
    """Read, merge and validate a scenario; raise ConfigurationError listing every problem.

    scenario        shipped scenario name (``"paper-ideal"``), path of a TOML file, or of an SSP 1.0
                    ``.ssp`` archive / ``.ssd`` file (read by ``orchestrator.ssp.read_ssp``)
    parameters      overrides ``{"instance.parameter": value}`` or ``["instance.parameter=value", ...]``
                    (values may be text, as from ``--set``; converted by the variable's type)
    stop_time, step, algorithm, output_interval, record
                    override the scenario's ``[experiment]`` (s, s, name, s, column names)
    tolerance, min_step, max_step, corrector_iterations, predictor
                    override the step-size control and the predictor-corrector's settings
    fmu_dirs        folders searched for relative FMU paths after the scenario's folder
                    (default: ``default_fmu_dirs(fmi)``)
    fmi             2 or 3: which build folder ``default_fmu_dirs`` gives (build/fmus or
                    build/fmus3); an FMU found elsewhere runs as the FMI version it is (FMI 2.0
                    and 3.0 co-simulation FMUs may be mixed in one system)
    """
    path = resolve_scenario(scenario)
    if path.suffix.lower() in (".ssp", ".ssd"):
        from .ssp import read_ssp
        raw = read_ssp(path)
    else:
        raw = _load_raw(path)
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
        fmu, tried = _resolve_fmu(ri.fmu, ri.folder, dirs)
        if fmu is None:
            problem(f"FMU file '{ri.fmu}' not found (tried {', '.join(str(t) for t in tried)})",
                    ri.name, file=ri.file)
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
            if _set_parameter(inst, var_name, value, lambda m, v=var_name, f=ri.file: problem(m, inst.name, v, f),
                              text=ri.text_values):
                origins[ri.name][var_name] = (ri.file, None)
        for var_name, value in ri.start.items():
            var = variables.get(var_name)
            if var is None:
                problem(_unknown_variable(inst, var_name), ri.name, var_name, ri.file)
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
                problem(f"unknown instance{_suggest(inst_name, known_names)} [{label}]", inst_name, var_name, None)
            continue
        inst = instances[inst_name]
        if _set_parameter(inst, var_name, value,
                          lambda m, v=var_name, lb=label: problem(f"{m} [{lb}]", inst_name, v, None)):
            origins[inst_name][var_name] = (None, label)
    for inst_name, inst in instances.items():
        _check_domains(inst, origins[inst_name], problem)

    # connections
    connections: list[Connection] = []
    raw_connections = raw.connections if raw.connections is not None else []
    if not isinstance(raw_connections, list):
        problem("'connections' must be a list of \"a.output -> b.input\" strings")
        raw_connections = []
    for text in raw_connections:
        match = _CONNECTION_RE.match(text) if isinstance(text, str) else None
        if match is None:
            problem(f"connection {text!r} is not of the form \"instance.output -> instance.input\"")
            continue
        connections.append(Connection(*match.groups()))
    _check_connections(instances, known_names, connections, problem)

    # experiment
    experiment = _build_experiment(raw.experiment, stop_time, step, algorithm, output_interval, record, problem,
                                   {"tolerance": tolerance, "min_step": min_step, "max_step": max_step,
                                    "corrector_iterations": corrector_iterations, "predictor": predictor})
    if experiment is not None and experiment.record is not None:
        for column in experiment.record:
            inst_name, dot, var_name = str(column).partition(".")
            if inst_name not in known_names:
                problem(f"recorded variable '{column}': unknown instance{_suggest(inst_name, known_names)}",
                        inst_name, var_name or None)
            elif inst_name in instances:
                var = instances[inst_name].variables.get(var_name)
                if var is None:
                    problem(f"recorded variable: {_unknown_variable(instances[inst_name], var_name)}",
                            inst_name, var_name)
                elif var.causality != "output" or var.type not in RECORDABLE_TYPES:
                    problem(f"recorded variable must be an output of a numeric or Boolean type, '{var_name}' is "
                            f"a {var.type} {var.causality}", inst_name, var_name)

    if experiment is not None:
        for ri in raw.instances:
            if ri.rate and ri.name in instances:
                inst = instances[ri.name]
                inst.multiplier = _step_multiplier(ri.rate, experiment.step,
                                                   lambda m, r=ri: problem(m, r.name, file=r.file))
                rate = inst.parameters.get("sample_rate", _start_of(inst, "sample_rate"))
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

    sweep = _check_sweep(raw.sweep.get("grid"), instances, known_names, problem)
    sweep_cases = _check_sweep_cases(raw.sweep.get("cases"), instances, known_names, problem)

    warnings = []
    if experiment is not None:
        _check_capabilities(instances, experiment, problem, warnings)
    if not problems:
        _check_algebraic_loops(instances, connections, problem)
        connected = {(c.target, c.target_variable) for c in connections}
        for inst in instances.values():
            for name in inst.inputs:
                if (inst.name, name) not in connected:
                    start = inst.start_values.get(name, inst.variables[name].start)
                    warnings.append(f"{path.name}: input {inst.name}.{name} is not connected;"
                                    f" it keeps its start value {start}")
    if problems:
        raise ConfigurationError(problems, path)
    for w in warnings:
        log.warning(w)
    return System(raw.name or path.stem, raw.description, path, instances, connections, experiment, sweep, warnings,
                  sweep_cases)


def _suggest(name: str, candidates: Iterable[str]) -> str:
    candidates = list(candidates)
    hint = difflib.get_close_matches(name, candidates, n=1)
    if hint:
        return f" (did you mean '{hint[0]}'?)"
    return f" (instances: {', '.join(candidates)})" if candidates else ""


def _unknown_variable(inst: Instance, name: str) -> str:
    hint = difflib.get_close_matches(name, list(inst.variables), n=1)
    return f"unknown variable ({inst.fmu.name} has no '{name}'" + (f"; did you mean '{hint[0]}'?)" if hint else ")")


def _parameter_value(inst: Instance, name: str, value: Any, text: bool = True) -> tuple[Any, str | None]:
    """(converted value, None) or (None, problem message) for setting parameter ``name``."""
    var = inst.variables.get(name)
    if var is None:
        return None, _unknown_variable(inst, name)
    if var.causality != "parameter":
        hint = " (input start values go in [instance.start])" if var.causality == "input" else ""
        return None, f"not a parameter: '{name}' has causality {var.causality}{hint}"
    if var.variability == "constant":
        return None, f"parameter '{name}' is a constant and cannot be set"
    try:
        return convert_value(var, value, text), None
    except ValueError as exc:
        return None, f"parameter {exc}"


def _set_parameter(inst: Instance, name: str, value: Any, problem, text: bool = True) -> bool:
    converted, message = _parameter_value(inst, name, value, text)
    if message is None:
        inst.parameters[name] = converted
        return True
    problem(message)
    return False


def _check_domains(inst: Instance, origins: Mapping[str, tuple], problem) -> None:
    """Every parameter and start value of ``inst`` against its type range and FMI min/max, and the
    relations of the project's blocks (``domains``); ``origins``: variable -> (file, label)."""
    version = inst.model_description.fmiVersion
    for kind, values in (("parameter", inst.parameters), ("start value", inst.start_values)):
        for name, value in values.items():
            message = domains.check_value(inst.variables[name], value, version)
            if message is not None:
                file, label = origins.get(name, (None, None))
                problem(f"{kind} {message}" + (f" [{label}]" if label else ""), inst.name, name, file)
    for name, message in domains.relation_problems(inst):
        file, label = origins.get(name, (None, None))
        problem(f"parameters {message}" + (f" [{label}]" if label else ""), inst.name, name, file)


def _type_name(inst: Instance, var: Variable) -> str:
    """The type as the FMU declares it (FMI 3.0 Float64 and Int32, read as Real and Integer)."""
    if inst.model_description.fmiVersion.startswith("3."):
        return {fmi2: fmi3 for fmi3, fmi2 in FMI3_TYPES.items()}.get(var.type, var.type)
    return var.type


def _check_capabilities(instances: Mapping[str, Instance], experiment: Experiment, problem, warnings: list) -> None:
    """The capability flags of ``<CoSimulation>`` (FMI 2.0 and 3.0) that the chosen master needs.

    Step-size control (``tolerance``) varies the communication step: each FMU must declare
    canHandleVariableCommunicationStepSize. It rejects a step by setting every FMU back to its
    saved state: without canGetAndSetFMUstate on every FMU no step is rejected (the step only
    adapts for the next one), a warning naming the FMUs. canBeInstantiatedOnlyOncePerProcess: at
    most one instance of such an FMU per system (every instance of a run lives in one process; a
    sweep's worker processes run one system at a time and free its instances before the next; see
    docs/fmi-support.md for Dask clusters). needsExecutionTool: a warning, the master cannot know
    whether the tool is installed. (The predictor-corrector's corrector without
    canGetAndSetFMUstate steps that FMU once, uncorrected, and says so at run time.)
    """
    if experiment.tolerance is not None:
        stateless = []
        for inst in instances.values():
            cs = inst.model_description.coSimulation
            if not getattr(cs, "canHandleVariableCommunicationStepSize", False):
                problem(f"step-size control (tolerance = {experiment.tolerance:g}) varies the communication step, "
                        f"but its FMU '{inst.fmu.name}' does not declare canHandleVariableCommunicationStepSize = "
                        "true; run without tolerance (fixed step)", inst.name)
            if not getattr(cs, "canGetAndSetFMUstate", False):
                stateless.append(f"{inst.name} ('{inst.fmu.name}')")
        if stateless:
            warnings.append(f"step-size control cannot reject a step: {', '.join(stateless)} do(es) not declare "
                            "canGetAndSetFMUstate = true, so the step only adapts for the next one")
    once: dict[tuple, list[str]] = {}
    for inst in instances.values():
        md = inst.model_description
        if getattr(md.coSimulation, "canBeInstantiatedOnlyOncePerProcess", False):
            once.setdefault((md.guid, md.coSimulation.modelIdentifier), []).append(inst.name)
    for names in once.values():
        if len(names) > 1:
            fmu = instances[names[0]].fmu.name
            problem(f"its FMU '{fmu}' declares canBeInstantiatedOnlyOncePerProcess, but the system has "
                    f"{len(names)} instances of it ({', '.join(names)}) and runs them all in one process",
                    names[1])
    for inst in instances.values():
        if getattr(inst.model_description.coSimulation, "needsExecutionTool", False):
            warnings.append(f"{inst.name}: its FMU '{inst.fmu.name}' declares needsExecutionTool = true: it runs "
                            "only where its simulation tool is installed (and licensed); if it fails to "
                            "instantiate, that is the likely cause")


def _check_connections(instances, known_names, connections, problem) -> None:
    sources_of: dict[tuple[str, str], list[Connection]] = {}
    for c in connections:
        ok = True
        for inst_name, var_name, role, wanted in ((c.source, c.source_variable, "source", "output"),
                                                  (c.target, c.target_variable, "target", "input")):
            if inst_name not in known_names:
                problem(f"connection '{c}': unknown {role} instance{_suggest(inst_name, known_names)}",
                        inst_name, var_name)
                ok = False
                continue
            if inst_name not in instances:      # its FMU is already reported
                ok = False
                continue
            var = instances[inst_name].variables.get(var_name)
            if var is None:
                problem(f"connection '{c}': {_unknown_variable(instances[inst_name], var_name)}", inst_name, var_name)
                ok = False
            elif var.causality != wanted:
                problem(f"connection '{c}': the {role} must be an {wanted}, but '{var_name}' is a {var.causality}",
                        inst_name, var_name)
                ok = False
        if not ok:
            continue
        src = instances[c.source].variables[c.source_variable]
        dst = instances[c.target].variables[c.target_variable]
        if src.type != dst.type:
            problem(f"connection '{c}': type mismatch, {_type_name(instances[c.source], src)} -> "
                    f"{_type_name(instances[c.target], dst)}", c.target, c.target_variable)
        elif src.type not in CONNECTABLE_TYPES:
            problem(f"connection '{c}': {src.type} variables cannot be connected (supported: "
                    f"{', '.join(CONNECTABLE_TYPES)})", c.target, c.target_variable)
        elif src.type == "Enumeration" and src.declared_type != dst.declared_type:
            problem(f"connection '{c}': enumeration type mismatch, {src.declared_type} -> {dst.declared_type}",
                    c.target, c.target_variable)
        elif src.unit is not None and dst.unit is not None and src.unit != dst.unit:
            problem(f"connection '{c}': unit mismatch, {c.source}.{c.source_variable} is in '{src.unit}'"
                    f" but {c.target}.{c.target_variable} expects '{dst.unit}'", c.target, c.target_variable)
        sources_of.setdefault((c.target, c.target_variable), []).append(c)
    for (inst_name, var_name), conns in sources_of.items():
        if len(conns) > 1:
            froms = ", ".join(f"{c.source}.{c.source_variable}" for c in conns)
            problem(f"input connected {len(conns)} times (from {froms}); an input takes exactly one source",
                    inst_name, var_name)


def _build_experiment(raw: dict, stop_time, step, algorithm, output_interval, record, problem,
                      control: dict | None = None) -> Experiment | None:
    values = dict(raw)
    for key, value in (("stop_time", stop_time), ("step", step), ("algorithm", algorithm),
                       ("output_interval", output_interval), ("record", record)):
        if value is not None:
            values[key] = value
    for key, value in (control or {}).items():
        if value is not None:
            values[key] = value
    ok = True
    numbers = {}
    for key, default in (("start_time", 0.0), ("stop_time", None), ("step", DEFAULT_STEP), ("output_interval", None)):
        value = values.get(key, default)
        if value is None:
            if key == "stop_time":
                problem("experiment.stop_time is missing (s)")
                ok = False
            numbers[key] = None
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            problem(f"experiment.{key} must be a finite number of seconds, got {value!r}")
            ok = False
            continue
        numbers[key] = float(value)
    alg = values.get("algorithm", "gauss-seidel")
    if alg not in ALGORITHMS:
        problem(f"experiment.algorithm must be one of {', '.join(ALGORITHMS)}, got {alg!r}")
        ok = False
    rec = values.get("record")
    if rec is not None and (not isinstance(rec, list) or not all(isinstance(r, str) for r in rec)):
        problem("experiment.record must be a list of \"instance.output\" names")
        ok = False
        rec = None
    control_values = {}
    for key in ("tolerance", "min_step", "max_step"):
        value = values.get(key)
        if value is None:
            control_values[key] = None
        elif isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            problem(f"experiment.{key} must be a positive finite number, got {value!r}")
            ok = False
        else:
            control_values[key] = float(value)
    iterations = values.get("corrector_iterations", 1)
    if isinstance(iterations, bool) or not isinstance(iterations, int) or not 0 <= iterations <= 100:
        problem(f"experiment.corrector_iterations must be a whole number from 0 to 100, got {iterations!r}")
        ok = False
    predictor = values.get("predictor", "extrapolated")
    if predictor not in PREDICTORS:
        problem(f"experiment.predictor must be one of {', '.join(PREDICTORS)}, got {predictor!r}")
        ok = False
    elif control_values.get("tolerance") is not None and iterations == 0:
        problem("experiment.tolerance (step-size control) needs an error estimate: corrector_iterations >= 1 "
                "(--corrector-iterations 1)")
        ok = False
    if control_values.get("tolerance") is not None and alg != "predictor-corrector":
        problem(f"experiment.tolerance (step-size control) needs algorithm = \"predictor-corrector\", not {alg!r}")
        ok = False
    if not ok:
        return None
    start, stop, h, dt = numbers["start_time"], numbers["stop_time"], numbers["step"], numbers["output_interval"]
    lo, hi = control_values["min_step"], control_values["max_step"]
    if lo is not None and hi is not None and lo > hi:
        problem(f"experiment.min_step ({lo} s) is larger than max_step ({hi} s)")
        return None
    if h <= 0:
        problem(f"experiment.step must be > 0, got {h}")
        return None
    if stop < start:
        problem(f"experiment.stop_time ({stop}) is before start_time ({start})")
        return None
    n = (stop - start) / h
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        problem(f"experiment.stop_time - start_time ({stop - start} s) is not a whole number of steps of {h} s")
        return None
    if dt is not None:
        m = dt / h
        if dt <= 0 or round(m) < 1 or abs(m - round(m)) > 1e-9 * max(1.0, m):
            problem(f"experiment.output_interval ({dt} s) must be a positive multiple of the step ({h} s)")
            return None
    return Experiment(stop_time=stop, start_time=start, step=h, algorithm=alg, output_interval=dt, record=rec,
                      tolerance=control_values["tolerance"], min_step=lo, max_step=hi,
                      corrector_iterations=iterations, predictor=predictor)


def _start_of(inst: "Instance", name: str):
    """The modelDescription start value of a variable (converted), or None."""
    var = inst.variables.get(name)
    if var is None or var.start is None:
        return None
    try:
        return float(var.start)
    except (TypeError, ValueError):
        return None


def _step_multiplier(rate: dict, step: float, problem) -> int:
    """The step multiplier of an instance from ``step_multiplier`` (whole) or ``communication_step``
    (s, a whole multiple of the master step); 1 after a problem."""
    if len(rate) > 1:
        problem("give step_multiplier or communication_step, not both")
        return 1
    (key, value), = rate.items()
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        problem(f"{key} must be a positive number, got {value!r}")
        return 1
    if key == "step_multiplier":
        if not isinstance(value, int):
            problem(f"step_multiplier must be a whole number, got {value!r}")
            return 1
        return value
    m = value / step
    if round(m) < 1 or abs(m - round(m)) > 1e-9 * max(1.0, m):
        problem(f"communication_step ({value} s) must be a whole multiple of the master step ({step} s)")
        return 1
    return round(m)


def _check_sweep(grid, instances, known_names, problem) -> dict[str, list]:
    if grid is None:
        return {}
    if not isinstance(grid, dict):
        problem("[sweep] grid must be a table {\"instance.parameter\" = [values, ...]}")
        return {}
    result = {}
    for key, values in grid.items():
        inst_name, dot, var_name = key.partition(".")
        if not isinstance(values, list) or not values:
            problem(f"sweep grid '{key}' must be a non-empty list of values", inst_name, var_name or None)
            continue
        if inst_name not in known_names:
            problem(f"sweep grid '{key}': unknown instance{_suggest(inst_name, known_names)}", inst_name, var_name)
            continue
        if inst_name in instances:
            for value in values:
                message = _parameter_value(instances[inst_name], var_name, value, text=False)[1]
                if message is not None:
                    problem(f"sweep grid: {message}", inst_name, var_name)
                    break
        result[key] = list(values)
    return result


def _check_sweep_cases(cases, instances, known_names, problem) -> dict[str, dict[str, Any]]:
    """``[sweep.cases.<name>]`` tables -> {name: {"instance.parameter": converted value}}."""
    if cases is None:
        return {}
    if not isinstance(cases, dict):
        problem("[sweep] cases must be a table of named tables {\"instance.parameter\" = value}")
        return {}
    result = {}
    for name, values in cases.items():
        if not _NAME_RE.match(str(name)):
            problem(f"sweep case '{name}': the name must be an identifier (it names the case's folder)")
            continue
        if not isinstance(values, dict):
            problem(f"sweep case '{name}' must be a table {{\"instance.parameter\" = value}}")
            continue
        converted = {}
        for key, value in values.items():
            inst_name, dot, var_name = str(key).partition(".")
            if not dot or inst_name not in known_names:
                problem(f"sweep case '{name}': '{key}': unknown instance{_suggest(inst_name, known_names)}",
                        inst_name, var_name or None)
                continue
            if inst_name not in instances:      # its FMU is already reported
                continue
            converted_value, message = _parameter_value(instances[inst_name], var_name, value, text=False)
            if message is not None:
                problem(f"sweep case '{name}': {message}", inst_name, var_name)
                continue
            converted[key] = converted_value
        result[str(name)] = converted
    return result


def feedthrough_graph(instances: Mapping[str, Instance], connections: Iterable[Connection]):
    """Directed graph over outputs ``(instance, output)``: edge o_A -> o_B when o_A feeds an input
    of B on which o_B depends directly. A cycle is an algebraic loop."""
    consumers: dict[tuple[str, str], list[tuple[str, str]]] = {}
    for c in connections:
        target = instances[c.target]
        for out, deps in target.dependencies.items():
            if c.target_variable in deps:
                consumers.setdefault((c.source, c.source_variable), []).append((c.target, out))
    return consumers


def strongly_connected_components(nodes: list, successors: Mapping) -> list[list]:
    """Tarjan's algorithm (iterative); components come out in reverse topological order."""
    index: dict = {}
    low: dict = {}
    on_stack: set = set()
    stack: list = []
    components: list[list] = []
    counter = 0
    for root in nodes:
        if root in index:
            continue
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        work = [(root, iter(successors.get(root, ())))]
        while work:
            node, succs = work[-1]
            advanced = False
            for succ in succs:
                if succ not in index:
                    index[succ] = low[succ] = counter
                    counter += 1
                    stack.append(succ)
                    on_stack.add(succ)
                    work.append((succ, iter(successors.get(succ, ()))))
                    advanced = True
                    break
                if succ in on_stack:
                    low[node] = min(low[node], index[succ])
            if advanced:
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                components.append(component)
    return components


def find_algebraic_loops(instances: Mapping[str, Instance],
                         connections: Iterable[Connection]) -> list[list[tuple[str, str]]]:
    """Every algebraic loop (one shortest cycle per strongly connected component) as a list of outputs."""
    graph = feedthrough_graph(instances, connections)
    nodes = [(i.name, o) for i in instances.values() for o in i.outputs]
    position = {node: n for n, node in enumerate(nodes)}
    loops = []
    for component in strongly_connected_components(nodes, graph):
        if len(component) == 1 and component[0] not in graph.get(component[0], ()):
            continue
        members = set(component)
        start = min(component, key=position.__getitem__)
        # breadth-first search for the shortest way back to start inside the component
        previous = {start: None}
        frontier = [start]
        last = None
        while frontier and last is None:
            next_frontier = []
            for node in frontier:
                successors = graph.get(node, ())
                if start in successors:
                    last = node
                    break
                for succ in successors:
                    if succ in members and succ not in previous:
                        previous[succ] = node
                        next_frontier.append(succ)
            frontier = next_frontier
        cycle = []
        node = last
        while node is not None:
            cycle.append(node)
            node = previous[node]
        loops.append(cycle[::-1])
    return loops


def describe_loop(cycle: list[tuple[str, str]]) -> str:
    """``[("controller","f1"), ("saturation","f1")]`` -> ``"controller -> saturation -> controller"``."""
    names = [cycle[0][0]]
    for inst, _ in cycle[1:]:
        if inst != names[-1]:
            names.append(inst)
    if names[-1] != names[0] or len(names) == 1:
        names.append(names[0])
    return " -> ".join(names)


def _check_algebraic_loops(instances, connections, problem) -> None:
    for cycle in find_algebraic_loops(instances, connections):
        signals = ", ".join(f"{i}.{o}" for i, o in cycle)
        problem(f"algebraic loop among direct-feedthrough blocks: {describe_loop(cycle)}"
                f" (through {signals}); break it with a block without direct feedthrough",
                cycle[0][0], cycle[0][1])
