"""Command line as a person reads it (issue 22): parameter-domain messages that say the fix,
the Dask executor without Dask, the grouped --help, the summary line, -v."""
from __future__ import annotations

import importlib.util

import pytest

from fixtures.fmus import build_fixture, write_scenario
from orchestrator import cli


@pytest.fixture(scope="module")
def fx_decay(tmp_path_factory):
    integ, gain = build_fixture("FxIntegrator"), build_fixture("FxGain")
    return write_scenario(tmp_path_factory.mktemp("decay"), [("integ", integ, {"x0": 1.0}), ("gain", gain, {"k": -2.0})],
                          ["integ.x -> gain.u", "gain.y -> integ.u"], name="decay",
                          experiment={"stop_time": 0.2, "step": 0.01})


def main(*argv):
    return cli.main([str(a) for a in argv])


def test_an_initial_tilt_in_degrees_is_refused_before_the_run(real_fmus, tmp_path, capsys):
    fmu_dir = next(iter(real_fmus.values())).parent
    out = tmp_path / "out"
    code = main("run", "paper-ideal", "--no-build", "--fmu-dir", fmu_dir, "--stop-time", "0.01",
                "--set", "plant.phi0=30", "--out", out)
    err = capsys.readouterr().err
    assert code == 2
    assert "phi0 = 30.0 rad is out of range" in err and "30 degrees is 0.523599 rad" in err
    assert not (out / "metrics.json").exists()             # refused before any FMU ran
    # just inside the singular tilt is allowed, at it is not (theta0 = pi/2)
    assert main("run", "paper-ideal", "--no-build", "--fmu-dir", fmu_dir, "--stop-time", "0.01", "--no-plot",
                "--set", "plant.theta0=1.5707963267948966", "--out", out, "-q") == 2
    assert "theta0 = 1.5707963267948966 rad is out of range" in capsys.readouterr().err


def test_the_dask_executor_without_dask_says_what_to_install(monkeypatch, tmp_path, capsys):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "distributed" else real(name, *a))
    out = tmp_path / "sweep"
    assert main("sweep", "paper-ideal-sweep", "--no-build", "--executor", "dask", "--out", out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs distributed" in err[0] and 'pip install -e ".[dask]"' in err[0]
    assert not out.exists()                                  # refused before the folder was made


def test_a_run_into_a_folder_of_an_earlier_run_leaves_no_stale_file(real_fmus, tmp_path, capsys):
    fmu_dir = next(iter(real_fmus.values())).parent
    out = tmp_path / "run"
    common = ["--no-build", "--fmu-dir", fmu_dir, "--out", out]
    # an earlier, practical run: figures 9 and 11 and a results.parquet the ideal run below does not write
    assert main("run", "practical-rf", *common, "--stop-time", "0.2", "--results-format", "parquet", "-q") == 0
    (out / "notes.txt").write_text("mine")
    earlier = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert {"figures/fig9_path_speed.png", "figures/fig11_rotor_forces.png", "results.parquet"} <= earlier
    assert main("run", "paper-ideal", *common, "--stop-time", "0.1") == 0
    captured = capsys.readouterr()
    assert f"{out}/ held an earlier run" in captured.err
    now = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert now == {"results.csv", "metrics.json", "notes.txt", "figures/fig3_path.png", "figures/fig4_errors.png",
                   "figures/fig5_fast_states.png", "figures/fig6_time_scales.png",
                   "figures/fig7_thrust_torques.png"}


def test_a_sweep_into_a_folder_of_a_larger_sweep_keeps_only_its_points(fx_decay, tmp_path):
    scenario, out = fx_decay, tmp_path / "sweep"
    assert main("sweep", scenario, "--no-build", "--grid", "gain.k=-1,-2,-3", "--workers", "1", "--out", out,
                "--no-plot", "-q") == 0
    three = sorted(p.name for p in out.iterdir() if p.is_dir())
    assert len(three) == 3
    assert main("sweep", scenario, "--no-build", "--grid", "gain.k=-1", "--workers", "1", "--out", out,
                "--no-plot", "-q") == 0
    assert len([p for p in out.iterdir() if p.is_dir()]) == 1


def test_the_summary_line_names_its_figures_with_units_and_v_adds_the_details(real_fmus, tmp_path, capsys):
    fmu_dir = next(iter(real_fmus.values())).parent
    argv = ["run", "paper-ideal", "--no-build", "--fmu-dir", fmu_dir, "--stop-time", "0.1", "--no-plot",
            "--out", tmp_path / "r"]
    assert main(*argv) == 0
    plain = capsys.readouterr().out
    assert "RMS position error " in plain and " m, final position error " in plain and "rms_position" not in plain
    assert main(*argv, "-v") == 0
    verbose = capsys.readouterr().out
    assert "master: predictor-corrector, step 0.001 s, 100 steps" in verbose
    assert "files: metrics.json, results.csv" in verbose


def test_help_groups_the_options_and_shows_defaults(capsys):
    with pytest.raises(SystemExit):
        main("run", "--help")
    text = capsys.readouterr().out
    titles = [line[:-1] for line in text.splitlines() if line.endswith(":") and not line.startswith(" ")]
    assert titles == ["positional arguments", "options", "experiment", "algorithm", "output", "pacing", "debugging"]
    with pytest.raises(SystemExit):
        main("reference", "--help")
    text = capsys.readouterr().out
    for option in ("--predictor", "--corrector-iterations", "--tolerance", "--algorithm", "--realtime", "--native"):
        assert option not in text
    with pytest.raises(SystemExit):
        main("robustness", "--help")
    text = " ".join(capsys.readouterr().out.split())
    assert "noise seeds (sensor.seed) per cell (required)" in text
    assert "first seed; the seeds are S, S+1, ..., S+N-1 (default: 1)" in text


def test_a_refused_command_leaves_no_empty_output_folder(fx_decay, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main("sweep", fx_decay, "--no-build", "--grid", "gain.nope=1,2") == 2       # default runs/decay/
    assert "gain.nope" in capsys.readouterr().err
    assert main("sweep", fx_decay, "--no-build") == 2
    assert "nothing to sweep" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_the_api_example_does_not_write_into_the_quick_start_folder():
    import orchestrator

    example = next(line for line in orchestrator.__doc__.splitlines() if "out_dir=" in line)
    assert 'out_dir="runs/paper-ideal"' not in example
