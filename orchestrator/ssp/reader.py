"""The SSP reader: an ``.ssp`` archive or ``.ssd`` file -> the raw scenario the loader validates.

``read_ssp`` produces the same ``RawScenario`` as the TOML reader, so that
``orchestrator.system.load_system`` validates an SSP exactly as a TOML scenario; see the
package docstring (``orchestrator.ssp``) for what is read and what is refused.
``extract_ssp`` unpacks an archive into a cache keyed by its content.

Builds on ``orchestrator.ssp.common`` and the lower layers of ``orchestrator.system`` (the
data model and the FMU interface reader); the system loader imports this module, never the
other way round.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import urllib.parse
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lxml import etree

from ..core.errors import ConfigurationError, Problem
from ..system.interface import read_interface
from ..system.model import NAME_RE, RawInstance, RawScenario
from .common import FMU_TYPE, NS, OSP_ANNOTATION, EXPERIMENT_ANNOTATION, PARAMETER_SET_TYPE, SSC, SSD_NAME, SSV, \
    schema_problems, ssp_type

__all__ = ["extract_ssp", "read_ssp"]


def extract_ssp(path: str | os.PathLike) -> Path:
    """Extract an ``.ssp`` archive, once per content.

    The folder is a cache keyed by the archive's content (SHA-256), so a sweep's workers
    share one copy and a changed archive gets a new one.

    Parameters
    ----------
    path : str or os.PathLike
        The archive.

    Returns
    -------
    pathlib.Path
        The folder it is extracted into.

    Raises
    ------
    ValueError
        If a member points outside the archive (an absolute path or ``..``).
    OSError, zipfile.BadZipFile
        If the archive cannot be read or extracted.
    """
    path = Path(path)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:20]
    folder = Path(tempfile.gettempdir()) / "quadrotor-fmi-ssp" / digest
    if (folder / SSD_NAME).is_file():
        return folder
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f"{digest}.", dir=folder.parent))
    try:
        with zipfile.ZipFile(path) as archive:
            for member in archive.infolist():
                target = Path(member.filename)
                if target.is_absolute() or ".." in target.parts:
                    raise ValueError(f"archive member '{member.filename}' points outside the archive")
            archive.extractall(staging)
        try:
            os.replace(staging, folder)
        except OSError:       # extracted concurrently by another process: use theirs
            shutil.rmtree(staging, ignore_errors=True)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return folder


@dataclass
class _Where:
    """Where in which file an SSD element is, for messages.

    Parameters
    ----------
    label : str
        ``"SystemStructure.ssd"`` (in an archive) or the ``.ssd`` / ``.ssv`` file's name.
    """

    label: str

    def at(self, element: etree._Element, what: str) -> str:
        return f"{self.label}:{element.sourceline}: {what}"


def _describe(element: etree._Element) -> str:
    tag = etree.QName(element).localname
    if tag == "Connection":
        return (f"<Connection {element.get('startElement', '')}.{element.get('startConnector', '')}"
                f" -> {element.get('endElement', '')}.{element.get('endConnector', '')}>")
    name = element.get("name")
    return f"<{tag} '{name}'>" if name is not None else f"<{tag}>"


def _resolve_uri(uri: str, base: Path) -> Path | None:
    """A relative URI (``resources/Controller.fmu``, ``./x.ssv``) or a ``file:`` URI -> path;
    None for schemes this reader cannot follow."""
    parsed = urllib.parse.urlparse(uri)
    if parsed.scheme == "file":
        return Path(urllib.parse.unquote(parsed.path))
    if parsed.scheme and len(parsed.scheme) > 1:        # "pack:", "http:", ...; "C:" is a drive
        return None
    return base / urllib.parse.unquote(uri)


def _parameter_value(element: etree._Element) -> tuple[str | None, Any, str | None]:
    """(type, value, unit) of one ``ssv:Parameter`` (type None: unsupported)."""
    for child in element:
        if not isinstance(child.tag, str) or child.tag == f"{SSV}Annotations":
            continue
        kind = etree.QName(child).localname
        text = child.get("value")
        if kind == "Real":
            return "Real", float(text.replace("INF", "inf")), child.get("unit")
        if kind == "Integer":
            return "Integer", int(text), None
        if kind == "Boolean":
            return "Boolean", text.strip() in ("true", "1"), None
        if kind == "String":
            return "String", text, None
        return None, text, None
    return None, None, None


def read_ssp(path: str | os.PathLike) -> RawScenario:
    """Read an ``.ssp`` archive or an ``.ssd`` file into the raw scenario ``load_system`` validates.

    Parameters
    ----------
    path : str or os.PathLike
        An ``.ssp`` archive, or an ``.ssd`` file next to the FMUs it names.

    Returns
    -------
    RawScenario
        Its instances, connections and experiment; the structural problems of the SSD (schema
        errors, unsupported SSP features, connectors and bound values that do not match the
        FMU) are collected in its ``problems``.

    Raises
    ------
    ConfigurationError
        If the archive or file cannot be read at all, or does not validate against SSP 1.0.
    """
    path = Path(path)
    if path.suffix.lower() == ".ssp":
        if not zipfile.is_zipfile(path):
            raise ConfigurationError("not an SSP archive (not a zip file)", path)
        try:
            folder = extract_ssp(path)
        except (OSError, ValueError, zipfile.BadZipFile) as exc:
            raise ConfigurationError(f"cannot extract the SSP archive: {exc}", path) from None
        ssd_file = folder / SSD_NAME
        if not ssd_file.is_file():
            raise ConfigurationError(f"the archive holds no {SSD_NAME}", path)
        where = _Where(SSD_NAME)
    else:
        folder, ssd_file, where = path.parent, path, _Where(path.name)
    try:
        tree = etree.parse(str(ssd_file))
    except etree.XMLSyntaxError as exc:
        raise ConfigurationError(f"{where.label}: not well-formed XML: {exc}", path) from None
    except OSError as exc:
        raise ConfigurationError(f"cannot read {where.label}: {exc}", path) from None
    root = tree.getroot()
    schema = schema_problems(root, where.label)
    if schema:
        raise ConfigurationError([Problem(f"does not validate against SSP 1.0: {p}", path) for p in schema], path)

    problems: list = []

    def problem(element, message, instance=None, variable=None, label: _Where = where):
        problems.append(Problem(label.at(element, f"{_describe(element)}: {message}"), path, instance, variable))

    system_el = root.find("ssd:System", NS)
    raw = RawScenario(path, (system_el.get("description") or root.get("description") or "").strip(),
                       [], [], {}, {}, problems=problems)
    raw.name = root.get("name") or path.stem

    for tag in ("ssd:Connectors", "ssd:SignalDictionaries", "ssd:Elements/ssd:SignalDictionaryReference"):
        for element in system_el.iterfind(tag, NS):
            problem(element, "not supported by this orchestrator (system-level connectors and signal"
                             " dictionaries); connect components directly")
    for nested in system_el.iterfind("ssd:Elements/ssd:System", NS):
        problem(nested, "nested systems are not supported; flatten the system")

    # components
    interfaces: dict[str, dict] = {}      # instance -> FMU variables (for connector checks)
    declared: dict[str, dict[str, str]] = {}   # instance -> connector name -> kind
    by_name: dict[str, Any] = {}
    for component in system_el.iterfind("ssd:Elements/ssd:Component", NS):
        name = component.get("name")
        if not NAME_RE.match(name):
            problem(component, "the name must be an identifier (letters, digits, _) to be addressed as"
                               " instance.variable")
            continue
        if name in by_name:
            problem(component, "a second element of this name", name)
            continue
        component_type = component.get("type", FMU_TYPE)
        implementation = component.get("implementation", "any")
        fmu_path = None
        if component_type != FMU_TYPE:
            problem(component, f"type '{component_type}' is not supported (only {FMU_TYPE})", name)
        elif implementation == "ModelExchange":
            problem(component, "implementation='ModelExchange' is not supported (Co-Simulation only)", name)
        else:
            fmu_path = _resolve_uri(component.get("source"), ssd_file.parent)
            if fmu_path is None:
                problem(component, f"source '{component.get('source')}': only relative and file: URIs"
                                   " are supported", name)
            elif not fmu_path.is_file():
                problem(component, f"source '{component.get('source')}' not found"
                                   + (" in the archive" if path.suffix.lower() == ".ssp" else
                                      f" (looked for {fmu_path})"), name)
                fmu_path = None
        inst = RawInstance(name, str(fmu_path) if fmu_path else None, folder, path, {}, {})
        raw.instances.append(inst)
        by_name[name] = inst
        declared[name] = {c.get("name"): c.get("kind") for c in component.iterfind("ssd:Connectors/ssd:Connector", NS)}
        variables = None
        if fmu_path is not None:
            try:
                variables = read_interface(fmu_path)[1]
            except Exception:        # load_system reports the unreadable FMU
                variables = None
        interfaces[name] = variables or {}
        if variables:
            for connector in component.iterfind("ssd:Connectors/ssd:Connector", NS):
                _check_connector(connector, name, variables, fmu_path.name, problem)
        for mapping in component.iterfind("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterMapping", NS):
            problem(mapping, "parameter mappings are not supported; name the FMU variables directly", name)
        for binding in component.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            for var_name, value, unit, element, label in _binding_values(binding, ssd_file.parent, fmu_path,
                                                                         where, problem, name):
                _bind(inst, interfaces[name], var_name, value, unit, element, label, problem)

    # system-level bindings: names are <component>.<variable>; they take priority
    for binding in system_el.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        if binding.find("ssd:ParameterMapping", NS) is not None:
            problem(binding, "parameter mappings are not supported; name the FMU variables directly")
        for full_name, value, unit, element, label in _binding_values(binding, ssd_file.parent, None,
                                                                      where, problem, None):
            inst_name, dot, var_name = full_name.partition(".")
            if not dot or inst_name not in by_name:
                problem(element, f"system-level parameter '{full_name}' names no component"
                                 f" (expected <component>.<variable>; components: {', '.join(by_name)})",
                        label=label)
                continue
            _bind(by_name[inst_name], interfaces[inst_name], var_name, value, unit, element, label, problem)

    # connections
    for connection in system_el.iterfind("ssd:Connections/ssd:Connection", NS):
        start, end = connection.get("startElement"), connection.get("endElement")
        start_c, end_c = connection.get("startConnector"), connection.get("endConnector")
        if start is None or end is None:
            problem(connection, "connections to system-level connectors are not supported")
            continue
        if any(isinstance(child.tag, str) and etree.QName(child).localname not in
               ("ConnectionGeometry", "Annotations") for child in connection):
            problem(connection, "connection transformations are not supported", end, end_c)
            continue
        ok = True
        for element_name, connector_name in ((start, start_c), (end, end_c)):
            if element_name in declared and connector_name not in declared[element_name]:
                problem(connection, f"element '{element_name}' declares no connector '{connector_name}'",
                        element_name, connector_name)
                ok = False
        if not ok:
            continue
        # start/end do not imply the direction (SSP 1.0): orient by the connector kinds
        if declared.get(start, {}).get(start_c) == "input" and declared.get(end, {}).get(end_c) == "output":
            start, start_c, end, end_c = end, end_c, start, start_c
        raw.connections.append(f"{start}.{start_c} -> {end}.{end_c}")

    # experiment
    experiment = root.find("ssd:DefaultExperiment", NS)
    if experiment is not None:
        for attribute, key in (("startTime", "start_time"), ("stopTime", "stop_time")):
            if experiment.get(attribute) is not None:
                raw.experiment[key] = float(experiment.get(attribute).replace("INF", "inf"))
        osp = experiment.find(f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']"
                              "/osp:Algorithm/osp:FixedStepAlgorithm", NS)
        if osp is not None and osp.get("baseStepSize"):
            raw.experiment["step"] = _number(osp, "baseStepSize", problem)
        ours = experiment.find(f"ssd:Annotations/ssc:Annotation[@type='{EXPERIMENT_ANNOTATION}']/qf:Experiment", NS)
        if ours is not None:
            for attribute, key in (("step", "step"), ("outputInterval", "output_interval")):
                if ours.get(attribute) is not None:
                    raw.experiment[key] = _number(ours, attribute, problem)
            if ours.get("algorithm") is not None:
                raw.experiment["algorithm"] = ours.get("algorithm")
            if ours.get("record") is not None:
                raw.experiment["record"] = ours.get("record").split()
            for attribute, key in (("tolerance", "tolerance"), ("minStep", "min_step"), ("maxStep", "max_step")):
                if ours.get(attribute) is not None:
                    raw.experiment[key] = _number(ours, attribute, problem)
            if ours.get("correctorIterations") is not None:
                try:
                    raw.experiment["corrector_iterations"] = int(ours.get("correctorIterations"))
                except ValueError:
                    problem(ours, f"correctorIterations = {ours.get('correctorIterations')!r} is not a whole number")
            if ours.get("predictor") is not None:
                raw.experiment["predictor"] = ours.get("predictor")
        raw.experiment = {k: v for k, v in raw.experiment.items() if v is not None}
    return raw


def _number(element, attribute, problem):
    try:
        return float(element.get(attribute))
    except ValueError:
        problem(element, f"{attribute}='{element.get(attribute)}' is not a number")
        return None


def _check_connector(connector, inst_name, variables, fmu_name, problem) -> None:
    name, causality = connector.get("name"), connector.get("kind")   # SSP's attribute "kind": the causality
    var = variables.get(name)
    if var is None:
        problem(connector, f"{fmu_name} has no variable '{name}'", inst_name, name)
        return
    if causality in ("input", "output", "parameter") and var.causality != causality:
        problem(connector, f"kind '{causality}', but {fmu_name} declares '{name}' with causality {var.causality}",
                inst_name, name)
    type_el = next((c for c in connector if isinstance(c.tag, str) and c.tag.startswith(SSC)), None)
    if type_el is None:
        return
    kind_of = etree.QName(type_el).localname
    if kind_of != ssp_type(var.type):
        problem(connector, f"type {kind_of}, but {fmu_name} declares '{name}' as {var.type}", inst_name, name)
    elif kind_of == "Real" and type_el.get("unit") and var.unit and type_el.get("unit") != var.unit:
        problem(connector, f"unit '{type_el.get('unit')}', but {fmu_name} declares '{name}' in '{var.unit}'"
                           " (no unit conversion here)", inst_name, name)


def _binding_values(binding, base: Path, fmu_path: Path | None, where: _Where, problem, inst_name):
    """Yield (name, value, unit, element, where) of every parameter a ParameterBinding sets."""
    binding_type = binding.get("type", PARAMETER_SET_TYPE)
    if binding_type != PARAMETER_SET_TYPE:
        problem(binding, f"type '{binding_type}' is not supported (only {PARAMETER_SET_TYPE})", inst_name)
        return
    source = binding.get("source")
    prefix = binding.get("prefix", "")
    if source is not None:
        if binding.get("sourceBase", "SSD") == "component":
            problem(binding, "sourceBase='component' (a file inside the FMU) is not supported", inst_name)
            return
        file = _resolve_uri(source, base)
        if file is None or not file.is_file():
            problem(binding, f"source '{source}' not found", inst_name)
            return
        label = _Where(source)
        try:
            parameter_set = etree.parse(str(file)).getroot()
        except etree.XMLSyntaxError as exc:
            problem(binding, f"source '{source}' is not well-formed XML: {exc}", inst_name)
            return
        schema = schema_problems(parameter_set, source)
        if schema:
            for p in schema:
                problem(binding, f"source does not validate against SSP 1.0: {p}", inst_name)
            return
    else:
        parameter_set = binding.find("ssd:ParameterValues/ssv:ParameterSet", NS)
        label = where
        if parameter_set is None:
            values = binding.find("ssd:ParameterValues", NS)
            if values is not None and len(values):
                problem(binding, "inline ParameterValues must be an ssv:ParameterSet", inst_name)
            return
    for parameter in parameter_set.iterfind("ssv:Parameters/ssv:Parameter", NS):
        name = parameter.get("name")
        if prefix:
            if not name.startswith(prefix):
                continue
            name = name[len(prefix):]
        try:
            kind, value, unit = _parameter_value(parameter)
        except (TypeError, ValueError):
            problem(parameter, "unreadable value", inst_name, name, label=label)
            continue
        if kind is None:
            problem(parameter, "only Real, Integer, Boolean and String values are supported", inst_name, name,
                    label=label)
            continue
        yield name, value, unit, parameter, label


def _bind(inst, variables: dict, name: str, value, unit, element, label: _Where, problem) -> None:
    """Route one bound value: an input's start value, else a parameter (validated by load_system)."""
    var = variables.get(name)
    if var is not None and unit and var.unit and unit != var.unit:
        problem(element, f"value in '{unit}', but '{name}' is in '{var.unit}' (no unit conversion here)",
                inst.name, name, label=label)
        return
    if var is not None and var.causality == "input":
        inst.start[name] = value
    else:
        inst.parameters[name] = value
