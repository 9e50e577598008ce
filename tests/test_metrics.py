"""orchestrator.analysis.metrics against hand-built signals with known answers, and against the reference
values of the ideal flight from an independent monolithic simulation of the paper's model."""
import json
import math

import numpy as np
import pytest

from orchestrator.analysis import metrics
from orchestrator.analysis.reference import IdealLoop, simulate

DT = 1e-3


class Table:
    """Minimal results object: .time, .columns, [column] (KeyError if absent)."""

    def __init__(self, time, **columns):
        self.time = np.asarray(time, float)
        self._data = {name.replace("__", "."): np.asarray(v, float) for name, v in columns.items()}
        self.columns = list(self._data)

    def __getitem__(self, column):
        return self._data[column]


def _hover_forces(n, value=0.345684):
    return {f"controller__f{k}": np.full(n, value) for k in range(1, 5)}


def test_exponential_decay_gives_rate_and_settling_time():
    t = np.arange(0.0, 10.0 + DT / 2, DT)
    res = Table(t, controller__y_norm=np.exp(-2.0 * t), controller__z_norm=3.0 * np.exp(-t),
                controller__x_norm=np.exp(-0.5 * np.maximum(t - 1.0, 0.0)) * np.minimum(1.0, 0.5 + t))
    m = metrics.compute(res)
    assert m["lambda_y"] == pytest.approx(2.0, rel=1e-9)
    assert m["t1pct_y"] == pytest.approx(math.log(100.0) / 2.0, abs=DT)
    assert m["lambda_z"] == pytest.approx(1.0, rel=1e-9)
    assert m["t1pct_z"] == pytest.approx(math.log(100.0), abs=DT)
    # ||x|| peaks at t = 1 and decays at 0.5/s, but in 10 s only to exp(-4.5) = 1.1e-2 of its peak
    assert m["lambda_x"] is None
    assert any(note.startswith("lambda_x:") and "never falls to 0.0001 of its peak" in note for note in m["notes"])
    assert m["t1pct_x"] is None


def test_t5_and_rms_of_known_signals():
    t = np.arange(0.0, 300.0 + DT / 2, DT)
    # ||p~|| = exp(-t) stays below 0.05 m from t = ln(20) s on
    ex = np.exp(-t)
    res = Table(t, controller__ex=ex, controller__ey=np.zeros_like(t), controller__ez=np.zeros_like(t),
                **_hover_forces(t.size))
    m = metrics.compute(res)
    assert m["t5"] == pytest.approx(math.log(20.0), abs=DT)
    assert m["final_position_error"] == pytest.approx(math.exp(-300.0))
    assert m["rms_window"] == [100.0, 300.0]
    # a sine of amplitude A over a whole number of periods has RMS A/sqrt(2)
    amplitude = 0.02
    ey = amplitude * np.sin(2 * np.pi * t / 4.0)
    res = Table(t, controller__ex=np.zeros_like(t), controller__ey=ey, controller__ez=np.zeros_like(t))
    m = metrics.compute(res)
    assert m["rms_position_error"] == pytest.approx(amplitude / math.sqrt(2), rel=1e-5)
    assert m["rms_position_error_window"] == pytest.approx(amplitude / math.sqrt(2), rel=1e-5)
    assert m["max_position_error"] == pytest.approx(amplitude, rel=1e-6)
    assert m["t5"] == 0.0


def test_true_error_is_used_when_a_sensor_is_in_the_loop():
    t = np.arange(0.0, 10.0, 0.01)
    zero = np.zeros_like(t)
    res = Table(t, controller__ex=zero + 0.5, controller__ey=zero, controller__ez=zero,
                plant__x=zero, plant__y=zero, plant__z=zero + 0.9, trajectory__x_d=zero,
                trajectory__y_d=zero, trajectory__z_d=zero + 1.0, sensor__x=zero)
    m = metrics.compute(res)
    assert m["position_error_source"].startswith("trajectory")
    assert m["final_position_error"] == pytest.approx(0.1)
    assert m["practical"] is True
    assert m["rms_window"] == pytest.approx([9.99 / 3, 9.99])     # [min(50, T/3), T] for practical runs


