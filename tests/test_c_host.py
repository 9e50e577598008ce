"""The FMUs in a host that is not Python: tests/c_host/fmi2_host.c, a plain C program that
loads an unzipped FMU with dlopen and drives it through the FMI 2.0 C API (issue 5, item 4).

Its printed outputs must equal fmpy's for the same FMU and inputs, bit for bit (the same
Python code runs in both; only the host differs). What the C host needs, as measured here
(docs/non-python-hosts.md): libpython preloaded, and nothing but the Python standard library.
"""
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import fmpy
import pytest
from fmpy import read_model_description

from fmu_runner import run
from quadmodel.parameters import DESIRED_NAMES, STATE_NAMES

HOST_SOURCE = Path(__file__).resolve().parent / "c_host" / "fmi2_host.c"
FMI2_HEADERS = Path(fmpy.__file__).resolve().parent / "c-code"
FORCES = {"f1": 0.40, "f2": 0.36, "f3": 0.37, "f4": 0.35}


def libpython() -> Path:
    """The shared libpython of this interpreter (what a non-Python host must preload)."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        pytest.fail(f"{sys.executable} is a static build (no libpython{sysconfig.get_python_version()}.so): "
                    "an FMU made with pythonfmu cannot be loaded by a non-Python host with this Python")
    path = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    assert path.is_file(), f"{path} does not exist"
    return path


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    """fmi2_host compiled with gcc against the FMI 2.0 headers that fmpy ships."""
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not installed: the C host cannot be compiled (apt-get install gcc)")
    assert (FMI2_HEADERS / "fmi2FunctionTypes.h").is_file(), f"fmpy ships no FMI 2 headers in {FMI2_HEADERS}"
    binary = tmp_path_factory.mktemp("c_host") / "fmi2_host"
    result = subprocess.run([gcc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{FMI2_HEADERS}",
                             "-o", str(binary), str(HOST_SOURCE), "-ldl"], capture_output=True, text=True)
    assert result.returncode == 0, f"gcc failed:\n{result.stderr}"
    return binary


class Unzipped:
    """An FMU extracted to a folder, with what the C host needs from modelDescription.xml."""

    def __init__(self, fmu: Path, folder: Path):
        self.dir = folder / fmu.stem
        with zipfile.ZipFile(fmu) as archive:
            archive.extractall(self.dir)
        md = read_model_description(str(fmu))
        self.identifier = md.coSimulation.modelIdentifier
        self.guid = md.guid
        self.vr = {v.name: v.valueReference for v in md.modelVariables}


@pytest.fixture(scope="module")
def unzipped(real_fmus, tmp_path_factory) -> dict:
    folder = tmp_path_factory.mktemp("unzipped")
    return {name: Unzipped(real_fmus[name], folder) for name in ("Quadrotor", "Controller", "Trajectory")}


def host_environment(preload: bool = True, **extra: str) -> dict:
    """The environment of a plain non-Python process: no PYTHON* variables, LD_PRELOAD of libpython."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON") and k != "LD_PRELOAD"}
    if preload:
        env["LD_PRELOAD"] = str(libpython())
    env.update(extra)
    return env


def run_host(host: Path, fmu: Unzipped, h: float, n_steps: int, outputs, start=None, integers=None, sets=None,
             env=None, check=True):
    """Run the C host; return (rows as lists of floats, the CompletedProcess)."""
    args = [str(host)]
    for name, value in (start or {}).items():
        args += ["-p", f"{fmu.vr[name]}={float(value)!r}"]
    for name, value in (integers or {}).items():
        args += ["-P", f"{fmu.vr[name]}={int(value)}"]
    for k, values in (sets or {}).items():
        for name, value in values.items():
            args += ["-s", f"{k}:{fmu.vr[name]}={float(value)!r}"]
    args += ["-o", ",".join(str(fmu.vr[name]) for name in outputs),
             str(fmu.dir), fmu.identifier, fmu.guid, repr(h), str(n_steps)]
    result = subprocess.run(args, capture_output=True, text=True, timeout=120,
                            env=host_environment() if env is None else env)
    if check:
        assert result.returncode == 0, f"fmi2_host exited with {result.returncode}:\n{result.stderr}"
    lines = result.stdout.splitlines()
    if check:
        assert lines[0] == "time," + ",".join(f"vr{fmu.vr[name]}" for name in outputs)
    rows = [[float(x) for x in line.split(",")] for line in lines[1:]]
    return rows, result


def test_quadrotor_in_the_c_host_equals_fmpy(host, unzipped, real_fmus):
    """Constant forces for 1 s at 1 ms, from a tilted, spinning start: every state, every step."""
    start = FORCES | {"vx0": 0.2, "phi0": 0.05, "wz0": 0.3, "z0": 1.0}
    rows, _ = run_host(host, unzipped["Quadrotor"], 1e-3, 1000, STATE_NAMES, start=start)
    expected = run(real_fmus["Quadrotor"], 1e-3, 1000, STATE_NAMES, start=start)
    assert len(rows) == 1001
    assert rows == expected                     # bit for bit, time column included
    assert rows[-1][3] != 1.0                   # it did move (z)


