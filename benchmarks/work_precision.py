"""Work-precision study of the master algorithms: wall time against the deviation from the
monolithic reference, for fixed steps and for step-size control.

For each case (an ideal scenario with its parameters), the monolithic reference
(``orchestrator.analysis.reference``, solve_ivp at rtol 1e-10) is integrated once; then every method
flies the same case and is scored by

    error = max over the recorded instants (every 20 ms) of ||p - p_ref|| (m),
    work  = the master's stepping wall time (s), the median of ``--repeats`` runs.

Methods: Gauss-Seidel and Jacobi (first order) at several fixed steps, the predictor-corrector
at several fixed steps (default: extrapolated predictor + 1 corrector; and with
``corrector_iterations = 0``, the extrapolated predictor alone), and the predictor-corrector
under step-size control at several tolerances.

Printed: one table per case, and for each second-order method the wall-time ratio to
Gauss-Seidel *at equal accuracy*: Gauss-Seidel's time at that method's error, interpolated
(or extrapolated with its fitted line) on Gauss-Seidel's log-log curve, divided by the
method's own time. Written: ``--out`` JSON and a log-log figure (PNG) beside it.

    python benchmarks/work_precision.py [--quick] [--out benchmarks/results/work_precision.json]
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CASES = {
    "paper-ideal": {},
    "helix-0.7-1.5": {"trajectory.kind": 2, "plant.x0": 1.7, "controller.eps1": 0.7, "controller.eps2": 1.5},
    "rf-0.1-4.5": {"controller.eps1": 0.1, "controller.eps2": 4.5},
}
QUICK_CASES = ("paper-ideal", "helix-0.7-1.5")


def methods(quick: bool) -> list[tuple[str, dict]]:
    """The methods tried: fixed steps of each algorithm, and tolerances of step-size control.

    Parameters
    ----------
    quick : bool
        Fewer steps and tolerances.

    Returns
    -------
    list of tuple
        ``(label, load_system settings)`` of every method.
    """
    gs_steps = (2e-3, 1e-3, 5e-4) if quick else (2e-3, 1e-3, 5e-4, 2.5e-4)
    pc_steps = (4e-3, 2e-3, 1e-3) if quick else (4e-3, 2e-3, 1e-3, 5e-4)
    tolerances = (1e-5, 1e-7) if quick else (1e-5, 1e-6, 1e-7, 1e-8)
    out = []
    for h in gs_steps:
        out.append(("gauss-seidel", {"step": h, "algorithm": "gauss-seidel"}))
        out.append(("jacobi", {"step": h, "algorithm": "jacobi"}))
    for h in pc_steps:
        out.append(("predictor-corrector", {"step": h, "algorithm": "predictor-corrector",
                                             "corrector_iterations": 1}))
        out.append(("extrapolated (0 corrector sweeps)", {"step": h, "algorithm": "predictor-corrector",
                                                          "corrector_iterations": 0}))
    for tol in tolerances:
        out.append(("predictor-corrector, step-size control",
                    {"algorithm": "predictor-corrector", "corrector_iterations": 1, "tolerance": tol}))
    return out


def _positions(results) -> np.ndarray:
    return np.column_stack([results["plant.x"], results["plant.y"], results["plant.z"]])


def measure(case: str, parameters: dict, stop_time: float, repeats: int, quick: bool, bar) -> list[dict]:
    """Fly one case with every method and score each against the monolithic reference.

    Parameters
    ----------
    case : str
        The case's name (a key of ``CASES``).
    parameters : dict
        Its parameter values (``paper-ideal`` with these set).
    stop_time : float
        The flight [s].
    repeats : int
        Runs per method; the median wall time counts.
    quick : bool
        The quick set of ``methods``.
    bar : tqdm.tqdm
        Advanced by one per method.

    Returns
    -------
    list of dict
        Per method: ``case``, ``method``, its step or tolerance, and ``error_m`` (max ||p - p_ref||
        over the recorded instants), ``wall_s`` and ``master_steps``; a method whose run failed
        has None figures and a ``note``.

    Raises
    ------
    RuntimeError
        If a run's recording instants differ from the reference's.
    """
    from orchestrator import SimulationError, run
    from orchestrator.analysis.reference import run_reference
    from orchestrator.system import load_system

    reference = run_reference(load_system("paper-ideal", stop_time=stop_time, parameters=parameters,
                                          output_interval=0.02))
    p_ref = _positions(reference)
    rows = []
    for label, settings in methods(quick):
        system = load_system("paper-ideal", stop_time=stop_time, parameters=parameters, output_interval=0.02,
                             **settings)
        walls, error, note = [], None, None
        for _ in range(repeats):
            try:
                results = run(system)
            except SimulationError as exc:
                note = f"failed: {exc}"
                break
            walls.append(results.metrics["stepping_wall_time_s"])
            n = min(len(results.time), len(reference.time))
            if not np.allclose(results.time[:n], reference.time[:n], rtol=0, atol=1e-9):
                raise RuntimeError(f"{case}, {label}: recording instants differ from the reference's")
            error = float(np.max(np.linalg.norm(_positions(results)[:n] - p_ref[:n], axis=1)))
            steps = results.metrics["master_steps"]
        bar.update(1)
        row = {"case": case, "method": label,
               **{k: v for k, v in settings.items() if k not in ("algorithm", "corrector_iterations")}}
        if note:
            row.update(error_m=None, wall_s=None, note=note[:200])
        else:
            row.update(error_m=error, wall_s=float(np.median(walls)), master_steps=steps)
        rows.append(row)
    return rows


def equal_accuracy_gains(rows: list[dict]) -> dict:
    """The wall-time gain of each second-order method over Gauss-Seidel at equal accuracy.

    Per case and method: Gauss-Seidel's wall time at that method's error (log-log interpolation on
    Gauss-Seidel's points, extrapolated with their least-squares line) divided by the method's own
    wall time. A case with fewer than two Gauss-Seidel points is left out.

    Parameters
    ----------
    rows : list of dict
        The rows of ``measure``.

    Returns
    -------
    dict
        ``{"<case> | <method> | <step or tol>": {"error_m", "wall_s", "gauss_seidel_wall_s", "gain"}}``.
    """
    gains = {}
    for case in sorted({r["case"] for r in rows}):
        gs = [(r["error_m"], r["wall_s"]) for r in rows if r["case"] == case and r["method"] == "gauss-seidel"
              and r["error_m"]]
        if len(gs) < 2:
            continue
        le, lw = np.log([g[0] for g in gs]), np.log([g[1] for g in gs])
        slope, intercept = np.polyfit(le, lw, 1)
        for r in rows:
            if r["case"] != case or r["method"] in ("gauss-seidel", "jacobi") or not r["error_m"]:
                continue
            gs_wall = float(np.exp(intercept + slope * np.log(r["error_m"])))
            key = f"{case} | {r['method']} | " + (f"tol {r['tolerance']:g}" if "tolerance" in r
                                                   else f"h {r['step'] * 1e3:g} ms")
            gains[key] = {"error_m": r["error_m"], "wall_s": r["wall_s"], "gauss_seidel_wall_s": gs_wall,
                          "gain": gs_wall / r["wall_s"]}
    return gains


def figure(rows: list[dict], path: Path) -> None:
    """Draw the log-log work-precision figure, one panel per case, into ``path`` (atomically).

    Parameters
    ----------
    rows : list of dict
        The rows of ``measure``.
    path : pathlib.Path
        The PNG file.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = sorted({r["case"] for r in rows}, key=list(CASES).index)
    fig, axes = plt.subplots(1, len(cases), figsize=(5.2 * len(cases), 4.4), squeeze=False)
    styles = {"gauss-seidel": ("o-", "C0"), "jacobi": ("s--", "C1"), "predictor-corrector": ("^-", "C2"),
              "extrapolated (0 corrector sweeps)": ("v-", "C4"),
              "predictor-corrector, step-size control": ("D:", "C3")}
    for ax, case in zip(axes[0], cases):
        for method, (style, colour) in styles.items():
            pts = [(r["wall_s"], r["error_m"], r) for r in rows
                   if r["case"] == case and r["method"] == method and r["error_m"]]
            if not pts:
                continue
            ax.loglog([p[0] for p in pts], [p[1] for p in pts], style, color=colour, label=method)
            for w, e, r in pts:
                tag = f"{r['tolerance']:g}" if "tolerance" in r else f"{r['step'] * 1e3:g}"
                ax.annotate(tag, (w, e), textcoords="offset points", xytext=(3, 3), fontsize=6, color=colour)
        ax.set_title(case)
        ax.set_xlabel("stepping wall time [s]")
        ax.set_ylabel("max ||p - p_ref|| [m]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle("Work-precision: labels are steps [ms] or tolerances", fontsize=10)
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, path)
    plt.close(fig)


def main(argv=None) -> int:
    """The command line: run the study, print the tables and gains, write the JSON file and the figure.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0.
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="2 cases, 3 s flights, fewer steps and tolerances")
    parser.add_argument("--stop-time", type=float, help="flight length, s (default 10, quick 3)")
    parser.add_argument("--repeats", type=int, default=1, help="runs per method; the median wall time counts")
    parser.add_argument("--cases", nargs="+", choices=list(CASES), help="cases to run (default: all, quick: 2)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/work_precision.json"),
                        help="JSON output; the figure goes beside it as .png")
    args = parser.parse_args(argv)
    if args.repeats < 1 or (args.stop_time is not None and not args.stop_time > 0):
        parser.error("--repeats must be >= 1 and --stop-time > 0")
    logging.basicConfig(level=logging.ERROR)
    from tqdm import tqdm

    from build_fmus import ensure_built
    ensure_built()
    stop_time = args.stop_time or (3.0 if args.quick else 10.0)
    cases = args.cases or (list(QUICK_CASES) if args.quick else list(CASES))
    rows = []
    with tqdm(total=len(cases) * len(methods(args.quick)), desc="work-precision", unit="run") as bar:
        for case in cases:
            rows += measure(case, CASES[case], stop_time, args.repeats, args.quick, bar)
    gains = equal_accuracy_gains(rows)
    for case in cases:
        print(f"\n{case} ({stop_time:g} s)")
        print(f"  {'method':42s} {'setting':>12s} {'max |dp| [m]':>13s} {'wall [s]':>9s}")
        for r in rows:
            if r["case"] != case:
                continue
            setting = f"tol {r['tolerance']:g}" if "tolerance" in r else f"h {r['step'] * 1e3:g} ms"
            err = f"{r['error_m']:.3e}" if r["error_m"] is not None else r.get("note", "")[:40]
            wall = f"{r['wall_s']:.2f}" if r["wall_s"] is not None else "-"
            print(f"  {r['method']:42s} {setting:>12s} {err:>13s} {wall:>9s}")
    print("\nwall-time gain over Gauss-Seidel at equal accuracy:")
    for key, g in gains.items():
        print(f"  {key:70s} {g['gain']:7.1f}x  (error {g['error_m']:.2e} m)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    payload = {"stop_time_s": stop_time, "repeats": args.repeats, "date": time.strftime("%Y-%m-%d %H:%M"),
               "rows": rows, "equal_accuracy_gain": gains}
    with tempfile.NamedTemporaryFile("w", dir=args.out.parent, delete=False, suffix=".tmp") as f:
        json.dump(payload, f, indent=2)
    os.replace(f.name, args.out)
    figure(rows, args.out.with_suffix(".png"))
    print(f"\nwrote {args.out} and {args.out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
