"""Where the runs of a sweep execute: a local process pool, or a Dask cluster.

``process`` (``sweep.run_sweep``'s own loop): worker processes of this machine, reading the
FMUs and writing the point folders where the sweep says.

``dask`` (``run_on_dask``): the tasks go to a ``dask.distributed`` cluster, the one whose
scheduler ``scheduler`` names (``tcp://host:8786``) or a ``LocalCluster`` of ``workers``
single-threaded worker processes. Nothing assumes a shared file system:

- the client packs every file a run needs (the scenario, its ``base`` chain, the FMUs it
  resolved; ``bundle``) and scatters it to the workers once (``Client.scatter(broadcast=True)``);
- each worker unpacks it once into a worker-local temporary folder that mirrors the client's
  paths (``<tmp>/<client path>``), so the scenario resolves its ``base`` and FMUs there exactly
  as on the client, and every task builds its own FMU instances from those copies;
- each task runs the point (``run_point``) into a worker-local folder and returns its
  summary row and the bytes of every file it wrote (results.parquet, metrics.json); the
  client writes them into the point's folder.

The rows are the ones the process pool gives (the same function makes them), so the
summaries agree bit for bit except for the wall times. A task that raises or whose worker
dies (after Dask's own retries on other workers) becomes an ``error`` row of its point (``crashed``
when its worker died under it). When the cluster has had no worker at all for ``LOST_GRACE_S``
(every worker lost: the machines of an external cluster went down), the points left are
``not run``, "all workers lost", and the summary is not complete. The dashboard address is
announced once the cluster is up.
"""
from __future__ import annotations

import atexit
import hashlib
import logging
import os
import shutil
import sys
import tempfile
import time
import tomllib
from pathlib import Path
from typing import Callable, Iterator

from ..master.failure import breakdown
from ..core.status import PointStatus, RunStatus
from ..results.store import use_format
from ..system import ConfigurationError, default_fmu_dirs, load_system, resolve_scenario

EXECUTORS = ("process", "dask")
#: How long a Dask cluster may have no worker at all while points are left before they are given
#: up as ``not run``, "all workers lost", s (Dask would keep them waiting for a worker for ever).
LOST_GRACE_S = 10.0
#: The error of a point left when the cluster lost every worker.
LOST = "all workers lost (the Dask cluster has no worker left)"
#: How often the client looks at the cluster while no point finishes, s.
POLL_S = 1.0


