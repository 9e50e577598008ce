"""The master algorithms (orchestrator.master.algorithms): the lean per-step path, multi-rate stepping,
the predictor-corrector's order and error estimate, and step-size control.

Oracles: the monolithic reference (``orchestrator.analysis.reference``: the coupled equations integrated
with scipy's solve_ivp at rtol 1e-10, no co-simulation) for the co-simulation error, the same
run with every output read after every step for the lean path, and the same run with the
sensor stepped every master step for multi-rate.
"""
import json
import logging
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestrator.cli import main
from orchestrator.master.runner import Master, run
from orchestrator.analysis.reference import run_reference
from orchestrator.system import ConfigurationError, load_system


@pytest.fixture(autouse=True, scope="module")
def built_fmus():
    """The scenarios here name the FMUs of the build folder: build them if they are not current.
    The CLI runs below say ``--pythonfmu`` (with ``--no-build``: the native FMUs, the CLI's
    default, may not be built yet when this module runs first on its worker)."""
    import build_fmus
    build_fmus.ensure_built()


def _positions(results):
    return np.column_stack([results["plant.x"], results["plant.y"], results["plant.z"]])


def _max_position_error(results, reference):
    n = min(len(results.time), len(reference.time))
    assert np.allclose(results.time[:n], reference.time[:n], rtol=0, atol=1e-9)
    return float(np.max(np.linalg.norm(_positions(results)[:n] - _positions(reference)[:n], axis=1)))


def _run(scenario, **settings):
    """Run a scenario; the predictor-corrector with one corrector sweep unless told otherwise
    (paper-ideal itself ships with corrector_iterations = 0)."""
    if settings.get("algorithm") == "predictor-corrector":
        settings.setdefault("corrector_iterations", 1)
    system = load_system(scenario, **settings)
    with Master(system) as master:
        return master.run()


# --------------------------------------------------------------------------- the lean path

@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi", "predictor-corrector"])
def test_reading_only_connected_outputs_changes_no_value(algorithm):
    """Outputs that feed no input are read at recording instants only: the results are those of
    reading every output after every step, bit for bit."""
    system = load_system("practical-nonoise-rf", stop_time=0.5, algorithm=algorithm)
    with Master(system) as master:
        lean = master.run()
    with Master(system, read_all_outputs=True) as master:
        eager = master.run()
    assert lean.columns == eager.columns
    assert np.array_equal(lean.time, eager.time)
    assert np.array_equal(lean.data, eager.data)


def test_lean_path_reads_diagnostics_only_at_recording_instants(monkeypatch):
    """The controller's 15 diagnostics are not connected: after a step only f1..f4 are read."""
    system = load_system("paper-ideal", stop_time=0.02)
    with Master(system) as master:
        controller = master.units["controller"]
        assert controller.n_connected == 4 and controller.n_recorded == 15
        assert controller.output_names[:4] == ["f1", "f2", "f3", "f4"]
        assert master.units["plant"].n_connected == 12


# --------------------------------------------------------------------------- multi-rate

def _sensor_every_step(tmp_path, base):
    path = tmp_path / "every-step.toml"
    path.write_text(f'base = "{base}"\n\n[[instance]]\nname = "sensor"\nstep_multiplier = 1\n')
    return path


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_sensor_stepped_at_its_sample_instants_gives_identical_results(tmp_path, algorithm):
    """practical-rf steps the 100 Hz sensor every 10 ms (communication_step = 0.01): the same
    results, bit for bit, as stepping it every master step (noise on, 1.5 s = 150 samples)."""
    multirate = load_system("practical-rf", stop_time=1.5, algorithm=algorithm)
    assert multirate.instances["sensor"].multiplier == 10
    every = load_system(_sensor_every_step(tmp_path, "practical-rf"), stop_time=1.5, algorithm=algorithm)
    assert every.instances["sensor"].multiplier == 1
    a, b = run(multirate), run(every)
    assert a.metrics["step_multipliers"] == {"sensor": 10} and "step_multipliers" not in b.metrics
    assert np.array_equal(a.time, b.time) and np.array_equal(a.data, b.data)


