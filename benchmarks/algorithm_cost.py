"""Wall time per master step of each master algorithm, relative to Gauss-Seidel, side by side.

Flies one scenario with Gauss-Seidel, Jacobi, the predictor-corrector with one corrector
sweep, the extrapolated predictor alone (``corrector_iterations = 0``) and the issue's scheme
(Gauss-Seidel predictor + one corrector), in interleaved rounds in this one process (the order
reversed every other round), and prints the median stepping wall time of each
(``metrics["stepping_wall_time_s"]``) with its ratio to Gauss-Seidel's.

    python benchmarks/algorithm_cost.py [SCENARIO] [--sim-time S] [--repeats N] [--out FILE.json]
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import sys
import tempfile
from pathlib import Path

VARIANTS = {
    "gauss-seidel": {"algorithm": "gauss-seidel"},
    "jacobi": {"algorithm": "jacobi"},
    "predictor-corrector": {"algorithm": "predictor-corrector", "corrector_iterations": 1},
    "extrapolated predictor alone": {"algorithm": "predictor-corrector", "corrector_iterations": 0},
    "gauss-seidel predictor + corrector": {"algorithm": "predictor-corrector", "corrector_iterations": 1,
                                           "predictor": "gauss-seidel"},
}


def measure(scenario: str, sim_time: float, repeats: int) -> dict:
    """Fly ``scenario`` with every variant of ``VARIANTS``, ``repeats`` interleaved rounds.

    Parameters
    ----------
    scenario : str
        A scenario name or path.
    sim_time : float
        The stop time of each flight [s].
    repeats : int
        Rounds (the order is reversed every other round).

    Returns
    -------
    dict
        ``{variant: {"wall_s": median stepping wall time, "samples": [...], "master_steps": ...,
        "us_per_step": ..., "ratio_to_gauss_seidel": ...}}``.
    """
    from orchestrator import run
    from orchestrator.system import load_system

    systems = {name: load_system(scenario, stop_time=sim_time, **settings) for name, settings in VARIANTS.items()}
    samples: dict[str, list[float]] = {name: [] for name in VARIANTS}
    steps = {}
    order = list(VARIANTS)
    for r in range(repeats):
        for name in (order if r % 2 == 0 else order[::-1]):
            results = run(systems[name])
            samples[name].append(results.metrics["stepping_wall_time_s"])
            steps[name] = results.metrics["master_steps"]
    out = {}
    for name, values in samples.items():
        wall = statistics.median(values)
        out[name] = {"wall_s": wall, "samples": values, "master_steps": steps[name],
                     "us_per_step": 1e6 * wall / steps[name]}
    base = out["gauss-seidel"]["wall_s"]
    for figures in out.values():
        figures["ratio_to_gauss_seidel"] = figures["wall_s"] / base
    return out


def main(argv=None) -> int:
    """The command line: measure, print the table, optionally write the JSON file.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: 0, or 2 for a bad scenario (one line on stderr).
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", nargs="?", default="paper-ideal", help="scenario (default paper-ideal)")
    parser.add_argument("--sim-time", type=float, default=5.0, help="simulated seconds per flight (default 5)")
    parser.add_argument("--repeats", type=int, default=5, help="interleaved rounds; the median counts (default 5)")
    parser.add_argument("--out", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    if args.repeats < 1 or not args.sim_time > 0:
        parser.error("--repeats must be >= 1 and --sim-time > 0")
    logging.basicConfig(level=logging.ERROR)
    from build_fmus import ensure_built
    from orchestrator.system import ConfigurationError

    ensure_built()
    try:
        figures = measure(args.scenario, args.sim_time, args.repeats)
    except ConfigurationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.scenario}, {args.sim_time:g} s flights, median of {args.repeats} interleaved rounds")
    print(f"  {'algorithm':38s} {'us per step':>12s} {'/ gauss-seidel':>15s}")
    for name, f in figures.items():
        print(f"  {name:38s} {f['us_per_step']:12.1f} {f['ratio_to_gauss_seidel']:15.2f}")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile("w", dir=args.out.parent, delete=False, suffix=".tmp") as f:
            json.dump({"scenario": args.scenario, "sim_time_s": args.sim_time, "repeats": args.repeats,
                       "variants": figures}, f, indent=2)
        os.replace(f.name, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
