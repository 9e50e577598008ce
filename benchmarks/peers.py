"""Peers: libcosim and ecos stepping the exported SSP archive alone, recording off (or on).

The archive is written by ``python -m orchestrator export-ssp SCENARIO OUT.ssp --step 0.001``
(once per system). Each tool then runs in a child process of its own (``python -m
benchmarks.peers TOOL ARCHIVE SIM_TIME``), which prints one JSON line and leaves with
``os._exit`` (pythonfmu 0.7's binaries can corrupt the heap at a normal process exit, see
``orchestrator.fmi.slaves.release_pythonfmu``; a crash there must not lose the figure).

libcosim  ``CosimExecution.from_ssp_file`` (integer nanosecond step), no observer attached;
          the first step (which initializes the FMUs) is not timed, then
          ``simulate_until(stop)`` is.
ecos      ``EcosSimulation(ssp_path=..., step_size=h)``; every parameter and input start value
          set explicitly (ecos ignores the SSD's inline ParameterBindings, as
          ``orchestrator.studies.interop`` explains), ``init``, one untimed ``step``, then
          ``step_until(stop)`` is timed; no CSV writer or listener.

Both tools are Jacobi masters, so the orchestrator's figure they are compared with is its
Jacobi stepping at the same step and flight time.

Recording on (``record=True``, the trivial-FMU section of ``benchmarks/trivial.py``): ecos gets a
CSV writer of every output with a decimation of ``RECORD_EVERY`` steps (written while it steps);
libcosim a time-series observer of every Real output (in memory; it samples every step, it has
no decimation).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time as _time
from pathlib import Path

TOOLS = ("libcosim", "ecos")
RECORD_EVERY = 10           # steps between two recorded rows (10 ms at 1 ms)
REPO_ROOT = Path(__file__).resolve().parents[1]


def available(tool: str) -> str | None:
    """Whether ``tool`` can be imported here.

    Parameters
    ----------
    tool : str
        ``"libcosim"`` or ``"ecos"`` (``TOOLS``).

    Returns
    -------
    str or None
        None if it can, else the reason it cannot.
    """
    try:
        if tool == "libcosim":
            import libcosimpy.CosimExecution  # noqa: F401
        elif tool == "ecos":
            import ecospy.EcosSimulation  # noqa: F401
        else:
            return f"unknown tool {tool!r}"
    except Exception as exc:     # ImportError, or OSError for a missing libtbb12
        return f"{type(exc).__name__}: {exc}"
    return None


def export(scenario: str, out: Path, step: float = 1e-3) -> Path:
    """Export ``scenario`` as an SSP archive: ``python -m orchestrator export-ssp scenario out --step step``.

    Parameters
    ----------
    scenario : str
        The scenario name.
    out : pathlib.Path
        The .ssp file to write.
    step : float, optional
        The master step of the export [s] (default 1 ms).

    Returns
    -------
    pathlib.Path
        ``out``.

    Raises
    ------
    RuntimeError
        If the export fails.
    """
    done = subprocess.run([sys.executable, "-m", "orchestrator", "-q", "export-ssp", scenario, str(out),
                           "--step", repr(step)], capture_output=True, text=True, cwd=REPO_ROOT)
    if done.returncode != 0 or not out.is_file():
        raise RuntimeError(f"export-ssp {scenario} failed: {(done.stderr or done.stdout).strip()}")
    return out


def measure(tool: str, archive: Path, sim_time: float, step: float = 1e-3, pin: bool = False,
            record: bool = False) -> dict:
    """Run ``tool`` on ``archive`` in a child process and time its stepping.

    Parameters
    ----------
    tool : str
        ``"libcosim"`` or ``"ecos"``.
    archive : pathlib.Path
        The SSP archive (``export``).
    sim_time : float
        Simulated time [s].
    step : float, optional
        The master step [s] (default 1 ms).
    pin : bool, optional
        Pin the child process to core 0 (``taskset -c 0``, where it exists).
    record : bool, optional
        Record every output while stepping (see the module docstring).

    Returns
    -------
    dict
        ``{"simulated_s", "wall_s"}`` of its timed stepping.

    Raises
    ------
    RuntimeError
        If the tool gives no result or reports an error.
    """
    command = [sys.executable, "-m", "benchmarks.peers", tool, str(archive), repr(sim_time), repr(step),
               str(int(record))]
    taskset = shutil.which("taskset") if pin else None
    done = subprocess.run([taskset, "-c", "0", *command] if taskset else command,
                          capture_output=True, text=True, cwd=REPO_ROOT)
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if not lines:
        raise RuntimeError(f"{tool} on {archive.name} gave no result (exit status {done.returncode}): "
                           f"{done.stderr.strip()[-500:]}")
    result = json.loads(lines[-1])
    if "error" in result:
        raise RuntimeError(f"{tool} on {archive.name}: {result['error']}")
    return result


def _run_libcosim(archive: str, sim_time: float, step: float, record: bool = False) -> dict:
    from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    step_ns = round(step * 1e9)
    execution = CosimExecution.from_ssp_file(archive, step_size=step_ns)
    if record:
        observer = CosimObserver.create_time_series()
        execution.add_observer(observer)
        for info in execution.slave_infos():
            for variable in execution.slave_variables(info.index):
                if (variable.causality == CosimVariableCausality.OUTPUT.value
                        and variable.type == CosimVariableType.REAL.value):
                    observer.start_time_series(info.index, variable.reference, CosimVariableType.REAL)
    if not execution.step(1):
        raise RuntimeError("the first step failed")
    stop_ns = round(sim_time * 1e9)
    wall0 = _time.perf_counter()
    ok = execution.simulate_until(target_time=stop_ns)
    wall = _time.perf_counter() - wall0
    if not ok:
        raise RuntimeError("simulate_until failed")
    return {"simulated_s": (stop_ns - step_ns) * 1e-9, "wall_s": wall}


def _run_ecos(archive: str, sim_time: float, step: float, record: bool = False) -> dict:
    from ecospy.EcosSimulation import EcosSimulation

    from orchestrator.system import load_system

    system = load_system(archive)
    sim = EcosSimulation(ssp_path=archive, step_size=step)
    try:
        for inst in system.instances.values():
            for name, value in {**inst.start_values, **inst.parameters}.items():
                kind = inst.variables[name].type
                identifier = f"{inst.name}::{name}"
                if kind == "Real":
                    sim.set_real(identifier, float(value))
                elif kind in ("Integer", "Enumeration"):
                    sim.set_integer(identifier, int(value))
                elif kind == "Boolean":
                    sim.set_bool(identifier, bool(value))
                else:
                    sim.set_string(identifier, str(value))
        if record:
            outputs = [f"{inst.name}::{name}" for inst in system.instances.values() for name in inst.outputs]
            sim.add_csv_writer(os.path.join(os.path.dirname(archive), "ecos-results.csv"), identifiers=outputs,
                               decimation_factor=RECORD_EVERY)
        if not sim.init(start_time=0.0):
            raise RuntimeError("init failed")
        sim.step()
        wall0 = _time.perf_counter()
        sim.step_until(sim_time)
        wall = _time.perf_counter() - wall0
        simulated = sim.get_time() - step
        sim.terminate()
    finally:
        sim.free()
    return {"simulated_s": simulated, "wall_s": wall}


def _worker(argv: list[str]) -> None:
    tool, archive, sim_time, step = argv[0], argv[1], float(argv[2]), float(argv[3])
    record = len(argv) > 4 and argv[4] == "1"
    try:
        runner = {"libcosim": _run_libcosim, "ecos": _run_ecos}[tool]
        result = runner(archive, sim_time, step, record)
    except Exception as exc:      # reported by the parent, with the tool's name
        result = {"error": f"{type(exc).__name__}: {exc}"}
    sys.stdout.write(json.dumps(result) + "\n")
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


if __name__ == "__main__":
    _worker(sys.argv[1:])
