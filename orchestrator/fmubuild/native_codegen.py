"""The C sources of the native FMUs' blocks, generated from the Python blocks and quadmodel.

:func:`block_sources` is what the native builder calls: for one block (``Saturation`` ...
``Sensor``) it returns the C file that defines the block's ``QFMI_BLOCK``
(``fmus/native/qfmi_block.h``) and the hand-written helpers that file needs. The FMI layer
(``fmus/native/fmi2_layer.c`` / ``fmi3_layer.c``) and ``qfmi_block.h`` are the builder's to
add. Compile everything with ``-ffp-contract=off`` (and without ``-ffast-math``): the C
computes the Python blocks' floats bit for bit only if every operation is rounded on its own.

A block's C file has three parts:

- the variables, read from the Python block's declaration (a fresh instance of the class of
  ``fmus/<block>.py``, :func:`orchestrator.fmubuild.package.block_instance`): value
  references in declaration order, names, types, causalities and start values;
- the block's equations: quadmodel's functions traced with CasADi and written as C
  functions (:mod:`orchestrator.fmubuild.native_trace`); no equation is written in C by hand;
- the block's hooks (apply_parameters, initialize, compute_outputs, step), short C that
  mirrors the Python block's hooks line for line and calls the traced functions; the
  control flow (sub-steps, sample instants, the dense-output schedule) and the checks with
  their messages. They live with the block descriptions (:mod:`.native_blocks`,
  :mod:`.native_controller`, :mod:`.native_trajectory`); tests/test_native_model.py compares every block with its
  Python original.

The output is deterministic: the same sources give the same bytes (no time stamps, no
paths, sorted file names).
"""
from __future__ import annotations

from pathlib import Path

from .locations import FMUS_DIR
from .native_trace import BlockCode, c_double, c_string

__all__ = ["BLOCK_NAMES", "NATIVE_DIR", "HELPERS", "block_sources", "block_declaration", "block_c",
           "write_sources"]

#: the blocks, by modelIdentifier
BLOCK_NAMES = ("Quadrotor", "Controller", "Trajectory", "Saturation", "ActuatorLag", "Wind", "Sensor")
#: the hand-written C of the native FMUs
NATIVE_DIR = FMUS_DIR / "native"
#: hand-written helper -> its files (shipped with a block that uses it)
HELPERS = {"format": ("qfmi_format.c", "qfmi_format.h"), "random": ("qfmi_random.c", "qfmi_random.h")}

_SCRIPTS = {"Quadrotor": "quadrotor.py", "Controller": "controller.py", "Trajectory": "trajectory.py",
            "Saturation": "saturation.py", "ActuatorLag": "actuator_lag.py", "Wind": "wind.py",
            "Sensor": "sensor.py"}
_CAUSALITY = {"parameter": "QFMI_PARAMETER", "input": "QFMI_INPUT", "output": "QFMI_OUTPUT",
              "local": "QFMI_LOCAL"}


def block_declaration(name: str) -> tuple[list[tuple[int, str, str, str, float]], bool]:
    """The declared variables of a Python block, in value-reference order, and its feedthrough.

    Parameters
    ----------
    name : str
        The block (``BLOCK_NAMES``).

    Returns
    -------
    variables : list of (int, str, str, str, float or int)
        ``(value reference, name, "Real" or "Integer", causality, start value)``.
    direct_feedthrough : bool
        The block class's ``DIRECT_FEEDTHROUGH``.

    Raises
    ------
    KeyError
        For a name not in ``BLOCK_NAMES``.
    """
    from .package import block_instance

    instance = block_instance(FMUS_DIR / _SCRIPTS[name], name)
    rows = []
    for vr in sorted(instance.vars):
        variable = instance.vars[vr]
        kind = "Integer" if type(variable).__name__ == "Integer" else "Real"
        start = getattr(instance, variable.name)
        rows.append((vr, variable.name, kind, variable.causality.name, 0 if start is None else start))
    if [row[0] for row in rows] != list(range(len(rows))):
        raise ValueError(f"{name}: value references are not 0 .. {len(rows) - 1}")
    return rows, bool(type(instance).DIRECT_FEEDTHROUGH)


def _describe(name: str) -> BlockCode:
    from . import native_blocks, native_controller, native_trajectory

    if name == "Trajectory":
        return native_trajectory.trajectory()
    if name == "Controller":
        return native_controller.controller()
    return getattr(native_blocks, name.lower())()


