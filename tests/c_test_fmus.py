"""Small FMI 2.0 and 3.0 co-simulation FMUs written in C for the tests (sources: tests/c_fmus/).

One model (tests/c_fmus/model.h) with three faces, each an FMU of its own whose
modelDescription.xml exposes one of them:

``Terminator``   output ``t`` (the time); asks to end the simulation at the parameter
                 ``terminate_at`` (FMI 2.0: fmi2DoStep returns fmi2Discard and
                 fmi2GetBooleanStatus(fmi2Terminated) is true; FMI 3.0: terminateSimulation),
                 and fails with a plain Discard (a model error) at ``discard_at``;
``Passthrough``  one ``<type>_in`` -> ``<type>_out`` pair per scalar type, direct feedthrough;
``Bouncer``      a ball dropped from ``h0``, restitution ``e``: outputs ``h``, ``v`` and the
                 Integer ``bounces``, every impact handled inside the step.

``build(face, fmi, folder, **flags)`` compiles the library with gcc against the FMI headers
that fmpy ships (``fmpy/c-code``) and zips it with its modelDescription.xml
(``binaries/linux64`` for FMI 2.0, ``binaries/x86_64-linux`` for FMI 3.0). ``flags`` set
the ``<CoSimulation>`` capability attributes (``canGetAndSetFMUstate=False``, ...).
"""
from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
import pytest

from orchestrator.core.atomic import build_lock, open_atomic, temporary_path

SOURCES = Path(__file__).resolve().parent / "c_fmus"
HEADERS = Path(fmpy.__file__).resolve().parent / "c-code"
GRAVITY = 9.81

# FMI 3.0 pass-through pairs: type name -> value reference of its input (the output is vr + 1)
FMI3_PASS = {"Float64": 10, "Float32": 12, "Int8": 14, "UInt8": 16, "Int16": 18, "UInt16": 20, "Int32": 22,
             "UInt32": 24, "Int64": 26, "UInt64": 28, "Boolean": 30, "String": 40, "Enumeration": 50}
FMI2_PASS = {"Real": 10, "Integer": 20, "Boolean": 30, "String": 40, "Enumeration": 50}
FLAGS = {"canHandleVariableCommunicationStepSize": True, "canGetAndSetFMUstate": True,
         "canBeInstantiatedOnlyOncePerProcess": False, "needsExecutionTool": False}


def compile_library(fmi: int, out: Path) -> Path:
    """tests/c_fmus/fmi<fmi>_test.c compiled into the shared library ``out``."""
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not installed: the C test FMUs cannot be compiled (apt-get install gcc)")
    result = subprocess.run([gcc, "-std=c99", "-O2", "-Wall", "-Werror", "-fPIC", "-shared", f"-I{HEADERS}",
                             f"-I{SOURCES}", "-o", str(out), str(SOURCES / f"fmi{fmi}_test.c"), "-lm"],
                            capture_output=True, text=True)
    assert result.returncode == 0, f"gcc failed:\n{result.stderr}"
    return out


