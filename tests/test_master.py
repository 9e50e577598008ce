"""Master algorithm (orchestrator/master/runner.py) and recorder, on toy FMUs with known answers."""
import json
import logging
import math
from pathlib import Path

import numpy as np
import pytest

from fixtures.fmus import build_fixture, write_scenario
from orchestrator.fmi import slaves as master_module  # the slave layer: fmpy, FMU2Slave
from orchestrator.results import recorder as recorder_module
from orchestrator.master.runner import SimulationError, plan_schedule, run
from orchestrator.results.recorder import Results
from orchestrator.system import Connection, Experiment, Instance, System, Variable, load_system


@pytest.fixture(scope="module")
def fx():
    return {name: build_fixture(name) for name in ("FxIntegrator", "FxGain", "FxGain2", "FxFaulty")}


@pytest.fixture
def extracted(monkeypatch):
    """Record every folder the master extracts an FMU into."""
    folders = []
    real_extract = master_module.fmpy.extract

    def extract(*args, **kwargs):
        folder = real_extract(*args, **kwargs)
        folders.append(Path(folder))
        return folder

    monkeypatch.setattr(master_module.fmpy, "extract", extract)
    return folders


def decay_system(tmp_path, fx, k=2.0, h=0.01, stop=1.0, algorithm="gauss-seidel", order=("gain", "integ")):
    """x' = -k x, x(0) = 1, as an integrator (no feedthrough) and a gain (direct feedthrough)."""
    entries = {"integ": ("integ", fx["FxIntegrator"], {"x0": 1.0}), "gain": ("gain", fx["FxGain"], {"k": -k})}
    path = write_scenario(tmp_path, [entries[n] for n in order], ["integ.x -> gain.u", "gain.y -> integ.u"],
                          experiment={"stop_time": stop, "step": h, "algorithm": algorithm})
    return load_system(path)


def oscillator_system(tmp_path, fx, h, algorithm, stop=2.0):
    """x1' = x2, x2' = -x1 (x1 = cos t, x2 = -sin t): two integrators, no feedthrough anywhere."""
    path = write_scenario(tmp_path, [("i1", fx["FxIntegrator"], {"x0": 1.0, "gain": 1.0}),
                                     ("i2", fx["FxIntegrator"], {"x0": 0.0, "gain": -1.0})],
                          ["i2.x -> i1.u", "i1.x -> i2.u"],
                          name=f"osc-{algorithm}-{h}", experiment={"stop_time": stop, "step": h, "algorithm": algorithm})
    return load_system(path)


# --------------------------------------------------------------------------- ordering

@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_feedthrough_output_reflects_input_at_same_time(tmp_path, fx, algorithm):
    # clock x = t (integrator with its input held at 1) -> g1 (x2) -> g2 (x2); declared backwards
    path = write_scenario(tmp_path, [("g2", fx["FxGain"], {"k": 2.0}), ("g1", fx["FxGain"], {"k": 2.0}),
                                     ("clock", fx["FxIntegrator"], {}, {"u": 1.0})],
                          ["clock.x -> g1.u", "g1.y -> g2.u"],
                          experiment={"stop_time": 0.5, "step": 0.01, "algorithm": algorithm})
    results = run(load_system(path))
    t = results.time
    assert np.allclose(results["clock.x"], t, atol=1e-12)
    assert np.allclose(results["g1.y"], 2 * t, atol=1e-12)
    assert np.allclose(results["g2.y"], 4 * t, atol=1e-12)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_instance_cycle_without_algebraic_loop_takes_two_passes(tmp_path, fx, algorithm):
    path = write_scenario(tmp_path, [("g2", fx["FxGain2"], {"k": 2.0}), ("g", fx["FxGain"], {"k": 2.0}),
                                     ("clock", fx["FxIntegrator"], {}, {"u": 1.0})],
                          ["clock.x -> g2.u1", "g2.y1 -> g.u", "g.y -> g2.u2"],
                          experiment={"stop_time": 0.2, "step": 0.01, "algorithm": algorithm})
    system = load_system(path)
    assert plan_schedule(system).propagation_passes == 2
    results = run(system)
    assert np.allclose(results["g2.y2"], 8 * results.time, atol=1e-12)


def _fake(name, inputs, outputs, feedthrough):
    variables = {v: Variable(v, n, "Real", "input" if v in inputs else "output", "continuous", None, 0.0, None)
                 for n, v in enumerate(inputs + outputs)}
    deps = {o: tuple(inputs) if feedthrough else () for o in outputs}
    return Instance(name, None, {}, {}, None, variables, deps)


def _fake_system(blocks, connections, algorithm="gauss-seidel"):
    instances = {b[0]: _fake(*b) for b in blocks}
    conns = [Connection(*a.split(".") + b.split(".")) for a, b in (c.split(" -> ") for c in connections)]
    return System("fake", "", None, instances, conns, Experiment(stop_time=1.0, algorithm=algorithm))


STATE = ["x", "v"]
FORCE = ["f"]


