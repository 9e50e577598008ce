"""FMUs that misbehave (docs/reliability.md): NaN and infinite outputs, a doStep that never returns,
a segfault, under every algorithm and in a run, an isolated run and a sweep. The FMU is built here
from C (tests/c_fmus/fmi2_faulty.c, tests/faulty_fmus.py)."""
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

import faulty_fmus
from orchestrator import cli, load_system, run
from orchestrator.core.errors import SimulationError
from orchestrator.results.recorder import Results

ROOT = Path(__file__).resolve().parents[1]
ALGORITHMS = {"gauss-seidel": 'algorithm = "gauss-seidel"', "jacobi": 'algorithm = "jacobi"',
              "predictor-corrector": 'algorithm = "predictor-corrector"',
              "step-size control": 'algorithm = "predictor-corrector"\ntolerance = 1e-3'}


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    return faulty_fmus.build(tmp_path_factory.mktemp("faulty"))


def _scenario(tmp_path, fmu, faults, connections=(), algorithm="gauss-seidel", step=0.1, name="s"):
    return faulty_fmus.scenario(tmp_path, fmu, faults, connections,
                                experiment=f"stop_time = 1.0\nstep = {step}\n{ALGORITHMS[algorithm]}", name=name)


# --------------------------------------------------------------------------- NaN and infinities

@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("fault, shown", [("nan", "NaN"), ("+inf", "+inf"), ("-inf", "-inf")])
def test_a_non_finite_output_fails_the_run_naming_output_and_time(tmp_path, fmu, algorithm, fault, shown):
    """a.y turns non-finite in the step that ends at 0.4 s; b only listens (no failure of its own)."""
    path = _scenario(tmp_path, fmu, {"a": (fault, 0.35), "b": ("none", 0)}, ["a.y -> b.u"], algorithm)
    with pytest.raises(SimulationError) as caught:
        run(load_system(path), out_dir=tmp_path / "out")
    err = caught.value
    assert str(err) == f"a.y is {shown} at t = 0.4 s (a non-finite output)"
    assert (err.instance, err.variable, err.status) == ("a", "y", "non-finite")
    written = Results.read(tmp_path / "out")
    assert written.metrics["status"] == "failed"
    failure = written.metrics["failure"]
    assert (failure["instance"], failure["variable"], failure["value"]) == ("a", "y", shown)
    assert failure["time_s"] == pytest.approx(0.4)
    # every recorded row is finite, and the rows go up to the last finite communication point
    assert np.isfinite(written.data).all()
    assert written.time[-1] == pytest.approx(0.3)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_nan_that_makes_its_consumer_fail_names_the_producer(tmp_path, fmu, algorithm):
    """b refuses a non-finite input (its doStep returns fmi2Error): the failure is a's NaN, b's error
    is said with it. Under Jacobi b steps with the inputs at t_k (finite), so the NaN is found at the
    end of the step, before b ever sees it."""
    path = _scenario(tmp_path, fmu, {"a": ("nan", 0.35), "b": ("strict", 0)}, ["a.y -> b.u"], algorithm)
    with pytest.raises(SimulationError) as caught:
        run(load_system(path))
    err = caught.value
    assert (err.instance, err.variable) == ("a", "y")
    if algorithm == "jacobi":
        assert str(err) == "a.y is NaN at t = 0.4 s (a non-finite output)"
    else:
        assert str(err).startswith("a.y is NaN (its output after t = 0.3 s), and b failed on it: b: fmi2DoStep "
                                   "returned fmi2Error at t = 0.3 s: input u is not finite")
        assert err.results.metrics["failure"]["consumer"].startswith("b: fmi2DoStep returned fmi2Error")


def test_a_nan_at_initialization_is_found_before_the_first_row(tmp_path, fmu):
    path = _scenario(tmp_path, fmu, {"a": ("nan", 0.35), "b": ("nan", -1)}, ["a.y -> b.u"])
    with pytest.raises(SimulationError) as caught:
        run(load_system(path))
    # b's fault is due from the first step on; its first output (t = 0.1) is NaN, a's are finite
    assert str(caught.value) == "b.y is NaN at t = 0.1 s (a non-finite output)"