def _variables2(face: str) -> tuple[str, str, list[tuple[int, list[int]]]]:
    """(TypeDefinitions, ModelVariables, outputs as (index, dependency indices)) of an FMI 2.0 face."""
    rows: list[str] = []
    outputs = []

    def var(name, vr, causality, body, variability=None, initial=None):
        attrs = f'name="{name}" valueReference="{vr}" causality="{causality}"'
        if variability:
            attrs += f' variability="{variability}"'
        if initial:
            attrs += f' initial="{initial}"'
        rows.append(f"    <ScalarVariable {attrs}>{body}</ScalarVariable>")
        return len(rows)

    types = ""
    if face == "Terminator":
        var("terminate_at", 0, "parameter", '<Real start="1e300" unit="s"/>', "fixed")
        var("discard_at", 1, "parameter", '<Real start="1e300" unit="s"/>', "fixed")
        outputs.append((var("t", 2, "output", '<Real unit="s"/>', initial="calculated"), []))
    elif face == "Passthrough":
        types = ('  <TypeDefinitions>\n'
                 '    <SimpleType name="Mode"><Enumeration><Item name="off" value="1"/><Item name="on" value="2"/>'
                 '<Item name="fault" value="3"/></Enumeration></SimpleType>\n  </TypeDefinitions>')
        for kind, vr in FMI2_PASS.items():
            element = {"Real": '<Real unit="m"/>', "Enumeration": '<Enumeration declaredType="Mode"/>'}.get(
                kind, f"<{kind}/>")
            start = {"Real": ' start="0"', "Integer": ' start="0"', "Boolean": ' start="false"',
                     "String": ' start=""', "Enumeration": ' start="1"'}[kind]
            discrete = None if kind == "Real" else "discrete"
            i = var(f"{kind}_in", vr, "input", element.replace("/>", start + "/>"), discrete)
            outputs.append((var(f"{kind}_out", vr + 1, "output", element, discrete, "calculated"), [i]))
    else:
        var("h0", VR_H0, "parameter", '<Real start="1" unit="m"/>', "fixed")
        var("e", VR_E, "parameter", '<Real start="0.7"/>', "fixed")
        outputs.append((var("h", VR_H, "output", '<Real unit="m"/>', initial="calculated"), []))
        outputs.append((var("v", VR_V, "output", '<Real unit="m/s"/>', initial="calculated"), []))
        outputs.append((var("bounces", VR_BOUNCES, "output", "<Integer/>", "discrete", "calculated"), []))
    return types, "\n".join(rows), outputs


VR_H, VR_V, VR_BOUNCES, VR_H0, VR_E = 60, 61, 62, 63, 64


def model_description2(face: str, identifier: str, flags: dict) -> str:
    types, variables, outputs = _variables2(face)
    unknowns = "\n".join(f'      <Unknown index="{i}" dependencies="{" ".join(map(str, deps))}"/>'
                         for i, deps in outputs)
    attrs = " ".join(f'{k}="{str(v).lower()}"' for k, v in flags.items())
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{identifier}" guid="{{c0ffee00-0000-4000-8000-00000000000{len(face)}}}"
    generationTool="quadrotor-fmi tests (C)" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="{identifier}" {attrs}/>
  <UnitDefinitions><Unit name="s"/><Unit name="m"/><Unit name="m/s"/></UnitDefinitions>
{types}
  <ModelVariables>
{variables}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{unknowns}
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
"""


def model_description3(face: str, identifier: str, flags: dict) -> str:
    rows = ['    <Float64 name="time" valueReference="999" causality="independent" variability="continuous"/>']
    outputs = []
    types = ""
    if face == "Terminator":
        rows += ['    <Float64 name="terminate_at" valueReference="0" causality="parameter" variability="fixed" '
                 'start="1e300" unit="s"/>',
                 '    <Float64 name="discard_at" valueReference="1" causality="parameter" variability="fixed" '
                 'start="1e300" unit="s"/>',
                 '    <Float64 name="t" valueReference="2" causality="output" unit="s"/>']
        outputs.append((2, []))
    elif face == "Passthrough":
        types = ('  <TypeDefinitions>\n'
                 '    <EnumerationType name="Mode"><Item name="off" value="1"/><Item name="on" value="2"/>'
                 '<Item name="fault" value="3"/></EnumerationType>\n  </TypeDefinitions>')
        for kind, vr in FMI3_PASS.items():
            extra = ' unit="m"' if kind.startswith("Float") else ' declaredType="Mode"' if kind == "Enumeration" else ""
            if kind == "String":
                rows.append(f'    <String name="{kind}_in" valueReference="{vr}" causality="input" '
                            f'variability="discrete"><Start value=""/></String>')
                rows.append(f'    <String name="{kind}_out" valueReference="{vr + 1}" causality="output" '
                            f'variability="discrete"/>')
            else:
                start = {"Boolean": "false", "Enumeration": "1"}.get(kind, "0")
                if not kind.startswith("Float"):
                    extra += ' variability="discrete"'
                rows.append(f'    <{kind} name="{kind}_in" valueReference="{vr}" causality="input" start="{start}"'
                            f'{extra}/>')
                rows.append(f'    <{kind} name="{kind}_out" valueReference="{vr + 1}" causality="output"{extra}/>')
            outputs.append((vr + 1, [vr]))
    else:
        rows += [f'    <Float64 name="h0" valueReference="{VR_H0}" causality="parameter" variability="fixed" '
                 'start="1" unit="m"/>',
                 f'    <Float64 name="e" valueReference="{VR_E}" causality="parameter" variability="fixed" '
                 'start="0.7"/>',
                 f'    <Float64 name="h" valueReference="{VR_H}" causality="output" unit="m"/>',
                 f'    <Float64 name="v" valueReference="{VR_V}" causality="output" unit="m/s"/>',
                 f'    <Int32 name="bounces" valueReference="{VR_BOUNCES}" causality="output" variability="discrete"/>']
        outputs += [(VR_H, []), (VR_V, []), (VR_BOUNCES, [])]
    unknowns = "\n".join(f'    <Output valueReference="{vr}" dependencies="{" ".join(map(str, deps))}"/>'
                         if deps else f'    <Output valueReference="{vr}" dependencies=""/>' for vr, deps in outputs)
    # FMI 3.0 spells it canGetAndSetFMUState (fmpy reads it into canGetAndSetFMUstate)
    attrs = " ".join(f'{k.replace("FMUstate", "FMUState")}="{str(v).lower()}"' for k, v in flags.items())
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="{identifier}"
    instantiationToken="{{c0ffee00-0000-4000-8000-00000000003{len(face)}}}" generationTool="quadrotor-fmi tests (C)">
  <CoSimulation modelIdentifier="{identifier}" {attrs}/>
  <UnitDefinitions><Unit name="s"/><Unit name="m"/><Unit name="m/s"/></UnitDefinitions>
{types}
  <ModelVariables>
{chr(10).join(rows)}
  </ModelVariables>
  <ModelStructure>
{unknowns}
  </ModelStructure>
</fmiModelDescription>
"""


