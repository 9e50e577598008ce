"""Benchmark of the co-simulation (issue 8): where a master step's time goes, side by side in one process.

Usage::

    python3 -m benchmarks.run [--quick] [--out FILE.json] [--sim-time S] [--repeats N]
                              [--only SECTION ...] [--skip-peers] [--main-job]

from the checkout root (``python3 benchmarks/run.py ...`` works too).

It measures the code that is installed (the ``orchestrator`` package and the FMUs of this
checkout, rebuilt first by ``build_fmus.ensure_built`` when their sources changed), prints
a table of absolute figures and of ratios between them, and writes everything to a JSON
file (default ``benchmarks/results/latest.json``) with the machine it ran on.

Measurements are interleaved: every repeat ("round") runs each measurement once, in
alternating order, so that load from other processes hits all of them alike; each figure
is the median over the rounds. Sections (``--only`` picks some):

speed           simulated seconds per wall second at a 1 ms master step, for
                ``paper-ideal`` (Trajectory, Controller, Quadrotor) and
                ``practical-nonoise-rf`` (plus Saturation, ActuatorLag, Wind, Sensor), with
                Gauss-Seidel and Jacobi: "stepping" is ``metrics["stepping_wall_time_s"]`` of
                ``orchestrator.master.runner.run`` (the stepping loop with its recording, no loading or
                writing); "whole command" is the wall clock of ``python -m orchestrator run
                SCENARIO --stop-time S --step 0.001 --algorithm A --no-plot --out TMP`` in a child
                process (interpreter start, imports, FMU check, loading, stepping, metrics, CSV).
                "stepping_python" is the stepping with the Python loop (``loop="python"``),
                beside the compiled kernel's ("stepping", ``orchestrator.master.kernel``).
floor           the physics floor (``benchmarks/floor.py``): the FMU scripts' own block classes
                instantiated in this process and stepped through their ``step`` /
                ``compute_outputs`` hooks in a plain Python loop, in the master's Gauss-Seidel
                order, same step and integrators, no FMI, no FMU base class per-call work, no
                master; so it follows whatever the blocks' arithmetic costs.
bridging        the bridging floor (``benchmarks/bridging.py``): µs per fmi2DoStep,
                fmi2SetReal(n) and fmi2GetReal(n) (n = 1, 12, 30) of a minimal FMU (plain
                pythonfmu, and one on this project's base class) through the ctypes functions the
                master calls, and µs per master step of a system of that one FMU.
breakdown       per instance, the time inside its setReal, doStep and getReal calls, and the
                master's own share, next to the same block's time in the physics floor
                (``benchmarks/breakdown.py``: the master's ``profile=True``, or, with a master
                without it, timers around the ctypes FMI functions or cProfile, with a note).
peers           libcosim (``simulate_until``) and ecos (``step_until``) stepping the SSP archive
                of ``python -m orchestrator export-ssp`` alone, recording off
                (``benchmarks/peers.py``); compared with the orchestrator's Jacobi stepping.
                Skipped, with a note, for a tool that is not installed.
sweep           ``orchestrator.studies.sweep.run_sweep`` of paper-ideal over 8 values of controller.eps1
                (flights of 8 s, 2 s with --quick) on 1 and on 2 workers: wall times and the
                parallel efficiency t1 / (2 t2).
trivial         three trivial C FMUs, no connections (``benchmarks/trivial.py``): the
                orchestrator's kernel and Python loop, recording off and on, ecos and libcosim
                on the exported SSP, each pinned to one core (``taskset -c 0``).
native          the native FMUs (``benchmarks/native_speed.py``): the orchestrator (Gauss-Seidel),
                libcosim and ecos on the native FMUs and on the pythonfmu FMUs, and the ratio
                native / pythonfmu of each; skipped, with a note, without a C compiler.
main_job        with ``--main-job`` (not with --quick): the wall time of the Quick start's
                ``python -m orchestrator run paper-ideal`` (300 s flight, figures), once.

Ratios are computed from the medians in the JSON file (each ratio names its numerator and
denominator there). On a machine shared with other work the absolute figures move from run
to run; the ratios of one run move less.
"""
from __future__ import annotations

import argparse
import datetime
import json
import logging
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time as _time
from importlib import metadata
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]

