"""Benchmark: size, write time and read-into-pandas time of a run's results, CSV vs columnar formats.

Usage::

    python benchmarks/results_store.py [--run DIR] [--repeat N]

``--run DIR`` uses the results of an existing run folder (results.csv or results.parquet);
without it the script first runs the 300 s ``paper-ideal`` flight (about a minute) into a
temporary folder. Every variant is written from the same float64 table and read back into a
pandas DataFrame; each is checked to give back the very same bits (the ``exact`` column; pandas
3's default CSV parser is exact for %.17g text). Times are the best of ``--repeat`` tries
(default 5). The last lines print the ratios of the project's
Parquet settings (``orchestrator.results.store.PARQUET_OPTIONS``) against the project's CSV writer and
pandas' CSV reader. The results are documented in docs/results-store.md.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.feather as feather
import pyarrow.parquet as pq

from orchestrator.results.store import PARQUET_OPTIONS, read_results, results_table, write_results

ROOT = Path(__file__).resolve().parents[1]


def best_of(repeat: int, function) -> float:
    """The shortest wall time of ``repeat`` calls of ``function``.

    Parameters
    ----------
    repeat : int
        Calls (>= 1).
    function : callable
        Called without arguments.

    Returns
    -------
    float
        Seconds.
    """
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times)


def variants():
    """The columnar formats compared.

    Yields
    ------
    tuple
        ``(name, file suffix, write(table, path), read(path) -> pandas.DataFrame)``.
    """
    def parquet(**options):
        return (lambda table, path: pq.write_table(table, path, **options),
                lambda path: pd.read_parquet(path))

    def feather_(compression):
        return (lambda table, path: feather.write_feather(table, path, compression=compression),
                lambda path: pd.read_feather(path))

    yield ("parquet zstd + byte_stream_split (project)", "parquet", *parquet(**PARQUET_OPTIONS))
    yield ("parquet zstd", "parquet", *parquet(compression="zstd"))
    yield ("parquet snappy (pyarrow default)", "parquet", *parquet(compression="snappy"))
    yield ("parquet snappy + byte_stream_split", "parquet",
           *parquet(compression="snappy", use_dictionary=False, use_byte_stream_split=True))
    yield ("parquet uncompressed", "parquet", *parquet(compression="none", use_dictionary=False))
    yield ("feather v2 lz4 (default)", "feather", *feather_("lz4"))
    yield ("feather v2 zstd", "feather", *feather_("zstd"))
    yield ("feather v2 uncompressed", "feather", *feather_("uncompressed"))


def main(argv=None) -> int:
    """The command line: measure every format, print the table and the ratios.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0.
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", type=Path, help="an existing run folder (default: run paper-ideal, 300 s)")
    parser.add_argument("--repeat", type=int, default=5, help="tries per measurement (best is kept)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run = args.run
        if run is None:
            run = tmp / "paper-ideal"
            print("running paper-ideal (300 s) ...", flush=True)
            subprocess.run([sys.executable, "-m", "orchestrator", "-q", "run", "paper-ideal", "--no-plot",
                            "--out", str(run)], check=True, cwd=ROOT)
        t, columns, data = read_results(run)
        table = np.column_stack([t, data])
        bits = table.view(np.uint64)
        print(f"table: {run}: {table.shape[0]} rows x {table.shape[1]} float64 columns "
              f"({table.nbytes / 1e6:.1f} MB in memory), t = {t[0]:g} .. {t[-1]:g} s")

        def exact(frame: pd.DataFrame) -> bool:
            return list(frame.columns) == ["time", *columns] and np.array_equal(
                np.ascontiguousarray(frame.to_numpy(dtype=np.float64)).view(np.uint64), bits)

        csv = tmp / "results.csv"
        rows = []
        write_csv = best_of(args.repeat, lambda: write_results(tmp, t, columns, data, "csv"))
        size_csv = csv.stat().st_size
        read_csv = best_of(args.repeat, lambda: pd.read_csv(csv))
        rows.append(("csv %.17g (project writer), pandas read_csv", size_csv, write_csv, read_csv,
                     exact(pd.read_csv(csv))))
        loadtxt = best_of(args.repeat, lambda: read_results(csv))
        arrow = results_table(t, columns, data)
        for name, suffix, write, read in variants():
            path = tmp / f"variant.{suffix}"
            seconds_write = best_of(args.repeat, lambda: write(arrow, path))
            seconds_read = best_of(args.repeat, lambda: read(path))
            rows.append((name, path.stat().st_size, seconds_write, seconds_read, exact(read(path))))
            os.unlink(path)
        project = rows[1]
        print(f"\n{'format':<58} {'size MB':>9} {'write s':>8} {'read s':>8}  exact")
        for name, size, w, r, ok in rows:
            print(f"{name:<58} {size / 1e6:9.2f} {w:8.3f} {r:8.3f}  {'yes' if ok else 'NO'}")
        print(f"\nproject Parquet vs CSV: {size_csv / project[1]:.1f}x smaller, "
              f"{write_csv / project[2]:.1f}x faster to write, "
              f"{read_csv / project[3]:.1f}x faster to read into pandas; the project's own CSV reader "
              f"(numpy loadtxt, {loadtxt:.3f} s) is {loadtxt / project[3]:.1f}x slower than pandas' Parquet read")
        print(f"in-memory float64 table: {table.nbytes / 1e6:.2f} MB, i.e. CSV / binary = "
              f"{size_csv / table.nbytes:.2f}")
        # how far lossless compression of these doubles can go: delta-code each column's 64-bit
        # words (smooth signals: the high bytes repeat), then the same Parquet settings
        delta = bits.astype(np.int64)
        delta[1:] -= bits[:-1].astype(np.int64)
        pq.write_table(pa.table({str(j): delta[:, j].view(np.float64) for j in range(delta.shape[1])}),
                       tmp / "delta.parquet", **PARQUET_OPTIONS)
        print(f"lower-bound check (not a readable format): column-wise integer delta of the float64 words, "
              f"then the same Parquet: {(tmp / 'delta.parquet').stat().st_size / 1e6:.2f} MB "
              f"({size_csv / (tmp / 'delta.parquet').stat().st_size:.1f}x smaller than CSV)")
        smallest = min(rows[1:], key=lambda r: r[1])
        fastest = min(rows[1:], key=lambda r: r[2] + r[3])
        print(f"smallest: {smallest[0]} ({smallest[1] / 1e6:.2f} MB); fastest write + read: {fastest[0]} "
              f"({fastest[2] + fastest[3]:.3f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
