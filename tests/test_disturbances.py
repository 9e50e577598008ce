"""The Figure 8 disturbance blocks (Saturation, ActuatorLag, Wind, Sensor): the mathematics of
quadmodel.disturbances, and each built FMU run through fmpy against its analytic behaviour."""
import itertools
import math
import shutil

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from orchestrator.fmi import fmu_log as fmi_logging
from quadmodel import disturbances as dist
from quadmodel.parameters import (ACTUATOR_LAG, FORCE_NAMES, GRAVITY, MASS, SATURATION, SENSOR, STATE_NAMES,
                                  STATE_UNITS, WIND)

BLOCKS = ("Saturation", "ActuatorLag", "Wind", "Sensor")
FORCES_IN = [name + "_in" for name in FORCE_NAMES]
STATE_IN = [name + "_in" for name in STATE_NAMES]
AMPLITUDES = {"noise_p": 0.01, "noise_v": 1.0, "noise_eta": 0.05, "noise_w": 5.0}   # the defaults
A12 = np.repeat([0.01, 1.0, 0.05, 5.0], 3)      # per component, STATE_NAMES order
TS = 0.01                                        # 1 / sample_rate [s]


# Log messages are collected per instance through the process-wide logger of
# orchestrator.fmi.fmu_log (fmpy's native proxy keeps only one logger pointer per process).
_LOGS: dict[str, list] = {}


def _route_log(instance_name, status, category, message):
    _LOGS.setdefault(instance_name, []).append((status, message))


_INSTANCES = itertools.count()


class Block:
    """A built FMU through fmpy: instantiate, initialize with parameters, set/get by name, step."""

    def __init__(self, path, start_time=0.0, **parameters):
        self.md = read_model_description(str(path))
        self.unzipdir = extract(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.integers = {v.name for v in self.md.modelVariables if v.type == "Integer"}
        instance = f"{self.md.modelName}{next(_INSTANCES)}"
        self.logs = _LOGS.setdefault(instance, [])
        fmi_logging.add_handler(instance, _route_log)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance)
        self.fmu.instantiate(callbacks=fmi_logging.callbacks(), loggingOn=True)
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        self.set(**parameters)
        self.fmu.exitInitializationMode()

    def set(self, **values):
        reals = {k: v for k, v in values.items() if k not in self.integers}
        if reals:
            self.fmu.setReal([self.vr[k] for k in reals], [float(v) for v in reals.values()])
        for k in self.integers & values.keys():
            self.fmu.setInteger([self.vr[k]], [int(values[k])])

    def get(self, names):
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def step(self, t, h):
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def errors(self):
        return [message for status, message in self.logs if status >= 3]

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.unzipdir, ignore_errors=True)


@pytest.fixture
def open_block(real_fmus):
    """open_block(name, **parameters) -> Block; every block opened is closed after the test."""
    opened = []

    def open_(name, **kwargs):
        block = Block(real_fmus[name], **kwargs)
        opened.append(block)
        return block

    yield open_
    for block in opened:
        block.close()


def run(block, h, stop, inputs, outputs):
    """Fixed-step loop at t = k h: set inputs(t), read outputs at t, step. -> (times, rows)."""
    n = int(round(stop / h))
    times, rows = [], []
    for k in range(n + 1):
        t = k * h
        block.set(**inputs(t))
        times.append(t)
        rows.append(block.get(outputs))
        if k < n:
            block.step(t, h)
    return np.array(times), np.array(rows)


# ================================================================= the mathematics
def test_saturate_clips_and_keeps_nan():
    assert dist.saturate([-0.5, 0.0, 0.3, 1.0, 1.7], 0.0, 1.0) == [0.0, 0.0, 0.3, 1.0, 1.0]
    assert dist.saturate([2.0, -2.0], -math.inf, math.inf) == [2.0, -2.0]
    assert math.isnan(dist.saturate([math.nan], 0.0, 1.0)[0])


