"""Reliability (docs/reliability.md): signals, atomic files, checks before the flight, clean CLI errors."""
import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fixtures.fmus import build_fixture, write_scenario
from orchestrator import cli
from orchestrator.results.recorder import Results
from orchestrator.results.store import results_file

ROOT = Path(__file__).resolve().parents[1]


def main(*argv):
    return cli.main([str(a) for a in argv])


@pytest.fixture(scope="module")
def fmu_dir(real_fmus):
    return real_fmus["Quadrotor"].parent


@pytest.fixture
def decay(tmp_path):
    integ, gain = build_fixture("FxIntegrator"), build_fixture("FxGain")
    return write_scenario(tmp_path, [("integ", integ, {"x0": 1.0}), ("gain", gain, {"k": -2.0})],
                          ["integ.x -> gain.u", "gain.y -> integ.u"], name="decay",
                          experiment={"stop_time": 0.5, "step": 0.01})


def _start_flight(fmu_dir, out, tmp, *extra):
    """A long paper-ideal flight in a subprocess, with its own temp folder; returns it once its
    FMUs are extracted (the flight has started) and a moment more."""
    env = dict(os.environ, TMPDIR=str(tmp), PYTHONPATH=str(ROOT))
    process = subprocess.Popen([sys.executable, "-m", "orchestrator", "-q", "run", "paper-ideal", "--no-build",
                                "--no-plot", "--fmu-dir", str(fmu_dir), "--stop-time", "300", "--out", str(out),
                                *extra], env=env, stderr=subprocess.PIPE, text=True, cwd=tmp.parent)
    while process.poll() is None and len(list(tmp.iterdir())) < 3:
        time.sleep(0.05)
    start = _cpu_seconds(process.pid)          # then 1.5 s of its CPU time: stepping, whatever the load
    while process.poll() is None and _cpu_seconds(process.pid) < start + 1.5:
        time.sleep(0.05)
    return process


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process and its live child processes, s."""
    total, children = 0.0, []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(entry.name) == pid or int(fields[1]) == pid:
            total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return total


@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129), (signal.SIGINT, 130)])
def test_a_signal_keeps_the_results_so_far(signum, code, fmu_dir, tmp_path):
    tmp, out = tmp_path / "tmp", tmp_path / "out"
    tmp.mkdir()
    process = _start_flight(fmu_dir, out, tmp)
    assert process.poll() is None, process.stderr.read()
    process.send_signal(signum)
    _, err = process.communicate()
    assert process.returncode == code, err
    name = signal.Signals(signum).name
    assert f"interrupted by {name}" in err and "Traceback" not in err and "fmi2Fatal" not in err
    results = Results.read(out)
    assert results.metrics["status"] == "interrupted" and results.metrics["signal"] == name
    assert 1 < len(results) and results.time[-1] < 300.0
    assert np.all(np.isfinite(results.data))
    assert results.metrics["master_steps"] * 1e-3 >= results.time[-1] - 1e-9
    assert list(tmp.iterdir()) == []                             # the extracted FMUs are removed
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "results.csv"]    # no temp file left


def test_isolated_flight_passes_the_signal_on(fmu_dir, tmp_path):
    tmp, out = tmp_path / "tmp", tmp_path / "out"
    tmp.mkdir()
    process = _start_flight(fmu_dir, out, tmp, "--isolate")
    assert process.poll() is None, process.stderr.read()
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate()
    assert process.returncode == 143, err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and metrics["signal"] == "SIGTERM"
    assert list(tmp.iterdir()) == []


def test_isolated_flight_survives_a_crashing_child(decay, tmp_path, monkeypatch, capsys):
    """A child that dies (here: SIGKILL to itself, as a segfault would) is one error line, exit 1."""
    from orchestrator.studies import isolation

    monkeypatch.setattr(isolation, "_flight", _suicide)
    assert main("run", decay, "--no-build", "--no-plot", "--isolate", "--out", tmp_path / "o") == 1
    err = capsys.readouterr().err
    assert "killed by SIGKILL" in err and "Traceback" not in err


def _suicide(task):
    os.kill(os.getpid(), signal.SIGKILL)


def test_isolated_flight_gives_the_same_results(decay, tmp_path):
    assert main("run", decay, "--no-build", "--no-plot", "--out", tmp_path / "a") == 0
    assert main("run", decay, "--no-build", "--no-plot", "--isolate", "--out", tmp_path / "b") == 0
    assert (tmp_path / "a" / "results.csv").read_bytes() == (tmp_path / "b" / "results.csv").read_bytes()


def test_disk_full_leaves_no_half_written_file(decay, tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    assert main("run", decay, "--no-build", "--no-plot", "--out", out) == 0
    before = (out / "results.csv").read_bytes()

    from orchestrator.results import rowstream

    def full(fd, payload):
        os.write(fd, payload[:len(payload) // 2])           # part of the rows, then the disk is full
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(rowstream, "_write_all", full)      # the streamed rows are what becomes results.csv
    assert main("run", decay, "--no-build", "--no-plot", "--out", out, "--set", "gain.k=-1") == 1
    assert "No space left on device" in capsys.readouterr().err
    assert (out / "results.csv").read_bytes() == before          # the complete older file stays
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "results.csv"]


def test_unusable_out_is_found_before_the_flight(decay, tmp_path, capsys, monkeypatch):
    from orchestrator.master import runner as master

    def no_flight(*args, **kwargs):
        raise AssertionError("the flight started")

    monkeypatch.setattr(master, "run", no_flight)
    target = tmp_path / "a-file"
    target.write_text("x")
    assert main("run", decay, "--no-build", "--no-plot", "--out", target) == 2
    assert f"--out {target} is a file" in capsys.readouterr().err
    assert main("run", decay, "--no-build", "--no-plot", "--out", target / "sub") == 2
    assert "is a file" in capsys.readouterr().err
    if os.geteuid() != 0:
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o500)
        assert main("run", decay, "--no-build", "--no-plot", "--out", locked) == 2
        assert "cannot be written" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["sweep", "robustness"])
def test_sweep_out_onto_a_file(command, decay, tmp_path, capsys):
    target = tmp_path / "a-file"
    target.write_text("x")
    extra = ["--grid", "gain.k=-1,-2"] if command == "sweep" else ["--scales", "0", "--seeds", "1"]
    assert main(command, decay, "--no-build", "--no-plot", "--out", target, *extra) == 2
    err = capsys.readouterr().err
    assert "is a file" in err and "Traceback" not in err


def test_huge_stop_time_is_refused_with_the_numbers(decay, capsys):
    assert main("run", decay, "--no-build", "--no-plot", "--stop-time", "1e12") == 2
    err = capsys.readouterr().err      # the step count is refused first (the memory: the test below)
    assert "100,000,000,000,000 master steps, more than 1e+09" in err and "Traceback" not in err


def test_recording_estimate_against_a_given_memory():
    from orchestrator.system.preflight import recording_problem, recording_rows

    assert recording_rows(10, 1) == 11 and recording_rows(10, 3) == 5       # 0,3,6,9 and the stop time
    problem, note = recording_problem(10**9, 1, 49, memory=16 << 30)        # 1e9 rows x 50 x 8 B = 400 GB
    assert problem is not None and "50 columns" in problem
    assert recording_problem(1000, 1, 49, memory=16 << 30) == (None, None)
    assert recording_problem(10**7, 1, 49, memory=1 << 40)[1] is not None   # 4 GB: noted, not refused


def test_binary_file_as_scenario(tmp_path, capsys):
    path = tmp_path / "scenario.toml"
    path.write_bytes(bytes(range(256)) * 4)
    assert main("run", path, "--no-build", "--no-plot") == 2
    err = capsys.readouterr().err
    assert "scenario.toml" in err and "Traceback" not in err


@pytest.mark.parametrize("option, value", [("--rtol", "nan"), ("--rtol", "-1"), ("--atol", "inf"), ("--rtol", "1e-15")])
def test_reference_tolerance_is_checked(option, value, capsys):
    assert main("reference", "paper-ideal", "--no-build", "--no-plot", option, value) == 2
    err = capsys.readouterr().err
    assert option in err and "Traceback" not in err


def test_cross_check_keep_onto_a_file(fmu_dir, tmp_path, capsys):
    target = tmp_path / "a-file"
    target.write_text("x")
    assert main("cross-check", "paper-ideal", "--no-build", "--fmu-dir", fmu_dir, "--stop-time", "0.01",
                "--keep", target, "--tool", "fmpy-ssp") == 2
    err = capsys.readouterr().err
    assert "--keep" in err and "is a file" in err


def test_build_fmus_out_onto_a_file(tmp_path, capsys):
    import build_fmus

    target = tmp_path / "a-file"
    target.write_text("x")
    with pytest.raises(SystemExit) as excinfo:          # argparse's usage error
        build_fmus.main(["--out", str(target), "--only", "Wind"])
    assert excinfo.value.code == 2
    err = capsys.readouterr().err
    assert "--out" in err and "is a file" in err and "Traceback" not in err


def test_quiet_and_verbose_after_the_command(decay, tmp_path, capsys):
    assert main("run", decay, "--no-build", "--no-plot", "-q", "--out", tmp_path / "o") == 0
    assert capsys.readouterr().out == ""
    assert main("run", decay, "--no-build", "--no-plot", "-v", "--out", tmp_path / "o") == 0


def test_unexpected_error_is_one_line_and_debug_shows_the_traceback(decay, tmp_path, monkeypatch, capsys):
    from orchestrator.cli import run_commands

    def broken(*args, **kwargs):
        raise RuntimeError("something unexpected")

    monkeypatch.setattr(run_commands, "load_system", broken)     # what the run command calls
    assert main("run", decay, "--no-build", "--no-plot") == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "something unexpected" in err and "--debug" in err
    with pytest.raises(RuntimeError, match="something unexpected"):
        main("run", decay, "--no-build", "--no-plot", "--debug")


# --------------------------------------------------------------------------- sweeps

GRID = "controller.eps1=0.6,0.8,1.0,1.2"


def _sweep_command(fmu_dir, out, *extra):
    return [sys.executable, "-m", "orchestrator", "-q", "sweep", "paper-ideal", "--no-build", "--no-plot",
            "--fmu-dir", str(fmu_dir), "--stop-time", "0.5", "--grid", GRID, "--out", str(out), *extra]


def _spawned_children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if ppid == pid and b"spawn_main" in cmdline:
            found.append(int(entry.name))
        elif b"forkserver" in cmdline and ppid != pid:
            # a task forked by the sweep's fork server (itself a child of pid)
            try:
                server = (Path("/proc") / str(ppid) / "stat").read_text().rsplit(")", 1)[1].split()[1]
            except OSError:
                continue
            if int(server) == pid:
                found.append(int(entry.name))
    return found


def _results(out: Path) -> dict:
    """{point folder: results.csv bytes} and the statuses of summary.json."""
    summary = json.loads((out / "summary.json").read_text())
    return {row["folder"]: (row["status"], results_file(out / row["folder"]).name,
                            results_file(out / row["folder"]).read_bytes())
            for row in summary["points"]}


@pytest.fixture(scope="module")
def uninterrupted(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "reference"
    assert main("sweep", "paper-ideal", "--no-build", "--no-plot", "--fmu-dir", fmu_dir, "--stop-time", "0.5",
                "--grid", GRID, "--workers", "1", "--out", out, "-q") == 0
    return _results(out)


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_a_killed_sweep_worker_fails_only_its_point_which_is_run_again(fmu_dir, tmp_path, uninterrupted):
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    process = subprocess.Popen(_sweep_command(fmu_dir, out, "--workers", "2"), env=env, stderr=subprocess.PIPE,
                               text=True)
    victims = []
    while not victims and process.poll() is None:
        time.sleep(0.05)
        victims = _spawned_children(process.pid)
    assert victims, "no worker seen"
    os.kill(victims[0], signal.SIGKILL)
    _, err = process.communicate()
    assert process.returncode == 0, err
    assert "Traceback" not in err
    assert _results(out) == uninterrupted                       # every point, the same numbers
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is True
    retried = [row for row in summary["points"] if "retried_after" in row]
    assert len(retried) == 1 and "killed by SIGKILL" in retried[0]["retried_after"]


def test_an_interrupted_sweep_is_completed_by_resume(fmu_dir, tmp_path, uninterrupted):
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    process = subprocess.Popen(_sweep_command(fmu_dir, out, "--workers", "1", "--isolate"), env=env,
                               stderr=subprocess.PIPE, text=True)
    first = None
    while process.poll() is None:
        done = sorted(out.glob("*/metrics.json")) if out.is_dir() else []
        if done:
            first = done[0]
            break
        time.sleep(0.02)
    assert first is not None, process.stderr.read()
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate()
    assert process.returncode == 143, err
    assert "--resume" in err and "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["unfinished"]
    statuses = [row["status"] for row in summary["points"]]
    assert statuses[0] == "completed" and set(statuses[1:]) <= {"completed", "interrupted", "not run"}
    assert not _spawned_children(process.pid)
    kept = {p.parent.name: p.stat().st_mtime_ns for p in out.glob("*/results.*")
            if json.loads((p.parent / "metrics.json").read_text())["status"] == "completed"}

    assert main(*_sweep_command(fmu_dir, out, "--workers", "1", "--resume")[3:]) == 0
    assert _results(out) == uninterrupted
    for folder, mtime in kept.items():                            # finished runs were not redone
        assert results_file(out / folder).stat().st_mtime_ns == mtime
    assert json.loads((out / "summary.json").read_text())["complete"] is True
