"""Exit codes and messages true on every command (docs/reliability.md's table)."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fixtures.fmus import build_fixture, write_scenario
from orchestrator import cli

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def main(*argv):
    return cli.main([str(a) for a in argv])


@pytest.fixture
def decay(tmp_path):
    integ, gain = build_fixture("FxIntegrator"), build_fixture("FxGain")
    return write_scenario(tmp_path, [("integ", integ, {"x0": 1.0}), ("gain", gain, {"k": -2.0})],
                          ["integ.x -> gain.u", "gain.y -> integ.u"], name="decay",
                          experiment={"stop_time": 0.5, "step": 0.01})


def test_a_pipe_closed_early_is_no_failure():
    """``list | head -1``: the reader goes away after the first line."""
    shell = f"{sys.executable} -m orchestrator list | head -c 1 >/dev/null; echo ${{PIPESTATUS[0]}}"
    done = subprocess.run(["bash", "-c", shell], env=ENV, capture_output=True, text=True, timeout=300)
    assert done.stdout.strip() == "0", done.stderr
    assert "Traceback" not in done.stderr and "BrokenPipe" not in done.stderr


@pytest.mark.parametrize("closed", ["1", "2"])
def test_closed_stdout_or_stderr_is_no_failure(closed):
    done = subprocess.run(["bash", "-c", f"{sys.executable} -m orchestrator list {closed}>&-"], env=ENV,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr


def test_plot_of_a_folder_that_is_no_run_is_a_usage_error(tmp_path, capsys):
    assert main("plot", tmp_path) == 2
    assert "neither results.csv nor summary.json" in capsys.readouterr().err


def test_plot_of_a_run_without_rows_says_so_naming_the_file(tmp_path, capsys):
    (tmp_path / "results.csv").write_text("time,plant.x\n")
    assert main("plot", tmp_path) == 1
    assert f"{tmp_path / 'results.csv'}: no rows to plot" in capsys.readouterr().err


def test_plot_of_a_run_without_finite_values_says_so_naming_the_file(tmp_path, capsys):
    (tmp_path / "results.csv").write_text("time,plant.x\n0,nan\n0.1,inf\n")
    assert main("plot", tmp_path) == 1
    assert f"{tmp_path / 'results.csv'}: no finite value to plot (2 rows" in capsys.readouterr().err


def test_a_malformed_scheduler_address_is_a_usage_error(decay, tmp_path, capsys):
    pytest.importorskip("distributed")
    assert main("sweep", decay, "--grid", "gain.k=-1,-2", "--scheduler", "tcp://:::bad", "--out", tmp_path / "s",
                "-q") == 2
    said = capsys.readouterr().err
    assert "--scheduler tcp://:::bad: not a Dask scheduler address" in said and "Traceback" not in said


def test_the_local_clusters_dashboard_listens_on_localhost_only_by_default(decay, tmp_path, capsys):
    pytest.importorskip("distributed")
    from orchestrator.studies import executors

    assert main("sweep", decay, "--grid", "gain.k=-1", "--executor", "dask", "--workers", "1",
                "--out", tmp_path / "s") == 0
    said = capsys.readouterr().err
    assert "dashboard http://127.0.0.1:" in said, said
    assert executors.dashboard_address() == "127.0.0.1:0"


def test_more_than_1e9_master_steps_are_refused_with_the_count(decay, capsys):
    assert main("run", decay, "--step", "1e-6", "--stop-time", "2000", "--output-interval", "1000", "--no-plot") == 2
    said = capsys.readouterr().err
    assert "2,000,000,000 master steps, more than 1e+09" in said and "Traceback" not in said


def test_paper_reports_sigterm_as_143_and_passes_resume_on(tmp_path, monkeypatch, capsys):
    import signal

    from orchestrator.core import signals
    from orchestrator.studies import paper

    seen = {}

    def interrupted(out, **options):
        seen.update(options)
        raise signals.Interrupted(signal.SIGTERM)

    monkeypatch.setattr(paper, "run_paper", interrupted)
    assert main("paper", "--quick", "--no-build", "--out", tmp_path / "p", "--resume", "-q") == 143
    said = capsys.readouterr().err
    assert "interrupted by SIGTERM" in said and "complete it with --resume" in said
    assert seen["resume"] is True