def test_schedule_of_the_ideal_loop():
    system = _fake_system([("plant", FORCE, STATE, False), ("controller", STATE + ["x_d"], FORCE, True),
                           ("trajectory", [], ["x_d"], False)],
                          ["trajectory.x_d -> controller.x_d", "plant.x -> controller.x", "plant.v -> controller.v",
                           "controller.f -> plant.f"])
    gs = plan_schedule(system)
    assert gs.step_order == ["trajectory", "plant", "controller"]
    assert gs.propagation_order == ["controller"] and gs.propagation_passes == 1
    assert gs.propagate_each_step is False      # the sweep leaves every output consistent
    jacobi = plan_schedule(system, "jacobi")
    assert jacobi.propagate_each_step is True and set(jacobi.read_after_step) == {"plant", "trajectory"}


def test_schedule_of_the_full_chain():
    f_in = ["f_in"]
    blocks = [("plant", FORCE, STATE, False), ("sensor", ["x_in", "v_in"], STATE, True),
              ("controller", STATE + ["x_d"], FORCE, True), ("saturation", f_in, FORCE, True),
              ("lag", f_in, FORCE, False), ("wind", f_in, FORCE, True), ("trajectory", [], ["x_d"], False)]
    connections = ["plant.x -> sensor.x_in", "plant.v -> sensor.v_in", "sensor.x -> controller.x",
                   "sensor.v -> controller.v", "controller.f -> saturation.f_in", "saturation.f -> lag.f_in",
                   "lag.f -> wind.f_in", "wind.f -> plant.f", "trajectory.x_d -> controller.x_d"]
    gs = plan_schedule(_fake_system(blocks, connections))
    assert gs.step_order == ["trajectory", "plant", "lag", "sensor", "controller", "saturation", "wind"]
    assert gs.propagation_order == ["sensor", "controller", "saturation", "wind"]
    assert gs.propagate_each_step is False


# --------------------------------------------------------------------------- accuracy

@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_decay_is_explicit_euler_and_first_order(tmp_path, fx, algorithm):
    k, stop = 2.0, 1.0
    errors = []
    for h in (0.02, 0.01, 0.005):
        results = run(decay_system(tmp_path, fx, k=k, h=h, stop=stop, algorithm=algorithm))
        n = np.arange(len(results.time))
        # the plant integrates the held gain output: x_n = (1 - k h)^n exactly
        assert np.allclose(results["integ.x"], (1 - k * h) ** n, rtol=1e-12, atol=1e-15)
        assert np.allclose(results["gain.y"], -k * results["integ.x"], rtol=1e-12)
        assert results.time[-1] == pytest.approx(stop, abs=1e-12)
        errors.append(abs(results["integ.x"][-1] - math.exp(-k * stop)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 1.0) < 0.05), orders


def test_gauss_seidel_and_jacobi_differ_as_predicted_on_the_oscillator(tmp_path, fx):
    h, stop = 0.05, 2.0
    n = round(stop / h)
    jacobi = run(oscillator_system(tmp_path, fx, h, "jacobi", stop))
    gs = run(oscillator_system(tmp_path, fx, h, "gauss-seidel", stop))
    # Jacobi is explicit Euler; Gauss-Seidel (i1 first, i2 then sees i1 at t+h) is symplectic Euler
    m_jacobi = np.array([[1.0, h], [-h, 1.0]])
    m_gs = np.array([[1.0, h], [-h, 1.0 - h * h]])
    for results, m in ((jacobi, m_jacobi), (gs, m_gs)):
        expected = np.linalg.matrix_power(m, n) @ [1.0, 0.0]
        assert results["i1.x"][-1] == pytest.approx(expected[0], rel=1e-12, abs=1e-14)
        assert results["i2.x"][-1] == pytest.approx(expected[1], rel=1e-12, abs=1e-14)
    # explicit Euler gains energy by exactly (1 + h^2) per step; symplectic Euler keeps it bounded
    r2 = jacobi["i1.x"] ** 2 + jacobi["i2.x"] ** 2
    assert r2[-1] == pytest.approx((1 + h * h) ** n, rel=1e-12)
    r2_gs = gs["i1.x"] ** 2 + gs["i2.x"] ** 2
    assert np.max(np.abs(r2_gs - 1.0)) < 2 * h


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_oscillator_converges_first_order(tmp_path, fx, algorithm):
    stop = 1.0
    errors = []
    for h in (0.02, 0.01, 0.005):
        results = run(oscillator_system(tmp_path, fx, h, algorithm, stop))
        errors.append(math.hypot(results["i1.x"][-1] - math.cos(stop), results["i2.x"][-1] + math.sin(stop)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 1.0) < 0.1), orders


# --------------------------------------------------------------------------- recording

def test_output_interval_and_final_point(tmp_path, fx):
    system = load_system(decay_system(tmp_path, fx, h=0.01, stop=0.25).file, output_interval=0.1)
    results = run(system)
    assert np.allclose(results.time, [0.0, 0.1, 0.2, 0.25])
    assert results.metrics["master_steps"] == 25 and results.metrics["status"] == "completed"
    assert results["integ.x"][-1] == pytest.approx(0.98 ** 25, rel=1e-12)


