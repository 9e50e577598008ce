"""Packaging: what a non-editable install holds, and that the builder works from it.

The slow test installs the repository into a fresh virtual environment (not editable), and
from a folder outside the checkout builds the FMUs and flies ``paper-ideal`` with the
installed ``quadrotor-fmi`` command; the FMUs it builds from the installed package data are
byte-identical to those built from the checkout.
"""
import csv
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import pytest

import build_fmus
from orchestrator.fmubuild import locations

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(__file__).resolve().parent / "fixtures"
EPOCH = "1765000000"


def pyproject() -> dict:
    with open(ROOT / "pyproject.toml", "rb") as stream:
        return tomllib.load(stream)


def test_every_package_of_the_checkout_is_installed():
    setuptools = pyproject()["tool"]["setuptools"]
    listed = set(setuptools["packages"])
    found = {".".join(path.parent.relative_to(ROOT).parts) for path in (ROOT / "orchestrator").rglob("__init__.py")
             if "__pycache__" not in path.parts}
    assert found <= listed, f"packages missing from pyproject.toml: {sorted(found - listed)}"
    assert setuptools["package-dir"]["orchestrator.fmubuild.fmus"] == "fmus"
    assert setuptools["package-dir"]["quadmodel"] == "fmus/quadmodel"
    assert "build_fmus" in setuptools["py-modules"]


def test_every_c_source_of_the_orchestrator_is_package_data():
    """The C compiled at first use (the stepping kernel, the reference's integrator) must be in a
    non-editable install too."""
    import fnmatch

    data = pyproject()["tool"]["setuptools"]["package-data"]
    for path in (ROOT / "orchestrator").rglob("*.c"):
        package = ".".join(path.parent.relative_to(ROOT).parts)
        assert any(fnmatch.fnmatch(path.name, pattern) for pattern in data.get(package, [])), \
            f"{path.relative_to(ROOT)} is not in pyproject.toml's package-data of {package}"


def test_user_cache_dir_follows_xdg(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert locations.user_cache_dir() == tmp_path / "quadrotor-fmi"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/cache")      # the XDG specification: ignore it
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert locations.user_cache_dir() == tmp_path / "home" / ".cache" / "quadrotor-fmi"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert locations.user_cache_dir() == tmp_path / "home" / ".cache" / "quadrotor-fmi"


def test_a_checkout_builds_into_its_build_folder():
    assert locations.CHECKOUT_ROOT == ROOT
    assert build_fmus.default_out(2) == ROOT / "build" / "fmus"
    assert build_fmus.FMU_NAMES["Quadrotor"] == ROOT / "fmus" / "quadrotor.py"


def test_building_leaves_the_import_system_as_it_was(tmp_path):
    path, meta_path = list(sys.path), list(sys.meta_path)
    modules = set(sys.modules)
    fmu = build_fmus.build_fmu(FIXTURES / "support_gain.py", tmp_path)
    assert fmu.is_file()
    assert sys.path == path and sys.meta_path == meta_path
    assert not [name for name in set(sys.modules) - modules if name.startswith("qfmi_")]


@pytest.mark.slow
def test_a_non_editable_install_builds_the_fmus_and_flies(tmp_path, monkeypatch):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    # The dependencies are those of the running interpreter (no download): a .pth file puts its
    # site-packages after the new environment's own (.pth files found there are not run, so an
    # editable install of this checkout in it stays inactive).
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                               check=True, capture_output=True, text=True).stdout.strip())
    (site / "dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")
    # Built as pip builds it for a user: in an isolated build environment (setuptools and wheel
    # from the package index), not editable, from a copy of the checkout without build/ (where
    # setuptools' build/lib of an earlier build would add files the configuration leaves out).
    source = tmp_path / "source"
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(".git", ".venv", "build", "runs", "*.egg-info",
                                                                "__pycache__", ".pytest_cache"))
    install = subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps",
                              str(source)], capture_output=True, text=True)
    assert install.returncode == 0, install.stderr

    where = tmp_path / "elsewhere"
    where.mkdir()
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache"), "SOURCE_DATE_EPOCH": EPOCH}
    env.pop("PYTHONPATH", None)
    located = subprocess.run([str(python), "-c", "import orchestrator, build_fmus; "
                              "print(orchestrator.__file__); print(build_fmus.FMUS_DIR)"],
                             cwd=where, env=env, check=True, capture_output=True, text=True).stdout.split()
    assert all(Path(p).is_relative_to(venv) for p in located), located

    # the default flies native FMUs, built from the installed C sources into the user cache;
    # --pythonfmu the pythonfmu FMUs (compared byte for byte with the checkout's build below)
    for option, folder, tool in (([], "fmus-native", "(native C)"), (["--pythonfmu"], "fmus", "(pythonfmu")):
        out = tmp_path / f"run-{folder}"
        run = subprocess.run([str(venv / "bin" / "quadrotor-fmi"), "run", "paper-ideal", "--stop-time", "1",
                              "--out", str(out), *option], cwd=where, env=env, capture_output=True, text=True)
        assert run.returncode == 0, run.stderr
        with open(out / "results.csv", newline="") as stream:
            rows = list(csv.DictReader(stream))
        assert float(rows[-1]["time"]) == pytest.approx(1.0)
        files = json.loads((out / "metrics.json").read_text())["fmu_files"]
        assert all(tool in entry["generation_tool"] for entry in files.values()), files
        assert {p.stem for p in (tmp_path / "cache" / "quadrotor-fmi" / folder).glob("*.fmu")} >= {
            "Quadrotor", "Controller", "Trajectory"}

    built = tmp_path / "cache" / "quadrotor-fmi" / "fmus"
    names = sorted(path.stem for path in built.glob("*.fmu"))
    assert set(names) >= {"Quadrotor", "Controller", "Trajectory"}
    assert not (where / "build").exists()
    monkeypatch.setenv("SOURCE_DATE_EPOCH", EPOCH)
    from_checkout = {path.stem: path for path in build_fmus.build(names, tmp_path / "checkout")}
    for name in names:
        assert (built / f"{name}.fmu").read_bytes() == from_checkout[name].read_bytes(), name
