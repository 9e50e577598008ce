"""The native FMUs (build_fmus.py --native): their interface, bytes, binaries and hosts.

- the modelDescription.xml equals the pythonfmu FMU's, element by element and attribute by
  attribute, except what must differ (GUID, generationTool, the FMI 2.0 SourceFiles);
- rebuilds are byte-identical;
- the binaries need no libpython (their ELF dynamic section, read here without binutils);
- fmpy compiles the shipped sources/ into a binary that flies as the shipped one does;
- they load without any preload in the project's C host (tests/c_host), and in libcosim,
  ecos and fmpy.ssp (the cross-check command), with the same numbers as the replica of
  each tool's calling order.
"""
from __future__ import annotations

import os
import platform
import re
import shutil
import struct
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import fmpy
import pytest

import build_fmus
from fmu_runner import run
from orchestrator.fmubuild.native import NoCompilerError, build_native_fmu, find_compiler

NAMES = list(build_fmus.FMU_NAMES)
HOST_SOURCE = Path(__file__).resolve().parent / "c_host" / "fmi2_host.c"
ROOT = Path(__file__).resolve().parents[1]


def _compiler():
    try:
        return find_compiler()
    except NoCompilerError as error:
        pytest.skip(str(error))


@pytest.fixture(scope="module")
def native_fmus(built_fmus) -> dict:
    """{(name, fmi): native FMU} (build/fmus-native, build/fmus3-native: conftest.project_fmus)."""
    _compiler()
    return {(path.stem, fmi): path for fmi in (2, 3) for path in built_fmus(fmi, native=True, names=NAMES).values()}


@pytest.fixture(scope="module")
def python_fmus3(built_fmus) -> dict:
    return {path.stem: path for path in built_fmus(3, names=NAMES).values()}


def _description(fmu: Path) -> ET.Element:
    with zipfile.ZipFile(fmu) as archive:
        return ET.fromstring(archive.read("modelDescription.xml"))


def _comparable(root: ET.Element) -> str:
    """The document without what the native build changes on purpose, and the build's date (the commit
    time at which each FMU was built: build/fmus and build/fmus-native may be built at different commits;
    test_native_rebuilds_are_byte_identical checks the date of a native build)."""
    for key in ("guid", "instantiationToken", "generationTool", "generationDateAndTime"):
        root.attrib.pop(key, None)
    cosimulation = root.find("CoSimulation")
    for files in cosimulation.findall("SourceFiles"):
        cosimulation.remove(files)
    if not len(cosimulation):
        cosimulation.text = None
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


@pytest.mark.parametrize("fmi", [2, 3])
def test_the_native_interface_is_the_pythonfmu_one(native_fmus, real_fmus, python_fmus3, fmi):
    for name in NAMES:
        python = (real_fmus if fmi == 2 else python_fmus3)[name]
        native = native_fmus[name, fmi]
        expected, got = _description(python), _description(native)
        cosimulation = got.find("CoSimulation")
        flags = ("canGetAndSetFMUstate", "canSerializeFMUstate") if fmi == 2 else \
            ("canGetAndSetFMUState", "canSerializeFMUState")
        assert all(cosimulation.get(flag) == "true" for flag in flags), name
        assert cosimulation.get("needsExecutionTool") == "false"
        assert "native C" in got.get("generationTool") and "pythonfmu" not in got.get("generationTool")
        with zipfile.ZipFile(native) as archive:
            members = archive.namelist()
            build = ET.fromstring(archive.read("sources/buildDescription.xml"))
        listed = [f.get("name") for f in build.iter("SourceFile")]
        assert listed == sorted(m[len("sources/"):] for m in members if m.startswith("sources/") and m.endswith(".c"))
        assert f"{name}.c" in listed and f"fmi{fmi}_layer.c" in listed and "qfmi_core.c" in listed
        if fmi == 2:
            assert [f.get("name") for f in cosimulation.iter("File")] == listed
        assert not any(m.startswith("resources/") for m in members), "a native FMU ships no Python"
        # every element and attribute of the interface: variables, units, bounds, starts, structure
        assert _comparable(got) == _comparable(expected), name
        assert len(expected.find("ModelVariables")) > 3


