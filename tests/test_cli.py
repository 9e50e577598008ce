"""Command line (orchestrator/cli/): help, runs, sweeps, and clear one-line errors."""
import json
import subprocess
import sys
import types
from pathlib import Path

import pytest

from fixtures.fmus import build_fixture, write_scenario
from orchestrator import cli
from orchestrator.results.recorder import Results

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fx():
    return {name: build_fixture(name) for name in ("FxIntegrator", "FxGain", "FxFaulty")}


@pytest.fixture
def decay(tmp_path, fx):
    return write_scenario(tmp_path, [("integ", fx["FxIntegrator"], {"x0": 1.0}), ("gain", fx["FxGain"], {"k": -2.0})],
                          ["integ.x -> gain.u", "gain.y -> integ.u"], name="decay",
                          experiment={"stop_time": 0.5, "step": 0.01})


def main(*argv):
    return cli.main([str(a) for a in argv])


@pytest.mark.parametrize("command", [[], ["run"], ["sweep"], ["plot"], ["list"]])
def test_help_on_every_command(command, capsys):
    with pytest.raises(SystemExit) as excinfo:
        main(*command, "--help")
    assert excinfo.value.code == 0
    assert "usage: python -m orchestrator" in capsys.readouterr().out


def test_run_writes_results_into_out(decay, tmp_path, capsys):
    out = tmp_path / "out"
    assert main("run", decay, "--no-build", "--no-plot", "--out", out, "--set", "gain.k=-1", "--step", "0.005") == 0
    results = Results.read(out)
    assert results.metrics["master_steps"] == 100 and results.metrics["parameters"]["gain.k"] == -1.0
    assert results["integ.x"][-1] == pytest.approx(0.995 ** 100)
    assert "results in" in capsys.readouterr().out


