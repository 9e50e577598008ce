"""The FMI 3.0 variants (issue 5, item 5): ``build_fmus.build(fmi=3)`` builds the same blocks
from the same scripts with pythonfmu3; every FMU validates; the interface (names, types,
units, start values, ModelStructure) is that of the FMI 2.0 FMU; and driven through fmpy's
FMI 3 API (fmpy.fmi3.FMU3Slave) each FMU, and the closed ideal loop, give the FMI 2.0
results bit for bit.
"""
import ast
import math
import sys
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

import build_fmus
from fmu_runner import FmuRunner, run
from quadmodel.parameters import DESIRED_NAMES, STATE_NAMES

FORCES = {"f1": 0.40, "f2": 0.36, "f3": 0.37, "f4": 0.35}
TYPES_2_TO_3 = {"Real": "Float64", "Integer": "Int32"}
FMI3_DISCARD = 2


@pytest.fixture(scope="module")
def fmi3_fmus(real_fmus3) -> dict:
    """Every available FMU built as FMI 3.0 (build/fmus3, conftest.project_fmus): {name: Path}."""
    return real_fmus3


def test_the_same_blocks_are_built(fmi3_fmus, real_fmus):
    assert list(fmi3_fmus) == list(real_fmus)
    assert {"Quadrotor", "Controller", "Trajectory"} <= set(fmi3_fmus)
    for name, path in fmi3_fmus.items():
        assert path.name == f"{name}.fmu" and path.parent != real_fmus[name].parent


def test_default_folder_is_separate():
    assert build_fmus.default_out(3) == build_fmus.DEFAULT_OUT3 != build_fmus.default_out(2)
    assert build_fmus.DEFAULT_OUT3.name == "fmus3"


@pytest.mark.parametrize("name", list(build_fmus.FMU_NAMES))
def test_every_fmi3_fmu_validates(fmi3_fmus, name):
    assert name in fmi3_fmus, f"{name}: its script {build_fmus.FMU_NAMES[name]} is missing, so no FMU was built"
    md = read_model_description(str(fmi3_fmus[name]))
    assert md.fmiVersion == "3.0" and md.coSimulation.modelIdentifier == name
    assert validate_fmu(str(fmi3_fmus[name])) == []


def test_the_interface_is_that_of_the_fmi2_fmu(fmi3_fmus, real_fmus):
    """Same variables in the same order, same types, causality, variability, initial, start,
    unit and description; same output dependencies and initial unknowns; same unit
    definitions (plus "s" of the independent variable); same capability flags."""
    for name in fmi3_fmus:
        md3 = read_model_description(str(fmi3_fmus[name]))
        md2 = read_model_description(str(real_fmus[name]))
        first, *variables3 = md3.modelVariables
        assert (first.name, first.causality, first.variability, first.valueReference, first.unit) == \
            ("time", "independent", "continuous", 0, "s")
        assert [v.name for v in variables3] == [v.name for v in md2.modelVariables], name
        for v3, v2 in zip(variables3, md2.modelVariables):
            assert v3.type == TYPES_2_TO_3[v2.type], (name, v2.name)
            for key in ("causality", "variability", "initial", "unit", "description", "start"):
                assert getattr(v3, key) == getattr(v2, key), (name, v2.name, key)
        assert _structure(md3.outputs) == _structure(md2.outputs), name
        assert _structure(md3.initialUnknowns) == _structure(md2.initialUnknowns), name
        units2 = {u.name: str(u.baseUnit) for u in md2.unitDefinitions}
        units3 = {u.name: str(u.baseUnit) for u in md3.unitDefinitions}
        assert units3 == units2 | {"s": units3["s"]} and "s=1" in units3["s"], name
        assert md3.description == md2.description and md3.author == md2.author
        for flag in ("needsExecutionTool", "canGetAndSetFMUstate", "canSerializeFMUstate",
                     "canHandleVariableCommunicationStepSize", "canBeInstantiatedOnlyOncePerProcess"):
            assert getattr(md3.coSimulation, flag) == getattr(md2.coSimulation, flag), (name, flag)


