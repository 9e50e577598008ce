"""compare: the largest difference of every variable between two runs, checked against small
synthetic runs whose differences are worked out by hand in the comments."""
from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from orchestrator.cli import main
from orchestrator.cli.compare_command import matching_run_line
from orchestrator.views.compare import compare_runs, position_figure
from orchestrator.results.recorder import Results

T = [0.0, 0.5, 1.0, 1.5, 2.0]
COLUMNS = ["plant.x", "plant.y", "plant.z", "controller.u"]


def _write(folder, time, columns, rows, metrics=None):
    data = np.array(rows, dtype=float).T        # rows: one list per column
    Results(np.array(time, dtype=float), columns, data, metrics or {"status": "completed"}).write(folder)
    return folder


@pytest.fixture
def pair(tmp_path):
    a = _write(tmp_path / "a", T, COLUMNS + ["a.only"],
               [[0, 1, 2, 3, 4], [0, 0, 0, 0, 0], [1, 1, 1, 1, 1], [5, 5, 5, 5, 5], [9, 9, 9, 9, 9]])
    b = _write(tmp_path / "b", T, COLUMNS + ["b.only"],
               [[0, 1, 2.5, 3, 4], [0, 0, 0, -0.2, 0], [1, 1, 1, 1, 1], [5, 5, 5, 5, 5.25], [7, 7, 7, 7, 7]])
    return a, b


def test_largest_difference_and_time_of_every_common_variable(pair):
    c = compare_runs(*pair)
    found = {d.column: d for d in c.differences}
    assert list(found) == COLUMNS                      # the common columns, in A's order
    # x: |2 - 2.5| = 0.5 at t = 1; y: |0 - (-0.2)| = 0.2 at t = 1.5; z: equal (0, first time 0);
    # u: |5 - 5.25| = 0.25 at t = 2
    assert (found["plant.x"].max_abs, found["plant.x"].time) == (0.5, 1.0)
    assert (found["plant.x"].value_a, found["plant.x"].value_b) == (2.0, 2.5)
    assert found["plant.y"].max_abs == pytest.approx(0.2) and found["plant.y"].time == 1.5
    assert (found["plant.z"].max_abs, found["plant.z"].time) == (0.0, 0.0)
    assert (found["controller.u"].max_abs, found["controller.u"].time) == (0.25, 2.0)
    assert c.only_a == ["a.only"] and c.only_b == ["b.only"] and not c.interpolated
    # ||p_A - p_B||: 0, 0, 0.5, 0.2, 0 -> 0.5 at t = 1
    assert c.largest_position_difference() == (0.5, 1.0)


def test_position_figure_draws_the_differences_computed_by_hand(pair):
    fig = position_figure(compare_runs(*pair))
    top, bottom = fig.axes[0], fig.axes[1]
    assert list(top.lines[0].get_ydata()) == [0, 0, -0.5, 0, 0]          # x_A - x_B
    assert list(top.lines[1].get_ydata()) == pytest.approx([0, 0, 0, 0.2, 0])   # y_A - y_B
    assert list(top.lines[2].get_ydata()) == [0, 0, 0, 0, 0]             # z_A - z_B
    # the norm on a log axis: only the positive values, 0.5 at t = 1 and 0.2 at t = 1.5
    assert list(bottom.lines[0].get_xdata()) == [1.0, 1.5]
    assert list(bottom.lines[0].get_ydata()) == pytest.approx([0.5, 0.2])
    assert bottom.get_yscale() == "log"


def test_a_second_run_on_other_times_is_interpolated_within_the_common_span(tmp_path):
    a = _write(tmp_path / "a", T, ["plant.x"], [[0, 1, 2, 3, 4]])
    # B at 0, 1, 2 s: x = 0, 2, 6, linear in between: 0, 1, 2, 4, 6 at A's times
    b = _write(tmp_path / "b", [0.0, 1.0, 2.0], ["plant.x"], [[0, 2, 6]])
    (d,) = compare_runs(a, b).differences
    assert (d.max_abs, d.time, d.value_b) == (2.0, 2.0, 6.0)           # |4 - 6| at t = 2
    # B only from 0.5 to 1.5 s: compared at 0.5, 1, 1.5 only, where B = 1.5, 2, 2.5 (linear in x = 2 t + 0.5)
    c = _write(tmp_path / "c", [0.5, 1.5], ["plant.x"], [[1.5, 3.5]])
    comparison = compare_runs(a, c)
    assert comparison.interpolated and list(comparison.time) == [0.5, 1.0, 1.5]
    (d,) = comparison.differences
    assert d.max_abs == pytest.approx(0.5) and d.time == 0.5           # |1 - 1.5| = |2 - 2.5| = |3 - 3.5|, first


def test_compare_command_prints_the_table_and_writes_the_figure(pair, tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", str(pair[0]), str(pair[1]), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    line = next(l for l in text.splitlines() if l.startswith("plant.x "))
    assert line.split() == ["plant.x", "0.5", "1", "2", "2.5"]
    assert "largest position difference ||p_A - p_B|| = 0.5 m at t = 1 s" in text
    assert (out / "position_difference.png").stat().st_size > 0
    rows = (out / "differences.csv").read_text().splitlines()
    assert rows[0] == "variable,max_abs_difference,time_s,value_a,value_b" and rows[1] == "plant.x,0.5,1.0,2.0,2.5"


def test_compare_refuses_a_folder_without_results(tmp_path, pair, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["compare", str(pair[0]), str(tmp_path / "empty"), "--out", str(tmp_path / "o")]) == 2
    assert "empty" in capsys.readouterr().err


def test_reference_names_its_difference_to_the_matching_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    system = SimpleNamespace(name="s", experiment=SimpleNamespace(stop_time=2.0), parameter_values={"c.k": 1.0})
    metrics = {"status": "completed", "scenario": "s", "stop_time_s": 2.0, "parameters": {"c.k": 1.0}}
    _write(tmp_path / "runs" / "s", T, ["plant.x", "plant.y", "plant.z"],
           [[0, 1, 2, 3, 4], [0, 0, 0, 0, 0], [0, 0, 0, 0, 0]], metrics)
    ref = _write(tmp_path / "runs" / "s-reference", T, ["plant.x", "plant.y", "plant.z"],
                 [[0, 1, 2, 3, 3.9], [0, 0, 0, 0, 0], [0, 0, 0, 0, 0]])
    line = matching_run_line(ref, system)
    assert line is not None and "= 0.1 m at t = 2 s" in line
    # another parameter value: not the matching run
    other = SimpleNamespace(name="s", experiment=SimpleNamespace(stop_time=2.0), parameter_values={"c.k": 2.0})
    assert matching_run_line(ref, other) is None
    (tmp_path / "runs" / "s" / "metrics.json").write_text(json.dumps(dict(metrics, stop_time_s=3.0)))
    assert matching_run_line(ref, system) is None
