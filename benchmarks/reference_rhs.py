"""The monolithic reference with its Python and its generated C right-hand side, side by side.

``python -m benchmarks.reference_rhs [--stop-time 20] [--rounds 2]``

For two points of the paper's ε grid (``paper-ideal-sweep``: ε1 = 0.1, ε2 = 4.5, the
stiffest, and ε1 = 1, ε2 = 0.5) it integrates the ideal loop with ``reference.simulate``
(scipy DOP853, rtol 1e-10, atol 1e-12, sampled every 10 ms) once per right-hand side and
round, interleaved, and prints the wall times (best of the rounds), the ratio Python / C
measured in this run, and whether the two results are identical (they are: the C is
bit-equal, so solve_ivp takes the very same steps). The C is compiled before the timing.
"""
from __future__ import annotations

import argparse
import time

POINTS = ({"eps1": 0.1, "eps2": 4.5}, {"eps1": 1.0, "eps2": 0.5})


def measure(stop_time: float, rounds: int) -> list[dict]:
    """Time both right-hand sides on every point of ``POINTS``.

    Parameters
    ----------
    stop_time : float
        Simulated time of each integration, s.
    rounds : int
        Interleaved rounds (the best wall time of each is kept).

    Returns
    -------
    list of dict
        Per point: ``point``, ``python_s``, ``c_s``, ``ratio``, ``rhs_evaluations``, ``identical``.
    """
    from orchestrator.analysis.reference import IdealLoop, simulate
    from orchestrator.analysis.reference_c import CompiledLoop

    rows = []
    for point in POINTS:
        loop = IdealLoop(controller=point)
        CompiledLoop(loop)                      # compile (or load) outside the timing
        best = {"python": float("inf"), "c": float("inf")}
        results = {}
        for _ in range(rounds):
            for rhs in ("python", "c"):
                started = time.perf_counter()
                results[rhs] = simulate(loop, stop_time, 0.01, rhs=rhs)
                best[rhs] = min(best[rhs], time.perf_counter() - started)
        identical = (results["python"].data.tobytes() == results["c"].data.tobytes()
                     and results["python"].time.tobytes() == results["c"].time.tobytes())
        rows.append({"point": point, "python_s": best["python"], "c_s": best["c"],
                     "ratio": best["python"] / best["c"],
                     "rhs_evaluations": results["c"].metrics["rhs_evaluations"], "identical": identical})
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
    print("| point | RHS evaluations | Python RHS [s] | generated C RHS [s] | Python / C | results identical |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        p = r["point"]
        print(f"| eps1 = {p['eps1']:g}, eps2 = {p['eps2']:g} | {r['rhs_evaluations']} | {r['python_s']:.2f} | "
              f"{r['c_s']:.2f} | {r['ratio']:.2f} | {r['identical']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
