"""The orchestrator flies the native FMUs (--native) as it flies the pythonfmu FMUs.

Whole systems, both FMU kinds, the same command: the positions must agree within 1e-9 m
(issue 19, item 6) — measured: they are identical, the C code rounds every operation as the
Python does. The predictor-corrector with step-size control rolls back rejected steps by
FMU state; its accepted steps (steps.csv) must be the same file.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestrator.fmubuild.native import NoCompilerError, find_compiler

ROOT = Path(__file__).resolve().parents[1]
POSITIONS = ("plant.x", "plant.y", "plant.z")


def _fly(out: Path, scenario: str, native: bool, *options: str) -> Path:
    try:
        find_compiler()
    except NoCompilerError as error:
        pytest.skip(str(error))
    command = [sys.executable, "-m", "orchestrator", "run", scenario, "--no-plot", "-q", "--out", str(out), *options]
    result = subprocess.run(command + (["--native"] if native else []), capture_output=True, text=True, cwd=ROOT,
                            timeout=3600)
    assert result.returncode == 0, result.stderr
    return out


def _largest_position_difference(a: Path, b: Path) -> float:
    import pandas as pd

    x, y = pd.read_csv(a / "results.csv"), pd.read_csv(b / "results.csv")
    assert list(x.columns) == list(y.columns) and len(x) == len(y) > 10
    assert (x["time"] == y["time"]).all()
    return float(max(np.max(np.abs(x[c] - y[c])) for c in POSITIONS))


def test_the_predictor_corrector_with_rollback_takes_the_same_steps(tmp_path):
    options = ("--stop-time", "0.3", "--algorithm", "predictor-corrector", "--tolerance", "1e-6")
    python = _fly(tmp_path / "python", "practical-rf", False, *options)
    native = _fly(tmp_path / "native", "practical-rf", True, *options)
    control = json.loads((native / "metrics.json").read_text())["step_size_control"]
    assert control["rejected_steps"] > 0 and control["accepted_steps"] > 100     # it did roll back
    assert (native / "steps.csv").read_bytes() == (python / "steps.csv").read_bytes()
    assert _largest_position_difference(python, native) <= 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("scenario, stop", [("paper-ideal", "300"), ("practical-rf", "60")])
def test_a_native_flight_equals_the_pythonfmu_flight(tmp_path, scenario, stop):
    python = _fly(tmp_path / "python", scenario, False, "--stop-time", stop)
    native = _fly(tmp_path / "native", scenario, True, "--stop-time", stop)
    assert _largest_position_difference(python, native) <= 1e-9
    metrics = [json.loads((folder / "metrics.json").read_text()) for folder in (python, native)]
    assert metrics[0]["simulated_time_s"] == metrics[1]["simulated_time_s"] == float(stop)
