"""The modelDescription.xml of an FMU: pythonfmu's / pythonfmu3's XML, completed.

Completed with what this project's FMUs declare and honour:

- units with SI base-unit exponents (``UnitDefinitions``, from the shared table of
  :mod:`orchestrator.core.fmi_metadata`);
- parameter ``min`` / ``max`` from ``quadmodel.parameters.DOMAINS``;
- exact start values (``repr`` of the fresh instance's attribute);
- ModelStructure with output dependencies (none without direct feedthrough; with it the
  block's ``OUTPUT_DEPENDENCIES`` where it declares them, e.g. one channel each, else all
  inputs) and InitialUnknowns;
- the capability flags (needsExecutionTool="false", FMU state get/set/serialize "true");
- a reproducible ``generationDateAndTime`` (:func:`orchestrator.core.fmi_metadata.generation_time`).

The GUID / instantiationToken is left empty here and set from the archive's content by
:mod:`orchestrator.fmubuild.package`.
"""
from __future__ import annotations

import importlib.util
import xml.etree.ElementTree as ET
from pathlib import Path
from types import ModuleType

from ..core.errors import BuildError
from ..core.fmi_metadata import BASE_UNITS, base_unit_exponents, generation_time
from .locations import CHECKOUT_ROOT, QUADMODEL_DIR, project_version, show
from .toolchain import package_version

__all__ = ["model_description", "model_description3", "xml_bytes"]

_FMI2_ORDER = ("fmiVersion", "modelName", "guid", "description", "author", "version", "copyright", "license",
               "generationTool", "generationDateAndTime", "variableNamingConvention")
_FMI3_ORDER = ("fmiVersion", "modelName", "instantiationToken", "description", "author", "version", "copyright",
               "license", "generationTool", "generationDateAndTime", "variableNamingConvention")
_FMI2_COSIMULATION = {
    "needsExecutionTool": "false",
    "canHandleVariableCommunicationStepSize": "true",
    "canInterpolateInputs": "false",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canNotUseMemoryManagementFunctions": "true",
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
    "providesDirectionalDerivative": "false",
}
_FMI3_COSIMULATION = {
    "needsExecutionTool": "false",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canGetAndSetFMUState": "true",
    "canSerializeFMUState": "true",
    "providesDirectionalDerivatives": "false",
    "providesAdjointDerivatives": "false",
    "canHandleVariableCommunicationStepSize": "true",
    "hasEventMode": "false",
}


def model_description(instance, model_name: str, script: Path) -> ET.Element:
    """The FMI 2.0 modelDescription.xml of a block, completed (see the module docstring).

    Parameters
    ----------
    instance : pythonfmu.Fmi2Slave
        A fresh instance of the block class (its attributes are the start values).
    model_name : str
        The modelIdentifier.
    script : pathlib.Path
        The block script, for messages.

    Returns
    -------
    xml.etree.ElementTree.Element
        The ``fmiModelDescription`` root, with an empty ``guid``.

    Raises
    ------
    BuildError
        If the block records units for undeclared variables, uses a unit the table cannot
        read, or declares inconsistent ``OUTPUT_DEPENDENCIES``.
    """
    root = instance.to_xml()
    attributes = dict(root.attrib)
    attributes.update(
        guid="",
        generationTool=f"quadrotor-fmi {project_version()} (pythonfmu {package_version('pythonfmu')})",
        generationDateAndTime=generation_time(CHECKOUT_ROOT),
        variableNamingConvention="structured",
    )
    root.attrib = {key: attributes[key] for key in _FMI2_ORDER if key in attributes}
    cosimulation = root.find("CoSimulation")
    cosimulation.attrib = {"modelIdentifier": model_name, **_FMI2_COSIMULATION}

    units = dict(instance.units)
    variables = root.find("ModelVariables")
    index_of: dict[str, int] = {}
    inputs: list[int] = []
    outputs: list[int] = []
    for index, scalar in enumerate(variables.findall("ScalarVariable"), start=1):
        name = scalar.get("name")
        index_of[name] = index
        causality = scalar.get("causality")
        if causality == "input":
            inputs.append(index)
        elif causality == "output":
            outputs.append(index)
        real = scalar.find("Real")
        if real is not None:
            attrib = {}
            if name in units:
                attrib["unit"] = units[name]
            if causality == "parameter":
                attrib.update(_bounds(model_name, name, real=True))
            if "start" in real.attrib:
                attrib["start"] = repr(float(getattr(instance, name)))
            real.attrib = attrib
        integer = scalar.find("Integer")
        if integer is not None and causality == "parameter":
            integer.attrib = {**_bounds(model_name, name, real=False), **integer.attrib}
    _check_units(units, set(index_of), script)
    if units:
        root.insert(list(root).index(cosimulation) + 1, _unit_definitions(units, script))

    root.remove(root.find("ModelStructure"))
    structure = ET.SubElement(root, "ModelStructure")
    if outputs:
        name_of = {index: name for name, index in index_of.items()}
        depends = _output_dependencies(instance, [name_of[i] for i in outputs], [name_of[i] for i in inputs],
                                       script)
        outputs_element = ET.SubElement(structure, "Outputs")
        initial_element = ET.Element("InitialUnknowns")
        for index in outputs:
            dependencies = " ".join(str(index_of[name]) for name in depends[name_of[index]])
            ET.SubElement(outputs_element, "Unknown", {"index": str(index), "dependencies": dependencies})
            # No dependencies attribute: an initial unknown may depend on every known.
            ET.SubElement(initial_element, "Unknown", {"index": str(index)})
        structure.append(initial_element)
    return root


