"""SSP 1.0 export and import (orchestrator.ssp): schema-valid archives, the round trip
TOML -> .ssp -> run equal bit for bit, and SSDs from elsewhere validated like TOML scenarios."""
import datetime
import re
import subprocess
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from orchestrator import ConfigurationError, load_system, run
import orchestrator.ssp
from orchestrator.cli import main
from orchestrator.ssp import NS, SSD_NAME, export_ssp, extract_ssp, validate_ssp

STOP = 1.0      # s; 1000 master steps keep the round trips fast


@pytest.fixture(scope="module")
def fmu_dir(real_fmus) -> Path:
    return Path(next(iter(real_fmus.values()))).parent


@pytest.fixture(scope="module")
def ideal(fmu_dir):
    return load_system("paper-ideal", stop_time=STOP, fmu_dirs=[fmu_dir],
                       parameters={"controller.eps1": 0.7})


@pytest.fixture(scope="module")
def archive(ideal, tmp_path_factory) -> Path:
    return export_ssp(ideal, tmp_path_factory.mktemp("ssp") / "paper-ideal.ssp")


def _ssd(archive: Path) -> etree._Element:
    with zipfile.ZipFile(archive) as z:
        return etree.fromstring(z.read(SSD_NAME))


def _write_ssd(folder: Path, root: etree._Element) -> Path:
    path = folder / SSD_NAME
    path.write_bytes(etree.tostring(root, xml_declaration=True, encoding="UTF-8"))
    return path


@pytest.fixture
def unpacked(archive, tmp_path) -> tuple[Path, etree._Element]:
    """The archive extracted into tmp_path (an SSD next to its resources/) and its parsed SSD."""
    with zipfile.ZipFile(archive) as z:
        z.extractall(tmp_path)
    return tmp_path, etree.parse(str(tmp_path / SSD_NAME)).getroot()


# --------------------------------------------------------------------------- export

def test_archive_validates_against_the_ssp_schema(archive, ideal, tmp_path):
    assert validate_ssp(archive) == []
    with_files = export_ssp(ideal, tmp_path / "ssv.ssp", parameter_values="ssv")
    assert validate_ssp(with_files) == []
    with zipfile.ZipFile(with_files) as z:
        assert {"resources/controller.ssv", "resources/trajectory.ssv"} <= set(z.namelist())


def test_archive_content(archive, ideal):
    with zipfile.ZipFile(archive) as z:
        names = set(z.namelist())
        assert names == {SSD_NAME, "resources/Trajectory.fmu", "resources/Controller.fmu", "resources/Quadrotor.fmu"}
        for inst in ideal.instances.values():
            assert z.read(f"resources/{inst.fmu.name}") == inst.fmu.read_bytes()
    root = _ssd(archive)
    assert root.get("version") == "1.0" and root.get("name") == "paper-ideal"
    components = root.findall("ssd:System/ssd:Elements/ssd:Component", NS)
    assert [c.get("name") for c in components] == ["trajectory", "controller", "plant"]
    plant = components[2]
    assert plant.get("source") == "resources/Quadrotor.fmu"
    assert plant.get("type") == "application/x-fmu-sharedlibrary"
    kinds = {c.get("name"): c.get("kind") for c in plant.iterfind("ssd:Connectors/ssd:Connector", NS)}
    assert kinds["f1"] == "input" and kinds["x"] == "output" and kinds["m"] == "parameter"
    f1 = plant.find("ssd:Connectors/ssd:Connector[@name='f1']/ssc:Real", NS)
    assert f1.get("unit") == "N"
    newton = root.find("ssd:Units/ssc:Unit[@name='N']/ssc:BaseUnit", NS)
    assert dict(newton.attrib) == {"kg": "1", "m": "1", "s": "-2"}
    connections = root.findall("ssd:System/ssd:Connections/ssd:Connection", NS)
    assert len(connections) == len(ideal.connections) == 34
    values = {p.get("name"): p[0].get("value") for p in
              root.iterfind(".//ssd:Component[@name='controller']//ssv:Parameter", NS)}
    assert values == {"eps1": "0.7", "eps2": "0.5"}            # the --set override is in the archive
    experiment = root.find("ssd:DefaultExperiment", NS)
    assert (experiment.get("startTime"), experiment.get("stopTime")) == ("0.0", "1.0")
    ours = experiment.find(".//{urn:quadrotor-fmi:ssp:experiment:1}Experiment")
    assert ours.get("step") == "0.001" and ours.get("algorithm") == "predictor-corrector"
    assert ours.get("correctorIterations") == "0" and ours.get("predictor") is None   # the default predictor
    osp = experiment.find(".//{http://opensimulationplatform.com/SSP/OSPAnnotations}FixedStepAlgorithm")
    assert osp.get("baseStepSize") == "0.001"


