"""The full ``paper`` at two git revisions, side by side in one run: its total and every stage.

``python3 -m benchmarks.paper_time --old REV [--new REV] [--rounds N] [--workers 2] [--quick]``
checks ``--old`` out into a temporary worktree (``benchmarks.revisions.revision_roots``; ``--new`` is
this checkout's working tree unless a revision is given) and runs
``python3 -m orchestrator paper --workers W --out DIR`` with each revision's own checkout
(``PYTHONPATH``: its ``orchestrator`` and its FMU build folders), the rounds interleaved (round
r runs both, the revision that goes first alternating). Before the first round each revision
builds its FMUs (``build_fmus.py --native`` and the pythonfmu ones), so no timing includes a
build.

The figures are the report's own table (``report.md``, "Timings"): the wall time of
every stage and the total inside ``run_paper``, medians over the rounds, and new / old. The two
reports' numbers are compared too (every line but the timings and the date): the benchmark says
which lines differ.
"""
from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from .revisions import REPO_ROOT, revision_roots

__all__ = ["stage_times", "numbers", "run_paper", "main"]

_TIMING = re.compile(r"wall time|^Written by|^\| Section|^\| figures|^\| \*\*total|^On \d+ |s of wall time")


def stage_times(report: str) -> dict[str, float]:
    """The wall times of the report's timing table, stage by stage, and ``total``.

    Parameters
    ----------
    report : str
        The text of a ``report.md``.

    Returns
    -------
    dict of str to float
        ``{stage title: seconds}``, with ``"total"``.
    """
    table = report[report.index("| stage | runs |"):]
    times = {}
    for line in table.splitlines()[2:]:
        if not line.startswith("|"):
            break
        cells = [cell.strip() for cell in line.strip("|").split("|")]
        stage, wall = cells[0], cells[3].strip("*")
        times["total" if "total" in stage else stage] = float(wall)
    return times


def numbers(report: str) -> list[str]:
    """The report's lines without its timings and date (what two runs of one revision share).

    Parameters
    ----------
    report : str
        The text of a ``report.md``.

    Returns
    -------
    list of str
    """
    return [line for line in report.splitlines() if not _TIMING.search(line)]


def run_paper(root: Path, out: Path, workers: int, quick: bool) -> str:
    """Run ``paper`` with the checkout ``root`` into ``out``; return its report.md.

    Parameters
    ----------
    root : pathlib.Path
        The checkout whose ``orchestrator`` runs.
    out : pathlib.Path
        The report folder.
    workers : int
        ``--workers``.
    quick : bool
        ``--quick``.

    Returns
    -------
    str

    Raises
    ------
    RuntimeError
        If the command fails (the end of its stderr is in the message).
    """
    command = [sys.executable, "-m", "orchestrator", "-q", "paper", "--workers", str(workers), "--out", str(out)]
    done = subprocess.run(command + (["--quick"] if quick else []), cwd=root, capture_output=True, text=True,
                          env=dict(os.environ, PYTHONPATH=str(root)))
    if done.returncode != 0:
        raise RuntimeError(f"{root}: paper exited {done.returncode}: {done.stderr.strip()[-800:]}")
    return (out / "report.md").read_text()


def _build(root: Path) -> None:
    for options in ([], ["--native"]):
        subprocess.run([sys.executable, "build_fmus.py", *options], cwd=root, check=True, capture_output=True,
                       env=dict(os.environ, PYTHONPATH=str(root)))


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table (see the module docstring).

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code.
    """
    parser = argparse.ArgumentParser(prog="python3 -m benchmarks.paper_time", description=__doc__.split("\n\n")[0])
    parser.add_argument("--old", required=True, help="the old revision")
    parser.add_argument("--new", help="the new revision (default: this checkout's working tree)")
    parser.add_argument("--rounds", type=int, default=2, help="interleaved rounds (default 2)")
    parser.add_argument("--workers", type=int, default=2, help="paper --workers (default 2)")
    parser.add_argument("--quick", action="store_true", help="paper --quick (checks the mechanics in minutes)")
    args = parser.parse_args(argv)
    times: dict[str, list[dict[str, float]]] = {"old": [], "new": []}
    reports: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="paper-time-") as tmp, \
            revision_roots(args.old, args.new, Path(tmp)) as roots:
        for root in roots.values():
            _build(root)
        for r in range(args.rounds):
            for side in (("old", "new") if r % 2 == 0 else ("new", "old")):
                reports[side] = run_paper(roots[side], Path(tmp) / f"{side}-{r}", args.workers, args.quick)
                times[side].append(stage_times(reports[side]))
                print(f"round {r + 1}, {side}: {times[side][-1]['total']:.1f} s", file=sys.stderr)
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO_ROOT, capture_output=True,
                          text=True).stdout.strip()
    print(f"paper{' --quick' if args.quick else ''} --workers {args.workers}   old: {args.old}   new: "
          f"{args.new or f'working tree at {head}'}   rounds: {args.rounds}   load average: "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("| stage | old [s] | new [s] | new / old |")
    print("|---|---|---|---|")
    for stage in times["new"][0]:
        old = statistics.median(t.get(stage, float("nan")) for t in times["old"])
        new = statistics.median(t[stage] for t in times["new"])
        print(f"| {stage} | {old:.1f} | {new:.1f} | {new / old if old else float('nan'):.2f} |")
    old_lines, new_lines = numbers(reports["old"]), numbers(reports["new"])
    differ = [(a, b) for a, b in zip(old_lines, new_lines) if a != b]
    if len(old_lines) != len(new_lines):
        print(f"the reports have {len(old_lines)} and {len(new_lines)} lines (timings and date left out); "
              "the lines below are compared in order up to the shorter one")
    print(f"report lines that differ (timings and date left out): {len(differ)}")
    for a, b in differ:
        print(f"  old: {a}\n  new: {b}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
