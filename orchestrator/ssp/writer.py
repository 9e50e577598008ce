"""The SSP writer: a validated ``System`` -> an SSP 1.0 archive (``export_ssp``).

The archive holds ``SystemStructure.ssd`` and the FMUs under ``resources/`` (see the
package docstring, ``orchestrator.ssp``, for what the SSD carries). It is reproducible: the
same system gives the same bytes.

Builds on ``orchestrator.ssp.common``, the system's data model and ``orchestrator.core.fmi_metadata``
(the unit table and the generation time the FMUs use too).
"""
from __future__ import annotations

import math
import os
import zipfile
from pathlib import Path
from typing import Any, Iterable

from lxml import etree

from ..core.fmi_metadata import BASE_UNITS, generation_time
from ..system.model import System
from .common import EXPERIMENT_ANNOTATION, FMU_TYPE, NS, OSP_ANNOTATION, RESOURCES, SSC, SSD, SSD_NAME, SSV, \
    schema_problems, ssp_type

__all__ = ["ZIP_TIMESTAMP", "system_structure", "export_ssp"]

#: The time stamp of every archive member (the earliest a zip file can hold), as the FMUs'.
ZIP_TIMESTAMP = (1980, 1, 1, 0, 0, 0)
_CONNECTOR_KINDS = {"input": "input", "output": "output", "parameter": "parameter"}
#: The folder whose git checkout (if any) dates the exports: HEAD's commit time, as for the FMUs.
_PACKAGE = Path(__file__).resolve().parent


def _xml_double(value: float) -> str:
    """A float in xs:double lexical form that reads back to the same double."""
    value = float(value)
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        return "INF" if value > 0 else "-INF"
    return repr(value)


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
    root = etree.Element(f"{SSV}ParameterSet", nsmap={"ssv": NS["ssv"], "ssc": NS["ssc"]},
                         version="1.0", name=name)
    parameters = etree.SubElement(root, f"{SSV}Parameters")
    used = []
    for var_name, value in values.items():
        var = variables[var_name]
        kind = ssp_type(var.type)
        parameter = etree.SubElement(parameters, f"{SSV}Parameter", name=var_name)
        if kind == "Real":
            attrib = {"value": _xml_double(value)}
            if var.unit:
                attrib["unit"] = var.unit
                if var.unit not in used:
                    used.append(var.unit)
            etree.SubElement(parameter, f"{SSV}Real", attrib)
        elif kind in ("Integer", "Enumeration"):
            if not -2**31 <= int(value) < 2**31:
                raise ValueError(f"{name}.{var_name} = {value} ({var.type}): SSP 1.0 Integer values are 32-bit "
                                 "(xs:int), so it cannot be written to an SSP file")
            etree.SubElement(parameter, f"{SSV}Integer", value=str(int(value)))
        elif kind == "Boolean":
            etree.SubElement(parameter, f"{SSV}Boolean", value="true" if value else "false")
        else:
            etree.SubElement(parameter, f"{SSV}String", value=str(value))
    defined = [u for u in used if u in units]
    if defined:
        root.append(_units_element(f"{SSV}Units", defined, units))
    return root


def _units_element(tag: str, names: Iterable[str], units: dict) -> etree._Element:
    element = etree.Element(tag)
    for name in names:
        u = etree.SubElement(element, f"{SSC}Unit", name=name)
        unit = units[name].baseUnit       # fmpy: None when the FMU's Unit has no BaseUnit
        base = {}
        if unit is not None:
            base = {key: str(getattr(unit, key)) for key in BASE_UNITS if getattr(unit, key, 0)}
            if (unit.factor or 1.0) != 1.0:
                base["factor"] = _xml_double(unit.factor)
            if (unit.offset or 0.0) != 0.0:
                base["offset"] = _xml_double(unit.offset)
        etree.SubElement(u, f"{SSC}BaseUnit", base)
    return element


