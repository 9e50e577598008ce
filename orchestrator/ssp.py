"""SSP 1.0 (System Structure and Parameterization): a System as an ``.ssp`` archive, and back.

``export_ssp(system, "paper-ideal.ssp")`` writes a zip archive holding

- ``SystemStructure.ssd``: one ``ssd:System`` with one ``ssd:Component`` per instance
  (``source="resources/<File>.fmu"``, type ``application/x-fmu-sharedlibrary``), its
  ``Connectors`` (every input, output and parameter of the FMU, with ``ssc:Real unit=...``),
  ``ParameterBindings`` with an inline ``ssv:ParameterSet`` of the values the scenario sets
  (parameters and input start values, ``--set`` overrides included), the ``Connections``,
  the ``Units`` (SI base-unit exponents, from the FMUs' UnitDefinitions) and the
  ``DefaultExperiment`` (start and stop time). Its annotations carry the master step for the
  Open Simulation Platform (``com.opensimulationplatform``: ``osp:FixedStepAlgorithm
  baseStepSize``) and this orchestrator's experiment (``org.quadrotor-fmi.experiment``:
  step, algorithm, output interval, recorded columns); other tools ignore what they do not know.
- ``resources/<File>.fmu``: the FMUs, byte for byte.

With ``parameter_values="ssv"`` the parameter sets are written as ``resources/<instance>.ssv``
files referenced by ``ParameterBinding source=...`` instead of inline.
The SSD and every parameter set validate against the SSP 1.0 schema that fmpy ships
(:func:`validate_ssp` checks an archive or a file).

``read_ssp(path)`` reads an ``.ssp`` archive or an ``.ssd`` file (next to the FMUs it names)
into the raw scenario that ``system.load_system`` validates exactly as a TOML scenario, so
``load_system("paper-ideal.ssp")`` and ``python -m orchestrator run paper-ideal.ssp`` work, and
problems come as the same ``ConfigurationError``, naming the file, the SSD line and element.
Read: components (FMUs only), their connectors (checked against the FMU), connections
(oriented by connector kind; no transformations), parameter bindings of components and of
the system (inline or ``.ssv`` files; system-level names are ``<component>.<variable>``
and take priority), the default experiment and the annotations above. Not supported
(reported as problems): nested systems, system-level connectors, parameter mappings,
connection transformations, signal dictionaries.

Other tools and the bindings written here: libcosim (``libcosimpy``) applies them;
fmpy's ``simulate_ssp`` ignores every ParameterBinding, and ecos (``ecospy``) ignores
inline ones: pass the parameter values to those two explicitly (``orchestrator.interop``
does).
"""
from __future__ import annotations

import datetime
import hashlib
import math
import os
import shutil
import tempfile
import urllib.parse
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

from lxml import etree

SSD_NAME = "SystemStructure.ssd"
RESOURCES = "resources"
FMU_TYPE = "application/x-fmu-sharedlibrary"
PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"
EXPERIMENT_ANNOTATION = "org.quadrotor-fmi.experiment"
OSP_ANNOTATION = "com.opensimulationplatform"

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "qf": "urn:quadrotor-fmi:ssp:experiment:1",
}
_SSD, _SSC, _SSV = (f"{{{NS[k]}}}" for k in ("ssd", "ssc", "ssv"))
_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_CONNECTOR_KINDS = {"input": "input", "output": "output", "parameter": "parameter"}
_TYPE_ELEMENTS = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "String": "String",
                  "Enumeration": "Enumeration"}


def _ssp_type(fmi_type: str) -> str:
    """The SSP 1.0 type of an FMI 2.0 or 3.0 variable type (``Float64`` -> ``Real``, ``Int32`` -> ``Integer``)."""
    if fmi_type.startswith("Float"):
        return "Real"
    if fmi_type.startswith(("Int", "UInt")):
        return "Integer"
    return fmi_type if fmi_type in _TYPE_ELEMENTS else "String"


# --------------------------------------------------------------------------- schema

def _schema_dir() -> Path:
    import fmpy.ssp
    return Path(fmpy.ssp.__file__).resolve().parent / "schema"


