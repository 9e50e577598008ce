"""orchestrator.results.recorder: non-finite metrics are written as JSON null, and a run without a single
recorded row still writes a readable results file (the header) and metrics.json."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from orchestrator.results.recorder import Recorder, Results

COLUMNS = ["plant.x", "controller.f1"]


def _strict(text: str):
    """json.loads that refuses the NaN / Infinity extensions Python's json would accept."""
    def refuse(token):
        raise ValueError(f"non-standard JSON constant {token}")
    return json.loads(text, parse_constant=refuse)


def test_non_finite_metrics_become_null_in_metrics_json(tmp_path):
    metrics = {"rms": float("nan"), "max": np.float64(np.inf), "min": -math.inf, "ok": np.float64(0.1),
               "f32": np.float32("nan"), "n": np.int64(7), "flag": np.bool_(True), "folder": Path("a/b"),
               "per_rotor": [0.25, float("nan"), np.float64(-np.inf)], "array": np.array([1.5, np.nan]),
               "nested": {"deep": (float("inf"), 2.0)}}
    time = np.array([0.0, 0.5])
    Results(time, COLUMNS, np.array([[1.0, np.nan], [np.inf, 2.0]]), metrics).write(tmp_path, "csv")
    back = _strict((tmp_path / "metrics.json").read_text())
    assert back == {"rms": None, "max": None, "min": None, "ok": 0.1, "f32": None, "n": 7, "flag": True,
                    "folder": str(Path("a/b")), "per_rotor": [0.25, None, None], "array": [1.5, None],
                    "nested": {"deep": [None, 2.0]}}
    # the samples themselves keep their NaN and infinity (results.csv is not JSON)
    data = Results.read(tmp_path).data
    assert math.isnan(data[0, 1]) and data[1, 0] == math.inf


def test_a_run_without_rows_writes_the_header_only(tmp_path):
    """A Recorder that recorded nothing (a run that failed before its first communication point):
    results.csv is the header line alone, reads back with its columns and no rows, and the
    metrics are still written."""
    source = np.array([3.0, 4.0, 5.0])
    recorder = Recorder(COLUMNS, source, [2, 0], capacity=4)
    results = recorder.results({"status": "failed", "error": "at t = 0"})
    assert len(results) == 0 and results.data.shape == (0, 2)
    assert "0 points to t = - s" in repr(results)
    results.write(tmp_path, "csv")
    assert (tmp_path / "results.csv").read_text() == "time,plant.x,controller.f1\n"
    results.write_csv(tmp_path / "copy.csv")
    assert (tmp_path / "copy.csv").read_text() == "time,plant.x,controller.f1\n"
    back = Results.read(tmp_path)
    assert back.columns == COLUMNS and len(back) == 0 and back.status == "failed"
    assert back["plant.x"].shape == (0,)
    assert _strict((tmp_path / "metrics.json").read_text()) == {"status": "failed", "error": "at t = 0"}


def test_recorded_rows_are_copies_of_the_source_at_each_record(tmp_path):
    source = np.array([3.0, 4.0, 5.0])
    recorder = Recorder(COLUMNS, source, [2, 0], capacity=3)
    recorder.record(0.0)
    source[:] = [30.0, 40.0, 50.0]
    recorder.record(0.1)
    results = recorder.results()
    source[:] = 0.0
    np.testing.assert_array_equal(results.time, [0.0, 0.1])
    np.testing.assert_array_equal(results.data, [[5.0, 3.0], [50.0, 30.0]])
    with pytest.raises(KeyError, match="no column 'plant.y' in the results"):
        results["plant.y"]