def test_controller_feedthrough_in_the_c_host_equals_fmpy(host, unzipped, real_fmus):
    """Inputs set after initialization change the outputs at the same communication point."""
    outputs = ["f1", "f2", "f3", "f4", "mu1", "phi_d", "theta_d", "ex", "y_norm"]
    measured = dict(zip(STATE_NAMES, [0.1, -0.05, 0.9, 0.02, 0.0, -0.03, 0.04, -0.02, 0.1, 0.0, 0.3, -0.1]))
    desired = dict(zip(DESIRED_NAMES, [0.2, 0.1, 1.1] + [0.01 * i for i in range(12)] + [0.05, 0.0, 0.0]))
    sets = {0: measured | desired, 2: {"z": 0.8, "az_d": 0.5}, 3: {"psi": 0.2}}
    start = {"eps1": 0.4, "eps2": 1.5}
    rows, _ = run_host(host, unzipped["Controller"], 1e-3, 5, outputs, start=start, sets=sets)
    expected = run(real_fmus["Controller"], 1e-3, 5, outputs, start=start, sets=sets)
    assert rows == expected
    assert rows[2][1] != rows[1][1] and rows[3][1] != rows[2][1]   # f1 follows the inputs set at k = 2, 3


def test_trajectory_integer_parameter_in_the_c_host(host, unzipped, real_fmus):
    outputs = ["x_d", "y_d", "z_d", "ax_d", "psi_d", "psi_d_ddot"]
    rows, _ = run_host(host, unzipped["Trajectory"], 0.01, 50, outputs, integers={"kind": 2})
    assert rows == run(real_fmus["Trajectory"], 0.01, 50, outputs, start={"kind": 2})


def test_the_fmus_need_only_the_python_standard_library(host, unzipped, tmp_path):
    """With numpy made unimportable, and every import of the FMU's module traced: the FMU's
    own imports are its shipped modules, pythonfmu's shipped copy, and the standard library."""
    poison = tmp_path / "poison"
    for package in ("numpy", "scipy"):
        (poison / package).mkdir(parents=True)
        (poison / package / "__init__.py").write_text(f"raise ImportError('{package} is poisoned for this test')\n")
    env = host_environment(PYTHONPATH=str(poison), PYTHONPROFILEIMPORTTIME="1")
    fmu = unzipped["Quadrotor"]
    rows, result = run_host(host, fmu, 1e-3, 10, ["z", "vz"], start={"f1": 0.5}, env=env)
    assert len(rows) == 11 and rows[-1][2] != 0.0
    script_module = (fmu.dir / "resources" / "slavemodule.txt").read_text().strip()
    imported = _fmu_imports(result.stderr, script_module)
    assert script_module in imported, "the import trace does not show the FMU's module"
    prefix = script_module.rsplit("_", 1)[0]    # qfmi_<Name>_<hash8>
    # The trace also lists failed probes of optional modules (copy.py tries Jython's
    # org.python.core): a module that does not exist here cannot have been needed.
    foreign = sorted(m for m in imported if m.split(".")[0] not in sys.stdlib_module_names
                     and not m.startswith(prefix) and m.split(".")[0] != "pythonfmu"
                     and importlib.util.find_spec(m.split(".")[0]) is not None)
    assert foreign == [], f"the FMU imports modules outside the standard library: {foreign}"
    pythonfmu_origin = [m for m in imported if m.split(".")[0] == "pythonfmu"]
    assert pythonfmu_origin, "pythonfmu (shipped in resources/) should be imported by the FMU"


def _fmu_imports(trace: str, script_module: str) -> set[str]:
    """Modules imported while the FMU's script module was imported (PYTHONPROFILEIMPORTTIME).

    The trace lists an import after everything it imported, children indented deeper, so
    the subtree of a top-level import is the run of indented lines just before it.
    """
    pattern = re.compile(r"import time:\s+\d+ \|\s+\d+ \| ( *)(\S+)")
    subtree: list[str] = []
    for line in trace.splitlines():
        match = pattern.match(line)
        if match is None:
            continue
        indent, module = match.groups()
        if indent:
            subtree.append(module)
            continue
        if module == script_module:
            return set(subtree) | {module}
        subtree = []
    return set()


def test_without_the_libpython_preload_the_binary_does_not_load(host, unzipped):
    """The exact failure a Linux tool reports when libpython is not in the process."""
    _, result = run_host(host, unzipped["Quadrotor"], 1e-3, 1, ["z"], env=host_environment(preload=False),
                         check=False)
    assert result.returncode == 2
    assert "undefined symbol: _Py_NoneStruct" in result.stderr, result.stderr


def test_loading_libpython_in_the_host_replaces_the_preload(host, unzipped, real_fmus):
    """dlopen(libpython, RTLD_GLOBAL) before the FMU binary is the in-program equivalent."""
    env = host_environment(preload=False)
    fmu = unzipped["Quadrotor"]
    args = [str(host), "-l", str(libpython()), "-p", f"{fmu.vr['f1']}=0.5", "-o", str(fmu.vr["vz"]),
            str(fmu.dir), fmu.identifier, fmu.guid, "0.01", "10"]
    result = subprocess.run(args, capture_output=True, text=True, timeout=60, env=env)
    assert result.returncode == 0, result.stderr
    rows = [[float(x) for x in line.split(",")] for line in result.stdout.splitlines()[1:]]
    assert rows == run(real_fmus["Quadrotor"], 0.01, 10, ["vz"], start={"f1": 0.5})


def test_a_model_error_reaches_the_c_host_as_discard_with_its_message(host, unzipped):
    """The Controller's singular thrust: the step is discarded, the logger gets the reason,
    and the host process ends normally (no crash in terminate/free)."""
    measured = dict(zip(STATE_NAMES, [0.0] * 12))
    sets = {0: measured, 1: {"az_d": -25.0}}     # commanded vertical acceleration below -g
    rows, result = run_host(host, unzipped["Controller"], 1e-3, 3, ["f1"], sets=sets, check=False)
    assert result.returncode == 4, result.stderr
    assert "fmi2DoStep(0.001, 0.001) returned fmi2Discard" in result.stderr
    assert re.search(r"\[ERROR\] host \(logStatusError\): host: .*mu1", result.stderr), result.stderr
    assert len(rows) == 2                        # rows at t = 0 and t = 1 ms were printed
