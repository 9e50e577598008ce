"""System description: scenario loading and validation (orchestrator/system/).

Each validation error has its own test asserting that the message names the culprit.
The toy FMUs come from tests/fixtures (built on demand, cached in build/test-fmus).
"""
import logging
import tomllib

import pytest

from fixtures.fmus import build_fixture, write_scenario
from orchestrator.system import (SCENARIO_DIR, ConfigurationError, Instance, Variable, describe_loop,
                                 find_algebraic_loops, load_system, resolve_scenario, shipped_scenarios)


@pytest.fixture(scope="module")
def fx():
    return {name: build_fixture(name) for name in ("FxIntegrator", "FxGain", "FxGain2", "FxFaulty")}


def problems_of(excinfo):
    return [str(p) for p in excinfo.value.problems]


def load_error(path, **kwargs) -> ConfigurationError:
    with pytest.raises(ConfigurationError) as excinfo:
        load_system(path, **kwargs)
    return excinfo.value


def loop_scenario(tmp_path, fx, **kwargs):
    """x' = -2 x: integ.x -> gain.u, gain.y -> integ.u (valid)."""
    return write_scenario(tmp_path, [("integ", fx["FxIntegrator"], {"x0": 1.0}),
                                     ("gain", fx["FxGain"], {"k": -2.0})],
                          ["integ.x -> gain.u", "gain.y -> integ.u"], **kwargs)


# --------------------------------------------------------------------------- valid systems

def test_valid_system_loads_with_interface(tmp_path, fx):
    system = load_system(loop_scenario(tmp_path, fx))
    assert list(system.instances) == ["integ", "gain"]
    assert system.instances["gain"].feedthrough and not system.instances["integ"].feedthrough
    assert system.instances["integ"].parameters == {"x0": 1.0}
    assert [str(c) for c in system.connections] == ["integ.x -> gain.u", "gain.y -> integ.u"]
    assert system.recorded == ["integ.x", "gain.y"]
    assert system.experiment.n_steps == 100 and system.experiment.algorithm == "gauss-seidel"
    assert system.warnings == []


def test_overrides_are_converted_by_type(tmp_path, fx):
    path = loop_scenario(tmp_path, fx)
    system = load_system(path, parameters=["gain.k=-0.5"], stop_time=2.0, step=0.001, algorithm="jacobi")
    assert system.instances["gain"].parameters["k"] == -0.5
    assert system.experiment.n_steps == 2000 and system.experiment.algorithm == "jacobi"
    system = load_system(path, parameters={"gain.k": 3})
    assert system.instances["gain"].parameters["k"] == 3.0


def test_relative_fmu_resolves_in_scenario_folder_then_fmu_dirs(tmp_path, fx):
    local = tmp_path / "local"
    local.mkdir()
    (local / "Gain.fmu").write_bytes(fx["FxGain"].read_bytes())
    path = write_scenario(local, [("gain", "Gain.fmu", {}), ("integ", "FxIntegrator.fmu", {})],
                          ["integ.x -> gain.u", "gain.y -> integ.u"])
    system = load_system(path, fmu_dirs=[fx["FxIntegrator"].parent])
    assert system.instances["gain"].fmu == (local / "Gain.fmu").resolve()
    assert system.instances["integ"].fmu == fx["FxIntegrator"].resolve()


# --------------------------------------------------------------------------- one test per error

def test_unknown_fmu_file(tmp_path, fx):
    path = write_scenario(tmp_path, [("plant", "Nope.fmu", {})])
    err = load_error(path, fmu_dirs=[])
    assert "Nope.fmu" in str(err) and "not found" in str(err)
    assert err.instance == "plant" and err.file == path


def test_unreadable_fmu_file(tmp_path):
    (tmp_path / "Broken.fmu").write_text("not a zip")
    err = load_error(write_scenario(tmp_path, [("broken", "Broken.fmu", {})]))
    assert "broken" in str(err) and "cannot read modelDescription" in str(err)


def test_unknown_instance_in_connection(tmp_path, fx):
    path = write_scenario(tmp_path, [("gain", fx["FxGain"], {})], ["integ.x -> gain.u"])
    err = load_error(path)
    assert "unknown source instance" in str(err) and "integ.x -> gain.u" in str(err)
    assert err.instance == "integ"


def test_unknown_variable_in_connection(tmp_path, fx):
    path = write_scenario(tmp_path, [("integ", fx["FxIntegrator"], {}), ("gain", fx["FxGain"], {})],
                          ["integ.xx -> gain.u", "gain.y -> integ.u"])
    err = load_error(path)
    assert "integ.xx" in str(err) and "unknown variable" in str(err) and "did you mean 'x'" in str(err)
    assert (err.instance, err.variable) == ("integ", "xx")


