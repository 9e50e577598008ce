"""Command line (orchestrator/cli/): the global options in either place, quiet sweeps, the
default output folders that --help names, and where export-ssp writes by default."""
import re
import shutil
import subprocess
import types
from pathlib import Path

import pytest

from fixtures.fmus import build_fixture, write_scenario
from orchestrator import cli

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


def help_text(command, capsys) -> str:
    with pytest.raises(SystemExit) as excinfo:
        main(command, "--help")
    assert excinfo.value.code == 0
    return " ".join(capsys.readouterr().out.split())       # argparse's line breaks undone


def default_out(command, capsys) -> str:
    """The default output folder that ``COMMAND --help`` names for --out."""
    match = re.search(r"--out DIR output folder \(default: ([^)]+)\)", help_text(command, capsys))
    assert match, f"{command} --help names no default output folder"
    return match.group(1)


# --------------------------------------------------------------------------- -q, -v

@pytest.mark.parametrize("where", ["before", "after"])
def test_quiet_works_before_and_after_the_command(where, decay, tmp_path, capsys):
    options = ["--no-build", "--no-plot", "--out", tmp_path / "out"]
    argv = ["-q", "run", decay, *options] if where == "before" else ["run", decay, *options, "-q"]
    assert main(*argv) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""
    assert (tmp_path / "out" / "results.csv").is_file()
    # and without -q the same run prints its summary line: -q is what silenced it
    assert main("run", decay, *options) == 0
    assert "results in" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [["-vv", "run", "x"], ["run", "x", "-vv"], ["-v", "run", "x", "-v"]])
def test_verbose_counts_before_and_after_the_command(argv):
    args = cli.build_parser().parse_args(argv)
    assert args.verbose == 2 and args.quiet is False and args.command == "run"


@pytest.mark.parametrize("argv", [["-q", "sweep", "x"], ["sweep", "x", "-q"], ["--debug", "list"], ["list", "--debug"]])
def test_quiet_and_debug_are_seen_in_either_place(argv):
    args = cli.build_parser().parse_args(argv)
    assert (args.quiet, args.debug) == (("-q" in argv), ("--debug" in argv)) and args.verbose == 0


def test_quiet_sweep_prints_no_line_per_point_only_one_error(tmp_path, fx, capsys):
    path = write_scenario(tmp_path, [("faulty", fx["FxFaulty"], {})], name="faulty",
                          experiment={"stop_time": 0.5, "step": 0.01})
    grid = ["--grid", "faulty.fail_time=0.2,0.3,9"]
    loud = tmp_path / "loud"
    assert main("sweep", path, "--no-build", "--no-plot", "--workers", "1", "--out", loud, *grid) == 1
    captured = capsys.readouterr()
    assert len(re.findall(r"^\d{3}_faulty\.fail_time=", captured.out + captured.err, re.M)) == 2   # the two failed
    quiet = tmp_path / "quiet"
    assert main("sweep", path, "--no-build", "--no-plot", "--workers", "1", "--out", quiet, *grid, "-q") == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.splitlines() == [f"error: faulty: 2 of 3 runs did not complete; see {quiet}/summary.csv"]


# --------------------------------------------------------------------------- default output folders

def test_robustness_help_names_the_folder_it_writes(decay, tmp_path, monkeypatch, capsys):
    import orchestrator.studies.robustness

    named = default_out("robustness", capsys)
    calls = []

    def fake_run_robustness(scenario, **options):
        calls.append(options["out_dir"])
        return {"table": "", "files": []}

    monkeypatch.setattr(orchestrator.studies.robustness, "run_robustness", fake_run_robustness)
    monkeypatch.chdir(tmp_path)
    assert main("robustness", decay, "--no-build", "--scales", "0", "--seeds", "1", "-q") == 0
    assert named == "runs/<scenario name>-robustness/"
    assert [Path(c) for c in calls] == [Path(named.replace("<scenario name>", "decay"))]


def test_reference_help_names_the_folder_it_writes(decay, tmp_path, monkeypatch, capsys):
    import orchestrator.analysis.reference

    named = default_out("reference", capsys)
    calls = []

    def fake_run_reference(system, out, **options):
        calls.append(out)
        return types.SimpleNamespace(metrics={"status": "completed"})

    monkeypatch.setattr(orchestrator.analysis.reference, "run_reference", fake_run_reference)
    monkeypatch.chdir(tmp_path)
    assert main("reference", decay, "--no-build", "--no-plot", "-q") == 0
    assert named == "runs/<scenario name>-reference/"
    assert [Path(c) for c in calls] == [Path(named.replace("<scenario name>", "decay"))]


# --------------------------------------------------------------------------- export-ssp

def test_export_ssp_writes_into_runs_by_default(decay, tmp_path, monkeypatch, capsys):
    assert "default: runs/<scenario name>.ssp" in help_text("export-ssp", capsys)
    monkeypatch.chdir(tmp_path)
    assert main("export-ssp", decay, "--no-build", "-q") == 0
    assert (tmp_path / "runs" / "decay.ssp").is_file()
    assert list(tmp_path.glob("*.ssp")) == []
    assert main("export-ssp", decay, "--no-build", tmp_path / "elsewhere" / "d.ssp", "-q") == 0    # OUT.ssp still wins
    assert (tmp_path / "elsewhere" / "d.ssp").is_file()


@pytest.mark.skipif(shutil.which("git") is None or not (ROOT / ".git").exists(), reason="not a git checkout")
def test_exported_archives_are_ignored_by_git():
    for name in ("paper-ideal.ssp", "runs/paper-ideal.ssp", "runs/paper-ideal/results.csv"):
        proc = subprocess.run(["git", "-C", str(ROOT), "check-ignore", "-q", "--no-index", name])
        assert proc.returncode == 0, f"{name} is not ignored by .gitignore"
    # and the shipped scenarios (or an .ssp kept under tests/) are not swept away by the pattern
    proc = subprocess.run(["git", "-C", str(ROOT), "check-ignore", "-q", "--no-index", "tests/fixtures/x.ssp"])
    assert proc.returncode == 1