_schemas: dict[str, etree.XMLSchema] = {}


def _schema(name: str) -> etree.XMLSchema:
    if name not in _schemas:
        _schemas[name] = etree.XMLSchema(etree.parse(str(_schema_dir() / name)))
    return _schemas[name]


def schema_problems(root: etree._Element, label: str) -> list[str]:
    """SSP 1.0 schema errors of an SSD (``ssd:SystemStructureDescription``) or SSV
    (``ssv:ParameterSet``) element, as ``"<label>:<line>: <message>"``; [] when it validates.
    Inline parameter sets inside an SSD are validated too (the SSD schema admits any XML there)."""
    if root.tag == f"{_SSV}ParameterSet":
        schema = _schema("SystemStructureParameterValues.xsd")
    elif root.tag == f"{_SSD}SystemStructureDescription":
        schema = _schema("SystemStructureDescription.xsd")
    else:
        return [f"{label}:{root.sourceline or 1}: root element {root.tag} is neither"
                " ssd:SystemStructureDescription nor ssv:ParameterSet"]
    problems = []
    if not schema.validate(root):
        problems += [f"{label}:{e.line}: {e.message}" for e in schema.error_log]
    if root.tag == f"{_SSD}SystemStructureDescription":
        for inline in root.iterfind(".//ssd:ParameterValues/ssv:ParameterSet", NS):
            copy = etree.fromstring(etree.tostring(inline))
            if not _schema("SystemStructureParameterValues.xsd").validate(copy):
                offset = (inline.sourceline or 1) - 1
                problems += [f"{label}:{e.line + offset}: {e.message}"
                             for e in _schema("SystemStructureParameterValues.xsd").error_log]
    return problems


def validate_ssp(path: str | os.PathLike) -> list[str]:
    """Schema problems of an ``.ssp`` archive (its SSD and every ``.ssv`` in it) or of an
    ``.ssd`` / ``.ssv`` file; [] when everything validates against SSP 1.0."""
    path = Path(path)
    problems = []
    if zipfile.is_zipfile(path):
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            if SSD_NAME not in names:
                return [f"{path.name}: no {SSD_NAME} in the archive"]
            for name in names:
                if name == SSD_NAME or name.endswith(".ssv"):
                    try:
                        root = etree.fromstring(archive.read(name))
                    except etree.XMLSyntaxError as exc:
                        problems.append(f"{name}: not well-formed XML: {exc}")
                        continue
                    problems += schema_problems(root, name)
        return problems
    try:
        root = etree.parse(str(path)).getroot()
    except (OSError, etree.XMLSyntaxError) as exc:
        return [f"{path.name}: cannot read XML: {exc}"]
    return schema_problems(root, path.name)


# --------------------------------------------------------------------------- export

def _xml_double(value: float) -> str:
    """A float in xs:double lexical form that reads back to the same double."""
    value = float(value)
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        return "INF" if value > 0 else "-INF"
    return repr(value)


def _generation_time() -> str:
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    moment = (datetime.datetime.fromtimestamp(int(epoch), datetime.timezone.utc) if epoch
              else datetime.datetime.now(datetime.timezone.utc))
    return moment.replace(microsecond=0).isoformat().replace("+00:00", "Z")


def _project_version() -> str:
    try:
        from importlib.metadata import version
        return version("quadrotor-fmi")
    except Exception:
        return "0.1.0"


def _resource_names(system) -> dict[Path, str]:
    """FMU file -> its name under resources/ (the file name; made unique when two differ)."""
    names: dict[Path, str] = {}
    taken: set[str] = set()
    for inst in system.instances.values():
        fmu = Path(inst.fmu).resolve()
        if fmu in names:
            continue
        name = fmu.name
        if name in taken:
            name = f"{inst.name}_{fmu.name}"
        taken.add(name)
        names[fmu] = name
    return names