def _structure(unknowns):
    return [(u.variable.name, None if u.dependencies is None else [d.name for d in u.dependencies])
            for u in unknowns]


def test_fmi3_builds_are_reproducible(tmp_path, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    first = build_fmus.build(["Quadrotor"], tmp_path / "a", fmi=3)[0]
    second = build_fmus.build(["Quadrotor"], tmp_path / "b", fmi=3)[0]
    assert first.read_bytes() == second.read_bytes()
    md = read_model_description(str(first))
    assert md.generationDateAndTime == "2023-11-14T22:13:20Z"
    assert md.generationTool.startswith("quadrotor-fmi ") and "(pythonfmu3 0.3." in md.generationTool


def test_ensure_built_fmi3_reuses_what_is_current(tmp_path):
    out = tmp_path / "fmus3"
    built = build_fmus.ensure_built(out, ["Quadrotor"], fmi=3)
    assert build_fmus.is_up_to_date(out, ["Quadrotor"], fmi=3)
    assert not build_fmus.is_up_to_date(out, ["Quadrotor"], fmi=2)    # a different set of inputs
    stamp = built["Quadrotor"].stat().st_mtime_ns
    assert build_fmus.ensure_built(out, ["Quadrotor"], fmi=3)["Quadrotor"].stat().st_mtime_ns == stamp


def test_fmi3_fmus_import_only_the_standard_library_at_module_level(fmi3_fmus):
    """Static complement of tests/test_c_host.py (which runs an FMI 2.0 FMU with numpy made
    unimportable): every module-level import of every shipped Python file is the standard
    library, a module shipped in the FMU, or pythonfmu3 (whose numpy imports are inside the
    functions for array variables, which these FMUs do not declare)."""
    for name, path in fmi3_fmus.items():
        with zipfile.ZipFile(path) as archive:
            files = [n for n in archive.namelist() if n.startswith("resources/") and n.endswith(".py")]
            prefix = archive.read("resources/slavemodule.txt").decode().rsplit("_", 2)[0] + "_"
            for entry in files:
                tree = ast.parse(archive.read(entry))
                for node in tree.body:
                    if isinstance(node, ast.Import):
                        modules = [alias.name for alias in node.names]
                    elif isinstance(node, ast.ImportFrom) and node.level == 0:
                        modules = [node.module]
                    else:
                        continue
                    for module in modules:
                        root = module.split(".")[0]
                        assert (root in sys.stdlib_module_names or root.startswith(prefix)
                                or root == "pythonfmu3"), (name, entry, module)


# ---------------------------------------------------------------- single FMUs, FMI 3 == FMI 2
def test_quadrotor_under_constant_forces_equals_fmi2(fmi3_fmus, real_fmus):
    start = FORCES | {"vx0": 0.2, "phi0": 0.05, "wz0": 0.3, "z0": 1.0}
    fmi3 = run(fmi3_fmus["Quadrotor"], 1e-3, 1000, STATE_NAMES, start=start)
    fmi2 = run(real_fmus["Quadrotor"], 1e-3, 1000, STATE_NAMES, start=start)
    assert fmi3 == fmi2
    assert fmi3[-1][3] != 1.0


@pytest.mark.parametrize("kind", [1, 2, 3])
def test_trajectory_outputs_equal_fmi2(fmi3_fmus, real_fmus, kind):
    fmi3 = run(fmi3_fmus["Trajectory"], 0.01, 300, DESIRED_NAMES, start={"kind": kind})
    fmi2 = run(real_fmus["Trajectory"], 0.01, 300, DESIRED_NAMES, start={"kind": kind})
    assert fmi3 == fmi2


def test_controller_feedthrough_equals_fmi2(fmi3_fmus, real_fmus):
    outputs = ["f1", "f2", "f3", "f4", "phi_d", "theta_d", "mu1", "tau_x", "tau_y", "tau_z", "ex", "ey", "ez",
               "x_norm", "y_norm", "z_norm"]
    measured = dict(zip(STATE_NAMES, [0.1, -0.05, 0.9, 0.02, 0.0, -0.03, 0.04, -0.02, 0.1, 0.0, 0.3, -0.1]))
    desired = dict(zip(DESIRED_NAMES, [0.2, 0.1, 1.1] + [0.01 * i for i in range(12)] + [0.05, 0.0, 0.0]))
    sets = {0: measured | desired, 2: {"z": 0.8, "az_d": 0.5}, 3: {"psi": 0.2}, 7: {"wx": -0.4}}
    start = {"eps1": 0.4, "eps2": 1.5}
    fmi3 = run(fmi3_fmus["Controller"], 1e-3, 10, outputs, start=start, sets=sets)
    fmi2 = run(real_fmus["Controller"], 1e-3, 10, outputs, start=start, sets=sets)
    assert fmi3 == fmi2
    assert fmi3[2][1] != fmi3[1][1]                     # the inputs set at k = 2 show at k = 2


def test_every_block_equals_fmi2_under_varying_inputs(fmi3_fmus, real_fmus):
    """Each FMU alone, every input changed at every step for 0.3 s at 1 ms: all outputs."""
    for name in fmi3_fmus:
        md = read_model_description(str(real_fmus[name]))
        inputs = [v.name for v in md.modelVariables if v.causality == "input"]
        outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        sets = {k: {n: 0.35 + 0.3 * math.sin(0.37 * k + 1.3 * i) for i, n in enumerate(inputs)} for k in range(301)}
        fmi3 = run(fmi3_fmus[name], 1e-3, 300, outputs, sets=sets if inputs else None)
        fmi2 = run(real_fmus[name], 1e-3, 300, outputs, sets=sets if inputs else None)
        assert fmi3 == fmi2, name


def test_a_start_time_other_than_zero_is_taken_from_the_first_step(fmi3_fmus, real_fmus):
    """pythonfmu3 drops fmi3EnterInitializationMode's startTime; the first step supplies it."""
    names = ["x_d", "y_d", "psi_d", "psi_d_dot"]
    with FmuRunner(fmi3_fmus["Trajectory"], "traj", {"kind": 2}, start_time=2.0) as fmi3, \
            FmuRunner(real_fmus["Trajectory"], "traj", {"kind": 2}, start_time=2.0) as fmi2, \
            FmuRunner(real_fmus["Trajectory"], "traj0", {"kind": 2}, start_time=0.0) as at_zero:
        assert fmi3.get(names) == at_zero.get(names)   # before the first step: values for t = 0
        for k in range(50):
            fmi3.do_step(2.0 + k * 0.01, 0.01)
            fmi2.do_step(2.0 + k * 0.01, 0.01)
            assert fmi3.get(names) == fmi2.get(names)
        assert fmi3.get(["time"]) == [2.0 + 49 * 0.01 + 0.01]
        warnings = [message for status, message in fmi3.log if status == 1]
        assert any("first step starts at t = 2 s" in message for message in warnings), fmi3.log


# ---------------------------------------------------------------- errors and FMU state
def test_a_model_error_is_a_discard_with_its_reason_and_no_crash(fmi3_fmus):
    fmu = FmuRunner(fmi3_fmus["Controller"], "controller")
    try:
        fmu.set(**dict(zip(STATE_NAMES, [0.0] * 12)))
        fmu.do_step(0.0, 1e-3)
        fmu.set(az_d=-25.0)                      # commanded vertical acceleration below -g
        forces = fmu.get(["f1", "f2", "f3", "f4"])
        assert all(map(math.isfinite, forces))
        with pytest.raises(FMICallException, match="fmi3DoStep failed with status 2"):
            fmu.do_step(1e-3, 1e-3)
        errors = [message for status, message in fmu.log if status == 3]
        assert any("mu1" in message and "t = 0.001 s" in message for message in errors), fmu.log
        assert any("refused" in message for message in errors)
    finally:
        fmu.close()                              # terminate + free after the failure: no crash


def test_a_getter_of_a_type_the_fmu_does_not_have_logs_instead_of_crashing(fmi3_fmus):
    with FmuRunner(fmi3_fmus["Quadrotor"], "plant") as fmu:
        assert fmu.fmu.getBoolean([fmu.vr["x"]]) == [False]
        assert fmu.fmu.getString([fmu.vr["x"]]) == [""]
        errors = [message for status, message in fmu.log if status == 3]
        assert any("not readable Boolean variables" in message for message in errors), fmu.log
        with pytest.raises(FMICallException, match="status 2"):
            fmu.do_step(0.0, 1e-3)               # the instance failed with the invalid call


def test_fmu_state_get_set_and_serialize_roll_back_exactly(fmi3_fmus):
    with FmuRunner(fmi3_fmus["Sensor"], "sensor", {"sample_rate": 200.0}) as fmu:
        names = list(STATE_NAMES)
        fmu.set(**{n + "_in": 0.1 * i for i, n in enumerate(names)})
        for k in range(5):
            fmu.do_step(k * 1e-3, 1e-3)
        state = fmu.fmu.getFMUState()
        serialized = fmu.fmu.serializeFMUState(state)
        reference = []
        for k in range(5, 20):
            fmu.do_step(k * 1e-3, 1e-3)
            reference.append(fmu.get(names))
        for restore in (lambda: fmu.fmu.setFMUState(state),
                        lambda: fmu.fmu.setFMUState(fmu.fmu.deserializeFMUState(serialized))):
            restore()
            again = []
            for k in range(5, 20):
                fmu.do_step(k * 1e-3, 1e-3)
                again.append(fmu.get(names))
            assert again == reference               # the noise generator is rolled back too
        fmu.fmu.freeFMUState(state)


# ---------------------------------------------------------------- closed ideal loop
def fly(fmus, stop_time, h, eps1=1.0, eps2=0.5):
    """Fixed-step loop Trajectory -> Controller <-> Quadrotor (as tests/test_fmus.py `fly`),
    for FMUs of either FMI version; returns (plant states, controller forces) per step."""
    traj = FmuRunner(fmus["Trajectory"], "trajectory")
    ctrl = FmuRunner(fmus["Controller"], "controller", {"eps1": eps1, "eps2": eps2})
    plant = FmuRunner(fmus["Quadrotor"], "plant")
    try:
        d_vr, s_vr = traj.vrs(DESIRED_NAMES), plant.vrs(STATE_NAMES)
        cd_vr, cs_vr = ctrl.vrs(DESIRED_NAMES), ctrl.vrs(STATE_NAMES)
        f_out, f_in = ctrl.vrs(FORCES), plant.vrs(FORCES)
        states, forces = [], []
        n = int(round(stop_time / h))
        for k in range(n + 1):
            t = k * h
            ctrl.set_real(cd_vr, traj.get_real(d_vr))
            state = plant.get_real(s_vr)
            ctrl.set_real(cs_vr, state)
            f = ctrl.get_real(f_out)
            states.append(state)
            forces.append(f)
            if k == n:
                break
            plant.set_real(f_in, f)
            for fmu in (traj, ctrl, plant):
                fmu.do_step(t, h)
        return np.array(states), np.array(forces)
    finally:
        for fmu in (traj, ctrl, plant):
            fmu.close()


def test_closed_ideal_loop_in_fmi3_equals_fmi2(fmi3_fmus, real_fmus):
    states3, forces3 = fly(fmi3_fmus, 5.0, 1e-3)
    states2, forces2 = fly(real_fmus, 5.0, 1e-3)
    assert states3.shape == (5001, 12)
    difference = max(np.abs(states3 - states2).max(), np.abs(forces3 - forces2).max())
    assert difference == 0.0, f"FMI 3 and FMI 2 loops differ by up to {difference:g}"
    assert np.linalg.norm(states3[-1, :3]) > 0.1             # it flew
