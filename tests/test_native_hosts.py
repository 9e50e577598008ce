"""The native FMUs in two FMI hosts nobody here wrote: fmusim and the FMU Compliance Checker.

Neither is installed in CI: each test skips unless the tool is found, as ``$QUADROTOR_FMUSIM``
/ ``$QUADROTOR_FMUCHECK`` or on the PATH (``fmusim``, ``fmuCheck.linux64``). How to build
them: docs/non-python-hosts.md. No LD_PRELOAD, no PYTHON* variable reaches them.
"""
from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import build_fmus
from orchestrator.fmubuild.native import NoCompilerError, find_compiler


def _tool(variable: str, name: str) -> str:
    path = os.environ.get(variable) or shutil.which(name)
    if not path or not Path(path).is_file():
        pytest.skip(f"{name} not found (set {variable}; docs/non-python-hosts.md says how to build it)")
    return path


def _plain_environment() -> dict:
    return {k: v for k, v in os.environ.items() if not k.startswith("PYTHON") and k != "LD_PRELOAD"}


@pytest.fixture(scope="module")
def native(tmp_path_factory) -> dict:
    if not any(os.environ.get(v) or shutil.which(n) for v, n in (("QUADROTOR_FMUSIM", "fmusim"),
                                                                 ("QUADROTOR_FMUCHECK", "fmuCheck.linux64"))):
        pytest.skip("neither fmusim nor the FMU Compliance Checker is installed (docs/non-python-hosts.md)")
    try:
        find_compiler()
    except NoCompilerError as error:
        pytest.skip(str(error))
    out = tmp_path_factory.mktemp("native")
    return {(path.stem, fmi): path for fmi in (2, 3)
            for path in build_fmus.build(None, out / f"fmi{fmi}", fmi, native=True)}


def test_fmusim_runs_all_14_native_fmus(native, tmp_path):
    fmusim = _tool("QUADROTOR_FMUSIM", "fmusim")
    for (name, fmi), fmu in native.items():
        csv = tmp_path / f"{name}-{fmi}.csv"
        result = subprocess.run([fmusim, "--interface-type", "cs", "--stop-time", "1", "--output-interval", "0.001",
                                 "--output-file", str(csv), str(fmu)], capture_output=True, text=True, timeout=300,
                                env=_plain_environment())
        assert result.returncode == 0, (name, fmi, result.stdout[-2000:], result.stderr[-2000:])
        assert len(csv.read_text().splitlines()) == 1002, (name, fmi)


def test_the_trajectory_in_fmusim_equals_the_pythonfmu_trajectory_in_fmpy(native, real_fmus, tmp_path):
    import fmpy
    import pandas as pd

    fmusim = _tool("QUADROTOR_FMUSIM", "fmusim")
    csv = tmp_path / "Trajectory.csv"
    subprocess.run([fmusim, "--interface-type", "cs", "--stop-time", "2", "--output-interval", "0.001",
                    "--output-file", str(csv), str(native["Trajectory", 2])], check=True, capture_output=True,
                   timeout=300, env=_plain_environment())
    got = pd.read_csv(csv)
    names = [c for c in got.columns if c != "time"]
    expected = fmpy.simulate_fmu(str(real_fmus["Trajectory"]), stop_time=2.0, step_size=0.001, output_interval=0.001,
                                 output=names)
    assert len(got) == len(expected) == 2001 and len(names) > 5
    for name in names:       # fmusim's CSV holds 16 significant digits
        np.testing.assert_allclose(got[name].to_numpy(), expected[name], rtol=1e-15, atol=1e-15, err_msg=name)


def test_the_compliance_checker_passes_the_fmi2_native_fmus(native, tmp_path):
    """FMI Library 2.0.3 reads FMI 1.0 and 2.0 only ("This version of FMI standard is not
    supported (fmiVersion=3.0)", for the pythonfmu FMI 3.0 FMUs too): the 7 FMI 2.0 FMUs."""
    checker = _tool("QUADROTOR_FMUCHECK", "fmuCheck.linux64")
    for (name, fmi), fmu in native.items():
        if fmi != 2:
            continue
        result = subprocess.run([checker, "-h", "1e-3", "-s", "1", "-o", str(tmp_path / f"{name}.csv"), str(fmu)],
                                capture_output=True, text=True, timeout=300, env=_plain_environment())
        text = result.stdout + result.stderr
        assert result.returncode == 0, (name, text[-2000:])
        assert "Simulation finished successfully" in text and "0 Warning(s)" in text and "0 Error(s)" in text, name
