"""benchmarks/algorithm_cost.py: every algorithm measured, ratios equal to the absolute figures."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_algorithm_cost_reports_every_variant_with_consistent_ratios(tmp_path):
    out = tmp_path / "cost.json"
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "algorithm_cost.py"), "--sim-time", "0.05",
                           "--repeats", "1", "--out", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    figures = json.loads(out.read_text())["variants"]
    assert set(figures) == {"gauss-seidel", "jacobi", "predictor-corrector", "extrapolated predictor alone",
                            "gauss-seidel predictor + corrector"}
    base = figures["gauss-seidel"]["wall_s"]
    for name, f in figures.items():
        assert f["master_steps"] == 50 and f["wall_s"] > 0
        assert f["ratio_to_gauss_seidel"] == pytest.approx(f["wall_s"] / base)
        assert f"{f['ratio_to_gauss_seidel']:.2f}" in done.stdout


def test_a_bad_scenario_is_one_error_line(tmp_path):
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "algorithm_cost.py"), "no-such-scenario",
                           "--sim-time", "0.05", "--repeats", "1"], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 2 and done.stderr.startswith("error:") and "Traceback" not in done.stderr
