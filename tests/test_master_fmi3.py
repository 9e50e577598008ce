"""The master on FMI 3.0 FMUs (issue 5, item 5): the paper's ideal loop with the FMI 3.0
variants (build_fmus --fmi 3) gives the FMI 2.0 results bit for bit (every recorded column,
both algorithms), also with FMI 2.0 and 3.0 instances mixed in one system; a model error
in an FMI 3.0 FMU stops the run with a SimulationError naming instance, call and time and
keeps the results; extracted folders are removed; ``--fmi 3`` selects the FMI 3.0 FMUs.
"""
import logging
import sys
import types
from pathlib import Path

import numpy as np
import pytest

import build_fmus
from orchestrator import cli
from orchestrator.fmi import slaves as master_module  # the FMI layer: fmpy, FMU2Slave
from orchestrator.master.runner import Master, SimulationError, run
from orchestrator.results.recorder import Results
from orchestrator.system import Variable, convert_value, load_system, read_interface

LOOP = ("Trajectory", "Controller", "Quadrotor")      # the blocks of paper-ideal
STOP = 5.0                                           # s, at the scenario's 1 ms step


@pytest.fixture(scope="module")
def fmi3_dir(built_fmus) -> Path:
    """The folder of the ideal loop's FMUs built as FMI 3.0 (build/fmus3, conftest.project_fmus)."""
    return built_fmus(3, names=LOOP)["Controller"].parent


@pytest.fixture(scope="module")
def fmi2_dir(real_fmus) -> Path:
    return real_fmus["Controller"].parent


@pytest.fixture(scope="module")
def fmi2_runs(fmi2_dir) -> dict:
    """paper-ideal over 5 s with the FMI 2.0 FMUs, per algorithm (computed when first asked for)."""
    cache = {}

    def get(algorithm):
        if algorithm not in cache:
            cache[algorithm] = run(load_system("paper-ideal", stop_time=STOP, algorithm=algorithm,
                                               fmu_dirs=[fmi2_dir]))
        return cache[algorithm]
    return get


@pytest.fixture
def extracted(monkeypatch):
    """Every folder the master extracts an FMU into."""
    folders = []
    real_extract = master_module.fmpy.extract

    def extract(*args, **kwargs):
        folder = real_extract(*args, **kwargs)
        folders.append(Path(folder))
        return folder

    monkeypatch.setattr(master_module.fmpy, "extract", extract)
    return folders


def assert_identical(a: Results, b: Results) -> None:
    assert a.columns == b.columns and len(a.columns) == 49      # every Real output of the three blocks
    assert np.array_equal(a.time, b.time)
    difference = np.abs(a.data - b.data).max()
    assert np.array_equal(a.data, b.data), f"max abs difference {difference:g}"


# --------------------------------------------------------------------------- interface

def test_fmi3_interface_reads_as_fmi2(fmi3_dir, fmi2_dir):
    md3, variables3, deps3 = read_interface(fmi3_dir / "Controller.fmu")
    md2, variables2, deps2 = read_interface(fmi2_dir / "Controller.fmu")
    assert md3.fmiVersion == "3.0" and md2.fmiVersion == "2.0"
    assert variables3["time"].causality == "independent" and variables3["time"].value_reference == 0
    del variables3["time"]
    assert list(variables3) == list(variables2)
    for name, v2 in variables2.items():
        v3 = variables3[name]
        assert (v3.type, v3.causality, v3.variability, v3.unit, v3.start) == \
            (v2.type, v2.causality, v2.variability, v2.unit, v2.start), name
    assert deps3 == deps2
    assert read_interface(fmi3_dir / "Trajectory.fmu")[1]["kind"].type == "Integer"     # Int32


def test_other_fmi3_types_are_set_within_their_range_binary_and_clock_not_at_all():
    """Issue 12: Float32 and Int8 .. UInt64 are set like Real and Integer, range-checked."""
    assert convert_value(Variable("n", 1, "UInt16", "parameter", "fixed", None, 0, None), 3) == 3
    assert convert_value(Variable("n", 1, "UInt16", "parameter", "fixed", None, 0, None), "65535") == 65535
    with pytest.raises(ValueError, match=r"expects a UInt16 in \[0, 65535\], got 65536"):
        convert_value(Variable("n", 1, "UInt16", "parameter", "fixed", None, 0, None), 65536)
    with pytest.raises(ValueError, match=r"expects an Int8 in \[-128, 127\], got -129"):
        convert_value(Variable("n", 1, "Int8", "parameter", "fixed", None, 0, None), -129)
    assert convert_value(Variable("x", 1, "Float32", "parameter", "fixed", None, 0, None), "0.5") == 0.5
    with pytest.raises(ValueError, match="has type Binary"):
        convert_value(Variable("b", 1, "Binary", "parameter", "fixed", None, 0, None), 3)


