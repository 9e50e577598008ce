"""Trivial C FMUs: what the master itself costs when the FMUs cost almost nothing (issue 20).

Three instances of a Van der Pol oscillator compiled from C (``benchmarks/fmus/vanderpol.c``,
an FMI 2.0 co-simulation FMU in the manner of the Reference-FMUs' VanDerPol), no connections,
a 1 ms step, stepped by

orchestrator  ``orchestrator.master.run`` with the compiled kernel (``loop="kernel"``) and
              with the Python loop (``loop="python"``), Gauss-Seidel, recording off (no
              column) and on (every output at 10 ms); the figure is the stepping wall time
              (``metrics["stepping_wall_time_s"]``);
ecos          ``EcosSimulation.step_until`` on the SSP archive the orchestrator exports of the
              same system (``benchmarks/peers.py``), recording off, and on (a CSV writer of
              every output every 10 steps);
libcosim      ``CosimExecution.simulate_until`` on that archive, recording off, and on (a
              time-series observer of every output, which samples every step);

each in a child process pinned to one core (``taskset -c 0``, where taskset exists): ecos
hands work between threads, which on a shared machine makes it slower and noisy unpinned.
``python3 -m benchmarks.trivial [--sim-time S] [--repeats N]`` prints the figures and the
ratios; ``benchmarks/run.py --only trivial`` puts them into its JSON file.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time as _time
import zipfile
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
SOURCE = Path(__file__).resolve().parent / "fmus" / "vanderpol.c"
INSTANCES = 3
STEP = 1e-3
OUTPUT_INTERVAL = 0.01

__all__ = ["build", "scenario", "pinned", "measure_orchestrator", "tasks", "main"]

_MODEL_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="VanDerPol" guid="{{8c4e810f-3df3-4a00-8276-176fa3c9f020}}"
    generationTool="quadrotor-fmi benchmarks (C)" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="VanDerPol" canHandleVariableCommunicationStepSize="true"
      canGetAndSetFMUstate="true" canBeInstantiatedOnlyOncePerProcess="false" needsExecutionTool="false"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="0" causality="output" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="y" valueReference="1" causality="output" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="mu" valueReference="2" causality="parameter" variability="fixed"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="k" valueReference="3" causality="parameter" variability="fixed"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="x0" valueReference="4" causality="parameter" variability="fixed"><Real start="2"/></ScalarVariable>
    <ScalarVariable name="y0" valueReference="5" causality="parameter" variability="fixed"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="6" causality="input"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="warn_above" valueReference="7" causality="parameter" variability="fixed"><Real start="1e300"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
      <Unknown index="2" dependencies=""/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
"""


def build(folder: Path) -> Path:
    """Compile ``vanderpol.c`` and package it as ``VanDerPol.fmu`` in ``folder``.

    Parameters
    ----------
    folder : pathlib.Path
        Where the FMU goes (created).

    Returns
    -------
    pathlib.Path
        The FMU.

    Raises
    ------
    RuntimeError
        If no C compiler is found or the compilation fails.
    """
    import fmpy

    from orchestrator.core.atomic import build_lock, open_atomic, temporary_path

    cc = shutil.which(os.environ.get("CC") or "cc") or shutil.which("gcc")
    if cc is None:
        raise RuntimeError("no C compiler (cc or gcc) to build the trivial benchmark FMU")
    library, fmu = folder / "VanDerPol.so", folder / "VanDerPol.fmu"
    headers = Path(fmpy.__file__).resolve().parent / "c-code"
    with build_lock(folder):      # concurrent builds into one folder: one at a time, files complete or absent
        with temporary_path(library) as tmp:
            done = subprocess.run([cc, "-std=c99", "-O2", "-fPIC", "-shared", f"-I{headers}", "-o", str(tmp),
                                   str(SOURCE), "-lm"], capture_output=True, text=True)
            if done.returncode != 0:
                raise RuntimeError(f"compiling {SOURCE.name} failed: {done.stderr.strip()[-500:]}")
        with open_atomic(fmu, "wb") as f, zipfile.ZipFile(f, "w") as archive:
            archive.writestr("modelDescription.xml", _MODEL_DESCRIPTION)
            archive.write(library, "binaries/linux64/VanDerPol.so")
    return fmu


