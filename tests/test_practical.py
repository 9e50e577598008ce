"""Paper Section 6 (issue 4): the practical scenarios, the breakdown report, Monte Carlo and the
robustness map. Fast tests fly fractions of a second; the @slow ones fly the full 300 s and
compare with the figures of the practical flights from an independent monolithic simulation of
the paper's model."""
import json
import math

import numpy as np
import pytest

from orchestrator import SimulationError, load_system, run
from orchestrator.cli import main as cli_main
from orchestrator.master.failure import breakdown, describe_failure, failure_condition
from orchestrator.results.recorder import Results
from orchestrator.studies.robustness import PAPER_NOISE_V, PAPER_NOISE_W, robustness_map, run_robustness
from orchestrator.studies.sweep import SEED_PARAMETER, run_sweep, seed_statistics, statistics_table

MG4 = 0.141 * 9.80665 / 4.0                       # N, hover force per rotor
WIND = 0.141 * 9.80665 / 80.0                     # N, wind amplitude per rotor
CHAIN = ("controller", "saturation", "lag", "wind", "plant")
PRACTICAL = ("practical-rf", "practical-helix", "practical-nonoise-rf", "practical-nonoise-helix",
             "paper-practical-rf", "paper-practical-helix")
# p_d(0), p_d'(0): the RF trajectory, eqs. (65)-(66), at its initial state, and the helix, eq. (72)
ON_TRAJECTORY = {1: ((0.16, 0.1, 1.1), (-1.4288e-02, 4.27808e-02, -1.264e-02)),
                 2: ((1.7, 0.0, 1.0), (0.0, 1.7 / 12.0, 1.0 / 320.0))}


@pytest.fixture(scope="module")
def fmu_dirs(real_fmus):
    return [next(iter(real_fmus.values())).parent]


def cli(*args):
    return cli_main([str(a) for a in args])


def forces(results, instance):
    return np.column_stack([results[f"{instance}.f{k}"] for k in range(1, 5)])


# ------------------------------------------------------------------ scenarios

@pytest.mark.parametrize("name", PRACTICAL)
def test_practical_scenarios_load_with_the_figure_8_chain(name, fmu_dirs):
    system = load_system(name, fmu_dirs=fmu_dirs)
    assert set(system.instances) == {"trajectory", "controller", "saturation", "lag", "wind", "plant", "sensor"}
    assert system.experiment.stop_time == 300.0 and not system.warnings
    links = {(c.source, c.target) for c in system.connections}
    # sensor -> controller -> saturation -> lag -> wind -> plant -> sensor, and nothing skips a block
    assert {("sensor", "controller"), ("trajectory", "controller"), ("controller", "saturation"),
            ("saturation", "lag"), ("lag", "wind"), ("wind", "plant"), ("plant", "sensor")} == links
    for a, b in zip(("controller", "saturation", "lag", "wind"), ("saturation", "lag", "wind", "plant")):
        suffix = "" if b == "plant" else "_in"
        assert all(system.source_of(b, f"f{k}{suffix}").source == a for k in range(1, 5))
    p = system.parameter_values
    assert p["controller.eps1"] == 1.0 and p["controller.eps2"] == 1.0
    assert p["saturation.f_min"] == 0.0 and p["saturation.f_max"] == 1.0 and p["lag.a"] == 20.0
    assert p["wind.amplitude"] == pytest.approx(WIND, rel=1e-12) and p["wind.period"] == 5.0
    kind = p["trajectory.kind"]
    assert kind == (2 if "helix" in name else 1)
    noise = [p[f"sensor.noise_{g}"] for g in ("p", "v", "eta", "w")]
    start = [p[f"plant.{v}0"] for v in ("x", "y", "z", "vx", "vy", "vz")]
    if name.startswith("paper-"):
        assert noise == [0.01, 1.0, 0.05, 5.0]                  # as printed
        assert start == [0.0] * 6 and p["lag.f_start"] == 0.0   # null ICs, Simulink's default actuator state
    else:
        assert noise == ([0.0] * 4 if "nonoise" in name else [0.01, 0.0, 0.05, 0.0])
        position, velocity = ON_TRAJECTORY[kind]
        assert start == pytest.approx(list(position) + list(velocity), abs=1e-15)
        assert p["lag.f_start"] == pytest.approx(MG4, rel=1e-12)