def test_run_default_out_is_runs_scenario_name(decay, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main("run", decay, "--no-build", "--no-plot", "--algorithm", "jacobi") == 0
    metrics = json.loads((tmp_path / "runs" / "decay" / "metrics.json").read_text())
    assert metrics["algorithm"] == "jacobi"


def test_bad_set_exits_2_naming_the_culprit(decay, capsys):
    assert main("run", decay, "--no-build", "--set", "gain.kk=1") == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "gain.kk" in err and "unknown variable" in err


def test_unknown_scenario_exits_2(capsys):
    assert main("run", "no-such-scenario", "--no-build") == 2
    assert "scenario 'no-such-scenario' not found" in capsys.readouterr().err


def test_fmu_error_mid_run_exits_1_and_keeps_results(tmp_path, fx, capsys):
    path = write_scenario(tmp_path, [("faulty", fx["FxFaulty"], {"fail_time": 0.3})], name="faulty",
                          experiment={"stop_time": 1.0, "step": 0.01})
    out = tmp_path / "out"
    assert main("run", path, "--no-build", "--no-plot", "--out", out) == 1
    err = capsys.readouterr().err
    # one paragraph: what stopped, where, when, why, and what was kept
    assert "simulation stopped at t = 0.3 s of 1 s: instance 'faulty' returned fmi2Discard from fmi2DoStep" in err
    assert "clock stopped at t=0.3" in err
    assert "results up to t = 0.3 s" in err and "every recorded value is finite" in err
    assert Results.read(out).time[-1] == pytest.approx(0.3)


def test_user_errors_print_one_line_without_traceback(tmp_path, fx):
    path = write_scenario(tmp_path, [("faulty", fx["FxFaulty"], {"fail_time": 0.3})], name="faulty",
                          experiment={"stop_time": 1.0, "step": 0.01})
    for args, code in (([path, "--set", "faulty.nope=1"], 2), ([path, "--out", tmp_path / "o"], 1)):
        proc = subprocess.run([sys.executable, "-m", "orchestrator", "run", *map(str, args), "--no-build", "--no-plot"],
                              cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert proc.returncode == code, proc.stderr
        assert "Traceback" not in proc.stderr
        errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
        assert len(errors) == 1 and "faulty" in errors[0]


def test_sweep_in_worker_processes_writes_points_and_summary(decay, tmp_path, capsys):
    out = tmp_path / "sweep"
    code = main("sweep", decay, "--no-build", "--no-plot", "--out", out, "--workers", "2",
                "--grid", "gain.k=-1,-2", "--grid", "integ.x0=1,2")
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [p["parameters"] for p in summary["points"]] == [
        {"gain.k": "-1", "integ.x0": "1"}, {"gain.k": "-1", "integ.x0": "2"},
        {"gain.k": "-2", "integ.x0": "1"}, {"gain.k": "-2", "integ.x0": "2"}]
    assert all(p["status"] == "completed" for p in summary["points"])
    last = Results.read(out / summary["points"][3]["folder"])
    assert last["integ.x"][-1] == pytest.approx(2 * 0.98 ** 50)
    lines = (out / "summary.csv").read_text().splitlines()
    assert lines[0].startswith("index,folder,gain.k,integ.x0,status,error") and len(lines) == 5
    assert "4 of 4 runs completed" in capsys.readouterr().out


def test_sweep_reports_failed_points_and_bad_grid(tmp_path, fx, capsys):
    path = write_scenario(tmp_path, [("faulty", fx["FxFaulty"], {})], name="faulty",
                          experiment={"stop_time": 0.5, "step": 0.01})
    out = tmp_path / "sweep"
    assert main("sweep", path, "--no-build", "--no-plot", "--out", out, "--workers", "1",
                "--grid", "faulty.fail_time=0.2,9") == 1
    rows = json.loads((out / "summary.json").read_text())["points"]
    assert [r["status"] for r in rows] == ["failed", "completed"] and "t = 0.2 s" in rows[0]["error"]
    assert main("sweep", path, "--no-build", "--grid", "faulty.nope=1,2") == 2
    assert "faulty.nope" in capsys.readouterr().err
    assert main("sweep", path, "--no-build") == 2
    assert "nothing to sweep" in capsys.readouterr().err


def test_list_shows_shipped_scenarios(capsys):
    assert main("list") == 0
    out = capsys.readouterr().out
    assert "paper-ideal " in out and "Section 5" in out and "paper-ideal-sweep" in out and "20 points" in out


def test_plot_needs_a_results_folder(tmp_path, capsys):
    assert main("plot", tmp_path) == 2
    assert "neither results.csv nor summary.json" in capsys.readouterr().err


def test_run_builds_fmus_first(decay, tmp_path, monkeypatch):
    calls = []
    fake = types.ModuleType("build_fmus")
    fake.ensure_built = lambda out=None: calls.append(out) or {}
    monkeypatch.setitem(sys.modules, "build_fmus", fake)
    assert main("run", decay, "--no-plot", "--out", tmp_path / "o") == 0
    assert calls == [None]


def test_failing_build_is_a_warning(decay, tmp_path, monkeypatch, capsys):
    fake = types.ModuleType("build_fmus")

    def ensure_built(out=None):
        raise RuntimeError("compiler on fire")

    fake.ensure_built = ensure_built
    monkeypatch.setitem(sys.modules, "build_fmus", fake)
    assert main("run", decay, "--no-plot", "--out", tmp_path / "o") == 0
    assert "building the FMUs failed (compiler on fire)" in capsys.readouterr().err


@pytest.fixture
def fake_plots(monkeypatch):
    """A stand-in orchestrator.views.plots recording what the CLI asks it to draw."""
    calls = []
    fake = types.ModuleType("orchestrator.views.plots")
    fake.plot_run = lambda folder, fmt: calls.append(("run", Path(folder), fmt)) or []
    fake.plot_sweep = lambda folder, fmt: calls.append(("sweep", Path(folder), fmt)) or []
    monkeypatch.setitem(sys.modules, "orchestrator.views.plots", fake)
    return calls


def test_run_and_plot_call_the_plots_module(decay, tmp_path, fake_plots):
    out = tmp_path / "out"
    assert main("run", decay, "--no-build", "--out", out, "--format", "svg") == 0
    assert main("plot", out, "--format", "pdf") == 0
    assert fake_plots == [("run", out, "svg"), ("run", out, "pdf")]


def test_failing_plot_is_reported_without_traceback(decay, tmp_path, fake_plots, capsys):
    def broken(folder, fmt):
        raise ValueError("no plant columns")

    sys.modules["orchestrator.views.plots"].plot_run = broken
    out = tmp_path / "out"
    assert main("run", decay, "--no-build", "--out", out) == 0      # the run itself succeeded
    assert "drawing the figures failed (plot_run: no plant columns)" in capsys.readouterr().err
    assert main("plot", out) == 1
    assert "no plant columns" in capsys.readouterr().err
