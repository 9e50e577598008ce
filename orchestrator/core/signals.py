"""SIGINT, SIGTERM, SIGHUP and SIGQUIT as one exception, raised where the master can handle it.

A scheduler's SIGTERM (``docker stop``, a batch system's time limit), a closed terminal's
SIGHUP, Ctrl-C's SIGINT and Ctrl-\\'s SIGQUIT all raise :class:`Interrupted` (a KeyboardInterrupt,
so every ``except KeyboardInterrupt`` path that writes the results so far handles them all), and
the command line exits with ``128 + signal number`` (130, 143, 129, 131).

Never inside an FMU. pythonfmu FMUs run their Python code in this interpreter, so a Python
signal handler can run while an FMU's ``do_step`` (or a logging callback called from C) is on
the stack; an exception raised there is caught by the FMU's C wrapper, which then returns
fmi2Fatal, and the run would blame that FMU. So when the signal arrives while FMU code (a file
of an extracted FMU's ``resources/``) or a C callback (``fmi_logging``) is on the stack, the
handler only records it and re-checks it a few milliseconds later (SIGALRM timer), raising it
as soon as the master's own code runs; :func:`raise_pending` raises it from a known-safe place
(the run's progress callback). A second signal of the same kind while one is pending is
raised at once, wherever it lands.

An FMU call that never returns. Python runs a signal handler only between bytecodes of the main
thread, so a doStep stuck in C code (or FMU Python code that loops for ever) would put the signal
off for good. Within :func:`handled`, a watchdog thread learns of every signal (``signal.set_wakeup_fd``);
when the handler has not raised it ``HANG_GRACE_S`` (2 s) later, the watchdog calls the
registered last words (:func:`last_words`: the run writes the rows recorded so far with status
``interrupted`` and removes its extracted FMUs), prints what they say and ends the process with
``128 + signal number`` (``os._exit``: the stuck call cannot be unwound).
"""
from __future__ import annotations

import contextlib
import os
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Callable, Iterator

HANDLED = tuple(s for s in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None),
                            getattr(signal, "SIGHUP", None), getattr(signal, "SIGQUIT", None)) if s is not None)
#: How long a signal may stay unhandled (the main thread stuck in an FMU call) before the watchdog acts, s.
HANG_GRACE_S = 2.0
_RETRY_S = 0.005
_pending: list[int] = []
_TEMP = os.path.realpath(tempfile.gettempdir())
_CALLBACK_FILES = {str(Path(__file__).parent.parent / "fmi" / "fmu_log.py")}


class Interrupted(KeyboardInterrupt):
    """The process got SIGINT, SIGTERM, SIGHUP or SIGQUIT.

    A KeyboardInterrupt, so every ``except KeyboardInterrupt`` path handles them all.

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
_raised = [0]         # signals the handler has raised (the watchdog compares with those it saw)


def _raise(signum: int):
    _pending.clear()
    _raised[0] += 1
    raise Interrupted(signum)


def _handler(signum, frame) -> None:
    if _deferring[0]:
        if signum not in _pending:
            _pending.append(signum)
        return
    if signum in _pending or not _in_fmu_code(frame):
        _raise(signum)
    _pending.append(signum)
    _arm_retry()


def _retry(signum, frame) -> None:
    if not _pending:
        return
    if _in_fmu_code(frame):
        _arm_retry()
        return
    _raise(_pending[0])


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
        _raise(_pending[0])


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


_words: list[Callable[[int], str | None]] = []


@contextlib.contextmanager
def last_words(callback: Callable[[int], str | None]) -> Iterator[None]:
    """Within the block, ``callback(signum)`` is what the watchdog runs before it ends a stuck process.

    See the module docstring. The callback runs in the watchdog's thread while the main thread is
    stuck in an FMU call: it must not call the FMUs; it may write files. What it returns (one
    line, or None) is printed on stderr.

    Parameters
    ----------
    callback : callable
        ``callback(signum) -> str or None``.

    Yields
    ------
    None
    """
    _words.append(callback)
    try:
        yield
    finally:
        _words.remove(callback)


def _stuck(signum: int) -> None:
    """The main thread did not take ``signum`` within HANG_GRACE_S: last words, then exit 128 + signum."""
    name = signal.Signals(signum).name
    lines = [f"interrupted by {name}: the call in progress (an FMU's?) did not return within {HANG_GRACE_S:g} s"]
    for callback in reversed(list(_words)):
        try:
            said = callback(signum)
        except BaseException as exc:      # noqa: BLE001 - the process ends anyway; say why the words failed
            said = f"could not write the results so far: {type(exc).__name__}: {exc}"
        if said:
            lines.append(said)
    try:
        sys.stderr.write("".join(f"error: {line}\n" for line in lines))
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
    os._exit(128 + signum)


def _watch(read_fd: int) -> None:
    """The watchdog thread: every handled signal the handler has not raised within HANG_GRACE_S ends
    the process (``_stuck``)."""
    seen = 0
    while True:
        try:
            data = os.read(read_fd, 64)
        except InterruptedError:
            continue
        except OSError:
            return
        if not data:
            return
        for signum in data:
            if signum not in HANDLED:       # the retry timer's SIGALRM also wakes us
                continue
            seen += 1
            deadline = time.monotonic() + HANG_GRACE_S
            while _raised[0] < seen and time.monotonic() < deadline:
                time.sleep(0.02)
            if _raised[0] < seen and _watching[0]:
                _stuck(signum)
            seen = max(seen, _raised[0])


_watching = [0]       # depth of nested handled() blocks with the watchdog


@contextlib.contextmanager
def _watchdog() -> Iterator[None]:
    """The watchdog of the module docstring, for the outermost ``handled`` block (not nested, and
    only where no other wakeup fd is in use)."""
    if _watching[0] or not hasattr(signal, "set_wakeup_fd"):
        _watching[0] += bool(_watching[0])
        try:
            yield
        finally:
            _watching[0] -= bool(_watching[0])
        return
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    try:
        previous = signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
    except (ValueError, OSError):
        os.close(read_fd)
        os.close(write_fd)
        yield
        return
    if previous != -1:           # someone else's (an event loop's): leave it theirs
        signal.set_wakeup_fd(previous)
        os.close(read_fd)
        os.close(write_fd)
        yield
        return
    _watching[0] = 1
    _raised[0] = 0
    thread = threading.Thread(target=_watch, args=(read_fd,), name="signal-watchdog", daemon=True)
    thread.start()
    try:
        yield
    finally:
        _watching[0] = 0
        signal.set_wakeup_fd(-1)
        os.close(write_fd)            # the thread's read returns b"": it ends and closes its end
        thread.join(timeout=HANG_GRACE_S + 1)
        os.close(read_fd)


@contextlib.contextmanager
def handled(signals: tuple[int, ...] = HANDLED) -> Iterator[None]:
    """Within the block, ``signals`` raise :class:`Interrupted` (see the module docstring).

    The previous handlers come back after it, and a pending signal is forgotten. The outermost
    block also runs the watchdog of stuck calls (module docstring). A no-op outside the main thread.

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
        with _watchdog():
            yield
    finally:
        if alarm is not None:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, alarm)
        for s, handler in previous.items():
            signal.signal(s, handler)
        _pending.clear()
