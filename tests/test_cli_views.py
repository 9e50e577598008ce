"""Command line as a person reads it (issue 22): parameter-domain messages that say the fix,
the Dask executor without Dask, the grouped --help, the summary line, -v."""
from __future__ import annotations

import importlib.util

import pytest

from orchestrator import cli


def main(*argv):
    return cli.main([str(a) for a in argv])


def test_an_initial_tilt_in_degrees_is_refused_before_the_run(real_fmus, tmp_path, capsys):
    fmu_dir = next(iter(real_fmus.values())).parent
    out = tmp_path / "out"
    code = main("run", "paper-ideal", "--no-build", "--fmu-dir", fmu_dir, "--stop-time", "0.01",
                "--set", "plant.phi0=30", "--out", out)
    err = capsys.readouterr().err
    assert code == 2
    assert "phi0 = 30.0 rad is out of range" in err and "30 degrees is 0.523599 rad" in err
    assert not (out / "metrics.json").exists()             # refused before any FMU ran
    # just inside the singular tilt is allowed, at it is not (theta0 = pi/2)
    assert main("run", "paper-ideal", "--no-build", "--fmu-dir", fmu_dir, "--stop-time", "0.01", "--no-plot",
                "--set", "plant.theta0=1.5707963267948966", "--out", out, "-q") == 2
    assert "theta0 = 1.5707963267948966 rad is out of range" in capsys.readouterr().err


def test_the_dask_executor_without_dask_says_what_to_install(monkeypatch, tmp_path, capsys):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "distributed" else real(name, *a))
    out = tmp_path / "sweep"
    assert main("sweep", "paper-ideal-sweep", "--no-build", "--executor", "dask", "--out", out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs distributed" in err[0] and 'pip install -e ".[dask]"' in err[0]
    assert not out.exists()                                  # refused before the folder was made