def _parameter_set(name: str, values: dict[str, Any], variables: dict, units: dict) -> etree._Element:
    """``ssv:ParameterSet`` of ``values`` ({variable: value}) with the Units they use."""
    root = etree.Element(f"{_SSV}ParameterSet", nsmap={"ssv": NS["ssv"], "ssc": NS["ssc"]},
                         version="1.0", name=name)
    parameters = etree.SubElement(root, f"{_SSV}Parameters")
    used = []
    for var_name, value in values.items():
        var = variables[var_name]
        kind = _ssp_type(var.type)
        parameter = etree.SubElement(parameters, f"{_SSV}Parameter", name=var_name)
        if kind == "Real":
            attrib = {"value": _xml_double(value)}
            if var.unit:
                attrib["unit"] = var.unit
                if var.unit not in used:
                    used.append(var.unit)
            etree.SubElement(parameter, f"{_SSV}Real", attrib)
        elif kind in ("Integer", "Enumeration"):
            if not -2**31 <= int(value) < 2**31:
                raise ValueError(f"{name}.{var_name} = {value} ({var.type}): SSP 1.0 Integer values are 32-bit "
                                 "(xs:int), so it cannot be written to an SSP file")
            etree.SubElement(parameter, f"{_SSV}Integer", value=str(int(value)))
        elif kind == "Boolean":
            etree.SubElement(parameter, f"{_SSV}Boolean", value="true" if value else "false")
        else:
            etree.SubElement(parameter, f"{_SSV}String", value=str(value))
    defined = [u for u in used if u in units]
    if defined:
        root.append(_units_element(f"{_SSV}Units", defined, units))
    return root


def _units_element(tag: str, names: Iterable[str], units: dict) -> etree._Element:
    element = etree.Element(tag)
    for name in names:
        u = etree.SubElement(element, f"{_SSC}Unit", name=name)
        unit = units[name].baseUnit       # fmpy: None when the FMU's Unit has no BaseUnit
        base = {}
        if unit is not None:
            base = {key: str(getattr(unit, key)) for key in _BASE_UNITS if getattr(unit, key, 0)}
            if (unit.factor or 1.0) != 1.0:
                base["factor"] = _xml_double(unit.factor)
            if (unit.offset or 0.0) != 0.0:
                base["offset"] = _xml_double(unit.offset)
        etree.SubElement(u, f"{_SSC}BaseUnit", base)
    return element


