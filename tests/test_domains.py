"""Parameter domains (quadmodel.parameters.DOMAINS, orchestrator/system/domains.py): the FMUs declare
them as FMI min/max, the orchestrator refuses every value outside them before any FMU runs."""
import io
import math
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from fixtures.fmus import build_fixture, write_scenario
from orchestrator import cli
from orchestrator.system import ConfigurationError, load_system
from quadmodel import parameters as P

ROOT = Path(__file__).resolve().parents[1]
TINY = 5e-324                 # math.nextafter(0, 1): the FMI min of "> 0"


def _expected_bounds(domain):
    """The (min, max) an FMU must declare, computed here from the Domain's fields."""
    low = None if domain.low is None else (TINY if domain.low_strict and domain.low == 0 else float(domain.low))
    high = None if domain.high is None else float(domain.high)
    # a strict bound elsewhere (the tilt (-pi/2, pi/2)): the next double inside
    if low is not None and domain.low_strict and domain.low != 0:
        low = math.nextafter(low, math.inf)
    if high is not None and domain.high_strict:
        high = math.nextafter(high, -math.inf)
    return low, high


def _parameters_in_xml(fmu: Path) -> dict:
    """{name: (type tag, min or None, max or None, start)} of every parameter, read with ElementTree."""
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    found = {}
    for element in root.find("ModelVariables"):
        if element.get("causality") != "parameter":
            continue
        typed = element[0] if element.tag == "ScalarVariable" else element
        tag = typed.tag
        number = int if tag in ("Integer", "Int32") else float
        found[element.get("name")] = (tag, None if typed.get("min") is None else number(typed.get("min")),
                                      None if typed.get("max") is None else number(typed.get("max")),
                                      number(typed.get("start")))
    return found


@pytest.fixture(scope="module")
def fmi3_fmus(real_fmus3):
    return real_fmus3


@pytest.mark.parametrize("fmi", [2, 3])
def test_every_parameter_of_every_fmu_declares_its_domain(fmi, real_fmus, fmi3_fmus):
    fmus = real_fmus if fmi == 2 else fmi3_fmus
    assert set(fmus) == set(P.DOMAINS)
    for name, fmu in fmus.items():
        declared = _parameters_in_xml(fmu)
        assert set(declared) == set(P.DOMAINS[name]), name           # every parameter has a domain
        for parameter, (tag, low, high, start) in declared.items():
            domain = P.DOMAINS[name][parameter]
            assert (low, high) == _expected_bounds(domain), (name, parameter)
            assert domain.contains(start), (name, parameter, start)  # the defaults are valid
            assert (tag in ("Integer", "Int32")) == isinstance(start, int)


def test_relations_name_parameters_of_their_fmu():
    for name, relations in P.RELATIONS.items():
        for left, operator, right in relations:
            assert left in P.DOMAINS[name] and right in P.DOMAINS[name] and operator in ("<", "<=")


def test_domain_text_and_contains():
    assert P.POSITIVE.text() == "> 0" and not P.POSITIVE.contains(0.0) and P.POSITIVE.contains(1e-300)
    assert P.NON_NEGATIVE.contains(0.0) and not P.NON_NEGATIVE.contains(-1e-300)
    assert P.SEED_DOMAIN.text() == "[0, 2147483647]" and P.Domain(1, 3).text() == "[1, 3]"
    assert not P.FINITE.contains(math.nan)


def _error(scenario, *overrides, **kwargs):
    with pytest.raises(ConfigurationError) as excinfo:
        load_system(scenario, parameters=list(overrides), **kwargs)
    return excinfo.value


# one test per class of check: range (strict and inclusive), non-finite, integer width,
# integer range, relation, wrong type; each names instance, parameter, value and range

def test_negative_mass_is_refused_before_any_fmu_runs(real_fmus):
    err = _error("paper-ideal", "plant.m=-1", fmu_dirs=[real_fmus["Quadrotor"].parent])
    assert (err.instance, err.variable) == ("plant", "m")
    assert re.search(r"m = -1\.0 kg is out of range: must be > 0", str(err))


@pytest.mark.parametrize("value", ["inf", "-inf", "nan"])
def test_non_finite_values_are_refused(value, real_fmus):
    err = _error("paper-ideal", f"controller.eps2={value}", fmu_dirs=[real_fmus["Quadrotor"].parent])
    assert "controller.eps2" in str(err) and "must be a finite number" in str(err)