def model_description3(instance, model_name: str, script: Path) -> ET.Element:
    """The FMI 3.0 modelDescription.xml of a block, completed as :func:`model_description` does.

    Parameters
    ----------
    instance : pythonfmu3.Fmi3Slave
        A fresh instance of the FMI 3.0 entry class.
    model_name : str
        The modelIdentifier.
    script : pathlib.Path
        The block script, for messages.

    Returns
    -------
    xml.etree.ElementTree.Element
        The ``fmiModelDescription`` root, with an empty ``instantiationToken``.

    Raises
    ------
    BuildError
        As :func:`model_description`.
    """
    root = instance.to_xml()
    cls = type(instance)
    attributes = dict(root.attrib)
    for key in ("description", "author", "version", "copyright", "license"):
        value = getattr(cls, key, None)
        if isinstance(value, str):
            attributes[key] = value
    attributes.update(
        instantiationToken="",
        generationTool=f"quadrotor-fmi {project_version()} (pythonfmu3 {package_version('pythonfmu3')})",
        generationDateAndTime=generation_time(CHECKOUT_ROOT),
        variableNamingConvention="structured",
    )
    root.attrib = {key: attributes[key] for key in _FMI3_ORDER if key in attributes}
    cosimulation = root.find("CoSimulation")
    cosimulation.attrib = {"modelIdentifier": model_name, **_FMI3_COSIMULATION}

    units = dict(instance.variable_units)
    variables = root.find("ModelVariables")
    inputs: list[str] = []
    outputs: list[str] = []
    declared = set()
    for variable in variables:
        name, vr = variable.get("name"), variable.get("valueReference")
        declared.add(name)
        causality = variable.get("causality")
        if causality == "input":
            inputs.append(vr)
        elif causality == "output":
            outputs.append(vr)
        attrib = {key: variable.get(key) for key in ("name", "valueReference", "description", "causality",
                                                     "variability", "initial") if variable.get(key) is not None}
        if variable.tag == "Float64":
            if name in units:
                attrib["unit"] = units[name]
            if causality == "parameter":
                attrib.update(_bounds(model_name, name, real=True))
            if variable.get("start") is not None:
                attrib["start"] = repr(float(getattr(instance, name)))
        else:
            if causality == "parameter" and variable.tag == "Int32":
                attrib.update(_bounds(model_name, name, real=False))
            if variable.get("start") is not None:
                attrib["start"] = str(int(getattr(instance, name)))
        variable.attrib = attrib
    _check_units(units, declared, script)
    old_definitions = root.find("UnitDefinitions")
    if old_definitions is not None:
        root.remove(old_definitions)
    if units:
        root.insert(list(root).index(cosimulation) + 1, _unit_definitions(units, script))

    root.remove(root.find("ModelStructure"))
    structure = ET.SubElement(root, "ModelStructure")
    name_of = {variable.get("valueReference"): variable.get("name") for variable in variables}
    vr_of = {name: vr for vr, name in name_of.items()}
    depends = _output_dependencies(instance, [name_of[vr] for vr in outputs], [name_of[vr] for vr in inputs], script)
    for vr in outputs:
        dependencies = " ".join(vr_of[name] for name in depends[name_of[vr]])
        ET.SubElement(structure, "Output", {"valueReference": vr, "dependencies": dependencies})
    for vr in outputs:
        # No dependencies attribute: an initial unknown may depend on every known.
        ET.SubElement(structure, "InitialUnknown", {"valueReference": vr})
    return root


