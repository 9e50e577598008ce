"""The paper in one command: Sections 5 and 6 run, measured, drawn and assembled into report.md.

``run_paper(out_dir, quick=False, executor=..., ...)`` runs, on the chosen executor (every run
is a point of ``sweep.run_sweep``, so the process pool or Dask runs them all):

Section 5 (ideal case)
  ``s5-ideal``            the ideal flight ``paper-ideal`` (co-simulation) and
  ``s5-ideal-reference``  its monolithic reference (``orchestrator.analysis.reference``): ||p~|| at the
                          times of the reference table (``SPEC_TIMES``), the largest co-simulation - reference difference
  ``s5-grid-reference``   the (eps1, eps2) grid of ``paper-ideal-sweep`` through the reference
                          (its ``decay_table.md``)
  ``s5-grid``             the same grid co-simulated (``decay_table.md``, sweep figures)
Section 6 (practical conditions)
  ``s6-practical-rf``, ``s6-practical-helix``  both practical trajectories (Figs. 9-11)
  ``s6-grid``             the practical grid ``practical-sweep`` (cases rf and helix): power of
                          the commanded forces above 5 Hz and RMS ||p~|| per point
  ``s6-breakdown-rf``, ``s6-breakdown-helix``  the printed noise, ``paper-practical-rf``
                          and ``-helix``, over several seeds: when and how the loop breaks down
  ``s6-robustness``       a small robustness map (``orchestrator.studies.robustness``)

and writes ``report.md`` into ``out_dir``: every table (the measured numbers beside what the
paper printed, ``paper_printed``), every figure with its caption (linked, relative to
``out_dir``) and the wall time of every stage; and ``report.html``, the same with the figures
inline (``report_html``). ``quick=True`` (``QUICK``)
is a short version: 2 s flights and 2 x 2 grids; the full version (``FULL``) has the
paper's stop times and grids.
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import os
import time as _time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from ..core.names import EPSILONS
from .paper_printed import BREAKDOWN, IDEAL, PRACTICAL, caption, printed_grid_table
from ..results.recorder import Results
from .paper_figures import FiguresAhead, figure_workers
from .report_html import write_html
from ..core.status import RunStatus
from .sweep import run_sweep, seed_statistics

SPEC_TIMES = (0.0, 1.0, 5.0, 10.0, 30.0, 60.0)      # s, the rows of the ideal flight's reference table (README, Section 5)


@dataclass(frozen=True)
class Plan:
    """What ``run_paper`` runs (stop times in s; None: the scenario's).

    Parameters
    ----------
    ideal_stop : float or None
        Stop time of the ideal flight ``paper-ideal`` (the scenario's: 300 s).
    grid_stop : float or None
        Stop time of each point of the eps grid ``paper-ideal-sweep`` (the scenario's: 60 s).
    ideal_grid : dict
        The eps grid of Section 5, ``{"controller.eps1": [...], "controller.eps2": [...]}``.
    practical_stop : float or None
        Stop time of ``practical-rf``, ``practical-helix`` and ``practical-sweep`` (300 s).
    practical_grid : dict
        The eps grid of the practical sweep, keyed like ``ideal_grid``.
    breakdown_stop : float or None
        Stop time of ``paper-practical-rf`` / ``-helix`` (300 s; they break down within seconds).
    breakdown_seeds : int
        Seeds of each of the two breakdown stages.
    robustness_scales : tuple of float
        Noise scales of the robustness map (``robustness.run_robustness``).
    robustness_eps1 : tuple of float
        Values of ``controller.eps1`` of the robustness map.
    robustness_seeds : int
        Seeds per cell of the robustness map.
    robustness_stop : float or None, optional
        Stop time of the robustness runs (default None, the scenario's).
    grid_step : float or None, optional
        Master step of the co-simulated eps grid (default None, the scenario's 0.5 ms;
        ``paper --native`` uses ``NATIVE_GRID_STEP``).
    """

    ideal_stop: float | None                 # paper-ideal (300 s)
    grid_stop: float | None                  # paper-ideal-sweep (60 s)
    ideal_grid: dict                         # {eps1: [...], eps2: [...]}
    practical_stop: float | None             # practical-rf/-helix, practical-sweep (300 s)
    practical_grid: dict
    breakdown_stop: float | None             # paper-practical-rf/-helix (300 s; they break down < 1 s)
    breakdown_seeds: int
    robustness_scales: tuple
    robustness_eps1: tuple
    robustness_seeds: int
    robustness_stop: float | None = None
    grid_step: float | None = None           # paper-ideal-sweep's master step (0.5 ms)


#: The master step of the co-simulated eps grid when the native FMUs fly (``paper --native``): the
#: eps1 = 0.1 row is within 5 % of the monolithic reference at this step, and not at 0.5 ms
#: (docs/section5.md, "The eps1 = 0.1 row and the master step").
NATIVE_GRID_STEP = 5e-5

FULL = Plan(ideal_stop=None, grid_stop=None,
            ideal_grid={EPSILONS[0]: [0.1, 0.4, 0.7, 1.0], EPSILONS[1]: [0.5, 1.5, 2.5, 3.5, 4.5]},
            practical_stop=None,
            practical_grid={EPSILONS[0]: [0.1, 0.4, 0.7, 1.0], EPSILONS[1]: [0.5, 1.5, 2.5, 3.5, 4.5]},
            breakdown_stop=None, breakdown_seeds=10,
            robustness_scales=(0.0, 0.03, 0.1, 1.0), robustness_eps1=(0.7, 1.0), robustness_seeds=3)
QUICK = Plan(ideal_stop=2.0, grid_stop=2.0, ideal_grid={EPSILONS[0]: [0.4, 1.0], EPSILONS[1]: [0.5, 2.5]},
             practical_stop=2.0, practical_grid={EPSILONS[0]: [0.7, 1.0], EPSILONS[1]: [1.5, 2.5]},
             breakdown_stop=2.0, breakdown_seeds=2,
             robustness_scales=(0.0, 1.0), robustness_eps1=(1.0,), robustness_seeds=2, robustness_stop=2.0)


@dataclass
class Stage:
    """One stage of ``run_paper``, for the report's table of wall times.

    Parameters
    ----------
    key : str
        The stage folder, e.g. ``"s5-grid"``.
    title : str
        Its title in the report.
    runs : int
        Runs planned (``planned_runs``).
    wall_s : float, optional
        Wall time of the stage [s].
    run_wall_s : float, optional
        Sum of the wall times of its runs [s] (their metrics' ``wall_time_s``).
    failed : int, optional
        Runs that did not complete.
    """
    key: str
    title: str
    runs: int
    wall_s: float = 0.0
    run_wall_s: float = 0.0
    failed: int = 0


def planned_runs(plan: Plan) -> dict[str, int]:
    """Number of runs of every stage, in order.

    Parameters
    ----------
    plan : Plan
        ``FULL``, ``QUICK`` or another plan.

    Returns
    -------
    dict of str to int
        ``{stage folder: runs}``.
    """
    n_ideal = math.prod(len(v) for v in plan.ideal_grid.values())
    n_practical = 2 * math.prod(len(v) for v in plan.practical_grid.values())
    return {"s5-ideal": 1, "s5-ideal-reference": 1, "s5-grid-reference": n_ideal, "s5-grid": n_ideal,
            "s6-practical-rf": 1, "s6-practical-helix": 1, "s6-grid": n_practical,
            "s6-breakdown-rf": plan.breakdown_seeds, "s6-breakdown-helix": plan.breakdown_seeds,
            "s6-robustness": len(plan.robustness_scales) * len(plan.robustness_eps1) * plan.robustness_seeds}


# --------------------------------------------------------------------------- helpers

def _g(value, digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return str(value)
    return f"{value:.{digits}g}"


def _position_error(res: Results) -> np.ndarray:
    return np.sqrt(sum((res[f"trajectory.{a}_d"] - res[f"plant.{a}"]) ** 2 for a in "xyz"))


def _at(res: Results, values: np.ndarray, t: float):
    """The value at the sample nearest to t (None beyond the run)."""
    if not len(res.time) or t > res.time[-1] + 1e-9:
        return None
    return float(values[int(np.argmin(np.abs(res.time - t)))])


class _Report:
    """report.md under construction: text, tables and figure links relative to the report folder."""

    def __init__(self, out: Path):
        self.out = out
        self.lines: list[str] = []
        self.figures: list[Path] = []

    def add(self, *lines: str) -> None:
        self.lines.extend(lines)

    def figure(self, path: Path, text: str) -> None:
        rel = Path(os.path.relpath(path, self.out)).as_posix()
        self.figures.append(path)
        self.lines += [f"![{text}]({rel})", "", f"*{text}.*", ""]

    def figures_of(self, paths: Iterable[Path], prefix: str) -> None:
        for path in paths:
            self.figure(Path(path), caption(Path(path).stem, prefix))

    def text(self) -> str:
        return "\n".join(self.lines).rstrip() + "\n"


# --------------------------------------------------------------------------- the paper

def run_paper(out_dir: str | os.PathLike, *, quick: bool = False, executor: str = "process",
              scheduler: str | None = None, workers: int | None = None,
              fmu_dirs: Iterable[os.PathLike] | None = None, fmt: str = "png", plan: Plan | None = None,
              reference_rhs: str = "python", grid_step: float | None = None,
              on_start: Callable[[int], None] | None = None, resume: bool = False,
              on_stage: Callable[[str], None] | None = None,
              progress: Callable[[dict], None] | None = None) -> Path:
    """Run Sections 5 and 6 and write ``out_dir/report.md``; returns its path.

    Every run is a point of ``sweep.run_sweep`` (the robustness map: ``robustness.run_robustness``);
    each stage writes its sweep folder into ``out_dir`` (see the module docstring).

    Parameters
    ----------
    out_dir : str or os.PathLike
        The report folder (created).
    quick : bool, optional
        The short version (``QUICK``) instead of the full one (``FULL``).
    executor : str, optional
        ``"process"`` (default) or ``"dask"``, as for ``sweep.run_sweep``; with ``"dask"`` and no
        ``scheduler`` one LocalCluster of ``workers`` processes serves every stage.
    scheduler : str, optional
        Address of a running Dask scheduler.
    workers : int, optional
        Worker processes (default: the number of CPUs).
    fmu_dirs : iterable of os.PathLike, optional
        Folders to look for the FMUs in.
    fmt : str, optional
        Figure format (default ``"png"``).
    plan : Plan, optional
        Replaces both ``FULL`` and ``QUICK`` (``quick`` is then ignored).
    reference_rhs : str, optional
        The monolithic references' right-hand side (``sweep.run_sweep``'s ``reference_rhs``):
        ``"python"`` (default), ``"c"`` or ``"auto"``; ``paper --native`` passes ``"auto"``.
    grid_step : float, optional
        Replaces the plan's ``grid_step`` (the co-simulated eps grid's master step).
    on_start : callable, optional
        Called once with the total number of runs.
    resume : bool, default False
        Keep the sweeps' finished points in ``out_dir`` (``run_sweep(..., resume=True)``); the
        robustness map runs again.
    on_stage : callable, optional
        Called with each stage's title as it starts.
    progress : callable, optional
        Called with every finished run's row.

    Returns
    -------
    pathlib.Path
        The path of report.md.
    """
    from .robustness import run_robustness

    plan = plan or (QUICK if quick else FULL)
    quick_version = plan is QUICK
    if grid_step is not None:
        plan = dataclasses.replace(plan, grid_step=grid_step)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fmu_dirs = [str(d) for d in fmu_dirs] if fmu_dirs is not None else None
    counts = planned_runs(plan)
    if on_start:
        on_start(sum(counts.values()))
    cluster = None
    if executor == "dask" and scheduler is None:
        import logging

        from .executors import dashboard_address, require_dask

        require_dask()
        from distributed import LocalCluster

        for name in ("distributed", "bokeh", "tornado"):
            logging.getLogger(name).setLevel(logging.ERROR)
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               dashboard_address=dashboard_address(), silence_logs=logging.ERROR)
        scheduler = cluster.scheduler_address
    stages: dict[str, Stage] = {}
    started = _time.perf_counter()

    def sweep(key: str, title: str, scenario: str, **options) -> list[dict]:
        stage = stages[key] = Stage(key, title, counts[key])
        if on_stage:
            on_stage(title)
        t0 = _time.perf_counter()
        rows = run_sweep(scenario, out_dir=out / key, workers=workers, fmu_dirs=fmu_dirs, executor=executor,
                         scheduler=scheduler, progress=progress, resume=resume, **options)
        stage.wall_s = _time.perf_counter() - t0
        _account(stage, rows)
        return rows

    report = _Report(out)
    try:
        # ---------------------------------------------------------------- Section 5
        ideal_rows = sweep("s5-ideal", "Section 5: ideal flight", "paper-ideal", points=[{}],
                           stop_time=plan.ideal_stop)
        ref_rows = sweep("s5-ideal-reference", "Section 5: ideal flight, monolithic reference", "paper-ideal",
                         points=[{}], stop_time=plan.ideal_stop, reference=True, reference_rhs=reference_rhs)
        grid_ref_rows = sweep("s5-grid-reference", "Section 5: eps grid, reference", "paper-ideal-sweep",
                              grid=plan.ideal_grid, stop_time=plan.grid_stop, reference=True,
                              reference_rhs=reference_rhs)
        grid_rows = sweep("s5-grid", "Section 5: eps grid, co-simulation", "paper-ideal-sweep",
                          grid=plan.ideal_grid, stop_time=plan.grid_stop, step=plan.grid_step)
        # ---------------------------------------------------------------- Section 6
        practical_rows = {case: sweep(f"s6-practical-{case}", f"Section 6: practical-{case}", f"practical-{case}",
                                      points=[{}], stop_time=plan.practical_stop) for case in ("rf", "helix")}
        practical_grid_rows = sweep("s6-grid", "Section 6: practical grid", "practical-sweep",
                                    grid=plan.practical_grid, stop_time=plan.practical_stop)
        breakdown_rows = {case: sweep(f"s6-breakdown-{case}", f"Section 6: printed noise, {case}",
                                      f"paper-practical-{case}", seeds=plan.breakdown_seeds,
                                      stop_time=plan.breakdown_stop) for case in ("rf", "helix")}
        key = "s6-robustness"
        stage = stages[key] = Stage(key, "Section 6: robustness map", counts[key])
        if on_stage:
            on_stage(stage.title)
        t0 = _time.perf_counter()
        robustness_rows: list[dict] = []

        def robustness_progress(row: dict) -> None:
            robustness_rows.append(row)
            if progress:
                progress(row)

        robustness = run_robustness("practical-rf", scales=plan.robustness_scales, eps1=plan.robustness_eps1,
                                    seeds=plan.robustness_seeds, stop_time=plan.robustness_stop, out_dir=out / key,
                                    workers=workers, fmu_dirs=fmu_dirs, fmt=fmt, executor=executor,
                                    scheduler=scheduler, progress=robustness_progress)
        stage.wall_s = _time.perf_counter() - t0
        _account(stage, robustness_rows)
    finally:
        if cluster is not None:
            cluster.close()

    # -------------------------------------------------------------------- figures and report
    if on_stage:
        on_stage("figures and report")
    t0 = _time.perf_counter()
    if quick_version:
        report.add("> **Not the paper's numbers: the quick version** (2 s flights, 2 x 2 grids) checks the pipeline. "
                   "Missing against the paper: ‖p~‖ after 2 s (the 5-60 s rows), the RMS windows [100, 300] s and "
                   "[50, 300] s, the decay rates λ and the 1 % times t1% of ‖z‖ and ‖x‖ (they need 60 s flights), "
                   "and the breakdown statistics over 10 seeds; `python -m orchestrator paper` flies them.", "")
    report.add(f"# The paper reproduced: Sections 5 and 6{' (quick version)' if quick_version else ''}", "",
               f"Written by `python -m orchestrator paper{' --quick' if quick_version else ''} --executor {executor}`"
               f" on {_dt.datetime.now(_dt.timezone.utc):%Y-%m-%d %H:%M} UTC. Every number below is measured from "
               "the runs in this folder (one subfolder per stage; each run's `results.parquet` and "
               "`metrics.json` in its point folder, each stage's `summary.parquet` / `summary.csv`). The column "
               "*paper printed* sets beside them what the paper shows (its figure) as an independent monolithic "
               "simulation of the same equations read it into numbers (docs/model.md §13, tables (a)-(c)).", "")
    ahead = FiguresAhead([out / "s5-ideal" / ideal_rows[0]["folder"]]
                         + [out / f"s6-practical-{c}" / practical_rows[c][0]["folder"] for c in ("rf", "helix")],
                         [out / "s5-grid", out / "s6-grid"], fmt, figure_workers(workers))
    try:
        _section5(report, out, ideal_rows, ref_rows, grid_ref_rows, grid_rows, plan, fmt, ahead)
        _section6(report, out, practical_rows, practical_grid_rows, breakdown_rows, robustness, plan, fmt, ahead)
    finally:
        ahead.close()
    figures_s = _time.perf_counter() - t0
    total = _time.perf_counter() - started
    _timings(report, stages, figures_s, total, executor, scheduler if cluster is None else None, workers)
    path = out / "report.md"
    tmp = out / ".report.md.tmp"
    tmp.write_text(report.text())
    os.replace(tmp, path)
    try:
        write_html(path)             # report.html: the same, figures inline
    except ModuleNotFoundError as exc:          # an environment installed before markdown was a dependency
        import logging

        logging.getLogger(__name__).warning("report.html not written: %s (python3 -m pip install -e . installs it)",
                                            exc)
    return path


def _account(stage: Stage, rows: list[dict]) -> None:
    stage.run_wall_s = sum(float((r.get("metrics") or {}).get("wall_time_s") or 0.0) for r in rows)
    stage.failed = sum(r["status"] != RunStatus.COMPLETED for r in rows)


_RHS_TEXT = {"c": "in C: the generated right-hand side, DOP853 stepped in C",
             "python": "in Python: the Python right-hand side, DOP853 stepped by scipy"}


def _section5(report, out, ideal_rows, ref_rows, grid_ref_rows, grid_rows, plan, fmt, plots) -> None:
    report.add("## Section 5: the ideal case", "")
    cosim_dir, ref_dir = out / "s5-ideal" / ideal_rows[0]["folder"], out / "s5-ideal-reference" / ref_rows[0]["folder"]
    cosim, ref = Results.read(cosim_dir), Results.read(ref_dir)
    m, mr = cosim.metrics, ref.metrics
    stop = m.get("stop_time_s", m.get("stop_time"))
    report.add(f"### The ideal flight (`paper-ideal`, eps1 = 1, eps2 = 0.5, {stop:g} s)", "",
               f"Co-simulation: {m.get('status')}, {_g(m.get('simulated_time_s'))} s simulated in "
               f"{_g(m.get('wall_time_s'), 3)} s of wall time; reference (scipy's DOP853, rtol 1e-10, "
               f"{_RHS_TEXT.get(mr.get('rhs'), _RHS_TEXT['python'])}): "
               f"{mr.get('status')}, {_g(mr.get('wall_time_s'), 3)} s.", "",
               "| quantity | paper printed | monolithic reference | co-simulation |", "|---|---|---|---|")
    e, er = _position_error(cosim), _position_error(ref)
    for t in SPEC_TIMES:
        if t <= stop + 1e-9:
            report.add(f"| ‖p~‖ at {t:g} s [m] | {IDEAL.get(f'p_err@{t:g}', '–')} | {_g(_at(ref, er, t))} | "
                       f"{_g(_at(cosim, e, t))} |")
    window = m.get("rms_window")
    window = f" [{window[0]:g}, {window[1]:g}] s" if isinstance(window, list) and len(window) == 2 else ""
    for key, label in (("rms_position_error_window", f"RMS ‖p~‖ over the window{window} [m]"),
                       ("max_force", "max f_i [N]"), ("min_force", "min f_i [N]"),
                       ("min_thrust", "min T [N]"), ("max_thrust", "max T [N]"),
                       ("max_abs_phi", "max abs(φ) [rad]"), ("max_abs_theta", "max abs(θ) [rad]")):
        report.add(f"| {label} | {IDEAL.get(key, '–')} | {_g(mr.get(key))} | {_g(m.get(key))} |")
    n = min(len(cosim.time), len(ref.time))
    if n and np.allclose(cosim.time[:n], ref.time[:n], atol=1e-9):
        diff = np.sqrt(sum((cosim[f"plant.{a}"][:n] - ref[f"plant.{a}"][:n]) ** 2 for a in "xyz"))
        k = int(np.argmax(diff))
        report.add("", f"Co-simulation error ({_scheme(ideal_rows)}): "
                       f"max ‖p_cosim − p_ref‖ = {diff[k]:.4g} m at t = {cosim.time[k]:.3g} s.")
    report.add("")
    report.figures_of(plots.plot_run(cosim_dir, fmt), "paper-ideal (co-simulation)")

    report.add("### The ε grid (Figs. 4-6)", "",
               f"{len(grid_rows)} (ε1, ε2) pairs ({', '.join(f'{k} = {v}' for k, v in plan.ideal_grid.items())}), "
               f"{_g(grid_rows[0]['metrics'].get('stop_time_s') if grid_rows[0]['metrics'] else plan.grid_stop)} s "
               "each. t5: time after which ‖p~‖ stays below 0.05 m; λ: fitted decay rate of ‖y‖, ‖z‖, ‖x‖; t1%: "
               "time after which the norm stays below 1 % of its peak (the definitions of orchestrator.analysis.metrics).", "",
               "Monolithic reference (`sweep paper-ideal-sweep --reference`):", "")
    report.add(_read(out / "s5-grid-reference" / "decay_table.md"), "",
               f"Co-simulation (`sweep paper-ideal-sweep`, {_scheme(grid_rows)}):", "",
               _read(out / "s5-grid" / "decay_table.md"), "",
               "Paper printed (Figs. 4-6, read by the independent reference, docs/model.md §13(b), 60 s flights):",
               "", printed_grid_table(_pairs(plan.ideal_grid)), "")
    report.figures_of(plots.plot_sweep(out / "s5-grid", fmt), "paper-ideal-sweep (co-simulation)")


def _pairs(grid: dict) -> list[tuple[float, float]]:
    """The (eps1, eps2) pairs of a grid, eps1 outer."""
    return [(e1, e2) for e1 in grid[EPSILONS[0]] for e2 in grid[EPSILONS[1]]]


def _scheme(rows: list[dict]) -> str:
    """The master algorithm and step of the runs, as their metrics say (e.g. "gauss-seidel, 0.5 ms")."""
    m = next((r["metrics"] for r in rows if r.get("metrics")), {})
    step = m.get("step_s")
    return f"{m.get('algorithm', 'the scenario algorithm')}, " + (f"{step * 1e3:g} ms master step" if step else
                                                                 "the scenario's master step")


def _read(path: Path) -> str:
    return path.read_text().rstrip() if path.is_file() else "(not written)"


def _section6(report, out, practical_rows, grid_rows, breakdown_rows, robustness, plan, fmt, plots) -> None:
    report.add("## Section 6: practical conditions", "",
               "### Both practical trajectories (`practical-rf`, `practical-helix`; Figs. 9-11)", "",
               "| quantity | practical-rf | paper printed (RF) | practical-helix | paper printed (helix) |",
               "|---|---|---|---|---|")
    res = {case: Results.read(out / f"s6-practical-{case}" / rows[0]["folder"]) for case, rows in practical_rows.items()}
    window = res["rf"].metrics.get("rms_window")
    window = f" [{window[0]:g}, {window[1]:g}] s" if isinstance(window, list) and len(window) == 2 else ""
    for key, label in (("status", "status"), ("t_end", "time flown [s]"),
                       ("rms_position_error_window", f"RMS ‖p~‖ over the window{window} [m]"),
                       ("max_force", "max f_cmd [N]"), ("max_force_lag", "max f_act (lag output) [N]"),
                       ("saturated_fraction_any", "time saturated, any rotor"),
                       ("saturated_fraction_per_rotor", "time saturated, per rotor"),
                       ("min_mu1", "min μ1 [N]"), ("force_hf_fraction", "power fraction of f_cmd above 5 Hz")):
        cells = []
        for c in ("rf", "helix"):
            value = res[c].metrics.get(key)
            cells += [value if isinstance(value, str) else _g(value), PRACTICAL[c].get(key, "–")]
        report.add(f"| {label} | " + " | ".join(cells) + " |")
    report.add("")
    report.add(*_same_values_note(res), "")
    for case in ("rf", "helix"):
        report.figures_of(plots.plot_run(out / f"s6-practical-{case}" / practical_rows[case][0]["folder"], fmt),
                          f"practical-{case}")

    report.add("### The practical grid (`practical-sweep`)", "",
               "Per (ε1, ε2): power of the commanded forces above 5 Hz per rotor `force_hf_power` [10⁻³ N²] "
               "(its fraction `force_hf_fraction`), RMS ‖p~‖ over the window [mm]; or when the run broke down.", "")
    e1s, e2s = plan.practical_grid[EPSILONS[0]], plan.practical_grid[EPSILONS[1]]
    for case in ("rf", "helix"):
        rows = {(float(r["parameters"][EPSILONS[0]]), float(r["parameters"][EPSILONS[1]])): r
                for r in grid_rows if r.get("case") == case}
        report.add(f"Case {case}:", "", "| ε1 \\ ε2 | " + " | ".join(_g(v) for v in e2s) + " |",
                   "|---|" + "---|" * len(e2s))
        for e1 in e1s:
            cells = []
            for e2 in e2s:
                r = rows.get((float(e1), float(e2)))
                mm = (r or {}).get("metrics") or {}
                if r is None:
                    cells.append("–")
                elif r["status"] != RunStatus.COMPLETED:
                    info = r.get("breakdown")
                    cells.append(f"broke down at {info['time_s']:.3g} s" if info else r["status"])
                else:
                    hf, frac, rms = mm.get("force_hf_power"), mm.get("force_hf_fraction"), \
                        mm.get("rms_position_error_window")
                    cells.append(f"{_g(hf * 1e3 if hf is not None else None)} ({_g(frac, 2)}), "
                                 f"{_g(rms * 1e3 if rms is not None else None)} mm")
            report.add(f"| {_g(e1)} | " + " | ".join(cells) + " |")
        report.add("")
    report.figures_of(plots.plot_sweep(out / "s6-grid", fmt), "practical-sweep")

    report.add("### The printed noise breaks the loop down (`paper-practical-rf`, `-helix`)", "",
               "The sensor noise as the paper prints it (0.01 m on p, 1.0 m/s on p', 0.05 rad on η, 5.0 rad/s on "
               "ω), null initial conditions, the actuator starting at 0 N; the paper shows these flights bounded "
               "(Figs. 9-11).", "",
               "| scenario | seeds | runs broken down | breakdown time: median [min, max] | conditions | paper printed |",
               "|---|---|---|---|---|---|")
    for case, rows in breakdown_rows.items():
        (group,) = seed_statistics(rows)
        times = [t for t in group["breakdown_times"] if t is not None]
        span = f"{np.median(times):.3g} s [{min(times):.3g}, {max(times):.3g}]" if times else "–"
        conditions = ", ".join(f"{k}: {v}" for k, v in group["breakdown_conditions"].items()) or "–"
        report.add(f"| paper-practical-{case} | {', '.join(str(s) for s in group['seeds'])} | "
                   f"{group['runs'] - group['completed']} of {group['runs']} | {span} | {conditions} | "
                   f"{BREAKDOWN[case]} |")
    report.add("")

    report.add("### Robustness map (`robustness practical-rf`)", "", robustness["table"].rstrip(), "")
    for path in robustness["files"]:
        if Path(path).suffix.lstrip(".") == fmt:
            report.figure(Path(path), caption(Path(path).stem, "robustness"))


def _same_values_note(res: dict) -> list[str]:
    """A word on RF and helix values that agree to the digits shown (they are not copies)."""
    values = [res[c].metrics.get("rms_position_error_window") for c in ("rf", "helix")]
    if not all(isinstance(v, float) for v in values) or _g(values[0]) != _g(values[1]):
        return []
    return [f"RF and helix give the same RMS ‖p~‖ to the digits shown ({values[0]:.6g} and {values[1]:.6g} m): "
            "not a copy. Both fly the same sensor noise sequence (seed 12345) from a start on their trajectory, "
            "and the tracking error is the closed loop's response to that noise; both paths are slow enough "
            "(below 0.2 m/s) that what differs between them barely enters it. Over 300 s the two differ "
            "(the reference's 0.0634 and 0.0623 m)."]


def _timings(report, stages: dict[str, Stage], figures_s: float, total: float, executor: str,
             scheduler: str | None, workers: int | None) -> None:
    where = f"a Dask cluster at {scheduler}" if scheduler else (
        f"a Dask LocalCluster of {workers or os.cpu_count()} workers" if executor == "dask"
        else f"{workers or os.cpu_count()} local worker processes")
    report.add("## Timings", "", f"On {where}, {os.cpu_count()} CPUs on this machine. Run wall time: the sum "
               "of the runs' own wall times (what one process would need).", "",
               "| stage | runs | not completed | wall time [s] | run wall time [s] |", "|---|---|---|---|---|")
    for s in stages.values():
        report.add(f"| {s.title} | {s.runs} | {s.failed} | {s.wall_s:.1f} | {s.run_wall_s:.1f} |")
    report.add(f"| figures and report | | | {figures_s:.1f} | |",
               f"| **total** | {sum(s.runs for s in stages.values())} | {sum(s.failed for s in stages.values())} | "
               f"**{total:.1f}** | {sum(s.run_wall_s for s in stages.values()):.1f} |", "")
