"""Recording of outputs into preallocated numpy arrays; Results; results.csv and metrics.json.

``results.csv`` (or ``results.parquet``, see ``orchestrator.results.store``): a ``time`` column (s),
then one ``<instance>.<variable>`` column per recorded output, full double precision. Outputs
of the other FMI types (Integer, Enumeration, Boolean, FMI 3.0 Int8 .. UInt64, Float32) are kept
in the same float64 table and carry their type (``Results.types``, and
``metrics["column_types"]`` in metrics.json): results.csv writes a column of an integer or
Boolean type as integers (0/1 for Booleans; results.parquet keeps float64), and
``Results.read`` gives it back with its type (``results["a.n"]`` is an int64 array, uint64 for
UInt64, bool for Boolean). Integers are exact up to 2^53 in magnitude (the float64 table: an
Int64 / UInt64 beyond that is recorded rounded to the nearest float64, inside its type's range;
the values that cross connections are always exact). Strings are not recorded. ``metrics.json``: the generic run metrics of the
master (status, error, wall time, master steps, simulated seconds per wall second, ...)
plus whatever the registered metrics hooks add (``register_metrics_hook``: domain metrics
such as position errors).
"""
from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..core.atomic import open_atomic
from ..core.status import RunStatus

log = logging.getLogger(__name__)


# the float64 values nearest to the ends of the 64-bit integer types that lie inside them
#: The recorder's window of rows when it streams them (``Recorder.stream_to``), bytes.
WINDOW_BYTES = 4 * 2**20

_LARGEST = {"Int64": (-2.0**63, float(np.nextafter(2.0**63, 0))), "UInt64": (0.0, float(np.nextafter(2.0**64, 0)))}


class Results:
    """Recorded time series of one run.

    ``results["plant.x"]`` is one column (a view of ``data`` for a Real column; int64, uint64
    for UInt64 or bool for Boolean for a column of those types), ``results["time"]`` the times.

    Parameters
    ----------
    time : numpy.ndarray
        (n,) sample times, s.
    columns : list of str
        The ``<instance>.<variable>`` names, in order.
    data : numpy.ndarray
        (n, len(columns)) values.
    metrics : dict, optional
        What metrics.json holds (status, error, run and domain metrics).
    types : dict of str to str, optional
        The FMI type of every column that is not Real (``{"a.n": "Integer"}``); copied into
        ``metrics["column_types"]``.

    Attributes
    ----------
    streamed : pathlib.Path or None
        For the Results of a run with an output folder: its streamed text file of exactly these
        rows (``Recorder.results``), which ``write`` into that folder renames to results.csv.
        ``time`` and ``data`` are then read-only maps of the run's raw file (``rowstream``).
    """

    def __init__(self, time: np.ndarray, columns: list[str], data: np.ndarray,
                 metrics: dict[str, Any] | None = None, types: dict[str, str] | None = None):
        self.time = np.asarray(time, dtype=float)
        self.columns = list(columns)
        self.data = np.asarray(data, dtype=float).reshape(len(self.time), len(self.columns))
        self.metrics = dict(metrics or {})
        self.types = {c: t for c, t in (types or {}).items() if t != "Real"}
        if self.types:
            self.metrics["column_types"] = dict(self.types)
        self._index = {c: j for j, c in enumerate(self.columns)}
        self.streamed: Path | None = None     # a streamed results.partial.csv holding exactly these rows

    def __getitem__(self, column: str) -> np.ndarray:
        if column == "time":
            return self.time
        try:
            values = self.data[:, self._index[column]]
        except KeyError:
            raise KeyError(f"no column '{column}' in the results") from None
        kind = self.types.get(column)
        if kind is None or kind == "Float32":
            return values
        if kind == "Boolean":
            return values.astype(bool)
        if kind in _LARGEST:      # beyond 2^53 the float64 table has rounded; stay inside the type
            low, high = _LARGEST[kind]
            return np.clip(values, low, high).astype(np.uint64 if kind == "UInt64" else np.int64)
        return values.astype(np.int64)

    def __contains__(self, column: str) -> bool:
        return column == "time" or column in self._index

    def __len__(self) -> int:
        return len(self.time)

    @property
    def status(self) -> str:
        """How the run ended (``metrics["status"]``, a ``RunStatus`` value; completed if unset)."""
        return self.metrics.get("status", RunStatus.COMPLETED)

    @property
    def error(self) -> str | None:
        """What stopped the run (``metrics["error"]``), None for a completed one."""
        return self.metrics.get("error")

    def to_pandas(self, columns: list[str] | None = None):
        """The time series as a pandas DataFrame indexed by time.

        Parameters
        ----------
        columns : list of str, optional
            The columns wanted, in that order (default: all, in the results' order).

        Returns
        -------
        pandas.DataFrame
            One column per ``<instance>.<variable>`` (of its own dtype: float64, int64, uint64 or
            bool, as ``results[name]``), indexed by the sample times (index name ``"time"``, s).

        Raises
        ------
        KeyError
            If a column asked for is not in the results.
        """
        import pandas as pd

        names = self.columns if columns is None else list(columns)
        return pd.DataFrame({name: self[name] for name in names},
                            index=pd.Index(self.time, name="time"), columns=names)

    def __repr__(self) -> str:
        end = f"{self.time[-1]:g}" if len(self.time) else "-"
        return f"Results({len(self.time)} points to t = {end} s, {len(self.columns)} columns, {self.status})"

    # ------------------------------------------------------------------ files

    def write(self, out_dir: str | Path, results_format: str | None = None) -> Path:
        """Write the results file and metrics.json into ``out_dir`` (created).

        Parameters
        ----------
        out_dir : str or pathlib.Path
            The run folder.
        results_format : {"csv", "parquet"}, optional
            results.csv or results.parquet; default ``store.current_format()`` (csv unless
            inside ``store.use_format``).

        Returns
        -------
        pathlib.Path
            The folder.
        """
        from .store import write_results

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        streamed, self.streamed = self.streamed, None       # renamed at most once
        write_results(out, self.time, self.columns, self.data, results_format, self.integer_columns(), streamed)
        with open_atomic(out / "metrics.json", "w") as f:  # last, atomically
            json.dump(jsonable(self.metrics), f, indent=2)
            f.write("\n")
        return out

    def integer_columns(self) -> list[str]:
        """The columns of an integer, Enumeration or Boolean type (written to CSV as integers).

        Returns
        -------
        list of str
            Their names, in column order.
        """
        return [c for c in self.columns if self.types.get(c, "Float32") != "Float32"]

    def write_csv(self, path: str | Path) -> None:
        """Write the table as CSV (a ``time`` column, then the columns, full precision).

        Parameters
        ----------
        path : str or pathlib.Path
            The file (any name); written atomically.
        """
        table = np.column_stack([self.time, self.data]) if len(self.time) else np.zeros((0, 1 + len(self.columns)))
        integers = set(self.integer_columns())
        fmt = ["%.17g"] + ["%d" if c in integers else "%.17g" for c in self.columns]
        with open_atomic(path, "w") as f:
            np.savetxt(f, table, delimiter=",", fmt=fmt, header=",".join(["time"] + self.columns), comments="")

    @classmethod
    def read(cls, run_dir: str | Path) -> "Results":
        """Results from a run folder (results.parquet or results.csv, and metrics.json if present).

        Parameters
        ----------
        run_dir : str or pathlib.Path
            The folder.

        Returns
        -------
        Results
            With the column types metrics.json records.
        """
        from .store import read_results

        run = Path(run_dir)
        time, columns, data = read_results(run)
        metrics = {}
        if (run / "metrics.json").is_file():
            metrics = json.loads((run / "metrics.json").read_text())
        return cls(time, columns, data, metrics, metrics.get("column_types"))