def _utc(seconds: int) -> str:
    return datetime.datetime.fromtimestamp(seconds, tz=datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def test_two_exports_are_byte_identical_and_dated_like_the_fmus(ideal, tmp_path, monkeypatch):
    import build_fmus

    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    fmu = build_fmus.build(["Saturation"], tmp_path / "fmus")[0]
    with zipfile.ZipFile(fmu) as z:
        fmu_date = etree.fromstring(z.read("modelDescription.xml")).get("generationDateAndTime")
    clock = [1.9e9]
    monkeypatch.setattr(time, "time", lambda: clock[0])     # what a zip member's time stamp would take
    first = export_ssp(ideal, tmp_path / "first.ssp")
    clock[0] += 3600.0                                        # an hour later
    second = export_ssp(ideal, tmp_path / "second.ssp")
    assert first.read_bytes() == second.read_bytes()
    assert _ssd(first).get("generationDateAndTime") == fmu_date == _utc(1700000000)


def test_an_export_is_dated_by_the_commit_not_by_the_clock(ideal, tmp_path, monkeypatch):
    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)
    package = Path(orchestrator.ssp.__file__).resolve().parent
    git = subprocess.run(["git", "-C", str(package), "log", "-1", "--format=%ct", "HEAD"],
                         capture_output=True, text=True, check=False)
    seconds = int(git.stdout) if git.returncode == 0 and git.stdout.strip().isdigit() else 946684800
    archive = export_ssp(ideal, tmp_path / "dated.ssp")
    assert _ssd(archive).get("generationDateAndTime") == _utc(seconds)


# --------------------------------------------------------------------------- round trip

def test_round_trip_is_bit_identical(archive, ideal):
    system = load_system(archive)
    assert system.name == "paper-ideal" and system.file == archive
    assert [str(c) for c in system.connections] == [str(c) for c in ideal.connections]
    assert system.parameter_values == ideal.parameter_values
    assert system.experiment == ideal.experiment
    direct, via_ssp = run(ideal), run(system)
    assert direct.columns == via_ssp.columns
    assert np.array_equal(direct.time, via_ssp.time)
    assert np.array_equal(direct.data, via_ssp.data)


def test_ssd_next_to_its_resources_runs(unpacked, ideal):
    folder, _ = unpacked
    system = load_system(folder / SSD_NAME, stop_time=0.1)
    assert system.parameter_values == ideal.parameter_values
    assert run(system)["plant.z"].shape == (11,)


def test_overrides_apply_to_an_ssp(archive):
    system = load_system(archive, parameters=["controller.eps1=0.4"], step=5e-4, algorithm="jacobi")
    assert system.instances["controller"].parameters["eps1"] == 0.4
    assert (system.experiment.step, system.experiment.algorithm) == (5e-4, "jacobi")


def test_extraction_is_cached_by_content(fmu_dir, archive, tmp_path):
    """The same archive extracts once; a different archive written to the same path gets its own
    folder, and loading it back gives the new content (a cache keyed by path would hand back the
    stale extraction)."""
    assert extract_ssp(archive) == extract_ssp(archive)
    assert (extract_ssp(archive) / SSD_NAME).is_file()
    path = tmp_path / "same-name.ssp"
    path.write_bytes(archive.read_bytes())
    first = extract_ssp(path)
    assert first == extract_ssp(archive)
    changed = load_system("paper-ideal", stop_time=STOP, fmu_dirs=[fmu_dir], parameters={"controller.eps1": 0.35})
    export_ssp(changed, path)
    second = extract_ssp(path)
    assert second != first
    assert (second / SSD_NAME).read_bytes() != (first / SSD_NAME).read_bytes()
    assert load_system(path).instances["controller"].parameters["eps1"] == 0.35
    assert load_system(archive).instances["controller"].parameters["eps1"] == 0.7


def test_extraction_refuses_members_outside_the_archive(archive, tmp_path):
    for member in ("../escaped.txt", "resources/../../escaped.txt", "/tmp/escaped.txt"):
        evil = tmp_path / "evil.ssp"
        with zipfile.ZipFile(archive) as source, zipfile.ZipFile(evil, "w") as z:
            for name in source.namelist():
                z.writestr(name, source.read(name))
            z.writestr(member, b"outside")
        with pytest.raises(ValueError, match=f"archive member '{re.escape(member)}' points outside the archive"):
            extract_ssp(evil)
        assert not (tmp_path / "escaped.txt").exists() and not (tmp_path.parent / "escaped.txt").exists()