def scenario(folder: Path, fmu: Path, *, instances: int = INSTANCES, coupled: bool = False, stop_time: float = 1.0,
             step: float = STEP, algorithm: str = "gauss-seidel", record: bool = True, name: str = "vanderpol",
             parameters: dict | None = None, communication_steps: dict | None = None, **experiment) -> Path:
    """A scenario file of ``instances`` Van der Pol oscillators.

    Parameters
    ----------
    folder : pathlib.Path
        Where the file goes.
    fmu : pathlib.Path
        The FMU (``build``).
    instances : int, optional
        How many (default 3).
    coupled : bool, optional
        Couple them in a ring (``x`` of each into ``u`` of the next, k = 0.5 and mu from 0.5 up),
        so that the algorithms differ; default: no connections, k = 0, mu = 1.
    stop_time, step : float, optional
        The experiment, s.
    algorithm : str, optional
        The master algorithm.
    record : bool, optional
        Record every output at 10 ms (default) or nothing.
    name : str, optional
        The scenario's file name (without ``.toml``: the scenario's name).
    parameters : dict, optional
        ``{instance: {parameter: value}}`` on top of those above.
    communication_steps : dict, optional
        ``{instance: its own communication step, s}`` (multi-rate).
    **experiment
        More ``[experiment]`` keys (``corrector_iterations = 1``, ...).

    Returns
    -------
    pathlib.Path
        The scenario file.
    """
    names = [f"vdp{j + 1}" for j in range(instances)]
    connections = [f'"{a}.x -> {b}.u"' for a, b in zip(names, names[1:] + names[:1])] if coupled else []
    lines = [f"connections = [{', '.join(connections)}]", "[experiment]",
             f"stop_time = {stop_time!r}", f"step = {step!r}", f'algorithm = "{algorithm}"',
             f"output_interval = {OUTPUT_INTERVAL!r}"]
    lines += [f"{key} = {json.dumps(value)}" for key, value in experiment.items()]
    if not record:
        lines.append("record = []")
    for j, n in enumerate(names):
        lines += ["[[instance]]", f'name = "{n}"', f'fmu = "{fmu}"']
        if n in (communication_steps or {}):
            lines.append(f"communication_step = {communication_steps[n]!r}")
        values = {"mu": 0.5 + 0.25 * j, "k": 0.5, "x0": 2.0 - 0.5 * j} if coupled else {"mu": 1.0}
        values.update((parameters or {}).get(n, {}))
        lines += ["[instance.parameters]"] + [f"{key} = {value!r}" for key, value in values.items()]
    path = folder / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def pinned(command: list[str]) -> list[str]:
    """``command`` pinned to core 0 with ``taskset -c 0`` (unchanged where taskset is missing).

    Parameters
    ----------
    command : list of str
        The command line.

    Returns
    -------
    list of str
        The command line to run.
    """
    taskset = shutil.which("taskset")
    return [taskset, "-c", "0", *command] if taskset else list(command)


def measure_orchestrator(path: Path, sim_time: float, loop: str, pin: bool = True) -> dict:
    """The orchestrator's stepping of scenario ``path`` in a child process.

    Parameters
    ----------
    path : pathlib.Path
        The scenario file.
    sim_time : float
        Simulated time, s.
    loop : str
        ``"kernel"`` or ``"python"``.
    pin : bool, optional
        Pin the child to core 0 (default).

    Returns
    -------
    dict
        ``{"simulated_s", "wall_s"}``.

    Raises
    ------
    RuntimeError
        If the child gives no result.
    """
    command = [sys.executable, "-m", "benchmarks.trivial", "--child", str(path), repr(sim_time), loop]
    done = subprocess.run(pinned(command) if pin else command, capture_output=True, text=True, cwd=REPO_ROOT)
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if done.returncode != 0 or not lines:
        raise RuntimeError(f"the orchestrator on {path.name} ({loop}) failed: {done.stderr.strip()[-500:]}")
    return json.loads(lines[-1])


