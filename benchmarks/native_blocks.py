"""Each native block's own doStep cost, timed in a C loop, next to its Python block's (issue 19, item 7).

Usage::

    python3 -m benchmarks.native_blocks [--steps N] [--repeats R] [--only BLOCK ...]

For each block, its generated C (``orchestrator.fmubuild.native_codegen.block_sources``) is
compiled with the flags of the native FMUs (``-O2 -ffp-contract=off``) together with a small
C driver, which takes the block through apply_parameters and initialize with its default
parameters and the inputs below, and then runs N communication steps of 1 ms in a loop:
``step(t, h)`` and, for a direct-feedthrough block, ``compute_outputs()`` after it (the
master's getReal at the new time), timed with ``clock_gettime``; the figure is the best of R
loops, in ns per step. No FMI layer is in the loop, so this is the block's own cost (the
layer adds its variable copies and checks).

Next to it, the same hooks of the Python block (``fmus/<block>.py``, the class the pythonfmu
FMU runs, loaded as ``benchmarks.floor`` loads it) in a Python loop, with the same
parameters, inputs and step: the physics floor of one block, without pythonfmu's C
crossing. The ratio Python / C is from the same run.
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from quadmodel.parameters import GRAVITY, MASS

__all__ = ["INPUTS", "DRIVER", "measure_c", "measure_python", "main"]

HOVER = MASS * GRAVITY / 4.0
#: inputs held during the loop (others: their start values): a hovering quadrotor
INPUTS = {
    "Quadrotor": {f"f{i}": HOVER for i in range(1, 5)},
    "Controller": {"z_d": 1.0, "z": 0.99, "psi_d_dot": 0.1, "wx": 0.01},
    "Trajectory": {},
    "Saturation": {f"f{i}_in": HOVER for i in range(1, 5)},
    "ActuatorLag": {f"f{i}_in": HOVER for i in range(1, 5)},
    "Wind": {f"f{i}_in": HOVER for i in range(1, 5)},
    "Sensor": {"z_in": 1.0, "vx_in": 0.1},
}
STEP = 1e-3

#: the C driver: argv = steps, repeats, then vr=value pairs of the inputs
DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "qfmi_block.h"

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int main(int argc, char **argv)
{
    const qfmi_block_class *b = &QFMI_BLOCK;
    long steps = atol(argv[1]), repeats = atol(argv[2]), k, r;
    double *real = calloc((size_t)b->n_variables, sizeof(double)), best = 1e300, h = %(step)r, check = 0.0;
    int32_t *integer = calloc((size_t)b->n_variables, sizeof(int32_t));
    qfmi_error error;
    qfmi_block_data data;
    int i;
    memcpy(real, b->real_start, (size_t)b->n_variables * sizeof(double));
    memcpy(integer, b->integer_start, (size_t)b->n_variables * sizeof(int32_t));
    for (i = 3; i < argc; i++) {
        int vr = atoi(argv[i]);
        real[vr] = atof(strchr(argv[i], '=') + 1);
    }
    data.real = real;
    data.integer = integer;
    data.time = data.start_time = 0.0;
    data.state = calloc(1, b->state_size);
    data.derived = calloc(1, b->derived_size);
    data.error = &error;
    for (r = 0; r < repeats; r++) {
        double t = 0.0, start;
        data.time = 0.0;
        if ((b->apply_parameters && b->apply_parameters(&data)) || (b->initialize && b->initialize(&data)) ||
            (b->direct_feedthrough && b->compute_outputs(&data))) {
            fprintf(stderr, "initialization failed: %%s\n", error.message);
            return 1;
        }
        start = now();
        for (k = 0; k < steps; k++) {
            data.time = t;
            if (b->step(&data, t, h)) {
                fprintf(stderr, "step failed at t = %%g: %%s\n", t, error.message);
                return 1;
            }
            t = t + h;
            data.time = t;
            if (b->direct_feedthrough && b->compute_outputs(&data)) {
                fprintf(stderr, "outputs failed at t = %%g: %%s\n", t, error.message);
                return 1;
            }
        }
        start = now() - start;
        if (start < best)
            best = start;
    }
    for (i = 0; i < b->n_variables; i++)
        check += real[i];
    printf("%%.3f %%.17g\n", 1e9 * best / (double)steps, check);
    return 0;
}
"""


