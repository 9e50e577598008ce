"""The monolithic reference in Python and in C, side by side.

``python -m benchmarks.reference_rhs [--stop-time 20] [--rounds 2]``

For two points of the paper's ε grid (``paper-ideal-sweep``: ε1 = 0.1, ε2 = 4.5, the
stiffest, and ε1 = 1, ε2 = 0.5) it integrates the ideal loop with ``reference.simulate``
(DOP853, rtol 1e-10, atol 1e-12, sampled every 10 ms) three ways, once per round, interleaved:

- ``python``: the loop's Python right-hand side, stepped by scipy's DOP853 class (``--rhs python``);
- ``c-rhs``: the generated C right-hand side, bit-equal to the Python one, stepped by scipy's
  class from Python (``reference.integrate_segment`` over ``CompiledLoop.rhs``);
- ``c``: the generated C right-hand side stepped in C (``dop853.c``; ``--rhs c``, what the
  sweeps and ``paper --native`` run).

It prints the wall times (best of the rounds), the ratios measured in this run, the
right-hand-side evaluations of each, and the largest difference of ``c`` to ``python``
relative to 1 + |value| (the C stepping sums in index order, numpy in its own: rounding).
The C is compiled before the timing.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

POINTS = ({"eps1": 0.1, "eps2": 4.5}, {"eps1": 1.0, "eps2": 0.5})
WAYS = ("python", "c-rhs", "c")


def _c_rhs_scipy_steps(loop, stop_time: float):
    """The samples of ``simulate(loop, stop_time, 0.01, rhs="c")`` as it ran before dop853.c: the
    same 1 s segments, each stepped by scipy's DOP853 class over the C right-hand side; returns
    ``(data, rhs evaluations)``."""
    from orchestrator.analysis.reference import integrate_segment
    from orchestrator.analysis.reference_c import CompiledLoop

    compiled = CompiledLoop(loop)
    times = np.arange(int(round(stop_time / 0.01)) + 1) * 0.01
    y, rows, nfev = np.array(loop.initial_state, float), [], 0
    for k in range(int(np.ceil(stop_time - 1e-12))):
        t0, t1 = float(k), min(stop_time, k + 1.0)
        inside = times[(times >= t0 - 1e-12) & (times <= t1 + 1e-12)] if k == 0 else \
            times[(times > t0 + 1e-12) & (times <= t1 + 1e-12)]
        y, states, evaluations, _ = integrate_segment(compiled.rhs, t0, t1, y, inside, 1e-10, 1e-12)
        rows.append(compiled.outputs_many(inside, states))
        nfev += evaluations
    return np.concatenate(rows), nfev


def measure(stop_time: float, rounds: int) -> list[dict]:
    """Time the three ways on every point of ``POINTS``.

    Parameters
    ----------
    stop_time : float
        Simulated time of each integration, s.
    rounds : int
        Interleaved rounds (the best wall time of each is kept).

    Returns
    -------
    list of dict
        Per point: ``point``, ``seconds`` and ``evaluations`` (per way), ``difference``.
    """
    from orchestrator.analysis.reference import IdealLoop, simulate
    from orchestrator.analysis.reference_c import CompiledLoop

    rows = []
    for point in POINTS:
        loop = IdealLoop(controller=point)
        CompiledLoop(loop)                      # compile (or load) outside the timing
        best = {way: float("inf") for way in WAYS}
        results = {}
        for _ in range(rounds):
            for way in WAYS:
                started = time.perf_counter()
                if way == "c-rhs":
                    results[way] = _c_rhs_scipy_steps(loop, stop_time)
                else:
                    run = simulate(loop, stop_time, 0.01, rhs=way)
                    results[way] = (run.data, run.metrics["rhs_evaluations"])
                best[way] = min(best[way], time.perf_counter() - started)
        python, c = results["python"][0], results["c"][0]
        rows.append({"point": point, "seconds": best,
                     "evaluations": {way: results[way][1] for way in WAYS},
                     "difference": float(np.max(np.abs(c - python) / (1 + np.abs(python)))) if c.shape == python.shape
                     else float("inf")})
    return rows


def main(argv=None) -> int:
    """Run the benchmark and print its table.

    Parameters
    ----------
    argv : list of str, optional
        The command line (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0.
    """
    import os

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--stop-time", type=float, default=20.0, help="simulated seconds per integration (20)")
    parser.add_argument("--rounds", type=int, default=2, help="interleaved rounds, best kept (2)")
    args = parser.parse_args(argv)
    rows = measure(args.stop_time, args.rounds)
    print(f"monolithic reference, {args.stop_time:g} s, DOP853 rtol 1e-10, best of {args.rounds} "
          f"(load average {os.getloadavg()[0]:.1f})")
    print("| point | RHS evaluations (python / c) | Python [s] | C RHS, scipy steps [s] | C [s] | "
          "Python / C | C RHS scipy steps / C | max relative difference C - Python |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        p, s, e = r["point"], r["seconds"], r["evaluations"]
        print(f"| eps1 = {p['eps1']:g}, eps2 = {p['eps2']:g} | {e['python']} / {e['c']} | {s['python']:.2f} | "
              f"{s['c-rhs']:.2f} | {s['c']:.3f} | {s['python'] / s['c']:.1f} | {s['c-rhs'] / s['c']:.1f} | "
              f"{r['difference']:.1e} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
