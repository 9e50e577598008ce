"""Property tests (hypothesis) of the fault classes of docs/reliability.md, beside the validator's in
tests/test_domains.py: a random output made NaN or infinite at a random step under a random
algorithm is named with its output and time; a streamed results file cut at a random byte reads
back as the whole rows before the cut; ``--resume``'s experiment identity sees a change of any
one experiment field. Few examples each, so they stay fast.
"""
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import faulty_fmus
from orchestrator.core.errors import SimulationError
from orchestrator.master.run_identity import experiment_identity
from orchestrator.master.runner import run
from orchestrator.results import store
from orchestrator.results.rowstream import PARTIAL_NAME, RowStream
from orchestrator.system import ConfigurationError, load_system

ALGORITHMS = {"gauss-seidel": 'algorithm = "gauss-seidel"', "jacobi": 'algorithm = "jacobi"',
              "predictor-corrector": 'algorithm = "predictor-corrector"',
              "step-size control": 'algorithm = "predictor-corrector"\ntolerance = 1e-3'}
SHOWN = {"nan": "NaN", "+inf": "+inf", "-inf": "-inf"}
FIXTURES = [HealthCheck.function_scoped_fixture]


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    return faulty_fmus.build(tmp_path_factory.mktemp("faulty"))


@settings(max_examples=12, deadline=None, suppress_health_check=FIXTURES)
@given(fault=st.sampled_from(sorted(SHOWN)), at_step=st.integers(1, 9), algorithm=st.sampled_from(sorted(ALGORITHMS)),
       producer=st.sampled_from(["a", "b"]), connected=st.booleans())
def test_a_non_finite_output_at_any_step_is_named_with_its_output_and_time(fmu, tmp_path, fault, at_step, algorithm,
                                                                          producer, connected):
    """Instance ``producer``'s y turns non-finite in the doStep that ends at step ``at_step`` (of 0.1 s);
    the other one listens (or not). The error names that output and that time (under step-size
    control: the first accepted step's end at or after the fault), and no recorded row holds it."""
    other = "b" if producer == "a" else "a"
    folder = Path(tempfile.mkdtemp(dir=tmp_path))
    fault_at = 0.1 * at_step - 0.005
    path = faulty_fmus.scenario(folder, fmu, {producer: (fault, fault_at), other: ("none", 0)},
                                [f"{producer}.y -> {other}.u"] if connected else [],
                                experiment=f"stop_time = 1.0\nstep = 0.1\n{ALGORITHMS[algorithm]}")
    with pytest.raises(SimulationError) as caught:
        run(load_system(path), out_dir=folder / "out")
    found = re.fullmatch(rf"{producer}\.y is {re.escape(SHOWN[fault])} at t = (\S+) s \(a non-finite output\)",
                         str(caught.value))
    assert found, str(caught.value)
    t = float(found.group(1))
    if algorithm == "step-size control":
        assert t >= fault_at
    else:
        assert t == pytest.approx(0.1 * at_step, abs=1e-9)
    written = store.read_results(folder / "out")
    assert np.isfinite(written[2]).all() and (len(written[0]) == 0 or written[0][-1] < t)


_ROWS = st.integers(0, 40).flatmap(lambda n: st.lists(
    st.lists(st.floats(allow_nan=False, allow_infinity=False, width=64), min_size=3, max_size=3),
    min_size=n, max_size=n))


@settings(max_examples=25, deadline=None, suppress_health_check=FIXTURES)
@given(rows=_ROWS, chunks=st.lists(st.integers(1, 10), min_size=1, max_size=8), cut=st.floats(0, 1))
def test_a_streamed_file_cut_anywhere_reads_back_as_its_whole_rows(tmp_path, rows, chunks, cut):
    """Rows streamed in random chunks (``RowStream.append``), the file then cut at a random byte
    after its header (a crash mid-write): ``read_results`` gives exactly the rows whose line is
    whole, bit for bit."""
    folder = Path(tempfile.mkdtemp(dir=tmp_path))
    table = np.array(rows, dtype=float).reshape(-1, 3)
    stream = RowStream(folder, ["a.x", "a.y"])
    start = 0
    for size in chunks * (1 + len(table)):
        if start >= len(table):
            break
        stream.append(table[start:start + size, 0], table[start:start + size, 1:])
        start += size
    stream.close(remove=False)
    path = folder / PARTIAL_NAME
    text = path.read_bytes()
    header = text.index(b"\n") + 1
    keep = header + int(cut * (len(text) - header))
    path.write_bytes(text[:keep])
    whole = text[header:keep].count(b"\n")                       # the lines that end before the cut
    time, columns, data = store.read_results(folder)
    assert columns == ["a.x", "a.y"] and len(time) == whole
    assert np.array_equal(time, table[:whole, 0]) and np.array_equal(data, table[:whole, 1:])


_BASE = {"stop_time": "1.0", "step": "0.1", "algorithm": '"predictor-corrector"', "output_interval": "0.2",
         "corrector_iterations": "1", "predictor": '"extrapolated"', "record": '["a.y"]'}
_CHANGES = {"step": ["0.05", "0.025"], "algorithm": ['"gauss-seidel"', '"jacobi"'], "tolerance": ["1e-3", "1e-6"],
            "output_interval": ["0.1", "0.4"], "corrector_iterations": ["2", "3"], "predictor": ['"gauss-seidel"'],
            "record": ['["a.t"]', '["a.y", "a.t"]', "[]"]}


@settings(max_examples=20, deadline=None, suppress_health_check=FIXTURES)
@given(change=st.sampled_from(sorted(_CHANGES)).flatmap(lambda key: st.tuples(st.just(key),
                                                                             st.sampled_from(_CHANGES[key]))))
def test_resume_sees_a_change_of_any_one_experiment_field(fmu, tmp_path, change):
    """The experiment identity ``sweep --resume`` compares differs when any one field of the
    experiment changes (the parameters, start and stop are compared beside it)."""
    key, value = change
    identities = []
    for experiment in (_BASE, {**_BASE, key: value}):
        folder = Path(tempfile.mkdtemp(dir=tmp_path))
        text = "\n".join(f"{k} = {v}" for k, v in experiment.items())
        path = faulty_fmus.scenario(folder, fmu, {"a": ("none", 0)}, experiment=text)
        try:
            identities.append(experiment_identity(load_system(path)))
        except ConfigurationError as exc:        # a combination the loader refuses is no experiment
            pytest.fail(f"{key} = {value}: {exc}")
    assert identities[0] != identities[1]
