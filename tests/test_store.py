"""The results store (orchestrator.results.store): CSV and Parquet run results round-trip exactly."""
import json

import numpy as np
import pandas as pd
import pytest

from orchestrator.views import plots
from orchestrator.results.recorder import Results
from orchestrator.results.store import read_results, results_file, use_format, current_format, write_table

COLUMNS = ["plant.x", "plant.y", "controller.f1", "trajectory.x_d", "a.b.c"]


@pytest.fixture(scope="module")
def fmu_dirs(real_fmus):
    return [next(iter(real_fmus.values())).parent]


SPECIAL = np.array([0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324, -2.2250738585072014e-308,
                    1.7976931348623157e308, 0.1, 1 / 3])


def _table(rows: int = 257, seed: int = 0):
    """Time and data: every bit pattern of float64 is fair game (random 64-bit words, NaNs with
    payloads included) plus the special values (signed zero, infinities, subnormals, extremes)."""
    rng = np.random.default_rng(seed)
    time = np.cumsum(rng.uniform(1e-4, 1e-2, rows))
    data = rng.integers(0, 2**64, size=(rows, len(COLUMNS)), dtype=np.uint64).view(np.float64)
    data[: len(SPECIAL), 0] = SPECIAL
    data[:, 1] = rng.normal(size=rows)          # ordinary values
    return time, data


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def test_parquet_round_trips_every_column_bit_for_bit(tmp_path):
    time, data = _table()
    Results(time, COLUMNS, data, {"status": "completed", "x": float("nan")}).write(tmp_path, "parquet")
    assert results_file(tmp_path) == tmp_path / "results.parquet"
    assert not (tmp_path / "results.csv").exists()
    back = Results.read(tmp_path)
    assert back.columns == COLUMNS
    np.testing.assert_array_equal(_bits(back.time), _bits(time))
    np.testing.assert_array_equal(_bits(back.data), _bits(data))      # NaN payloads too
    assert back.metrics == {"status": "completed", "x": None}         # metrics.json as before
    # readable by pandas in one call: time first, the columns in order, float64, same bits
    frame = pd.read_parquet(tmp_path / "results.parquet")
    assert list(frame.columns) == ["time", *COLUMNS]
    assert all(dtype == np.float64 for dtype in frame.dtypes)
    np.testing.assert_array_equal(_bits(frame.to_numpy()), _bits(np.column_stack([time, data])))


def test_csv_round_trips_every_finite_value_exactly_and_nan_and_infinities(tmp_path):
    rng = np.random.default_rng(1)
    time = np.linspace(0.0, 3.0, 301)
    data = rng.normal(scale=10.0 ** rng.integers(-300, 300, size=(301, len(COLUMNS))))
    data[: len(SPECIAL), 0] = SPECIAL
    Results(time, COLUMNS, data).write(tmp_path, "csv")
    back = Results.read(tmp_path)
    assert back.columns == COLUMNS
    np.testing.assert_array_equal(_bits(back.time), _bits(time))
    finite = np.isfinite(data)
    np.testing.assert_array_equal(_bits(back.data[finite]), _bits(data[finite]))   # -0.0 and subnormals too
    np.testing.assert_array_equal(np.isnan(back.data), np.isnan(data))
    np.testing.assert_array_equal(back.data[np.isinf(data)], data[np.isinf(data)])


def test_writing_one_format_replaces_the_other_and_the_context_sets_the_default(tmp_path):
    time, data = _table(10)
    Results(time, COLUMNS, data).write(tmp_path)
    assert current_format() == "csv" and (tmp_path / "results.csv").is_file()
    with use_format("parquet"):
        assert current_format() == "parquet"
        Results(time, COLUMNS, data).write(tmp_path)
    assert current_format() == "csv"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json", "results.parquet"]
    with pytest.raises(ValueError, match="results format"):
        Results(time, COLUMNS, data).write(tmp_path, "hdf5")
    with pytest.raises(ValueError, match="results format"):
        with use_format("xlsx"):
            pass