if not __package__:
    # Run as a script (python3 benchmarks/run.py): the interpreter put this folder, not the
    # checkout, on the module path, so the package ``benchmarks`` of the sibling modules is not
    # found by name. Load this folder as that package (the module form, python3 -m
    # benchmarks.run from the checkout root, needs none of this).
    import importlib.util

    _spec = importlib.util.spec_from_file_location("benchmarks", Path(__file__).with_name("__init__.py"))
    sys.modules["benchmarks"] = importlib.util.module_from_spec(_spec)
    _spec.loader.exec_module(sys.modules["benchmarks"])

from benchmarks import bridging, breakdown, floor, native_speed, peers, trivial  # noqa: E402
from benchmarks.summary import (ALGORITHMS, SCENARIOS, STEP, aggregate, ratios, report,  # noqa: E402,F401
                                targets)
from orchestrator.core.status import RunStatus  # noqa: E402

SECTIONS = ("speed", "floor", "bridging", "breakdown", "peers", "sweep", "native", "trivial", "main_job")
WARM_UP = 0.05                              # s, one untimed flight of each system before the rounds
SWEEP_SCENARIO = "paper-ideal"
SWEEP_GRID = {"controller.eps1": [0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3]}
CALLS_PER_SIMULATED_SECOND = 2000           # bridging: calls timed per call kind and round
DEFAULT_OUT = REPO_ROOT / "benchmarks" / "results" / "latest.json"

class BenchmarkError(RuntimeError):
    """A measurement could not be made (the message says which and why)."""


# --------------------------------------------------------------------------- machine

