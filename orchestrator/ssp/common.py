"""What the SSP reader and writer share: the SSP 1.0 names, namespaces and schema checks.

* the archive's layout (``SSD_NAME``, ``RESOURCES``) and the type and annotation names;
* ``NS``: the XML namespaces by prefix, and ``SSD``, ``SSC``, ``SSV``: their ``{uri}`` tag prefixes;
* ``ssp_type``: the SSP 1.0 type of an FMI variable type;
* ``schema_problems``, ``validate_ssp``: validation against the SSP 1.0 schema fmpy ships.

The lowest layer of ``orchestrator.ssp``; it imports nothing of the project.
"""
from __future__ import annotations

import os
import zipfile
from pathlib import Path

from lxml import etree

__all__ = ["SSD_NAME", "RESOURCES", "FMU_TYPE", "PARAMETER_SET_TYPE", "EXPERIMENT_ANNOTATION", "OSP_ANNOTATION",
           "NS", "SSD", "SSC", "SSV", "ssp_type", "schema_problems", "validate_ssp"]

#: The SSD's name in an ``.ssp`` archive.
SSD_NAME = "SystemStructure.ssd"
#: The archive folder of the FMUs (and of ``.ssv`` parameter sets).
RESOURCES = "resources"
#: The ``type`` of an FMU component.
FMU_TYPE = "application/x-fmu-sharedlibrary"
#: The ``type`` of a parameter binding to an SSV parameter set.
PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"
#: The annotation type of this orchestrator's experiment settings.
EXPERIMENT_ANNOTATION = "org.quadrotor-fmi.experiment"
#: The annotation type of the Open Simulation Platform's (libcosim's) algorithm settings.
OSP_ANNOTATION = "com.opensimulationplatform"

#: The XML namespaces, by prefix.
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "qf": "urn:quadrotor-fmi:ssp:experiment:1",
}
#: The ``{uri}`` prefixes of the SSD, SSC and SSV element tags.
SSD, SSC, SSV = (f"{{{NS[k]}}}" for k in ("ssd", "ssc", "ssv"))
_TYPE_ELEMENTS = ("Real", "Integer", "Boolean", "String", "Enumeration")


def ssp_type(fmi_type: str) -> str:
    """The SSP 1.0 type of an FMI 2.0 or 3.0 variable type.

    Parameters
    ----------
    fmi_type : str
        ``Variable.type`` (FMI 2.0 names, and the FMI 3.0 ones other than Float64 and Int32).

    Returns
    -------
    str
        ``"Real"`` for every float type, ``"Integer"`` for every integer type, Boolean, String
        and Enumeration as they are, ``"String"`` for the rest.
    """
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
    """The SSP 1.0 schema errors of an SSD or SSV element.

    Inline parameter sets inside an SSD are validated too (the SSD schema admits any XML there).

    Parameters
    ----------
    root : lxml.etree._Element
        An ``ssd:SystemStructureDescription`` or ``ssv:ParameterSet`` element.
    label : str
        The file's name, to start each message with.

    Returns
    -------
    list of str
        ``"<label>:<line>: <message>"`` per error; [] when it validates.
    """
    if root.tag == f"{SSV}ParameterSet":
        schema = _schema("SystemStructureParameterValues.xsd")
    elif root.tag == f"{SSD}SystemStructureDescription":
        schema = _schema("SystemStructureDescription.xsd")
    else:
        return [f"{label}:{root.sourceline or 1}: root element {root.tag} is neither"
                " ssd:SystemStructureDescription nor ssv:ParameterSet"]
    problems = []
    if not schema.validate(root):
        problems += [f"{label}:{e.line}: {e.message}" for e in schema.error_log]
    if root.tag == f"{SSD}SystemStructureDescription":
        for inline in root.iterfind(".//ssd:ParameterValues/ssv:ParameterSet", NS):
            copy = etree.fromstring(etree.tostring(inline))
            if not _schema("SystemStructureParameterValues.xsd").validate(copy):
                offset = (inline.sourceline or 1) - 1
                problems += [f"{label}:{e.line + offset}: {e.message}"
                             for e in _schema("SystemStructureParameterValues.xsd").error_log]
    return problems


def validate_ssp(path: str | os.PathLike) -> list[str]:
    """The SSP 1.0 schema problems of an archive or a file.

    Parameters
    ----------
    path : str or os.PathLike
        An ``.ssp`` archive (its SSD and every ``.ssv`` in it are checked) or an ``.ssd`` /
        ``.ssv`` file.

    Returns
    -------
    list of str
        One message per problem; [] when everything validates against SSP 1.0.
    """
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
