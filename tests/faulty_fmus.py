"""An FMI 2.0 co-simulation FMU that misbehaves on purpose, built in the tests (tests/c_fmus/fmi2_faulty.c).

``Faulty``: parameters ``fault`` (Integer) and ``fault_at`` (s), input ``u``, outputs ``y = u + t``
and ``t``. From the first doStep that ends at or after ``fault_at`` the fault (``FAULTS``) is: the
doStep never returns (``hang``), ``y`` is NaN, +inf or -inf, a segfault, the doStep fails on a
non-finite input ``u`` (``strict``, a consumer), or the process exits inside the doStep.

``build(folder)`` compiles it with gcc against the FMI headers that fmpy ships and zips it with
its modelDescription.xml; ``scenario(folder, ...)`` writes a scenario file of such instances.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
import pytest

from orchestrator.core.atomic import build_lock, open_atomic, temporary_path

SOURCE = Path(__file__).resolve().parent / "c_fmus" / "fmi2_faulty.c"
HEADERS = Path(fmpy.__file__).resolve().parent / "c-code"
FAULTS = {"none": 0, "hang": 1, "nan": 2, "+inf": 3, "-inf": 4, "segfault": 5, "strict": 6, "exit": 7}

MODEL_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Faulty" guid="{c0ffee00-0000-4000-8000-0000000fa017}"
    generationTool="quadrotor-fmi tests (C)" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="Faulty" canHandleVariableCommunicationStepSize="true"
      canGetAndSetFMUstate="true" canBeInstantiatedOnlyOncePerProcess="false" needsExecutionTool="false"/>
  <ModelVariables>
    <ScalarVariable name="fault" valueReference="0" causality="parameter" variability="fixed"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="fault_at" valueReference="1" causality="parameter" variability="fixed"><Real start="1e300"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="2" causality="input"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="3" causality="output" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="t" valueReference="4" causality="output" initial="calculated"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="4" dependencies=""/>
      <Unknown index="5" dependencies=""/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
"""


def build(folder: Path) -> Path:
    """``folder/Faulty.fmu``, compiled from tests/c_fmus/fmi2_faulty.c (skips the test without gcc)."""
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not installed: the faulty test FMU cannot be compiled (apt-get install gcc)")
    library, fmu = folder / "Faulty.so", folder / "Faulty.fmu"
    with build_lock(folder):      # concurrent builds into one folder: one at a time, files complete or absent
        with temporary_path(library) as tmp:
            result = subprocess.run([gcc, "-std=c99", "-O2", "-Wall", "-Werror", "-fPIC", "-shared", f"-I{HEADERS}",
                                     "-o", str(tmp), str(SOURCE), "-lm"], capture_output=True, text=True)
            assert result.returncode == 0, f"gcc failed:\n{result.stderr}"
        with open_atomic(fmu, "wb") as f, zipfile.ZipFile(f, "w") as archive:
            archive.writestr("modelDescription.xml", MODEL_DESCRIPTION)
            archive.write(library, "binaries/linux64/Faulty.so")
    return fmu


def scenario(folder: Path, fmu: Path, faults: dict, connections=(), experiment: str = "", name: str = "s") -> Path:
    """A scenario of Faulty instances: ``faults`` {instance: (fault name, fault_at)}; returns its path."""
    lines = ["connections = [" + ", ".join(f'"{c}"' for c in connections) + "]", "[experiment]",
             experiment or "stop_time = 1.0\nstep = 0.1"]
    for instance, (fault, at) in faults.items():
        lines += ["[[instance]]", f'name = "{instance}"', f'fmu = "{fmu}"', "[instance.parameters]",
                  f"fault = {FAULTS[fault]}", f"fault_at = {json.dumps(float(at))}"]
    path = folder / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path