def test_communication_step_that_misses_sample_instants_is_refused():
    with pytest.raises(ConfigurationError) as excinfo:
        load_system("practical-rf", parameters={"sensor.sample_rate": 200.0})
    message = str(excinfo.value)
    assert "sensor" in message and "sample_rate = 200 Hz" in message and "0.01 s" in message


@pytest.mark.parametrize("text, problem", [
    ("step_multiplier = 2.5", "step_multiplier must be a whole number"),
    ("step_multiplier = 0", "step_multiplier must be a positive number"),
    ("communication_step = 0.0025", "whole multiple of the master step"),
    ("step_multiplier = 2\ncommunication_step = 0.002", "not both"),
])
def test_bad_step_multipliers_are_refused(tmp_path, text, problem):
    path = tmp_path / "bad.toml"
    path.write_text(f'base = "paper-ideal"\n[experiment]\nstep = 0.002\n[[instance]]\nname = "plant"\n{text}\n')
    with pytest.raises(ConfigurationError) as excinfo:
        load_system(path)
    assert problem in str(excinfo.value) and "plant" in str(excinfo.value)


# --------------------------------------------------------------------------- predictor-corrector

@pytest.fixture(scope="module")
def ideal_reference():
    return run_reference(load_system("paper-ideal", stop_time=5.0))


def test_predictor_corrector_is_second_order_and_far_closer_than_gauss_seidel(ideal_reference):
    """paper-ideal over 5 s against the monolithic reference: Gauss-Seidel is first order (error
    halves with the step), the predictor-corrector second order (quarters), and at 1 ms at
    least 20x closer. Both predictors are second order once corrected."""
    errors = {}
    for algorithm, h, predictor in [("gauss-seidel", 1e-3, None), ("gauss-seidel", 5e-4, None),
                                    ("predictor-corrector", 1e-3, None), ("predictor-corrector", 2e-3, None),
                                    ("predictor-corrector", 1e-3, "gauss-seidel"),
                                    ("predictor-corrector", 2e-3, "gauss-seidel")]:
        results = _run("paper-ideal", stop_time=5.0, step=h, algorithm=algorithm, predictor=predictor)
        errors[(algorithm, h, predictor)] = _max_position_error(results, ideal_reference)
    gs1, gs05 = errors[("gauss-seidel", 1e-3, None)], errors[("gauss-seidel", 5e-4, None)]
    assert 1.7 < gs1 / gs05 < 2.3
    for predictor in (None, "gauss-seidel"):
        pc1, pc2 = errors[("predictor-corrector", 1e-3, predictor)], errors[("predictor-corrector", 2e-3, predictor)]
        assert 3.0 < pc2 / pc1 < 5.0, (predictor, pc1, pc2)
        assert gs1 > 20 * pc1, (predictor, gs1, pc1)


def test_extrapolated_predictor_alone_is_second_order(ideal_reference):
    """corrector_iterations = 0: one sweep per step, no FMU state, still second order."""
    e1 = _max_position_error(_run("paper-ideal", stop_time=5.0, algorithm="predictor-corrector",
                                  corrector_iterations=0), ideal_reference)
    e2 = _max_position_error(_run("paper-ideal", stop_time=5.0, step=2e-3, algorithm="predictor-corrector",
                                  corrector_iterations=0), ideal_reference)
    assert 3.0 < e2 / e1 < 5.0
    gs = _max_position_error(_run("paper-ideal", stop_time=5.0, algorithm="gauss-seidel"), ideal_reference)
    assert gs > 20 * e1