@pytest.mark.parametrize("f_min, f_max, name", [(1.0, 0.5, "f_min"), (math.nan, 1.0, "f_min"),
                                                (0.0, math.nan, "f_max")])
def test_check_saturation_names_the_parameter(f_min, f_max, name):
    with pytest.raises(ValueError, match=name):
        dist.check_saturation(f_min, f_max)
    dist.check_saturation(0.4, 0.4)


def test_lag_step_is_the_exact_solution():
    f, u, a = [0.0, 0.3, -1.0, 2.0], [1.0, 0.3, 0.5, 0.0], 20.0
    for h in (1e-4, 0.013, 0.7):
        expected = [ui + (fi - ui) * math.exp(-a * h) for fi, ui in zip(f, u)]
        assert dist.lag_step(f, u, a, h) == pytest.approx(expected, abs=1e-15)
    # the semigroup property of an exact flow: two steps = one step of the summed length
    assert dist.lag_step(dist.lag_step(f, u, a, 0.03), u, a, 0.04) == pytest.approx(dist.lag_step(f, u, a, 0.07),
                                                                                    abs=1e-15)
    assert dist.lag_step(f, u, a, 0.0) == f


@pytest.mark.parametrize("a, f_start, name", [(0.0, 0.0, "parameter a "), (-1.0, 0.0, "parameter a "),
                                              (math.inf, 0.0, "parameter a "), (20.0, math.nan, "f_start")])
def test_check_lag_names_the_parameter(a, f_start, name):
    with pytest.raises(ValueError, match=name):
        dist.check_lag(a, f_start)


def test_wind_force_over_one_period():
    A, T = 0.02, 5.0
    values = [dist.wind_force(t, A, T) for t in (0.0, T / 4, T / 2, 3 * T / 4, T)]
    assert values == pytest.approx([0.0, A, 0.0, -A, 0.0], abs=1e-17)
    assert np.mean([dist.wind_force(t, A, T) for t in np.arange(1000) * T / 1000]) == pytest.approx(0.0, abs=1e-17)
    with pytest.raises(ValueError, match="period"):
        dist.check_wind(A, 0.0)
    with pytest.raises(ValueError, match="amplitude"):
        dist.check_wind(-A, T)


def test_noise_sequence_scheme():
    rng = dist.make_generator(7)
    first = dist.unit_noise(rng)
    assert len(first) == 12 and all(-1.0 <= u < 1.0 for u in first)
    reference = dist.noise_sequence(7, 6)
    assert reference[0] == first
    # 12 values of random.Random(seed).random() per sample, in order; skipped samples are drawn
    import random
    raw = random.Random(7)
    assert reference == [[2.0 * raw.random() - 1.0 for _ in range(12)] for _ in range(6)]
    rng = dist.make_generator(7)
    assert dist.advance_noise(rng, 3) == reference[2]
    assert dist.advance_noise(rng, 3) == reference[5]
    assert dist.noise_sequence(8, 1) != dist.noise_sequence(7, 1)
    draws = np.array(dist.noise_sequence(1, 2000))
    assert draws.min() >= -1.0 and draws.max() < 1.0
    assert abs(draws.mean()) < 0.02 and draws.std() == pytest.approx(1 / math.sqrt(3), rel=0.02)


def test_noise_amplitudes_map_groups_to_components():
    assert dist.noise_amplitudes(AMPLITUDES) == list(A12)
    assert dist.noise_amplitudes({"noise_p": 1, "noise_v": 2, "noise_eta": 3, "noise_w": 4}) == \
        [1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4]


