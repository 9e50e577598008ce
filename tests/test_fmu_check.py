"""orchestrator/fmi/fmu_check.py: a broken FMU archive is a message naming it, before anything loads it."""
import io
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from fixtures.fmus import build_fixture, write_scenario
from orchestrator import cli
from orchestrator.master.runner import SimulationError, run
from orchestrator.system import ConfigurationError, load_system

ROOT = Path(__file__).resolve().parents[1]


def _variant(source: Path, dest: Path, drop=(), replace=None) -> Path:
    """A copy of the FMU ``source`` without the entries ``drop`` and with ``replace`` {name: bytes}."""
    with zipfile.ZipFile(source) as z:
        entries = {info.filename: z.read(info) for info in z.infolist()}
    for name in drop:
        entries.pop(name)
    entries.update(replace or {})
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as z:
        for name, data in entries.items():
            z.writestr(name, data)
    dest.write_bytes(buffer.getvalue())
    return dest


def _scenario(tmp_path, gain_fmu):
    return write_scenario(tmp_path, [("integ", build_fixture("FxIntegrator"), {"x0": 1.0}), ("gain", gain_fmu, {"k": -2.0})],
                          ["integ.x -> gain.u", "gain.y -> integ.u"], name="decay",
                          experiment={"stop_time": 0.1, "step": 0.01})


def _module(fmu: Path) -> str:
    with zipfile.ZipFile(fmu) as z:
        return z.read("resources/slavemodule.txt").decode().strip()


def test_pythonfmu_without_its_resources_is_refused_not_a_segfault(tmp_path):
    """In a subprocess, so that a segfault would show as a negative return code."""
    good = build_fixture("FxGain")
    broken = _variant(good, tmp_path / "FxGain.fmu", drop=[f"resources/{_module(good)}.py"])
    path = _scenario(tmp_path, broken)
    result = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(path), "--no-build", "--no-plot",
                             "--out", str(tmp_path / "o")], capture_output=True, text=True,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert result.returncode == 2, result.stderr
    assert "gain" in result.stderr and "FxGain.fmu" in result.stderr and "Python module" in result.stderr
    assert "Traceback" not in result.stderr


def test_garbage_binary_is_refused(tmp_path, capsys):
    broken = _variant(build_fixture("FxGain"), tmp_path / "FxGain.fmu",
                      replace={"binaries/linux64/FxGain.so": b"this is not a library"})
    assert cli.main(["run", str(_scenario(tmp_path, broken)), "--no-build", "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert "binaries/linux64/FxGain.so is not a shared library" in err


def test_no_binary_for_this_platform(tmp_path):
    broken = _variant(build_fixture("FxGain"), tmp_path / "FxGain.fmu", drop=["binaries/linux64/FxGain.so"])
    with pytest.raises(ConfigurationError) as excinfo:
        load_system(_scenario(tmp_path, broken))
    assert "no binary for this platform" in str(excinfo.value) and "win64" in str(excinfo.value)


def test_changed_guid_after_validation_is_noticed(tmp_path):
    good = build_fixture("FxGain")
    target = _variant(good, tmp_path / "FxGain.fmu")
    system = load_system(_scenario(tmp_path, target))
    with zipfile.ZipFile(good) as z:
        xml = z.read("modelDescription.xml")
    changed = re.sub(rb'guid="[^"]*"', b'guid="{00000000-0000-0000-0000-000000000000}"', xml)
    _variant(good, target, replace={"modelDescription.xml": changed})
    with pytest.raises(ConfigurationError) as excinfo:      # a broken archive is a configuration error (exit 2)
        run(system)
    assert excinfo.value.instance == "gain" and "GUID" in str(excinfo.value)


def test_working_directory_survives_a_failed_load(tmp_path, monkeypatch):
    """A binary that looks like ELF but is not: fmpy chdirs into binaries/ and fails in dlopen."""
    good = build_fixture("FxGain")
    broken = _variant(good, tmp_path / "FxGain.fmu",
                      replace={"binaries/linux64/FxGain.so": b"\x7fELF" + b"\0" * 60})
    system = load_system(_scenario(tmp_path, broken))
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    with pytest.raises(SimulationError) as excinfo:
        run(system, out_dir="relative-out")
    assert excinfo.value.call == "loading the shared library"
    assert Path(os.getcwd()) == work
    assert (work / "relative-out" / "metrics.json").is_file()       # written where asked


def test_a_good_fmu_has_no_problems():
    from fmpy import read_model_description

    from orchestrator.fmi.fmu_check import archive_problems

    for name in ("FxGain", "FxIntegrator"):
        fmu = build_fixture(name)
        assert archive_problems(fmu, read_model_description(str(fmu))) == []
