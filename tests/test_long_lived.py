"""A process that flies many runs stays clean: sys.path, open files, modules and memory stay flat
(pythonfmu puts every instance's resources/ folder on sys.path; the slave layer takes it off)."""
import os
import sys

import pytest

from fixtures.fmus import build_fixture, write_scenario
from orchestrator import load_system, run


@pytest.fixture
def system(tmp_path):
    integ, gain = build_fixture("FxIntegrator"), build_fixture("FxGain")
    path = write_scenario(tmp_path, [("integ", integ, {"x0": 1.0}), ("gain", gain, {"k": -2.0})],
                          ["integ.x -> gain.u", "gain.y -> integ.u"], name="decay",
                          experiment={"stop_time": 0.1, "step": 0.01})
    return load_system(path)


def _resident_bytes() -> int:
    return int(open("/proc/self/statm").read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _state():
    return list(sys.path), len(os.listdir("/proc/self/fd")), set(sys.modules)


@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="needs /proc")
def test_runs_leave_no_sys_path_entry_nor_open_file(system, tmp_path):
    run(system, out_dir=tmp_path / "warm-up")
    before = _state()
    for k in range(10):
        run(system, out_dir=tmp_path / "out")
    assert _state() == before


@pytest.mark.slow
@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="needs /proc")
def test_200_runs_in_one_process_keep_memory_and_open_files_flat(system, tmp_path):
    for k in range(20):                     # warm-up: caches, the allocator's arenas
        run(system, out_dir=tmp_path / "out")
    before, resident = _state(), _resident_bytes()
    for k in range(200):
        run(system, out_dir=tmp_path / "out")
    assert _state() == before
    # measured: about 5 MB over the 200 runs (2026-12-22, 2 loaded cores); a leaked library copy
    # or a leaked run (its master, buffers, FMU instances) per run would be far above this bound
    assert _resident_bytes() - resident < 32e6