def test_every_violation_is_reported_at_once(real_fmus):
    err = _error("practical-rf", "plant.m=-1", "plant.Ixx=0", "wind.period=-5", "sensor.noise_p=-0.1",
                 fmu_dirs=[real_fmus["Quadrotor"].parent])
    assert {(p.instance, p.variable) for p in err.problems} == {
        ("plant", "m"), ("plant", "Ixx"), ("wind", "period"), ("sensor", "noise_p")}
    assert "must be >= 0" in str(err) and "--set sensor.noise_p=-0.1" in str(err)


@pytest.mark.parametrize("seed", [2**32, 2**31, -1])
def test_seed_beyond_the_generator_range_is_refused(seed, real_fmus):
    err = _error("practical-rf", f"sensor.seed={seed}", fmu_dirs=[real_fmus["Quadrotor"].parent])
    assert (err.instance, err.variable) == ("sensor", "seed") and str(seed) in str(err)


def test_largest_seed_is_accepted(real_fmus):
    system = load_system("practical-rf", parameters=[f"sensor.seed={2**31 - 1}"],
                         fmu_dirs=[real_fmus["Quadrotor"].parent])
    assert system.instances["sensor"].parameters["seed"] == 2**31 - 1


def test_integer_outside_its_min_max_is_refused(real_fmus):
    err = _error("paper-ideal", "trajectory.kind=7", fmu_dirs=[real_fmus["Quadrotor"].parent])
    assert "kind = 7" in str(err) and "in [1, 3]" in str(err)


def test_relation_between_parameters_is_checked(real_fmus):
    err = _error("practical-rf", "saturation.f_min=2", fmu_dirs=[real_fmus["Quadrotor"].parent])
    assert (err.instance, err.variable) == ("saturation", "f_min")
    assert "f_min <= f_max" in str(err) and "f_min = 2.0" in str(err)
    load_system("practical-rf", parameters=["saturation.f_min=1"], fmu_dirs=[real_fmus["Quadrotor"].parent])


def test_a_string_in_a_scenario_file_is_refused_like_a_string_stop_time(tmp_path, real_fmus):
    path = tmp_path / "quoted.toml"
    path.write_text('base = "paper-ideal"\n[[instance]]\nname = "controller"\n[instance.parameters]\neps1 = "0.4"\n')
    err = _error(path, fmu_dirs=[real_fmus["Quadrotor"].parent])
    assert (err.instance, err.variable) == ("controller", "eps1") and "got the string '0.4'" in str(err)
    path.write_text('base = "paper-ideal"\n[experiment]\nstop_time = "300"\n')
    assert "stop_time" in str(_error(path, fmu_dirs=[real_fmus["Quadrotor"].parent]))


def test_a_string_grid_value_in_a_scenario_file_is_refused(tmp_path, real_fmus):
    path = tmp_path / "grid.toml"
    path.write_text('base = "paper-ideal"\n[sweep]\ngrid = {"controller.eps1" = ["0.4"]}\n')
    err = _error(path, fmu_dirs=[real_fmus["Quadrotor"].parent])
    assert "controller.eps1" in str(err) and "string" in str(err)


def _with_bounds(fmu: Path, dest: Path, variable: str, low: str, high: str) -> Path:
    """A copy of ``fmu`` whose modelDescription gives ``variable`` these min/max (a foreign FMU)."""
    with zipfile.ZipFile(fmu) as z:
        entries = {info.filename: z.read(info) for info in z.infolist()}
    root = ET.fromstring(entries["modelDescription.xml"])
    for v in root.find("ModelVariables"):
        if v.get("name") == variable:
            v[0].set("min", low)
            v[0].set("max", high)
    entries["modelDescription.xml"] = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as z:
        for name, data in entries.items():
            z.writestr(name, data)
    dest.write_bytes(buffer.getvalue())
    return dest


def test_foreign_fmu_min_max_are_checked_too(tmp_path):
    gain = _with_bounds(build_fixture("FxGain"), tmp_path / "FxGain.fmu", "k", "-1", "10")
    integ = build_fixture("FxIntegrator")
    path = write_scenario(tmp_path, [("integ", integ, {"x0": 1.0}), ("gain", gain, {"k": 20.0})],
                          ["integ.x -> gain.u", "gain.y -> integ.u"], name="foreign",
                          experiment={"stop_time": 0.1, "step": 0.01})
    err = _error(path)
    assert (err.instance, err.variable) == ("gain", "k") and "k = 20.0" in str(err) and "in [-1, 10]" in str(err)
    load_system(path, parameters={"gain.k": 10.0})                   # max itself is valid