def check_executor(executor: str) -> str:
    """Check that ``executor`` is one of ``EXECUTORS``.

    Parameters
    ----------
    executor : str
        ``"process"`` or ``"dask"``.

    Returns
    -------
    str
        ``executor``, unchanged.

    Raises
    ------
    ConfigurationError
        For any other value, naming the accepted ones.
    """
    if executor not in EXECUTORS:
        raise ConfigurationError(f"executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    return executor


# --------------------------------------------------------------------------- client side

def scenario_files(scenario: str | os.PathLike) -> list[Path]:
    """The scenario file and the files of its ``base`` chain.

    Parameters
    ----------
    scenario : str or os.PathLike
        A scenario name or path (as ``resolve_scenario`` takes it).

    Returns
    -------
    list of pathlib.Path
        The scenario first, then each ``base`` it names in turn (TOML scenarios; an .ssp/.ssd is
        one file). A chain that comes back to a file already listed stops there.
    """
    path = resolve_scenario(scenario)
    files = [path]
    while path.suffix.lower() == ".toml":
        with open(path, "rb") as f:
            base = tomllib.load(f).get("base")
        if not isinstance(base, str):
            break
        path = resolve_scenario(base, relative_to=path.parent)
        if path in files:
            break
        files.append(path)
    return files


def bundle(system) -> dict[str, bytes]:
    """Every file the runs of ``system`` read, to ship to the Dask workers.

    Parameters
    ----------
    system : orchestrator.system.System
        The sweep's base system.

    Returns
    -------
    dict of str to bytes
        ``{absolute client path: content}`` of its scenario files (``scenario_files``) and the
        FMU of each instance.
    """
    files = scenario_files(system.file) + sorted({Path(inst.fmu).resolve() for inst in system.instances.values()})
    return {str(Path(f).resolve()): Path(f).read_bytes() for f in files}


def _digest(files: dict[str, bytes]) -> str:
    h = hashlib.sha256()
    for name in sorted(files):
        h.update(name.encode() + b"\0" + hashlib.sha256(files[name]).digest())
    return h.hexdigest()


def _write_atomically(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _error_row(task: dict, exc: BaseException, workers_left: int | None = None, status: str | None = None) -> dict:
    """The row of a point whose task did not answer: ``crashed`` when its worker died under it
    (KilledWorker), ``not run`` when the cluster has no worker left (the sweep is then not
    complete), else ``error``; ``status`` given: that status, the exception's message as error."""
    row = {"index": task["index"], "folder": task["folder"], "parameters": task["point"]}
    if task.get("case") is not None:
        row["case"] = task["case"]
    name = type(exc).__name__
    if status is not None:
        row.update(status=status, error=str(exc), metrics={})
    elif name == "KilledWorker":
        row.update(status=PointStatus.CRASHED, error=f"the worker died running it, also when run again ({name}: {exc})",
                   metrics={})
    elif workers_left == 0:
        row.update(status=PointStatus.NOT_RUN, error=LOST, metrics={})
    else:
        row.update(status=PointStatus.ERROR, error=f"{name} on the Dask cluster: {exc}", metrics={})
    return row


def _workers_left(client, cancelled: bool) -> int:
    """The cluster's workers now (0 if the scheduler is gone); for a cancelled task (the scheduler
    cancels the tasks of a cluster that lost its last worker) up to ``POLL_S`` x 5 later, until none."""
    for attempt in range(6 if cancelled else 1):
        try:
            left = _worker_count(client)
        except Exception:         # noqa: BLE001 - the scheduler itself is gone
            return 0
        if left == 0 or attempt == 5 or not cancelled:
            return left
        time.sleep(POLL_S)
    return left


def _finished(client, futures, seen: bool) -> Iterator[tuple[object, bool]]:
    """``(future, False)`` for each of ``futures`` as it finishes; once the cluster has had no worker
    at all for ``LOST_GRACE_S`` (after it had one: ``seen``), ``(future, True)`` for each one left,
    cancelled. Dask itself keeps such tasks waiting for a worker for ever."""
    from distributed import wait

    pending = set(futures)
    alone_since = None
    while pending:
        done = {f for f in pending if f.done()}
        if not done:
            try:
                wait(pending, timeout=POLL_S, return_when="FIRST_COMPLETED")
            except Exception:     # noqa: BLE001 - the timeout, or futures the scheduler cancelled (done)
                pass
            done = {f for f in pending if f.done()}
        pending -= done
        if done:
            alone_since = None
            for future in sorted(done, key=lambda f: f.key):
                yield future, False
            continue
        try:
            left = _worker_count(client)
        except Exception:         # noqa: BLE001 - the scheduler itself is gone
            left = 0
        seen = seen or left > 0
        now = time.monotonic()
        if left or not seen:
            alone_since = None
        elif alone_since is None:
            alone_since = now
        elif now - alone_since >= LOST_GRACE_S:
            for future in sorted(pending, key=lambda f: f.key):
                future.cancel()
                yield future, True
            return


def _announce(text: str) -> None:
    from tqdm import tqdm

    tqdm.write(text, file=sys.stderr)


def _worker_count(client) -> int:
    try:
        info = client.scheduler_info(n_workers=-1)      # distributed >= 2025 lists only a few by default
    except TypeError:
        info = client.scheduler_info()
    return len(info["workers"])


_ANNOUNCED: set[str] = set()     # schedulers announced already (a LocalCluster is announced every time)


#: what to install for the Dask executor
DASK_EXTRA = 'pip install -e ".[dask]" (or: pip install "dask[distributed]" bokeh)'


def require_dask() -> None:
    """Check that the Dask executor can be used: the packages of the ``dask`` extra are installed.

    Raises
    ------
    ConfigurationError
        One line naming what is missing and the command that installs it.
    """
    import importlib.util

    missing = [name for name in ("dask", "distributed") if importlib.util.find_spec(name) is None]
    if missing:
        raise ConfigurationError(f"--executor dask needs {' and '.join(missing)}, which the base install "
                                 f"leaves out: {DASK_EXTRA}")


#: The resource every LocalCluster worker has one of, and every point needs (one point per worker).
POINT_SLOT = "point"

#: Where a LocalCluster's dashboard listens: this machine only, unless ``expose_dashboard`` says otherwise.
_DASHBOARD = ["127.0.0.1:0"]


def dashboard_address() -> str:
    """The ``dashboard_address`` of the LocalClusters started here (default ``127.0.0.1:0``).

    Returns
    -------
    str
        ``host:port`` (port 0: any free port).
    """
    return _DASHBOARD[0]


def expose_dashboard(address: str) -> None:
    """Make the LocalClusters' dashboard listen on ``address`` (``--dashboard``; ``0.0.0.0:8787`` exposes it).

    Parameters
    ----------
    address : str
        ``host:port`` or ``:port`` (every interface).
    """
    _DASHBOARD[0] = address


def run_on_dask(tasks: list[dict], system, *, workers: int, scheduler: str | None = None,
                announce: Callable[[str], None] | None = _announce) -> Iterator[dict]:
    """Run the sweep's ``tasks`` on a Dask cluster; yield each point's row as it finishes.

    The point folders are written here, by the client, from the files the tasks return. A task
    that raises, or whose worker dies, yields an ``error`` row for its point.

    Parameters
    ----------
    tasks : list of dict
        The task dicts of ``sweep.run_sweep`` (paths as seen by this client).
    system : orchestrator.system.System
        The sweep's base system (which files to ship: ``bundle``).
    workers : int
        Worker processes of the LocalCluster (ignored with ``scheduler``).
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``); default: start a LocalCluster.
    announce : callable, optional
        Called with one line naming the cluster, its worker count and its dashboard (once per
        scheduler address; every time for a LocalCluster); None for silence. Default: a line on
        stderr.

    Yields
    ------
    dict
        The summary row of one point, in the order the points finish.

    Raises
    ------
    ConfigurationError
        If ``scheduler`` cannot be reached.
    """
    require_dask()
    from distributed import Client, LocalCluster

    import logging

    # Dask logs every connection at INFO; keep it to real problems unless asked for debug output
    if logging.getLogger().getEffectiveLevel() > logging.DEBUG:
        for name in ("distributed", "bokeh", "tornado"):
            logging.getLogger(name).setLevel(logging.ERROR)
    files = bundle(system)
    digest = _digest(files)
    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout="30s")
        except (OSError, TimeoutError) as exc:
            raise ConfigurationError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler ({exc})") from None
        except (ValueError, TypeError) as exc:      # a malformed address ("tcp://:::bad")
            raise ConfigurationError(f"--scheduler {scheduler}: not a Dask scheduler address ({exc}); "
                                     f"give e.g. tcp://host:8786 or tls://host:8786") from None
    else:
        import dask

        # one point per worker at a time (resources), and one retry of a point whose worker died,
        # as the process pool does: only the point that crashed is suspected, never a queued one;
        # non-daemonic workers, so that each point runs in a child of its worker (_isolated_point)
        with dask.config.set({"distributed.scheduler.allowed-failures": 1, "distributed.worker.daemon": False}):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=dashboard_address(), silence_logs=logging.ERROR,
                                   resources={POINT_SLOT: 1})
        client = Client(cluster)
    try:
        n = _worker_count(client) if scheduler else workers
        if announce and scheduler not in _ANNOUNCED:
            if scheduler:
                _ANNOUNCED.add(scheduler)
            announce(f"dask: {'scheduler ' + scheduler if scheduler else 'LocalCluster'} with {n} workers; "
                     f"dashboard {client.dashboard_link}")
        shipped = client.scatter(files, broadcast=True, hash=False)
        by_future = {}
        default_dirs = [str(d) for d in default_fmu_dirs()]
        for task in tasks:
            if task.get("fmu_dirs") is None:    # the client's defaults, not the worker's
                task = dict(task, fmu_dirs=default_dirs)
            future = client.submit(_run_remote, task, digest, shipped, key=f"point-{task['index']:05d}-{digest[:12]}",
                                   pure=False, **({"resources": {POINT_SLOT: 1}} if cluster is not None else {}))
            by_future[future] = task
        try:
            for future, lost in _finished(client, by_future, seen=n > 0):
                task = by_future[future]
                if lost:                      # the cluster has had no worker for LOST_GRACE_S
                    yield _error_row(task, RuntimeError(LOST), status=PointStatus.NOT_RUN)
                    continue
                try:
                    row, written = future.result()
                except Exception as exc:      # the task raised, or its worker died (KilledWorker)
                    yield _error_row(task, exc, _workers_left(client, cancelled="Cancelled" in type(exc).__name__))
                    continue
                out = Path(task["out_dir"])
                for name, data in written.items():
                    _write_atomically(out / name, data)
                yield row
        except BaseException:
            for future in by_future:
                future.cancel()
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# --------------------------------------------------------------------------- worker side

