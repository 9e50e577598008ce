"""benchmarks/run.py and its parts: every section is produced, the ratios are those of the
absolute figures, and the physics floor runs exactly the co-simulation's arithmetic.

The benchmark runs as ``python3 -m benchmarks.run`` from the checkout root (the documented
form); one test checks the script form ``python3 benchmarks/run.py`` as well.

No wall-clock limit anywhere: the figures are only checked to be finite and positive.
"""
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks import peers
from benchmarks.floor import PlainLoop

ROOT = Path(__file__).resolve().parents[1]

TINY = ["--quick", "--sim-time", "0.2", "--sweep-time", "0.2", "--repeats", "1"]
BREAKDOWN_MAY_BE_ZERO = {"set_s", "get_s"}     # an instance without inputs makes no setReal call


def run_benchmark(tmp_path, *options):
    out = tmp_path / "bench.json"
    done = subprocess.run([sys.executable, "-m", "benchmarks.run", *options, "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(out.read_text()), done.stdout


def numbers(node, path=()):
    """(path, value) of every number in a JSON tree."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield from numbers(value, path + (key,))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from numbers(value, path + (i,))
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        yield path, node


def at(results, path):
    node = results
    for key in path:
        node = node[key]
    return node


def printed_ratios(stdout):
    """{name: value} of the 'ratios' block of the printed table."""
    lines = stdout.split("ratios (of the medians above)\n", 1)[1].split("\n\n", 1)[0].splitlines()
    return {line.rsplit(None, 1)[0].strip(): float(line.rsplit(None, 1)[1]) for line in lines}


def check_ratios(results, stdout):
    shown = printed_ratios(stdout)
    assert len(shown) == len(results["ratios"])
    for ratio in results["ratios"]:
        expected = ratio["scale"] * at(results, ratio["numerator"]) / at(results, ratio["denominator"])
        assert ratio["value"] == pytest.approx(expected, rel=1e-12), ratio["name"]
        assert shown[ratio["name"]] == pytest.approx(expected, rel=6e-4), ratio["name"]   # printed to 4 digits


def test_quick_run_has_every_section_with_finite_positive_figures(tmp_path):
    results, stdout = run_benchmark(tmp_path, *TINY, "--skip-peers")
    for section in ("machine", "settings", "speed", "physics_floor", "bridging_floor", "breakdown", "sweep",
                    "ratios", "targets", "notes"):
        assert section in results, section
    assert "peers" not in results and "peers: skipped (--skip-peers)" in results["notes"]
    for scenario in ("paper-ideal", "practical-nonoise-rf"):
        for algorithm in ("gauss-seidel", "jacobi"):
            for kind in ("stepping", "whole_command"):
                figure = results["speed"][scenario][algorithm][kind]
                assert figure["simulated_s"] == pytest.approx(0.2)
                assert figure["us_per_master_step"] == pytest.approx(1e3 / figure["sim_s_per_wall_s"])
        assert results["physics_floor"][scenario]["simulated_s"] == pytest.approx(0.2)
        b = results["breakdown"][scenario]
        assert b["master_steps"] == 200
        assert set(b["instances"]) == ({"trajectory", "controller", "plant"} if scenario == "paper-ideal"
                                       else {"trajectory", "controller", "saturation", "lag", "wind", "plant",
                                             "sensor"})
        inside = sum(e["set_s"] + e["do_step_s"] + e["get_s"] for e in b["instances"].values())
        assert inside + b["master_s"] == pytest.approx(b["total_s"], rel=1e-6)
        for name, e in b["instances"].items():
            # at least one doStep per master step, the sensor one per 10 (communication_step 10 ms)
            assert e["calls"] >= (200 // 10 if name == "sensor" else 200)
            if b["source"] == "ctypes timers":
                assert e["calls"] == 200      # the timers saw every doStep, and only those of the stepping
    for kind in ("pythonfmu", "quadfmu"):
        f = results["bridging_floor"][kind]
        assert set(f["set_real_us"]) == set(f["get_real_us"]) == {"1", "12", "30"}
    assert results["sweep"]["workers_1"]["runs"] == results["sweep"]["workers_2"]["runs"] == 8
    assert results["machine"]["cores"] >= 1 and results["machine"]["python"] == ".".join(
        map(str, sys.version_info[:3]))
    for path, value in numbers({k: results[k] for k in ("speed", "physics_floor", "bridging_floor", "breakdown",
                                                         "sweep", "ratios")}):
        assert math.isfinite(value), path
        if path[-1] in BREAKDOWN_MAY_BE_ZERO and path[0] == "breakdown":
            assert value >= 0, path
        else:
            assert value > 0, path
    names = {r["name"] for r in results["ratios"]}
    assert {"paper-ideal gauss-seidel: floor / stepping", "practical-nonoise-rf jacobi: whole command / stepping",
            "sweep: parallel efficiency t1 / (2 t2)", "bridging: doStep, quadfmu / pythonfmu"} <= names
    check_ratios(results, stdout)
    for target in results["targets"]:
        assert isinstance(target["met"], bool)


@pytest.mark.skipif(any(peers.available(t) for t in peers.TOOLS), reason="libcosimpy or ecospy not loadable")
def test_peers_section_compares_with_the_orchestrators_jacobi_stepping(tmp_path):
    results, stdout = run_benchmark(tmp_path, *TINY, "--only", "peers")
    assert set(results) >= {"peers", "speed", "ratios"} and "physics_floor" not in results
    for scenario in ("paper-ideal", "practical-nonoise-rf"):
        assert set(results["speed"][scenario]) == {"jacobi"}
        for tool in ("libcosim", "ecos"):
            figure = results["peers"][scenario][tool]
            # the first step is not timed; ecos accumulates its time and may stop one step short
            assert 0.2 - 2.5e-3 < figure["simulated_s"] <= 0.2
            assert math.isfinite(figure["sim_s_per_wall_s"]) and figure["sim_s_per_wall_s"] > 0
    assert {r["name"] for r in results["ratios"]} == {f"{s}: orchestrator / {t}" for s in
                                                      ("paper-ideal", "practical-nonoise-rf")
                                                      for t in ("libcosim", "ecos")}
    check_ratios(results, stdout)


@pytest.mark.parametrize("scenario", ["paper-ideal", "practical-nonoise-rf"])
def test_physics_floor_runs_the_cosimulations_arithmetic_bit_for_bit(real_fmus, scenario):
    """The floor calls the blocks' own hooks in the master's Gauss-Seidel order, so its state after
    n steps equals a Gauss-Seidel co-simulation's exactly (any skipped or extra call would show)."""
    from orchestrator import load_system, run

    fmu_dirs = sorted({p.parent for p in real_fmus.values()})
    system = load_system(scenario, stop_time=0.1, step=1e-3, algorithm="gauss-seidel", fmu_dirs=fmu_dirs)
    loop = PlainLoop(system)
    loop.run(100)
    results = run(system)
    columns = [c for c in system.recorded if c.split(".")[0] in ("plant", "lag", "trajectory")]
    assert columns
    assert loop.t == pytest.approx(0.1)
    assert [loop.value(c) for c in columns] == [results[c][-1] for c in columns]
    # and the plant has moved (the comparison is not between two initial states)
    assert loop.value("plant.z") != results["plant.z"][0]


def test_physics_floor_steps_a_multirate_instance_as_the_master_does(real_fmus, tmp_path):
    """The Sensor stepped every 10 master steps (step_multiplier): still bit for bit."""
    from orchestrator import load_system, run

    scenario = tmp_path / "multirate.toml"
    scenario.write_text('base = "practical-nonoise-rf"\n\n[[instance]]\nname = "sensor"\nstep_multiplier = 10\n')
    fmu_dirs = sorted({p.parent for p in real_fmus.values()})
    system = load_system(scenario, stop_time=0.1, step=1e-3, algorithm="gauss-seidel", fmu_dirs=fmu_dirs)
    assert system.instances["sensor"].multiplier == 10
    loop = PlainLoop(system)
    sensor, calls = loop.blocks["sensor"], []
    step = sensor.step
    sensor.step = lambda t, h: (calls.append((t, h)), step(t, h))
    loop.run(100)
    assert [t for t, _ in calls] == pytest.approx([0.01 * j for j in range(10)])
    assert [h for _, h in calls] == pytest.approx([0.01] * 10)
    results = run(system)
    columns = [c for c in system.recorded if c.split(".")[0] in ("plant", "lag")]
    assert [loop.value(c) for c in columns] == [results[c][-1] for c in columns]


@pytest.mark.parametrize("options, culprit", [
    (["--sim-time", "-1"], "--sim-time"),
    (["--sim-time", "0.0005"], "--sim-time"),
    (["--repeats", "0"], "--repeats"),
    (["--quick", "--main-job"], "--main-job"),
    (["--only", "everything"], "--only"),
])
def test_bad_options_give_one_error_line_naming_the_option(tmp_path, options, culprit):
    done = subprocess.run([sys.executable, "-m", "benchmarks.run", *options,
                           "--out", str(tmp_path / "x.json")], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 2
    error = [line for line in done.stderr.splitlines() if line.startswith("python3 -m benchmarks.run: error:")]
    assert len(error) == 1 and culprit in error[0], done.stderr
    assert "Traceback" not in done.stderr and not (tmp_path / "x.json").exists()


def test_the_script_form_runs_from_another_folder(tmp_path):
    """python3 benchmarks/run.py: its sibling modules are found without the checkout on the
    module path (the script's folder is loaded as the package); an option error is its one line."""
    script = ROOT / "benchmarks" / "run.py"
    helped = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True, cwd=tmp_path)
    assert helped.returncode == 0 and helped.stdout.startswith("usage: python3 -m benchmarks.run"), helped.stderr
    assert "--only SECTION" in helped.stdout
    done = subprocess.run([sys.executable, str(script), "--repeats", "0", "--out", str(tmp_path / "x.json")],
                          capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.splitlines()[-1].startswith("python3 -m benchmarks.run: error: argument --repeats")


def test_the_floor_loads_the_block_scripts_without_touching_sys_path():
    """In a fresh interpreter without fmus/ on the module path: the Controller's class comes
    from fmus/controller.py, its base from fmus/fmu_support.py, and sys.path is unchanged."""
    code = ("import sys; before = list(sys.path); from benchmarks.floor import block_class; "
            "cls = block_class('Controller'); import fmu_support; "
            "print(sys.path == before, cls.__init__.__code__.co_filename, fmu_support.__file__, "
            "issubclass(cls, fmu_support.QuadFmuSlave))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    same, script, support, subclass = done.stdout.split()
    assert same == "True" and subclass == "True"
    assert Path(script) == ROOT / "fmus" / "controller.py" and Path(support) == ROOT / "fmus" / "fmu_support.py"


def test_main_job_times_the_quick_start_command_with_its_figures(tmp_path):
    """The main-job measurement on a short flight (the real one is the 300 s flight)."""
    from benchmarks import run

    figure = run.main_job(tmp_path, stop_time=0.2)
    assert figure["simulated_s"] == pytest.approx(0.2)
    assert 0 < figure["stepping_wall_s"] < figure["wall_s"] and math.isfinite(figure["wall_s"])
    assert figure["figures"] >= 5                  # Figs. 3-7 of the paper
    assert list(tmp_path.iterdir()) == []          # its output folder is removed


def test_paper_time_reads_the_reports_own_timing_table(tmp_path):
    """benchmarks/paper_time.py parses the table run_paper writes (its writer, not a copy of it),
    and leaves the timings out of the lines it compares."""
    from benchmarks import paper_time
    from orchestrator.studies import paper

    report = paper._Report(tmp_path)
    report.add("| quantity | paper printed | monolithic reference | co-simulation |", "|---|---|---|---|",
               "| ‖p~‖ at 1 s [m] | 0.6884 | 0.6884 | 0.6884 |", "")
    stages = {"a": paper.Stage("a", "Section 5: ideal flight", 1, 1.25, 0.5),
              "b": paper.Stage("b", "Section 6: practical grid", 40, 10.64, 15.4, 18)}
    paper._timings(report, stages, 15.94, 62.51, "process", None, 2)
    text = report.text()
    assert paper_time.stage_times(text) == {"Section 5: ideal flight": 1.2, "Section 6: practical grid": 10.6,
                                            "figures and report": 15.9, "total": 62.5}
    kept = paper_time.numbers(text)
    assert "| ‖p~‖ at 1 s [m] | 0.6884 | 0.6884 | 0.6884 |" in kept
    assert not [line for line in kept if "Section" in line or "total" in line or "worker processes" in line]
