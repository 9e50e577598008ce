"""orchestrator.studies.sweep on small fixture FMUs: the precedence of the values of one point
(scenario < case < ``--set`` < grid), a point whose run raises (status "error", the sweep goes
on), and the summary written when the sweep is interrupted."""
import json

import numpy as np
import pytest

from fixtures.fmus import build_fixture, write_scenario
from orchestrator.master import runner as master
from orchestrator.studies.sweep import run_sweep

CASES = '''[sweep.cases.one]
"b.k" = 2.0
"c.k" = 2.0
"d.k" = 2.0
[sweep.cases.two]
"b.k" = 20.0
"c.k" = 20.0
"d.k" = 20.0
'''


@pytest.fixture(scope="module")
def gain():
    return build_fixture("FxGain")


def _scenario(folder, gain, tail=""):
    """Four gains y = k u with u = 1 and k = 1 in the scenario; b, c and d are set by the cases."""
    return write_scenario(folder, [(name, gain, {"k": 1.0}, {"u": 1.0}) for name in "abcd"],
                          experiment={"stop_time": 0.02, "step": 0.01}, tail=tail)


def _final_outputs(folder):
    from orchestrator.results.recorder import Results

    results = Results.read(folder)
    return {name: float(results[f"{name}.y"][-1]) for name in "abcd"}


def test_point_values_take_precedence_scenario_case_set_grid(tmp_path, gain):
    """a: scenario only; b: + case; c: + case + --set; d: + case + --set + grid. Checked both in the
    parameter values each run stored and in what the FMUs computed (y = k * 1)."""
    path = _scenario(tmp_path, gain, CASES)
    rows = run_sweep(path, {"d.k": [4.0, 5.0]}, out_dir=tmp_path / "out", workers=1,
                     parameters=["c.k=3", "d.k=3"], results_format="csv")
    assert [(r["case"], r["parameters"]) for r in rows] == [
        ("one", {"d.k": 4.0}), ("one", {"d.k": 5.0}), ("two", {"d.k": 4.0}), ("two", {"d.k": 5.0})]
    for row in rows:
        assert row["status"] == "completed", row["error"]
        b = {"one": 2.0, "two": 20.0}[row["case"]]
        expected = {"a": 1.0, "b": b, "c": 3.0, "d": row["parameters"]["d.k"]}
        stored = row["metrics"]["parameters"]
        assert {name: stored[f"{name}.k"] for name in "abcd"} == expected
        assert _final_outputs(tmp_path / "out" / row["folder"]) == expected


def test_a_point_whose_run_raises_is_an_error_row_and_the_sweep_goes_on(tmp_path, gain, monkeypatch):
    path = _scenario(tmp_path, gain)
    real_run = master.run

    def run(system, **kwargs):
        if system.instances["a"].parameters["k"] == 2.0:
            raise OSError("disk full (raised by the test)")
        return real_run(system, **kwargs)

    monkeypatch.setattr(master, "run", run)
    rows = run_sweep(path, {"a.k": [1.0, 2.0, 3.0]}, out_dir=tmp_path / "out", workers=1,
                     results_format="csv")
    assert [r["status"] for r in rows] == ["completed", "error", "completed"]
    assert rows[1]["error"] == "OSError: disk full (raised by the test)" and rows[1]["metrics"] == {}
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert [p["status"] for p in summary["points"]] == ["completed", "error", "completed"]
    assert summary["complete"] is True
    assert _final_outputs(tmp_path / "out" / rows[2]["folder"])["a"] == 3.0


def test_the_summary_is_written_when_the_sweep_is_interrupted(tmp_path, gain):
    path = _scenario(tmp_path, gain)
    out = tmp_path / "out"

    def interrupt_after_the_first(row):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(path, {"a.k": [1.0, 2.0, 3.0]}, out_dir=out, workers=1, results_format="csv",
                  progress=interrupt_after_the_first)
    summary = json.loads((out / "summary.json").read_text())
    statuses = [p["status"] for p in summary["points"]]
    assert statuses == ["completed", "not run", "not run"]
    assert summary["complete"] is False
    assert summary["unfinished"] == [p["folder"] for p in summary["points"][1:]]
    assert summary["points"][1]["error"] == "the sweep was interrupted before this point ran"
    csv_lines = (out / "summary.csv").read_text().splitlines()
    assert len(csv_lines) == 4 and "not run" in csv_lines[2]
    # the first point's run is there, and --resume completes the sweep
    assert np.isclose(_final_outputs(out / summary["points"][0]["folder"])["a"], 1.0)
    ran = []
    rows = run_sweep(path, {"a.k": [1.0, 2.0, 3.0]}, out_dir=out, workers=1, results_format="csv",
                     resume=True, progress=lambda row: ran.append(row["parameters"]["a.k"]))
    assert [r["status"] for r in rows] == ["completed"] * 3
    assert sorted(ran) == [1.0, 2.0, 3.0]      # progress sees the kept row too
    assert json.loads((out / "summary.json").read_text())["complete"] is True
