"""Sweeps on Dask (orchestrator.studies.executors) give what the local process pool gives, bit for bit."""
import json
import shutil

import numpy as np
import pandas as pd
import pytest

from orchestrator.cli import main as cli_main
from orchestrator.studies.executors import _digest, _run_remote, bundle, run_on_dask, scenario_files
from orchestrator.studies.robustness import run_robustness
from orchestrator.results.recorder import Results
from orchestrator.studies.sweep import SEED_PARAMETER, run_sweep
from orchestrator.system import load_system, shipped_scenarios

# measured, not computed: these differ between any two runs, whatever runs them
TIMING = {"wall_time_s", "stepping_wall_time_s", "sim_seconds_per_wall_second"}


@pytest.fixture(scope="module")
def fmu_dirs(real_fmus):
    return [next(iter(real_fmus.values())).parent]


@pytest.fixture(scope="module")
def cluster():
    """A running two-worker cluster to join with ``scheduler=`` (as a remote one would be)."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as c:
        yield c


def _bits(frame: pd.DataFrame) -> list:
    """Each column as exact values: floats as their 64-bit patterns, others as they are."""
    out = []
    for name in frame.columns:
        values = frame[name].to_numpy()
        out.append((name, values.astype(np.float64).view(np.uint64).tolist() if values.dtype == np.float64
                    else [None if pd.isna(v) else v for v in values]))
    return out


def _same_sweep(a, b):
    """Both sweep folders hold the same summary (bit for bit but the wall times) and the same
    per-point results and metrics."""
    sa, sb = (pd.read_parquet(d / "summary.parquet") for d in (a, b))
    assert list(sa.columns) == list(sb.columns)
    keep = [c for c in sa.columns if c not in TIMING]
    assert _bits(sa[keep]) == _bits(sb[keep])
    ca, cb = ((d / "summary.csv").read_text().splitlines() for d in (a, b))
    assert ca[0] == cb[0] and len(ca) == len(cb) == len(sa) + 1
    for folder in sa["folder"]:
        ra, rb = Results.read(a / folder), Results.read(b / folder)
        assert ra.columns == rb.columns
        assert np.array_equal(ra.time.view(np.uint64), rb.time.view(np.uint64))
        assert np.array_equal(ra.data.view(np.uint64), rb.data.view(np.uint64))
        ma, mb = ({k: v for k, v in r.metrics.items() if k not in TIMING} for r in (ra, rb))
        assert ma == mb
    ja, jb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    for pa_, pb_ in zip(ja["points"], jb["points"]):
        for p in (pa_, pb_):
            for key in TIMING:
                p["metrics"].pop(key, None)
        assert pa_ == pb_
    assert ja.get("statistics") == jb.get("statistics")
    return sa


def test_local_cluster_of_two_workers_gives_the_process_pools_summary_bit_for_bit(fmu_dirs, tmp_path):
    grid = {"controller.eps1": ["0.7", "1.0"]}
    kwargs = dict(out_dir=None, workers=2, stop_time=0.5, seeds=2, fmu_dirs=fmu_dirs)
    rows = {}
    for executor in ("process", "dask"):
        kwargs["out_dir"] = tmp_path / executor
        rows[executor] = run_sweep("practical-rf", grid, executor=executor, **kwargs)
    summary = _same_sweep(tmp_path / "process", tmp_path / "dask")
    # one row per point: parameters, seed, status and metrics, in grid order, readable in one call
    assert summary["controller.eps1"].tolist() == [0.7, 0.7, 1.0, 1.0]
    assert summary[SEED_PARAMETER].tolist() == [1, 2, 1, 2]
    assert summary["status"].tolist() == [r["status"] for r in rows["process"]] == [r["status"] for r in rows["dask"]]
    assert len(set(summary["max_force"])) == 4                            # the seeds differ
    assert all((tmp_path / "dask" / f / "results.parquet").is_file() for f in summary["folder"])
    # summary.csv: the same columns and values
    text = pd.read_csv(tmp_path / "dask" / "summary.csv")
    assert list(text.columns) == list(summary.columns)
    for name in ("controller.eps1", SEED_PARAMETER, "max_force", "rms_position_error_window"):
        assert text[name].tolist() == summary[name].tolist()


def test_joining_a_running_cluster_reports_failed_points_and_ships_the_files(fmu_dirs, tmp_path, cluster, capsys):
    # the paper's literal Section 6 noise breaks the loop down at t ~ 0.48 s: a failed point
    # not -q: -q prints no line per point, and the per-point breakdown lines are checked here
    args = ["sweep", "paper-practical-rf", "--no-build", "--fmu-dir", str(fmu_dirs[0]), "--stop-time", "0.6",
            "--grid", "controller.eps1=1.0,2.0", "--no-plot", "--workers", "2"]
    assert cli_main(args + ["--out", str(tmp_path / "process")]) == 1
    capsys.readouterr()
    assert cli_main(args + ["--scheduler", cluster.scheduler_address, "--results-format", "csv",
                            "--out", str(tmp_path / "dask")]) == 1
    out, err = capsys.readouterr()
    assert f"dask: scheduler {cluster.scheduler_address} with 2 workers; dashboard http" in err
    summary = _same_sweep(tmp_path / "process", tmp_path / "dask")
    assert "failed" in summary["status"].tolist()
    failed = summary.loc[summary["status"] == "failed", "folder"].tolist()
    assert failed and all(f"{folder}: broke down at t = " in out + err for folder in failed)
    assert (tmp_path / "dask" / failed[0] / "results.csv").is_file()        # written up to the breakdown


def test_a_task_runs_from_the_shipped_copies_alone(fmu_dirs, tmp_path):
    """No shared file system: the bundle holds the scenario chain and the FMUs; a task run from it
    after the originals are gone gives the same results."""
    scenarios = tmp_path / "scenarios"
    scenarios.mkdir()
    for name in ("paper-ideal", "paper-ideal-sweep"):
        shutil.copy(shipped_scenarios()[name], scenarios / f"{name}.toml")
    local_fmus = tmp_path / "fmus"
    shutil.copytree(fmu_dirs[0], local_fmus)
    scenario = scenarios / "paper-ideal-sweep.toml"
    system = load_system(scenario, fmu_dirs=[local_fmus], stop_time=0.2)
    assert scenario_files(scenario) == [scenario.resolve(), (scenarios / "paper-ideal.toml").resolve()]
    files = bundle(system)
    assert sorted(p.rsplit("/", 1)[1] for p in files) == sorted(
        ["paper-ideal.toml", "paper-ideal-sweep.toml"] + [inst.fmu.name for inst in system.instances.values()])
    task = dict(index=0, folder="000_x", point={"controller.eps1": 0.4}, case=None, scenario=str(scenario),
                overrides={"controller.eps1": 0.4}, experiment={"stop_time": 0.2}, fmu_dirs=[str(local_fmus)],
                out_dir=str(tmp_path / "unused"), log_level=30, reference=False, results_format="parquet")
    expected = run_sweep(scenario, points=[{"controller.eps1": 0.4}], out_dir=tmp_path / "here", workers=1,
                         stop_time=0.2, fmu_dirs=[local_fmus])[0]
    shutil.rmtree(scenarios)
    shutil.rmtree(local_fmus)
    row, written = _run_remote(task, _digest(files), files)
    assert row["status"] == "completed", row["error"]
    assert sorted(written) == ["metrics.json", "results.parquet"]
    assert not (tmp_path / "unused").exists()                             # the client writes, not the task
    assert {k: v for k, v in row["metrics"].items() if k not in TIMING} == \
        {k: v for k, v in expected["metrics"].items() if k not in TIMING}
    here = (tmp_path / "here" / "000_controller.eps1=0.4" / "results.parquet").read_bytes()
    assert written["results.parquet"] == here


def test_robustness_on_dask_and_a_task_that_raises_becomes_an_error_row_of_its_point(fmu_dirs, tmp_path, cluster):
    maps = {}
    for executor in ("process", "dask"):
        maps[executor] = run_robustness("practical-rf", scales=[0.0, 1.0], eps1=[1.0], seeds=1, stop_time=0.5,
                                        out_dir=tmp_path / executor, workers=2, fmu_dirs=fmu_dirs, fmt=None,
                                        executor=executor, scheduler=cluster.scheduler_address
                                        if executor == "dask" else None)
    assert maps["process"]["cells"] == maps["dask"]["cells"]
    assert [c["survived"] for c in maps["dask"]["cells"]] == [1, 0]      # s = 1 is the printed noise
    _same_sweep(tmp_path / "process", tmp_path / "dask")
    # a task that fails on the worker itself (here: no usable FMU folder list) is reported by its point
    system = load_system("paper-ideal", fmu_dirs=fmu_dirs, stop_time=0.2)
    task = dict(index=7, folder="007_controller.eps1=0.4", point={"controller.eps1": 0.4}, case=None,
                scenario=str(system.file), overrides={}, experiment={}, fmu_dirs=42, out_dir=str(tmp_path / "x"),
                log_level=30, reference=False, results_format="parquet")
    (row,) = run_on_dask([task], system, workers=1, scheduler=cluster.scheduler_address, announce=None)
    assert (row["index"], row["folder"], row["parameters"], row["status"]) == \
        (7, "007_controller.eps1=0.4", {"controller.eps1": 0.4}, "error")
    assert row["error"].startswith("TypeError on the Dask cluster")