def block_c(name: str, code: BlockCode | None = None) -> str:
    """The generated C file of one block (``<name>.c``).

    Parameters
    ----------
    name : str
        The block (``BLOCK_NAMES``).
    code : BlockCode, optional
        The block's description, if already made (default: made here).

    Returns
    -------
    str
        The C source.
    """
    from .native_trace import c_function

    if name not in BLOCK_NAMES:
        raise KeyError(f"no native block {name!r}; the blocks are {', '.join(BLOCK_NAMES)}")
    variables, feedthrough = block_declaration(name)
    code = code or _describe(name)
    by_name = {row[1]: row for row in variables}
    n = len(variables)
    out = [f"/* {name}.c: the {name} block of the native FMU (qfmi_block.h).\n"
           " *\n"
           " * GENERATED by orchestrator.fmubuild.native_codegen from fmus/" + _SCRIPTS[name] + " and\n"
           " * fmus/quadmodel: do not edit; change the Python and generate again. */\n",
           "#include <math.h>\n#include <stdint.h>\n#include <string.h>\n\n"
           '#include "qfmi_block.h"\n#include "qfmi_format.h"\n']
    if "random" in code.helpers:
        out.append('#include "qfmi_random.h"\n')
    out.append("\n/* value references (the declaration order of the Python block) */\nenum {\n")
    out += [f"    VR_{vname} = {vr},\n" for vr, vname, _, _, _ in variables]
    out.append(f"    N_VARIABLES = {n}\n}};\n\n")
    out.append("#define REAL(name) (data->real[VR_##name])\n#define INTEGER(name) (data->integer[VR_##name])\n")
    out.append("#define STATE ((block_state *)data->state)\n#define DERIVED ((block_derived *)data->derived)\n\n")
    for cname, value in code.constants.items():
        out.append(f"#define {cname} {value if isinstance(value, str) else c_double(value)}\n")
    if code.constants:
        out.append("\n")
    out.append("static const char *const names[N_VARIABLES] = {\n")
    out += [f"    {c_string(vname)},\n" for _, vname, _, _, _ in variables]
    out.append("};\nstatic const unsigned char types[N_VARIABLES] = {\n    ")
    out.append(", ".join("QFMI_INTEGER" if kind == "Integer" else "QFMI_REAL" for _, _, kind, _, _ in variables))
    out.append("\n};\nstatic const unsigned char causalities[N_VARIABLES] = {\n    ")
    out.append(", ".join(_CAUSALITY[causality] for _, _, _, causality, _ in variables))
    out.append("\n};\nstatic const double real_start[N_VARIABLES] = {\n")
    out += [f"    {c_double(start) if kind == 'Real' else '0.0'},\n" for _, _, kind, _, start in variables]
    out.append("};\nstatic const int32_t integer_start[N_VARIABLES] = {\n")
    out += [f"    {int(start) if kind == 'Integer' else 0},\n" for _, _, kind, _, start in variables]
    out.append("};\n\n")
    for array, members in code.arrays.items():
        refs = ", ".join(f"VR_{by_name[member][1]}" for member in members)
        out.append(f"static const int32_t VRS_{array}[{len(members)}] = {{{refs}}};\n")
    if code.arrays:
        out.append("\n")
    out.append("typedef struct {\n" + (code.state or "    char unused;\n") + "} block_state;\n\n")
    out.append("typedef struct {\n" + (code.derived or "    char unused;\n") + "} block_derived;\n\n")
    out.append("/* ---- traced from quadmodel (orchestrator.fmubuild.native_trace) ---- */\n\n")
    for kernel in code.kernels:
        out.append(f"/* {kernel.name}: {kernel.operations()} operations */\n")
        out.append(c_function(kernel) + "\n")
    out.append(f"/* ---- the hooks, mirroring fmus/{_SCRIPTS[name]} ---- */\n\n")
    out.append(code.hooks.strip("\n") + "\n\n")
    hooks = ("apply_parameters", "initialize", "compute_outputs", "step")
    present = [hook if f" {hook}(qfmi_block_data" in code.hooks else "NULL" for hook in hooks]
    out.append("const qfmi_block_class QFMI_BLOCK = {\n"
               f"    {c_string(name)}, {int(feedthrough)}, N_VARIABLES, names, types, causalities,\n"
               "    real_start, integer_start, sizeof(block_state), sizeof(block_derived),\n"
               f"    {', '.join(present)}\n}};\n")
    return "".join(out)


def block_sources(name: str) -> dict[str, bytes]:
    """The C sources of one native block: its generated file and the helpers it needs.

    Parameters
    ----------
    name : str
        The block, one of ``BLOCK_NAMES`` (its modelIdentifier).

    Returns
    -------
    dict of str to bytes
        File name -> content, sorted by name: ``<name>.c`` (defines ``QFMI_BLOCK``),
        ``qfmi_format.c/.h``, and for the Sensor ``qfmi_random.c/.h``. All belong in one
        folder; ``qfmi_block.h`` and the FMI layer are not included. The same sources give
        the same bytes on every call.

    Raises
    ------
    KeyError
        For a name not in ``BLOCK_NAMES``.
    ImportError
        If CasADi is not installed (the message says how to install it).
    """
    if name not in BLOCK_NAMES:
        raise KeyError(f"no native block {name!r}; the blocks are {', '.join(BLOCK_NAMES)}")
    code = _describe(name)
    files = {f"{name}.c": block_c(name, code).encode()}
    for helper in ("format",) + code.helpers:
        for file_name in HELPERS[helper]:
            files[file_name] = (NATIVE_DIR / file_name).read_bytes()
    return dict(sorted(files.items()))


def write_sources(name: str, folder: str | Path) -> list[Path]:
    """Write :func:`block_sources` of ``name`` into ``folder`` (created if needed).

    Parameters
    ----------
    name : str
        The block.
    folder : str or pathlib.Path
        The target folder.

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for file_name, data in block_sources(name).items():
        path = folder / file_name
        path.write_bytes(data)
        paths.append(path)
    return paths