def test_connection_source_must_be_output(tmp_path, fx):
    path = write_scenario(tmp_path, [("integ", fx["FxIntegrator"], {}), ("gain", fx["FxGain"], {})],
                          ["integ.u -> gain.u", "gain.y -> integ.u"])
    err = load_error(path)
    assert "the source must be an output, but 'u' is a input" in str(err)
    assert (err.instance, err.variable) == ("integ", "u")


def test_connection_target_must_be_input(tmp_path, fx):
    path = write_scenario(tmp_path, [("integ", fx["FxIntegrator"], {}), ("gain", fx["FxGain"], {})],
                          ["integ.x -> gain.u", "gain.y -> integ.x"])
    err = load_error(path)
    assert "the target must be an input, but 'x' is a output" in str(err)
    assert (err.instance, err.variable) == ("integ", "x")


def test_parameter_set_on_non_parameter(tmp_path, fx):
    path = write_scenario(tmp_path, [("gain", fx["FxGain"], {"u": 1.0})])
    err = load_error(path)
    assert "gain.u" in str(err) and "not a parameter" in str(err) and "causality input" in str(err)


def test_unknown_parameter(tmp_path, fx):
    err = load_error(write_scenario(tmp_path, [("gain", fx["FxGain"], {"kk": 1.0})]))
    assert "gain.kk" in str(err) and "unknown variable" in str(err)


def test_parameter_of_wrong_type(tmp_path, fx):
    err = load_error(write_scenario(tmp_path, [("faulty", fx["FxFaulty"], {"fail_mode": 1.5})]))
    assert "faulty.fail_mode" in str(err) and "expects an Integer" in str(err)


def test_bad_set_override_names_it(tmp_path, fx):
    path = loop_scenario(tmp_path, fx)
    err = load_error(path, parameters=["gain.k=abc"])
    assert "gain.k" in str(err) and "--set gain.k=abc" in str(err) and "Real" in str(err)
    err = load_error(path, parameters=["controler.eps1=1"])
    assert "controler" in str(err) and "unknown instance" in str(err)
    err = load_error(path, parameters=["gain.k"])
    assert "'gain.k' is not of the form instance.parameter=value" in str(err)


def test_start_value_only_for_inputs(tmp_path, fx):
    err = load_error(write_scenario(tmp_path, [("gain", fx["FxGain"], {}, {"y": 1.0})]))
    assert "gain.y" in str(err) and "[instance.start] is for inputs" in str(err)


def test_unit_mismatch_across_connection(tmp_path, fx):
    path = write_scenario(tmp_path, [("faulty", fx["FxFaulty"], {}), ("integ", fx["FxIntegrator"], {})],
                          ["faulty.y -> integ.u"])
    err = load_error(path)
    assert "unit mismatch" in str(err) and "faulty.y is in 'N'" in str(err) and "integ.u expects 'm'" in str(err)


def test_unconnected_input_is_a_warning_naming_it(tmp_path, fx, caplog):
    path = write_scenario(tmp_path, [("integ", fx["FxIntegrator"], {}, {"u": 0.5})])
    with caplog.at_level(logging.WARNING, logger="orchestrator.system"):
        system = load_system(path)
    assert len(system.warnings) == 1
    assert "input integ.u is not connected" in system.warnings[0] and "0.5" in system.warnings[0]
    assert "integ.u" in caplog.text


def test_input_connected_twice(tmp_path, fx):
    path = write_scenario(tmp_path, [("a", fx["FxIntegrator"], {}), ("b", fx["FxIntegrator"], {}),
                                     ("gain", fx["FxGain"], {})],
                          ["a.x -> gain.u", "b.x -> gain.u", "gain.y -> a.u", "gain.y -> b.u"])
    err = load_error(path)
    assert "gain.u" in str(err) and "connected 2 times (from a.x, b.x)" in str(err)


def test_algebraic_loop_names_the_loop(tmp_path, fx):
    path = write_scenario(tmp_path, [("controller", fx["FxGain"], {}), ("saturation", fx["FxGain"], {})],
                          ["controller.y -> saturation.u", "saturation.y -> controller.u"])
    err = load_error(path)
    assert "algebraic loop" in str(err) and "controller -> saturation -> controller" in str(err)


def test_algebraic_self_loop(tmp_path, fx):
    err = load_error(write_scenario(tmp_path, [("gain", fx["FxGain"], {})], ["gain.y -> gain.u"]))
    assert "algebraic loop" in str(err) and "gain -> gain" in str(err)


