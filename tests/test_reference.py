"""The monolithic reference (orchestrator.analysis.reference) and the co-simulation error it measures."""
import numpy as np
import pytest

from orchestrator import ConfigurationError, load_system, run
from orchestrator.analysis.reference import IdealLoop, run_reference, simulate


def _fmu_dirs(real_fmus):
    return [next(iter(real_fmus.values())).parent]


def position_difference(a, b):
    """max over time of ||p_a - p_b|| on the common time grid."""
    assert np.allclose(a.time, b.time)
    return float(np.sqrt(sum((a[f"plant.{c}"] - b[f"plant.{c}"]) ** 2 for c in "xyz")).max())


def test_reference_reproduces_the_spec_table_a():
    """The reference values of the ideal RF flight (eps1 = 1, eps2 = 0.5) from an independent
    monolithic simulation: ||p~|| at 0, 1, 5, 10, 30, 60 s, and the force extremes."""
    ref = simulate(IdealLoop(controller={"eps1": 1.0, "eps2": 0.5}), 60.0, 0.001)
    e = np.sqrt(ref["controller.ex"] ** 2 + ref["controller.ey"] ** 2 + ref["controller.ez"] ** 2)
    at = lambda t: e[int(round(t * 1000))]  # noqa: E731
    assert at(0) == pytest.approx(1.116, abs=5e-4)
    assert at(1) == pytest.approx(0.6884, abs=5e-5)
    assert at(5) == pytest.approx(0.08772, abs=5e-6)
    assert at(10) == pytest.approx(0.00677, abs=5e-6)
    assert at(30) == pytest.approx(2.368e-07, rel=1e-3)
    assert at(60) < 1e-12
    forces = np.column_stack([ref[f"controller.f{i}"] for i in range(1, 5)])
    assert forces.max() == pytest.approx(1.3151, abs=1e-3) and forces.min() == pytest.approx(-0.4983, abs=1e-3)
    # the independent simulation's 0.3754 N is the maximum over [5, 300] s, so over [5, 60] s it is a bound
    assert 0.3 < np.abs(forces[5000:]).max() <= 0.3754 + 1e-4


def test_reference_of_a_scenario_uses_its_parameters(real_fmus, tmp_path):
    system = load_system("paper-ideal", stop_time=2.0, parameters=["controller.eps1=0.4", "plant.z0=0.5"],
                         fmu_dirs=_fmu_dirs(real_fmus))
    results = run_reference(system, tmp_path / "ref")
    assert (tmp_path / "ref" / "results.csv").is_file() and (tmp_path / "ref" / "metrics.json").is_file()
    assert results["plant.z"][0] == 0.5
    assert results.columns == system.recorded
    direct = simulate(IdealLoop(plant={"z0": 0.5}, controller={"eps1": 0.4, "eps2": 0.5}), 2.0, 0.01)
    np.testing.assert_array_equal(results["plant.z"], direct["plant.z"])


def test_reference_refuses_a_non_ideal_system(real_fmus, tmp_path):
    scenario = tmp_path / "with-saturation.toml"
    scenario.write_text('base = "paper-ideal"\n\n[[instance]]\nname = "sat"\nfmu = "Saturation.fmu"\n')
    system = load_system(scenario, fmu_dirs=_fmu_dirs(real_fmus))
    with pytest.raises(ConfigurationError, match="'sat'"):
        run_reference(system)


def _cosimulation_error(real_fmus, stop_time, steps, algorithm="gauss-seidel"):
    dirs = _fmu_dirs(real_fmus)
    ref = run_reference(load_system("paper-ideal", stop_time=stop_time, output_interval=0.01, fmu_dirs=dirs))
    errors = []
    for h in steps:
        system = load_system("paper-ideal", stop_time=stop_time, step=h, output_interval=0.01,
                             algorithm=algorithm, fmu_dirs=dirs)
        errors.append(position_difference(run(system), ref))
    return errors


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_cosimulation_error_is_first_order_in_the_master_step(real_fmus, algorithm):
    """The co-simulation converges to the monolithic reference as O(h) (input hold)."""
    coarse, fine = _cosimulation_error(real_fmus, 8.0, [2e-3, 1e-3], algorithm)
    order = np.log2(coarse / fine)
    assert fine < 4e-3                       # metres, over 8 s
    assert 0.85 < order < 1.15, (coarse, fine)


@pytest.mark.slow
def test_cosimulation_at_1ms_agrees_with_reference_over_60s(real_fmus):
    at_1ms, at_half = _cosimulation_error(real_fmus, 60.0, [1e-3, 5e-4])
    print(f"max position difference over 60 s: {at_1ms:.3e} m at 1 ms, {at_half:.3e} m at 0.5 ms, "
          f"order {np.log2(at_1ms / at_half):.3f}")
    assert at_1ms < 4e-3
    assert 0.9 < np.log2(at_1ms / at_half) < 1.1


def _solve_ivp_samples(fun, t0, t1, y0, times):
    """What the reference sampled before it stepped DOP853 itself: solve_ivp's dense output."""
    from scipy.integrate import solve_ivp

    sol = solve_ivp(fun, (t0, t1), y0, method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True)
    return sol, np.array([sol.sol(t) for t in times])


@pytest.mark.parametrize("on_steps", [False, True])
def test_the_segment_integration_is_solve_ivps_dense_output_bit_for_bit(on_steps):
    """integrate_segment takes solve_ivp's steps and samples its dense output, bit for bit, also at
    samples that fall exactly on a step boundary or at the end of the interval."""
    from orchestrator.analysis.reference import integrate_segment

    loop = IdealLoop(controller={"eps1": 0.4, "eps2": 2.5})
    y0 = np.array(loop.initial_state, float)
    times = np.arange(0, 101) * 0.01
    sol, expected = _solve_ivp_samples(loop.rhs, 0.0, 1.0, y0, times)
    if on_steps:                 # samples on the solver's own step ends (the boundary rule)
        times = np.unique(np.concatenate([sol.t[::7], [1.0]]))
        expected = np.array([sol.sol(t) for t in times])
    y1, states, nfev, failed = integrate_segment(loop.rhs, 0.0, 1.0, y0, times, 1e-10, 1e-12)
    assert failed is None
    assert states.tobytes() == expected.tobytes()
    assert y1.tobytes() == sol.y[:, -1].tobytes()
    assert nfev < sol.nfev                  # the dense outputs of the steps without a sample are not built


def test_the_reference_samples_equal_the_solve_ivp_ones_over_a_flight():
    """simulate (segments of 1 s, samples every 10 ms) against solve_ivp's dense output segment by segment."""
    loop = IdealLoop(controller={"eps1": 1.0, "eps2": 0.5})
    ref = simulate(loop, 3.0, 0.01)
    y = np.array(loop.initial_state, float)
    samples, grid = [], np.arange(301) * 0.01
    for k in range(3):
        times = grid[(grid > k) | (k == 0)]
        times = times[times <= k + 1 + 1e-12]
        sol, states = _solve_ivp_samples(loop.rhs, float(k), float(k + 1), y, times)
        samples += [loop.outputs(t, s) for t, s in zip(times, states)]
        y = sol.y[:, -1]
    assert np.asarray(samples).tobytes() == ref.data.tobytes()