def test_force_power_above_5_hz():
    t = np.arange(0.0, 60.0, DT)
    slow = 0.3 + 0.1 * np.sin(2 * np.pi * 1.0 * t) + 0.002 * t
    fast = 0.05 * np.sin(2 * np.pi * 10.0 * t)
    forces = {f"controller__f{k}": slow + fast for k in range(1, 5)}
    m = metrics.compute(Table(t, **forces), window=(0.0, 60.0))
    # the linear trend is removed; power 0.05^2/2 of 0.1^2/2 + 0.05^2/2
    assert m["force_hf_fraction"] == pytest.approx(0.2, rel=0.01)
    assert m["force_hf_power"] == pytest.approx(0.05 ** 2 / 2, rel=0.01)
    smooth = metrics.compute(Table(t, **{f"controller__f{k}": slow for k in range(1, 5)}), window=(0.0, 60.0))
    assert smooth["force_hf_fraction"] < 1e-4
    coarse = np.arange(0.0, 60.0, 0.2)   # Nyquist 2.5 Hz: cannot see 5 Hz
    m = metrics.compute(Table(coarse, **_hover_forces(coarse.size)))
    assert m["force_hf_fraction"] is None and any("Nyquist" in n for n in m["notes"])


def test_saturation_fractions_and_force_extrema_along_the_chain():
    t = np.arange(0.0, 100.0, 0.01)
    forces = _hover_forces(t.size)
    forces["controller__f1"] = np.where(t < 25.0, 1.5, 0.3)
    forces["controller__f3"] = np.where((t >= 50.0) & (t < 60.0), -0.2, 0.3)
    chain = {f"saturation__f{k}": np.clip(forces[f"controller__f{k}"], 0, 1) for k in range(1, 5)}
    chain |= {f"lag__f{k}": chain[f"saturation__f{k}"] * 0.9 for k in range(1, 5)}
    m = metrics.compute(Table(t, **forces, **chain))
    assert m["saturated_fraction_rotor"] == pytest.approx([0.25, 0.0, 0.1, 0.0], abs=2e-4)
    assert m["saturated_fraction_any"] == pytest.approx(0.35, abs=2e-4)
    assert m["saturated_fraction_per_rotor"] == pytest.approx(0.0875, abs=1e-4)
    assert (m["max_force"], m["min_force"]) == (1.5, -0.2)
    assert (m["max_force_saturation"], m["min_force_saturation"]) == (1.0, 0.0)
    assert m["max_force_lag"] == pytest.approx(0.9)
    assert m["plant_force_source"] == "lag.f1..f4"
    assert m["max_thrust"] == pytest.approx(0.9 * (1.0 + 3 * 0.345684 - 0.345684 + 0.3))


def test_saturation_fractions_are_time_weighted_over_non_uniform_samples():
    """Dense samples while rotor 1 saturates, sparse ones after, and a short last step (a run's
    end, where the recorder adds the stop time): the fractions are of time, not of samples,
    checked against the trapezoid rule of the indicator (np.trapezoid), an independent
    quadrature. Counting samples would give about 0.42 instead of 0.05."""
    t = np.concatenate([np.arange(0.0, 10.0, 0.01), np.arange(10.0, 100.0, 0.5), [100.0, 100.003]])
    forces = _hover_forces(t.size)
    forces["controller__f1"] = np.where(t < 5.0, 1.5, 0.3)
    forces["controller__f2"] = np.where(t >= 99.9, -0.5, 0.3)     # only the last two samples
    m = metrics.compute(Table(t, **forces))
    duration = t[-1] - t[0]
    expected = [np.trapezoid(((forces[f"controller__f{k}"] > 1.0) | (forces[f"controller__f{k}"] < 0.0)).astype(float), t)
                / duration for k in range(1, 5)]
    assert expected[0] == pytest.approx(0.05, abs=1e-3)
    # np.gradient weights differ from the trapezoid's by half a sample spacing at each end
    assert m["saturated_fraction_rotor"] == pytest.approx(expected, abs=5e-4)
    assert m["saturated_fraction_any"] == pytest.approx(expected[0] + expected[1], abs=5e-4)
    assert m["saturated_fraction_per_rotor"] == pytest.approx(np.mean(expected), abs=2e-4)


