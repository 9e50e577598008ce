"""The recording streamed to disk as the flight goes, so that a killed run keeps its rows and a long
flight's memory stays flat.

A run with an output folder appends its recorded rows to ``results.partial.csv`` in the folder,
in chunks: at most about ``CHUNK_S`` (1 s) of wall time after a row is recorded it is on disk
(appended in whole lines, then fsync'ed, so the file holds whole rows only and survives a machine
going down), and whenever the recorder's window of rows is full (``recorder.Recorder.stream_to``).
The file has the format of results.csv (the ``time`` column, then the recorded columns, ``%.17g``,
integer columns as integers), so a run killed by SIGKILL (the out-of-memory killer, a machine
going down) leaves a file that reads back (``store.read_results`` falls back to it when the
folder has no results file) with every row up to the last chunk.

The same rows go, as raw float64 (row-major: time, then the columns), to an unnamed file in the
run folder (``tempfile.TemporaryFile``: it has no name, so nothing is left of it when the
process ends, however it ends). ``rows()`` maps that file read-only (``numpy.memmap``): the
final ``Results`` of the run is that map, file-backed pages the kernel can drop and read again,
not anonymous memory. When the run ends, results.csv is the streamed file renamed
(``store.write_results(..., streamed=...)``, byte for byte what the in-memory path writes);
results.parquet is written from the map and the partial file removed.

A run that writes results.parquet (a sweep's points, the paper) streams no text: formatting
every value with ``%.17g`` in Python costs more than a native flight itself (about 5 s for the
30000 rows of a 300 s practical flight). Its raw file is then the one a killed run leaves,
``results.partial.f64`` (named, fsync'ed per chunk), beside ``results.partial.json``, which
names its columns; ``store.read_results`` reads its whole rows.
"""
from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from ..core.atomic import write_text
from .store import PARTIAL_COLUMNS, PARTIAL_RAW, current_format

__all__ = ["PARTIAL_NAME", "CHUNK_S", "BLOCK_ROWS", "RowStream"]

#: The streamed file's name in the run folder.
PARTIAL_NAME = "results.partial.csv"
#: Wall time between two chunks, s.
CHUNK_S = 1.0
#: Rows formatted as text at a time (bounds the memory a large chunk takes as text).
BLOCK_ROWS = 4096


def _write_all(fd: int, payload: bytes) -> None:
    while payload:                        # one write for a regular file; more only if it is short
        done = os.write(fd, payload)
        payload = payload[done:]


class RowStream:
    """Appends a recorder's rows to ``results.partial.csv`` (text) and to an unnamed raw file.

    Parameters
    ----------
    folder : str or os.PathLike
        The run folder (created if missing).
    columns : sequence of str
        The recorded columns, in order.
    integer_columns : sequence of str, optional
        Columns written as integers (``%d``), as results.csv writes them.
    chunk_s : float, optional
        Wall time between chunks (default ``CHUNK_S``).
    text : bool, optional
        Stream results.partial.csv (True) or only the raw rows, named ``results.partial.f64``
        (False). Default: text when the current results format (``store.current_format``) is CSV.

    Attributes
    ----------
    path : pathlib.Path
        The partial file (text, or the raw rows).
    written : int
        Rows on disk so far.
    """

    def __init__(self, folder: str | os.PathLike, columns: Sequence[str], integer_columns: Sequence[str] = (),
                 chunk_s: float = CHUNK_S, text: bool | None = None):
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self.text = current_format() == "csv" if text is None else bool(text)
        self.path = folder / (PARTIAL_NAME if self.text else PARTIAL_RAW)
        self.width = 1 + len(columns)
        integers = set(integer_columns)
        # what numpy.savetxt writes per row (store.write_results): the same text, byte for byte
        self.line = ",".join(["%.17g"] + ["%d" if c in integers else "%.17g" for c in columns]) + "\n"
        self.chunk_s = chunk_s
        self.written = 0
        self.open = True
        self.fd: int | None = None
        if self.text:
            self.raw = tempfile.TemporaryFile(dir=folder, prefix=".results-", suffix=".f64")
            self.fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
            os.write(self.fd, (",".join(["time", *columns]) + "\n").encode())
        else:
            write_text(folder / PARTIAL_COLUMNS, json.dumps({"columns": ["time", *columns], "dtype": np.dtype(np.float64).str}) + "\n")
            self.raw = open(self.path, "w+b")
        self.next_flush = time.monotonic() + chunk_s

    def due(self) -> bool:
        """True when the next chunk is due (``chunk_s`` since the last one).

        Returns
        -------
        bool
        """
        return time.monotonic() >= self.next_flush

    def append(self, times: np.ndarray, data: np.ndarray, sync: bool = True) -> None:
        """Append rows (the next ones after ``written``) to both files (or the raw one); fsync it.

        A failed write (a full disk), or an exception in the middle (SIGTERM's ``Interrupted``),
        cuts both files back to the rows before, and raises: the rows are then appended whole
        by the next call, never twice.

        Parameters
        ----------
        times : numpy.ndarray
            (k,) their times.
        data : numpy.ndarray
            (k, columns) their values.
        sync : bool, default True
            fsync the crash-safe file (a chunk); False for a read of the rows so far.
        """
        self.next_flush = time.monotonic() + self.chunk_s
        k = len(times)
        if not self.open or k == 0:
            return
        raw = self.raw.fileno()
        files = [raw] if self.fd is None else [self.fd, raw]
        ends = [os.lseek(fd, 0, os.SEEK_END) for fd in files]
        try:
            for start in range(0, k, BLOCK_ROWS):
                table = np.column_stack([times[start:start + BLOCK_ROWS], data[start:start + BLOCK_ROWS]])
                if self.fd is not None:
                    line = self.line
                    _write_all(self.fd, "".join([line % tuple(row) for row in table]).encode())
                _write_all(raw, table.tobytes())
            if sync:
                os.fsync(files[0])
        except BaseException:                 # a full disk, or a signal's exception between two writes
            for fd, end in zip(files, ends):
                try:
                    os.ftruncate(fd, end)
                    os.lseek(fd, end, os.SEEK_SET)
                except OSError:
                    pass
            raise
        self.written += k

    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        """The rows on disk, as read-only views of the raw file mapped into memory.

        Returns
        -------
        time : numpy.ndarray
            (written,) the times (a strided view of the map).
        data : numpy.ndarray
            (written, columns) the values.
        """
        if self.written == 0:
            return np.empty(0), np.empty((0, self.width - 1))
        table = np.memmap(self.raw, dtype=np.float64, mode="r", shape=(self.written, self.width))
        return table[:, 0], table[:, 1:]

    def close(self, remove: bool = True) -> None:
        """Close the files (a map of the raw one stays valid); remove the partial file (the
        complete results file replaces it) unless told not to. The unnamed raw file of a text
        stream vanishes; a named one goes with the partial file.

        Parameters
        ----------
        remove : bool, default True
            Remove the partial file (and for a raw stream its column names).
        """
        if self.open:
            if self.fd is not None:
                os.close(self.fd)
                self.fd = None
            self.raw.close()
            self.open = False
        if remove:
            for path in [self.path] + ([] if self.text else [self.path.with_name(PARTIAL_COLUMNS)]):
                try:
                    path.unlink()
                except OSError:
                    pass