def test_no_false_loop_across_independent_channels(tmp_path, fx):
    # instance-level cycle g2 -> g -> g2, but y1 depends on u1 only and y2 on u2 only
    path = write_scenario(tmp_path, [("clock", fx["FxIntegrator"], {}, {"u": 1.0}),
                                     ("g2", fx["FxGain2"], {}), ("g", fx["FxGain"], {})],
                          ["clock.x -> g2.u1", "g2.y1 -> g.u", "g.y -> g2.u2"])
    system = load_system(path)           # a reported loop would be a ConfigurationError here
    assert find_algebraic_loops(system.instances, system.connections) == []
    assert system.instances["g2"].dependencies == {"y1": ("u1",), "y2": ("u2",)}
    # the same instances wired through one channel do form a loop, and it is reported
    looped = write_scenario(tmp_path, [("clock", fx["FxIntegrator"], {}, {"u": 1.0}),
                                       ("g2", fx["FxGain2"], {}), ("g", fx["FxGain"], {})],
                            ["clock.x -> g2.u2", "g2.y1 -> g.u", "g.y -> g2.u1"], name="looped")
    err = load_error(looped)
    assert "algebraic loop among direct-feedthrough blocks: g2 -> g -> g2 (through g2.y1, g.y)" in str(err)


def test_undeclared_dependencies_mean_feedthrough(tmp_path):
    # pythonfmu's bare ModelStructure: by the FMI 2.0 default, x depends on the input u
    raw = build_fixture("FxIntegrator", complete=False)
    err = load_error(write_scenario(tmp_path, [("integ", raw, {})], ["integ.x -> integ.u"]))
    assert "algebraic loop" in str(err) and "integ -> integ" in str(err)


def test_all_problems_reported_at_once(tmp_path, fx):
    path = write_scenario(tmp_path, [("gain", fx["FxGain"], {"kk": 1}), ("plant", "Nope.fmu", {})],
                          ["gain.y -> other.u", "gain.yy -> gain.u"], experiment={"stop_time": 1.0, "step": 0.3})
    err = load_error(path, fmu_dirs=[])
    text = str(err)
    assert len(err.problems) == 5, text
    for culprit in ("gain.kk", "Nope.fmu", "other", "gain.yy", "experiment.stop_time"):
        assert culprit in text


def test_misplaced_connections_key_gets_a_hint(tmp_path, fx):
    path = write_scenario(tmp_path, [("gain", fx["FxGain"], {})], tail='connections = ["gain.y -> gain.u"]')
    err = load_error(path)
    assert "unknown key 'connections'" in str(err) and "before the first [table]" in str(err)


@pytest.mark.parametrize("experiment, culprit", [
    ({"stop_time": 1.0, "step": 0.3}, "experiment.stop_time"),
    ({"stop_time": 1.0, "step": 0.01, "output_interval": 0.015}, "experiment.output_interval"),
    ({"stop_time": 1.0, "algorithm": "newton"}, "experiment.algorithm"),
    ({"step": 0.01}, "experiment.stop_time is missing"),
    ({"stop_time": 1.0, "step": -0.01}, "experiment.step"),
])
def test_experiment_errors(tmp_path, fx, experiment, culprit):
    err = load_error(loop_scenario(tmp_path, fx, experiment=experiment))
    assert culprit in str(err)


def test_recorded_variables_validated(tmp_path, fx):
    path = loop_scenario(tmp_path, fx, experiment={"stop_time": 1.0, "record": ["integ.x", "gain.u", "gain.z"]})
    err = load_error(path)
    assert "gain.u" in str(err) and "must be an output of a numeric or Boolean type" in str(err)
    assert "gain.z" in str(err) and "unknown variable" in str(err)
    system = load_system(path, record=["integ.x"])
    assert system.recorded == ["integ.x"]


def test_sweep_grid_validated(tmp_path, fx):
    path = loop_scenario(tmp_path, fx, tail='[sweep]\ngrid = {"gain.kk" = [1.0, 2.0]}')
    err = load_error(path)
    assert "gain.kk" in str(err) and "sweep grid" in str(err)


def test_unknown_scenario_name_suggests(tmp_path):
    with pytest.raises(ConfigurationError) as excinfo:
        resolve_scenario("paper-idael")
    assert "paper-idael" in str(excinfo.value) and "did you mean 'paper-ideal'" in str(excinfo.value)


