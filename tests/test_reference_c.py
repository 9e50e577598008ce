"""The monolithic reference's generated C right-hand side equals its Python one, bit for bit."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from quadmodel import ModelError

from orchestrator.analysis import reference_c
from orchestrator.analysis.reference import IdealLoop, choose_rhs, simulate
from orchestrator.fmubuild import NoCompilerError, find_compiler

casadi = pytest.importorskip("casadi")
try:
    find_compiler()
except NoCompilerError:
    pytest.skip("no C compiler", allow_module_level=True)

# (plant, controller, trajectory) of the loops compared: the paper's grid corners, all three
# trajectory kinds, and off-default plant and trajectory parameters
LOOPS = [
    ({}, {"eps1": 0.1, "eps2": 4.5}, {}),
    ({}, {"eps1": 1.0, "eps2": 0.5}, {}),
    ({"m": 0.9, "Ixx": 0.02}, {"eps1": 0.4, "eps2": 2.5, "m": 0.9, "Ixx": 0.02}, {"sigma_o": 0.3, "a_o": 0.7}),
    ({}, {"eps1": 0.7, "eps2": 1.5}, {"kind": 2, "helix_radius": 1.2}),
    ({"z0": 0.5}, {"eps1": 0.4, "eps2": 0.5}, {"kind": 3, "z_hover": 2.0}),
]


def _outcome(function, *args):
    """The value of a call, or its ModelError as (message, time)."""
    try:
        return np.asarray(function(*args), dtype=float)
    except ModelError as error:
        return (str(error), error.time)


def _random_states(loop, rng, n):
    """States around the initial one, some far enough out to tilt or lose thrust."""
    base = np.array(loop.initial_state)
    scale = np.concatenate([np.full(6, 1.0), np.full(6, 0.8), np.full(9, 2.0), np.full(3, 0.5)])
    return [base + rng.normal(0.0, 1.0, 24) * scale * rng.choice([0.01, 0.3, 1.0]) for _ in range(n)]


@pytest.mark.parametrize("plant,controller,trajectory", LOOPS)
def test_rhs_bit_equal_on_random_states(plant, controller, trajectory):
    loop = IdealLoop(plant=plant, controller=controller, trajectory=trajectory)
    compiled = reference_c.CompiledLoop(loop)
    rng = np.random.default_rng(20261222)
    errors = values = 0
    for y in _random_states(loop, rng, 400):
        t = float(rng.uniform(0.0, 300.0))
        python, c = _outcome(loop.rhs, t, y), _outcome(compiled.rhs, t, y)
        if isinstance(python, tuple):
            errors += 1
            assert c == python                     # the same ModelError, message and time
        else:
            values += 1
            assert isinstance(c, np.ndarray) and c.tobytes() == python.tobytes()   # bit for bit, NaN included
    assert values > 100                    # both sides of the singularity checks were exercised
    if trajectory.get("kind", 1) == 1 and not plant:
        assert errors > 10


@pytest.mark.parametrize("plant,controller,trajectory", LOOPS[:3] + LOOPS[4:])
def test_outputs_bit_equal_on_random_states(plant, controller, trajectory):
    loop = IdealLoop(plant=plant, controller=controller, trajectory=trajectory)
    compiled = reference_c.CompiledLoop(loop)
    rng = np.random.default_rng(7)
    states = [y for y in _random_states(loop, rng, 300) if not isinstance(_outcome(loop.rhs, 0.0, y), tuple)]
    times = rng.uniform(0.0, 60.0, len(states))
    python = np.array([loop.outputs(t, y) for t, y in zip(times, states)])
    c = compiled.outputs_many(times, np.array(states))
    assert c.shape == (len(states), len(loop.columns()))
    assert c.tobytes() == python.tobytes()


def test_outputs_raise_the_python_error_of_the_first_singular_sample():
    loop = IdealLoop(controller={"eps1": 0.4, "eps2": 0.5})
    compiled = reference_c.CompiledLoop(loop)
    good = np.array(loop.initial_state)
    tilted = good.copy()
    tilted[6] = 1.55                     # roll beyond 1.5 rad
    with pytest.raises(ModelError) as python:
        loop.outputs(2.5, tilted)
    with pytest.raises(ModelError) as c:
        compiled.outputs_many(np.array([1.0, 2.5, 3.0]), np.array([good, tilted, tilted]))
    assert str(c.value) == str(python.value) and c.value.time == 2.5


@pytest.mark.parametrize("controller,stop", [({"eps1": 0.1, "eps2": 4.5}, 1.0), ({"eps1": 1.0, "eps2": 0.5}, 2.0)])
def test_simulate_with_c_equals_python_bit_for_bit(controller, stop):
    loop = IdealLoop(controller=controller)
    python = simulate(loop, stop, 0.01, rhs="python")
    c = simulate(loop, stop, 0.01, rhs="c")
    assert python.metrics["rhs"] == "python" and c.metrics["rhs"] == "c"
    assert c.metrics["rhs_evaluations"] == python.metrics["rhs_evaluations"]
    assert c.columns == python.columns
    assert c.time.tobytes() == python.time.tobytes() and c.data.tobytes() == python.data.tobytes()


def test_simulate_c_stops_with_the_python_failure():
    # a hover target 30 m below: the commanded descent makes mu1 <= 0 (the thrust singularity)
    loop = IdealLoop(controller={"eps1": 0.4, "eps2": 0.5}, trajectory={"kind": 3, "z_hover": -30.0})
    python = simulate(loop, 3.0, 0.01, rhs="python")
    c = simulate(loop, 3.0, 0.01, rhs="c")
    assert python.metrics["status"] != "completed"
    assert (c.metrics["status"], c.metrics["error"], c.metrics["failure_time"]) == \
        (python.metrics["status"], python.metrics["error"], python.metrics["failure_time"])
    assert c.data.tobytes() == python.data.tobytes()


def test_no_compiler_auto_falls_back_and_c_says_why(monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler-here")
    loop = IdealLoop()
    rhs, note = choose_rhs(loop, "auto")
    assert rhs == "python" and "no-such-compiler-here" in note
    with pytest.raises(reference_c.ReferenceCUnavailable, match="no-such-compiler-here"):
        choose_rhs(loop, "c")
    with pytest.raises(ValueError, match="'fortran'"):
        choose_rhs(loop, "fortran")
    short = simulate(loop, 0.05, 0.01, rhs="auto")
    assert short.metrics["rhs"] == "python" and short.metrics["rhs_note"] == note


def test_generated_source_is_deterministic_and_parameter_free():
    loop = IdealLoop(controller={"eps1": 0.1, "eps2": 4.5})
    other = IdealLoop(controller={"eps1": 0.7, "eps2": 2.5})
    # the parameters are an input: one library serves every point of the grid
    assert reference_c.generate_source(loop) == reference_c.generate_source(other)
    code = (
        "import sys\n"
        "from orchestrator.analysis.reference import IdealLoop\n"
        "from orchestrator.analysis import reference_c\n"
        "import hashlib\n"
        "src = reference_c.generate_source(IdealLoop())\n"
        "reference_c.CompiledLoop(IdealLoop())\n"
        "print(hashlib.sha256(src.encode()).hexdigest())\n"
        "print(sorted(m for m in sys.modules if m.startswith('orchestrator.master')))\n")
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           env={"PYTHONHASHSEED": seed, "PATH": "/usr/bin:/bin"}) for seed in ("1", "2")]
    digests = [r.stdout.splitlines()[0] for r in runs]
    assert digests[0] == digests[1] == __import__("hashlib").sha256(
        reference_c.generate_source(IdealLoop()).encode()).hexdigest()
    # the reference stays independent of the co-simulation master
    assert runs[0].stdout.splitlines()[1] == "[]"


def test_reference_cli_rhs_c_equals_python(tmp_path):
    outs = {}
    for rhs in ("c", "python"):
        out = tmp_path / rhs
        done = subprocess.run([sys.executable, "-m", "orchestrator", "reference", "paper-ideal", "--stop-time", "1",
                               "--no-plot", "--rhs", rhs, "--out", str(out)], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        assert f"({rhs})" in done.stdout
        outs[rhs] = out
        assert json.loads((out / "metrics.json").read_text())["rhs"] == rhs
    assert (outs["c"] / "results.csv").read_bytes() == (outs["python"] / "results.csv").read_bytes()


def test_reference_cli_rhs_c_without_compiler_is_one_line(tmp_path):
    env = {"CC": "no-such-compiler-here", "PATH": "/usr/bin:/bin"}
    done = subprocess.run([sys.executable, "-m", "orchestrator", "reference", "paper-ideal", "--stop-time", "0.1",
                           "--no-plot", "--rhs", "c", "--out", str(tmp_path / "r")], capture_output=True, text=True,
                          env=env)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr and "--rhs c" in done.stderr and "no-such-compiler-here" in done.stderr
    auto = subprocess.run([sys.executable, "-m", "orchestrator", "reference", "paper-ideal", "--stop-time", "0.1",
                           "--no-plot", "--out", str(tmp_path / "a")], capture_output=True, text=True, env=env)
    assert auto.returncode == 0, auto.stderr
    assert json.loads((tmp_path / "a" / "metrics.json").read_text())["rhs"] == "python"
    assert "the Python right-hand side ran" in auto.stderr
    assert math.isfinite(json.loads((tmp_path / "a" / "metrics.json").read_text())["wall_time_s"])
