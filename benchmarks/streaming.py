"""What streaming the recording to disk costs per master step (issue 21).

Usage::

    python3 -m benchmarks.streaming [--sim-time S] [--repeats N] [--every-step]

from the checkout root. It flies the benchmark's ring of three C Van der Pol oscillators
(``benchmarks/trivial.py``, 1 ms step, every output recorded every 10 ms, or at every step
with ``--every-step``) in this process, with the compiled kernel and with the Python loop,
three ways per loop:

memory        ``run(system)``: no output folder, the whole table in memory, nothing written;
memory+write  the same, then ``results.write(folder)`` (results.csv by numpy.savetxt from the
              table: what a run with a folder cost before the rows were streamed);
streamed      ``run(system, out_dir=folder)``: rows streamed to results.partial.csv and to the
              raw file (``orchestrator.results.rowstream``) every second and whenever the
              recorder's window is full; results.csv is that file renamed.

Interleaved rounds (each round runs every measurement once, the order reversed every other
round); each figure is the median over the rounds of the wall time of the call, in µs per
master step. It prints, per loop, the per-step cost of streamed minus memory and minus
memory+write, and the ratios, and the load average before and after.
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from benchmarks import trivial


def _flight(path: Path, sim_time: float, loop: str, how: str, folder: Path) -> float:
    from orchestrator.master.runner import run
    from orchestrator.system import load_system

    system = load_system(path, stop_time=sim_time)
    shutil.rmtree(folder, ignore_errors=True)
    start = time.perf_counter()
    results = run(system, loop=loop, out_dir=folder if how == "streamed" else None)
    if how == "memory+write":
        results.write(folder)
    wall = time.perf_counter() - start
    if results.status != "completed" or results.metrics["loop"]["kind"] != loop:
        raise SystemExit(f"the {how} flight {results.status} on the {results.metrics['loop']} loop")
    return wall


def main(argv: list[str] | None = None) -> int:
    """Run the measurement and print its table.

    Parameters
    ----------
    argv : list of str, optional
        The command line (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0.
    """
    parser = argparse.ArgumentParser(prog="python3 -m benchmarks.streaming", description=__doc__.split("\n\n")[0])
    parser.add_argument("--sim-time", type=float, default=20.0, help="simulated seconds per flight (default 20)")
    parser.add_argument("--repeats", type=int, default=5, help="interleaved rounds (default 5)")
    parser.add_argument("--every-step", action="store_true", help="record at every step instead of every 10 ms")
    args = parser.parse_args(argv)
    from orchestrator.master.kernel import build as kernel_build

    loops = ["kernel", "python"] if kernel_build.compiler() is not None else ["python"]
    hows = ["memory", "memory+write", "streamed"]
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="streaming-bench-") as work:
        work = Path(work)
        fmu = trivial.build(work)
        path = trivial.scenario(work, fmu, coupled=True, stop_time=args.sim_time)
        if args.every_step:
            path.write_text(path.read_text().replace(f"output_interval = {trivial.OUTPUT_INTERVAL!r}",
                                                     f"output_interval = {trivial.STEP!r}"))
        keys = [(loop, how) for loop in loops for how in hows]
        for loop in loops:                        # warm-up: imports, extraction, the kernel
            _flight(path, 0.05, loop, "streamed", work / "out")
        samples = {key: [] for key in keys}
        for r in range(args.repeats):
            for key in (keys if r % 2 == 0 else keys[::-1]):
                samples[key].append(_flight(path, args.sim_time, *key, work / "out"))
    load_after = os.getloadavg()
    steps = round(args.sim_time / trivial.STEP)
    rows = steps // (1 if args.every_step else round(trivial.OUTPUT_INTERVAL / trivial.STEP)) + 1
    print(f"three coupled Van der Pol C FMUs, {steps} steps of 1 ms, {rows} rows of 7 values recorded, "
          f"{args.repeats} interleaved rounds; load average {load_before[0]:.2f} before, {load_after[0]:.2f} after")
    print(f"{'loop':8} {'memory':>12} {'memory+write':>14} {'streamed':>12}   streamed - memory   "
          f"streamed - memory+write")
    for loop in loops:
        us = {how: 1e6 * statistics.median(samples[(loop, how)]) / steps for how in hows}
        print(f"{loop:8} {us['memory']:9.3f} µs {us['memory+write']:11.3f} µs {us['streamed']:9.3f} µs   "
              f"{us['streamed'] - us['memory']:+8.3f} µs ({us['streamed'] / us['memory']:.2f}x)   "
              f"{us['streamed'] - us['memory+write']:+8.3f} µs ({us['streamed'] / us['memory+write']:.2f}x)")
    print("µs per master step: the median wall time of the run() call (and the write) over the rounds / steps")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