def test_practical_sweep_covers_both_trajectories_with_the_papers_grid(fmu_dirs):
    system = load_system("practical-sweep", fmu_dirs=fmu_dirs)
    assert system.sweep == {"controller.eps1": [0.1, 0.4, 0.7, 1.0],
                            "controller.eps2": [0.5, 1.5, 2.5, 3.5, 4.5]}
    assert list(system.sweep_cases) == ["rf", "helix"]
    # each case is exactly the single-run scenario of its trajectory
    for case, scenario in (("rf", "practical-rf"), ("helix", "practical-helix")):
        single = load_system(scenario, fmu_dirs=fmu_dirs).parameter_values
        swept = load_system("practical-sweep", parameters=system.sweep_cases[case], fmu_dirs=fmu_dirs)
        assert swept.parameter_values == single


# ------------------------------------------------------------------ deterministic short flight

def test_nonoise_run_is_deterministic_and_forces_after_saturation_stay_in_limits(fmu_dirs):
    system = load_system("practical-nonoise-helix", stop_time=2.0, fmu_dirs=fmu_dirs)
    first, second = run(system), run(load_system("practical-nonoise-helix", stop_time=2.0, fmu_dirs=fmu_dirs))
    assert first.columns == second.columns
    np.testing.assert_array_equal(first.data, second.data)
    assert np.all(np.isfinite(first.data))
    commanded, saturated, lag, applied = (forces(first, i) for i in ("controller", "saturation", "lag", "wind"))
    assert np.all((saturated >= 0.0) & (saturated <= 1.0))
    np.testing.assert_array_equal(saturated, np.clip(commanded, 0.0, 1.0))
    assert np.all((lag >= 0.0) & (lag <= 1.0))
    wind = WIND * np.sin(2 * np.pi * first.time / 5.0)
    np.testing.assert_allclose(applied - lag, np.repeat(wind[:, None], 4, axis=1), atol=1e-15)
    assert lag[0] == pytest.approx([MG4] * 4)
    # the measurement without noise is the true state sampled at 100 Hz: at the samples, equal
    for v in ("x", "vz", "psi", "wz"):
        np.testing.assert_array_equal(first[f"sensor.{v}"], first[f"plant.{v}"])


# ------------------------------------------------------------------ breakdown report

def test_paper_practical_run_ends_with_a_clear_report_and_partial_results(fmu_dirs, tmp_path, capsys):
    out = tmp_path / "paper-practical-rf"
    code = cli("-q", "run", "paper-practical-rf", "--no-build", "--fmu-dir", fmu_dirs[0], "--stop-time", 5,
               "--out", out)
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: paper-practical-rf: simulation stopped at t = ")
    report = lines[0]
    for phrase in ("instance 'controller'", "fmi2Discard", "mu1 = m*xi13 =", "[condition: mu1 <= 0]",
                   "Last recorded values, at t = ", "position p = ", "commanded forces f1..f4 = ",
                   "every recorded value is finite", "results.csv, metrics.json, figures/"):
        assert phrase in report, phrase
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "failed" and metrics["completed"] is False
    failure = metrics["failure"]
    assert failure["instance"] == "controller" and failure["call"] == "fmi2DoStep"
    assert 0.0 < failure["time_s"] < 5.0
    assert breakdown(metrics) == {"time_s": failure["time_s"], "instance": "controller", "condition": "mu1 <= 0"}
    results = Results.read(out)
    assert len(results) > 10 and results.time[-1] <= failure["time_s"] < results.time[-1] + 0.01 + 1e-9
    assert np.all(np.isfinite(results.data))                  # no NaN columns
    assert (out / "figures" / "fig11_rotor_forces.png").is_file()
    assert f"t = {failure['time_s']:.6g} s of 5 s" in report


