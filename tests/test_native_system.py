"""The orchestrator flies the native FMUs (the default, --native) as it flies the pythonfmu FMUs.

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
    result = subprocess.run(command + ["--native" if native else "--pythonfmu"], capture_output=True, text=True,
                            cwd=ROOT, timeout=3600)
    assert result.returncode == 0, result.stderr
    assert _generation_tools(out) == {"native C" if native else "pythonfmu"}
    return out


def _generation_tools(out: Path) -> set[str]:
    """Which of "native C" / "pythonfmu" generated the FMUs the run in ``out`` flew."""
    files = json.loads((out / "metrics.json").read_text())["fmu_files"]
    return {next(word for word in ("native C", "pythonfmu") if word in f["generation_tool"]) for f in files.values()}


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


def _cli(out: Path, *options: str, env: dict | None = None) -> subprocess.CompletedProcess:
    import os
    command = [sys.executable, "-m", "orchestrator", "run", "paper-ideal", "--stop-time", "0.5", "--no-plot",
               "--out", str(out), *options]
    return subprocess.run(command, capture_output=True, text=True, cwd=ROOT, timeout=600,
                          env={**os.environ, **(env or {})})


def test_the_default_is_the_native_fmus_and_changes_no_number(tmp_path):
    try:
        find_compiler()
    except NoCompilerError as error:
        pytest.skip(str(error))
    default = _cli(tmp_path / "default", "-q")
    assert default.returncode == 0, default.stderr
    assert _generation_tools(tmp_path / "default") == {"native C"}
    python = _fly(tmp_path / "python", "paper-ideal", False, "--stop-time", "0.5")
    assert (tmp_path / "default" / "results.csv").read_bytes() == (python / "results.csv").read_bytes()
    line = _cli(tmp_path / "line")
    assert ", native FMUs," in line.stdout.splitlines()[-1]


def test_without_a_compiler_the_default_falls_back_in_one_line_and_native_exits_2(tmp_path):
    bad = {"CC": "no-such-compiler-here"}
    fallback = _cli(tmp_path / "fallback", "-q", env=bad)
    assert fallback.returncode == 0, fallback.stderr
    notes = [line for line in fallback.stderr.splitlines() if line.strip()]
    assert len(notes) == 1 and notes[0].startswith("note: ") and "no-such-compiler-here" in notes[0]
    assert notes[0].endswith("flying the pythonfmu FMUs instead")
    assert _generation_tools(tmp_path / "fallback") == {"pythonfmu"}
    explicit = _cli(tmp_path / "explicit", "--native", env=bad)
    assert explicit.returncode == 2
    assert explicit.stderr.strip().splitlines() == [explicit.stderr.strip()]      # one line, no traceback
    assert explicit.stderr.startswith("error: --native: ") and "no-such-compiler-here" in explicit.stderr
    assert not (tmp_path / "explicit" / "results.csv").exists()
    both = _cli(tmp_path / "both", "--native", "--pythonfmu")
    assert both.returncode == 2 and "not allowed with argument" in both.stderr


def test_without_casadi_or_a_working_build_the_default_falls_back(monkeypatch, capsys, tmp_path):
    import argparse
    import importlib.util

    import build_fmus
    from orchestrator.cli import common
    from orchestrator.fmubuild import default_folder

    try:
        find_compiler()
    except NoCompilerError as error:
        pytest.skip(str(error))
    args = argparse.Namespace(fmu_dir=[], no_build=False, fmi=2, native=None)
    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "casadi"
                        else real_find_spec(name, *a))
    monkeypatch.setattr(build_fmus, "ensure_built", lambda **kw: {})
    folders = common.fmu_folders(args)
    assert default_folder(2, native=True) not in folders
    assert "CasADi is not installed" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:
        common.fmu_folders(argparse.Namespace(fmu_dir=[], no_build=False, fmi=2, native=True))
    assert stop.value.code == 2 and "--native: CasADi is not installed" in capsys.readouterr().err

    monkeypatch.setattr(importlib.util, "find_spec", real_find_spec)

    def broken(**kw):
        if kw.get("native"):
            raise RuntimeError("the generator broke")
        return {}
    monkeypatch.setattr(build_fmus, "ensure_built", broken)
    folders = common.fmu_folders(args)
    assert default_folder(2, native=True) not in folders
    err = capsys.readouterr().err
    assert "building the native FMUs failed (the generator broke); flying the pythonfmu FMUs instead" in err
