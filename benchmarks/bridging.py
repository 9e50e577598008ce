"""The bridging floor: what one FMI call costs on a minimal pythonfmu FMU, on the master's call path.

Two FMUs with 30 Real inputs and 30 Real outputs whose step does nothing:

``pythonfmu``   ``benchmarks/fmus/bench_echo.py`` on plain pythonfmu (``Fmi2Slave``), built with
                ``pythonfmu build``: the cost of pythonfmu's C wrapper and its own getters and
                setters, the lowest any pythonfmu FMU can cost;
``quadfmu``     ``benchmarks/fmus/bench_block.py`` on this project's base class
                (``fmu_support.QuadFmuSlave``), built with ``build_fmus.build_fmu``: adds
                what the base class does per call.

Each is loaded by ``orchestrator.master.runner.Master`` as a one-instance system (extract,
instantiate, initialize, and at the end terminate and free: the master's own life cycle).
Then the shared library's own ``fmi2DoStep``, ``fmi2SetReal`` and ``fmi2GetReal`` (the ctypes
functions, with fmpy's argtypes, that the master's stepping loop calls) are timed in a tight
loop with preallocated ctypes arguments, as the master passes them, for n = 1, 12 and 30
values. Finally ``Master.run`` steps the same one-instance system, nothing connected, its
outputs recorded every 10 ms: per master step one doStep, plus whatever reads the master
makes (it may read unconnected outputs only at the recording instants) and its own loop
and recording; the cost of one master step of the thinnest possible system.
"""
from __future__ import annotations

import logging
import subprocess
import sys
import tempfile
import time as _time
from ctypes import c_double, c_uint
from pathlib import Path

HERE = Path(__file__).resolve().parent
ECHO_SCRIPT = HERE / "fmus" / "bench_echo.py"
BLOCK_SCRIPT = HERE / "fmus" / "bench_block.py"
N_VALUES = 30
COUNTS = (1, 12, 30)
KINDS = ("pythonfmu", "quadfmu")


def build(out: Path) -> dict[str, Path]:
    """Build both benchmark FMUs into ``out``, each in a child process.

    Parameters
    ----------
    out : pathlib.Path
        The folder (created).

    Returns
    -------
    dict of str to pathlib.Path
        ``{kind: .fmu path}`` for ``"pythonfmu"`` (BenchEcho, plain pythonfmu) and ``"quadfmu"``
        (BenchBlock, on this project's base class).

    Raises
    ------
    RuntimeError
        If a build fails.
    """
    from orchestrator.core.atomic import build_lock

    # Both builds in child processes: once this process has run a pythonfmu FMU, ``import pythonfmu``
    # here may be the FMU's embedded copy (its resources/ were put on sys.path by pythonfmu's
    # wrapper), which has no binaries to package. Each builds into a private staging folder and the
    # FMU is renamed into ``out`` complete, under the folder's build lock (concurrent builds are safe).
    fmus = {"pythonfmu": out / "BenchEcho.fmu", "quadfmu": out / "BenchBlock.fmu"}
    with build_lock(out), tempfile.TemporaryDirectory(prefix=".staging-", dir=out) as staging:
        commands = {
            "pythonfmu": [sys.executable, "-m", "pythonfmu", "build", "-f", str(ECHO_SCRIPT), "-d", staging,
                          "--no-external-tool"],
            "quadfmu": [sys.executable, "-c", "import sys, build_fmus; build_fmus.build_fmu(sys.argv[1], sys.argv[2], "
                        "quadmodel=None)", str(BLOCK_SCRIPT), staging],
        }
        for kind, command in commands.items():
            done = subprocess.run(command, capture_output=True, text=True, cwd=HERE.parent)
            built = Path(staging) / fmus[kind].name
            if done.returncode != 0 or not built.is_file():
                raise RuntimeError(f"building the {kind} benchmark FMU failed: {(done.stderr or done.stdout).strip()}")
            built.replace(fmus[kind])
    return fmus