@pytest.mark.slow
@pytest.mark.parametrize("parameters, stop_time", [
    ({"trajectory.kind": 2, "plant.x0": 1.7, "controller.eps1": 0.7, "controller.eps2": 1.5}, 4.0),
    ({"controller.eps1": 0.25, "controller.eps2": 2.0}, 4.0),
    ({"plant.m": 0.6, "controller.m": 0.6, "controller.eps1": 0.5, "controller.eps2": 1.0}, 4.0),
])
def test_predictor_corrector_gain_holds_on_other_variants(parameters, stop_time):
    """Other trajectories, eps and masses: still at least 20x closer than Gauss-Seidel at 1 ms."""
    reference = run_reference(load_system("paper-ideal", stop_time=stop_time, parameters=parameters))
    gs = _max_position_error(_run("paper-ideal", stop_time=stop_time, parameters=parameters,
                                  algorithm="gauss-seidel"), reference)
    pc = _max_position_error(_run("paper-ideal", stop_time=stop_time, parameters=parameters,
                                  algorithm="predictor-corrector"), reference)
    assert gs > 20 * pc, (gs, pc)


def test_error_estimate_is_reported_per_instance_and_tracks_the_step():
    """metrics.json: max and RMS of |y_c - y_p| / (1 + |y_c|) per instance; the estimate is the
    predictor's local error, O(h^3) for the extrapolated predictor: 8x per doubling, give or take."""
    m1 = _run("paper-ideal", stop_time=2.0, algorithm="predictor-corrector").metrics["predictor_corrector"]
    m2 = _run("paper-ideal", stop_time=2.0, step=2e-3, algorithm="predictor-corrector").metrics["predictor_corrector"]
    assert m1["corrected"] == ["plant", "controller"] and m1["not_corrected"] == []
    est1, est2 = m1["error_estimate"], m2["error_estimate"]
    assert set(est1) == {"trajectory", "controller", "plant"}
    assert est1["trajectory"] == {"max": 0.0, "rms": 0.0}         # no inputs: nothing to correct
    for name in ("controller", "plant"):
        assert 0 < est1[name]["rms"] <= est1[name]["max"]
        assert 4.0 < est2[name]["rms"] / est1[name]["rms"] < 16.0


def test_fmu_without_state_access_is_stepped_once_and_named(tmp_path, caplog):
    """An FMU whose modelDescription says canGetAndSetFMUstate="false" is not corrected; the
    run says which, in the log and in metrics.json."""
    source = next(d for d in load_system("paper-ideal", stop_time=0.01).instances.values()
                  if d.name == "plant").fmu
    copy = tmp_path / "Quadrotor.fmu"
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(copy, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'canGetAndSetFMUstate="true"', b'canGetAndSetFMUstate="false"')
            zout.writestr(item, data)
    scenario = tmp_path / "nostate.toml"
    scenario.write_text(f'base = "paper-ideal"\n[[instance]]\nname = "plant"\nfmu = "{copy}"\n')
    with caplog.at_level(logging.WARNING):
        results = _run(scenario, stop_time=0.2, algorithm="predictor-corrector")
    pc = results.metrics["predictor_corrector"]
    assert pc["not_corrected"] == ["plant"] and pc["corrected"] == ["controller"]
    assert any("plant is stepped once, not corrected" in r.message and "canGetAndSetFMUstate" in r.message
               for r in caplog.records)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["practical-nonoise-rf", "practical-rf"])
def test_practical_chain_runs_with_every_algorithm_and_converges_to_one_solution(scenario):
    """Saturation, lag, wind and sensor with every algorithm: at 1 ms each is within 2 cm of a
    fine Gauss-Seidel run (0.1 ms), and halving the step brings it closer."""
    fine = _run(scenario, stop_time=1.0, step=1e-4, output_interval=0.01)
    for algorithm in ("gauss-seidel", "jacobi", "predictor-corrector"):
        d = [_max_position_error(_run(scenario, stop_time=1.0, step=h, algorithm=algorithm, output_interval=0.01),
                                 fine) for h in (2e-3, 1e-3)]
        assert d[1] < d[0] and d[1] < 0.02, (algorithm, d)


# --------------------------------------------------------------------------- step-size control

