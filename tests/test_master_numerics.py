"""The master's numerics pinned against independent calculations (issue 18, item 5).

Each test recomputes, with its own code, what the master must have done, from what the run
recorded, and fails on a change of the rule:

- the step-size control law (``master.step_control``): every attempted step of a flight (the
  accepted ones are steps.csv's rows; the rejected ones are seen by wrapping the algorithm's
  ``step``) follows from the previous attempt by h_new = h * min(2, max(0.2, 0.9 *
  (tol / est)^(1/(p+1)))), clipped to [h_min, h_max], then shortened to land on the next
  recording instant; a rejected step is repeated from the same t with h * max(0.2, 0.9 *
  (tol / est)^(1/(p+1))). This pins the growth cap, the shrink floor, the exponent and the
  repeat step;
- the error estimate's normalisation max |y^c - y^p| / (1 + |y^c|);
- a stop time off the recording grid (the stop time is recorded too, fixed step and adaptive);
- an output interval that is a whole multiple of the step only after rounding (0.3 / 0.1);
- the column order of a results file read with a column selection (the file's order);
- t5 / t1% at a sample exactly on the threshold (strict: a sample equal to it is not below).
"""
import numpy as np
import pytest

from orchestrator.analysis.metrics import time_stays_below
from orchestrator.master.algorithms import PredictorCorrector, error_norm
from orchestrator.master.runner import Master, run
from orchestrator.master.step_control import record_times
from orchestrator.results.store import read_results, write_results
from orchestrator.system import load_system
from orchestrator.system.model import Experiment


def _expected_try(h: float, t: float, events: np.ndarray) -> float:
    """The step tried from t with the proposed h: the rule that lands steps on the events."""
    target = events[np.searchsorted(events, t + 1e-12 * max(1.0, abs(t)), side="right")]
    remaining = target - t
    if h >= remaining * (1.0 - 1e-9):
        return remaining
    if h > 0.5 * remaining:
        return 0.5 * remaining
    return h


def _attempts(monkeypatch, system) -> tuple[list, Master]:
    """Fly ``system``; every step the algorithm is asked to take: (t, h, error estimate)."""
    attempts = []
    original = PredictorCorrector.step

    def step(self, t, h, k, states_saved=False):
        original(self, t, h, k, states_saved=states_saved)
        attempts.append((t, h, self.last_error))

    monkeypatch.setattr(PredictorCorrector, "step", step)
    with Master(system) as master:
        master.run()
    return attempts, master


@pytest.mark.parametrize("tolerance, first_step", [(1e-7, 0.05), (1e-3, 0.001)])
def test_every_step_follows_the_control_law(monkeypatch, real_fmus, tolerance, first_step):
    fmu_dir = next(iter(real_fmus.values())).parent
    system = load_system("paper-ideal", stop_time=0.3, step=first_step, output_interval=0.05, max_step=0.05,
                         algorithm="predictor-corrector", tolerance=tolerance, corrector_iterations=1,
                         fmu_dirs=[fmu_dir])
    attempts, master = _attempts(monkeypatch, system)
    exp = system.experiment
    h_min, h_max, exponent = exp.step * 1e-3, exp.max_step, 1.0 / 3.0     # extrapolated predictor: p = 2
    events = np.array([j * 0.05 for j in range(7)])
    accepted = [(t, h, e) for t, h, e in attempts if not (e > tolerance and h > h_min * (1 + 1e-9))]
    rejected = len(attempts) - len(accepted)
    # the accepted attempts are the steps.csv rows, the rejected ones the metrics' count
    assert [tuple(row) for row in master.step_log] == accepted
    assert rejected == master.rejected_steps
    if tolerance == 1e-7:
        assert rejected >= 1, "this flight is meant to reject its first step"
    else:
        steps = [h for _, h, _ in accepted]
        assert any(b == 2 * a for a, b in zip(steps, steps[1:])), "this flight is meant to meet the growth cap"
    t, h = 0.0, min(exp.step, h_max)
    for k, (t_k, h_k, est) in enumerate(attempts):
        assert t_k == pytest.approx(t, abs=1e-12), f"attempt {k}: from t = {t_k}, expected {t}"
        assert h_k == pytest.approx(_expected_try(h, t, events), rel=1e-12), f"attempt {k} at t = {t_k}"
        if est > tolerance and h_k > h_min * (1 + 1e-9):          # rejected: repeated from the same t
            h = max(h_min, h_k * max(0.2, 0.9 * (tolerance / est) ** exponent))
            continue
        t = t_k + h_k
        factor = 2.0 if est == 0.0 else min(2.0, max(0.2, 0.9 * (tolerance / est) ** exponent))
        h = min(h_max, max(h_min, h_k * factor))
    assert t == pytest.approx(0.3, abs=1e-12)


