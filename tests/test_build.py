"""build_fmus: packaging, modelDescription.xml, reproducibility, and the FMUs run through fmpy.

Every test runs on the fixture FMUs of tests/fixtures/ and on every real FMU whose script
exists in fmus/ (none is skipped silently: an existing script must build and validate).
"""
import ast
import importlib.util
import math
import os
import re
import shutil
import subprocess
import sys
import uuid
import zipfile
from contextlib import contextmanager
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

import build_fmus
from orchestrator.core import fmi_metadata
from orchestrator.fmubuild import locations, sources

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(__file__).resolve().parent / "fixtures"
FIXTURE_SCRIPTS = {"SupportGain": FIXTURES / "support_gain.py",
                   "SupportIntegrator": FIXTURES / "support_integrator.py"}
REAL = [name for name, present in build_fmus.available().items() if present]
ALL = list(FIXTURE_SCRIPTS) + REAL
EPOCH = "1700000000"


def build_all(out: Path) -> dict[str, Path]:
    paths = {name: build_fmus.build_fmu(script, out) for name, script in FIXTURE_SCRIPTS.items()}
    if REAL:
        paths.update(zip(REAL, build_fmus.build(REAL, out)))
    return paths


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    old = os.environ.get("SOURCE_DATE_EPOCH")
    os.environ["SOURCE_DATE_EPOCH"] = EPOCH
    try:
        yield build_all(tmp_path_factory.mktemp("fmus"))
    finally:
        if old is None:
            del os.environ["SOURCE_DATE_EPOCH"]
        else:
            os.environ["SOURCE_DATE_EPOCH"] = old


def declared(name):
    """A fresh in-process instance of the model class, as the script declares it."""
    script = FIXTURE_SCRIPTS.get(name) or build_fmus.FMU_NAMES[name]
    spec = importlib.util.spec_from_file_location(f"declared_{script.stem}", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return getattr(module, name)(instance_name="declared")


@contextmanager
def loaded(path, instance_name="inst"):
    """An instantiated FMU2Slave with its log messages collected in ``logs``."""
    md = read_model_description(str(path))
    unzipped = extract(str(path))
    logs = []

    from orchestrator.fmi import fmu_log as fmi_logging
    handler = lambda name, status, category, text: logs.append((status, text))  # noqa: E731
    fmi_logging.add_handler(instance_name, handler)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=instance_name)
    fmu.instantiate(callbacks=fmi_logging.callbacks(), loggingOn=True)
    fmu.vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu.md = md
    try:
        yield fmu, logs
    finally:
        fmu.terminate()
        fmu.freeInstance()
        fmi_logging.remove_handler(instance_name, handler)
        shutil.rmtree(unzipped, ignore_errors=True)


def initialized(fmu, **parameters):
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    for name, value in parameters.items():
        (fmu.setInteger if isinstance(value, int) else fmu.setReal)([fmu.vr[name]], [value])
    fmu.exitInitializationMode()


# ---------------------------------------------------------------------------- modelDescription.xml
@pytest.mark.parametrize("name", ALL)
def test_fmu_validates(built, name):
    assert validate_fmu(str(built[name])) == []


