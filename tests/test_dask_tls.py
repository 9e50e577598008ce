"""``--scheduler tls://...``: a sweep on a Dask cluster that speaks TLS only (docs/distributed.md's
recipe), with a certificate authority made here with openssl, on 127.0.0.1 only."""
import json
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from fixtures.fmus import build_fixture, write_scenario

ROOT = Path(__file__).resolve().parents[1]


def _openssl(*args, cwd):
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True)


def _certificates(folder: Path) -> dict:
    """A CA and one certificate signed by it (the recipe's commands)."""
    _openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj", "/CN=test-ca",
             "-keyout", "ca.key", "-out", "ca.pem", cwd=folder)
    _openssl("req", "-newkey", "rsa:2048", "-nodes", "-subj", "/CN=127.0.0.1", "-keyout", "node.key",
             "-out", "node.csr", cwd=folder)
    _openssl("x509", "-req", "-in", "node.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
             "-days", "2", "-out", "node.pem", cwd=folder)
    return {"ca": folder / "ca.pem", "cert": folder / "node.pem", "key": folder / "node.key"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_worker(address: str, env: dict) -> None:
    probe = ("import sys; from distributed import Client; c = Client(sys.argv[1], timeout='60s'); "
             "c.wait_for_workers(1, timeout=120); print('ready')")
    done = subprocess.run([sys.executable, "-c", probe, address], env=env, capture_output=True, text=True,
                          timeout=300)
    assert "ready" in done.stdout, done.stderr


@pytest.mark.slow            # a scheduler, a worker and two clients start: about 2 min on 2 loaded cores
@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl")
def test_a_sweep_on_a_tls_only_cluster(tmp_path):
    pytest.importorskip("distributed")
    certs = _certificates(tmp_path)
    port = _free_port()
    tls = ["--tls-ca-file", str(certs["ca"]), "--tls-cert", str(certs["cert"]), "--tls-key", str(certs["key"])]
    dask = [sys.executable, "-m"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    scheduler = subprocess.Popen([*dask[:2], "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port",
                                  str(port), "--dashboard-address", "127.0.0.1:0", "--protocol", "tls", *tls],
                                 env=env, stderr=subprocess.PIPE, text=True)
    address = f"tls://127.0.0.1:{port}"
    worker = subprocess.Popen([*dask[:2], "distributed.cli.dask_worker", address, "--nthreads", "1",
                               "--nworkers", "1", "--host", "127.0.0.1", "--no-dashboard", *tls],
                              env=env, stderr=subprocess.DEVNULL)
    client = dict(env, DASK_DISTRIBUTED__COMM__TLS__CA_FILE=str(certs["ca"]),
                  DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT=str(certs["cert"]),
                  DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY=str(certs["key"]),
                  DASK_DISTRIBUTED__COMM__REQUIRE_ENCRYPTION="True")
    try:
        _wait_for_worker(address, client)
        integ, gain = build_fixture("FxIntegrator"), build_fixture("FxGain")
        path = write_scenario(tmp_path, [("integ", integ, {"x0": 1.0}), ("gain", gain, {"k": -2.0})],
                              ["integ.x -> gain.u", "gain.y -> integ.u"], name="decay",
                              experiment={"stop_time": 0.2, "step": 0.01})
        out = tmp_path / "sweep"
        command = [sys.executable, "-m", "orchestrator", "sweep", str(path), "--grid", "gain.k=-1,-2",
                   "--scheduler", address, "--out", str(out)]
        done = subprocess.run(command, env=client, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
        summary = json.loads((out / "summary.json").read_text())
        assert summary["complete"] is True and [r["status"] for r in summary["points"]] == ["completed"] * 2
        # without the certificates the scheduler is out of reach: a usage error naming the address
        plain = subprocess.run([*command[:-1], str(tmp_path / "refused")], env=env, capture_output=True,
                               text=True, timeout=600)
        assert plain.returncode == 2, plain.stderr
        assert f"--scheduler {address}" in plain.stderr and "Traceback" not in plain.stderr
    finally:
        for process in (worker, scheduler):
            process.terminate()
        for process in (worker, scheduler):
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
