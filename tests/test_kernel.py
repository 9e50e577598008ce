"""The compiled stepping kernel (orchestrator.master.kernel, issue 20): the same results as the Python loop,
bit for bit (results.csv compared byte by byte), on C FMUs (the benchmark's Van der Pol ring,
tests/c_fmus) and the project's pythonfmu FMUs; the same statuses, messages and partial results;
an independent oracle for a coupled ring; metrics["loop"] saying which loop ran and why.
"""
import json
import logging

import numpy as np
import pytest

import c_test_fmus
from benchmarks import trivial as native
from orchestrator.core.errors import SimulationError
from orchestrator.master import kernel
from orchestrator.master.kernel import build as kernel_build
from orchestrator.master.runner import run
from orchestrator.system import ConfigurationError, load_system

pytestmark = pytest.mark.skipif(kernel_build.compiler() is None, reason="no C compiler for the kernel")


@pytest.fixture(scope="module")
def vdp(tmp_path_factory):
    """The benchmark's C Van der Pol FMU."""
    return native.build(tmp_path_factory.mktemp("vdp"))


def both(tmp_path, system_of, name="s"):
    """Run the system ``system_of()`` with the Python loop and with the kernel, results written;
    returns {loop: (results or SimulationError, folder)}."""
    out = {}
    for loop in ("python", "kernel"):
        folder = tmp_path / f"{name}-{loop}"
        try:
            out[loop] = (run(system_of(), out_dir=folder, loop=loop), folder)
        except SimulationError as exc:
            out[loop] = (exc, folder)
    return out


def assert_identical(out):
    """results.csv byte for byte, and metrics.json equal but for the loop and the wall times."""
    (_, a), (_, b) = out["python"], out["kernel"]
    assert (a / "results.csv").read_bytes() == (b / "results.csv").read_bytes()
    ma, mb = (json.loads((f / "metrics.json").read_text()) for f in (a, b))
    assert ma["loop"]["used"] == "python" and mb["loop"] == {"used": "kernel", "reason": None}
    for m in (ma, mb):
        for key in ("loop", "wall_time_s", "stepping_wall_time_s", "sim_seconds_per_wall_second"):
            m.pop(key, None)
    assert ma == mb


def test_the_kernel_compiles_and_its_structures_match_the_python_side():
    lib = kernel.load()
    from orchestrator.master.kernel.structs import check_layout

    check_layout(lib)
    assert kernel_build.library_path(kernel_build.compiler()).is_file()


def euler_ring(mu, k, x0, h, n_steps, every):
    """The Van der Pol ring under Gauss-Seidel, computed here from the model's equations (vanderpol.c):
    instance j takes u = x of instance j-1 (the latest value), forward Euler with the input held."""
    n = len(mu)
    x, y = list(x0), [0.0] * n
    rows = [list(x)]
    for step in range(1, n_steps + 1):
        for j in range(n):      # the schedule steps vdp1, vdp2, vdp3 in turn; vdp1 takes vdp3's x at t_k
            u = x[j - 1]
            dx, dy = y[j], mu[j] * (1.0 - x[j] * x[j]) * y[j] - x[j] + k * (u - x[j])
            x[j] += h * dx
            y[j] += h * dy
        if step % every == 0:
            rows.append(list(x))
    return np.array(rows)


def test_a_coupled_ring_equals_gauss_seidel_computed_independently(tmp_path, vdp):
    path = native.scenario(tmp_path, vdp, coupled=True, stop_time=0.5, name="ring")
    system = load_system(path)
    assert system.experiment.algorithm == "gauss-seidel"
    results = run(system, loop="kernel")
    assert results.metrics["loop"]["used"] == "kernel"
    expected = euler_ring([0.5, 0.75, 1.0], 0.5, [2.0, 1.5, 1.0], 1e-3, 500, 10)
    got = np.column_stack([results[f"vdp{j}.x"] for j in (1, 2, 3)])
    # the order of the schedule decides who sees whose new value; the oracle assumes vdp1, vdp2, vdp3
    assert results.metrics["step_order"] == ["vdp1", "vdp2", "vdp3"]
    assert np.array_equal(got, expected)