def run_point(task: dict) -> dict:
    """Run one point of a sweep (in a worker process, or in this one) and return its summary row.

    Loads the scenario with the point's overrides, runs it (or its monolithic reference) into
    the point's folder, writing the task's results format; a point that fails or raises does not
    raise here, its row says so.

    Parameters
    ----------
    task : dict
        A task of ``sweep.run_sweep``: ``index``, ``folder``, ``point``, ``case``, ``scenario``,
        ``overrides``, ``experiment``, ``fmu_dirs``, ``out_dir``, ``log_level``, ``reference``,
        ``reference_rhs`` (optional), ``results_format``.

    Returns
    -------
    dict
        ``index``, ``folder``, ``parameters`` (the point), ``case`` (with cases) and ``status``
        ("completed", "failed" with its ``breakdown``, or "error"), ``error``, ``metrics``.
    """
    logging.basicConfig(level=task["log_level"], format="%(levelname)s: %(message)s")
    logging.getLogger("orchestrator.system").setLevel(logging.ERROR)    # shown once by the parent
    from ..analysis.metrics import register_domain_metrics
    from ..master.runner import SimulationError, run

    register_domain_metrics()
    row = {"index": task["index"], "folder": task["folder"], "parameters": task["point"]}
    if task.get("case") is not None:
        row["case"] = task["case"]
    try:
        system = load_system(task["scenario"], parameters=task["overrides"],
                             fmu_dirs=task["fmu_dirs"], **task["experiment"])
        with use_format(task.get("results_format", "parquet")):     # what Results.write writes
            if task.get("reference"):
                from ..analysis.reference import run_reference

                results = run_reference(system, task["out_dir"], rhs=task.get("reference_rhs", "python"))
                if results.metrics["status"] != RunStatus.COMPLETED:
                    raise RuntimeError(f"reference stopped at t = {results.metrics['failure_time']} s: "
                                       f"{results.metrics['error']}")
            else:
                results = run(system, out_dir=task["out_dir"])
        row.update(status=PointStatus.COMPLETED, error=None, metrics=results.metrics)
    except SimulationError as exc:
        metrics = exc.results.metrics if exc.results is not None else {}
        row.update(status=PointStatus.FAILED, error=str(exc), metrics=metrics, breakdown=breakdown(metrics))
    except Exception as exc:        # a point that breaks must not take the sweep down
        row.update(status=PointStatus.ERROR, error=f"{type(exc).__name__}: {exc}", metrics={})
    return row


