"""The native FMUs against the pythonfmu FMUs, in the same run (issue 19, item 7): section ``native``.

For each benchmark system (``benchmarks.summary.SCENARIOS``), Gauss-Seidel at 1 ms:

- the orchestrator stepping the pythonfmu FMUs (``build/fmus``) and the native FMUs
  (``build/fmus-native``, ``build_fmus.ensure_built(native=True)``), interleaved round by
  round with the other measurements;
- libcosim and ecos (Jacobi, as in ``benchmarks.peers``) on the SSP archive exported with
  ``--native`` and on the one exported without, each in a child process.

The ratios native / pythonfmu (simulated seconds per wall second) are of figures measured in
the same run. Without a C compiler the section is skipped with a note.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from benchmarks import peers
from benchmarks.summary import SCENARIOS

__all__ = ["SECTION", "plan", "ratios", "report"]

SECTION = "native"
KINDS = ("pythonfmu", "native")


def _stepping(system) -> dict:
    from orchestrator import run

    m = run(system).metrics
    if m.get("status") != "completed":
        raise RuntimeError(f"{system.name}: the run {m.get('status')}: {m.get('error')}")
    return {"simulated_s": m["simulated_time_s"], "wall_s": m["stepping_wall_time_s"],
            "sim_s_per_wall_s": m["simulated_time_s"] / m["stepping_wall_time_s"]}


def _export(scenario: str, out: Path, step: float, native: bool) -> Path:
    command = [sys.executable, "-m", "orchestrator", "-q", "export-ssp", scenario, str(out), "--step", repr(step)]
    done = subprocess.run(command + (["--native"] if native else []), capture_output=True, text=True,
                          cwd=peers.REPO_ROOT)
    if done.returncode != 0 or not out.is_file():
        raise RuntimeError(f"export-ssp {scenario} failed: {(done.stderr or done.stdout).strip()}")
    return out


def _peer(tool: str, archive: Path, sim_time: float, step: float) -> dict:
    figures = peers.measure(tool, archive, sim_time, step)
    return dict(figures, sim_s_per_wall_s=figures["simulated_s"] / figures["wall_s"])


def plan(sim_time: float, step: float, work: Path, notes: list[str], skip_peers: bool = False) -> list[tuple]:
    """The measurements of the section, as ``benchmarks.run.plan`` lists them.

    Parameters
    ----------
    sim_time : float
        Simulated time of each flight [s].
    step : float
        The master step [s].
    work : pathlib.Path
        Scratch folder (the SSP archives).
    notes : list of str
        Appended to: why something is skipped.
    skip_peers : bool, optional
        Leave libcosim and ecos out.

    Returns
    -------
    list of tuple
        ``[(key, function returning a dict of figures)]``; keys ``("native", scenario, tool, kind)``.
    """
    import build_fmus
    from orchestrator.system import load_system

    try:
        build_fmus.find_compiler()
    except build_fmus.NoCompilerError as error:
        notes.append(f"native: skipped ({error})")
        return []
    folders = {"pythonfmu": [build_fmus.DEFAULT_OUT],
               "native": sorted({p.parent for p in build_fmus.ensure_built(native=True).values()})}
    tasks = []
    for scenario in SCENARIOS:
        for kind in KINDS:
            system = load_system(scenario, stop_time=sim_time, step=step, algorithm="gauss-seidel",
                                 fmu_dirs=folders[kind])
            _stepping(load_system(scenario, stop_time=min(sim_time, 0.2), step=step, fmu_dirs=folders[kind]))
            tasks.append(((SECTION, scenario, "orchestrator", kind), lambda system=system: _stepping(system)))
        if skip_peers:
            continue
        for tool in peers.TOOLS:
            reason = peers.available(tool)
            if reason is not None:
                notes.append(f"native: {tool} skipped, not installed ({reason})")
                continue
            for kind in KINDS:
                archive = work / f"{scenario}-{kind}.ssp"
                if not archive.is_file():
                    _export(scenario, archive, step, kind == "native")
                tasks.append(((SECTION, scenario, tool, kind),
                              lambda tool=tool, archive=archive: _peer(tool, archive, sim_time, step)))
    return tasks


def ratios(results: dict) -> list[dict]:
    """native / pythonfmu of every tool and system measured (the format of ``benchmarks.summary.ratios``).

    Parameters
    ----------
    results : dict
        The aggregated results.

    Returns
    -------
    list of dict
        ``{"name", "value", "numerator", "denominator", "scale"}`` each.
    """
    found = []
    for scenario, tools in results.get(SECTION, {}).items():
        for tool, kinds in tools.items():
            if all(kind in kinds for kind in KINDS):
                path = (SECTION, scenario, tool)
                found.append({"name": f"{scenario} {tool}: native / pythonfmu",
                              "value": kinds["native"]["sim_s_per_wall_s"] / kinds["pythonfmu"]["sim_s_per_wall_s"],
                              "numerator": [*path, "native", "sim_s_per_wall_s"],
                              "denominator": [*path, "pythonfmu", "sim_s_per_wall_s"], "scale": 1.0})
    return found


def report(results: dict) -> list[str]:
    """The printed lines of the section (empty when it was not measured).

    Parameters
    ----------
    results : dict
        The aggregated results.

    Returns
    -------
    list of str
    """
    section = results.get(SECTION)
    if not section:
        return []
    lines = ["", "native FMUs: simulated s per wall s (Gauss-Seidel for the orchestrator, Jacobi for the peers)",
             f"  {'system':<22}{'tool':<14}{'pythonfmu':>12}{'native':>12}{'native / pythonfmu':>22}"]
    for scenario, tools in section.items():
        for tool, kinds in tools.items():
            py, nat = (kinds.get(kind, {}).get("sim_s_per_wall_s") for kind in KINDS)
            ratio = f"{nat / py:.3g}" if py and nat else "-"
            lines.append(f"  {scenario:<22}{tool:<14}{py or float('nan'):>12.4g}{nat or float('nan'):>12.4g}"
                         f"{ratio:>22}")
    return lines