def test_native_rebuilds_are_byte_identical(tmp_path, monkeypatch):
    _compiler()
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    for fmi in (2, 3):
        first = build_native_fmu(build_fmus.FMU_NAMES["Sensor"], tmp_path / f"a{fmi}", fmi=fmi)
        second = build_native_fmu(build_fmus.FMU_NAMES["Sensor"], tmp_path / f"b{fmi}", fmi=fmi)
        assert first.read_bytes() == second.read_bytes()
    assert "2023-11-14T22:13:20Z" in _description(first).get("generationDateAndTime")


def needed_libraries(elf: bytes) -> list[str]:
    """DT_NEEDED entries of a 64-bit little-endian ELF shared object, read from its bytes.

    Parameters
    ----------
    elf : bytes
        The file.

    Returns
    -------
    list of str
        The names of the libraries its dynamic section needs.
    """
    assert elf[:4] == b"\x7fELF" and elf[4] == 2 and elf[5] == 1, "not a 64-bit little-endian ELF file"
    phoff, = struct.unpack_from("<Q", elf, 0x20)
    phentsize, phnum = struct.unpack_from("<HH", elf, 0x36)
    loads, dynamic = [], None
    for i in range(phnum):
        p_type, _, p_offset, p_vaddr, _, p_filesz, _, _ = struct.unpack_from("<IIQQQQQQ", elf, phoff + i * phentsize)
        if p_type == 1:
            loads.append((p_vaddr, p_offset, p_filesz))
        elif p_type == 2:
            dynamic = (p_offset, p_filesz)
    assert dynamic is not None, "no dynamic section"
    entries = [struct.unpack_from("<qQ", elf, dynamic[0] + k) for k in range(0, dynamic[1], 16)]
    strtab = next(value for tag, value in entries if tag == 5)
    offset = next(o + strtab - v for v, o, size in loads if v <= strtab < v + size)
    names = []
    for tag, value in entries:
        if tag == 1:
            end = elf.index(b"\0", offset + value)
            names.append(elf[offset + value:end].decode())
    return names


def test_the_native_binaries_need_no_libpython(native_fmus, real_fmus):
    if platform.system() != "Linux":
        pytest.skip("the ELF check is for Linux binaries")
    for (name, fmi), fmu in native_fmus.items():
        with zipfile.ZipFile(fmu) as archive:
            binaries = [m for m in archive.namelist() if m.startswith("binaries/")]
            assert binaries == [f"binaries/{'linux64' if fmi == 2 else 'x86_64-linux'}/{name}.so"] or \
                platform.machine() != "x86_64"
            needed = needed_libraries(archive.read(binaries[0]))
        assert needed and all(re.fullmatch(r"lib(c|m)\.so\.\d+", lib) for lib in needed), (name, fmi, needed)
    # the parser reads what readelf reads: the pythonfmu binary names libstdc++
    with zipfile.ZipFile(real_fmus["Quadrotor"]) as archive:
        assert any("libstdc++" in lib for lib in needed_libraries(archive.read("binaries/linux64/Quadrotor.so")))