_EXTRACTED: dict[str, Path] = {}


def _mirror(root: Path, path: str | os.PathLike) -> Path:
    path = Path(path)
    return root / path.relative_to(path.anchor)


def _extract(digest: str, files: dict[str, bytes]) -> Path:
    """Unpack the bundle once per worker process; its folder is removed when the process exits."""
    root = _EXTRACTED.get(digest)
    if root is None or not root.is_dir():
        root = Path(tempfile.mkdtemp(prefix="quadrotor-fmi-dask-"))
        for name, data in files.items():
            target = _mirror(root, name)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        if not _EXTRACTED:
            atexit.register(lambda: [shutil.rmtree(r, ignore_errors=True) for r in _EXTRACTED.values()])
        _EXTRACTED[digest] = root
    return root


def _isolated_point(task: dict) -> dict:
    """``run_point`` in a child process of this worker (``pool.run_tasks``), so that a crash of an FMU
    (a segfault) fails its point, named as the process pool names it, instead of killing the Dask
    worker (and with it the points queued there). In-process where the worker is a daemonic
    process (an external cluster's default), which may not have children."""
    import multiprocessing

    if multiprocessing.current_process().daemon:
        return run_point(task)
    from .pool import Crash, Raised, run_tasks

    answer = run_tasks(run_point, [task], workers=1, retries=1, fork_server=True)[0]
    if isinstance(answer, Crash):
        again = " (also when run again)" if answer.attempts > 1 else ""
        return _error_row(task, RuntimeError(f"{answer.description}{again}"), status=PointStatus.CRASHED)
    if isinstance(answer, Raised):
        return _error_row(task, RuntimeError(answer.message), status=answer.status)
    return answer


def _run_remote(task: dict, digest: str, files: dict[str, bytes]) -> tuple[dict, dict[str, bytes]]:
    """Worker: run one point from the shipped files; return its row and the files it wrote."""

    root = _extract(digest, files)
    local = dict(task)
    local["scenario"] = str(_mirror(root, task["scenario"]))
    local["fmu_dirs"] = [str(_mirror(root, d)) for d in task["fmu_dirs"]]
    work = Path(tempfile.mkdtemp(prefix="run-", dir=root))
    try:
        local["out_dir"] = str(work / "point")
        row = _isolated_point(local)
        if isinstance(row.get("error"), str):       # messages name the client's paths, not the copies
            row["error"] = row["error"].replace(str(root), "")
        written = {p.relative_to(work / "point").as_posix(): p.read_bytes()
                   for p in sorted((work / "point").rglob("*")) if p.is_file()}
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return row, written