# --------------------------------------------------------------------------- FMI 3 == FMI 2

@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_paper_ideal_with_fmi3_fmus_equals_fmi2_bit_for_bit(fmi3_dir, fmi2_runs, extracted, algorithm):
    results3 = run(load_system("paper-ideal", stop_time=STOP, algorithm=algorithm, fmu_dirs=[fmi3_dir]))
    results2 = fmi2_runs(algorithm)
    assert set(results3.metrics["fmi_versions"].values()) == {"3.0"}
    assert set(results2.metrics["fmi_versions"].values()) == {"2.0"}
    assert results3.metrics["status"] == "completed" and len(results3.time) == 501
    assert_identical(results3, results2)
    assert np.abs(results3["plant.x"]).max() > 0.05                 # it flew
    assert len(extracted) >= 3 and not any(folder.exists() for folder in extracted)   # (+ the FMI 2 run)


def test_fmi2_and_fmi3_instances_mixed_in_one_system(tmp_path, fmi3_dir, fmi2_dir, fmi2_runs, extracted):
    scenario = tmp_path / "mixed.toml"
    scenario.write_text(f'''base = "paper-ideal"
[[instance]]
name = "trajectory"
fmu = "{(fmi3_dir / 'Trajectory.fmu').as_posix()}"
[[instance]]
name = "controller"
fmu = "{(fmi3_dir / 'Controller.fmu').as_posix()}"
''')
    results = run(load_system(scenario, stop_time=STOP, fmu_dirs=[fmi2_dir], algorithm="gauss-seidel"))
    assert results.metrics["fmi_versions"] == {"trajectory": "3.0", "controller": "3.0", "plant": "2.0"}
    assert_identical(results, fmi2_runs("gauss-seidel"))
    assert not any(folder.exists() for folder in extracted)


# --------------------------------------------------------------------------- errors

def hover_below_ground(fmu_dir):
    """Hover 3 m below the start: the controller commands a downward acceleration beyond g
    (mu1 <= 0) at t = 0.05 s."""
    return load_system("paper-ideal", stop_time=1.0, fmu_dirs=[fmu_dir],
                       parameters={"trajectory.kind": 3, "trajectory.z_hover": -2.0})


def test_fmi3_model_error_stops_the_run_naming_instance_and_time(tmp_path, fmi3_dir, fmi2_dir, extracted):
    out = tmp_path / "out"
    with pytest.raises(SimulationError) as excinfo:
        run(hover_below_ground(fmi3_dir), out_dir=out)
    err = excinfo.value
    assert (err.instance, err.call, err.status) == ("controller", "fmi3DoStep", "fmi3Discard")
    assert err.time == pytest.approx(0.05)
    assert "mu1" in err.fmu_message and "t = 0.05 s" in str(err) and str(err).startswith("controller: ")
    assert err.condition == "mu1 <= 0"       # the FMI 3.0 log category carries it as FMI 2.0's does
    # the results up to the error are kept and written, and equal those of the FMI 2.0 run
    assert err.results.time[-1] == pytest.approx(0.05) and len(err.results.time) == 6
    written = Results.read(out)
    assert written.metrics["status"] == "failed" and written.metrics["failure"]["call"] == "fmi3DoStep"
    assert np.array_equal(written.data, err.results.data)
    with pytest.raises(SimulationError) as excinfo2:
        run(hover_below_ground(fmi2_dir))
    assert (excinfo2.value.instance, excinfo2.value.time) == ("controller", err.time)
    assert np.array_equal(excinfo2.value.results.data, err.results.data)
    assert len(extracted) == 6 and not any(folder.exists() for folder in extracted)


def test_fmi3_parameter_error_stops_the_run_at_the_first_step(fmi3_dir, extracted):
    """The FMU's own parameter check, for a host that does not validate (load_system refuses
    kind = 7 by the modelDescription's max; set here behind its back)."""
    system = load_system("paper-ideal", stop_time=1.0, fmu_dirs=[fmi3_dir])
    system.instances["trajectory"].parameters["kind"] = 7
    with pytest.raises(SimulationError) as excinfo:
        run(system)
    err = excinfo.value
    assert (err.instance, err.call, err.status, err.time) == ("trajectory", "fmi3DoStep", "fmi3Discard", 0.0)
    assert "kind = 7" in err.fmu_message
    assert len(err.results.time) == 1                                 # the start time was recorded
    assert not any(folder.exists() for folder in extracted)


