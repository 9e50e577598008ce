"""The master's per-step cost at two git revisions, side by side in one run ("no step gets slower").

``python3 -m benchmarks.revisions [--old REV] [--new REV] [--rounds N] [--sim-time S] [--only CASE]`` checks
``--old`` out into a temporary worktree (``git worktree add --detach``; default: the commit before
the package layout of issue 18, the parent of the oldest commit whose subject starts with
``layout:``) and flies the same flights with both revisions:

- ``paper-ideal``: the paper's loop, pythonfmu FMUs (``build/fmus`` of this checkout, built first,
  so both revisions step the same FMU files), ``--sim-time`` simulated seconds;
- ``vanderpol``: three Van der Pol oscillators in a ring, a C FMU (``benchmarks/fmus/vanderpol.c``,
  ``benchmarks.trivial.build``), recording every output at 10 ms, 2 x ``--sim-time`` seconds;

each with Gauss-Seidel and the predictor-corrector (the scenario's fixed step), with the Python loop
(``loop="python"``) and with the compiled stepping kernel (``loop="kernel"``) where the revision
has it (a revision without the ``loop`` argument has only the Python loop). ``--new`` is this
checkout's working tree unless a revision is given (then it gets a worktree too).

Each flight runs in its own child process started in the revision's checkout (so that
``import orchestrator`` is that revision's; the child checks it), pinned to core 0 where
``taskset`` exists; the rounds are interleaved (round r flies every case with both revisions,
the revision that goes first alternating), and the figure is the median over the rounds of
``metrics["stepping_wall_time_s"] / metrics["master_steps"]``: the loop alone, not loading or
instantiation. The table gives the per-step cost of each revision and the ratio new / old;
for the kernel, where the old revision has none, the ratio is against the old Python loop.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Iterator

from . import trivial

REPO_ROOT = Path(__file__).resolve().parents[1]
ALGORITHMS = ("gauss-seidel", "predictor-corrector")
LOOPS = ("python", "kernel")

__all__ = ["layout_parent", "checkout", "revision_roots", "fly", "cases", "measure", "main"]

# The child: one flight with the checkout it runs in, its per-step cost as one JSON line.
_CHILD = r"""
import inspect, json, sys
from pathlib import Path
import orchestrator
from orchestrator import load_system, run
spec = json.loads(sys.argv[1])
home = Path(orchestrator.__file__).resolve().parents[1]
if home != Path(spec["checkout"]).resolve():
    raise SystemExit(f"imported orchestrator from {home}, not from {spec['checkout']}")
options = {"loop": spec["loop"]} if "loop" in inspect.signature(run).parameters else {}
if spec["loop"] != "python" and not options:
    raise SystemExit("this revision has no loop argument (no stepping kernel)")
system = load_system(spec["scenario"], stop_time=spec["stop_time"], algorithm=spec["algorithm"],
                     fmu_dirs=spec["fmu_dirs"])
metrics = run(system, **options).metrics
if metrics["status"] != "completed":
    raise SystemExit(f"the flight ended {metrics['status']}: {metrics.get('error')}")
used = metrics.get("loop", {})
used = used.get("used", used.get("kind", "python")) if isinstance(used, dict) else "python"
if used != spec["loop"]:
    raise SystemExit(f"asked for the {spec['loop']} loop, {used} ran")
print(json.dumps({"per_step_s": metrics["stepping_wall_time_s"] / metrics["master_steps"],
                  "steps": metrics["master_steps"]}))