def test_base_scenario_is_merged(tmp_path, fx):
    loop_scenario(tmp_path, fx)
    (tmp_path / "derived.toml").write_text(
        'base = "toy"\n[experiment]\nstop_time = 2.0\n'
        '[[instance]]\nname = "gain"\n[instance.parameters]\nk = -3.0\n'
        '[sweep]\ngrid = {"gain.k" = [-1.0, -2.0]}\n')
    system = load_system(tmp_path / "derived.toml")
    assert system.name == "derived" and system.experiment.stop_time == 2.0 and system.experiment.step == 0.01
    assert system.instances["gain"].parameters == {"k": -3.0}
    assert system.instances["integ"].parameters == {"x0": 1.0}
    assert len(system.connections) == 2 and system.sweep == {"gain.k": [-1.0, -2.0]}


# --------------------------------------------------------------------------- graph helpers (no FMU)

def _instance(name, inputs, outputs, deps):
    variables = {}
    for n, v in enumerate(inputs + outputs):
        causality = "input" if v in inputs else "output"
        variables[v] = Variable(v, n, "Real", causality, "continuous", None, 0.0, None)
    return Instance(name, None, {}, {}, None, variables, {o: tuple(deps.get(o, ())) for o in outputs})


def test_loop_detection_reports_shortest_cycle_in_declaration_terms():
    from orchestrator.system import Connection
    instances = {
        "controller": _instance("controller", ["x"], ["f"], {"f": ["x"]}),
        "saturation": _instance("saturation", ["f_in"], ["f"], {"f": ["f_in"]}),
        "wind": _instance("wind", ["f_in"], ["f"], {"f": ["f_in"]}),
    }
    connections = [Connection("controller", "f", "saturation", "f_in"), Connection("saturation", "f", "wind", "f_in"),
                   Connection("wind", "f", "controller", "x")]
    loops = find_algebraic_loops(instances, connections)
    assert len(loops) == 1
    assert describe_loop(loops[0]) == "controller -> saturation -> wind -> controller"


# --------------------------------------------------------------------------- shipped scenarios

def test_shipped_scenarios_are_well_formed():
    assert {"paper-ideal", "paper-ideal-sweep"} <= set(shipped_scenarios())
    with open(SCENARIO_DIR / "paper-ideal.toml", "rb") as f:
        ideal = tomllib.load(f)
    assert [i["name"] for i in ideal["instance"]] == ["trajectory", "controller", "plant"]
    assert ideal["instance"][0]["parameters"] == {"kind": 1}
    assert ideal["instance"][1]["parameters"] == {"eps1": 1.0, "eps2": 0.5}
    assert ideal["experiment"]["stop_time"] == 300.0 and ideal["experiment"]["step"] == 1e-3
    assert len(ideal["connections"]) == 18 + 12 + 4
    assert "controller.f4 -> plant.f4" in ideal["connections"]
    for connection in ideal["connections"]:        # the naming rule: an output feeds the input of the same name
        source, target = (side.strip().split(".", 1)[1] for side in connection.split("->"))
        assert source == target
    with open(SCENARIO_DIR / "paper-ideal-sweep.toml", "rb") as f:
        sweep = tomllib.load(f)
    assert sweep["base"] == "paper-ideal" and sweep["experiment"]["stop_time"] == 60.0
    assert sweep["sweep"]["grid"] == {"controller.eps1": [0.1, 0.4, 0.7, 1.0],
                                      "controller.eps2": [0.5, 1.5, 2.5, 3.5, 4.5]}


def test_paper_ideal_validates_against_built_fmus(real_fmus):
    dirs = [next(iter(real_fmus.values())).parent]
    system = load_system("paper-ideal", fmu_dirs=dirs)
    assert system.warnings == []
    assert system.instances["controller"].feedthrough and not system.instances["plant"].feedthrough
    sweep = load_system("paper-ideal-sweep", fmu_dirs=dirs)
    assert sweep.experiment.stop_time == 60.0 and len(sweep.sweep["controller.eps1"]) == 4


# --------------------------------------------------------------------------- every problem at once

def test_algebraic_loop_is_reported_with_the_other_problems(tmp_path, fx):
    # a loop controller -> saturation -> controller, and an unknown parameter besides
    path = write_scenario(tmp_path, [("controller", fx["FxGain"], {"kk": 1.0}), ("saturation", fx["FxGain"], {})],
                          ["controller.y -> saturation.u", "saturation.y -> controller.u"])
    err = load_error(path)
    text = str(err)
    assert len(err.problems) == 2, text
    assert "controller.kk" in text and "unknown variable" in text
    assert "algebraic loop" in text and "controller -> saturation -> controller" in text