def test_terminate_simulation_flag_ends_the_run_or_fails_with_an_error_status(fmi3_dir, extracted):
    """fmi3DoStep's terminateSimulation = true (pythonfmu3 never sets it: set here by hand) with fmi3OK
    is a request to end the run at lastSuccessfulTime (issue 12; tests/test_master_conformance.py
    runs it end to end); with fmi3Error it is a failure, and the instance is still terminated and
    freed."""
    from orchestrator.master.runner import Termination

    system = load_system("paper-ideal", stop_time=0.1, fmu_dirs=[fmi3_dir])
    with Master(system) as master:
        unit = master.units["plant"]
        unit.terminate_requested.value = True
        unit.last_successful_time.value = 0.042
        with pytest.raises(Termination) as ended:
            master.status_check.check_step(0, unit)
        assert (ended.value.instance, ended.value.time) == ("plant", 0.042) and unit.state == "initialized"
        with pytest.raises(SimulationError) as excinfo:
            master.status_check.check_step(3, unit)
        assert excinfo.value.status == "fmi3Error with terminateSimulation = true"
        assert excinfo.value.instance == "plant" and unit.state == "error"
    assert all(s.fmu is None for s in master.units.values())
    assert not any(folder.exists() for folder in extracted)


def test_fmi3_log_messages_reach_the_log_with_their_instance(tmp_path, fmi3_dir, caplog):
    """pythonfmu3 drops the start time of fmi3EnterInitializationMode and warns at the first
    step (fmus/fmu_support3.py); the warning arrives through the FMI 3 logMessage callback,
    routed by instanceEnvironment to its instance."""
    scenario = tmp_path / "late.toml"
    scenario.write_text('base = "paper-ideal"\n[experiment]\nstart_time = 1.0\nstop_time = 1.01\n')
    with caplog.at_level(logging.WARNING, logger="orchestrator.master.runner"):
        results = run(load_system(scenario, fmu_dirs=[fmi3_dir]))
    assert results.metrics["status"] == "completed" and results.metrics["fmu_warnings"] >= 3
    messages = [r.getMessage() for r in caplog.records]
    for name in ("trajectory", "controller", "plant"):
        assert any(m.startswith(f"{name} at t = 1 s") and "first step starts at t = 1 s" in m for m in messages), \
            (name, messages)


# --------------------------------------------------------------------------- command line

def test_cli_fmi3_runs_the_fmi3_build_folder(tmp_path, fmi3_dir, fmi2_dir, monkeypatch):
    calls = []
    fake = types.ModuleType("build_fmus")

    def ensure_built(out=None, names=None, fmi=2):
        calls.append(fmi)
        return {name: fmi3_dir / f"{name}.fmu" for name in LOOP}

    fake.ensure_built = ensure_built
    monkeypatch.setitem(sys.modules, "build_fmus", fake)
    args = ["run", "paper-ideal", "--stop-time", "0.2", "--no-plot", "--pythonfmu"]   # the pythonfmu build folders
    assert cli.main(["-q", *args, "--fmi", "3", "--out", str(tmp_path / "a")]) == 0
    assert calls == [3]
    assert set(Results.read(tmp_path / "a").metrics["fmi_versions"].values()) == {"3.0"}
    # --no-build: build/fmus3, or $QUADROTOR_FMU3_DIR in its place
    monkeypatch.setenv("QUADROTOR_FMU3_DIR", str(fmi3_dir))
    monkeypatch.setenv("QUADROTOR_FMU_DIR", str(fmi2_dir))
    assert cli.main(["-q", *args, "--fmi", "3", "--no-build", "--out", str(tmp_path / "b")]) == 0
    assert cli.main(["-q", *args, "--no-build", "--out", str(tmp_path / "c")]) == 0
    b, c = Results.read(tmp_path / "b"), Results.read(tmp_path / "c")
    assert set(b.metrics["fmi_versions"].values()) == {"3.0"} and set(c.metrics["fmi_versions"].values()) == {"2.0"}
    assert np.array_equal(b.data, c.data)