def xml_bytes(root: ET.Element) -> bytes:
    """The bytes of a modelDescription.xml: indented by two spaces, UTF-8, with a declaration.

    Parameters
    ----------
    root : xml.etree.ElementTree.Element
        The root element (indented in place).

    Returns
    -------
    bytes
        The document, ending in a newline.
    """
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8",
                                                                     xml_declaration=False) + b"\n"


def _check_units(units: dict[str, str], declared: set[str], script: Path) -> None:
    unknown_units = set(units) - declared
    if unknown_units:
        raise BuildError(f"{show(script)}: units recorded for undeclared variables {sorted(unknown_units)}")


_PARAMETERS: ModuleType | None = None


def _parameters() -> ModuleType:
    """``quadmodel.parameters`` (DOMAINS, fmi_bounds) of the shipped quadmodel, loaded by path."""
    global _PARAMETERS
    if _PARAMETERS is None:
        spec = importlib.util.spec_from_file_location("_quadrotor_fmi_parameters", QUADMODEL_DIR / "parameters.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        _PARAMETERS = module
    return _PARAMETERS


def _bounds(model_name: str, name: str, real: bool) -> dict[str, str]:
    """The ``min`` / ``max`` attributes of parameter ``name`` of FMU ``model_name`` from
    ``quadmodel.parameters.DOMAINS`` (none for an FMU or parameter it does not list)."""
    parameters = _parameters()
    domain = parameters.DOMAINS.get(model_name, {}).get(name)
    if domain is None:
        return {}
    low, high = parameters.fmi_bounds(domain)
    text = (lambda v: repr(float(v))) if real else (lambda v: str(int(v)))
    bounds = {}
    if low is not None:
        bounds["min"] = text(low)
    if high is not None:
        bounds["max"] = text(high)
    return bounds


def _output_dependencies(instance, outputs: list[str], inputs: list[str], script: Path) -> dict[str, list[str]]:
    """The inputs each output depends on directly (ModelStructure ``dependencies``).

    Without direct feedthrough: none. With it: ``OUTPUT_DEPENDENCIES`` of the block
    (``{output: (input, ...)}``, e.g. ``f1 -> (f1_in,)`` for a block that passes each signal
    through on its own channel) where it declares one, else every input.
    """
    if not instance.DIRECT_FEEDTHROUGH:
        return {name: [] for name in outputs}
    declared = getattr(type(instance), "OUTPUT_DEPENDENCIES", None)
    if declared is None:
        return {name: list(inputs) for name in outputs}
    unknown = sorted(set(declared) - set(outputs)) + sorted({i for deps in declared.values() for i in deps} - set(inputs))
    missing = sorted(set(outputs) - set(declared))
    if unknown or missing:
        raise BuildError(f"{show(script)}: OUTPUT_DEPENDENCIES names unknown variables {unknown}"
                         f" or leaves outputs out {missing}")
    return {name: [i for i in inputs if i in declared[name]] for name in outputs}


def _unit_definitions(units: dict[str, str], script: Path) -> ET.Element:
    """<UnitDefinitions> with the SI base-unit exponents of every unit in ``units`` (variable -> unit)."""
    definitions = ET.Element("UnitDefinitions")
    for unit in sorted(set(units.values())):
        try:
            exponents = base_unit_exponents(unit)
        except ValueError as error:
            users = sorted(name for name, u in units.items() if u == unit)
            raise BuildError(f"{show(script)}: variable(s) {', '.join(users)}: {error}") from None
        element = ET.SubElement(definitions, "Unit", {"name": unit})
        ET.SubElement(element, "BaseUnit", {key: str(exponents[key]) for key in BASE_UNITS if key in exponents})
    return definitions