@pytest.mark.parametrize("algorithm, extra", [
    ("gauss-seidel", {}), ("jacobi", {}),
    ("predictor-corrector", {"corrector_iterations": 0}),                                  # extrapolated alone
    ("predictor-corrector", {"corrector_iterations": 1}),                                  # from saved states
    ("predictor-corrector", {"corrector_iterations": 2, "predictor": "gauss-seidel"}),
])
def test_every_algorithm_gives_the_python_loops_results_bit_for_bit(tmp_path, vdp, algorithm, extra):
    path = native.scenario(tmp_path, vdp, coupled=True, stop_time=0.3, algorithm=algorithm, name="ring", **extra)
    assert_identical(both(tmp_path, lambda: load_system(path)))


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi", "predictor-corrector"])
def test_multi_rate_instances_give_the_python_loops_results(tmp_path, vdp, algorithm):
    path = native.scenario(tmp_path, vdp, coupled=True, stop_time=0.2, algorithm=algorithm, name="rates",
                           communication_steps={"vdp2": 0.004}, corrector_iterations=1)
    system = load_system(path)
    assert system.instances["vdp2"].multiplier == 4
    assert_identical(both(tmp_path, lambda: load_system(path)))


def test_warnings_are_handled_in_python_and_the_kernel_resumes(tmp_path, vdp, caplog):
    """vdp1's doStep returns fmi2Warning while |x| > 1.9 (the first steps): every warning is counted, the
    first ones logged with the instance and the time, and the run goes on, as in the Python loop."""
    path = native.scenario(tmp_path, vdp, coupled=True, stop_time=0.2, name="warn",
                           parameters={"vdp1": {"warn_above": 1.9}})
    logged, out = {}, {}
    for loop in ("python", "kernel"):
        caplog.clear()
        with caplog.at_level(logging.WARNING):
            out[loop] = (run(load_system(path), out_dir=tmp_path / loop, loop=loop), tmp_path / loop)
        logged[loop] = [r.getMessage() for r in caplog.records]
    assert_identical(out)
    counts = [out[loop][0].metrics["fmu_warnings"] for loop in ("python", "kernel")]
    assert counts[0] == counts[1] > 10
    assert logged["kernel"] == logged["python"]
    assert "vdp1: fmi2DoStep returned fmi2Warning at t = 0.001 s" in logged["kernel"]
    assert "vdp1 at t = 0.002 s [fmi2Warning]: |x| is above warn_above" in logged["kernel"]


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_requested_termination_and_a_discard_end_the_run_as_in_python(tmp_path, fmi):
    fmus = tmp_path / "fmus"
    ball, stop = c_test_fmus.build("Bouncer", fmi, fmus), c_test_fmus.build("Terminator", fmi, fmus)
    for name, parameters in (("ends", {"terminate_at": 0.35}), ("fails", {"discard_at": 0.25})):
        path = tmp_path / f"{name}.toml"
        path.write_text(f'connections = []\n[experiment]\nstop_time = 1.0\nstep = 0.01\noutput_interval = 0.05\n'
                        f'[[instance]]\nname = "ball"\nfmu = "{ball}"\n[[instance]]\nname = "stop"\nfmu = "{stop}"\n'
                        f'[instance.parameters]\n' + "".join(f"{k} = {v}\n" for k, v in parameters.items()))
        out = both(tmp_path, lambda: load_system(path), name)
        assert_identical(out)
        python, kernel_result = out["python"][0], out["kernel"][0]
        if name == "ends":
            assert kernel_result.metrics["status"] == "terminated"
            assert kernel_result.metrics["termination"] == {"instance": "stop", "time_s": pytest.approx(0.35)}
        else:
            assert isinstance(kernel_result, SimulationError)
            assert str(kernel_result) == str(python)
            assert (kernel_result.instance, kernel_result.time) == ("stop", pytest.approx(0.24))


def test_a_feedthrough_chain_of_real_connections_runs_in_the_kernel(tmp_path):
    """Passthrough a -> b -> c (Real only), declared in reverse: the propagation sets the inputs and
    reads the outputs; the Bouncer's height reaches c at every recorded time."""
    fmus = tmp_path / "fmus"
    ball, through = c_test_fmus.build("Bouncer", 2, fmus), c_test_fmus.build("Passthrough", 2, fmus)
    path = tmp_path / "chain.toml"
    path.write_text('connections = ["ball.h -> a.Real_in", "a.Real_out -> b.Real_in", "b.Real_out -> c.Real_in"]\n'
                    '[experiment]\nstop_time = 0.6\nstep = 0.01\nrecord = ["ball.h", "c.Real_out"]\n'
                    + "".join(f'[[instance]]\nname = "{n}"\nfmu = "{through}"\n' for n in ("c", "b", "a"))
                    + f'[[instance]]\nname = "ball"\nfmu = "{ball}"\n')
    out = both(tmp_path, lambda: load_system(path))
    assert_identical(out)
    results = out["kernel"][0]
    assert np.array_equal(results["c.Real_out"], results["ball.h"])
    assert results["ball.h"][-1] == pytest.approx(c_test_fmus.ball(0.6)[0], abs=1e-12)