def test_the_reported_condition_is_taken_and_the_text_is_only_a_fallback():
    message = "controller: step failed at t = 1 s: mu1 = m*xi13 = -2 N <= 0: eq. (32)"
    reported = {"status": "failed", "failure": {"time_s": 1.0, "instance": "controller",
                                                "fmu_message": message, "condition": "mu1 <= 0"}}
    assert breakdown(reported) == {"time_s": 1.0, "instance": "controller", "condition": "mu1 <= 0"}
    # an FMU that reports no condition (one built by another tool): the first clause of its message
    foreign = {"status": "failed", "failure": {"time_s": 2.0, "instance": "x", "condition": None,
                                               "fmu_message": "x: step failed at t = 2 s: clock stopped: late"}}
    assert breakdown(foreign) == {"time_s": 2.0, "instance": "x", "condition": "clock stopped"}
    assert failure_condition(message) == "mu1 = m*xi13 = -2 N <= 0"     # the text is not interpreted
    assert breakdown({"status": "failed", "failure": {"time_s": 3.0, "instance": "y"}})["condition"] == "unknown"
    assert breakdown({"status": "completed"}) is None


def test_the_condition_category_is_read_by_the_slave_layer_as_the_fmus_write_it():
    from fmu_block import CONDITION_CATEGORY, condition_category
    from orchestrator.fmi import slaves

    assert slaves.CONDITION_CATEGORY == CONDITION_CATEGORY
    assert slaves.condition_of_category(condition_category("tilt beyond 1.5 rad")) == "tilt beyond 1.5 rad"
    assert condition_category("") is None
    for other in ("logStatusError", "logAll", "", "logModelError", "logModelError: ", "myTool:mu1 <= 0"):
        assert slaves.condition_of_category(other) is None, other


def test_a_non_finite_output_stops_the_run_with_its_condition(fmu_dirs, tmp_path):
    """Rotor forces of 1e308 N each: their sum, the thrust of eq. (5), overflows to infinity, so the
    Quadrotor's velocity after the first step is not finite. The FMU refuses the step rather than
    output it, and the run stops with the condition "non-finite output", at t = 0."""
    from fixtures.fmus import write_scenario

    fmu = next(iter(fmu_dirs)) / "Quadrotor.fmu"
    path = write_scenario(tmp_path, [("plant", fmu, {}, {f"f{k}": 1e308 for k in range(1, 5)})], name="overflow",
                          experiment={"stop_time": 0.1, "step": 0.01})
    with pytest.raises(SimulationError) as stopped:
        run(load_system(path), out_dir=tmp_path / "out")
    metrics = stopped.value.results.metrics
    assert metrics["status"] == "failed"
    assert metrics["failure"]["instance"] == "plant" and metrics["failure"]["time_s"] == 0.0
    assert "non-finite output(s)" in metrics["failure"]["fmu_message"]
    assert metrics["failure"]["condition"] == "non-finite output"      # reported by the FMU, not parsed
    assert breakdown(metrics) == {"time_s": 0.0, "instance": "plant", "condition": "non-finite output"}
    assert np.all(np.isfinite(stopped.value.results.data))      # the infinite values were not recorded
    report = describe_failure(stopped.value.results)
    assert "[condition: non-finite output]" in report and "instance 'plant'" in report


def test_describe_failure_without_a_quadrotor_names_the_instances_outputs():
    results = Results(np.array([0.0, 0.1]), ["gain.y"], np.array([[1.0], [2.0]]),
                      {"scenario": "toy", "stop_time_s": 1.0,
                       "failure": {"instance": "gain", "call": "fmi2DoStep", "time_s": 0.1,
                                   "status": "fmi2Error", "fmu_message": "gain: step failed at t = 0.1 s: boom"}})
    text = describe_failure(results, out_dir="somewhere")
    assert text.startswith("toy: simulation stopped at t = 0.1 s of 1 s: instance 'gain' returned fmi2Error")
    assert "because boom" in text and "gain.y = 2" in text and "to somewhere/" in text


# ------------------------------------------------------------------ Monte Carlo

def _row(seed, status, **metrics):
    row = {"index": seed, "folder": f"{seed}", "parameters": {"controller.eps1": 1.0, SEED_PARAMETER: seed},
           "status": status, "metrics": dict(metrics)}
    if status == "failed":
        row["metrics"]["failure"] = {"instance": "controller", "call": "fmi2DoStep", "time_s": metrics["t_end"],
                                     "status": "fmi2Discard", "fmu_message": "mu1 = m*xi13 = -1 N <= 0",
                                     "condition": "mu1 <= 0"}
        row["metrics"]["status"] = "failed"
    return row


