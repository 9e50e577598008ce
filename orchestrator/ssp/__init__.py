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
(:func:`validate_ssp` checks an archive or a file). The export is reproducible: its
``generationDateAndTime`` comes from ``orchestrator.core.fmi_metadata.generation_time`` (as the
built FMUs'), its archive members carry a fixed time stamp.

``read_ssp(path)`` reads an ``.ssp`` archive or an ``.ssd`` file (next to the FMUs it names)
into the raw scenario (``orchestrator.system.RawScenario``) that ``orchestrator.system.load_system`` validates exactly as a TOML scenario, so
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
inline ones: pass the parameter values to those two explicitly (``orchestrator.studies.interop``
does).

Modules, in layers: ``common`` (names, namespaces, schema checks), then ``writer``
(``export_ssp``) and ``reader`` (``read_ssp``, ``extract_ssp``), which build on ``common``,
``orchestrator.core.fmi_metadata`` and the lower layers of ``orchestrator.system`` (its model and
FMU interface reader), never on its loader.
"""
from __future__ import annotations

from .common import (EXPERIMENT_ANNOTATION, FMU_TYPE, NS, OSP_ANNOTATION, PARAMETER_SET_TYPE, RESOURCES, SSC, SSD,
                     SSD_NAME, SSV, schema_problems, ssp_type, validate_ssp)
from .reader import extract_ssp, read_ssp
from .writer import ZIP_TIMESTAMP, export_ssp, system_structure

__all__ = ["EXPERIMENT_ANNOTATION", "FMU_TYPE", "NS", "OSP_ANNOTATION", "PARAMETER_SET_TYPE", "RESOURCES", "SSC",
           "SSD", "SSD_NAME", "SSV", "schema_problems", "ssp_type", "validate_ssp", "extract_ssp", "read_ssp",
           "ZIP_TIMESTAMP", "export_ssp", "system_structure"]