def test_progress_and_on_step_see_the_same_points(tmp_path, vdp):
    path = native.scenario(tmp_path, vdp, coupled=True, stop_time=0.05, name="hooks")
    seen = {}
    for loop in ("python", "kernel"):
        points, progress = [], []
        run(load_system(path), loop=loop, progress=progress.append, on_step=lambda t, m: points.append((t, m.k)))
        seen[loop] = (points, progress)
    assert seen["kernel"] == seen["python"]
    assert len(seen["kernel"][0]) == 51


@pytest.mark.parametrize("scenario", ["paper-ideal", "practical-nonoise-rf"])
def test_the_project_fmus_give_the_python_loops_results(tmp_path, real_fmus, scenario):
    dirs = [real_fmus["Quadrotor"].parent]
    assert_identical(both(tmp_path, lambda: load_system(scenario, stop_time=0.2, fmu_dirs=dirs)))


def test_metrics_say_which_loop_ran_and_why(tmp_path, vdp, monkeypatch):
    path = native.scenario(tmp_path, vdp, coupled=True, stop_time=0.02, name="why", algorithm="predictor-corrector",
                           corrector_iterations=1)
    assert run(load_system(path)).metrics["loop"] == {"used": "kernel", "reason": None}
    assert run(load_system(path), loop="python").metrics["loop"] == {"used": "python",
                                                                     "reason": "asked for (loop = python)"}
    adaptive = run(load_system(path, tolerance=1e-3)).metrics["loop"]
    assert adaptive["used"] == "python" and "step-size control" in adaptive["reason"]
    with pytest.raises(ConfigurationError, match="step-size control"):
        run(load_system(path, tolerance=1e-3), loop="kernel")
    monkeypatch.setattr(kernel_build, "compiler", lambda: None)
    missing = run(load_system(path)).metrics["loop"]
    assert missing == {"used": "python", "reason": "no C compiler found (cc, gcc or clang on the PATH, or $CC)"}


def test_typed_connections_run_in_the_python_loop_and_say_so(tmp_path):
    fmus = tmp_path / "fmus"
    through = c_test_fmus.build("Passthrough", 2, fmus)
    path = tmp_path / "typed.toml"
    path.write_text('connections = ["a.Integer_out -> b.Integer_in"]\n[experiment]\nstop_time = 0.02\nstep = 0.01\n'
                    + "".join(f'[[instance]]\nname = "{n}"\nfmu = "{through}"\n' for n in ("a", "b")))
    loop = run(load_system(path)).metrics["loop"]
    assert loop == {"used": "python", "reason": "a has connections of a type other than Real"}


def test_a_full_recorder_grows_and_keeps_its_rows(tmp_path, vdp):
    """The kernel returns when the recorder's arrays are full; Python makes room and it goes on."""
    from orchestrator.master.runner import Master

    path = native.scenario(tmp_path, vdp, coupled=True, stop_time=0.1, name="full")
    whole = run(load_system(path), loop="python")
    with Master(load_system(path), loop="kernel") as master:
        rec = master.recorder
        rec.time, rec.data = rec.time[:3].copy(), rec.data[:3].copy()       # room for 3 rows of 11
        results = master.run()
    assert len(results.time) == len(whole.time) == 11
    assert np.array_equal(results.data, whole.data) and np.array_equal(results.time, whole.time)


@pytest.fixture(scope="module")
def native_fmus(tmp_path_factory):
    """The project's native FMUs (C, fmus/native), FMI 2.0 and 3.0, built once: {fmi: folder}."""
    pytest.importorskip("casadi")
    import build_fmus

    out = tmp_path_factory.mktemp("native")
    names = [name for name, present in build_fmus.available().items() if present]
    for fmi in (2, 3):
        build_fmus.build(names, out / f"fmi{fmi}", fmi, native=True)
    return {fmi: out / f"fmi{fmi}" for fmi in (2, 3)}


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("scenario, algorithm", [("paper-ideal", None), ("practical-rf", "gauss-seidel"),
                                                 ("practical-rf", "jacobi"), ("practical-rf", "predictor-corrector")])
def test_the_native_fmus_give_the_python_loops_results(tmp_path, native_fmus, fmi, scenario, algorithm):
    """The native FMUs of the shipped scenarios (noise, multi-rate sensor, corrector from saved states)."""
    extra = {"algorithm": algorithm} if algorithm else {}

    def system():
        return load_system(scenario, stop_time=0.3, fmu_dirs=[native_fmus[fmi]], **extra)
    assert all("native C" in inst.model_description.generationTool for inst in system().instances.values())
    out = both(tmp_path, system)
    assert_identical(out)
    assert out["kernel"][0].metrics["fmi_versions"]["plant"] == f"{fmi}.0"