def test_step_size_control_lands_on_recording_instants_and_keeps_the_estimate(tmp_path):
    """With --tolerance the step adapts; every recording instant is hit exactly, every accepted
    step's estimate is within the tolerance (or the step is the smallest allowed), steps.csv
    lists them, and a tighter tolerance takes more steps and comes closer to the reference."""
    out = tmp_path / "adaptive"
    assert main(["-q", "run", "paper-ideal", "--stop-time", "2", "--algorithm", "predictor-corrector",
                 "--corrector-iterations", "1", "--tolerance", "1e-6", "--no-plot", "--no-build", "--pythonfmu",
                 "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    control = metrics["step_size_control"]
    steps = np.loadtxt(out / "steps.csv", delimiter=",", skiprows=1)
    assert control["accepted_steps"] == len(steps) == metrics["master_steps"]
    assert control["min_step_s"] < control["max_step_s"] <= 0.01 + 1e-15
    assert np.all(steps[:, 2] <= 1e-6) or np.all(steps[steps[:, 2] > 1e-6, 1] <= 1e-6 * 1.0001)
    ends = steps[:, 0] + steps[:, 1]
    assert np.allclose(steps[1:, 0], ends[:-1], rtol=0, atol=1e-12)        # contiguous
    assert abs(ends[-1] - 2.0) < 1e-12
    from orchestrator.results.recorder import Results
    results = Results.read(out)
    assert np.allclose(results.time, np.arange(201) * 0.01, rtol=0, atol=1e-12)
    for t in results.time:                                                  # each instant is a step end
        assert np.min(np.abs(np.concatenate([[0.0], ends]) - t)) < 1e-12
    reference = run_reference(load_system("paper-ideal", stop_time=2.0))
    tight = _run("paper-ideal", stop_time=2.0, algorithm="predictor-corrector", tolerance=1e-8)
    assert tight.metrics["step_size_control"]["accepted_steps"] > 2 * control["accepted_steps"]
    assert _max_position_error(tight, reference) < 0.5 * _max_position_error(results, reference)


def test_step_size_control_rejects_and_repeats_a_step_that_is_too_large():
    """A first step of 50 ms at a tight tolerance cannot be kept: it is rejected and repeated
    from the saved states, and the run still completes on the recording grid."""
    results = _run("paper-ideal", stop_time=0.2, step=0.05, output_interval=0.05, max_step=0.05,
                   algorithm="predictor-corrector", tolerance=1e-7)
    control = results.metrics["step_size_control"]
    assert control["rejected_steps"] >= 1
    assert np.allclose(results.time, [0.0, 0.05, 0.1, 0.15, 0.2], atol=1e-12)


def test_step_size_control_lands_on_sample_instants():
    """The sensor's grid (communication_step = 10 ms) is a set of instants every step must end on."""
    system = load_system("practical-nonoise-rf", stop_time=0.1, algorithm="predictor-corrector",
                         tolerance=1e-3, output_interval=0.05, max_step=0.05)
    with Master(system) as master:
        master.run()
        ends = np.array([t + h for t, h, _ in master.step_log])
    for j in range(1, 11):
        assert np.min(np.abs(ends - 0.01 * j)) < 1e-12


@pytest.mark.parametrize("args, problem", [
    (["--algorithm", "gauss-seidel", "--tolerance", "1e-4"], "needs algorithm = \"predictor-corrector\""),
    (["--algorithm", "predictor-corrector", "--tolerance", "1e-4", "--corrector-iterations", "0"],
     "corrector_iterations >= 1"),
    (["--algorithm", "predictor-corrector", "--tolerance", "-1"], "tolerance must be a positive"),
    (["--algorithm", "predictor-corrector", "--min-step", "0.01", "--max-step", "0.001", "--tolerance", "1",
      "--corrector-iterations", "1"], "larger than max_step"),
])
def test_bad_step_size_control_settings_are_configuration_errors(capsys, args, problem):
    assert main(["run", "paper-ideal", "--no-build", "--pythonfmu", "--no-plot", *args]) == 2
    assert problem in capsys.readouterr().err
