"""A long flight with an output folder keeps only a window of rows in anonymous memory
(orchestrator.results.recorder.Recorder.stream_to, orchestrator.results.rowstream): its results
are a map of the streamed raw file and results.csv is the streamed file renamed; the same bytes
as the in-memory path's, on both loops and under step-size control.

The flights are the benchmark's C Van der Pol oscillators (benchmarks/trivial.py), every output
recorded at every step.
"""
import json
import mmap
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmarks import trivial
from orchestrator.master.kernel import build as kernel_build
from orchestrator.master.runner import run
from orchestrator.results import recorder, store
from orchestrator.results.recorder import Results
from orchestrator.system import load_system

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def vdp(tmp_path_factory):
    return trivial.build(tmp_path_factory.mktemp("vdp"))


def every_step(folder: Path, fmu: Path, stop_time: float, step: float = 1e-3, **experiment) -> Path:
    """The coupled ring of three oscillators, every output (6 columns) recorded at every step."""
    path = trivial.scenario(folder, fmu, coupled=True, stop_time=stop_time, step=step, **experiment)
    text = path.read_text().replace(f"output_interval = {trivial.OUTPUT_INTERVAL!r}", f"output_interval = {step!r}")
    path.write_text(text)
    return path


def mapped(array) -> bool:
    """Whether ``array`` is a view of a memory-mapped file."""
    while array is not None:
        if isinstance(array, (np.memmap, mmap.mmap)):
            return True
        array = getattr(array, "base", None)
    return False


LOOPS = ["python"] + (["kernel"] if kernel_build.compiler() is not None else [])


@pytest.mark.parametrize("loop", LOOPS + ["step-size control"])
def test_a_streamed_flight_writes_the_bytes_of_the_in_memory_one(tmp_path, vdp, loop, monkeypatch):
    """A window of 3 rows: hundreds of spills; results.csv, results.parquet and the metrics as
    the in-memory table gives them (written by numpy.savetxt / pyarrow from the table)."""
    extra = {"tolerance": 1e-6, "algorithm": "predictor-corrector"} if loop == "step-size control" else {}
    path = every_step(tmp_path, vdp, stop_time=1.0, **extra)
    chosen = "auto" if loop == "step-size control" else loop
    memory = run(load_system(path), loop=chosen)                # no folder: the whole table in memory
    assert not mapped(memory.data) and memory.data.flags.writeable
    memory.write(tmp_path / "memory")
    memory.write(tmp_path / "memory-parquet", "parquet")

    monkeypatch.setattr(recorder, "WINDOW_BYTES", 3 * 8 * 7)    # 3 rows of time + 6 columns
    streamed = run(load_system(path), out_dir=tmp_path / "streamed", loop=chosen)
    assert len(streamed) == len(memory) > 900
    assert mapped(streamed.data) and not streamed.data.flags.writeable   # a map of the raw file, not a copy
    files = {p.name for p in (tmp_path / "streamed").iterdir()}
    assert files - {"steps.csv"} == {"metrics.json", "results.csv"}          # no partial file, no raw file
    assert (tmp_path / "streamed" / "results.csv").read_bytes() == (tmp_path / "memory" / "results.csv").read_bytes()
    assert np.array_equal(streamed.time, memory.time) and np.array_equal(streamed.data, memory.data)
    for key in ("wall_time_s", "stepping_wall_time_s", "sim_seconds_per_wall_second"):
        streamed.metrics.pop(key, None)
        memory.metrics.pop(key, None)
    assert json.dumps(streamed.metrics, default=str) == json.dumps(memory.metrics, default=str)
    streamed.write(tmp_path / "streamed-parquet", "parquet")     # from the map
    assert (tmp_path / "streamed-parquet" / "results.parquet").read_bytes() == \
        (tmp_path / "memory-parquet" / "results.parquet").read_bytes()
    again = Results.read(tmp_path / "streamed")
    assert np.array_equal(again.data, memory.data)


def test_the_window_is_reused_and_the_rows_so_far_read_back_mid_flight(tmp_path, vdp, monkeypatch):
    """During the flight (on_step), the last rows and all rows so far are the rows recorded
    (against the oscillators' own times: t = k h), across window spills."""
    monkeypatch.setattr(recorder, "WINDOW_BYTES", 5 * 8 * 7)
    path = every_step(tmp_path, vdp, stop_time=0.2)
    seen = []

    def on_step(t, master):
        rec = master.recorder
        assert len(rec.time) == 5                               # the window, not the flight
        time, _ = rec.tail(None if rec.n % 37 == 0 else 2)
        if rec.n % 37 == 0:
            assert np.allclose(time, np.arange(rec.n) * 1e-3)
            seen.append(rec.n)
        assert rec.last_time() == pytest.approx(t)

    results = run(load_system(path), out_dir=tmp_path / "out", on_step=on_step, loop="python")
    assert seen and len(results) == 201


CHILD = r"""
import json, sys, threading
from orchestrator.master.runner import run
from orchestrator.results import recorder
from orchestrator.system import load_system

recorder.WINDOW_BYTES = 2**20

def anon():
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) * 1024 for line in f if line.startswith("RssAnon:"))

path, out, loop = sys.argv[1], sys.argv[2] or None, sys.argv[3]
run(load_system(path, stop_time=0.01), loop=loop)        # warm-up: imports, extraction, the kernel
peak, done = [0], threading.Event()

def sample():                                            # the kernel's ctypes call lets this run
    while not done.wait(0.002):
        peak[0] = max(peak[0], anon())

sampler = threading.Thread(target=sample)
before = anon()
sampler.start()
results = run(load_system(path), out_dir=out, loop=loop)
total = float(results.data.sum())                        # read the whole table (file-backed if mapped)
after = anon()
done.set()
sampler.join()
print(json.dumps({"before": before, "peak": max(peak[0], after), "after": after, "rows": len(results),
                  "values": results.data.size + len(results), "finite": total == total}))
"""


@pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="needs Linux's /proc/self/status")
def test_a_long_flight_with_an_output_folder_keeps_its_anonymous_memory_flat(tmp_path, vdp):
    """400 000 rows of 7 float64 (22 MB): streamed, the anonymous memory grows by far less than
    the table; in memory (no folder) by at least the table (so the measure sees a table)."""
    path = every_step(tmp_path, vdp, stop_time=400.0)
    loop = LOOPS[-1]
    growth = {}
    for name, out in (("memory", ""), ("streamed", str(tmp_path / "out"))):
        done = subprocess.run([sys.executable, "-c", CHILD, str(path), out, loop], capture_output=True,
                              text=True, cwd=ROOT, timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]
        figures = json.loads(done.stdout.strip().splitlines()[-1])
        assert figures["rows"] == 400001 and figures["finite"]
        growth[name] = figures["peak"] - figures["before"]
        table = 8 * figures["values"]
    assert table > 22e6
    assert growth["memory"] > table, growth
    assert growth["streamed"] < 8e6, growth                    # a 1 MB window, text in blocks of 4096 rows
    assert store.read_results(tmp_path / "out")[2].shape == (400001, 6)
