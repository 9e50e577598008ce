"""The master as a general FMI co-simulation master (issue 12), on small C FMUs that the tests
compile themselves (tests/c_test_fmus.py, sources in tests/c_fmus/), FMI 2.0 and 3.0:
FMU-requested termination, events inside a step, connections of every scalar type, capability
flags. Expected values come from closed forms computed here, never from a run.
"""
import json
import math
from pathlib import Path

import numpy as np
import pytest

import c_test_fmus
from c_test_fmus import ball
from orchestrator import cli
from orchestrator.master.runner import SimulationError, run
from orchestrator.results.recorder import Results
from orchestrator.system import ConfigurationError, load_system

VERSIONS = (2, 3)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """``fmus(face, fmi, name=None, **flags)``: a C test FMU built once per arguments."""
    root = tmp_path_factory.mktemp("c_fmus")
    cache = {}

    def get(face, fmi, name=None, **flags):
        key = (face, fmi, name, tuple(sorted(flags.items())))
        if key not in cache:
            folder = root / f"{fmi}-{len(cache)}"
            cache[key] = c_test_fmus.build(face, fmi, folder, name=name, **flags)
        return cache[key]
    return get


def scenario(tmp_path: Path, instances: dict, connections=(), experiment: str = "", name="s") -> Path:
    """A scenario file: ``instances`` {name: (fmu path, {parameter: value}[, {input: start value}])}."""
    lines = ["connections = [" + ", ".join(f'"{c}"' for c in connections) + "]", "[experiment]", experiment]
    for inst, (fmu, parameters, *start) in instances.items():
        lines += ["[[instance]]", f'name = "{inst}"', f'fmu = "{fmu}"']
        for table, values in (("parameters", parameters), ("start", start[0] if start else {})):
            if values:
                lines.append(f"[instance.{table}]")
                lines += [f"{k} = {json.dumps(v)}" for k, v in values.items()]
    path = tmp_path / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


# --------------------------------------------------------------------------- termination

@pytest.mark.parametrize("fmi", VERSIONS)
def test_fmu_requested_termination_ends_the_run_normally(tmp_path, fmus, fmi):
    """Terminator asks to end at 0.35 s, inside the step [0.3, 0.4]: the run ends there, with the
    row at 0.35 s (t = its time), status terminated, the instance and time in metrics.json."""
    path = scenario(tmp_path, {"ball": (fmus("Bouncer", fmi), {}),
                               "stop": (fmus("Terminator", fmi), {"terminate_at": 0.35})},
                    experiment="stop_time = 1.0\nstep = 0.1")
    out = tmp_path / "out"
    results = run(load_system(path), out_dir=out)
    assert results.metrics["status"] == "terminated"
    assert results.metrics["termination"] == {"instance": "stop", "time_s": pytest.approx(0.35)}
    assert np.allclose(results.time, [0.0, 0.1, 0.2, 0.3, 0.35])
    assert results["stop.t"][-1] == pytest.approx(0.35)
    assert np.allclose(results["stop.t"], results.time)
    # the other instance, stepped before the one that ended (declaration order: no connections),
    # stands at the end of the step, 0.4 s
    assert results["ball.h"][-1] == pytest.approx(ball(0.4)[0], abs=1e-12)
    written = Results.read(out)
    assert written.metrics["status"] == "terminated" and written.metrics["termination"]["instance"] == "stop"
    assert np.allclose(written.time, results.time)


@pytest.mark.parametrize("fmi", VERSIONS)
def test_termination_on_a_grid_point_and_under_every_algorithm(tmp_path, fmus, fmi):
    for algorithm in ("gauss-seidel", "jacobi", "predictor-corrector"):
        path = scenario(tmp_path, {"stop": (fmus("Terminator", fmi), {"terminate_at": 0.5})},
                        experiment=f'stop_time = 1.0\nstep = 0.1\nalgorithm = "{algorithm}"', name=algorithm)
        results = run(load_system(path))
        assert results.metrics["status"] == "terminated", algorithm
        assert np.allclose(results.time, np.arange(6) * 0.1), algorithm
        assert results["stop.t"][-1] == pytest.approx(0.5)