def build(face: str, fmi: int, folder: Path, name: str | None = None, enumeration: str = "Mode", **flags) -> Path:
    """The FMU ``<name or face>.fmu`` (FMI ``fmi``: 2 or 3) built into ``folder``; ``flags``: capability
    attributes of ``<CoSimulation>`` (default: every capability, see ``FLAGS``); ``enumeration``: the
    name of the Passthrough's enumeration type."""
    assert face in ("Terminator", "Passthrough", "Bouncer"), face
    identifier = name or face
    attributes = {**FLAGS, **flags}
    xml = (model_description2 if fmi == 2 else model_description3)(face, identifier, attributes)
    xml = xml.replace('name="Mode"', f'name="{enumeration}"').replace('declaredType="Mode"',
                                                                      f'declaredType="{enumeration}"')
    platform = "linux64" if fmi == 2 else "x86_64-linux"
    fmu = folder / f"{identifier}.fmu"
    with build_lock(folder):      # concurrent builds into one folder: one at a time, files complete or absent
        library = folder / f"{identifier}{fmi}.so"
        with temporary_path(library) as tmp:
            compile_library(fmi, tmp)
        with open_atomic(fmu, "wb") as f, zipfile.ZipFile(f, "w") as archive:
            archive.writestr("modelDescription.xml", xml)
            archive.write(library, f"binaries/{platform}/{identifier}.so")
    return fmu


def ball(t: float, h0: float = 1.0, e: float = 0.7) -> tuple[float, float, int]:
    """The bouncing ball in closed form: (h, v, bounces) at time t. The k-th flight after the first
    impact starts at speed e^k v1 (v1 = sqrt(2 g h0)) and lasts 2 e^k v1 / g; no root is solved."""
    v1 = (2 * GRAVITY * h0) ** 0.5
    t_impact = v1 / GRAVITY
    if t < t_impact:
        return h0 - 0.5 * GRAVITY * t * t, -GRAVITY * t, 0
    k, speed = 1, e * v1
    while t >= t_impact + 2 * speed / GRAVITY:
        t_impact += 2 * speed / GRAVITY
        speed *= e
        k += 1
    s = t - t_impact
    return speed * s - 0.5 * GRAVITY * s * s, speed - GRAVITY * s, k