@pytest.mark.parametrize("name", ALL)
def test_model_description_matches_the_declarations(built, name):
    md = read_model_description(str(built[name]))
    instance = declared(name)
    assert md.coSimulation.modelIdentifier == name
    assert md.coSimulation.needsExecutionTool is False
    assert md.coSimulation.canHandleVariableCommunicationStepSize is True
    assert md.coSimulation.canGetAndSetFMUstate is True and md.coSimulation.canSerializeFMUstate is True
    assert md.generationTool == f"quadrotor-fmi {locations.project_version()} (pythonfmu 0.7.0)"
    assert md.generationDateAndTime == "2023-11-14T22:13:20Z"
    assert uuid.UUID(md.guid)

    declared_vars = {v.name: v for v in instance.vars.values()}
    assert [v.name for v in md.modelVariables] == list(declared_vars)
    unit_names = {u.name: u for u in md.unitDefinitions}
    for variable in md.modelVariables:
        source = declared_vars[variable.name]
        assert variable.causality == source.causality.name
        assert variable.description == source.description
        if variable.type == "Real":
            assert variable.unit == instance.units.get(variable.name)
            if variable.unit is not None:
                assert unit_names[variable.unit].baseUnit is not None
        if variable.causality == "parameter":
            assert (variable.variability, variable.initial) == ("tunable", "exact")
            assert float(variable.start) == getattr(instance, variable.name)
        elif variable.causality == "input":
            assert variable.variability == ("continuous" if variable.type == "Real" else "discrete")
            assert float(variable.start) == getattr(instance, variable.name)
        elif variable.causality == "output":
            assert variable.variability == ("continuous" if variable.type == "Real" else "discrete")
            assert (variable.initial, variable.start) == ("calculated", None)

    inputs = [v for v in md.modelVariables if v.causality == "input"]
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert [u.variable for u in md.outputs] == outputs
    declared_deps = getattr(type(instance), "OUTPUT_DEPENDENCIES", None)
    for u in md.outputs:
        if not instance.DIRECT_FEEDTHROUGH:
            expected = []
        elif declared_deps is None:
            expected = inputs
        else:
            expected = [v for v in inputs if v.name in declared_deps[u.variable.name]]
        assert u.dependencies == expected, u.variable.name
    assert [u.variable for u in md.initialUnknowns] == outputs


def test_unit_definitions_have_si_exponents(built):
    md = read_model_description(str(built["SupportGain"]))
    base = {u.name: u.baseUnit for u in md.unitDefinitions}
    assert (base["N.m"].kg, base["N.m"].m, base["N.m"].s) == (1, 2, -2)
    assert (base["m"].m, base["m"].kg, base["m"].s) == (1, 0, 0)


@pytest.mark.parametrize("unit, exponents", [
    ("m", {"m": 1}), ("m/s", {"m": 1, "s": -1}), ("m/s2", {"m": 1, "s": -2}), ("m/s3", {"m": 1, "s": -3}),
    ("m/s4", {"m": 1, "s": -4}), ("rad", {"rad": 1}), ("rad/s", {"rad": 1, "s": -1}),
    ("rad/s2", {"rad": 1, "s": -2}), ("N", {"kg": 1, "m": 1, "s": -2}), ("N.m", {"kg": 1, "m": 2, "s": -2}),
    ("kg", {"kg": 1}), ("kg.m2", {"kg": 1, "m": 2}), ("s", {"s": 1}), ("1/s", {"s": -1}),
    ("1/s2", {"s": -2}), ("Hz", {"s": -1}), ("N.m.s", {"kg": 1, "m": 2, "s": -1}), ("s-1", {"s": -1}),
    ("N/m", {"kg": 1, "s": -2}),
])
def test_base_unit_exponents(unit, exponents):
    assert fmi_metadata.base_unit_exponents(unit) == exponents


@pytest.mark.parametrize("unit", ["furlong", "m/s/s", "m^2", "m..s"])
def test_unreadable_unit_is_refused(unit):
    with pytest.raises(ValueError, match="unit"):
        fmi_metadata.base_unit_exponents(unit)