@pytest.mark.parametrize("fmi", VERSIONS)
def test_discard_without_the_terminated_flag_is_still_a_failure(tmp_path, fmus, fmi):
    path = scenario(tmp_path, {"stop": (fmus("Terminator", fmi), {"discard_at": 0.25})},
                    experiment="stop_time = 1.0\nstep = 0.1")
    with pytest.raises(SimulationError) as excinfo:
        run(load_system(path), out_dir=tmp_path / "out")
    err = excinfo.value
    assert (err.instance, err.status) == ("stop", f"fmi{fmi}Discard")
    assert err.time == pytest.approx(0.2) and "discard_at reached" in err.fmu_message
    assert err.results.metrics["status"] == "failed" and "termination" not in err.results.metrics


@pytest.mark.parametrize("fmi", VERSIONS)
def test_cli_run_exits_0_with_a_note_when_an_fmu_ends_the_simulation(tmp_path, fmus, fmi, capsys):
    path = scenario(tmp_path, {"stop": (fmus("Terminator", fmi), {"terminate_at": 0.35})},
                    experiment="stop_time = 1.0\nstep = 0.1")
    assert cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--no-plot"]) == 0
    printed = capsys.readouterr().out
    assert "stop asked to end the simulation at t = 0.35 s" in printed
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["status"] == "terminated" and metrics["termination"]["time_s"] == pytest.approx(0.35)
    # the same with the flight in a child process
    assert cli.main(["run", str(path), "--out", str(tmp_path / "child"), "--no-plot", "--isolate"]) == 0
    assert "stop asked to end the simulation at t = 0.35 s" in capsys.readouterr().out
    assert json.loads((tmp_path / "child" / "metrics.json").read_text())["status"] == "terminated"


def test_model_error_of_the_project_fmus_still_fails_with_exit_1(tmp_path, real_fmus, capsys):
    """The project's FMUs report a model error with Discard and never set terminated (pythonfmu
    answers fmi2GetBooleanStatus with an error): the run fails as before, exit 1."""
    fmu_dir = real_fmus["Controller"].parent
    code = cli.main(["run", "paper-ideal", "--stop-time", "1", "--fmu-dir", str(fmu_dir), "--no-plot",
                     "--out", str(tmp_path / "out"), "--set", "trajectory.kind=3", "--set", "trajectory.z_hover=-2"])
    assert code == 1
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["status"] == "failed" and metrics["failure"]["instance"] == "controller"
    assert metrics["failure"]["time_s"] == pytest.approx(0.05) and "termination" not in metrics
    assert "mu1" in metrics["failure"]["fmu_message"]
    assert metrics["failure"]["condition"] == "mu1 <= 0"        # carried explicitly, not parsed


# --------------------------------------------------------------------------- events inside a step

@pytest.mark.parametrize("fmi", VERSIONS)
def test_bouncing_ball_with_impacts_inside_steps_equals_the_closed_form(tmp_path, fmus, fmi):
    """h0 = 1 m, e = 0.7, 2 s at 0.1 s: several impacts fall inside steps (the first at
    0.4515 s); h, v and the Integer bounces equal the closed form at every grid point."""
    path = scenario(tmp_path, {"ball": (fmus("Bouncer", fmi), {"h0": 1.0, "e": 0.7})},
                    experiment="stop_time = 2.0\nstep = 0.1")
    results = run(load_system(path))
    expected = np.array([ball(t, 1.0, 0.7) for t in results.time])
    assert len(results.time) == 21
    assert np.allclose(results["ball.h"], expected[:, 0], rtol=0, atol=1e-12)
    assert np.allclose(results["ball.v"], expected[:, 1], rtol=0, atol=1e-12)
    assert np.array_equal(results["ball.bounces"], expected[:, 2])
    assert expected[-1, 2] >= 3          # the test crosses several events


