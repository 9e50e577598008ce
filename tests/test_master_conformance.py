"""The master as a general FMI co-simulation master (issue 12), on small C FMUs that the tests
compile themselves (tests/c_test_fmus.py, sources in tests/c_fmus/), FMI 2.0 and 3.0:
FMU-requested termination, events inside a step, connections of every scalar type, capability
flags. Expected values come from closed forms computed here, never from a run.
"""
import json
import math
from pathlib import Path

import numpy as np
import pytest

import c_test_fmus
from c_test_fmus import ball
from orchestrator import cli
from orchestrator.master import SimulationError, run
from orchestrator.recorder import Results
from orchestrator.system import ConfigurationError, load_system

VERSIONS = (2, 3)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """``fmus(face, fmi, name=None, **flags)``: a C test FMU built once per arguments."""
    root = tmp_path_factory.mktemp("c_fmus")
    cache = {}

    def get(face, fmi, name=None, **flags):
        key = (face, fmi, name, tuple(sorted(flags.items())))
        if key not in cache:
            folder = root / f"{fmi}-{len(cache)}"
            cache[key] = c_test_fmus.build(face, fmi, folder, name=name, **flags)
        return cache[key]
    return get


def scenario(tmp_path: Path, instances: dict, connections=(), experiment: str = "", name="s") -> Path:
    """A scenario file: ``instances`` {name: (fmu path, {parameter: value})}."""
    lines = ["connections = [" + ", ".join(f'"{c}"' for c in connections) + "]", "[experiment]", experiment]
    for inst, (fmu, parameters) in instances.items():
        lines += ["[[instance]]", f'name = "{inst}"', f'fmu = "{fmu}"']
        if parameters:
            lines.append("[instance.parameters]")
            lines += [f"{k} = {json.dumps(v)}" for k, v in parameters.items()]
    path = tmp_path / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


# --------------------------------------------------------------------------- termination

@pytest.mark.parametrize("fmi", VERSIONS)
def test_fmu_requested_termination_ends_the_run_normally(tmp_path, fmus, fmi):
    """Terminator asks to end at 0.35 s, inside the step [0.3, 0.4]: the run ends there, with the
    row at 0.35 s (t = its time), status terminated, the instance and time in metrics.json."""
    path = scenario(tmp_path, {"ball": (fmus("Bouncer", fmi), {}),
                               "stop": (fmus("Terminator", fmi), {"terminate_at": 0.35})},
                    experiment="stop_time = 1.0\nstep = 0.1")
    out = tmp_path / "out"
    results = run(load_system(path), out_dir=out)
    assert results.metrics["status"] == "terminated"
    assert results.metrics["termination"] == {"instance": "stop", "time_s": pytest.approx(0.35)}
    assert np.allclose(results.time, [0.0, 0.1, 0.2, 0.3, 0.35])
    assert results["stop.t"][-1] == pytest.approx(0.35)
    assert np.allclose(results["stop.t"], results.time)
    # the other instance, stepped before the one that ended (declaration order: no connections),
    # stands at the end of the step, 0.4 s
    assert results["ball.h"][-1] == pytest.approx(ball(0.4)[0], abs=1e-12)
    written = Results.read(out)
    assert written.metrics["status"] == "terminated" and written.metrics["termination"]["instance"] == "stop"
    assert np.allclose(written.time, results.time)


@pytest.mark.parametrize("fmi", VERSIONS)
def test_termination_on_a_grid_point_and_under_every_algorithm(tmp_path, fmus, fmi):
    for algorithm in ("gauss-seidel", "jacobi", "predictor-corrector"):
        path = scenario(tmp_path, {"stop": (fmus("Terminator", fmi), {"terminate_at": 0.5})},
                        experiment=f'stop_time = 1.0\nstep = 0.1\nalgorithm = "{algorithm}"', name=algorithm)
        results = run(load_system(path))
        assert results.metrics["status"] == "terminated", algorithm
        assert np.allclose(results.time, np.arange(6) * 0.1), algorithm
        assert results["stop.t"][-1] == pytest.approx(0.5)


@pytest.mark.parametrize("fmi", VERSIONS)
def test_discard_without_the_terminated_flag_is_still_a_failure(tmp_path, fmus, fmi):
    path = scenario(tmp_path, {"stop": (fmus("Terminator", fmi), {"discard_at": 0.25})},
                    experiment="stop_time = 1.0\nstep = 0.1")
    with pytest.raises(SimulationError) as excinfo:
        run(load_system(path), out_dir=tmp_path / "out")
    err = excinfo.value
    assert (err.instance, err.status) == ("stop", f"fmi{fmi}Discard")
    assert err.time == pytest.approx(0.2) and "discard_at reached" in err.fmu_message
    assert err.results.metrics["status"] == "failed" and "termination" not in err.results.metrics


@pytest.mark.parametrize("fmi", VERSIONS)
def test_cli_run_exits_0_with_a_note_when_an_fmu_ends_the_simulation(tmp_path, fmus, fmi, capsys):
    path = scenario(tmp_path, {"stop": (fmus("Terminator", fmi), {"terminate_at": 0.35})},
                    experiment="stop_time = 1.0\nstep = 0.1")
    assert cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--no-plot"]) == 0
    printed = capsys.readouterr().out
    assert "stop asked to end the simulation at t = 0.35 s" in printed
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["status"] == "terminated" and metrics["termination"]["time_s"] == pytest.approx(0.35)


def test_model_error_of_the_project_fmus_still_fails_with_exit_1(tmp_path, real_fmus, capsys):
    """The project's FMUs report a model error with Discard and never set terminated (pythonfmu
    answers fmi2GetBooleanStatus with an error): the run fails as before, exit 1."""
    fmu_dir = real_fmus["Controller"].parent
    code = cli.main(["run", "paper-ideal", "--stop-time", "1", "--fmu-dir", str(fmu_dir), "--no-plot",
                     "--out", str(tmp_path / "out"), "--set", "trajectory.kind=3", "--set", "trajectory.z_hover=-2"])
    assert code == 1
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["status"] == "failed" and metrics["failure"]["instance"] == "controller"
    assert metrics["failure"]["time_s"] == pytest.approx(0.05) and "termination" not in metrics
    assert "mu1" in metrics["failure"]["fmu_message"]


# --------------------------------------------------------------------------- events inside a step

@pytest.mark.parametrize("fmi", VERSIONS)
def test_bouncing_ball_with_impacts_inside_steps_equals_the_closed_form(tmp_path, fmus, fmi):
    """h0 = 1 m, e = 0.7, 2 s at 0.1 s: several impacts fall inside steps (the first at
    0.4515 s); h, v and the Integer bounces equal the closed form at every grid point."""
    path = scenario(tmp_path, {"ball": (fmus("Bouncer", fmi), {"h0": 1.0, "e": 0.7})},
                    experiment="stop_time = 2.0\nstep = 0.1")
    results = run(load_system(path))
    expected = np.array([ball(t, 1.0, 0.7) for t in results.time])
    assert len(results.time) == 21
    assert np.allclose(results["ball.h"], expected[:, 0], rtol=0, atol=1e-12)
    assert np.allclose(results["ball.v"], expected[:, 1], rtol=0, atol=1e-12)
    assert np.array_equal(results["ball.bounces"], expected[:, 2])
    assert expected[-1, 2] >= 3          # the test crosses several events
