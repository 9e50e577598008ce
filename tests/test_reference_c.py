"""The monolithic reference's generated C right-hand side equals its Python one, bit for bit; its C
stepping (dop853.c) takes scipy's DOP853 steps, and whole integrations agree to rounding."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from quadmodel import ModelError

from orchestrator.analysis import reference_c
from orchestrator.analysis.reference import IdealLoop, choose_rhs, integrate_segment, simulate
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


def _agree(c, python, scale: float = 1e-9) -> None:
    """Two whole integrations of the same loop agree to rounding: the same samples, values within
    ``scale * (1 + |value|)``, the right-hand-side evaluations within 1 % (the C stepping sums in
    index order, numpy's dot products in theirs; the steps are scipy's up to that)."""
    assert c.columns == python.columns
    assert c.time.tobytes() == python.time.tobytes()
    assert c.data.shape == python.data.shape
    assert np.all(np.abs(c.data - python.data) <= scale * (1 + np.abs(python.data)))
    assert abs(c.metrics["rhs_evaluations"] - python.metrics["rhs_evaluations"]) \
        <= 0.01 * python.metrics["rhs_evaluations"]


@pytest.mark.parametrize("plant,controller,trajectory", LOOPS)
def test_the_c_stepping_takes_scipys_dop853_steps(plant, controller, trajectory):
    """dop853.c against scipy's DOP853 class stepped from Python over the same (bit-equal) C
    right-hand side: the same evaluations (so the same steps, rejections and dense outputs), the
    same states to rounding; scipy's tableau is what the C reads."""
    loop = IdealLoop(plant=plant, controller=controller, trajectory=trajectory)
    compiled = reference_c.CompiledLoop(loop)
    samples = np.arange(0, 101) * 0.01
    y0 = np.array(loop.initial_state)
    y_py, states_py, nfev_py, failed_py = integrate_segment(compiled.rhs, 0.0, 1.0, y0, samples, 1e-10, 1e-12)
    y_c, states_c, nfev_c, failed_c = compiled.integrate_segment(0.0, 1.0, y0, samples, 1e-10, 1e-12)
    assert failed_py is None and failed_c is None
    assert nfev_c == nfev_py
    assert np.all(np.abs(states_c - states_py) <= 1e-11 * (1 + np.abs(states_py)))
    assert np.all(np.abs(y_c - y_py) <= 1e-11 * (1 + np.abs(y_py)))


def test_the_c_stepping_keeps_scipys_sample_rules_and_too_small_step():
    """A sample on t1 and one just after it belong to the last step; t0 == t1 gives the constant
    dense output; a tolerance no step can meet ends with scipy's own message."""
    loop = IdealLoop(controller={"eps1": 0.4, "eps2": 2.5})
    compiled = reference_c.CompiledLoop(loop)
    y0 = np.array(loop.initial_state)
    samples = np.array([0.0, 0.25, 0.5, 0.5 + 1e-13])
    y_py, states_py, nfev_py, _ = integrate_segment(compiled.rhs, 0.0, 0.5, y0, samples, 1e-10, 1e-12)
    y_c, states_c, nfev_c, _ = compiled.integrate_segment(0.0, 0.5, y0, samples, 1e-10, 1e-12)
    assert nfev_c == nfev_py and states_c.shape == states_py.shape == (4, 24)
    assert np.allclose(states_c, states_py, rtol=1e-11, atol=1e-12)
    _, constant, _, failed = compiled.integrate_segment(0.5, 0.5, y0, np.array([0.5]), 1e-10, 1e-12)
    assert failed is None and constant.tobytes() == y0.reshape(1, 24).tobytes()
    from scipy.integrate import OdeSolver
    # at t = 1e10 s the spacing of the floats (2e-6 s) is above the steps the start of the
    # stiffest grid point needs: scipy's "step size too small", after the same evaluations
    stiff = reference_c.CompiledLoop(IdealLoop(controller={"eps1": 0.1, "eps2": 4.5}))
    far = 1e10 + np.array([0.0, 0.5, 1.0])
    c = stiff.integrate_segment(1e10, 1e10 + 1, y0, far, 1e-10, 1e-12)
    py = integrate_segment(stiff.rhs, 1e10, 1e10 + 1, y0, far, 1e-10, 1e-12)
    assert c[3] == py[3] == (1e10, OdeSolver.TOO_SMALL_STEP) and c[2] == py[2] and len(c[1]) == len(py[1]) == 0
    # an rtol below 100 machine epsilons is raised to it, with scipy's warning
    with pytest.warns(UserWarning, match="rtol"):
        clamped = compiled.integrate_segment(0.0, 0.5, y0, samples, 1e-18, 1e-20)
    with pytest.warns(UserWarning, match="rtol"):
        clamped_py = integrate_segment(compiled.rhs, 0.0, 0.5, y0, samples, 1e-18, 1e-20)
    assert abs(clamped[2] - clamped_py[2]) <= 0.02 * clamped_py[2]      # steps at rounding level: not equal