def system_structure(system, *, parameter_values: str = "inline") -> tuple[etree._Element, dict[str, etree._Element]]:
    """The SSD root element of ``system`` and its external parameter sets ``{archive path: root}``
    (empty unless ``parameter_values="ssv"``)."""
    if parameter_values not in ("inline", "ssv"):
        raise ValueError(f"parameter_values must be 'inline' or 'ssv', got {parameter_values!r}")
    exp = system.experiment
    resources = _resource_names(system)
    root = etree.Element(f"{_SSD}SystemStructureDescription",
                         # every namespace on the root: libcosim's parser (boost property_tree) takes
                         # an xmlns attribute on the annotation's element for the algorithm's name
                         nsmap={k: NS[k] for k in ("ssd", "ssc", "ssv", "osp", "qf")},
                         version="1.0", name=system.name,
                         generationTool=f"quadrotor-fmi {_project_version()}",
                         generationDateAndTime=_generation_time())
    if system.description:
        root.set("description", system.description)
    sys_el = etree.SubElement(root, f"{_SSD}System", name=system.name)
    if system.description:
        sys_el.set("description", system.description)
    elements = etree.SubElement(sys_el, f"{_SSD}Elements")

    units: dict[str, Any] = {}            # unit name -> fmpy Unit (first definition wins)
    used_units: list[str] = []
    for inst in system.instances.values():
        for unit in inst.model_description.unitDefinitions:
            units.setdefault(unit.name, unit)
    external: dict[str, etree._Element] = {}
    for inst in system.instances.values():
        component = etree.SubElement(elements, f"{_SSD}Component", name=inst.name, type=FMU_TYPE,
                                     source=f"{RESOURCES}/{resources[Path(inst.fmu).resolve()]}")
        connectors = etree.SubElement(component, f"{_SSD}Connectors")
        for var in inst.variables.values():
            kind = _CONNECTOR_KINDS.get(var.causality)
            if kind is None:
                continue
            connector = etree.SubElement(connectors, f"{_SSD}Connector", name=var.name, kind=kind)
            if var.description:
                connector.set("description", var.description)
            ssp_type = _ssp_type(var.type)
            if ssp_type == "Real":
                type_el = etree.SubElement(connector, f"{_SSC}Real")
                if var.unit:
                    type_el.set("unit", var.unit)
                    if var.unit not in used_units:
                        used_units.append(var.unit)
            elif ssp_type == "Enumeration":
                declared = next((v.declaredType for v in inst.model_description.modelVariables
                                 if v.name == var.name), None)
                etree.SubElement(connector, f"{_SSC}Enumeration",
                                 name=getattr(declared, "name", None) or var.name)
            else:
                etree.SubElement(connector, f"{_SSC}{ssp_type}")
        values = {**inst.start_values, **inst.parameters}
        if values:
            bindings = etree.SubElement(component, f"{_SSD}ParameterBindings")
            parameter_set = _parameter_set(inst.name, values, inst.variables, units)
            if parameter_values == "inline":
                binding = etree.SubElement(bindings, f"{_SSD}ParameterBinding")
                etree.SubElement(binding, f"{_SSD}ParameterValues").append(parameter_set)
            else:
                target = f"{RESOURCES}/{inst.name}.ssv"
                external[target] = parameter_set
                etree.SubElement(bindings, f"{_SSD}ParameterBinding", source=target)
    if system.connections:
        connections = etree.SubElement(sys_el, f"{_SSD}Connections")
        for c in system.connections:
            etree.SubElement(connections, f"{_SSD}Connection", startElement=c.source,
                             startConnector=c.source_variable, endElement=c.target,
                             endConnector=c.target_variable)
    defined = [u for u in used_units if u in units]
    if defined:
        root.append(_units_element(f"{_SSD}Units", defined, units))

    experiment = etree.SubElement(root, f"{_SSD}DefaultExperiment",
                                  startTime=_xml_double(exp.start_time), stopTime=_xml_double(exp.stop_time))
    annotations = etree.SubElement(experiment, f"{_SSD}Annotations")
    osp = etree.SubElement(annotations, f"{_SSC}Annotation", type=OSP_ANNOTATION)
    algorithm = etree.SubElement(osp, f"{{{NS['osp']}}}Algorithm")
    etree.SubElement(algorithm, f"{{{NS['osp']}}}FixedStepAlgorithm", baseStepSize=_xml_double(exp.step))
    ours = etree.SubElement(annotations, f"{_SSC}Annotation", type=EXPERIMENT_ANNOTATION)
    attrib = {"step": _xml_double(exp.step), "algorithm": exp.algorithm}
    if exp.output_interval is not None:
        attrib["outputInterval"] = _xml_double(exp.output_interval)
    if exp.record is not None:
        attrib["record"] = " ".join(exp.record)
    # the predictor-corrector's settings and step-size control (when not the defaults)
    for key, attribute in (("tolerance", "tolerance"), ("min_step", "minStep"), ("max_step", "maxStep")):
        if getattr(exp, key, None) is not None:
            attrib[attribute] = _xml_double(getattr(exp, key))
    if getattr(exp, "corrector_iterations", 1) != 1:
        attrib["correctorIterations"] = str(exp.corrector_iterations)
    if getattr(exp, "predictor", "extrapolated") != "extrapolated":
        attrib["predictor"] = exp.predictor
    etree.SubElement(ours, f"{{{NS['qf']}}}Experiment", attrib)
    return root, external