def measure_c(name: str, steps: int, repeats: int, work: Path) -> float:
    """ns per step of the native block in the C loop (best of ``repeats`` loops of ``steps`` steps).

    Parameters
    ----------
    name : str
        The block.
    steps, repeats : int
        Loop length and number of loops.
    work : pathlib.Path
        A scratch folder.

    Returns
    -------
    float
        ns per step.
    """
    from orchestrator.fmubuild.native_codegen import NATIVE_DIR, block_declaration, write_sources

    folder = work / name
    write_sources(name, folder)
    shutil.copy(NATIVE_DIR / "qfmi_block.h", folder / "qfmi_block.h")
    (folder / "driver.c").write_text(DRIVER % {"step": STEP})
    program = folder / "bench"
    subprocess.run(["gcc", "-std=c99", "-O2", "-ffp-contract=off", "-I", str(folder), "-o", str(program),
                    *sorted(str(p) for p in folder.glob("*.c")), "-lm"], check=True)
    variables, _ = block_declaration(name)
    vr = {row[1]: row[0] for row in variables}
    args = [f"{vr[key]}={value!r}" for key, value in INPUTS[name].items()]
    out = subprocess.run([str(program), str(steps), str(repeats), *args], check=True, capture_output=True, text=True)
    return float(out.stdout.split()[0])


def measure_python(name: str, steps: int, repeats: int) -> float:
    """ns per step of the Python block's hooks in a Python loop (best of ``repeats``).

    Parameters
    ----------
    name : str
        The block.
    steps, repeats : int
        Loop length and number of loops.

    Returns
    -------
    float
        ns per step.
    """
    from benchmarks.floor import block_class

    block = block_class(name)(instance_name="bench")
    for key, value in INPUTS[name].items():
        setattr(block, key, value)
    best = float("inf")
    feedthrough = type(block).DIRECT_FEEDTHROUGH
    for _ in range(repeats):
        block.time = block.start_time = 0.0
        block.apply_parameters()
        block.initialize()
        if feedthrough:
            block.compute_outputs()
        t = 0.0
        start = time.perf_counter()
        for _ in range(steps):
            block.time = t
            block.step(t, STEP)
            t = t + STEP
            block.time = t
            if feedthrough:
                block.compute_outputs()
        best = min(best, time.perf_counter() - start)
    return 1e9 * best / steps


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table.

    Parameters
    ----------
    argv : list of str, optional
        The command line (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0.
    """
    from orchestrator.fmubuild.native_codegen import BLOCK_NAMES

    parser = argparse.ArgumentParser(prog="python3 -m benchmarks.native_blocks", description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=100000, help="C loop length (default 100000)")
    parser.add_argument("--python-steps", type=int, default=3000, help="Python loop length (default 3000)")
    parser.add_argument("--repeats", type=int, default=3, help="loops, the best counts (default 3)")
    parser.add_argument("--only", action="append", choices=BLOCK_NAMES, help="this block only (repeatable)")
    args = parser.parse_args(argv)
    names = args.only or list(BLOCK_NAMES)
    print(f"{'block':12s} {'C ns/step':>10s} {'Python ns/step':>15s} {'Python/C':>9s}")
    with tempfile.TemporaryDirectory(prefix="qfmi_bench_") as work:
        for name in names:
            c = measure_c(name, args.steps, args.repeats, Path(work))
            python = measure_python(name, args.python_steps, args.repeats)
            print(f"{name:12s} {c:10.1f} {python:15.1f} {python / c:9.0f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