def test_fmus_with_the_same_file_name_get_distinct_resources(tmp_path):
    """Two instances whose FMUs are different files with the same name: both archived, each
    instance bound to its own, and the round trip loads each from its own file."""
    import c_test_fmus
    from fixtures.fmus import write_scenario

    first = c_test_fmus.build("Passthrough", 2, tmp_path / "one")
    second = c_test_fmus.build("Passthrough", 2, tmp_path / "two")
    assert first.name == second.name and first != second
    toml = write_scenario(tmp_path, [("a", first, {}), ("b", second, {})], name="twins")
    out = export_ssp(load_system(toml), tmp_path / "twins.ssp")
    assert validate_ssp(out) == []
    root = _ssd(out)
    sources = {c.get("name"): c.get("source") for c in root.iterfind(".//ssd:Component", NS)}
    assert len(set(sources.values())) == 2, sources
    with zipfile.ZipFile(out) as z:
        names = z.namelist()
        assert len(names) == len(set(names))
        assert {s for s in sources.values()} <= set(names)
    loaded = load_system(out)
    a, b = Path(loaded.instances["a"].fmu), Path(loaded.instances["b"].fmu)
    assert a != b and a.is_file() and b.is_file()


def test_boolean_and_string_values_round_trip(tmp_path):
    """Boolean and String start values go out as ssv:Boolean / ssv:String and come back equal."""
    import c_test_fmus
    from fixtures.fmus import write_scenario

    fmu = c_test_fmus.build("Passthrough", 2, tmp_path)
    for flag, text in ((True, " h\u00e9llo, <world> & \"quotes\" "), (False, "")):
        toml = write_scenario(tmp_path, [("p", fmu, {}, {"Boolean_in": flag, "String_in": text})], name="typed")
        system = load_system(toml)
        for parameter_values in ("inline", "ssv"):
            out = export_ssp(system, tmp_path / f"typed-{parameter_values}.ssp", parameter_values=parameter_values)
            assert validate_ssp(out) == []
            with zipfile.ZipFile(out) as z:
                xml = b"".join(z.read(n) for n in z.namelist() if n.endswith((".ssd", ".ssv")))
            assert f'<ssv:Boolean value="{"true" if flag else "false"}"/>'.encode() in xml
            assert b"<ssv:String " in xml
            start = load_system(out).instances["p"].start_values
            assert start["Boolean_in"] is flag
            assert start["String_in"] == text


def test_referenced_ssv_and_system_level_bindings(ideal, unpacked):
    folder, root = unpacked
    controller = root.find(".//ssd:Component[@name='controller']", NS)
    controller.remove(controller.find("ssd:ParameterBindings", NS))
    (folder / "gains.ssv").write_bytes(b"""<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="g">
  <ssv:Parameters>
    <ssv:Parameter name="eps1"><ssv:Real value="0.3"/></ssv:Parameter>
    <ssv:Parameter name="eps2"><ssv:Real value="0.2"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>""")
    bindings = etree.SubElement(controller, f"{{{NS['ssd']}}}ParameterBindings")
    etree.SubElement(bindings, f"{{{NS['ssd']}}}ParameterBinding", source="gains.ssv")
    # a system-level binding names <component>.<variable> and takes priority
    system_el = root.find("ssd:System", NS)
    sys_bindings = etree.Element(f"{{{NS['ssd']}}}ParameterBindings")
    system_el.insert(0, sys_bindings)           # TElement's children come before Elements
    binding = etree.SubElement(sys_bindings, f"{{{NS['ssd']}}}ParameterBinding")
    values = etree.SubElement(binding, f"{{{NS['ssd']}}}ParameterValues")
    values.append(etree.fromstring(
        f'<ssv:ParameterSet xmlns:ssv="{NS["ssv"]}" version="1.0" name="s"><ssv:Parameters>'
        '<ssv:Parameter name="controller.eps2"><ssv:Real value="0.25"/></ssv:Parameter>'
        '</ssv:Parameters></ssv:ParameterSet>'))
    path = _write_ssd(folder, root)
    assert validate_ssp(path) == []
    system = load_system(path)
    assert system.instances["controller"].parameters == {"eps1": 0.3, "eps2": 0.25}


def test_connection_direction_follows_the_connector_kinds(unpacked):
    folder, root = unpacked
    c = root.find("ssd:System/ssd:Connections/ssd:Connection[@endConnector='f1']", NS)
    start, start_c, end, end_c = (c.get(k) for k in ("startElement", "startConnector", "endElement", "endConnector"))
    c.attrib.update({"startElement": end, "startConnector": end_c, "endElement": start, "endConnector": start_c})
    system = load_system(_write_ssd(folder, root))
    assert "controller.f1 -> plant.f1" in [str(x) for x in system.connections]