def system_structure(system: System, *,
                     parameter_values: str = "inline") -> tuple[etree._Element, dict[str, etree._Element]]:
    """The SSD of a system, as XML elements.

    Parameters
    ----------
    system : System
        A validated system.
    parameter_values : {"inline", "ssv"}, default "inline"
        Where each component's parameter set goes: inside the SSD, or in a
        ``resources/<instance>.ssv`` file the SSD references.

    Returns
    -------
    tuple
        The ``ssd:SystemStructureDescription`` root element and the external parameter sets
        ``{archive path: ssv:ParameterSet element}`` (empty unless ``parameter_values="ssv"``).

    Raises
    ------
    ValueError
        If ``parameter_values`` is neither, or an Integer value does not fit SSP's 32 bits.
    """
    if parameter_values not in ("inline", "ssv"):
        raise ValueError(f"parameter_values must be 'inline' or 'ssv', got {parameter_values!r}")
    exp = system.experiment
    resources = _resource_names(system)
    root = etree.Element(f"{SSD}SystemStructureDescription",
                         # every namespace on the root: libcosim's parser (boost property_tree) takes
                         # an xmlns attribute on the annotation's element for the algorithm's name
                         nsmap={k: NS[k] for k in ("ssd", "ssc", "ssv", "osp", "qf")},
                         version="1.0", name=system.name,
                         generationTool=f"quadrotor-fmi {_project_version()}",
                         generationDateAndTime=generation_time(_PACKAGE))
    if system.description:
        root.set("description", system.description)
    sys_el = etree.SubElement(root, f"{SSD}System", name=system.name)
    if system.description:
        sys_el.set("description", system.description)
    elements = etree.SubElement(sys_el, f"{SSD}Elements")

    units: dict[str, Any] = {}            # unit name -> fmpy Unit (first definition wins)
    used_units: list[str] = []
    for inst in system.instances.values():
        for unit in inst.model_description.unitDefinitions:
            units.setdefault(unit.name, unit)
    external: dict[str, etree._Element] = {}
    for inst in system.instances.values():
        component = etree.SubElement(elements, f"{SSD}Component", name=inst.name, type=FMU_TYPE,
                                     source=f"{RESOURCES}/{resources[Path(inst.fmu).resolve()]}")
        connectors = etree.SubElement(component, f"{SSD}Connectors")
        for var in inst.variables.values():
            causality = _CONNECTOR_KINDS.get(var.causality)
            if causality is None:
                continue
            # SSP 1.0 calls the causality of a connector its "kind"
            connector = etree.SubElement(connectors, f"{SSD}Connector", name=var.name, kind=causality)
            if var.description:
                connector.set("description", var.description)
            element_type = ssp_type(var.type)
            if element_type == "Real":
                type_el = etree.SubElement(connector, f"{SSC}Real")
                if var.unit:
                    type_el.set("unit", var.unit)
                    if var.unit not in used_units:
                        used_units.append(var.unit)
            elif element_type == "Enumeration":
                declared = next((v.declaredType for v in inst.model_description.modelVariables
                                 if v.name == var.name), None)
                etree.SubElement(connector, f"{SSC}Enumeration",
                                 name=getattr(declared, "name", None) or var.name)
            else:
                etree.SubElement(connector, f"{SSC}{element_type}")
        values = {**inst.start_values, **inst.parameters}
        if values:
            bindings = etree.SubElement(component, f"{SSD}ParameterBindings")
            parameter_set = _parameter_set(inst.name, values, inst.variables, units)
            if parameter_values == "inline":
                binding = etree.SubElement(bindings, f"{SSD}ParameterBinding")
                etree.SubElement(binding, f"{SSD}ParameterValues").append(parameter_set)
            else:
                target = f"{RESOURCES}/{inst.name}.ssv"
                external[target] = parameter_set
                etree.SubElement(bindings, f"{SSD}ParameterBinding", source=target)
    if system.connections:
        connections = etree.SubElement(sys_el, f"{SSD}Connections")
        for c in system.connections:
            etree.SubElement(connections, f"{SSD}Connection", startElement=c.source,
                             startConnector=c.source_variable, endElement=c.target,
                             endConnector=c.target_variable)
    defined = [u for u in used_units if u in units]
    if defined:
        root.append(_units_element(f"{SSD}Units", defined, units))

    experiment = etree.SubElement(root, f"{SSD}DefaultExperiment",
                                  startTime=_xml_double(exp.start_time), stopTime=_xml_double(exp.stop_time))
    annotations = etree.SubElement(experiment, f"{SSD}Annotations")
    osp = etree.SubElement(annotations, f"{SSC}Annotation", type=OSP_ANNOTATION)
    algorithm = etree.SubElement(osp, f"{{{NS['osp']}}}Algorithm")
    etree.SubElement(algorithm, f"{{{NS['osp']}}}FixedStepAlgorithm", baseStepSize=_xml_double(exp.step))
    ours = etree.SubElement(annotations, f"{SSC}Annotation", type=EXPERIMENT_ANNOTATION)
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


def _add(archive: zipfile.ZipFile, name: str, data: bytes, compression: int) -> None:
    """One archive member that depends on its name and bytes only (no clock, no file mode)."""
    info = zipfile.ZipInfo(name, date_time=ZIP_TIMESTAMP)
    info.compress_type = compression
    info.create_system = 3          # Unix, whatever the writing platform
    info.external_attr = 0o644 << 16
    archive.writestr(info, data)


def _xml_bytes(root: etree._Element) -> bytes:
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def export_ssp(system: System, out_path: str | os.PathLike, *, parameter_values: str = "inline") -> Path:
    """Write a system as an SSP 1.0 archive.

    The archive is reproducible: its SSD carries ``fmi_metadata.generation_time`` (from
    ``SOURCE_DATE_EPOCH``, else the commit time of the checkout's HEAD, as the built FMUs do)
    and its members a fixed time stamp, so the same system gives the same bytes. It is
    checked against the SSP 1.0 schema before it is written.

    Parameters
    ----------
    system : System
        A validated system.
    out_path : str or os.PathLike
        The archive to write (its folder is created; an existing file is replaced).
    parameter_values : {"inline", "ssv"}, default "inline"
        ``"inline"``: each component's parameter set inside the SSD; ``"ssv"``: as
        ``resources/<instance>.ssv`` files the SSD references.

    Returns
    -------
    pathlib.Path
        ``out_path``.

    Raises
    ------
    ValueError
        With the schema's messages if the SSD does not validate (that would be a bug here),
        or if a value cannot be written to SSP.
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
        _add(archive, SSD_NAME, _xml_bytes(root), zipfile.ZIP_DEFLATED)
        for name, parameter_set in external.items():
            _add(archive, name, _xml_bytes(parameter_set), zipfile.ZIP_DEFLATED)
        for fmu, name in _resource_names(system).items():
            # FMUs are zip archives already: stored, not deflated again
            _add(archive, f"{RESOURCES}/{name}", fmu.read_bytes(), zipfile.ZIP_STORED)
    os.replace(partial, out)
    return out