# --------------------------------------------------------------------------- every scalar type

# per FMI version: input start values at the edges of each type's range
EDGES = {2: {"Real": -1.5e300, "Integer": -2**31, "Boolean": True, "String": "h\u00e9llo, world", "Enumeration": 3},
         3: {"Float64": -1.5e300, "Float32": 0.25, "Int8": -128, "UInt8": 255, "Int16": -32768, "UInt16": 65535,
             "Int32": -2**31, "UInt32": 2**32 - 1, "Int64": -2**63, "UInt64": 2**64 - 1, "Boolean": True,
             "String": "h\u00e9llo, world", "Enumeration": 3}}


def passthrough_chain(tmp_path, fmus, fmi, algorithm="gauss-seidel", experiment="", edges=None):
    """a -> b -> c, every output of each Passthrough into the same-typed input of the next; a's inputs
    take ``edges`` (default: EDGES) as start values."""
    edges = EDGES[fmi] if edges is None else edges
    kinds = list(EDGES[fmi])
    connections = [f"{src}.{k}_out -> {dst}.{k}_in" for src, dst in (("a", "b"), ("b", "c")) for k in kinds]
    fmu = fmus("Passthrough", fmi)
    starts = {f"{k}_in": v for k, v in edges.items()}
    return scenario(tmp_path, {"c": (fmu, {}), "b": (fmu, {}), "a": (fmu, {}, starts)}, connections,
                    f'stop_time = 0.3\nstep = 0.1\nalgorithm = "{algorithm}"\n{experiment}', name=algorithm)


@pytest.mark.parametrize("fmi", VERSIONS)
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi", "predictor-corrector"])
def test_every_scalar_type_passes_through_a_chain_exactly(tmp_path, fmus, fmi, algorithm):
    """Declared c, b, a (the reverse of the data flow): the schedule orders the feedthrough chain. Every
    value reaches c at every time, bit for bit in its own C type (the master's buffers at the end),
    and is recorded with its type (integers as int64, Booleans as bool; strings are not recorded)."""
    from orchestrator.master.runner import Master

    system = load_system(passthrough_chain(tmp_path, fmus, fmi, algorithm))
    with Master(system) as master:
        results = master.run()
        # what b's FMU returned, and what the master set into c, in their C types
        at_b = {port.kind: (port.strings if port.string else list(port.values))
                for port in master.units["b"].typed_outputs}
        into_c = {port.kind: list(port.values) for port in master.units["c"].typed_inputs}
    real = "Real" if fmi == 2 else "Float64"
    for kind, value in EDGES[fmi].items():
        expected = value.encode() if kind == "String" else value
        if kind in (real, "Float32"):
            assert np.all(results[f"c.{kind}_out"] == value), kind
            continue
        typed = {"Int32": "Integer"}.get(kind, kind)          # as read_interface names FMI 3.0 types
        assert at_b[typed] == [expected] and into_c[typed] == [expected], kind
        if kind != "String":
            column = results[f"c.{kind}_out"]
            assert column.dtype == {"Boolean": bool, "UInt64": np.uint64}.get(kind, np.int64), kind
            if abs(value) < 2**53:
                assert np.all(column == value), kind
            else:                  # recorded as float64: rounded, documented in orchestrator/results/recorder.py
                assert np.all(np.abs(column.astype(float) - value) <= 2.0**-52 * abs(value)), kind
    assert "c.String_out" not in results
    assert results.metrics["column_types"]["c.Boolean_out"] == "Boolean"


