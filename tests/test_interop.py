"""Cross-tool runs (orchestrator.studies.interop): the exported SSP in libcosim, ecos and fmpy.ssp.

What is asserted, for each tool and scenario (Jacobi, the same step):
- the tool's plant trajectory equals, bit for bit, ``plain_jacobi`` in the tool's calling order
  (no feedthrough resolution; its initial inputs and time arithmetic): the calling order is
  the whole difference to the orchestrator;
- against the orchestrator's Jacobi, which resolves direct feedthrough at every communication
  point, the positions differ by a first-order coupling difference: below the stated bound
  and about halved when the step is halved.

The tools are optional packages: without them these tests skip, unless
QUADROTOR_REQUIRE_INTEROP=1 (set by .ci/run; the "test" extra installs the packages and
.ci/system-deps.sh the libtbb12 that ecos needs), which turns a
missing tool into a failure. Fast tests fly 0.5 s; the slow ones the README table's 20 s.
"""
import os
from pathlib import Path

import numpy as np
import pytest

from orchestrator import load_system
from orchestrator.studies.interop import (TOOL_CALLING_ORDER, TOOLS, ToolError, ToolUnavailable, cross_check,
                                  plain_jacobi, position_columns, run_ecos, run_fmpy_ssp, run_libcosim,
                                  run_orchestrator)
from orchestrator.ssp import export_ssp

REQUIRED = os.environ.get("QUADROTOR_REQUIRE_INTEROP") == "1"
MODULES = {"libcosim": "libcosimpy.CosimExecution", "ecos": "ecospy.EcosSimulation", "fmpy-ssp": "fmpy.ssp.simulation"}

#: Stated tolerance, tool vs orchestrator (both Jacobi), max |position difference| in m at a
#: 1 ms step: the one-step delay per feedthrough block in the tools' calling order (measured
#: values in the README's Interoperability table, with margin).
BOUND_1MS = {"paper-ideal": 5e-3, "practical-nonoise-rf": 3e-2}


def _require(tool: str) -> None:
    try:
        __import__(MODULES[tool])
    except Exception as exc:      # ImportError, or OSError for a missing libtbb12
        if REQUIRED:
            pytest.fail(f"{tool} is required (QUADROTOR_REQUIRE_INTEROP=1) but cannot be loaded: {exc}")
        pytest.skip(f"{tool} not installed ({exc}); see .ci/interop-deps.sh")


@pytest.fixture(scope="module")
def fmu_dir(real_fmus) -> Path:
    return Path(next(iter(real_fmus.values()))).parent


def _system(fmu_dir, scenario, stop_time, step=1e-3, **parameters):
    return load_system(scenario, stop_time=stop_time, step=step, algorithm="jacobi", output_interval=step,
                       fmu_dirs=[fmu_dir], parameters=parameters or None)


@pytest.mark.parametrize("tool", TOOLS)
def test_ideal_tool_equals_its_calling_order_and_is_close_to_the_orchestrator(tool, fmu_dir, tmp_path):
    _require(tool)
    system = _system(fmu_dir, "paper-ideal", 0.5, **{"controller.eps1": 0.7})   # a bound value, not the default
    result = cross_check(system, tool, work_dir=tmp_path)
    assert result.position_columns == ["plant.x", "plant.y", "plant.z"]
    assert result.max_position_difference_plain == 0.0
    assert 0 < result.max_position_difference < BOUND_1MS["paper-ideal"]


@pytest.mark.parametrize("tool", TOOLS)
def test_practical_tool_equals_its_calling_order(tool, fmu_dir, tmp_path):
    _require(tool)
    system = _system(fmu_dir, "practical-nonoise-rf", 0.5)
    result = cross_check(system, tool, work_dir=tmp_path)
    assert result.position_columns == ["plant.x", "plant.y", "plant.z"]     # not the sensor's
    assert result.max_position_difference_plain == 0.0
    assert 0 < result.max_position_difference < BOUND_1MS["practical-nonoise-rf"]


def test_difference_to_the_orchestrator_is_first_order_in_the_step(fmu_dir, tmp_path):
    _require("libcosim")
    diffs = [cross_check(_system(fmu_dir, "paper-ideal", 0.5, step=h), "libcosim", replica=False,
                         work_dir=tmp_path).max_position_difference for h in (1e-3, 5e-4)]
    assert 1.7 < diffs[0] / diffs[1] < 2.3


def test_orchestrator_without_feedthrough_resolution_is_the_plain_jacobi(fmu_dir):
    """The replica itself: with consistent initial inputs and exact times it differs from the
    orchestrator's Jacobi only from the second step on (the first step uses the same inputs)."""
    system = _system(fmu_dir, "paper-ideal", 0.01)
    columns = position_columns(system)
    ours, plain = run_orchestrator(system, columns), plain_jacobi(system, columns)
    assert np.array_equal(ours.data[0], plain.data[0])
    assert not np.array_equal(ours.data[-1], plain.data[-1])


