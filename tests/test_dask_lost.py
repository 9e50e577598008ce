"""``--executor dask`` when every worker is lost (orchestrator.studies.executors): the points not
run are ``not run``, "all workers lost", and the summary is not complete, instead of the sweep
waiting for ever (Dask keeps a task that has no worker waiting for one).

A LocalCluster's nannies start a killed worker again, so its workers are never all lost while
the sweep's own process lives; the case is an external cluster whose machines go down. Here: a
scheduler and two workers without nannies (``dask worker --no-nanny``) on 127.0.0.1, both killed
by SIGKILL while they fly the sweep's first two points (of three).
"""
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

import faulty_fmus

ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow           # a scheduler, two workers, a sweep and the 10 s grace: about a minute
def test_a_sweep_whose_workers_are_all_lost_says_so(tmp_path):
    pytest.importorskip("distributed")
    from distributed import Client

    fmu = faulty_fmus.build(tmp_path / "faulty")
    path = faulty_fmus.scenario(tmp_path, fmu, {"a": ("none", 0)}, experiment="stop_time = 1e5\nstep = 0.001")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    address = f"tcp://127.0.0.1:{_free_port()}"
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                  "--port", address.rsplit(":", 1)[1], "--dashboard-address", "127.0.0.1:0"],
                                 env=env, stderr=subprocess.DEVNULL)
    workers = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                                 "--no-nanny", "--host", "127.0.0.1", "--no-dashboard"], env=env,
                                stderr=subprocess.DEVNULL) for _ in range(2)]
    sweep = None
    try:
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
            out = tmp_path / "sweep"
            sweep = subprocess.Popen([sys.executable, "-m", "orchestrator", "-q", "sweep", str(path), "--grid",
                                      "a.fault_at=1,2,3", "--executor", "dask", "--scheduler", address,
                                      "--out", str(out)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True)
            deadline = time.monotonic() + 300
            while sum(len(v) for v in client.processing().values()) < 2:    # both workers fly a point
                assert sweep.poll() is None and time.monotonic() < deadline, sweep.communicate()
                time.sleep(0.2)
        time.sleep(1.0)
        for worker in workers:
            worker.send_signal(signal.SIGKILL)
        _, err = sweep.communicate(timeout=300)
        assert sweep.returncode == 1, err
        assert "Traceback" not in err, err
        summary = json.loads((out / "summary.json").read_text())
        assert summary["complete"] is False
        rows = summary["points"]
        assert [row["status"] for row in rows] == ["not run"] * 3
        assert [row["error"] for row in rows] == ["all workers lost (the Dask cluster has no worker left)"] * 3, err
    finally:
        for process in [*workers, scheduler] + ([sweep] if sweep is not None else []):
            if process.poll() is None:
                process.kill()
            process.wait()