def test_the_error_estimate_is_normalised_by_one_plus_the_corrected_value():
    corrected = np.array([3.0, -0.5, 10.0])
    predicted = np.array([2.0, -0.25, 10.5])
    # |dy| / (1 + |y^c|): 1 / 4, 0.25 / 1.5, 0.5 / 11 -> the first
    assert error_norm(corrected, predicted) == pytest.approx(0.25, rel=1e-15)
    assert error_norm(np.array([0.0]), np.array([1e-3])) == pytest.approx(1e-3, rel=1e-15)   # absolute below 1
    assert error_norm(np.array([1e6]), np.array([1e6 + 1.0])) == pytest.approx(1.0 / (1e6 + 1.0), rel=1e-12)
    assert error_norm(np.array([]), np.array([])) == 0.0


def test_a_stop_time_off_the_recording_grid_is_recorded(real_fmus):
    fmu_dir = next(iter(real_fmus.values())).parent
    expected = [0.0, 0.1, 0.2, 0.25]
    exp = Experiment(stop_time=0.25, step=0.05, output_interval=0.1)
    assert record_times(exp).tolist() == pytest.approx(expected, abs=1e-15)
    for loop in ("python", "auto"):              # the Python loop, and the compiled kernel where it runs
        fixed = run(load_system("paper-ideal", stop_time=0.25, step=0.05, output_interval=0.1,
                                algorithm="gauss-seidel", fmu_dirs=[fmu_dir]), loop=loop)
        assert fixed.time.tolist() == pytest.approx(expected, abs=1e-12), loop
    adaptive = run(load_system("paper-ideal", stop_time=0.25, step=0.05, output_interval=0.1, max_step=0.05,
                               algorithm="predictor-corrector", tolerance=1e-3, corrector_iterations=1,
                               fmu_dirs=[fmu_dir]))
    assert adaptive.time.tolist() == pytest.approx(expected, abs=1e-12)


def test_an_output_interval_that_is_a_multiple_of_the_step_after_rounding(real_fmus):
    """0.3 / 0.1 = 2.9999999999999996 in floating point: the output is every 3rd step, not every 2nd."""
    assert 0.3 / 0.1 < 3
    exp = Experiment(stop_time=0.9, step=0.1, output_interval=0.3)
    assert exp.steps_per_output == 3 and exp.n_steps == 9
    assert record_times(exp).tolist() == [0.0, 0.3, 0.6, 0.8999999999999999]   # start + j * interval
    fmu_dir = next(iter(real_fmus.values())).parent
    for loop in ("python", "auto"):              # the Python loop, and the compiled kernel where it runs
        results = run(load_system("paper-ideal", stop_time=0.09, step=0.01, output_interval=0.03,
                                  algorithm="gauss-seidel", fmu_dirs=[fmu_dir]), loop=loop)
        assert results.time.tolist() == pytest.approx([0.0, 0.03, 0.06, 0.09], abs=1e-12), loop


@pytest.mark.parametrize("results_format", ["parquet", "csv"])
def test_a_column_selection_reads_the_columns_in_the_files_order(tmp_path, results_format):
    time = np.array([0.0, 0.5, 1.0])
    names = ["a.x", "b.y", "c.z", "d.w"]
    data = np.arange(12, dtype=float).reshape(3, 4) + 0.25
    write_results(tmp_path, time, names, data, results_format=results_format)
    read_time, columns, values = read_results(tmp_path, columns=["d.w", "a.x", "nope", "c.z"])
    assert columns == ["a.x", "c.z", "d.w"]                      # the file's order; unknown names ignored
    assert read_time.tolist() == time.tolist()
    for j, name in enumerate(columns):
        assert values[:, j].tolist() == data[:, names.index(name)].tolist(), name


def test_a_sample_exactly_on_the_threshold_is_not_below():
    time = np.array([0.0, 0.01, 0.02, 0.03, 0.04])
    assert time_stays_below(time, np.array([1.0, 0.2, 0.05, 0.01, 0.0]), 0.05) == 0.03
    assert time_stays_below(time, np.array([1.0, 0.2, 0.0499, 0.01, 0.0]), 0.05) == 0.02
    assert time_stays_below(time, np.array([1.0, 0.2, 0.01, 0.01, 0.05]), 0.05) is None
    assert time_stays_below(time, np.array([0.01] * 5), 0.05) == 0.0