def test_seed_statistics_of_known_numbers():
    rows = [_row(1, "completed", rms_position_error_window=0.01, max_force=1.0, t_end=300.0),
            _row(2, "completed", rms_position_error_window=0.03, max_force=2.0, t_end=300.0),
            _row(3, "failed", rms_position_error_window=None, max_force=6.0, t_end=1.5),
            _row(4, "failed", rms_position_error_window=None, max_force=float("nan"), t_end=0.5)]
    (group,) = seed_statistics(rows)
    assert group["seeds"] == [1, 2, 3, 4] and group["runs"] == 4 and group["completed"] == 2
    assert group["parameters"] == {"controller.eps1": 1.0}
    assert group["breakdown_times"] == [1.5, 0.5] and group["breakdown_conditions"] == {"mu1 <= 0": 2}
    rms = group["metrics"]["rms_position_error_window"]
    assert rms == pytest.approx({"n": 2, "mean": 0.02, "std": math.sqrt(2e-4), "min": 0.01, "max": 0.03})
    force = group["metrics"]["max_force"]                      # the NaN is left out
    assert force == pytest.approx({"n": 3, "mean": 3.0, "std": float(np.std([1, 2, 6], ddof=1)),
                                   "min": 1.0, "max": 6.0})
    table = statistics_table([group])
    assert "2/4" in table and "0.02 ± 0.014 [0.01, 0.03]" in table and "(n=2)" in table


def test_monte_carlo_sweep_reports_mean_and_spread_of_the_seeds(fmu_dirs, tmp_path, capsys):
    out = tmp_path / "mc"
    code = cli("-q", "sweep", "practical-rf", "--no-build", "--fmu-dir", fmu_dirs[0], "--stop-time", 0.3,
               "--seeds", 3, "--seed-start", 7, "--workers", 1, "--no-plot", "--out", out)
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [p["parameters"] for p in summary["points"]] == [{SEED_PARAMETER: s} for s in (7, 8, 9)]
    (group,) = summary["statistics"]
    assert group["seeds"] == [7, 8, 9] and group["runs"] == 3 and group["completed"] == 3
    # recompute from each run's own results.csv: true position error over the window [0.1, 0.3] s
    rms, peak = [], []
    for point in summary["points"]:
        res = Results.read(out / point["folder"])
        inside = (res.time >= 0.1 - 1e-9) & (res.time <= 0.3 + 1e-9)
        e2 = sum((res[f"trajectory.{a}_d"] - res[f"plant.{a}"]) ** 2 for a in "xyz")[inside]
        rms.append(math.sqrt(e2.mean()))
        peak.append(forces(res, "controller").max())
    assert len(set(rms)) == 3                                  # the seeds differ
    stats = group["metrics"]["rms_position_error_window"]
    assert stats["n"] == 3
    assert stats["mean"] == pytest.approx(np.mean(rms), rel=1e-12)
    assert stats["std"] == pytest.approx(np.std(rms, ddof=1), rel=1e-9)
    assert (stats["min"], stats["max"]) == pytest.approx((min(rms), max(rms)), rel=1e-12)
    assert group["metrics"]["max_force"]["mean"] == pytest.approx(np.mean(peak), rel=1e-12)
    assert (out / "statistics.csv").read_text().startswith("case,runs,completed,")


# ------------------------------------------------------------------ robustness map