def test_results_written_and_read_back(tmp_path, fx):
    out = tmp_path / "out"
    progress = []
    results = run(decay_system(tmp_path, fx), out_dir=out, progress=progress.append)
    assert progress[-1] == pytest.approx(1.0)
    header = (out / "results.csv").read_text().splitlines()[0]
    assert header == "time,gain.y,integ.x"     # declaration order of the instances
    back = Results.read(out)
    assert back.columns == results.columns
    assert np.array_equal(back.data, results.data) and np.array_equal(back.time, results.time)
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("wall_time_s", "master_steps", "sim_seconds_per_wall_second", "status", "error"):
        assert key in metrics
    assert metrics["master_steps"] == 100 and metrics["status"] == "completed" and metrics["error"] is None


def test_metrics_hooks_add_domain_metrics_and_failures_are_noted(tmp_path, fx, monkeypatch):
    def final_x(results, system):
        return {"final_x": float(results["integ.x"][-1]), "status": "overridden?"}

    def broken(results, system):
        raise ValueError("no such column")

    monkeypatch.setattr(recorder_module, "metrics_hooks", [final_x, broken])
    out = tmp_path / "out"
    results = run(decay_system(tmp_path, fx), out_dir=out)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["final_x"] == pytest.approx(results["integ.x"][-1])
    assert metrics["status"] == "completed"           # a hook never overrides the master's metrics
    assert any("no such column" in e for e in metrics["metrics_errors"])


# --------------------------------------------------------------------------- errors and clean-up

def faulty_system(tmp_path, fx, **parameters):
    path = write_scenario(tmp_path, [("faulty", fx["FxFaulty"], parameters)],
                          experiment={"stop_time": 1.0, "step": 0.01, "output_interval": 0.05})
    return load_system(path)


@pytest.mark.parametrize("mode, status, text", [(1, "fmi2Discard", "clock stopped at t=0.5"),
                                                (2, "fmi2Fatal", "clock exploded at t=0.5")])
def test_error_mid_run_keeps_results_and_names_instance_call_time(tmp_path, fx, extracted, mode, status, text):
    out = tmp_path / "out"
    with pytest.raises(SimulationError) as excinfo:
        run(faulty_system(tmp_path, fx, fail_time=0.5, fail_mode=mode), out_dir=out)
    err = excinfo.value
    assert (err.instance, err.call, err.status) == ("faulty", "fmi2DoStep", status)
    assert err.time == pytest.approx(0.5)
    assert text in err.fmu_message and text in str(err) and "faulty" in str(err) and "t = 0.5 s" in str(err)
    # everything up to the error time was recorded, and written
    assert err.results.time[-1] == pytest.approx(0.5)
    assert np.allclose(err.results["faulty.y"], err.results.time)
    written = Results.read(out)
    assert len(written) == 11 and written.metrics["status"] == "failed"
    assert "faulty" in written.metrics["error"] and written.metrics["master_steps"] == 50
    assert extracted and not any(folder.exists() for folder in extracted)


def test_fmu_warning_is_logged_with_instance_and_time(tmp_path, fx, caplog):
    with caplog.at_level(logging.WARNING, logger="orchestrator.master.runner"):
        results = run(faulty_system(tmp_path, fx, warn_time=0.3))
    assert results.metrics["status"] == "completed" and results.metrics["fmu_warnings"] == 1
    record = next(r for r in caplog.records if "clock drift" in r.getMessage())
    assert "faulty" in record.getMessage() and "t = 0.3 s" in record.getMessage()


def test_extracted_folders_removed_after_a_normal_run(tmp_path, fx, extracted):
    run(decay_system(tmp_path, fx))
    assert len(extracted) == 2 and not any(folder.exists() for folder in extracted)


def test_cleanup_when_instantiation_fails(tmp_path, fx, extracted, monkeypatch):
    real_instantiate = master_module.FMU2Slave.instantiate

    def instantiate(self, *args, **kwargs):
        if self.instanceName == "integ":
            raise Exception("Failed to instantiate model")
        return real_instantiate(self, *args, **kwargs)

    monkeypatch.setattr(master_module.FMU2Slave, "instantiate", instantiate)
    with pytest.raises(SimulationError) as excinfo:
        run(decay_system(tmp_path, fx))
    assert excinfo.value.instance == "integ" and excinfo.value.call == "fmi2Instantiate"
    assert len(extracted) == 2 and not any(folder.exists() for folder in extracted)


def test_cleanup_on_python_exception_mid_run(tmp_path, fx, extracted):
    def progress(t):
        if t > 0.2:
            raise KeyboardInterrupt

    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run(decay_system(tmp_path, fx, h=0.001), out_dir=out, progress=progress)
    assert not any(folder.exists() for folder in extracted)
    assert Results.read(out).metrics["status"] == "interrupted"