def test_empty_results_and_column_selection(tmp_path):
    for fmt in ("csv", "parquet"):
        folder = tmp_path / fmt
        Results(np.zeros(0), COLUMNS, np.zeros((0, len(COLUMNS)))).write(folder, fmt)
        back = Results.read(folder)
        assert back.columns == COLUMNS and len(back) == 0
        time, data = _table(20)
        Results(time, COLUMNS, data).write(folder, fmt)
        t, names, cols = read_results(folder, columns=["trajectory.x_d", "plant.x", "nope"])
        assert names == ["plant.x", "trajectory.x_d"]                      # the file's order
        np.testing.assert_array_equal(_bits(cols[:, 1]), _bits(data[:, 3]))
        res = plots.read_results(folder, columns=["plant.y"])                # what 'plot' reads
        assert res.columns == ["plant.y"] and np.array_equal(res["plant.y"], data[:, 1])
    with pytest.raises(FileNotFoundError, match="neither results.parquet nor results.csv"):
        read_results(tmp_path)


def test_summary_table_has_the_same_columns_in_parquet_and_csv(tmp_path):
    columns = ["index", "folder", "controller.eps1", "status", "error", "rms", "completed", "n"]
    rows = [[0, "000_a", 0.1, "completed", None, 0.25, True, 3],
            [1, "001_b", 0.4, "failed", "mu1 <= 0", float("nan"), False, None]]
    write_table(tmp_path, "summary", columns, rows)
    frame = pd.read_parquet(tmp_path / "summary.parquet")
    assert list(frame.columns) == columns
    assert frame["controller.eps1"].tolist() == [0.1, 0.4] and frame["index"].dtype == np.int64
    assert frame["rms"].iloc[0] == 0.25 and np.isnan(frame["rms"].iloc[1])
    assert frame["completed"].tolist() == [True, False]
    assert frame["error"].iloc[0] is None or pd.isna(frame["error"].iloc[0])
    text = (tmp_path / "summary.csv").read_text().splitlines()
    assert text[0] == ",".join(columns)
    assert text[2] == "1,001_b,0.4,failed,mu1 <= 0,,False,"


def test_run_writes_parquet_on_request_and_plot_reads_it(fmu_dirs, tmp_path):
    from orchestrator.cli import main

    out = tmp_path / "run"
    args = ["-q", "run", "paper-ideal", "--no-build", "--fmu-dir", str(fmu_dirs[0]), "--stop-time", "0.2",
            "--no-plot", "--out", str(out)]
    assert main(args + ["--results-format", "parquet"]) == 0
    assert (out / "results.parquet").is_file() and not (out / "results.csv").exists()
    parquet = Results.read(out)
    assert main(args) == 0                                   # csv is the default for 'run'
    assert (out / "results.csv").is_file() and not (out / "results.parquet").exists()
    csv = Results.read(out)
    assert parquet.columns == csv.columns and np.array_equal(_bits(parquet.data), _bits(csv.data))
    assert json.loads((out / "metrics.json").read_text())["status"] == "completed"
    assert main(args + ["--results-format", "parquet"]) == 0
    assert main(["plot", str(out)]) == 0
    assert (out / "figures" / "fig3_path.png").is_file()


def test_a_failed_run_names_the_file_it_wrote(fmu_dirs, tmp_path, capsys):
    from orchestrator.cli import main

    out = tmp_path / "broke"
    assert main(["-q", "run", "paper-practical-rf", "--no-build", "--fmu-dir", str(fmu_dirs[0]), "--stop-time", "0.6",
                 "--no-plot", "--results-format", "parquet", "--out", str(out)]) == 1
    assert "(results.parquet, metrics.json)" in capsys.readouterr().err
    assert Results.read(out).metrics["status"] == "failed" and len(Results.read(out)) > 1


def test_writing_parquet_results_does_not_import_pandas(tmp_path):
    """A sweep point's process writes its results.parquet without importing pandas (``pyarrow.array``
    of a numpy array would: about 0.6 s in every point), and the file reads back bit for bit."""
    import subprocess
    import sys

    code = ("import sys, numpy as np\n"
            "from orchestrator.results.store import write_results\n"
            "t = np.arange(5) * 0.1\n"
            "data = np.arange(10.0).reshape(5, 2)[:, ::-1] * np.pi\n"
            f"write_results({str(tmp_path)!r}, t, ['a.x', 'b.y'], data, 'parquet')\n"
            "print('pandas' in sys.modules)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False", done.stderr
    time, columns, data = read_results(tmp_path)
    assert columns == ["a.x", "b.y"]
    assert np.array_equal(_bits(time), _bits(np.arange(5) * 0.1))
    assert np.array_equal(_bits(data), _bits(np.arange(10.0).reshape(5, 2)[:, ::-1] * np.pi))