def test_missing_and_non_finite_data_give_none_with_notes_never_nan():
    t = np.arange(0.0, 10.0, 0.01)
    ex = np.exp(-t)
    ex[-100:] = np.nan
    res = Table(t, controller__ex=ex, controller__ey=0 * t, controller__ez=0 * t)
    m = metrics.compute(res, stop_time=300.0)
    json.dumps(m, allow_nan=False)
    assert m["completed"] is False
    assert m["final_position_error"] is None
    assert m["rms_position_error"] is not None
    assert m["rms_position_error_window"] is None
    assert m["max_force"] is None and m["lambda_y"] is None and m["min_mu1"] is None
    notes = " ".join(m["notes"])
    for text in ("100 non-finite samples", "before the stop time", "no controller.f1..f4", "controller.y_norm",
                 "window [100, 300]"):
        assert text in notes


def test_plain_mapping_is_accepted():
    t = np.linspace(0, 1, 11)
    m = metrics.compute({"time": t, "plant.phi": -0.2 * t, "plant.theta": 0.1 * t})
    assert m["max_abs_phi"] == pytest.approx(0.2) and m["max_abs_theta"] == pytest.approx(0.1)


@pytest.fixture(scope="module")
def ideal_12s():
    return simulate(IdealLoop(), 12.0, 0.001)


def test_ideal_rf_reference_values_of_the_spec(ideal_12s):
    """The independent simulation's reference values of the ideal RF flight (eps1 = 1, eps2 = 0.5):
    ||p~|| at 1, 5, 10 s and the force extrema at t ~ 0 (1 ms samples)."""
    r = ideal_12s
    m = metrics.compute(r)
    error = np.sqrt(r["controller.ex"] ** 2 + r["controller.ey"] ** 2 + r["controller.ez"] ** 2)
    for t, expected in ((0.0, 1.116), (1.0, 0.6884), (5.0, 0.08772), (10.0, 0.00677)):
        assert error[int(round(t / 0.001))] == pytest.approx(expected, rel=1e-3)
    assert m["max_position_error"] == pytest.approx(1.116, rel=1e-3)
    assert m["min_force"] == pytest.approx(-0.4983, abs=1e-4)
    assert m["max_force"] == pytest.approx(1.3151, abs=1e-4)
    # the extrema are at t = 0
    forces = np.column_stack([r[f"controller.f{k}"] for k in range(1, 5)])
    assert r.time[np.argmin(forces.min(axis=1))] == 0.0 and r.time[np.argmax(forces.max(axis=1))] == 0.0
    assert m["min_thrust"] == pytest.approx(1.0290, abs=3e-4)   # 1.02884 at 1 ms samples
    assert m["max_thrust"] == pytest.approx(2.3101, abs=5e-4)   # 2.31036 at 1 ms samples
    assert m["min_mu1"] > 1.0
    assert m["t5"] == pytest.approx(6.10, abs=0.005)
    assert m["position_error_source"] == "controller.ex/ey/ez"
    json.dumps(m, allow_nan=False)


def test_time_scales_reproduce_the_spec_grid_row():
    """The independent simulation's time scales (t1%, lambda) of the ideal flight at eps1 = 1.0,
    eps2 = 0.5 (60 s, 10 ms samples, as it was sampled)."""
    r = simulate(IdealLoop(controller={"eps1": 1.0, "eps2": 0.5}), 60.0, 0.01)
    m = metrics.compute(r)
    assert round(m["t5"], 2) == 6.10
    assert m["lambda_y"] == pytest.approx(1.39, abs=0.02)    # 1.379 at 10 ms, 1.389 at 1 ms samples
    assert round(m["lambda_z"], 2) == 1.07
    assert round(m["lambda_x"], 3) == 0.513
    assert (round(m["t1pct_y"], 2), round(m["t1pct_z"], 2), round(m["t1pct_x"], 2)) == (0.68, 3.24, 9.00)
    table = metrics.decay_table([(1.0, 0.5, m), (0.1, 4.5, {"t5": None})])
    lines = table.splitlines()
    assert lines[0] == "| ε1, ε2 | t5 [s] | λ_y | λ_z | λ_x | t1%_y | t1%_z | t1%_x |"
    assert lines[1] == "|---|---|---|---|---|---|---|---|"
    assert lines[2].startswith("| 1.0,0.5 | 6.10 | 1.3") and lines[2].endswith("| 1.07 | 0.513 | 0.68 | 3.24 | 9.00 |")
    assert lines[3] == "| 0.1,4.5 | – | – | – | – | – | – | – |"
