"""The recording streamed to disk as the flight goes, so that a killed run keeps its rows.

A run with an output folder appends its recorded rows to ``results.partial.csv`` in the folder,
in chunks: at most about ``CHUNK_S`` (1 s) of wall time after a row is recorded it is on disk
(appended with one ``os.write`` of whole lines, then fsync'ed, so the file holds whole rows only
and survives a machine going down). The file has the format of results.csv (the ``time`` column,
then the recorded columns, ``%.17g``, integer columns as integers), so a run killed by SIGKILL
(the out-of-memory killer, a machine going down) leaves a file that reads back
(``store.read_results`` falls back to it when the folder has no results file) with every row up
to the last chunk. When the run ends in any other way, the complete results file is written
(atomically, as always) and the partial file is removed.
"""
from __future__ import annotations

import io
import os
import time
from pathlib import Path
from typing import Sequence

import numpy as np

__all__ = ["PARTIAL_NAME", "CHUNK_S", "RowStream"]

#: The streamed file's name in the run folder.
PARTIAL_NAME = "results.partial.csv"
#: Wall time between two chunks, s.
CHUNK_S = 1.0


class RowStream:
    """Appends a recorder's new rows to ``results.partial.csv`` every ``CHUNK_S`` of wall time.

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

    Attributes
    ----------
    path : pathlib.Path
        The partial file.
    written : int
        Rows on disk so far.
    """

    def __init__(self, folder: str | os.PathLike, columns: Sequence[str], integer_columns: Sequence[str] = (),
                 chunk_s: float = CHUNK_S):
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self.path = folder / PARTIAL_NAME
        integers = set(integer_columns)
        self.fmt = ["%.17g"] + ["%d" if c in integers else "%.17g" for c in columns]
        self.chunk_s = chunk_s
        self.written = 0
        self.fd: int | None = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        os.write(self.fd, (",".join(["time", *columns]) + "\n").encode())
        self.next_flush = time.monotonic() + chunk_s

    def due(self) -> bool:
        """True when the next chunk is due (``chunk_s`` since the last one).

        Returns
        -------
        bool
        """
        return time.monotonic() >= self.next_flush

    def flush(self, times: np.ndarray, data: np.ndarray, n: int) -> None:
        """Append rows ``written .. n - 1`` of ``times`` / ``data``; fsync.

        Parameters
        ----------
        times : numpy.ndarray
            The recorder's times.
        data : numpy.ndarray
            Its table.
        n : int
            Rows recorded so far.
        """
        self.next_flush = time.monotonic() + self.chunk_s
        if self.fd is None or n <= self.written:
            return
        text = io.StringIO()
        np.savetxt(text, np.column_stack([times[self.written:n], data[self.written:n]]), delimiter=",",
                   fmt=self.fmt)
        payload = text.getvalue().encode()
        while payload:                        # one write for a regular file; more only if it is short
            done = os.write(self.fd, payload)
            payload = payload[done:]
        os.fsync(self.fd)
        self.written = n

    def close(self, remove: bool = True) -> None:
        """Close the file; remove it (the complete results file replaces it) unless told not to.

        Parameters
        ----------
        remove : bool, default True
            Remove the partial file.
        """
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None
        if remove:
            try:
                self.path.unlink()
            except OSError:
                pass
