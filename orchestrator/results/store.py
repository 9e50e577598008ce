"""Results store: a run's time series as CSV or Parquet, and a sweep's summary table.

Run results (one file per run folder)::

    results.csv       "time" then "<instance>.<variable>" columns, comma separated, %.17g
                      (exact for float64; what libcosim and OMSimulator users exchange)
    results.parquet   the same columns in the same order, float64, Apache Parquet (pyarrow),
                      zstd-compressed with the BYTE_STREAM_SPLIT encoding (measured the best
                      size/speed trade-off, docs/results-store.md); bit-for-bit the recorded
                      doubles, NaN and infinities included

``write_results`` writes one of them (to a temporary file renamed into place, so a reader
never sees a half-written file) and removes the other format's file from the folder, so a
folder never holds two disagreeing copies. ``read_results`` reads whichever the folder has.
The format ``Results.write`` uses when not told is ``current_format()``: ``"csv"`` unless a
``use_format(...)`` block says otherwise (the sweep workers run inside one, so the master's
own ``run(system, out_dir=...)`` writes the sweep's format without knowing about it).

Sweep summary: ``write_table`` writes one table (a list of columns and a list of rows) as
both ``summary.parquet`` and ``summary.csv``, with the same columns; a column is stored as
int64, float64, bool or string, whichever holds all its values (None -> null).
"""
from __future__ import annotations

import contextlib
import contextvars
import csv
import io
import json
import math
import os
import warnings
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

import numpy as np

FORMATS = ("csv", "parquet")
FILES = {"csv": "results.csv", "parquet": "results.parquet"}
#: The rows a run streams as it goes (``orchestrator.results.rowstream``): what a killed run leaves.
PARTIAL = "results.partial.csv"
#: What a run that writes results.parquet streams instead: raw little-endian float64 rows (time,
#: then the recorded columns), whose column names ``PARTIAL_COLUMNS`` holds (JSON).
PARTIAL_RAW = "results.partial.f64"
PARTIAL_COLUMNS = "results.partial.json"
#: The streamed files, text and raw.
PARTIALS = (PARTIAL, PARTIAL_RAW)
PARQUET_OPTIONS = dict(compression="zstd", compression_level=3, use_dictionary=False,
                       use_byte_stream_split=True, write_statistics=False)

_format: contextvars.ContextVar[str] = contextvars.ContextVar("results_format", default="csv")


def check_format(results_format: str) -> str:
    """Check that ``results_format`` is one of ``FORMATS``.

    Parameters
    ----------
    results_format : str
        ``"csv"`` or ``"parquet"``.

    Returns
    -------
    str
        ``results_format``, unchanged.

    Raises
    ------
    ValueError
        For any other value, naming the accepted ones.
    """
    if results_format not in FORMATS:
        raise ValueError(f"results format must be one of {', '.join(FORMATS)}, got {results_format!r}")
    return results_format


def current_format() -> str:
    """The format ``Results.write`` uses when it is not given one (default ``"csv"``).

    Returns
    -------
    str
    """
    return _format.get()


@contextlib.contextmanager
def use_format(results_format: str) -> Iterator[None]:
    """Make ``results_format`` the current format inside the ``with`` block.

    ``with use_format("parquet"): run(system, out_dir=...)`` writes results.parquet.

    Parameters
    ----------
    results_format : str
        ``"csv"`` or ``"parquet"`` (checked by ``check_format``).

    Yields
    ------
    None
    """
    token = _format.set(check_format(results_format))
    try:
        yield
    finally:
        _format.reset(token)


def results_file(folder: str | os.PathLike) -> Path | None:
    """The results file of a run folder (results.parquet, else results.csv), or None.

    A folder with neither but with ``results.partial.csv`` or ``results.partial.f64`` (the rows a
    killed run had streamed, ``orchestrator.results.rowstream``) gives that (``read_results``
    reads its whole rows: a last row cut short by a crash is left out).

    Parameters
    ----------
    folder : str or os.PathLike
        The run folder.

    Returns
    -------
    pathlib.Path or None
        None when the folder holds none of these files.
    """
    folder = Path(folder)
    for name in (FILES["parquet"], FILES["csv"], *PARTIALS):
        if (folder / name).is_file():
            return folder / name
    return None


def _replace_atomically(path: Path, write) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def results_table(time: np.ndarray, columns: Sequence[str], data: np.ndarray):
    """The results as a pyarrow Table: ``time`` then the columns, float64.

    Contiguous float64 columns are not copied. The arrays are made from their buffers
    (``pyarrow.Array.from_buffers``): ``pyarrow.array`` of a numpy array imports pandas, about
    0.6 s in every sweep point's process.

    Parameters
    ----------
    time : numpy.ndarray
        The recorded times [s], shape ``(rows,)``.
    columns : sequence of str
        The column names, ``"<instance>.<variable>"``.
    data : numpy.ndarray
        The values, shape ``(rows, len(columns))``.

    Returns
    -------
    pyarrow.Table
    """
    import pyarrow as pa

    def column(values) -> pa.Array:
        values = np.ascontiguousarray(values, dtype=np.float64)
        return pa.Array.from_buffers(pa.float64(), len(values), [None, pa.py_buffer(values)])

    arrays = [column(time)] + [column(data[:, j]) for j in range(len(columns))]
    return pa.Table.from_arrays(arrays, names=["time", *columns])