@pytest.mark.parametrize("controller,stop", [({"eps1": 0.1, "eps2": 4.5}, 1.0), ({"eps1": 1.0, "eps2": 0.5}, 2.0)])
def test_simulate_with_c_agrees_with_python(controller, stop):
    loop = IdealLoop(controller=controller)
    python = simulate(loop, stop, 0.01, rhs="python")
    c = simulate(loop, stop, 0.01, rhs="c")
    assert python.metrics["rhs"] == "python" and c.metrics["rhs"] == "c"
    _agree(c, python)


def test_simulate_c_stops_with_the_python_failure():
    # a hover target 30 m below: the commanded descent makes mu1 <= 0 (the thrust singularity).
    # Which evaluation finds it first depends on steps of a few microseconds whose error estimates
    # are rounding noise (a cancellation in the 13-term sum), so the C and numpy sums may step
    # differently there: the same error, found within a millisecond of each other.
    loop = IdealLoop(controller={"eps1": 0.4, "eps2": 0.5}, trajectory={"kind": 3, "z_hover": -30.0})
    python = simulate(loop, 3.0, 0.01, rhs="python")
    c = simulate(loop, 3.0, 0.01, rhs="c")
    assert python.metrics["status"] != "completed"
    assert c.metrics["status"] == python.metrics["status"]
    assert c.metrics["error"].split(": ", 1)[1].split(" = ")[0] == python.metrics["error"].split(": ", 1)[1].split(" = ")[0]
    assert "mu1" in c.metrics["error"] and "<= 0" in c.metrics["error"]
    assert abs(c.metrics["failure_time"] - python.metrics["failure_time"]) < 1e-3
    assert c.data.shape == python.data.shape


def test_a_failure_after_some_segments_keeps_the_same_rows():
    """A fast Rabinovich-Fabrikant target (sigma_o = 6/s) tilts the vehicle past 1.5 rad after 4 s:
    both keep every sample up to the last completed segment, equal to rounding, and report the
    tilt error near the same time."""
    loop = IdealLoop(trajectory={"sigma_o": 6.0})
    python = simulate(loop, 6.0, 0.01, rhs="python")
    c = simulate(loop, 6.0, 0.01, rhs="c")
    assert c.metrics["status"] == python.metrics["status"] == "failed"
    assert "measured attitude" in c.metrics["error"] and "measured attitude" in python.metrics["error"]
    assert 4.0 < python.metrics["failure_time"] < 5.0
    assert abs(c.metrics["failure_time"] - python.metrics["failure_time"]) < 1e-3
    assert len(c.time) == len(python.time) == 401
    _agree(c, python, scale=1e-8)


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
    from orchestrator.results.recorder import Results
    _agree(Results.read(outs["c"]), Results.read(outs["python"]))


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
