"""The quadrotor's metrics hook is registered by the callers that fly it, not by importing the master.

Each case runs in a fresh interpreter (the hook registry is per process): importing the master
registers nothing; the public API, the command line and a sweep's point worker each register
``analysis.metrics.domain_metrics``, so their metrics.json hold the quadrotor's metrics.
"""
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _python(code: str) -> str:
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert result.returncode == 0, result.stderr
    return result.stdout.strip()


HOOKS = "from orchestrator.results.recorder import metrics_hooks; print([h.__qualname__ for h in metrics_hooks])"


def test_importing_the_master_registers_no_hook():
    assert _python("import orchestrator.master.runner, orchestrator.master.algorithms\n" + HOOKS) == "[]"


def test_the_public_api_registers_the_quadrotor_metrics():
    assert _python("from orchestrator import run\n" + HOOKS) == "['domain_metrics']"
    assert _python("from orchestrator import load_system\n" + HOOKS) == "[]"


def test_a_flight_by_the_master_alone_has_no_quadrotor_metrics_and_one_by_the_api_has(tmp_path, real_fmus):
    fmu_dir = Path(next(iter(real_fmus.values()))).parent
    fly = ("from orchestrator.system import load_system\n"
           f"system = load_system('paper-ideal', stop_time=0.05, fmu_dirs=[{str(fmu_dir)!r}])\n")
    _python(fly + f"from orchestrator.master.runner import run\nrun(system, out_dir={str(tmp_path / 'master')!r})")
    _python(fly + f"from orchestrator import run\nrun(system, out_dir={str(tmp_path / 'api')!r})")
    master = json.loads((tmp_path / "master" / "metrics.json").read_text())
    api = json.loads((tmp_path / "api" / "metrics.json").read_text())
    assert "rms_position_error" not in master and master["status"] == "completed"
    assert "rms_position_error" in api
    assert set(master) < set(api)


def test_the_command_line_and_a_sweep_point_register_it(tmp_path, real_fmus):
    fmu_dir = str(Path(next(iter(real_fmus.values()))).parent)
    _python("import sys\nfrom orchestrator.cli import main\n"
            f"sys.exit(main(['run', 'paper-ideal', '--stop-time', '0.05', '--fmu-dir', {fmu_dir!r}, "
            f"'--out', {str(tmp_path / 'cli')!r}, '--no-plot', '--no-build']))")
    assert "rms_position_error" in json.loads((tmp_path / "cli" / "metrics.json").read_text())
    _python("from orchestrator.studies.sweep import run_sweep\n"
            f"run_sweep('paper-ideal', {{'controller.eps1': [0.4]}}, out_dir={str(tmp_path / 'sweep')!r}, "
            f"workers=1, stop_time=0.05, fmu_dirs=[{fmu_dir!r}])")
    (point,) = (tmp_path / "sweep").glob("*/metrics.json")
    assert "rms_position_error" in json.loads(point.read_text())