def system_of(fmu: Path, sim_time: float, step: float = 1e-3):
    """A validated one-instance System of ``fmu`` (instance ``echo``, nothing connected).

    Writes the scenario next to the FMU (``<fmu>.toml``).

    Parameters
    ----------
    fmu : pathlib.Path
        The FMU.
    sim_time : float
        The stop time [s].
    step : float, optional
        The master step [s] (default 1 ms).

    Returns
    -------
    orchestrator.system.System
    """
    from orchestrator.system import load_system

    scenario = fmu.with_suffix(".toml")
    scenario.write_text(f'description = "one {fmu.stem} instance, for the bridging floor"\n'
                        "connections = []\n\n"
                        f"[experiment]\nstop_time = {sim_time!r}\nstep = {step!r}\noutput_interval = 0.01\n\n"
                        f'[[instance]]\nname = "echo"\nfmu = "{fmu.as_posix()}"\n')
    quiet = logging.getLogger("orchestrator.system")
    level = quiet.level
    quiet.setLevel(logging.ERROR)       # "input left unconnected" warnings, 30 of them
    try:
        return load_system(scenario, stop_time=sim_time, step=step)
    finally:
        quiet.setLevel(level)


def _per_call(function, args: tuple, n_calls: int) -> float:
    """Seconds per call of ``function(*args)`` (status checked once at the end)."""
    status = 0
    wall0 = _time.perf_counter()
    for _ in range(n_calls):
        status |= function(*args)
    wall = _time.perf_counter() - wall0
    if status:
        raise RuntimeError(f"{getattr(function, '__name__', function)} returned status {status}")
    return wall / n_calls


def measure(fmu: Path, n_calls: int, sim_time: float) -> dict:
    """Per-call costs in µs (doStep, setReal(n), getReal(n)) and µs per master step of ``fmu``.

    Parameters
    ----------
    fmu : pathlib.Path
        One of the FMUs of ``build``.
    n_calls : int
        Calls timed per call kind (and n).
    sim_time : float
        The stop time of the master run timed [s].

    Returns
    -------
    dict
        ``{"do_step_us", "set_real_us": {n: µs}, "get_real_us": {n: µs}, "master_step_us",
        "master_step_calls"}`` for n in ``COUNTS``.

    Raises
    ------
    RuntimeError
        If an FMI call returns a non-zero status.
    """
    from orchestrator.master.runner import Master

    system = system_of(fmu, sim_time)
    inst = system.instances["echo"]
    inputs = [inst.variables[v].value_reference for v in inst.inputs]
    outputs = [inst.variables[v].value_reference for v in inst.real_outputs]
    result: dict = {"set_real_us": {}, "get_real_us": {}}
    with Master(system) as master:
        unit = master.units["echo"]
        fmu_object = unit.fmu
        dll, c = fmu_object.dll, fmu_object.component
        do_step, set_real, get_real = dll.fmi2DoStep, dll.fmi2SetReal, dll.fmi2GetReal
        # doStep from the current point on, with advancing time, as the master calls it
        h = system.experiment.step
        status, t0 = 0, system.experiment.start_time
        wall0 = _time.perf_counter()
        for k in range(n_calls):
            status |= do_step(c, t0 + k * h, h, 1)
        result["do_step_us"] = 1e6 * (_time.perf_counter() - wall0) / n_calls
        if status:
            raise RuntimeError(f"fmi2DoStep returned status {status}")
        for n in COUNTS:
            vr_in, values_in = (c_uint * n)(*inputs[:n]), (c_double * n)(*[0.5] * n)
            vr_out, values_out = (c_uint * n)(*outputs[:n]), (c_double * n)()
            result["set_real_us"][str(n)] = 1e6 * _per_call(set_real, (c, vr_in, n, values_in), n_calls)
            result["get_real_us"][str(n)] = 1e6 * _per_call(get_real, (c, vr_out, n, values_out), n_calls)
    with Master(system) as master:
        results = master.run()
    steps = results.metrics["master_steps"]
    result["master_step_us"] = 1e6 * results.metrics["stepping_wall_time_s"] / steps
    result["master_step_calls"] = (f"one doStep per master step, nothing connected, {len(outputs)} outputs recorded "
                                   f"every 10 ms; {steps} steps")
    return result