def test_robustness_map_is_reproducible_from_the_seeds(fmu_dirs, tmp_path, capsys):
    args = ["-q", "robustness", "practical-rf", "--no-build", "--fmu-dir", fmu_dirs[0], "--stop-time", 0.5,
            "--scales", "0,1", "--eps1", "1.0", "--seeds", 2, "--workers", 1]
    assert cli(*args, "--out", tmp_path / "a") == 0
    assert cli(*args, "--out", tmp_path / "b", "--no-plot") == 0
    a, b = (json.loads((tmp_path / d / "robustness.json").read_text()) for d in ("a", "b"))
    assert a["cells"] == b["cells"]
    assert (tmp_path / "a" / "robustness.md").read_text() == (tmp_path / "b" / "robustness.md").read_text()
    quiet, paper = a["cells"]
    assert (quiet["scale"], quiet["noise_v"], quiet["noise_w"]) == (0.0, 0.0, 0.0)
    assert (paper["scale"], paper["noise_v"], paper["noise_w"]) == (1.0, PAPER_NOISE_V, PAPER_NOISE_W)
    assert quiet["survived"] == 2 and quiet["survival"] == 1.0 and quiet["rms"]["n"] == 2
    assert paper["survived"] == 0 and paper["conditions"] == {"mu1 <= 0": 2}   # the paper's noise: breakdown
    assert 0.0 < paper["breakdown_time_median"] < 0.5
    for name in ("robustness_survival.png", "robustness_rms.png"):
        assert (tmp_path / "a" / "figures" / name).stat().st_size > 10_000
    table = (tmp_path / "a" / "robustness.md").read_text()
    assert "| 1 | 2/2, " in table and "0/2, t_b = " in table
    # another seed gives another flight
    other = run_robustness("practical-rf", scales=[0.0], seeds=[3], eps1=[1.0], stop_time=0.5, workers=1,
                           fmu_dirs=fmu_dirs, out_dir=tmp_path / "c", fmt=None)
    assert other["cells"][0]["rms"]["mean"] not in (quiet["rms"]["min"], quiet["rms"]["max"])


def test_robustness_map_cells_from_rows():
    def row(scale, eps1, seed, status, rms=None, t=None):
        r = {"parameters": {"sensor.noise_v": scale * 1.0, "sensor.noise_w": round(scale * 5.0, 12),
                            "controller.eps1": eps1, SEED_PARAMETER: seed},
             "status": status, "metrics": {"rms_position_error_window": rms, "status": status}}
        if status == "failed":
            r["metrics"]["failure"] = {"time_s": t, "instance": "controller", "fmu_message": "mu1 = -1 N <= 0",
                                       "condition": "mu1 <= 0"}
        return r
    rows = [row(0.03, 0.1, 1, "completed", 0.05), row(0.03, 0.1, 2, "failed", t=3.0),
            row(0.03, 0.1, 3, "failed", t=5.0), row(0.0, 0.1, 1, "completed", 0.04)]
    cells = robustness_map(rows, [0.0, 0.03], [0.1])
    assert [(c["scale"], c["survived"], c["runs"]) for c in cells] == [(0.0, 1, 1), (0.03, 1, 3)]
    assert cells[1]["survival"] == pytest.approx(1 / 3) and cells[1]["breakdown_time_median"] == 4.0
    assert cells[1]["rms"]["mean"] == 0.05 and cells[1]["conditions"] == {"mu1 <= 0": 2}
    # two eps1 values by two scales, each cell told apart by its RMS: cells come eps1-major
    # (scales inner, both in the order given); a run that raised ("error", no metrics) is neither
    # a survivor nor a breakdown with a time, and is counted under its status
    rms = {(0.2, 0.0): 0.01, (0.2, 0.5): 0.02, (0.4, 0.0): 0.03, (0.4, 0.5): 0.04}
    rows = [row(s, e, 1, "completed", v) for (e, s), v in rms.items()]
    rows.append(row(0.5, 0.4, 2, "error") | {"metrics": {}})
    cells = robustness_map(rows, [0.0, 0.5], [0.2, 0.4])
    assert [(c["eps1"], c["scale"]) for c in cells] == [(0.2, 0.0), (0.2, 0.5), (0.4, 0.0), (0.4, 0.5)]
    assert [c["rms"]["mean"] for c in cells] == [0.01, 0.02, 0.03, 0.04]
    last = cells[-1]
    assert (last["runs"], last["survived"], last["survival"]) == (2, 1, 0.5)
    assert last["conditions"] == {"error": 1} and last["breakdown_time_median"] is None
    assert all(c["survival"] == 1.0 for c in cells[:-1])


# ------------------------------------------------------------------ full flights vs the independent simulation