def test_cli_reports_a_non_finite_output_with_exit_1_in_a_run_and_an_isolated_run(tmp_path, fmu, capsys):
    path = _scenario(tmp_path, fmu, {"a": ("+inf", 0.35)})
    for extra in ([], ["--isolate"]):
        out = tmp_path / f"out{len(extra)}"
        assert cli.main(["run", str(path), "--out", str(out), "--no-plot", *extra]) == 1
        said = capsys.readouterr().err
        assert "a.y is +inf (a non-finite output of 'a')" in said and "at t = 0.4 s" in said
        assert "Traceback" not in said
        assert json.loads((out / "metrics.json").read_text())["failure"]["variable"] == "y"


# --------------------------------------------------------------------------- a doStep that never returns

_SHORT: list[Path] = []


def _short_tmp() -> Path:
    """A TMPDIR for a child run, with a short path: a sweep's fork server puts its AF_UNIX socket in
    TMPDIR, and under a test worker's longer tmp_path (pytest-xdist's popen-gw0/) the socket's path
    would pass the 107-character limit. Removed after the test (``_remove_short_tmps``)."""
    folder = Path(tempfile.mkdtemp(prefix="qf-"))
    _SHORT.append(folder)
    return folder


@pytest.fixture(autouse=True)
def _remove_short_tmps():
    yield
    while _SHORT:
        shutil.rmtree(_SHORT.pop(), ignore_errors=True)


def _start(tmp_path, *argv, tmp=None):
    tmp = tmp or _short_tmp()
    env = dict(os.environ, TMPDIR=str(tmp), PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "orchestrator", "-q", *map(str, argv)], env=env,
                            stderr=subprocess.PIPE, text=True, cwd=tmp_path), tmp


def _wait_for_extraction(process, tmp, count=1):
    """Until ``count`` FMUs are extracted into the run's temp folder (the flight has started)."""
    while process.poll() is None and len([p for p in tmp.rglob("binaries")]) < count:
        time.sleep(0.05)
    time.sleep(0.5)              # then the few steps up to the hang (0.34 s simulated, microseconds each)


def test_a_hung_do_step_ends_with_143_and_the_rows_so_far(tmp_path, fmu):
    path = _scenario(tmp_path, fmu, {"a": ("hang", 0.35), "b": ("none", 0)}, ["a.y -> b.u"], step=0.01)
    for extra in ([], ["--isolate"]):
        out = tmp_path / f"out{len(extra)}"
        process, tmp = _start(tmp_path, "run", path, "--out", out, "--no-plot", *extra)
        _wait_for_extraction(process, tmp, 2)
        assert process.poll() is None, process.stderr.read()
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate()
        assert process.returncode == 143, err
        assert "did not return within 2 s" in err and "Traceback" not in err
        results = Results.read(out)
        assert results.metrics["status"] == "interrupted" and results.metrics["signal"] == "SIGTERM"
        # the rows it says it kept: every communication point up to the hang, t = 0 .. 0.34 s
        assert f"({len(results)} rows) written to" in err
        assert np.allclose(results.time, np.arange(35) * 0.01)
        assert np.allclose(results["a.y"], results.time)
        assert list(tmp.rglob("binaries")) == []            # the extracted FMUs are removed


def test_a_hung_sweep_point_stopped_by_sigterm_is_interrupted_not_crashed(tmp_path, fmu):
    path = _scenario(tmp_path, fmu, {"a": ("hang", 0.35)}, step=0.01)
    out = tmp_path / "sweep"
    process, tmp = _start(tmp_path, "sweep", path, "--grid", "a.fault_at=0.35,0.36", "--workers", "2",
                          "--out", out)
    _wait_for_extraction(process, tmp, 2)
    assert process.poll() is None, process.stderr.read()
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate()
    assert process.returncode == 143, err
    assert "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False
    assert [row["status"] for row in summary["points"]] == ["interrupted", "interrupted"]
    for row in summary["points"]:
        assert Results.read(out / row["folder"]).metrics["status"] == "interrupted"


