"""docs/python-api.md's examples run as written (stop times shortened), and Results.to_pandas."""
import re
from pathlib import Path

import numpy as np
import pytest

from orchestrator.results.recorder import Results

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "python-api.md"


def _blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", PAGE.read_text(), flags=re.S)


def test_the_page_has_examples_of_each_topic():
    code = "\n".join(_blocks())
    for call in ("load_system(", "run(", "to_pandas(", "Results.read(", "plot_run(", "run_sweep(", "summary.json"):
        assert call in code, f"docs/python-api.md has no example with {call}"


def test_the_examples_run(tmp_path, monkeypatch, real_fmus):
    """Every ```python block, in order, in one namespace, in a temporary folder; stop times cut to 0.3 s."""
    monkeypatch.setenv("QUADROTOR_FMU_DIR", str(Path(next(iter(real_fmus.values()))).parent))
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for i, block in enumerate(_blocks()):
        short = re.sub(r"stop_time=\d+(\.\d+)?", "stop_time=0.3", block)
        assert short != block or "stop_time" not in block
        exec(compile(short, f"docs/python-api.md, block {i + 1}", "exec"), namespace)   # noqa: S102
    results = namespace["results"]
    assert results.status == "completed" and results.time[-1] == pytest.approx(0.3)
    assert (tmp_path / "runs" / "api-paper-ideal" / "figures").is_dir()
    assert (tmp_path / "errors.png").stat().st_size > 0
    assert [row["status"] for row in namespace["rows"]] == ["completed", "completed"]


def test_to_pandas_has_the_columns_their_types_and_the_time_index():
    time = np.array([0.0, 0.1, 0.2])
    data = np.array([[1.5, 2.0, 0.0], [2.5, 3.0, 1.0], [3.5, -4.0, 1.0]])
    results = Results(time, ["a.x", "a.n", "a.on"], data, types={"a.n": "Integer", "a.on": "Boolean"})
    frame = results.to_pandas()
    assert list(frame.columns) == ["a.x", "a.n", "a.on"]
    assert frame.index.name == "time" and list(frame.index) == [0.0, 0.1, 0.2]
    assert frame["a.x"].tolist() == [1.5, 2.5, 3.5] and frame["a.x"].dtype == np.float64
    assert frame["a.n"].tolist() == [2, 3, -4] and frame["a.n"].dtype == np.int64
    assert frame["a.on"].tolist() == [False, True, True] and frame["a.on"].dtype == bool
    assert list(results.to_pandas(["a.on", "a.x"]).columns) == ["a.on", "a.x"]
    with pytest.raises(KeyError, match="a.missing"):
        results.to_pandas(["a.missing"])