@pytest.mark.parametrize("name, fmi", [("Quadrotor", 2), ("Sensor", 3)])
def test_fmpy_compiles_the_shipped_sources_into_a_binary_that_flies(native_fmus, tmp_path, name, fmi):
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed (fmpy.build compiles with it)")
    from fmpy.build import build_platform_binary

    fmu = native_fmus[name, fmi]
    rebuilt = tmp_path / "rebuilt"
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(rebuilt)
    shutil.rmtree(rebuilt / "binaries")
    (tmp_path / "cmake").mkdir()
    build_platform_binary(rebuilt, build_dir=tmp_path / "cmake")
    library = next((rebuilt / "binaries").rglob(f"{name}.*"))
    assert library.stat().st_size > 0
    repacked = tmp_path / f"{name}.fmu"
    with zipfile.ZipFile(repacked, "w") as archive:
        for path in sorted(rebuilt.rglob("*")):
            if path.is_file():
                archive.write(path, path.relative_to(rebuilt).as_posix())
    start = {"f1": 0.45, "f2": 0.4, "f3": 0.41, "f4": 0.39} if name == "Quadrotor" else \
        {"x_in": 0.5, "vz_in": -0.25, "noise_v": 0.01, "seed": 3}
    outputs = ["x", "y", "z", "vz"]
    rows = [run(path, 1e-3, 200, outputs, start=start) for path in (fmu, repacked)]
    assert rows[0] == rows[1]
    assert len(rows[0]) == 201 and any(row[1:] != rows[0][1:] for row in rows[0])


def _host(tmp_path: Path) -> Path:
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not installed: the C host cannot be compiled")
    headers = Path(fmpy.__file__).resolve().parent / "c-code"
    binary = tmp_path / "fmi2_host"
    result = subprocess.run([gcc, "-std=c99", "-O2", "-Wall", f"-I{headers}", "-o", str(binary), str(HOST_SOURCE),
                             "-ldl"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return binary


def test_the_native_fmus_fly_in_the_c_host_without_any_preload(native_fmus, real_fmus, tmp_path):
    """No LD_PRELOAD, no PYTHON* variables: the plain C process runs the native Quadrotor, and
    its numbers equal fmpy's on the native FMU and on the pythonfmu FMU, bit for bit."""
    from quadmodel.parameters import STATE_NAMES

    host = _host(tmp_path)
    fmu = native_fmus["Quadrotor", 2]
    folder = tmp_path / "Quadrotor"
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(folder)
    md = fmpy.read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    start = {"f1": 0.45, "f2": 0.4, "f3": 0.41, "f4": 0.39, "vx0": 0.2, "phi0": 0.05, "wz0": 0.3, "z0": 1.0}
    args = [str(host)]
    for name, value in start.items():
        args += ["-p", f"{vr[name]}={value!r}"]
    args += ["-o", ",".join(str(vr[name]) for name in STATE_NAMES), str(folder), "Quadrotor", md.guid, "0.001",
             "500"]
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON") and k != "LD_PRELOAD"}
    result = subprocess.run(args, capture_output=True, text=True, timeout=120, env=env)
    assert result.returncode == 0, result.stderr
    rows = [[float(x) for x in line.split(",")] for line in result.stdout.splitlines()[1:]]
    assert len(rows) == 501 and rows[-1][3] != 1.0
    assert rows == run(fmu, 1e-3, 500, STATE_NAMES, start=start)
    assert rows == run(real_fmus["Quadrotor"], 1e-3, 500, STATE_NAMES, start=start)


def test_the_native_fmus_run_in_libcosim_ecos_and_fmpy_ssp(tmp_path):
    """The cross-check command on the native FMUs: each tool loads them (no preload) and its
    positions equal the replica of its calling order exactly."""
    _compiler()
    for module in ("libcosimpy", "ecospy"):
        pytest.importorskip(module)
    result = subprocess.run([sys.executable, "-m", "orchestrator", "cross-check", "paper-ideal", "--native",
                             "--stop-time", "0.2", "--tool", "all", "-q"], capture_output=True, text=True,
                            timeout=600, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    replicas = re.findall(r"^  (libcosim|ecos|fmpy-ssp) vs plain Jacobi[^:]*: (\S+) m$", result.stdout, re.M)
    assert sorted(tool for tool, _ in replicas) == ["ecos", "fmpy-ssp", "libcosim"], result.stdout
    assert all(float(value) == 0.0 for _, value in replicas), result.stdout