# ---------------------------------------------------------------------------- packaging
def test_two_builds_are_byte_identical(built, tmp_path, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", EPOCH)
    again = build_all(tmp_path)
    for name in ALL:
        assert again[name].read_bytes() == built[name].read_bytes(), name


@pytest.mark.parametrize("name", ALL)
def test_zip_layout_and_unique_module_names(built, name):
    with zipfile.ZipFile(built[name]) as archive:
        names = archive.namelist()
        assert names == sorted(names)
        assert {info.date_time for info in archive.infolist()} == {build_fmus.ZIP_TIMESTAMP}
        assert f"binaries/linux64/{name}.so" in names and f"binaries/win64/{name}.dll" in names
        assert "resources/pythonfmu/fmi2slave.py" in names
        module = archive.read("resources/slavemodule.txt").decode()
        prefix = module[: module.index("_", len(f"qfmi_{name}_")) + 1]
        assert prefix.startswith(f"qfmi_{name}_") and len(prefix) == len(f"qfmi_{name}_") + 9
        assert f"resources/{module}.py" in names
        assert f"resources/{prefix}fmu_support.py" in names
        shipped = [n for n in names if n.startswith(f"resources/{prefix}") and n.endswith(".py")]
        assert any(n.startswith(f"resources/{prefix}quadmodel/") for n in shipped)
        for entry in shipped:
            tree = ast.parse(archive.read(entry))
            for node in ast.walk(tree):
                imported = ([a.name for a in node.names] if isinstance(node, ast.Import)
                            else [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 else [])
                for module_name in imported:
                    assert module_name.split(".")[0] not in build_fmus.SHIPPED_MODULES, (entry, module_name)


def make_quadmodel(folder: Path, mark: float) -> Path:
    package = folder / "quadmodel"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text(f"from .value import MARK\n")
    (package / "value.py").write_text(f"MARK = {mark!r}\n")
    return package


def test_each_fmu_runs_with_its_own_quadmodel(tmp_path):
    first = build_fmus.build_fmu(FIXTURES / "support_marked.py", tmp_path / "one",
                                 quadmodel=make_quadmodel(tmp_path / "v1", 1.0))
    second = build_fmus.build_fmu(FIXTURES / "support_marked.py", tmp_path / "two",
                                  quadmodel=make_quadmodel(tmp_path / "v2", 2.0))
    with loaded(first, "first") as (one, _), loaded(second, "second") as (two, _):
        for fmu in (one, two):
            initialized(fmu)
            fmu.doStep(0.0, 0.1)
        assert one.getReal([one.vr["mark"], one.vr["mark_now"]]) == [1.0, 1.0]
        assert two.getReal([two.vr["mark"], two.vr["mark_now"]]) == [2.0, 2.0]


def test_import_rewriting():
    source = ("import os\n"
              "import quadmodel\n"
              "import quadmodel.rotation as rot  # comment\n"
              "from quadmodel.errors import ModelError\n"
              "from fmu_support import (QuadFmuSlave,\n"
              "                         ParameterError)\n"
              "TEXT = 'from quadmodel import X'\n"
              "from . import sibling\n"
              "ALPHA = '\u03b1'; import quadmodel as q\n").encode()
    rewritten = sources.rewrite_imports(source, "x.py", "P_").decode()
    assert rewritten.splitlines() == [
        "import os",
        "import P_quadmodel as quadmodel",
        "import P_quadmodel.rotation as rot  # comment",
        "from P_quadmodel.errors import ModelError",
        "from P_fmu_support import (QuadFmuSlave,",
        "                         ParameterError)",
        "TEXT = 'from quadmodel import X'",
        "from . import sibling",
        "ALPHA = '\u03b1'; import P_quadmodel as q",
    ]
    with pytest.raises(build_fmus.BuildError, match="statement of its own"):
        sources.rewrite_imports(b"import os, quadmodel\n", "x.py", "P_")
    with pytest.raises(build_fmus.BuildError, match="import quadmodel.rotation as NAME"):
        sources.rewrite_imports(b"import quadmodel.rotation\n", "x.py", "P_")


@pytest.mark.parametrize("body, problem", [
    ("DIRECT_FEEDTHROUGH = True\n    def step(self, t, h):\n        pass\n", "does not implement compute_outputs"),
    ("def __init__(self, **kw):\n        super().__init__(**kw)\n        self.real('v', 'output', 'parsec', 'v')\n"
     "    def step(self, t, h):\n        pass\n", "variable(s) v: unit 'parsec'"),
    ("pass\n", "does not implement step"),
])
def test_broken_scripts_give_a_build_error(tmp_path, body, problem):
    script = tmp_path / "broken.py"
    script.write_text(f"from fmu_support import QuadFmuSlave\n\n\nclass Broken(QuadFmuSlave):\n    {body}")
    with pytest.raises(build_fmus.BuildError, match=re.escape(problem)):
        build_fmus.build_fmu(script, tmp_path)
    assert not (tmp_path / "Broken.fmu").exists()


# ---------------------------------------------------------------------------- running through fmpy
def test_feedthrough_via_fmpy(built):
    with loaded(built["SupportGain"]) as (fmu, logs):
        initialized(fmu, k=3.0)
        for u in (1.0, -2.0, 0.5):
            fmu.setReal([fmu.vr["u"]], [u])
            assert fmu.getReal([fmu.vr["y"]]) == [3.0 * u]  # same time instant, before doStep
        fmu.doStep(0.0, 0.1)
        assert fmu.getReal([fmu.vr["y"]]) == [1.5]
    assert logs == []


def record(fmu, outputs, start, steps, h=0.01):
    rows = []
    for i in range(steps):
        t = start + i * h
        if "u" in fmu.vr:
            fmu.setReal([fmu.vr["u"]], [math.sin(7.0 * t)])
        fmu.doStep(t, h)
        rows.append(fmu.getReal(outputs))
    return rows


@pytest.mark.parametrize("name", ["SupportIntegrator"] + REAL)
def test_fmu_state_rollback_repeats_bit_for_bit(built, name):
    with loaded(built[name]) as (fmu, logs):
        initialized(fmu)
        outputs = [v.valueReference for v in fmu.md.modelVariables
                   if v.causality == "output" and v.type == "Real"]
        record(fmu, outputs, 0.0, 5)
        state = fmu.getFMUstate()
        reference = record(fmu, outputs, 0.05, 10)
        fmu.setFMUstate(state)
        assert record(fmu, outputs, 0.05, 10) == reference
        serialized = fmu.serializeFMUstate(state)
        fmu.freeFMUstate(state)
        copy = fmu.deSerializeFMUstate(serialized)
        fmu.setFMUstate(copy)
        assert record(fmu, outputs, 0.05, 10) == reference
        fmu.freeFMUstate(copy)
    assert [message for status, message in logs if status >= 3] == []


def test_step_error_is_discard_with_a_logged_reason(built):
    with loaded(built["SupportIntegrator"], "integrator") as (fmu, logs):
        initialized(fmu, x_limit=1.0, noise=0.0)
        fmu.setReal([fmu.vr["u"]], [1.0])
        fmu.doStep(0.0, 0.25)
        state = fmu.getFMUstate()
        with pytest.raises(FMICallException) as failure:
            fmu.doStep(0.25, 1.0)
        assert failure.value.status == 2  # fmi2Discard
        [(status, message)] = logs
        assert status == 3 and message.startswith("integrator: step failed at t = 0.25 s:")
        assert fmu.getReal([fmu.vr["x"]]) == [0.75]
        with pytest.raises(FMICallException):
            fmu.doStep(0.25, 0.1)       # a failed instance refuses to step on
        fmu.setFMUstate(state)          # ... until a state from before the failure is set
        fmu.doStep(0.25, 0.25)
        assert fmu.getReal([fmu.vr["x"]]) == [1.0]
        fmu.freeFMUstate(state)
    # leaving the block terminated and freed the instance: the process is still alive


def test_getter_error_is_logged_and_discards_the_next_step(built):
    with loaded(built["SupportGain"], "gain") as (fmu, logs):
        initialized(fmu, u_max=1.0, k=2.0)
        fmu.setReal([fmu.vr["u"]], [0.5])
        assert fmu.getReal([fmu.vr["y"]]) == [1.0]
        fmu.setReal([fmu.vr["u"]], [2.0])
        assert fmu.getReal([fmu.vr["y"]]) == [1.0]  # the call cannot fail; it logs
        assert [status for status, _ in logs] == [3]
        assert "gain: computing outputs failed at t = 0 s" in logs[0][1]
        with pytest.raises(FMICallException):
            fmu.doStep(0.0, 0.1)


# ---------------------------------------------------------------------------- up to date, CLI
@pytest.fixture
def registry(tmp_path, monkeypatch):
    script = tmp_path / "src" / "support_gain.py"
    script.parent.mkdir()
    shutil.copy(FIXTURE_SCRIPTS["SupportGain"], script)
    monkeypatch.setattr(locations, "FMU_NAMES", {"SupportGain": script})
    return script


def test_ensure_built_rebuilds_only_what_changed(registry, tmp_path):
    out = tmp_path / "out"
    assert not build_fmus.is_up_to_date(out)
    first = build_fmus.ensure_built(out)
    assert list(first) == ["SupportGain"] and first["SupportGain"].is_file()
    assert (out / "README.txt").is_file() and (out / "manifest.json").is_file()
    stamp = first["SupportGain"].stat().st_mtime_ns
    assert build_fmus.is_up_to_date(out)
    assert build_fmus.ensure_built(out) == first
    assert first["SupportGain"].stat().st_mtime_ns == stamp
    registry.write_text(registry.read_text() + "\n# changed\n")
    assert not build_fmus.is_up_to_date(out)
    build_fmus.ensure_built(out)
    assert build_fmus.is_up_to_date(out)
    first["SupportGain"].write_bytes(b"damaged")
    assert not build_fmus.is_up_to_date(out)
    assert zipfile.is_zipfile(build_fmus.ensure_built(out)["SupportGain"])


def test_build_api_errors(tmp_path):
    with pytest.raises(build_fmus.BuildError, match="unknown FMU name.*NoSuch.*known names: Quadrotor"):
        build_fmus.build(["NoSuch"], tmp_path)
    with pytest.raises(build_fmus.BuildError, match="FMI 4 is not supported"):
        build_fmus.build(None, tmp_path, fmi=4)
    missing = [name for name in build_fmus.FMU_NAMES if name not in REAL]
    if missing:
        with pytest.raises(build_fmus.BuildError, match="does not exist yet"):
            build_fmus.build([missing[0]], tmp_path)


def cli(*args, prelude=""):
    code = f"import sys; {prelude}import build_fmus; sys.exit(build_fmus.main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)


def test_cli_unknown_name_exits_2_naming_it():
    result = cli("--only", "NoSuchFMU", "--out", "/nonexistent/never-built")
    assert result.returncode == 2
    assert "NoSuchFMU" in result.stderr and "Quadrotor" in result.stderr
    assert "Traceback" not in result.stderr


def test_cli_refuses_unknown_fmi_version():
    result = cli("--fmi", "4")
    assert result.returncode == 2 and "FMI 4 is not supported" in result.stderr


def test_cli_without_pythonfmu_says_so(tmp_path):
    result = cli("--out", str(tmp_path), prelude="sys.modules['pythonfmu'] = None; ")
    assert result.returncode == 1 and "pythonfmu is not installed" in result.stderr
    assert "Traceback" not in result.stderr


def test_cli_builds_and_validates(tmp_path):
    result = subprocess.run([sys.executable, "build_fmus.py", "--out", str(tmp_path), "--validate"], cwd=ROOT,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    for name in build_fmus.FMU_NAMES:
        assert (f"built " in result.stdout and name in result.stdout) if name in REAL else \
            f"skipped {name}" in result.stdout
    assert "problem" not in result.stdout


def test_an_fmu_built_after_running_fmus_in_the_same_process_has_its_binaries(tmp_path):
    """After a run, ``import pythonfmu`` may give the copy an FMU ships in its resources/ (no
    binaries): the build still takes the installed package's binaries, and the FMU loads."""
    import fmpy

    from orchestrator.master.runner import run
    from orchestrator.system import load_system

    run(load_system("paper-ideal", stop_time=0.01))
    path = build_fmus.build(["Wind"], out=tmp_path)[0]
    names = zipfile.ZipFile(path).namelist()
    assert any(n.startswith("binaries/linux64/") and n.endswith(".so") for n in names)
    result = fmpy.simulate_fmu(str(path), stop_time=0.01, step_size=0.005, fmi_call_logger=None)
    assert len(result) >= 2