# --------------------------------------------------------------------------- problems

def _problems(path) -> str:
    with pytest.raises(ConfigurationError) as info:
        load_system(path)
    return str(info.value)


def test_problems_name_the_file_the_line_and_the_element(unpacked):
    folder, root = unpacked
    system_el = root.find("ssd:System", NS)
    plant = root.find(".//ssd:Component[@name='plant']", NS)
    plant.find("ssd:Connectors/ssd:Connector[@name='x']", NS).set("kind", "input")
    plant.find("ssd:Connectors/ssd:Connector[@name='f2']/ssc:Real", NS).set("unit", "kg")
    c = system_el.find("ssd:Connections/ssd:Connection[@endConnector='x']", NS)
    c.set("endConnector", "xx")
    parameter = root.find(".//ssd:Component[@name='controller']//ssv:Parameter[@name='eps1']", NS)
    parameter.set("name", "eps3")
    text = _problems(_write_ssd(folder, root))
    assert "problems in SystemStructure.ssd" in text
    assert "<Connector 'x'>: kind 'input', but Quadrotor.fmu declares 'x' with causality output" in text
    assert "unit 'kg', but Quadrotor.fmu declares 'f2' in 'N'" in text
    assert "element 'controller' declares no connector 'xx'" in text
    assert "SystemStructure.ssd:" in text                     # with the line
    assert "controller.eps3: unknown variable (Controller.fmu has no 'eps3'" in text


def test_unsupported_features_are_reported(unpacked):
    folder, root = unpacked
    system_el = root.find("ssd:System", NS)
    elements = system_el.find("ssd:Elements", NS)
    etree.SubElement(elements, f"{{{NS['ssd']}}}System", name="inner")
    c = system_el.find("ssd:Connections/ssd:Connection", NS)
    transformation = etree.SubElement(c, f"{{{NS['ssc']}}}LinearTransformation", factor="2")
    c.insert(0, transformation)
    root.find(".//ssd:Component[@name='trajectory']", NS).set("source", "resources/Missing.fmu")
    text = _problems(_write_ssd(folder, root))
    assert "<System 'inner'>: nested systems are not supported" in text
    assert "connection transformations are not supported" in text
    assert "<Component 'trajectory'>: source 'resources/Missing.fmu' not found" in text


def test_schema_violations_and_bad_archives(unpacked, tmp_path):
    folder, root = unpacked
    root.find("ssd:System/ssd:Connections/ssd:Connection", NS).attrib.pop("endConnector")
    text = _problems(_write_ssd(folder, root))
    assert "does not validate against SSP 1.0" in text and "endConnector" in text
    not_zip = tmp_path / "broken.ssp"
    not_zip.write_text("not a zip")
    assert "not an SSP archive" in _problems(not_zip)
    empty = tmp_path / "empty.ssp"
    with zipfile.ZipFile(empty, "w") as z:
        z.writestr("readme.txt", "x")
    assert f"the archive holds no {SSD_NAME}" in _problems(empty)


# --------------------------------------------------------------------------- command line

def test_cli_export_and_run(fmu_dir, tmp_path, capsys):
    out = tmp_path / "ideal.ssp"
    assert main(["-q", "export-ssp", "paper-ideal", str(out), "--stop-time", "0.2", "--no-build",
                 "--fmu-dir", str(fmu_dir), "--set", "controller.eps1=0.4"]) == 0
    assert validate_ssp(out) == []
    assert load_system(out).instances["controller"].parameters["eps1"] == 0.4
    assert main(["-q", "run", str(out), "--no-build", "--no-plot", "--out", str(tmp_path / "run")]) == 0
    assert (tmp_path / "run" / "results.csv").is_file()
    broken = tmp_path / "broken.ssp"
    with zipfile.ZipFile(out) as source, zipfile.ZipFile(broken, "w") as z:
        for name in source.namelist():
            z.writestr(name, source.read(name) if name != SSD_NAME else b"<not-ssd/>")
    capsys.readouterr()
    assert main(["-q", "run", str(broken), "--no-build", "--no-plot", "--out", str(tmp_path / "r2")]) == 2
    assert "broken.ssp" in capsys.readouterr().err


def test_fmi3_variable_types_map_to_ssp_types():
    from orchestrator.ssp import ssp_type as _ssp_type

    assert [_ssp_type(t) for t in ("Float64", "Float32", "Int32", "UInt8", "Real", "Integer", "Boolean",
                                   "Enumeration", "Binary")] == \
        ["Real", "Real", "Integer", "Integer", "Real", "Integer", "Boolean", "Enumeration", "String"]