"""


def layout_parent(repo: Path = REPO_ROOT) -> str:
    """The commit before the package layout of issue 18.

    Parameters
    ----------
    repo : pathlib.Path, optional
        The repository (default: this checkout).

    Returns
    -------
    str
        The parent of the oldest commit whose subject starts with ``layout:``.

    Raises
    ------
    RuntimeError
        If no such commit is in the history.
    """
    log = subprocess.run(["git", "log", "--format=%H %s"], cwd=repo, capture_output=True, text=True,
                         check=True).stdout.splitlines()
    layout = [line.split(" ", 1)[0] for line in log if line.split(" ", 1)[-1].startswith("layout:")]
    if not layout:
        raise RuntimeError("no commit whose subject starts with 'layout:' in the history; give --old")
    return subprocess.run(["git", "rev-parse", layout[-1] + "^"], cwd=repo, capture_output=True, text=True,
                          check=True).stdout.strip()


def checkout(revision: str, folder: Path, repo: Path = REPO_ROOT) -> Path:
    """A detached worktree of ``revision`` in ``folder`` (``git worktree add --detach``).

    Parameters
    ----------
    revision : str
        Any git revision.
    folder : pathlib.Path
        Where (must not exist); remove it with ``git worktree remove --force``.
    repo : pathlib.Path, optional
        The repository (default: this checkout).

    Returns
    -------
    pathlib.Path
        ``folder``.
    """
    subprocess.run(["git", "worktree", "add", "--detach", "--quiet", str(folder), revision], cwd=repo, check=True)
    return folder


@contextlib.contextmanager
def revision_roots(old: str, new: str | None, folder: Path, repo: Path = REPO_ROOT) -> Iterator[dict[str, Path]]:
    """The checkouts of two revisions for a side-by-side run, removed on leaving.

    Parameters
    ----------
    old : str
        The old revision (a worktree under ``folder``).
    new : str or None
        The new revision (a worktree too), or None for this checkout's working tree.
    folder : pathlib.Path
        An empty folder for the worktrees.
    repo : pathlib.Path, optional
        The repository (default: this checkout).

    Yields
    ------
    dict of str to pathlib.Path
        ``{"old": ..., "new": ...}``.
    """
    made = []
    try:
        roots = {"old": checkout(old, folder / "old", repo)}
        made.append(roots["old"])
        roots["new"] = repo
        if new:
            roots["new"] = checkout(new, folder / "new", repo)
            made.append(roots["new"])
        yield roots
    finally:
        for worktree in made:
            subprocess.run(["git", "worktree", "remove", "--force", str(worktree)], cwd=repo, check=False)


def fly(root: Path, scenario: str, algorithm: str, loop: str, stop_time: float, fmu_dirs: list[str]) -> float:
    """The per-step cost of one flight with the checkout ``root``, in a child process.

    Parameters
    ----------
    root : pathlib.Path
        The checkout whose ``orchestrator`` flies it.
    scenario : str
        A scenario name or file.
    algorithm, loop : str
        The master algorithm and ``"python"`` or ``"kernel"``.
    stop_time : float
        Simulated time, s.
    fmu_dirs : list of str
        Where the FMUs are.

    Returns
    -------
    float
        Stepping wall time per master step, s.

    Raises
    ------
    RuntimeError
        If the child gives no result (its stderr's end is in the message).
    """
    spec = {"checkout": str(root), "scenario": scenario, "algorithm": algorithm, "loop": loop,
            "stop_time": stop_time, "fmu_dirs": fmu_dirs}
    env = dict(os.environ, PYTHONPATH=str(root))
    done = subprocess.run(trivial.pinned([sys.executable, "-c", _CHILD, json.dumps(spec)]), cwd=root, env=env,
                          capture_output=True, text=True)
    if done.returncode != 0 or not done.stdout.strip():
        raise RuntimeError(f"{root.name}: {scenario} {algorithm} {loop}: " + done.stderr.strip()[-800:])
    return json.loads(done.stdout.strip().splitlines()[-1])["per_step_s"]


def _has_kernel(root: Path) -> bool:
    return (root / "orchestrator" / "master" / "kernel" / "kernel.c").is_file() or \
        (root / "orchestrator" / "kernel" / "kernel.c").is_file()


def cases(folder: Path, sim_time: float) -> list[dict]:
    """The flights: paper-ideal and the C Van der Pol ring, each algorithm, each loop.

    Parameters
    ----------
    folder : pathlib.Path
        Where the Van der Pol FMU and scenario go.
    sim_time : float
        Simulated time of paper-ideal, s (the ring flies twice as long: its steps are cheaper).

    Returns
    -------
    list of dict
        ``{"flight", "scenario", "algorithm", "loop", "stop_time", "fmu_dirs"}`` each.
    """
    import build_fmus

    build_fmus.ensure_built()
    fmu = trivial.build(folder / "fmu")
    ring = trivial.scenario(folder, fmu, coupled=True, stop_time=2 * sim_time)
    flights = [("paper-ideal", "paper-ideal", sim_time, [str(REPO_ROOT / "build" / "fmus")]),
               ("vanderpol", str(ring), 2 * sim_time, [])]
    return [{"flight": name, "scenario": scenario, "algorithm": algorithm, "loop": loop, "stop_time": stop,
             "fmu_dirs": dirs} for name, scenario, stop, dirs in flights for algorithm in ALGORITHMS for loop in LOOPS]


def measure(old: Path, new: Path, flights: list[dict], rounds: int) -> list[dict]:
    """Interleaved rounds of every flight with both checkouts; the median per-step cost of each.

    Parameters
    ----------
    old, new : pathlib.Path
        The two checkouts.
    flights : list of dict
        ``cases``.
    rounds : int
        Rounds (each flies every case once with each checkout; who goes first alternates).

    Returns
    -------
    list of dict
        Per flight: its keys and ``"old_s"`` (None where the old checkout has no such loop),
        ``"new_s"``, ``"ratio"`` (new / old, or new / old's Python loop) and ``"against"``.
    """
    kernels = {"old": _has_kernel(old), "new": _has_kernel(new)}
    roots = {"old": old, "new": new}
    times: dict[tuple, list[float]] = {}
    for r in range(rounds):
        for case in flights:
            order = ("old", "new") if (r + flights.index(case)) % 2 == 0 else ("new", "old")
            for side in order:
                if case["loop"] == "kernel" and not kernels[side]:
                    continue
                key = (side, case["flight"], case["algorithm"], case["loop"])
                times.setdefault(key, []).append(fly(roots[side], case["scenario"], case["algorithm"], case["loop"],
                                                     case["stop_time"], case["fmu_dirs"]))
                print(f"  round {r + 1}: {side} {case['flight']} {case['algorithm']} {case['loop']}: "
                      f"{times[key][-1] * 1e6:.1f} us/step", file=sys.stderr, flush=True)
    rows = []
    for case in flights:
        flight, algorithm, loop = case["flight"], case["algorithm"], case["loop"]
        new_times = times.get(("new", flight, algorithm, loop))
        if not new_times:
            continue
        old_times = times.get(("old", flight, algorithm, loop))
        against = loop if old_times else "python"
        base = old_times or times[("old", flight, algorithm, "python")]
        new_s, old_s = statistics.median(new_times), statistics.median(base)
        rows.append({"flight": flight, "algorithm": algorithm, "loop": loop,
                     "old_s": statistics.median(old_times) if old_times else None, "new_s": new_s,
                     "ratio": new_s / old_s, "against": against})
    return rows


def _selected(case: dict, only: list[str] | None) -> bool:
    """Whether ``case`` is one of ``--only``'s (all when none is given); the Python loop of a
    selected kernel case is kept, the kernel's ratio needs it where the old revision has no kernel."""
    if not only:
        return True
    fields = (case["flight"], case["algorithm"], case["loop"])
    for pattern in only:
        parts = pattern.split(":")
        if tuple(fields[:len(parts)]) == tuple(parts):
            return True
        if len(parts) == 3 and parts[2] == "kernel" and case["loop"] == "python" and fields[:2] == tuple(parts[:2]):
            return True
    return False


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
    parser = argparse.ArgumentParser(prog="python3 -m benchmarks.revisions", description=__doc__.split("\n\n")[0])
    parser.add_argument("--old", help="the old revision (default: the commit before the layout of issue 18)")
    parser.add_argument("--new", help="the new revision (default: this checkout's working tree)")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds (default 3)")
    parser.add_argument("--sim-time", type=float, default=1.0,
                        help="simulated seconds of paper-ideal (the C ring: twice that; default 1)")
    parser.add_argument("--only", action="append", metavar="FLIGHT[:ALGORITHM[:LOOP]]",
                        help="fly only these cases, e.g. vanderpol:gauss-seidel:python (repeatable)")
    parser.add_argument("--json", type=Path, help="also write the rows into this JSON file")
    args = parser.parse_args(argv)
    old_rev = args.old or layout_parent()
    with tempfile.TemporaryDirectory(prefix="revisions-") as tmp, \
            revision_roots(old_rev, args.new, Path(tmp)) as roots:
        flights = [case for case in cases(Path(tmp), args.sim_time) if _selected(case, args.only)]
        rows = measure(roots["old"], roots["new"], flights, args.rounds)
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO_ROOT, capture_output=True,
                          text=True).stdout.strip()
    print(f"old: {old_rev[:12]}   new: {args.new or f'working tree at {head}'}   rounds: {args.rounds}   "
          f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"{'flight':<12} {'algorithm':<20} {'loop':<7} {'old us/step':>12} {'new us/step':>12} {'new/old':>8}")
    for row in rows:
        old_text = f"{row['old_s'] * 1e6:12.1f}" if row["old_s"] is not None else f"{'-':>12}"
        note = "" if row["against"] == row["loop"] else "  (vs old python loop)"
        print(f"{row['flight']:<12} {row['algorithm']:<20} {row['loop']:<7} {old_text} {row['new_s'] * 1e6:12.1f} "
              f"{row['ratio']:8.3g}{note}")
    if args.json:
        args.json.write_text(json.dumps({"old": old_rev, "new": args.new or head, "rounds": args.rounds,
                                         "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