def parquet_bytes(time: np.ndarray, columns: Sequence[str], data: np.ndarray) -> bytes:
    """The results as the bytes of a results.parquet file (``PARQUET_OPTIONS``).

    Parameters
    ----------
    time : numpy.ndarray
        The recorded times [s], shape ``(rows,)``.
    columns : sequence of str
        The column names.
    data : numpy.ndarray
        The values, shape ``(rows, len(columns))``.

    Returns
    -------
    bytes
    """
    import pyarrow.parquet as pq

    sink = io.BytesIO()
    pq.write_table(results_table(time, columns, data), sink, **PARQUET_OPTIONS)
    return sink.getvalue()


def write_results(folder: str | os.PathLike, time: np.ndarray, columns: Sequence[str], data: np.ndarray,
                  results_format: str | None = None, integer_columns: Sequence[str] = (),
                  streamed: str | os.PathLike | None = None) -> Path:
    """Write results.csv or results.parquet into ``folder``, atomically.

    results.csv is, when ``streamed`` is the folder's streamed file of exactly these rows
    (``rowstream``), that file renamed (the same text as the table written out).

    The other format's file, if the folder has one, is removed, so a folder never holds two
    disagreeing copies.

    Parameters
    ----------
    folder : str or os.PathLike
        The run folder; it must exist.
    time : numpy.ndarray
        The recorded times [s], shape ``(rows,)``.
    columns : sequence of str
        The column names, ``"<instance>.<variable>"``.
    data : numpy.ndarray
        The values, shape ``(rows, len(columns))``.
    results_format : str, optional
        ``"csv"`` or ``"parquet"``; default ``current_format()``.
    integer_columns : sequence of str, optional
        Columns of an integer or Boolean FMI type, written to CSV as integers (``%d``); Parquet
        keeps float64 (their type is in metrics.json).
    streamed : str or os.PathLike, optional
        A complete ``results.partial.csv`` of these rows (``rowstream.RowStream``): renamed to
        results.csv when it is in ``folder`` and the format is CSV.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    results_format = check_format(results_format or current_format())
    folder = Path(folder)
    path = folder / FILES[results_format]
    if results_format == "parquet":
        import pyarrow.parquet as pq

        table = results_table(time, columns, data)
        _replace_atomically(path, lambda tmp: pq.write_table(table, tmp, **PARQUET_OPTIONS))
    elif (streamed is not None and Path(streamed).name == PARTIAL and Path(streamed).parent.resolve() == folder.resolve()
          and Path(streamed).is_file()):
        os.replace(streamed, path)
    else:
        table = np.column_stack([time, data]) if len(time) else np.zeros((0, 1 + len(columns)))
        fmt = "%.17g"
        if integer_columns:
            integers = set(integer_columns)
            fmt = ["%.17g"] + ["%d" if c in integers else "%.17g" for c in columns]
        _replace_atomically(path, lambda tmp: np.savetxt(tmp, table, delimiter=",", fmt=fmt,
                                                         header=",".join(["time", *columns]), comments=""))
    for other, name in FILES.items():
        if other != results_format and (folder / name).is_file():
            (folder / name).unlink()
    return path


def read_results(path: str | os.PathLike, columns: Iterable[str] | None = None
                 ) -> tuple[np.ndarray, list[str], np.ndarray]:
    """Read ``(time, columns, data)`` from a run folder or a results.csv / results.parquet file.

    Parameters
    ----------
    path : str or os.PathLike
        A run folder (its ``results_file``) or a results file (``.parquet``, else read as CSV).
    columns : iterable of str, optional
        Keep only these columns, in the file's order; unknown names are ignored. Default: all.

    Returns
    -------
    time : numpy.ndarray
        The times [s], shape ``(rows,)``.
    columns : list of str
        The names of the columns kept.
    data : numpy.ndarray
        Their values, shape ``(rows, len(columns))``.

    Raises
    ------
    FileNotFoundError
        For a folder without results.
    ValueError
        If the first column of the file is not ``time``.
    """
    path = Path(path)
    if path.is_dir():
        found = results_file(path)
        if found is None:
            raise FileNotFoundError(f"{path}: neither {FILES['parquet']} nor {FILES['csv']}")
        path = found
    wanted = None if columns is None else set(columns)
    if path.name == PARTIAL_RAW:        # a killed run's raw rows: a row cut short is no row
        header = json.loads((path.parent / PARTIAL_COLUMNS).read_text())
        names = list(header["columns"])
        if not names or names[0] != "time":
            raise ValueError(f"{path}: the first column must be 'time', found {names[:1]}")
        raw = np.fromfile(path, dtype=np.dtype(header.get("dtype", "<f8")))
        rows = raw.size // len(names)
        table = raw[:rows * len(names)].reshape(rows, len(names)).astype(float)
        use = [0] + [k for k, name in enumerate(names) if k and (wanted is None or name in wanted)]
        return table[:, 0].copy(), [names[k] for k in use[1:]], table[:, use[1:]].copy()
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        names = pq.read_schema(path).names
        if not names or names[0] != "time":
            raise ValueError(f"{path}: the first column must be 'time', found {names[:1]}")
        keep = names if wanted is None else ["time"] + [n for n in names[1:] if n in wanted]
        table = pq.read_table(path, columns=keep, use_threads=False)
        time = table.column(0).to_numpy()
        data = np.empty((table.num_rows, len(keep) - 1))
        for j in range(1, len(keep)):
            data[:, j - 1] = table.column(j).to_numpy()
        return np.asarray(time, dtype=float), keep[1:], data
    with open(path, newline="") as stream:
        header = [name.strip() for name in stream.readline().strip().split(",")]
    if not header or header[0] != "time":
        raise ValueError(f"{path}: the first column must be 'time', found {header[:1]}")
    use = list(range(len(header)))
    if wanted is not None:
        use = [0] + [k for k, name in enumerate(header) if k and name in wanted]
    source = path
    if path.name == PARTIAL:            # a killed run's streamed rows: a line cut short is no row
        text = path.read_bytes()
        source = io.StringIO(text[:text.rfind(b"\n") + 1].decode())
    with warnings.catch_warnings():     # an empty table (a run that failed at once) is not worth a warning
        warnings.filterwarnings("ignore", "loadtxt: input contained no data")
        table = np.loadtxt(source, delimiter=",", skiprows=1, usecols=use, ndmin=2).reshape(-1, len(use))
    return table[:, 0].copy(), [header[k] for k in use[1:]], table[:, 1:].copy()


# --------------------------------------------------------------------------- summary tables

def _number_from_text(text: str):
    try:
        return int(text)
    except ValueError:
        return float(text)


def _column_array(values: list):
    """A pyarrow array for one summary column: int64, float64, bool or string (None -> null).

    A column of numbers given as text (``--grid controller.eps1=0.1,0.4``) is stored as numbers.
    """
    import pyarrow as pa

    present = [v for v in values if v is not None]
    if not present:
        return pa.array([None] * len(values), type=pa.string())
    if all(isinstance(v, str) for v in present):
        try:
            values = [None if v is None else _number_from_text(v) for v in values]
        except ValueError:
            return pa.array(values, type=pa.string())
        present = [v for v in values if v is not None]
    if all(isinstance(v, (bool, np.bool_)) for v in present):
        return pa.array([None if v is None else bool(v) for v in values], type=pa.bool_())
    numeric = all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))
                  for v in present)
    if numeric and all(isinstance(v, (int, np.integer)) for v in present):
        return pa.array([None if v is None else int(v) for v in values], type=pa.int64())
    if numeric:
        return pa.array([None if v is None else float(v) for v in values], type=pa.float64())
    return pa.array([None if v is None else str(v) for v in values], type=pa.string())


def _csv_cell(value) -> Any:
    if value is None:
        return ""
    if isinstance(value, (float, np.floating)):
        return repr(float(value)) if math.isfinite(value) else ""
    return value


def write_table(out: str | os.PathLike, stem: str, columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    """Write ``<stem>.parquet`` and ``<stem>.csv`` (same columns, one line per row) into ``out``.

    Each column is stored as int64, float64, bool or string, whichever holds all its values
    (None is null; text that all parses as numbers is stored as numbers). In the CSV, None and
    non-finite floats are empty cells and floats are written with ``repr``.

    Parameters
    ----------
    out : str or os.PathLike
        The folder; it must exist.
    stem : str
        The file name without suffix (``"summary"``).
    columns : sequence of str
        The column names.
    rows : sequence of sequence
        The rows, one value per column each.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = Path(out)
    table = pa.Table.from_arrays([_column_array([row[j] for row in rows]) for j in range(len(columns))],
                                 names=list(columns))
    _replace_atomically(out / f"{stem}.parquet", lambda tmp: pq.write_table(table, tmp, compression="zstd"))

    def write_csv(tmp: Path) -> None:
        with open(tmp, "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(list(columns))
            for row in rows:
                writer.writerow([_csv_cell(v) for v in row])

    _replace_atomically(out / f"{stem}.csv", write_csv)
