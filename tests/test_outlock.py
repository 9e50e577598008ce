"""One owner per output folder (orchestrator.core.outlock, docs/reliability.md)."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fixtures.fmus import build_fixture, write_scenario
from orchestrator import cli
from orchestrator.core import outlock

ROOT = Path(__file__).resolve().parents[1]
HOLD = "import sys, time; from orchestrator.core import outlock; outlock.lock(sys.argv[1]); print('held', flush=True); time.sleep(600)"


@pytest.fixture
def decay(tmp_path):
    integ, gain = build_fixture("FxIntegrator"), build_fixture("FxGain")
    return write_scenario(tmp_path, [("integ", integ, {"x0": 1.0}), ("gain", gain, {"k": -2.0})],
                          ["integ.x -> gain.u", "gain.y -> integ.u"], name="decay",
                          experiment={"stop_time": 0.5, "step": 0.01})


def _holder(folder: Path) -> subprocess.Popen:
    folder.mkdir(parents=True, exist_ok=True)
    process = subprocess.Popen([sys.executable, "-c", HOLD, str(folder)], stdout=subprocess.PIPE, text=True,
                               env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert process.stdout.readline() == "held\n"
    return process


@pytest.mark.parametrize("command", ["run", "sweep"])
def test_a_second_run_on_the_same_folder_exits_2_naming_the_owner(command, decay, tmp_path, capsys):
    out = tmp_path / "out"
    holder = _holder(out)
    try:
        extra = ["--grid", "gain.k=-1,-2", "--workers", "1"] if command == "sweep" else ["--no-plot"]
        assert cli.main([command, str(decay), "--out", str(out), *extra]) == 2
        said = capsys.readouterr().err
        assert f"--out {out} is in use by process {holder.pid}" in said
        assert sorted(p.name for p in out.iterdir()) == [".lock"]        # nothing written
    finally:
        holder.kill()
        holder.wait()
    # the kernel frees the lock of a killed owner: the folder is usable at once, the stale file with it
    assert outlock.owner(out) == holder.pid
    assert cli.main(["run", str(decay), "--out", str(out), "--no-plot", "-q"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "results.csv"]     # released, removed


def test_the_lock_is_reentrant_and_released(tmp_path):
    folder = tmp_path / "f"
    folder.mkdir()
    outlock.lock(folder)
    outlock.lock(folder)
    assert outlock.owner(folder) == os.getpid()
    outlock.release(folder)
    assert not (folder / outlock.LOCK_NAME).exists()
    holder = _holder(folder)
    try:
        with pytest.raises(outlock.FolderBusy) as caught:
            outlock.lock(folder)
        assert caught.value.pid == holder.pid
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    outlock.lock(folder)
    outlock.release()


def test_a_run_started_while_another_writes_there_is_refused(decay, tmp_path):
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    command = [sys.executable, "-m", "orchestrator", "-q", "run", str(decay), "--out", str(out), "--no-plot",
               "--stop-time", "1e5", "--output-interval", "1"]
    first = subprocess.Popen(command, env=env, stderr=subprocess.PIPE, text=True)
    while first.poll() is None and not (out / outlock.LOCK_NAME).exists():
        time.sleep(0.02)
    second = subprocess.run(command, env=env, stderr=subprocess.PIPE, text=True)
    first.send_signal(signal.SIGTERM)
    _, err = first.communicate()
    assert first.returncode == 143, err          # still running when the second was refused
    assert second.returncode == 2 and f"in use by process {first.pid}" in second.stderr