def test_non_finite_input_start_value_is_refused(tmp_path):
    integ, gain = build_fixture("FxIntegrator"), build_fixture("FxGain")
    path = write_scenario(tmp_path, [("integ", integ, {"x0": 1.0}, {"u": math.nan}), ("gain", gain, {"k": 1.0})],
                          ["integ.x -> gain.u"], name="start", experiment={"stop_time": 0.1, "step": 0.01})
    err = _error(path)
    assert (err.instance, err.variable) == ("integ", "u") and "start value" in str(err) and "finite" in str(err)


def test_cli_exit_2_and_one_line_per_violation(real_fmus, capsys):
    code = cli.main(["run", "paper-ideal", "--no-build", "--no-plot", "--fmu-dir", str(real_fmus["Quadrotor"].parent),
                     "--set", "plant.m=-1", "--set", "controller.eps2=inf", "--stop-time", "0.1"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "plant.m" in err and "controller.eps2" in err


def test_the_fmu_itself_reports_a_bad_mass_without_a_traceback(real_fmus):
    """For a host that does not validate: the Quadrotor FMU refuses m = -1 in one line."""
    from orchestrator.master.runner import SimulationError, run

    system = load_system("paper-ideal", stop_time=0.01, fmu_dirs=[real_fmus["Quadrotor"].parent])
    system.instances["plant"].parameters["m"] = -1.0
    with pytest.raises(SimulationError) as excinfo:
        run(system)
    message = excinfo.value.fmu_message
    assert "Traceback" not in message and "mass and inertias must be positive" in message


def test_the_fmu_itself_refuses_an_infinite_mass(real_fmus):
    from orchestrator.master.runner import SimulationError, run

    system = load_system("paper-ideal", stop_time=0.01, fmu_dirs=[real_fmus["Quadrotor"].parent])
    system.instances["plant"].parameters["m"] = math.inf
    system.instances["controller"].parameters["m"] = math.inf
    with pytest.raises(SimulationError) as excinfo:
        run(system)
    assert "Traceback" not in excinfo.value.fmu_message and "finite" in excinfo.value.fmu_message


# --------------------------------------------------------------------------- property test

from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402

_VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-2**70, 2**70),
                    st.text(max_size=8), st.booleans(), st.none(), st.lists(st.integers(), max_size=2),
                    st.sampled_from(["inf", "-inf", "nan", "1e400", "0.4", "-1", " "]))
_PARAMETERS = st.sampled_from(["plant.m", "plant.x0", "controller.eps1", "controller.eps2", "trajectory.kind",
                               "controller.nope", "ghost.m", "plant", "controller.x", "plant.x"])
_SIGNALS = st.sampled_from(["trajectory.x_d", "controller.f1", "plant.x", "plant.f1", "controller.x_d",
                            "ghost.y", "plant", "controller.m"])


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(overrides=st.dictionaries(_PARAMETERS, _VALUES, max_size=4),
       connections=st.one_of(st.none(), st.lists(st.tuples(_SIGNALS, _SIGNALS), max_size=4)))
def test_the_validator_never_raises_anything_but_a_configuration_error(overrides, connections, real_fmus, tmp_path):
    """Random values (inf, nan, huge, negative, wrong types) and random connection lists: either a
    valid System or a ConfigurationError whose every problem is one line; never another exception."""
    scenario = "paper-ideal"
    if connections is not None:
        path = tmp_path / "random.toml"
        lines = ", ".join(f'"{a} -> {b}"' for a, b in connections)
        path.write_text(f'base = "paper-ideal"\nconnections = [{lines}]\n')
        scenario = path
    try:
        load_system(scenario, parameters=overrides, fmu_dirs=[real_fmus["Quadrotor"].parent])
    except ConfigurationError as exc:
        assert exc.problems and all("\n" not in p.message and "Traceback" not in p.message for p in exc.problems)


def test_the_documentation_table_is_the_data():
    text = (ROOT / "docs" / "reliability.md").read_text()
    rows = re.findall(r"^\| (\w+) \| (\w+) \| ([^|]+) \|$", text, flags=re.M)
    documented = {(fmu, name): values.strip() for fmu, name, values in rows if fmu in P.DOMAINS}
    assert documented == {(fmu, name): d.text() for fmu, table in P.DOMAINS.items() for name, d in table.items()}