def _xml_bytes(root: etree._Element) -> bytes:
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def export_ssp(system, out_path: str | os.PathLike, *, parameter_values: str = "inline") -> Path:
    """Write ``system`` (a validated System) as an SSP 1.0 archive ``out_path``; returns its path.

    parameter_values  ``"inline"`` (default): each component's parameter set inside the SSD;
                      ``"ssv"``: as ``resources/<instance>.ssv`` files the SSD references.
    The archive is checked against the SSP 1.0 schema before it is written (ValueError with
    the schema's messages if it does not validate; that would be a bug here).
    """
    out = Path(out_path)
    root, external = system_structure(system, parameter_values=parameter_values)
    problems = schema_problems(root, SSD_NAME)
    for name, parameter_set in external.items():
        problems += schema_problems(parameter_set, name)
    if problems:
        raise ValueError("the SSD written for {} does not validate:\n  {}".format(system.name, "\n  ".join(problems)))
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".partial")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(SSD_NAME, _xml_bytes(root))
        for name, parameter_set in external.items():
            archive.writestr(name, _xml_bytes(parameter_set))
        for fmu, name in _resource_names(system).items():
            # FMUs are zip archives already: stored, not deflated again
            archive.write(fmu, f"{RESOURCES}/{name}", compress_type=zipfile.ZIP_STORED)
    os.replace(partial, out)
    return out


# --------------------------------------------------------------------------- import

def extract_ssp(path: str | os.PathLike) -> Path:
    """The folder an ``.ssp`` archive is extracted into (a cache keyed by its content, so a
    sweep's workers share one copy and a changed archive gets a new one)."""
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
    """Where in which file an SSD element is, for messages."""

    label: str          # "SystemStructure.ssd" (in an archive) or the .ssd / .ssv file name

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
        if not isinstance(child.tag, str) or child.tag == f"{_SSV}Annotations":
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


def read_ssp(path: str | os.PathLike):
    """An ``.ssp`` archive or ``.ssd`` file -> the raw scenario ``system.load_system`` validates.

    Structural problems of the SSD (schema errors, unsupported SSP features, connectors and
    bound values that do not match the FMU) are collected in the result's ``problems``; an
    archive or file that cannot be read at all raises ConfigurationError.
    """
    from .system import ConfigurationError, Problem, _NAME_RE, _RawInstance, _RawScenario, read_interface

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
    raw = _RawScenario(path, (system_el.get("description") or root.get("description") or "").strip(),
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
        if not _NAME_RE.match(name):
            problem(component, "the name must be an identifier (letters, digits, _) to be addressed as"
                               " instance.variable")
            continue
        if name in by_name:
            problem(component, "a second element of this name", name)
            continue
        kind = component.get("type", FMU_TYPE)
        implementation = component.get("implementation", "any")
        fmu_path = None
        if kind != FMU_TYPE:
            problem(component, f"type '{kind}' is not supported (only {FMU_TYPE})", name)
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
        inst = _RawInstance(name, str(fmu_path) if fmu_path else None, folder, path, {}, {})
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
    name, kind = connector.get("name"), connector.get("kind")
    var = variables.get(name)
    if var is None:
        problem(connector, f"{fmu_name} has no variable '{name}'", inst_name, name)
        return
    if kind in ("input", "output", "parameter") and var.causality != kind:
        problem(connector, f"kind '{kind}', but {fmu_name} declares '{name}' with causality {var.causality}",
                inst_name, name)
    type_el = next((c for c in connector if isinstance(c.tag, str) and c.tag.startswith(_SSC)), None)
    if type_el is None:
        return
    kind_of = etree.QName(type_el).localname
    if kind_of != _ssp_type(var.type):
        problem(connector, f"type {kind_of}, but {fmu_name} declares '{name}' as {var.type}", inst_name, name)
    elif kind_of == "Real" and type_el.get("unit") and var.unit and type_el.get("unit") != var.unit:
        problem(connector, f"unit '{type_el.get('unit')}', but {fmu_name} declares '{name}' in '{var.unit}'"
                           " (no unit conversion here)", inst_name, name)


def _binding_values(binding, base: Path, fmu_path: Path | None, where: _Where, problem, inst_name):
    """Yield (name, value, unit, element, where) of every parameter a ParameterBinding sets."""
    kind = binding.get("type", PARAMETER_SET_TYPE)
    if kind != PARAMETER_SET_TYPE:
        problem(binding, f"type '{kind}' is not supported (only {PARAMETER_SET_TYPE})", inst_name)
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