def _child(path: str, sim_time: float, loop: str) -> None:
    from orchestrator.master import run
    from orchestrator.system import load_system

    run(load_system(path, stop_time=0.05), loop=loop)          # warm-up: imports, extraction, the kernel
    metrics = run(load_system(path, stop_time=sim_time), loop=loop).metrics
    if metrics["status"] != "completed" or metrics["loop"]["used"] != loop:
        raise SystemExit(f"the run {metrics['status']} with the {metrics['loop']} loop")
    print(json.dumps({"simulated_s": metrics["simulated_time_s"], "wall_s": metrics["stepping_wall_time_s"]}))


def tasks(work: Path, sim_time: float, notes: list[str]) -> list[tuple[tuple, callable]]:
    """The measurements of one round (``benchmarks/run.py``'s section ``trivial``).

    Parameters
    ----------
    work : pathlib.Path
        Scratch folder (the FMU, the scenarios and the SSP archive go there).
    sim_time : float
        Simulated time per measurement, s.
    notes : list of str
        Appended to: a peer that is not installed.

    Returns
    -------
    list of tuple
        ``[(key, function returning {"simulated_s", "wall_s"})]``, keys under ``"trivial"``.
    """
    from benchmarks import peers

    fmu = build(work / "trivial")
    plans = {rec: scenario(work / "trivial", fmu, stop_time=sim_time, record=rec,
                           name=f"vanderpol-{'recorded' if rec else 'unrecorded'}") for rec in (False, True)}
    out: list[tuple[tuple, callable]] = []
    for rec, path in plans.items():
        label = "recording_on" if rec else "recording_off"
        for loop in ("kernel", "python"):
            out.append((("trivial", f"orchestrator_{loop}", label),
                        lambda path=path, loop=loop: measure_orchestrator(path, sim_time, loop)))
    archive = None
    for tool in peers.TOOLS:
        reason = peers.available(tool)
        if reason is not None:
            notes.append(f"trivial: {tool} skipped, not installed ({reason})")
            continue
        if archive is None:
            archive = peers.export(str(plans[False]), work / "trivial" / "vanderpol.ssp", STEP)
        for rec in (False, True):
            out.append((("trivial", tool, "recording_on" if rec else "recording_off"),
                        lambda tool=tool, rec=rec: peers.measure(tool, archive, sim_time, STEP, pin=True, record=rec)))
    return out


def main(argv: list[str] | None = None) -> int:
    """Measure the trivial-FMU section alone and print it (see the module docstring).

    Parameters
    ----------
    argv : list of str, optional
        ``[--sim-time S] [--repeats N]``, or the child form ``--child SCENARIO SIM_TIME LOOP``.

    Returns
    -------
    int
        The exit status.
    """
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child"]:
        _child(argv[1], float(argv[2]), argv[3])
        return 0
    p = argparse.ArgumentParser(prog="python3 -m benchmarks.trivial", description=__doc__.split("\n")[0])
    p.add_argument("--sim-time", type=float, default=20.0, help="simulated seconds per measurement (default 20)")
    p.add_argument("--repeats", type=int, default=3, help="interleaved rounds (default 3)")
    args = p.parse_args(argv)
    from benchmarks.summary import aggregate, trivial_ratios

    notes: list[str] = []
    samples: dict = {}
    with tempfile.TemporaryDirectory(prefix="quadrotor-fmi-trivial-") as tmp:
        plan = tasks(Path(tmp), args.sim_time, notes)
        for r in range(args.repeats):
            for key, function in (plan if r % 2 == 0 else list(reversed(plan))):
                t = _time.perf_counter()
                samples.setdefault(key, []).append(function())
                print(f"  round {r + 1}: {'/'.join(key[1:])} {_time.perf_counter() - t:.1f} s", file=sys.stderr)
    results = aggregate(samples)
    for who, rows in results["trivial"].items():
        for recording, f in rows.items():
            print(f"{who:<22}{recording:<15}{f['sim_s_per_wall_s']:>10.1f}x real time  "
                  f"{f['us_per_master_step']:6.2f} us per step  {f['us_per_instance_step']:6.2f} us per instance")
    for r in trivial_ratios(results):
        print(f"{r['name']:<60}{r['value']:>8.3f}")
    for note in notes:
        print(f"note: {note}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