def test_loop_check_skips_connections_already_reported(tmp_path, fx):
    # the would-be loop goes through an unknown output: reported as such, not as a loop
    path = write_scenario(tmp_path, [("gain", fx["FxGain"], {})], ["gain.yy -> gain.u"])
    err = load_error(path)
    assert len(err.problems) == 1 and "gain.yy" in str(err) and "algebraic loop" not in str(err)


def test_unconnected_inputs_are_warned_also_when_the_scenario_is_refused(tmp_path, fx, caplog):
    path = write_scenario(tmp_path, [("integ", fx["FxIntegrator"], {"x0": "one"}, {"u": 0.25}),
                                     ("gain", fx["FxGain"], {}), ("other", fx["FxIntegrator"], {})],
                          ["integ.x -> gain.u", "gain.yy -> other.u"])
    with caplog.at_level(logging.WARNING, logger="orchestrator.system"):
        err = load_error(path)
    assert "integ.x0" in str(err)
    warned = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    # integ.u is connected by nothing; other.u by a faulty connection (that is the problem, not the input)
    assert [w for w in warned if "not connected" in w] == [
        f"{path.name}: input integ.u is not connected; it keeps its start value 0.25"]


def test_misspelled_fmu_file_gets_the_closest_existing_name(tmp_path, fx):
    folder = tmp_path / "fmus"
    folder.mkdir()
    for name in ("FxGain", "FxIntegrator"):
        (folder / f"{name}.fmu").write_bytes(fx[name].read_bytes())
    path = write_scenario(tmp_path, [("gain", "FxGian.fmu", {}), ("far", "Nope.fmu", {})])
    err = load_error(path, fmu_dirs=[folder])
    by_instance = {p.instance: p.message for p in err.problems}
    assert "FxGian.fmu' not found" in by_instance["gain"]
    assert by_instance["gain"].endswith("did you mean 'FxGain.fmu'?")
    assert "Nope.fmu' not found" in by_instance["far"] and "did you mean" not in by_instance["far"]


def test_misspelled_fmu_path_keeps_its_folder_in_the_suggestion(tmp_path, fx):
    folder = tmp_path / "sub"
    folder.mkdir()
    (folder / "FxGain.fmu").write_bytes(fx["FxGain"].read_bytes())
    path = write_scenario(tmp_path, [("gain", "sub/FxGain2x.fmu", {})])
    err = load_error(path, fmu_dirs=[])
    assert err.problems[0].message.endswith("did you mean 'sub/FxGain.fmu'?"), str(err)


# --------------------------------------------------------------------------- layers

# orchestrator.system's layers, lowest first; a module may import only those of lower rows
LAYERS = [{"model", "domains", "preflight"}, {"interface"}, {"toml_reader", "graph", "experiment", "capabilities"},
          {"checks"}, {"loader"}]
LOWER_LAYERS_FOR_SSP = {"model", "interface"}


def _project_imports(path):
    """The ``orchestrator.*`` modules ``path`` imports (at any depth), as dotted names."""
    import ast

    package = ".".join(["orchestrator", *path.parent.relative_to(SCENARIO_DIR.parent).parts])
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            # "from . import x" imports the submodule x, not the package itself
            found |= {f"{module}.{a.name}" for a in node.names} | ({module} if node.module else set())
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
    return {m for m in found if m.startswith("orchestrator")}


def test_system_layers_import_only_lower_layers():
    folder = SCENARIO_DIR.parent / "system"
    rank = {name: n for n, row in enumerate(LAYERS) for name in row}
    assert set(rank) == {p.stem for p in folder.glob("*.py")} - {"__init__"}
    wrong = []
    for name, level in rank.items():
        for module in _project_imports(folder / f"{name}.py"):
            parts = module.split(".")
            if parts[:2] == ["orchestrator", "system"] and len(parts) > 2 and parts[2] in rank:
                if rank[parts[2]] >= level and parts[2] != name:
                    wrong.append(f"{name} imports {module}")
            elif parts[:2] == ["orchestrator", "system"] and len(parts) == 2:
                wrong.append(f"{name} imports the package orchestrator.system")
    assert not wrong, wrong


def test_ssp_builds_on_the_lower_system_layers_only():
    folder = SCENARIO_DIR.parent / "ssp"
    wrong = []
    for path in folder.glob("*.py"):
        for module in _project_imports(path):
            parts = module.split(".")
            if parts[:2] == ["orchestrator", "system"] and (len(parts) == 2 or parts[2] not in LOWER_LAYERS_FOR_SSP):
                if len(parts) == 2 or parts[2] in {n for row in LAYERS for n in row}:
                    wrong.append(f"ssp/{path.name} imports {module}")
    assert not wrong, wrong