def test_a_sigterm_to_the_whole_process_group_kills_the_fork_server_but_not_the_answers(tmp_path, fmu):
    """A batch system's SIGTERM reaches every process of the group, the fork server too: the children's
    answers still come through their pipes, and no child is left behind."""
    path = _scenario(tmp_path, fmu, {"a": ("hang", 0.35)}, step=0.01)
    out = tmp_path / "sweep"
    tmp = _short_tmp()
    env = dict(os.environ, TMPDIR=str(tmp), PYTHONPATH=str(ROOT))
    process = subprocess.Popen([sys.executable, "-m", "orchestrator", "-q", "sweep", str(path), "--grid",
                                "a.fault_at=0.35,0.36", "--workers", "2", "--out", str(out)], env=env,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
    _wait_for_extraction(process, tmp, 2)
    assert process.poll() is None, process.stderr.read()
    os.killpg(process.pid, signal.SIGTERM)
    _, err = process.communicate()
    assert process.returncode == 143, err
    assert "Traceback" not in err and "BrokenPipeError" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False
    assert [row["status"] for row in summary["points"]] == ["interrupted", "interrupted"]


# --------------------------------------------------------------------------- a segfault, an exit

def test_a_segfault_in_an_isolated_run_is_named(tmp_path, fmu, capsys):
    path = _scenario(tmp_path, fmu, {"a": ("segfault", 0.35)})
    assert cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--no-plot", "--isolate"]) == 1
    said = capsys.readouterr().err
    assert "the worker process crashed (SIGSEGV)" in said and "Traceback" not in said


def test_a_segfault_fails_only_its_sweep_point(tmp_path, fmu, capsys):
    path = _scenario(tmp_path, fmu, {"a": ("segfault", 0.35)})
    out = tmp_path / "sweep"
    assert cli.main(["-q", "sweep", str(path), "--grid", "a.fault_at=0.35,100", "--workers", "2",
                     "--out", str(out)]) == 1
    rows = json.loads((out / "summary.json").read_text())["points"]
    assert [row["status"] for row in rows] == ["crashed", "completed"]
    assert "the worker process crashed (SIGSEGV) (also when run again)" == rows[0]["error"]


def test_sigquit_keeps_the_results_so_far_with_131(tmp_path, fmu):
    path = _scenario(tmp_path, fmu, {"a": ("hang", 0.35)}, step=0.01)
    out = tmp_path / "out"
    process, tmp = _start(tmp_path, "run", path, "--out", out, "--no-plot")
    _wait_for_extraction(process, tmp)
    process.send_signal(signal.SIGQUIT)
    _, err = process.communicate()
    assert process.returncode == 131, err
    assert Results.read(out).metrics["signal"] == "SIGQUIT"


# --------------------------------------------------------------------------- file modes

def test_every_file_of_a_run_has_the_mode_open_gives_it(tmp_path, fmu):
    path = _scenario(tmp_path, fmu, {"a": ("none", 0)})
    mask = os.umask(0o027)
    try:
        run(load_system(path), out_dir=tmp_path / "out")
    finally:
        os.umask(mask)
    modes = {p.name: p.stat().st_mode & 0o777 for p in (tmp_path / "out").iterdir()}
    assert modes == {"metrics.json": 0o640, "results.csv": 0o640}


# --------------------------------------------------------------------------- SIGKILL: the streamed rows

@pytest.mark.parametrize("results_format", ["csv", "parquet"])
def test_a_sigkilled_run_leaves_the_rows_it_had_streamed(tmp_path, results_format):
    """CSV runs stream results.partial.csv; Parquet runs the raw rows, results.partial.f64 (+ .json)."""
    from fixtures.fmus import build_fixture, write_scenario
    from orchestrator.results.rowstream import PARTIAL_NAME
    from orchestrator.results.store import PARTIAL_COLUMNS, PARTIAL_RAW

    integ, gain = build_fixture("FxIntegrator"), build_fixture("FxGain")
    path = write_scenario(tmp_path, [("integ", integ, {"x0": 1.0}), ("gain", gain, {"k": -2.0})],
                          ["integ.x -> gain.u", "gain.y -> integ.u"], name="decay",
                          experiment={"stop_time": 1e5, "step": 0.01})
    out = tmp_path / "out"
    process, _ = _start(tmp_path, "run", path, "--out", out, "--no-plot", "--results-format", results_format)
    partial = out / (PARTIAL_NAME if results_format == "csv" else PARTIAL_RAW)
    row_bytes = 8 * 3

    def rows_on_disk():
        if not partial.is_file():
            return 0
        return partial.read_text().count("\n") - 1 if results_format == "csv" else partial.stat().st_size // row_bytes
    while process.poll() is None and rows_on_disk() < 3:
        time.sleep(0.05)                # the first chunks are on disk while the flight goes on
    assert process.poll() is None, process.stderr.read()
    process.kill()
    process.wait()
    results = Results.read(out)         # no results file: the streamed rows
    expected = [PARTIAL_NAME] if results_format == "csv" else [PARTIAL_RAW, PARTIAL_COLUMNS]
    assert sorted(p.name for p in out.iterdir()) == sorted([".lock", *expected])
    n = len(results)
    assert n >= 2 and np.allclose(results.time, np.arange(n) * 0.01)
    assert np.isfinite(results.data).all() and results.columns == ["integ.x", "gain.y"]
    assert np.allclose(results["gain.y"], -2.0 * results["integ.x"])


def test_a_completed_run_leaves_no_streamed_copy_and_the_same_file(tmp_path):
    """The streamed rows are the same text as results.csv (checked on a run that ends)."""
    from fixtures.fmus import build_fixture, write_scenario
    from orchestrator.results import rowstream
    from orchestrator.master.runner import Master

    integ, gain = build_fixture("FxIntegrator"), build_fixture("FxGain")
    path = write_scenario(tmp_path, [("integ", integ, {"x0": 1.0}), ("gain", gain, {"k": -2.0})],
                          ["integ.x -> gain.u", "gain.y -> integ.u"], name="decay",
                          experiment={"stop_time": 1.0, "step": 0.01})
    system = load_system(path)
    results = run(system, out_dir=tmp_path / "out")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["metrics.json", "results.csv"]
    streamed = tmp_path / "streamed"
    with Master(system, stream_to=streamed) as master:
        master.stream.chunk_s = master.stream.next_flush = 0.0      # a chunk after every row
        master.run()
        assert master.stream.written == master.recorder.n
        master.stream.close(remove=False)
    assert (streamed / rowstream.PARTIAL_NAME).read_text() == (tmp_path / "out" / "results.csv").read_text()
    assert len(results) == 101


def test_a_parquet_run_streams_raw_rows_that_read_back_as_its_results(tmp_path):
    """A Parquet run streams no text; its raw rows are the results, bit for bit, cut rows left out."""
    from fixtures.fmus import build_fixture, write_scenario
    from orchestrator.master.runner import Master
    from orchestrator.results.store import PARTIAL_RAW, read_results, use_format

    integ, gain = build_fixture("FxIntegrator"), build_fixture("FxGain")
    path = write_scenario(tmp_path, [("integ", integ, {"x0": 1.0}), ("gain", gain, {"k": -2.0})],
                          ["integ.x -> gain.u", "gain.y -> integ.u"], name="decay",
                          experiment={"stop_time": 1.0, "step": 0.01})
    system = load_system(path)
    with use_format("parquet"):
        results = run(system, out_dir=tmp_path / "out")
        assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["metrics.json", "results.parquet"]
        streamed = tmp_path / "streamed"
        with Master(system, stream_to=streamed) as master:
            assert not master.stream.text
            master.run()
            master.recorder.flush()
            master.stream.close(remove=False)
    assert not (streamed / "results.partial.csv").exists()
    time_, columns, data = read_results(streamed / PARTIAL_RAW)
    assert columns == results.columns and time_.tobytes() == results.time.tobytes()
    assert data.tobytes() == np.asarray(results.data).tobytes()
    raw = streamed / PARTIAL_RAW
    raw.write_bytes(raw.read_bytes()[:-5])           # a row cut short by a crash is no row
    assert len(read_results(raw)[0]) == len(results) - 1


# --------------------------------------------------------------------------- broken archives, stale folders

def test_an_archive_broken_inside_is_exit_2_and_leaves_no_partial_extraction(tmp_path, fmu):
    """The zip's directory is fine (the check passes), a member is damaged: the extraction finds it."""
    import zipfile

    data = bytearray(fmu.read_bytes())
    with zipfile.ZipFile(fmu) as archive:
        info = next(i for i in archive.infolist() if i.filename.endswith(".so"))
    start = info.header_offset + 30 + len(info.filename) + len(info.extra) + 100
    data[start:start + 50] = bytes(50)
    broken = tmp_path / "Broken.fmu"
    broken.write_bytes(bytes(data))
    path = _scenario(tmp_path, broken, {"a": ("none", 0)})
    process, tmp = _start(tmp_path, "run", path, "--out", tmp_path / "out", "--no-plot")
    _, err = process.communicate()
    assert process.returncode == 2, err
    assert "broken FMU archive" in err and "Bad CRC-32" in err and "Traceback" not in err
    assert list(tmp.iterdir()) == []


def test_the_next_run_removes_the_extraction_folders_of_killed_runs(tmp_path, fmu):
    path = _scenario(tmp_path, fmu, {"a": ("none", 0)})
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = tmp / f"quadrotor-fmi-{int(dead.stdout)}-x1y2"
    (stale / "binaries").mkdir(parents=True)
    alive = tmp / f"quadrotor-fmi-{os.getpid()}-a1b2"          # a live process's folder is its own
    alive.mkdir()
    other = tmp / "someone-else"
    other.mkdir()
    process, _ = _start(tmp_path, "run", path, "--out", tmp_path / "out", "--no-plot", tmp=tmp)
    _, err = process.communicate()
    assert process.returncode == 0, err
    assert sorted(p.name for p in tmp.iterdir()) == sorted([alive.name, other.name])


@pytest.mark.slow          # a LocalCluster of 2 workers, one of them restarted twice: about a minute
def test_a_segfault_under_dask_fails_only_its_point(tmp_path, fmu):
    pytest.importorskip("distributed")
    path = _scenario(tmp_path, fmu, {"a": ("segfault", 0.35)})
    out = tmp_path / "sweep"
    assert cli.main(["-q", "sweep", str(path), "--grid", "a.fault_at=0.35,100,200", "--executor", "dask",
                     "--workers", "2", "--out", str(out)]) == 1
    rows = json.loads((out / "summary.json").read_text())["points"]
    assert [row["status"] for row in rows] == ["crashed", "completed", "completed"]
    assert rows[0]["error"] == "the worker process crashed (SIGSEGV) (also when run again)"


def test_an_isolated_segfault_says_which_streamed_rows_are_left(tmp_path, fmu, capsys):
    path = _scenario(tmp_path, fmu, {"a": ("segfault", 0.35)})
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--no-plot", "--isolate"]) == 1
    said = capsys.readouterr().err
    assert "the worker process crashed (SIGSEGV)" in said
    # the flight is microseconds long: no chunk was due before the crash, only the header is on disk
    assert "nothing it had recorded reached the disk" in said


@pytest.mark.parametrize("rhs", ["python", "c"])
def test_reference_keeps_its_rows_on_a_signal(real_fmus, tmp_path, monkeypatch, rhs):
    """SIGTERM in the third 1 s segment, stepped by scipy (python) or in C (c)."""
    import signal as signals_module

    from orchestrator.analysis import reference, reference_c
    from orchestrator.core import signals

    calls = []
    owner, name = (reference, "integrate_segment") if rhs == "python" else \
        (reference_c.CompiledLoop, "integrate_segment")
    original = getattr(owner, name)

    def interrupted_later(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise signals.Interrupted(signals_module.SIGTERM)
        return original(*args, **kwargs)

    monkeypatch.setattr(owner, name, interrupted_later)
    out = tmp_path / "ref"
    assert cli.main(["reference", "paper-ideal", "--no-build", "--fmu-dir", str(real_fmus["Quadrotor"].parent),
                     "--stop-time", "5", "--out", str(out), "--no-plot", "-q", "--rhs", rhs]) == 143
    written = Results.read(out)
    assert written.metrics["status"] == "interrupted" and written.metrics["signal"] == "SIGTERM"
    assert written.metrics["rhs"] == rhs and len(calls) == 3
    assert written.time[-1] == pytest.approx(2.0)          # two 1 s segments integrated
    assert np.isfinite(written.data).all()