# --------------------------------------------------------------------------- the parameter traps

RUNNERS = {"libcosim": run_libcosim, "ecos": run_ecos, "fmpy-ssp": run_fmpy_ssp}


@pytest.mark.parametrize("tool", TOOLS)
def test_tools_that_ignore_bindings_get_the_parameters_explicitly(tool, fmu_dir, tmp_path):
    """ecos ignores inline ParameterBindings and fmpy.ssp ignores all of them: the runners pass
    the values explicitly; libcosim applies them (each runner reads them back where it can).
    One test per tool: a missing tool skips it, or fails it under QUADROTOR_REQUIRE_INTEROP=1."""
    _require(tool)
    system = _system(fmu_dir, "paper-ideal", 0.05, **{"controller.eps1": 0.4})
    archive = export_ssp(system, tmp_path / "ideal.ssp")
    columns = position_columns(system)
    ours = run_orchestrator(system, columns)
    initial, clock, reread = TOOL_CALLING_ORDER[tool]
    plain = plain_jacobi(system, columns, initial_inputs=initial, time=clock, reread=reread)
    assert np.array_equal(RUNNERS[tool](archive, system, columns).data, plain.data), tool
    assert np.max(np.abs(plain.data - ours.data)) < 1e-3
    # eps1 = 0.4 is not the default: the default flight differs, so a dropped value would show
    default = _system(fmu_dir, "paper-ideal", 0.05)
    assert np.max(np.abs(run_orchestrator(default, columns).data - ours.data)) > 0


def test_ecos_ignores_inline_bindings(fmu_dir, tmp_path):
    _require("ecos")
    from ecospy.EcosSimulation import EcosSimulation

    system = _system(fmu_dir, "paper-ideal", 0.01, **{"controller.eps1": 0.4})
    sim = EcosSimulation(ssp_path=str(export_ssp(system, tmp_path / "ideal.ssp")), step_size=1e-3)
    try:
        sim.init()
        assert sim.get_real("controller::eps1") == 1.0       # the FMU's default, not the bound 0.4
    finally:
        sim.free()


def test_libcosim_step_must_be_whole_nanoseconds(fmu_dir, tmp_path):
    _require("libcosim")
    system = _system(fmu_dir, "paper-ideal", 1e-9 * 3, step=1.5e-9)
    with pytest.raises(ToolError, match="integer nanoseconds"):
        run_libcosim(export_ssp(system, tmp_path / "ideal.ssp"), system, position_columns(system))


def test_unknown_tool(fmu_dir):
    with pytest.raises(ValueError, match="unknown tool"):
        cross_check(_system(fmu_dir, "paper-ideal", 0.01), "omsimulator")


def test_tool_unavailable_is_a_clear_error(monkeypatch, fmu_dir, tmp_path):
    import builtins

    real_import = builtins.__import__

    def no_libcosim(name, *args, **kwargs):
        if name.startswith("libcosimpy"):
            raise ImportError("No module named 'libcosimpy'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_libcosim)
    system = _system(fmu_dir, "paper-ideal", 0.01)
    with pytest.raises(ToolUnavailable, match="pip install libcosimpy"):
        run_libcosim(tmp_path / "none.ssp", system, [])


# --------------------------------------------------------------------------- the README table

@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["paper-ideal", "practical-nonoise-rf"])
@pytest.mark.parametrize("tool", TOOLS)
def test_readme_table_row(tool, scenario, fmu_dir, tmp_path):
    """20 s at 1 ms, as in the README: python -m orchestrator cross-check SCENARIO --tool TOOL --stop-time 20"""
    _require(tool)
    result = cross_check(_system(fmu_dir, scenario, 20.0), tool, work_dir=tmp_path)
    assert result.max_position_difference_plain == 0.0
    assert result.max_position_difference < BOUND_1MS[scenario]


def test_cross_checks_refuse_non_real_connections_in_one_line(tmp_path):
    """Issue 12: the master connects every scalar type, the cross-tool checks only Reals."""
    import c_test_fmus
    from orchestrator.studies.interop import check_steps

    ball = c_test_fmus.build("Bouncer", 2, tmp_path)
    passthrough = c_test_fmus.build("Passthrough", 2, tmp_path)
    path = tmp_path / "typed.toml"
    path.write_text(f'connections = ["ball.bounces -> pass.Integer_in"]\n[experiment]\nstop_time = 0.2\nstep = 0.1\n'
                    f'[[instance]]\nname = "ball"\nfmu = "{ball}"\n[[instance]]\nname = "pass"\nfmu = "{passthrough}"\n')
    with pytest.raises(ToolError, match="connection 'ball.bounces -> pass.Integer_in' is Integer: the cross-tool "
                                        "checks handle Real connections only"):
        check_steps(load_system(path))
