"""SIGINT, SIGTERM and SIGHUP as one exception, raised where the master can handle it.

A scheduler's SIGTERM (``docker stop``, a batch system's time limit), a closed terminal's
SIGHUP and Ctrl-C's SIGINT all raise :class:`Interrupted` (a KeyboardInterrupt, so every
``except KeyboardInterrupt`` path that writes the results so far handles all three), and the
command line exits with ``128 + signal number`` (130, 143, 129).

Never inside an FMU. pythonfmu FMUs run their Python code in this interpreter, so a Python
signal handler can run while an FMU's ``do_step`` (or a logging callback called from C) is on
the stack; an exception raised there is caught by the FMU's C wrapper, which then returns
fmi2Fatal, and the run would blame that FMU. So when the signal arrives while FMU code (a file
of an extracted FMU's ``resources/``) or a C callback (``fmi_logging``) is on the stack, the
handler only records it and re-checks it a few milliseconds later (SIGALRM timer), raising it
as soon as the master's own code runs; :func:`raise_pending` raises it from a known-safe place
(the run's progress callback). A second signal of the same kind while one is pending is
raised at once, wherever it lands.
"""
from __future__ import annotations

import contextlib
import os
import signal
import tempfile
import threading
from pathlib import Path
from typing import Iterator

HANDLED = tuple(s for s in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None),
                            getattr(signal, "SIGHUP", None)) if s is not None)
_RETRY_S = 0.005
_pending: list[int] = []
_TEMP = os.path.realpath(tempfile.gettempdir())
_CALLBACK_FILES = {str(Path(__file__).parent.parent / "fmi" / "fmu_log.py")}


class Interrupted(KeyboardInterrupt):
    """The process got SIGINT, SIGTERM or SIGHUP.

    A KeyboardInterrupt, so every ``except KeyboardInterrupt`` path handles all three.

    Parameters
    ----------
    signum : int
        The signal number.

    Attributes
    ----------
    signum : int
        The signal number.
    signal_name : str
        Its name (``"SIGTERM"``).
    exit_code : int
        ``128 + signum``, the command line's exit status.
    """

    def __init__(self, signum: int):
        self.signum = int(signum)
        self.signal_name = signal.Signals(self.signum).name
        self.exit_code = 128 + self.signum
        super().__init__(f"interrupted by {self.signal_name}")


def signal_name(exc: BaseException) -> str:
    """The signal behind an interrupt.

    Parameters
    ----------
    exc : BaseException
        An :class:`Interrupted` or a plain KeyboardInterrupt.

    Returns
    -------
    str
        ``Interrupted.signal_name``, else ``"SIGINT"``.
    """
    return getattr(exc, "signal_name", "SIGINT")


def exit_code(exc: BaseException) -> int:
    """The exit status for an interrupt: 128 + its signal number.

    Parameters
    ----------
    exc : BaseException
        An :class:`Interrupted` or a plain KeyboardInterrupt.

    Returns
    -------
    int
        ``Interrupted.exit_code``, else 130 (SIGINT).
    """
    return getattr(exc, "exit_code", 128 + int(signal.SIGINT))


def _in_fmu_code(frame) -> bool:
    """True if an FMU's Python code or a C callback is on the stack of ``frame``."""
    while frame is not None:
        name = frame.f_code.co_filename
        if name in _CALLBACK_FILES:
            return True
        if f"{os.sep}resources{os.sep}" in name and os.path.realpath(name).startswith(_TEMP):
            return True
        frame = frame.f_back
    return False


_deferring = [0]      # depth of nested deferred() blocks


def _handler(signum, frame) -> None:
    if _deferring[0]:
        if signum not in _pending:
            _pending.append(signum)
        return
    if signum in _pending or not _in_fmu_code(frame):
        _pending.clear()
        raise Interrupted(signum)
    _pending.append(signum)
    _arm_retry()


def _retry(signum, frame) -> None:
    if not _pending:
        return
    if _in_fmu_code(frame):
        _arm_retry()
        return
    pending = _pending[0]
    _pending.clear()
    raise Interrupted(pending)


def _arm_retry() -> None:
    if hasattr(signal, "setitimer") and signal.getsignal(signal.SIGALRM) is _retry:
        signal.setitimer(signal.ITIMER_REAL, _RETRY_S)


def raise_pending() -> None:
    """Raise a signal that arrived while FMU code was running (call from the master's side).

    Raises
    ------
    Interrupted
        If a signal is pending; it is then no longer pending.
    """
    if _pending:
        pending = _pending[0]
        _pending.clear()
        raise Interrupted(pending)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Within the block a signal is only recorded; it is raised when the outermost block ends.

    For bookkeeping that must not be cut in half, e.g. taking a child's answer and recording it.

    Yields
    ------
    None
    """
    _deferring[0] += 1
    try:
        yield
    finally:
        _deferring[0] -= 1
    if not _deferring[0]:
        raise_pending()


@contextlib.contextmanager
def handled(signals: tuple[int, ...] = HANDLED) -> Iterator[None]:
    """Within the block, ``signals`` raise :class:`Interrupted` (see the module docstring).

    The previous handlers come back after it, and a pending signal is forgotten. A no-op outside
    the main thread.

    Parameters
    ----------
    signals : tuple of int, optional
        The signals to handle (default ``HANDLED``: SIGINT, SIGTERM and SIGHUP where they exist).

    Yields
    ------
    None
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _handler) for s in signals}
    alarm = None
    if hasattr(signal, "SIGALRM") and signal.getsignal(signal.SIGALRM) in (signal.SIG_DFL, None):
        alarm = signal.signal(signal.SIGALRM, _retry)
    try:
        yield
    finally:
        if alarm is not None:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, alarm)
        for s, handler in previous.items():
            signal.signal(s, handler)
        _pending.clear()