def machine() -> dict:
    """CPU model, cores, Python and package versions, date, load, and the checkout's commit."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass

    def version(package: str) -> str | None:
        try:
            return metadata.version(package)
        except metadata.PackageNotFoundError:
            return None

    try:
        commit = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=REPO_ROOT, capture_output=True,
                                text=True, timeout=30).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        commit = None
    return {
        "cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(),
        "python": platform.python_version(),
        "fmpy": version("fmpy"), "pythonfmu": version("pythonfmu"),
        "libcosimpy": version("libcosimpy"), "ecospy": version("ecospy"),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "commit": commit,
    }


# --------------------------------------------------------------------------- measurements

def _load(scenario: str, sim_time: float, algorithm: str | None = None):
    from orchestrator.system import load_system

    return load_system(scenario, stop_time=sim_time, step=STEP, algorithm=algorithm)


def _completed(results, what: str):
    status = results.metrics.get("status")
    if status != RunStatus.COMPLETED:
        raise BenchmarkError(f"{what}: the run {status}: {results.metrics.get('error')}")
    return results


def stepping(system, loop: str = "auto") -> dict:
    """One ``orchestrator.master.runner.run``: simulated time and stepping wall time.

    Parameters
    ----------
    system : orchestrator.system.System
        The system to fly.
    loop : str, optional
        The master's fixed-step loop (``"auto"``: the kernel where it covers the run).

    Returns
    -------
    dict
        ``{"simulated_s", "wall_s"}`` (the stepping loop's wall time, metrics'
        ``stepping_wall_time_s``).

    Raises
    ------
    BenchmarkError
        If the run did not complete.
    """
    from orchestrator import run

    m = _completed(run(system, loop=loop), f"{system.name} ({system.experiment.algorithm})").metrics
    return {"simulated_s": m["simulated_time_s"], "wall_s": m["stepping_wall_time_s"]}


def whole_command(scenario: str, algorithm: str, sim_time: float, work: Path) -> dict:
    """Wall clock of ``python -m orchestrator run`` in a child process.

    Parameters
    ----------
    scenario : str
        The scenario name.
    algorithm : str
        The master algorithm.
    sim_time : float
        The stop time [s].
    work : pathlib.Path
        Scratch folder (the run's output folder is made in it and removed).

    Returns
    -------
    dict
        ``{"simulated_s", "wall_s"}``.

    Raises
    ------
    BenchmarkError
        If the command fails.
    """
    out = Path(tempfile.mkdtemp(prefix="run-", dir=work))
    command = [sys.executable, "-m", "orchestrator", "-q", "run", scenario, "--stop-time", repr(sim_time),
               "--step", repr(STEP), "--algorithm", algorithm, "--no-plot", "--out", str(out)]
    try:
        wall0 = _time.perf_counter()
        done = subprocess.run(command, capture_output=True, text=True, cwd=REPO_ROOT)
        wall = _time.perf_counter() - wall0
        if done.returncode != 0:
            raise BenchmarkError(f"'{' '.join(command[1:])}' exited with {done.returncode}: "
                                 f"{(done.stderr or done.stdout).strip()[-500:]}")
        simulated = json.loads((out / "metrics.json").read_text())["simulated_time_s"]
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return {"simulated_s": simulated, "wall_s": wall}


def sweep(workers: int, flight: float, work: Path) -> dict:
    """Wall time of ``run_sweep`` of ``SWEEP_SCENARIO`` over ``SWEEP_GRID`` on ``workers`` workers.

    Parameters
    ----------
    workers : int
        Worker processes.
    flight : float
        Stop time of each run [s].
    work : pathlib.Path
        Scratch folder (the sweep's folder is made in it and removed).

    Returns
    -------
    dict
        ``{"runs", "wall_s"}``.

    Raises
    ------
    BenchmarkError
        If a run did not complete.
    """
    from orchestrator.studies.sweep import run_sweep

    out = Path(tempfile.mkdtemp(prefix=f"sweep{workers}-", dir=work))
    try:
        wall0 = _time.perf_counter()
        rows = run_sweep(SWEEP_SCENARIO, SWEEP_GRID, out_dir=out, workers=workers, stop_time=flight, step=STEP)
        wall = _time.perf_counter() - wall0
    finally:
        shutil.rmtree(out, ignore_errors=True)
    bad = [r for r in rows if r.get("status") != RunStatus.COMPLETED]
    if bad:
        raise BenchmarkError(f"sweep on {workers} worker(s): run {bad[0]['index']} {bad[0]['status']}: "
                             f"{bad[0].get('error')}")
    return {"runs": len(rows), "wall_s": wall}


def main_job(work: Path, stop_time: float | None = None) -> dict:
    """Wall time of the Quick start's main job (paper-ideal, 300 s, figures), in a child process.

    Parameters
    ----------
    work : pathlib.Path
        Scratch folder (the run's output folder is made in it and removed).
    stop_time : float, optional
        A shorter flight [s], for the tests (default: the scenario's).

    Returns
    -------
    dict
        ``{"wall_s", "simulated_s", "stepping_wall_s", "figures"}`` (figures: PNG files drawn).

    Raises
    ------
    BenchmarkError
        If the command fails or draws no figures.
    """
    out = Path(tempfile.mkdtemp(prefix="main-job-", dir=work))
    command = [sys.executable, "-m", "orchestrator", "-q", "run", "paper-ideal", "--out", str(out)]
    if stop_time is not None:
        command += ["--stop-time", repr(stop_time)]
    try:
        wall0 = _time.perf_counter()
        done = subprocess.run(command, capture_output=True, text=True, cwd=REPO_ROOT)
        wall = _time.perf_counter() - wall0
        if done.returncode != 0:
            raise BenchmarkError(f"the main job exited with {done.returncode}: {done.stderr.strip()[-500:]}")
        metrics = json.loads((out / "metrics.json").read_text())
        figures = len(list((out / "figures").glob("*.png")))
    finally:
        shutil.rmtree(out, ignore_errors=True)
    if not figures:
        raise BenchmarkError(f"the main job drew no figures: {done.stderr.strip()[-500:]}")
    return {"wall_s": wall, "simulated_s": metrics["simulated_time_s"],
            "stepping_wall_s": metrics["stepping_wall_time_s"], "figures": figures}


# --------------------------------------------------------------------------- plan

def plan(args, work: Path, notes: list[str]) -> list[tuple[tuple, callable]]:
    """The measurements of one round.

    Loads the systems (and runs an untimed warm-up flight of each scenario) and builds the
    bridging FMUs and SSP archives the chosen sections need.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options (``only``, ``sim_time``, ``sweep_time``, ``skip_peers``).
    work : pathlib.Path
        Scratch folder.
    notes : list of str
        Appended to: why a section or tool is skipped.

    Returns
    -------
    list of tuple
        ``[(key, function returning a dict of figures)]``.
    """
    tasks: list[tuple[tuple, callable]] = []
    sections = set(args.only or SECTIONS)
    S = args.sim_time
    if "speed" in sections or "peers" in sections:
        systems = {(s, a): _load(s, S, a) for s in SCENARIOS for a in ALGORITHMS}
        for s in SCENARIOS:                 # warm-up, untimed: first imports and loads in this process
            stepping(_load(s, WARM_UP))
    if "speed" in sections:
        for (s, a), system in systems.items():
            tasks.append((("speed", s, a, "stepping"), lambda system=system: stepping(system)))
            tasks.append((("speed", s, a, "stepping_python"), lambda system=system: stepping(system, "python")))
        for s in SCENARIOS:
            for a in ALGORITHMS:
                tasks.append((("speed", s, a, "whole_command"),
                              lambda s=s, a=a: whole_command(s, a, S, work)))
    if "floor" in sections:
        for s in SCENARIOS:
            system = _load(s, S)
            tasks.append((("physics_floor", s), lambda system=system: floor.measure(system, S)))
    if "bridging" in sections:
        fmus = bridging.build(work / "bridging")
        n_calls = max(100, round(CALLS_PER_SIMULATED_SECOND * S))
        for kind, path in fmus.items():
            tasks.append((("bridging_floor", kind), lambda path=path: bridging.measure(path, n_calls, S)))
    if "breakdown" in sections:
        for s in SCENARIOS:
            system = _load(s, S, "gauss-seidel")
            tasks.append((("breakdown", s), lambda system=system: breakdown.measure(system)))
    if "peers" in sections and not args.skip_peers:
        for s in SCENARIOS:
            archive = None
            for tool in peers.TOOLS:
                reason = peers.available(tool)
                if reason is not None:
                    notes.append(f"peers: {tool} skipped, not installed ({reason})")
                    continue
                archive = archive or peers.export(s, work / f"{s}.ssp", STEP)
                tasks.append((("peers", s, tool), lambda tool=tool, archive=archive: peers.measure(tool, archive, S)))
        if "speed" not in sections:       # the orchestrator's Jacobi figure the peers are compared with
            for s in SCENARIOS:
                system = systems[(s, "jacobi")]
                tasks.append((("speed", s, "jacobi", "stepping"), lambda system=system: stepping(system)))
    elif "peers" in sections:
        notes.append("peers: skipped (--skip-peers)")
    if "native" in sections:
        tasks += native_speed.plan(S, STEP, work, notes, args.skip_peers)
    if "trivial" in sections:
        tasks += trivial.tasks(work, S, notes)
    if "sweep" in sections:
        for workers in (1, 2):
            tasks.append((("sweep", f"workers_{workers}"), lambda w=workers: sweep(w, args.sweep_time, work)))
    return tasks


def measure_all(tasks, repeats: int, progress) -> dict[tuple, list[dict]]:
    """Run every task ``repeats`` times, round by round, alternating the order.

    Parameters
    ----------
    tasks : list of tuple
        ``[(key, function)]`` of ``plan``.
    repeats : int
        Rounds.
    progress : tqdm.tqdm
        Advanced by one per measurement.

    Returns
    -------
    dict of tuple to list of dict
        ``{key: [figures of each round]}``.

    Raises
    ------
    BenchmarkError
        If a measurement fails (naming it).
    """
    samples: dict[tuple, list[dict]] = {key: [] for key, _ in tasks}
    for r in range(repeats):
        for key, function in (tasks if r % 2 == 0 else list(reversed(tasks))):
            progress.set_postfix_str("/".join(key[1:]) or key[0], refresh=False)
            try:
                samples[key].append(function())
            except BenchmarkError:
                raise
            except Exception as exc:
                raise BenchmarkError(f"{'/'.join(key)}: {type(exc).__name__}: {exc}") from exc
            progress.update()
    return samples


# --------------------------------------------------------------------------- output
# (the aggregation, the ratios, the targets and the printed table: benchmarks/summary.py)

def write_json(results: dict, path: Path) -> None:
    """Write ``results`` to ``path`` atomically (a temporary file renamed over it).

    Parameters
    ----------
    results : dict
        The results.
    path : pathlib.Path
        The JSON file; its folder is created.

    Raises
    ------
    ValueError
        For a non-finite figure (before anything is written).
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(results, indent=1, allow_nan=False) + "\n"     # raises before anything is written
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


# --------------------------------------------------------------------------- command line

def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got '{text}'") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got '{text}'") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text}")
    return value


def parser() -> argparse.ArgumentParser:
    """The command line of ``python3 -m benchmarks.run``.

    Returns
    -------
    argparse.ArgumentParser
    """
    p = argparse.ArgumentParser(
        prog="python3 -m benchmarks.run",
        description="Benchmark the co-simulation (issue 8): speed of the ideal and practical systems "
                    "(stepping and whole command, Gauss-Seidel and Jacobi), physics floor, bridging floor, "
                    "per-instance breakdown, libcosim and ecos, sweep on 1 and 2 workers; prints absolute "
                    "figures and ratios and writes them to a JSON file. See benchmarks/README.md.")
    p.add_argument("--quick", action="store_true", help="short flights (2 s; sweep flights 2 s)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="FILE.json", help="where to write the results (default: benchmarks/results/latest.json)")
    p.add_argument("--sim-time", type=_positive, metavar="S",
                   help="simulated seconds per measurement (default 10, 2 with --quick)")
    p.add_argument("--sweep-time", type=_positive, metavar="S",
                   help="flight of each sweep run, s (default 8, 2 with --quick)")
    p.add_argument("--repeats", type=_count, default=3, metavar="N",
                   help="interleaved rounds; every figure is the median over them (default: 3)")
    p.add_argument("--only", action="append", choices=SECTIONS, metavar="SECTION",
                   help=f"measure only this section (repeatable): {', '.join(SECTIONS)}")
    p.add_argument("--skip-peers", action="store_true", help="do not run libcosim and ecos")
    p.add_argument("--main-job", action="store_true",
                   help="also time the Quick start's main job (python -m orchestrator run paper-ideal: "
                        "300 s flight with figures; long); not with --quick")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark: build the FMUs if needed, measure, print the table, write the JSON file.

    Parameters
    ----------
    argv : list of str, optional
        The options (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: 0, 1 for an error (one line on stderr), 130 when interrupted.
    """
    args = parser().parse_args(argv)
    if args.main_job and args.quick:
        parser().error("--main-job cannot be combined with --quick (the main job is the full 300 s flight)")
    args.sim_time = args.sim_time or (2.0 if args.quick else 10.0)
    args.sweep_time = args.sweep_time or (2.0 if args.quick else 8.0)
    n_steps = args.sim_time / STEP
    if abs(n_steps - round(n_steps)) > 1e-6 * n_steps:
        parser().error(f"--sim-time {args.sim_time:g} is not a whole number of {STEP:g} s steps")
    try:
        args.out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        parser().error(f"--out {args.out}: cannot create its folder ({exc.strerror or exc})")
    logging.basicConfig(level=logging.ERROR, format="%(levelname)s: %(message)s")
    from tqdm import tqdm

    from orchestrator.system import ConfigurationError

    import build_fmus

    try:
        build_fmus.ensure_built()
    except build_fmus.BuildError as exc:
        print(f"error: building the FMUs failed: {exc}", file=sys.stderr)
        return 1
    notes: list[str] = []
    sections = set(args.only or SECTIONS) | ({"main_job"} if args.main_job else set())
    results: dict = {"machine": machine(),
                     "settings": {"sim_time_s": args.sim_time, "sweep_flight_s": args.sweep_time, "step_s": STEP,
                                  "repeats": args.repeats, "quick": args.quick,
                                  "sections": [s for s in SECTIONS if s in sections]}}
    with tempfile.TemporaryDirectory(prefix="quadrotor-fmi-bench-") as tmp:
        work = Path(tmp)
        try:
            tasks = plan(args, work, notes)
            main_job_wanted = "main_job" in sections and args.main_job
            total = len(tasks) * args.repeats + (1 if main_job_wanted else 0)
            with tqdm(total=total, unit="measurement", desc="benchmark", dynamic_ncols=True) as progress:
                samples = measure_all(tasks, args.repeats, progress)
                if main_job_wanted:
                    progress.set_postfix_str("main job", refresh=False)
                    samples[("main_job", "run")] = [main_job(work)]
                    progress.update()
        except (RuntimeError, ConfigurationError) as exc:     # BenchmarkError included
            print(f"error: {exc}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print("error: interrupted; nothing written", file=sys.stderr)
            return 130
    if "main_job" in sections and not args.main_job:
        notes.append("main job: not run (give --main-job, without --quick)")
    results.update(aggregate(samples))
    if "main_job" in results:
        results["main_job"] = results["main_job"]["run"]
    if "sweep" in results:
        results["sweep"]["flight_s"] = args.sweep_time
        results["sweep"]["grid"] = {k: list(v) for k, v in SWEEP_GRID.items()}
    results["machine"]["load_average_1min_end"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    for note in dict.fromkeys(b["note"] for b in results.get("breakdown", {}).values() if b.get("note")):
        notes.append(f"breakdown: {note}")
    results["notes"] = notes
    results["ratios"] = ratios(results) + native_speed.ratios(results)
    results["targets"] = targets(results)
    print("\n".join([report(results), *native_speed.report(results)]))
    try:
        write_json(results, args.out)
    except OSError as exc:
        print(f"error: cannot write {args.out}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    except ValueError as exc:          # allow_nan=False: a non-finite figure
        print(f"error: not written, a figure is not finite ({exc})", file=sys.stderr)
        return 1
    print(f"\nwritten: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