@pytest.mark.slow
@pytest.mark.parametrize("name, spec_rms", [("practical-nonoise-rf", 0.0137), ("practical-nonoise-helix", 0.0133)])
def test_nonoise_flights_reproduce_the_spec_rms(name, spec_rms, fmu_dirs):
    """The independent simulation's rows "no noise, start on trajectory, actuator mg/4": RMS ||p~||
    over [50, 300] s, max f_cmd 1.006 N, max f_act 0.779 N, no saturation, min mu1 0.887 N. Tolerance
    3 % on the RMS: that simulation integrates every block at every RK4 stage, the co-simulation holds signals over each 1 ms step."""
    # every master step recorded (the force peak 1.006 N lasts a few ms at t = 0.02 s), few columns
    record = (["plant.x", "plant.y", "plant.z", "trajectory.x_d", "trajectory.y_d", "trajectory.z_d", "controller.mu1"]
              + [f"{i}.f{k}" for i in ("controller", "saturation", "lag", "wind") for k in range(1, 5)])
    results = run(load_system(name, output_interval=0.001, record=record, fmu_dirs=fmu_dirs))
    m = results.metrics
    assert m["status"] == "completed" and m["rms_window"] == [50.0, 300.0]
    assert m["rms_position_error_window"] == pytest.approx(spec_rms, rel=0.03)
    assert m["max_force"] == pytest.approx(1.006, abs=0.005)
    assert m["max_force_lag"] == pytest.approx(0.779, abs=0.005)
    assert m["saturated_fraction_any"] < 0.0015                   # the independent simulation's 0.000 (3 decimals)
    assert m["min_mu1"] == pytest.approx(0.887, abs=0.01)
    saturated, applied = forces(results, "saturation"), forces(results, "wind")
    assert np.all((saturated >= 0.0) & (saturated <= 1.0))
    assert np.all((applied >= -WIND) & (applied <= 1.0 + WIND))  # lag output in [0, 1] plus the wind


# ------------------------------------------------------------------ sweep cases and figures

def test_practical_sweep_runs_both_cases_into_subfolders_and_draws_them(fmu_dirs, tmp_path):
    from orchestrator.views.plots import plot_sweep

    out = tmp_path / "ps"
    rows = run_sweep("practical-sweep", {"controller.eps1": ["0.7", "1.0"], "controller.eps2": ["2.5", "3.5"]},
                     out_dir=out, workers=1, stop_time=0.3, fmu_dirs=fmu_dirs)
    assert [(r["case"], r["folder"]) for r in rows][:2] == [
        ("rf", "rf/000_controller.eps1=0.7_controller.eps2=2.5"), ("rf", "rf/001_controller.eps1=0.7_controller.eps2=3.5")]
    assert [r["case"] for r in rows] == ["rf"] * 4 + ["helix"] * 4
    assert rows[4]["folder"] == "helix/000_controller.eps1=0.7_controller.eps2=2.5"
    assert all(r["status"] == "completed" for r in rows)
    for case, x0 in (("rf", 0.16), ("helix", 1.7)):
        summary = json.loads((out / case / "summary.json").read_text())
        assert summary["case"] == case and len(summary["points"]) == 4
        assert Results.read(out / case / summary["points"][0]["folder"])["plant.x"][0] == x0
    top = json.loads((out / "summary.json").read_text())
    assert list(top["cases"]) == ["rf", "helix"] and len(top["points"]) == 8
    names = {p.relative_to(out).as_posix() for p in plot_sweep(out)}
    for case in ("rf", "helix"):
        assert {f"{case}/figures/sweep_errors.png", f"{case}/figures/sweep_grid_rms.png",
                f"{case}/figures/heatmap_force_hf_power.png"} <= names


def test_moving_rms():
    from orchestrator.views.plots import moving_rms

    t = np.arange(0.0, 10.0, 0.01)
    np.testing.assert_allclose(moving_rms(t, np.full(t.size, -3.0), 1.0), 3.0)
    y = np.sin(2 * np.pi * 5.0 * t)
    assert moving_rms(t, y, 1.0)[200:] == pytest.approx(np.full(t.size - 200, math.sqrt(0.5)), abs=2e-3)
    assert moving_rms(t, y, 1.0)[0] == 0.0