@pytest.mark.parametrize("fmi", VERSIONS)
def test_integer_output_of_an_event_feeds_a_feedthrough_block_at_the_same_instant(tmp_path, fmus, fmi):
    """Bouncer.bounces (Integer) and h (Real) -> Passthrough: equal to the closed form at every grid
    point, under each algorithm (the feedthrough block is resolved at the same instant); results.csv
    writes the Integer column as integers."""
    integer, real = ("Integer", "Real") if fmi == 2 else ("Int32", "Float64")
    for algorithm in ("gauss-seidel", "jacobi", "predictor-corrector"):
        path = scenario(tmp_path, {"pass": (fmus("Passthrough", fmi), {}), "ball": (fmus("Bouncer", fmi), {})},
                        [f"ball.bounces -> pass.{integer}_in", f"ball.h -> pass.{real}_in"],
                        f'stop_time = 2.0\nstep = 0.1\nalgorithm = "{algorithm}"', name=algorithm)
        out = tmp_path / algorithm
        results = run(load_system(path), out_dir=out)
        expected = np.array([ball(t) for t in results.time])
        assert np.array_equal(results[f"pass.{integer}_out"], expected[:, 2]), algorithm
        assert np.allclose(results[f"pass.{real}_out"], expected[:, 0], rtol=0, atol=1e-12), algorithm
        header = (out / "results.csv").read_text().splitlines()
        column = header[0].split(",").index(f"pass.{integer}_out")
        assert [row.split(",")[column] for row in header[1:]] == [str(int(k)) for k in expected[:, 2]]
        written = Results.read(out)
        assert written[f"pass.{integer}_out"].dtype == np.int64


def test_typed_connections_under_step_size_control(tmp_path, fmus):
    """Step-size control (the predictor-corrector stepping to the recording instants) with an Integer
    and a Real connection: the recorded values equal the closed form. (No step is rejected here: the
    chain has no loop, so the estimate is 0; the typed values saved for a rejection are not exercised.)"""
    path = scenario(tmp_path, {"pass": (fmus("Passthrough", 2), {}), "ball": (fmus("Bouncer", 2), {})},
                    ["ball.bounces -> pass.Integer_in", "ball.h -> pass.Real_in"],
                    'stop_time = 1.0\nstep = 0.05\nalgorithm = "predictor-corrector"\ntolerance = 1e-9\n'
                    'output_interval = 0.1')
    results = run(load_system(path))
    assert results.metrics["step_size_control"]["accepted_steps"] > 0
    expected = np.array([ball(t) for t in results.time])
    assert np.array_equal(results["pass.Integer_out"], expected[:, 2])
    assert np.allclose(results["pass.Real_out"], expected[:, 0], rtol=0, atol=1e-12)


@pytest.mark.parametrize("fmi", VERSIONS)
def test_typed_connections_are_validated(tmp_path, fmus, fmi):
    integer = "Integer" if fmi == 2 else "Int32"
    other = fmus("Passthrough", fmi, name="Other", enumeration="Gear")
    bad = [f"a.{integer}_out -> b.Boolean_in", "a.Enumeration_out -> c.Enumeration_in",
           f"d.v -> b.{'Real' if fmi == 2 else 'Float64'}_in"]
    path = scenario(tmp_path, {"a": (fmus("Passthrough", fmi), {}), "b": (fmus("Passthrough", fmi), {}),
                               "c": (other, {}), "d": (fmus("Bouncer", fmi), {})}, bad, "stop_time = 1.0")
    with pytest.raises(ConfigurationError) as excinfo:
        load_system(path)
    text = str(excinfo.value)
    assert f"type mismatch, {integer} -> Boolean" in text
    assert "enumeration type mismatch, Mode -> Gear" in text
    assert "unit mismatch" in text and "'m/s'" in text
    assert "only Real connections" not in text


@pytest.mark.parametrize("fmi", VERSIONS)
def test_ssp_export_and_import_keep_typed_connections(tmp_path, fmus, fmi):
    from orchestrator.ssp import export_ssp, validate_ssp

    with pytest.raises(ValueError, match=r"a\.UInt32_in = 4294967295 \(UInt32\): SSP 1.0 Integer values are 32-bit"):
        export_ssp(load_system(passthrough_chain(tmp_path, fmus, 3)), tmp_path / "wide.ssp")
    # start values that SSP 1.0 can hold (32-bit integers)
    edges = {k: (max(-2**31, min(2**31 - 1, v)) if isinstance(v, int) and not isinstance(v, bool) else v)
             for k, v in EDGES[fmi].items()}
    system = load_system(passthrough_chain(tmp_path, fmus, fmi, edges=edges))
    archive = export_ssp(system, tmp_path / "chain.ssp")
    assert validate_ssp(archive) == []
    back = load_system(archive)
    assert back.connections == system.connections
    a, b = run(system), run(back)
    assert a.columns == b.columns and np.array_equal(a.data, b.data)
    assert b.types == a.types and b.types["c.Boolean_out"] == "Boolean"