def jsonable(value):
    """``value`` made writable as JSON: numpy scalars and arrays as Python numbers and lists,
    non-finite floats as None (null), paths as strings, dict keys as strings.

    Parameters
    ----------
    value : object
        A metric, or a dict / list / tuple of them (converted recursively).

    Returns
    -------
    object
        The converted value (anything else is returned as it is).
    """
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, Path):
        return str(value)
    return value


class Recorder:
    """Copies selected entries of the master's output buffer into a preallocated table.

    Without a stream the table holds every row of the run (``capacity``). With one
    (``stream_to``) it is a window of at most ``WINDOW_BYTES``: rows ``base .. n - 1`` of the
    run; when it is full its rows go to the stream and it is reused, so a long flight's memory
    stays flat.

    Parameters
    ----------
    columns : list of str
        Names of the recorded outputs.
    source : numpy.ndarray
        The master's output buffer (a numpy view), read at every record.
    indices : list of int
        Position of each column in ``source``.
    capacity : int
        Number of rows to preallocate (the communication points to record).
    types : dict of str to str, optional
        FMI type of the columns that are not Real (see ``Results``).

    Attributes
    ----------
    n : int
        Rows recorded so far.
    base : int
        The run's row that is the table's first (0 without a stream).
    time, data : numpy.ndarray
        The table: rows ``base .. n - 1`` of the run are its first ``n - base``.
    stream : RowStream or None
        Where the rows go (``stream_to``).
    """

    def __init__(self, columns: list[str], source: np.ndarray, indices: list[int], capacity: int,
                 types: dict[str, str] | None = None):
        self.columns = list(columns)
        self.types = dict(types or {})
        self.source = source
        self.indices = np.asarray(indices, dtype=np.intp)
        self.time = np.empty(capacity)
        self.data = np.empty((capacity, len(self.columns)))
        self.n = 0
        self.base = 0
        self.stream = None

    def record(self, t: float) -> None:
        """Append one row: time ``t`` and the recorded entries of the buffer now.

        Parameters
        ----------
        t : float
            The sample time, s.
        """
        n = self.n
        self.time[n] = t
        np.take(self.source, self.indices, out=self.data[n], mode="clip")
        self.n = n + 1

    def stream_to(self, stream, window_bytes: int | None = None) -> None:
        """From now on, record into a window of rows, handed to ``stream`` when a chunk is due
        and when the window is full (then reused).

        Parameters
        ----------
        stream : orchestrator.results.rowstream.RowStream
            Where the rows go (``due()``, ``append(times, data)``, ``rows()``).
        window_bytes : int, optional
            The window's size (default ``WINDOW_BYTES``); at least 2 rows, at most the capacity.
        """
        rows = max(2, (window_bytes or WINDOW_BYTES) // (8 * (1 + len(self.columns))))
        if len(self.time) > rows:
            self.time, self.data = np.empty(rows), np.empty((rows, len(self.columns)))
        self.stream = stream
        source, indices, take = self.source, self.indices, np.take

        def record(t: float) -> None:
            i = self.n - self.base
            if i == len(self.time):
                self.spill()
                i = 0
            self.time[i] = t
            take(source, indices, out=self.data[i], mode="clip")
            self.n += 1
            if stream.due():
                self.flush()
        self.record = record            # the loops look ``recorder.record`` up once

    def flush(self, sync: bool = True) -> None:
        """Hand the rows not yet streamed to the stream (``stream_to``).

        Parameters
        ----------
        sync : bool, default True
            A chunk (fsync'ed); False for a read of the rows so far.
        """
        start, stop = self.stream.written - self.base, self.n - self.base
        self.stream.append(self.time[start:stop], self.data[start:stop], sync)

    def spill(self) -> None:
        """Stream the window's rows and start it over (the window is full)."""
        self.flush()
        self.base = self.n

    def tail(self, rows: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The last ``rows`` rows recorded (all with None): times and values, views, no copy.

        Parameters
        ----------
        rows : int, optional
            How many (default all).

        Returns
        -------
        time, data : numpy.ndarray
            Read only while the flight goes on (the window is reused).
        """
        n, base = self.n, self.base
        start = 0 if rows is None else max(0, n - rows)
        if start >= base:
            return self.time[start - base:n - base], self.data[start - base:n - base]
        self.flush(sync=False)
        time, data = self.stream.rows()
        return time[start:n], data[start:n]

    def last_time(self) -> float | None:
        """The time of the last row recorded, s (None before the first).

        Returns
        -------
        float or None
        """
        time, _ = self.tail(1)
        return float(time[-1]) if len(time) else None

    def results(self, metrics: dict[str, Any] | None = None) -> Results:
        """The rows recorded so far as Results: copies, or with a stream, the streamed rows mapped
        read-only from its raw file (all rows streamed first; ``Results.streamed`` is then the
        streamed text file, which ``Results.write`` into its folder renames to results.csv).

        Parameters
        ----------
        metrics : dict, optional
            The run's metrics.

        Returns
        -------
        Results
            The rows, with ``metrics`` and the column types.
        """
        if self.stream is None:
            n = self.n
            return Results(self.time[:n].copy(), self.columns, self.data[:n].copy(), metrics, self.types)
        self.flush()
        time, data = self.stream.rows()
        results = Results(time, self.columns, data, metrics, self.types)
        results.streamed = self.stream.path if self.stream.text else None     # only a text stream is results.csv
        return results


# --------------------------------------------------------------------------- metrics hooks

#: The signature of a metrics hook: ``hook(results, system) -> dict``, the dict merged into
#: ``results.metrics`` (a key the master set already is kept).
MetricsHook = Callable[[Results, Any], dict]

#: The registered hooks, in registration order (``register_metrics_hook``).
metrics_hooks: list[MetricsHook] = []


def register_metrics_hook(hook: MetricsHook) -> MetricsHook:
    """Register a hook that adds domain metrics to every run's metrics (``add_domain_metrics``).

    The callers that fly the quadrotor register its metrics
    (``orchestrator.analysis.metrics.register_domain_metrics``: the public API, the command line,
    the studies' workers, the monolithic reference); the master registers none. A hook
    registered twice runs once.

    Parameters
    ----------
    hook : callable
        ``hook(results, system) -> dict``: the Results of the run and its System; the returned
        keys are added to ``results.metrics``.

    Returns
    -------
    callable
        ``hook`` itself (so this can decorate a function).
    """
    if hook not in metrics_hooks:
        metrics_hooks.append(hook)
    return hook


def add_domain_metrics(results: Results, system) -> None:
    """Run every registered metrics hook on ``results``.

    A failing hook is logged and noted in ``metrics["metrics_errors"]``, never fatal; a hook
    never overrides a metric already there.

    Parameters
    ----------
    results : Results
        The run's results; its ``metrics`` are extended in place.
    system : System
        The system that was run.
    """
    for hook in list(metrics_hooks):
        try:
            extra = hook(results, system)
        except Exception as exc:
            name = getattr(hook, "__qualname__", repr(hook))
            log.warning("metrics hook %s failed: %s", name, exc)
            results.metrics.setdefault("metrics_errors", []).append(f"{name}: {exc}")
            continue
        for key, value in (extra or {}).items():
            results.metrics.setdefault(key, value)    # a hook never overrides the master's own metrics
