"""fmu_support.QuadFmuSlave, driven in-process the way pythonfmu's wrapper calls it.

The fixture blocks of tests/fixtures/ are instantiated directly (no FMU, no C wrapper), so
these tests are fast and see the Python return values and the queued log messages. The
same behaviour through a built FMU and fmpy is tested in test_build.py.
"""
import importlib.util
import math
import random
from pathlib import Path

import pytest
from pythonfmu.enums import Fmi2Status

import fmu_support
from fmu_support import QuadFmuSlave

FIXTURES = Path(__file__).resolve().parent / "fixtures"


def fixture_class(stem, name):
    """The block class of tests/fixtures/<stem>.py, loaded without touching sys.path."""
    spec = importlib.util.spec_from_file_location(f"fixture_{stem}", FIXTURES / f"{stem}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return getattr(module, name)


SupportGain = fixture_class("support_gain", "SupportGain")
SupportIntegrator = fixture_class("support_integrator", "SupportIntegrator")


def vr(block, name):
    return next(v.value_reference for v in block.vars.values() if v.name == name)


def started(cls, **parameters):
    """An instance taken through setup and initialization, parameters set in between."""
    block = cls(instance_name="blk")
    block.setup_experiment(0.0, None, None)
    block.enter_initialization_mode()
    for name, value in parameters.items():
        setter = block.set_integer if isinstance(value, int) else block.set_real
        setter([vr(block, name)], [value])
    block.exit_initialization_mode()
    return block


def messages(block, status=None):
    return [m.msg for m in block.log_queue if status is None or m.status == status]


def get(block, name):
    variable = next(v for v in block.vars.values() if v.name == name)
    getter = block.get_integer if type(variable).__name__ == "Integer" else block.get_real
    return getter([variable.value_reference])[0]


def put(block, name, value):
    setter = block.set_integer if isinstance(value, int) else block.set_real
    setter([vr(block, name)], [value])


# ---------------------------------------------------------------------------- declaration
def test_variables_are_declared_with_fmi_attributes():
    block = SupportIntegrator(instance_name="blk")
    by_name = {v.name: v for v in block.vars.values()}
    assert by_name["u"].causality.name == "input" and by_name["u"].variability.name == "continuous"
    assert by_name["u"].initial is None
    assert (by_name["gain"].causality.name, by_name["gain"].variability.name,
            by_name["gain"].initial.name) == ("parameter", "tunable", "exact")
    assert (by_name["x"].variability.name, by_name["x"].initial.name) == ("continuous", "calculated")
    assert by_name["steps"].variability.name == "discrete"  # Integers cannot be continuous
    assert by_name["x_dot"].causality.name == "local"
    assert by_name["x"].description == "integrated position"
    assert block.units == {"u": "m/s", "noise": "m/s", "x0": "m", "x_limit": "m", "nan_time": "s",
                           "sample_rate": "Hz", "x": "m", "x_dot": "m/s"}
    assert block.x0 == 0.5 and block.seed == 7


@pytest.mark.parametrize("name, causality, problem", [
    ("u", "input", "already an attribute"),
    ("time", "output", "already an attribute"),
    ("step", "output", "already an attribute"),
    ("2x", "output", "not a Python identifier"),
    ("w", "state", "causality"),
])
def test_bad_declarations_are_refused(name, causality, problem):
    block = SupportGain(instance_name="blk")
    with pytest.raises(ValueError, match=problem):
        block.real(name, causality, "", "bad")


def test_step_is_required():
    class NoStep(QuadFmuSlave):
        pass

    with pytest.raises(TypeError):
        NoStep(instance_name="blk")


# ---------------------------------------------------------------------------- feedthrough
def test_feedthrough_output_follows_input_at_the_same_instant():
    block = started(SupportGain, k=3.0)
    put(block, "u", 2.0)
    assert get(block, "y") == 6.0
    put(block, "u", -1.0)
    assert get(block, "y") == -3.0


def test_outputs_are_computed_lazily_and_only_once_per_change():
    block = started(SupportGain)
    count = get(block, "evaluations")
    assert get(block, "evaluations") == count  # nothing changed: no recomputation
    get(block, "u")
    get(block, "k")                            # reading inputs/parameters computes nothing
    put(block, "u", 1.0)
    put(block, "u", 2.0)
    assert get(block, "y") == 4.0
    assert get(block, "evaluations") == count + 1
    assert block.do_step(0.0, 0.1)
    assert get(block, "evaluations") == count + 2  # states changed by the step


def test_parameter_change_is_applied_before_the_next_output_computation():
    block = started(SupportGain, k=2.0)
    put(block, "u", 1.0)
    assert get(block, "y") == 2.0
    put(block, "k", 5.0)
    assert block._applied_k == 2.0             # lazy: not yet
    assert get(block, "y") == 5.0
    assert block._applied_k == 5.0


def test_parameter_change_is_applied_before_the_next_step():
    block = started(SupportIntegrator, noise=0.0)
    put(block, "u", 1.0)
    put(block, "gain", 3.0)
    assert block.do_step(0.0, 0.5)
    assert get(block, "x") == 0.5 + 0.5 * 3.0


def test_initialization_mode_outputs_follow_parameters():
    block = SupportIntegrator(instance_name="blk")
    block.setup_experiment(0.0, None, None)
    block.enter_initialization_mode()
    put(block, "x0", 2.0)
    assert get(block, "x") == 2.0
    put(block, "x0", 3.0)
    assert get(block, "x") == 3.0
    block.exit_initialization_mode()
    assert get(block, "x") == 3.0


def test_time_advances_with_successful_steps():
    block = started(SupportIntegrator)
    assert block.time == 0.0 and block.start_time == 0.0
    assert block.do_step(0.0, 0.25)
    assert block.time == 0.25


# ---------------------------------------------------------------------------- errors
def test_model_error_in_step_discards_and_keeps_outputs_finite():
    block = started(SupportIntegrator, x_limit=1.0, noise=0.0)
    put(block, "u", 1.0)
    assert block.do_step(0.0, 0.25)
    x_before = get(block, "x")
    assert block.do_step(0.25, 1.0) is False
    assert get(block, "x") == x_before
    [message] = messages(block, Fmi2Status.error)
    assert message.startswith("blk: step failed at t = 0.25 s: ")
    assert "exceeds x_limit" in message
    # failed: later steps are refused, with the reason
    assert block.do_step(1.25, 0.1) is False
    assert "refused" in messages(block, Fmi2Status.error)[-1]


def test_the_condition_of_a_model_error_is_logged_as_its_category():
    """The fixture raises ModelError(condition="|x| > x_limit"): the error message's FMI log
    category carries it ("logModelError:<condition>"), so the master need not parse the text."""
    block = started(SupportIntegrator, x_limit=1.0, noise=0.0)
    put(block, "u", 1.0)
    assert block.do_step(0.0, 2.0) is False
    [error] = [m for m in block.log_queue if m.status == Fmi2Status.error]
    assert error.category == "logModelError:|x| > x_limit"
    assert "logModelError" not in error.msg
    assert block.do_step(2.0, 0.1) is False               # the refusal has no condition of its own
    assert block.log_queue[-1].category == "logStatusError"


def test_non_finite_output_is_an_error():
    block = started(SupportIntegrator, nan_time=0.3)
    assert block.do_step(0.0, 0.25)
    assert block.do_step(0.25, 0.25) is False
    assert math.isfinite(get(block, "x"))
    assert "non-finite output(s): x = nan" in messages(block, Fmi2Status.error)[0]
    [error] = [m for m in block.log_queue if m.status == Fmi2Status.error]
    assert error.category == "logModelError:non-finite output"


def test_error_in_output_getter_is_logged_and_fails_the_next_step():
    block = started(SupportGain, u_max=1.0, k=2.0)
    put(block, "u", 0.5)
    assert get(block, "y") == 1.0
    put(block, "u", 5.0)
    assert get(block, "y") == 1.0              # last finite value, never NaN
    [message] = messages(block, Fmi2Status.error)
    assert "blk: computing outputs failed at t = 0 s: |u| = 5.0 N exceeds u_max" in message
    assert block.do_step(0.0, 0.1) is False


def test_failure_in_initialization_mode_is_only_a_warning():
    block = SupportGain(instance_name="blk")
    block.setup_experiment(0.0, None, None)
    block.enter_initialization_mode()
    put(block, "u_max", 1.0)
    put(block, "u", 5.0)
    get(block, "y")
    assert messages(block, Fmi2Status.error) == []
    assert "initialization mode" in messages(block, Fmi2Status.warning)[0]
    put(block, "u", 0.5)
    block.exit_initialization_mode()
    assert get(block, "y") == 1.0
    assert block.do_step(0.0, 0.1)


def test_invalid_parameter_at_exit_initialization_fails_the_instance():
    block = started(SupportGain, u_max=-1.0)
    [message] = messages(block, Fmi2Status.error)
    assert "applying parameters failed" in message and "u_max = -1.0 must be > 0" in message
    assert block.do_step(0.0, 0.1) is False


def test_unexpected_exception_is_logged_with_traceback():
    block = started(SupportIntegrator)
    block._rng = None                          # a bug: step will raise AttributeError
    assert block.do_step(0.0, 0.1) is False
    message = messages(block, Fmi2Status.error)[0]
    assert "Traceback" in message and "AttributeError" in message
    assert block.log_queue[0].category == "logStatusError"      # no known condition: the default


def test_invalid_value_reference_is_logged_not_raised():
    block = started(SupportGain)
    assert block.get_real([999]) == [0.0]
    block.set_real([vr(block, "y")], [1.0])    # outputs are not settable
    errors = messages(block, Fmi2Status.error)
    assert "not readable Real variables" in errors[0] and "not settable Real" in errors[1]


def test_log_messages_escape_percent_for_printf_style_loggers():
    block = SupportGain(instance_name="blk")
    block.log("100% done", Fmi2Status.warning)
    assert block.log_queue[-1].msg == "100%% done"


# ---------------------------------------------------------------------------- FMU state
def run(block, start, steps, h=0.1):
    outputs = []
    for i in range(steps):
        put(block, "u", math.sin(start + i * h))
        assert block.do_step(start + i * h, h)
        outputs.append((get(block, "x"), get(block, "steps"), block.x_dot))
    return outputs


@pytest.mark.parametrize("serialize", [False, True])
def test_state_roundtrip_repeats_steps_bit_for_bit(serialize):
    block = started(SupportIntegrator, noise=0.5, seed=3)
    run(block, 0.0, 5)
    state = block._get_fmu_state()
    if serialize:
        state = QuadFmuSlave._fmu_state_from_bytes(QuadFmuSlave._fmu_state_to_bytes(state))
    reference = run(block, 0.5, 10)
    generator = block._rng
    for _ in range(2):                        # a state may be set more than once
        block._set_fmu_state(state)
        assert block._rng is generator        # random.Random restored in place
        assert run(block, 0.5, 10) == reference
        assert block.time == pytest.approx(1.5)
    assert messages(block, Fmi2Status.error) == []


def test_state_restores_a_failed_instance():
    block = started(SupportIntegrator, x_limit=10.0, noise=0.0)
    state = block._get_fmu_state()
    put(block, "u", 100.0)
    assert block.do_step(0.0, 1.0) is False
    block._set_fmu_state(state)
    put(block, "u", 1.0)
    assert block.do_step(0.0, 1.0)


def test_state_of_another_model_or_corrupt_bytes_is_refused():
    gain, integrator = started(SupportGain), started(SupportIntegrator)
    integrator._set_fmu_state(gain._get_fmu_state())
    integrator._set_fmu_state(QuadFmuSlave._fmu_state_from_bytes(b"garbage"))
    integrator._set_fmu_state(QuadFmuSlave._fmu_state_from_bytes(fmu_support._STATE_MAGIC + b"\x80junk"))
    errors = messages(integrator, Fmi2Status.error)
    assert len(errors) == 3
    assert "saved by model 'SupportGain'" in errors[0]
    assert "not a serialized quadrotor-fmi FMU state" in errors[1]
    assert "corrupt" in errors[2]


def test_state_holds_deep_copies():
    block = started(SupportIntegrator, noise=0.0)
    run(block, 0.0, 2)
    state = block._get_fmu_state()
    history = list(block._history)
    run(block, 0.2, 3)
    assert state["attributes"]["_history"] == history
    block._set_fmu_state(state)
    block._history.append(99.0)               # must not write into the saved state
    assert state["attributes"]["_history"] == history
    assert isinstance(state["generators"]["_rng"], tuple) and isinstance(block._rng, random.Random)


def test_unreadable_integer_is_logged_not_raised():
    block = started(SupportIntegrator)
    block.steps = math.nan                    # a bug in a block must not crash the host
    assert get(block, "steps") == 0
    assert "steps = nan" in messages(block, Fmi2Status.error)[0]