# --------------------------------------------------------------------------- capability flags

@pytest.mark.parametrize("fmi", VERSIONS)
def test_step_size_control_refuses_an_fmu_that_cannot_vary_its_step_and_warns_without_states(tmp_path, fmus, fmi, capsys):
    rigid = fmus("Bouncer", fmi, name="Rigid", canHandleVariableCommunicationStepSize=False)
    stateless = fmus("Bouncer", fmi, name="Stateless", canGetAndSetFMUstate=False)
    path = scenario(tmp_path, {"rigid": (rigid, {}), "stateless": (stateless, {}), "ok": (fmus("Bouncer", fmi), {})},
                    experiment='stop_time = 1.0\nstep = 0.1\nalgorithm = "predictor-corrector"\ntolerance = 1e-6')
    with pytest.raises(ConfigurationError) as excinfo:
        load_system(path)
    problems = {p.instance: p.message for p in excinfo.value.problems}
    assert set(problems) == {"rigid"}
    assert "'Rigid.fmu' does not declare canHandleVariableCommunicationStepSize = true" in problems["rigid"]
    # without FMU states no step can be rejected: a warning, and the run adapts only
    loose = scenario(tmp_path, {"stateless": (stateless, {}), "ok": (fmus("Bouncer", fmi), {})},
                     experiment='stop_time = 1.0\nstep = 0.1\nalgorithm = "predictor-corrector"\ntolerance = 1e-6',
                     name="loose")
    system = load_system(loose)
    assert any("cannot reject a step: stateless ('Stateless.fmu')" in w and "canGetAndSetFMUstate" in w
               for w in system.warnings)
    assert run(system).metrics["step_size_control"]["rejected_steps"] == 0
    # at a fixed step it runs
    fixed = scenario(tmp_path, {"rigid": (rigid, {})}, experiment="stop_time = 0.2\nstep = 0.1", name="fixed")
    assert run(load_system(fixed)).status == "completed"
    assert cli.main(["run", str(path), "--no-plot", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "rigid" in err and "canHandleVariableCommunicationStepSize" in err and "Traceback" not in err


def test_predictor_corrector_names_the_instance_it_cannot_correct(tmp_path, fmus, caplog):
    stateless = fmus("Passthrough", 2, name="PassNoState", canGetAndSetFMUstate=False)
    path = scenario(tmp_path, {"ball": (fmus("Bouncer", 2), {}), "pass": (stateless, {})},
                    ["ball.h -> pass.Real_in"], 'stop_time = 0.3\nstep = 0.1\nalgorithm = "predictor-corrector"')
    with caplog.at_level("WARNING"):
        results = run(load_system(path))
    assert results.metrics["predictor_corrector"]["not_corrected"] == ["pass"]
    assert any("pass is stepped once, not corrected" in r.getMessage() and "canGetAndSetFMUstate" in r.getMessage()
               for r in caplog.records)


@pytest.mark.parametrize("fmi", VERSIONS)
def test_an_fmu_instantiable_once_per_process_gets_one_instance(tmp_path, fmus, fmi):
    single = fmus("Bouncer", fmi, name="Single", canBeInstantiatedOnlyOncePerProcess=True)
    path = scenario(tmp_path, {"one": (single, {}), "two": (single, {})}, experiment="stop_time = 0.2\nstep = 0.1")
    with pytest.raises(ConfigurationError) as excinfo:
        load_system(path)
    text = str(excinfo.value)
    assert "'Single.fmu' declares canBeInstantiatedOnlyOncePerProcess" in text and "(one, two)" in text
    alone = scenario(tmp_path, {"one": (single, {})}, experiment="stop_time = 0.2\nstep = 0.1", name="alone")
    assert run(load_system(alone)).status == "completed"


def test_an_fmu_that_needs_its_tool_is_named_in_a_warning(tmp_path, fmus):
    tool = fmus("Bouncer", 3, name="Tooled", needsExecutionTool=True)
    system = load_system(scenario(tmp_path, {"plant": (tool, {})}, experiment="stop_time = 0.2\nstep = 0.1"))
    assert any(w.startswith("plant: its FMU 'Tooled.fmu' declares needsExecutionTool = true") for w in system.warnings)


def test_a_real_only_system_steps_with_the_dlls_own_functions(tmp_path, fmus, real_fmus):
    """The fast path: without non-Real connections every op holds the dll's fmi2SetReal / fmi2GetReal
    (no wrapper, no per-step cost); with them only the instances concerned get wrappers."""
    from orchestrator.master.runner import Master

    system = load_system("paper-ideal", stop_time=0.01, fmu_dirs=[real_fmus["Controller"].parent])
    with Master(system) as master:
        algorithm = master.make_algorithm()
        for op in algorithm.step_ops:
            s = op.unit
            assert op.set_real is getattr(s.fmu.dll, s.api.set_real) and not s.typed_inputs
            assert op.get_real is getattr(s.fmu.dll, s.api.get_real) and not s.typed_outputs
    path = scenario(tmp_path, {"pass": (fmus("Passthrough", 2), {}), "ball": (fmus("Bouncer", 2), {}),
                               "end": (fmus("Passthrough", 2), {})},
                    ["ball.h -> pass.Real_in", "ball.bounces -> pass.Integer_in", "pass.Real_out -> end.Real_in"],
                    "stop_time = 0.2\nstep = 0.1\n" + 'record = ["end.Real_out"]')
    with Master(load_system(path)) as master:
        ops = {op.unit.name: op for op in master.make_algorithm().step_ops}
        assert ops["end"].set_real is getattr(ops["end"].unit.fmu.dll, "fmi2SetReal")      # Real only
        assert ops["pass"].set_real is not getattr(ops["pass"].unit.fmu.dll, "fmi2SetReal")  # Integer in
        assert ops["ball"].get_real is not getattr(ops["ball"].unit.fmu.dll, "fmi2GetReal")  # Integer out


def test_typed_values_are_saved_and_restored_for_a_rejected_step(tmp_path, fmus):
    """What step-size control does on a rejection (accuracy.run_adaptive): snapshot, then restore."""
    from orchestrator.master.runner import Master

    system = load_system(passthrough_chain(tmp_path, fmus, 3))
    with Master(system) as master:
        master.run()
        ports = master.units["b"].typed_outputs
        saved = [p.snapshot() for p in ports]
        for p in ports:
            if p.string:
                p.strings[:] = [b"changed"] * p.n
            else:
                p.np_values[:] = 0
        for p, s in zip(ports, saved):
            p.restore(s)
        by_kind = {p.kind: (p.strings if p.string else list(p.values)) for p in ports}
    assert by_kind["UInt64"] == [2**64 - 1] and by_kind["Int8"] == [-128]
    assert by_kind["String"] == ["h\u00e9llo, world".encode()] and by_kind["Boolean"] == [True]


def test_typed_columns_survive_the_parquet_store(tmp_path, fmus):
    from orchestrator.results.store import use_format

    path = scenario(tmp_path, {"ball": (fmus("Bouncer", 2), {})}, experiment="stop_time = 1.0\nstep = 0.1")
    with use_format("parquet"):
        results = run(load_system(path), out_dir=tmp_path / "out")
    assert (tmp_path / "out" / "results.parquet").is_file()
    back = Results.read(tmp_path / "out")
    assert back["ball.bounces"].dtype == np.int64
    assert np.array_equal(back["ball.bounces"], [ball(t)[2] for t in results.time])