def test_sample_index_absorbs_time_rounding():
    assert [dist.sample_index(k * 0.001, 0.0, 100.0) for k in range(0, 31)] == [k // 10 for k in range(31)]
    assert dist.sample_index(0.29, 0.0, 100.0) == 29          # 0.29 * 100 = 28.999999999999996
    assert dist.sample_index(0.0099999, 0.0, 100.0) == 0
    assert dist.sample_index(1.255, 1.25, 100.0) == 0 and dist.sample_index(1.26, 1.25, 100.0) == 1


@pytest.mark.parametrize("name, value", [("noise_p", -0.1), ("noise_w", math.nan), ("noise_v", math.inf),
                                         ("sample_rate", 0.0), ("sample_rate", -100.0)])
def test_check_sensor_names_the_parameter(name, value):
    amplitudes = dict(AMPLITUDES)
    rate = 100.0
    if name == "sample_rate":
        rate = value
    else:
        amplitudes[name] = value
    with pytest.raises(ValueError, match=name):
        dist.check_sensor(amplitudes, rate)


# ================================================================= the FMUs: interface
def test_blocks_are_built_validate_and_follow_the_interface(real_fmus):
    expected = {
        "Saturation": (FORCES_IN, FORCE_NAMES, True, SATURATION),
        "ActuatorLag": (FORCES_IN, FORCE_NAMES, False, ACTUATOR_LAG),
        "Wind": (FORCES_IN, FORCE_NAMES, True, WIND),
        "Sensor": (STATE_IN, STATE_NAMES, True, SENSOR),
    }
    for name, (inputs, outputs, feedthrough, table) in expected.items():
        assert name in real_fmus, f"{name}.fmu was not built"
        assert validate_fmu(str(real_fmus[name])) == [], name
        md = read_model_description(real_fmus[name])
        variables = {v.name: v for v in md.modelVariables}
        assert [v.name for v in md.modelVariables if v.causality == "input"] == list(inputs)
        assert [v.name for v in md.modelVariables if v.causality == "output"] == list(outputs)
        units = ["N"] * 4 if len(outputs) == 4 else list(STATE_UNITS)
        assert [variables[n].unit for n in inputs] == units and [variables[n].unit for n in outputs] == units
        for parameter, (default, unit, _) in table.items():
            variable = variables[parameter]
            assert variable.causality == "parameter" and variable.variability == "tunable"
            assert variable.type == ("Integer" if isinstance(default, int) else "Real")
            assert float(variable.start) == default
            if variable.type == "Real":
                assert variable.unit == (unit or None)
        for unknown in md.outputs:
            # each signal on its own channel: <name> depends on <name>_in only
            deps = [v.name for v in unknown.dependencies or []]
            assert deps == ([unknown.variable.name + "_in"] if feedthrough else []), (name, unknown.variable.name)


def test_parameter_defaults_are_the_papers():
    assert SATURATION["f_min"][0] == 0.0 and SATURATION["f_max"][0] == 1.0
    assert ACTUATOR_LAG["a"][0] == 20.0
    assert ACTUATOR_LAG["f_start"][0] == pytest.approx(0.345684, abs=5e-7) == MASS * GRAVITY / 4
    assert WIND["amplitude"][0] == pytest.approx(0.0172842, abs=5e-8) and WIND["period"][0] == 5.0
    assert {k: SENSOR[k][0] for k in AMPLITUDES} == AMPLITUDES
    assert SENSOR["sample_rate"][0] == 100.0 and isinstance(SENSOR["seed"][0], int)


@pytest.mark.parametrize("name, parameters, named", [
    ("Saturation", {"f_min": 0.8, "f_max": 0.2}, "f_min"),
    ("ActuatorLag", {"a": 0.0}, "parameter a "),
    ("Wind", {"period": 0.0}, "period"),
    ("Wind", {"amplitude": -0.1}, "amplitude"),
    ("Sensor", {"noise_v": -1.0}, "noise_v"),
    ("Sensor", {"sample_rate": 0.0}, "sample_rate"),
])
def test_invalid_parameter_is_logged_by_name_and_refuses_the_step(open_block, name, parameters, named):
    block = open_block(name, **parameters)
    assert any(named in message for message in block.errors()), block.logs
    with pytest.raises(FMICallException):
        block.step(0.0, 0.01)


# ================================================================= Saturation
def test_saturation_clips_immediately(open_block):
    block = open_block("Saturation")
    block.set(f1_in=-0.5, f2_in=0.3, f3_in=1.7, f4_in=1.0)
    assert list(block.get(FORCE_NAMES)) == [0.0, 0.3, 1.0, 1.0]       # before any step: feedthrough
    block.step(0.0, 0.01)
    assert list(block.get(FORCE_NAMES)) == [0.0, 0.3, 1.0, 1.0]
    block.set(f1_in=0.999, f2_in=1e-9, f3_in=-1e-9, f4_in=1.0 + 1e-12)  # at t = 0.01, no step needed
    assert list(block.get(FORCE_NAMES)) == [0.999, 1e-9, 0.0, 1.0]
    assert block.errors() == []


def test_saturation_limits_are_parameters(open_block):
    block = open_block("Saturation", f_min=0.1, f_max=0.5)
    block.set(f1_in=0.0, f2_in=0.2, f3_in=0.7, f4_in=-3.0)
    assert list(block.get(FORCE_NAMES)) == [0.1, 0.2, 0.5, 0.1]
    block.set(f_min=-1.0, f_max=2.0)                                   # tunable during the run
    block.step(0.0, 0.01)
    assert list(block.get(FORCE_NAMES)) == [0.0, 0.2, 0.7, -1.0]


# ================================================================= ActuatorLag
@pytest.mark.parametrize("h", [1e-3, 7e-3, 0.1])
def test_lag_step_response_is_exact_at_any_master_step(open_block, h):
    block = open_block("ActuatorLag", f_start=0.0)
    u = np.array([1.0, 1.0, 0.5, -2.0])
    times, rows = run(block, h, 1.4, lambda t: dict(zip(FORCES_IN, u)), FORCE_NAMES)
    expected = np.outer(1.0 - np.exp(-20.0 * times), u)
    np.testing.assert_allclose(rows, expected, rtol=0, atol=1e-12)
    assert rows[0].tolist() == [0.0] * 4
    assert block.errors() == []


def test_lag_starts_at_hover_has_no_feedthrough_and_tunable_a(open_block):
    block = open_block("ActuatorLag")
    hover = MASS * GRAVITY / 4
    assert block.get(FORCE_NAMES).tolist() == [hover] * 4
    block.set(f1_in=1.0, f2_in=0.0, f3_in=hover, f4_in=0.6)
    assert block.get(FORCE_NAMES).tolist() == [hover] * 4           # no direct feedthrough
    t = 0.0
    for h in (0.003, 0.05, 0.0001, 0.2):                            # variable steps
        block.step(t, h)
        t += h
    expected = np.array([1.0, 0.0, hover, 0.6]) + (hover - np.array([1.0, 0.0, hover, 0.6])) * math.exp(-20 * t)
    np.testing.assert_allclose(block.get(FORCE_NAMES), expected, rtol=0, atol=1e-15)
    block.set(a=5.0)
    block.step(t, 0.1)
    expected = np.array([1.0, 0.0, hover, 0.6]) + (expected - np.array([1.0, 0.0, hover, 0.6])) * math.exp(-0.5)
    np.testing.assert_allclose(block.get(FORCE_NAMES), expected, rtol=0, atol=1e-15)


# ================================================================= Wind
def test_wind_over_one_period(open_block):
    block = open_block("Wind")
    A, T = MASS * GRAVITY / 80, 5.0
    u = np.array([0.1, 0.2, 0.3, 0.4])
    # inputs set once: the outputs must follow the time alone
    block.set(**dict(zip(FORCES_IN, u)))
    times, rows = run(block, T / 4, T, lambda t: {}, FORCE_NAMES)
    wind = rows - u
    np.testing.assert_allclose(wind, np.outer([0.0, A, 0.0, -A, 0.0], np.ones(4)), rtol=0, atol=1e-15)

    block = open_block("Wind", amplitude=0.03, period=2.0)
    times, rows = run(block, 1e-3, 2.0, lambda t: {"f1_in": 0.5 + t}, FORCE_NAMES)
    wind = rows[:-1, 1]                                              # f2_in = 0: the wind force alone
    assert np.array_equal(rows[:, 1:], rows[:, 1:2] * np.ones(3))    # the same on every rotor
    assert abs(wind.mean()) < 1e-15
    assert wind.max() == pytest.approx(0.03, abs=1e-15) and wind.min() == pytest.approx(-0.03, abs=1e-15)
    np.testing.assert_allclose(rows[:, 0], 0.5 + times + 0.03 * np.sin(np.pi * times), rtol=0, atol=1e-15)


def test_wind_is_feedthrough_at_the_current_time(open_block):
    block = open_block("Wind", start_time=1.25)
    A = MASS * GRAVITY / 80
    assert block.get(FORCE_NAMES).tolist() == pytest.approx([A] * 4, abs=1e-17)  # w(T/4) at the start
    block.set(f1_in=0.7)
    assert block.get(["f1"])[0] == pytest.approx(0.7 + A, abs=1e-16)
    block.step(1.25, 1.25)
    assert block.get(["f1", "f2"]).tolist() == pytest.approx([0.7, 0.0], abs=1e-16)


# ================================================================= Sensor
def ms_input(t):
    """Inputs that change every millisecond and are bitwise the same at the same instant for
    every master step: the value depends on the integer millisecond count only."""
    n = round(t * 1000)
    return {name: 0.001 * n * (i + 1) - 0.3 * i for i, name in enumerate(STATE_IN)}


def inputs_at(t):
    d = ms_input(t)
    return np.array([d[name] for name in STATE_IN])


def sensor_run(open_block, h, stop=0.3, **parameters):
    block = open_block("Sensor", **parameters)
    times, rows = run(block, h, stop, ms_input, STATE_NAMES)
    assert block.errors() == []
    return times, rows


def test_sensor_samples_hold_10_ms_and_match_the_noise_scheme(open_block):
    times, rows = sensor_run(open_block, 1e-3, stop=0.5)
    unit = np.array(dist.noise_sequence(12345, 51))
    for k in range(50):
        window = rows[10 * k:10 * k + 10]
        assert np.all(window == window[0]), f"not held on [t_{k}, t_{k} + 10 ms)"
        assert np.all(rows[10 * k + 10] != window[0]), f"no new sample at t_{k + 1}"
        noise = window[0] - inputs_at(times[10 * k])                 # sampled at t_k, not later
        np.testing.assert_allclose(noise, A12 * unit[k], rtol=0, atol=1e-15)
    noise = rows[::10] - np.array([inputs_at(t) for t in times[::10]])
    assert np.all(np.abs(noise) <= A12 * (1 + 1e-12))               # bounded per group
    assert np.all(np.abs(noise).max(axis=0) > 0.8 * A12)            # and it fills the range


def test_sensor_seed(open_block):
    _, first = sensor_run(open_block, 1e-3, stop=0.1)
    _, again = sensor_run(open_block, 1e-3, stop=0.1, seed=12345)
    _, other = sensor_run(open_block, 1e-3, stop=0.1, seed=54321)
    assert np.array_equal(first, again)
    assert np.all(first[::10] != other[::10])
    unit = np.array(dist.noise_sequence(54321, 11))
    np.testing.assert_allclose(other[::10] - np.array([inputs_at(k * TS) for k in range(11)]), A12 * unit,
                               rtol=0, atol=1e-15)


def test_sensor_does_not_depend_on_the_master_step(open_block):
    held = {}
    for h in (1e-3, 2e-3, 5e-3, 1e-2):
        times, rows = sensor_run(open_block, h, stop=0.3)
        every = int(round(TS / h))
        held[h] = rows[::every]
        assert len(held[h]) == 31
    for h in (2e-3, 5e-3, 1e-2):
        assert np.array_equal(held[h], held[1e-3]), h


@pytest.mark.parametrize("h", [3e-3, 25e-3])
def test_sensor_master_step_not_dividing_the_sample_period(open_block, h):
    """Sample k is taken at the first communication point t >= t_k, from the input there,
    with the noise n_k; a step spanning several instants takes the latest."""
    times, rows = sensor_run(open_block, h, stop=0.3)
    unit = np.array(dist.noise_sequence(12345, 31))
    for t, row in zip(times, rows):
        k = math.floor(t / TS + 1e-6)
        taken = min(s for s in times if math.floor(s / TS + 1e-6) == k)   # first point at/past t_k
        np.testing.assert_allclose(row, inputs_at(taken) + A12 * unit[k], rtol=0, atol=1e-15)


def test_sensor_with_zero_amplitudes_is_the_sampled_input(open_block):
    times, rows = sensor_run(open_block, 1e-3, stop=0.1, noise_p=0.0, noise_v=0.0, noise_eta=0.0, noise_w=0.0)
    for t, row in zip(times, rows):
        assert row.tolist() == inputs_at(math.floor(t / TS + 1e-6) * TS).tolist()


def test_sensor_zero_amplitude_on_one_group_keeps_the_others(open_block):
    _, full = sensor_run(open_block, 1e-3, stop=0.1)
    _, quiet = sensor_run(open_block, 1e-3, stop=0.1, noise_v=0.0, noise_w=0.0)
    assert np.array_equal(full[:, [0, 1, 2, 6, 7, 8]], quiet[:, [0, 1, 2, 6, 7, 8]])


def test_sensor_feedthrough_at_sample_instants_only(open_block):
    block = open_block("Sensor")
    unit = np.array(dist.noise_sequence(12345, 2))
    block.set(x_in=1.0)                                 # t = 0, the instant of sample 0: re-taken
    assert block.get(["x"])[0] == pytest.approx(1.0 + 0.01 * unit[0][0], abs=1e-15)
    block.set(x_in=2.0)
    assert block.get(["x"])[0] == pytest.approx(2.0 + 0.01 * unit[0][0], abs=1e-15)
    block.step(0.0, 0.004)                              # t = 4 ms: between samples, held
    block.set(x_in=3.0)
    assert block.get(["x"])[0] == pytest.approx(2.0 + 0.01 * unit[0][0], abs=1e-15)
    block.step(0.004, 0.006)                            # t = 10 ms: sample 1 from the input now set
    block.set(x_in=4.0)
    assert block.get(["x"])[0] == pytest.approx(4.0 + 0.01 * unit[1][0], abs=1e-15)


def test_sensor_samples_even_when_not_read(open_block):
    """A master that does not read the output at t_k still gets input(t_k) + n_k held."""
    block = open_block("Sensor")
    for k in range(56):
        t = k * 1e-3
        block.set(**ms_input(t))
        block.step(t, 1e-3)
    unit = np.array(dist.noise_sequence(12345, 6))
    np.testing.assert_allclose(block.get(STATE_NAMES), inputs_at(0.05) + A12 * unit[5], rtol=0, atol=1e-15)


def test_sensor_fmu_state_rollback_repeats_the_noise(open_block):
    def record(block, start, steps, h=5e-3):
        rows = []
        for i in range(steps):
            t = start + i * h
            block.set(**ms_input(t))
            rows.append(block.get(STATE_NAMES).tolist())
            block.step(t, h)
        return rows

    block = open_block("Sensor", seed=99)
    record(block, 0.0, 7)                               # to t = 35 ms, in the middle of a hold
    state = block.fmu.getFMUstate()
    reference = record(block, 0.035, 20)
    block.fmu.setFMUstate(state)
    assert record(block, 0.035, 20) == reference
    serialized = block.fmu.serializeFMUstate(state)
    block.fmu.freeFMUstate(state)
    copy = block.fmu.deSerializeFMUstate(serialized)
    block.fmu.setFMUstate(copy)
    assert record(block, 0.035, 20) == reference
    block.fmu.freeFMUstate(copy)
    assert block.errors() == []
    fresh = open_block("Sensor", seed=99)               # and the same as an uninterrupted run
    assert record(fresh, 0.0, 7) and record(fresh, 0.035, 20) == reference
