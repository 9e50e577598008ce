"""Tasks in child processes that may die: one fresh process per task, at most ``workers`` at a time.

Unlike ``concurrent.futures.ProcessPoolExecutor``, whose pool breaks as a whole when one
worker dies (``BrokenProcessPool``: every pending future fails), a child that is killed
(SIGKILL, the out-of-memory killer) or crashes (a segfault inside an FMU) fails only its own
task here. That task is run again up to ``retries`` times; after that it is reported as a
:class:`Crash` naming how the process ended. The other tasks go on.

Each child is started with the ``spawn`` method, or (``fork_server=True``, the sweeps) forked
from a fork server, a clean process started once that has imported what the children need; so
a child has none of the parent's threads or loaded FMU libraries. Each runs in its own process
group (so a terminal's Ctrl-C reaches only the parent, which decides), with :func:`orchestrator.core.signals.handled` (SIGINT, SIGTERM
and SIGHUP end its run through the master's interrupt path, which writes the results so far)
and with a watchdog thread that stops it (SIGTERM to itself) when its parent disappears, so
no child outlives a parent that was killed.

When the parent is interrupted (:class:`orchestrator.core.signals.Interrupted` or
KeyboardInterrupt) while children run, the queued tasks are dropped, the signal is passed on
to every running child, their answers are collected for ``STOP_GRACE_S`` seconds (a child
that does not end by then is killed), and the interrupt is raised again.
"""
from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from collections import deque
from dataclasses import dataclass
from multiprocessing.connection import wait
from pathlib import Path
from typing import Any, Callable, Sequence

from ..core import signals
from ..core.status import PointStatus

STOP_GRACE_S = 20.0
_WATCHDOG_S = 0.5


@dataclass(frozen=True)
class Crash:
    """A task whose process ended without an answer.

    Parameters
    ----------
    description : str
        How the process ended, in words (``describe_exit``).
    exitcode : int or None
        Its exit status, -N for signal N; None if it did not end.
    attempts : int, optional
        How many times the task was run (default 1).
    """

    description: str
    exitcode: int | None
    attempts: int = 1


@dataclass(frozen=True)
class Raised:
    """A task whose function raised.

    Parameters
    ----------
    status : PointStatus
        ``INTERRUPTED`` (a signal ended the task) or ``ERROR`` (the function raised an exception).
    message : str
        The exception's text, or what interrupted the task.
    exception : str or None
        The exception's class name (``ERROR``); None when interrupted.
    """

    status: PointStatus
    message: str
    exception: str | None = None


def describe_exit(exitcode: int | None) -> str:
    """How a worker process ended, in words, from its exit code.

    Parameters
    ----------
    exitcode : int or None
        ``multiprocessing.Process.exitcode``: the exit status, -N for signal N, None if still running.

    Returns
    -------
    str
        E.g. ``-9`` -> ``"the worker process was killed by SIGKILL"``, ``-11`` ->
        ``"the worker process crashed (SIGSEGV)"`` (SIGSEGV, SIGBUS, SIGILL, SIGFPE and SIGABRT count
        as crashes).
    """
    if exitcode is None:
        return "the worker process did not end"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        if name in ("SIGSEGV", "SIGBUS", "SIGILL", "SIGFPE", "SIGABRT"):
            return f"the worker process crashed ({name})"
        return f"the worker process was killed by {name}"
    return f"the worker process exited with status {exitcode} without an answer"


def _orphaned(job) -> bool:
    """True if the child lives on after its fork server died (a signal to the whole process group):
    its exit status is then unknown (multiprocessing says 255), its answer still comes."""
    return job.process.exitcode == 255 and _alive(job.process.pid) and _child_of_nobody(job.process.pid)


def _child_of_nobody(pid: int) -> bool:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return True                   # no /proc: trust that the pid is still the child
    return fields[0] != "Z"           # a zombie has ended


def _kill_orphan(job) -> None:
    if _orphaned(job):
        try:
            os.kill(job.process.pid, signal.SIGKILL)
        except OSError:
            pass


def _stopped_by(exitcode: int | None) -> str | None:
    """The signal's name if ``exitcode`` is 128 + a handled signal (``signals.HANDLED``), else None."""
    if exitcode is None or exitcode - 128 not in signals.HANDLED:
        return None
    return signal.Signals(exitcode - 128).name


def _watchdog(parent: int) -> None:
    # The child's parent process is the task's parent, or a fork server that ends with it: either
    # way the child is re-parented when the task's parent is gone.
    first = os.getppid()
    while True:
        time.sleep(_WATCHDOG_S)
        if os.getppid() != first or not _alive(parent):
            os.kill(os.getpid(), signal.SIGTERM)
            return


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _child_main(function: Callable, task: Any, connection, parent: int) -> None:
    if hasattr(os, "setpgrp"):
        os.setpgrp()
    threading.Thread(target=_watchdog, args=(parent,), daemon=True).start()

    def send(answer) -> None:
        try:
            connection.send(answer)
            connection.close()
        except OSError:               # the parent is gone (BrokenPipeError): nobody to tell
            pass

    def stuck(signum: int) -> None:   # the signal watchdog ends this process: say so first
        send(("raised", Raised(PointStatus.INTERRUPTED, f"interrupted by {signal.Signals(signum).name} (an FMU call did "
                                              f"not return within {signals.HANG_GRACE_S:g} s)")))

    sent = False
    try:
        with signals.handled(), signals.last_words(stuck):
            try:
                answer = ("ok", function(task))
            except KeyboardInterrupt as exc:
                answer = ("raised", Raised(PointStatus.INTERRUPTED, f"interrupted by {signals.signal_name(exc)}"))
            except BaseException as exc:      # noqa: BLE001 - reported to the parent, not lost
                answer = ("raised", Raised(PointStatus.ERROR, str(exc), type(exc).__name__))
            send(answer)
            sent = True
    except KeyboardInterrupt as exc:      # a signal after the task ended, while it answered: no traceback
        if not sent:
            send(("raised", Raised(PointStatus.INTERRUPTED, f"interrupted by {signals.signal_name(exc)}")))


# What a sweep's child needs, imported once by the fork server instead of by every child (a
# spawned child spends about 1.5 s importing numpy, scipy and fmpy before its first step).
# (A module that cannot be imported is skipped by the fork server.)
_PRELOAD = ["numpy", "scipy.signal", "fmpy", "lxml.etree", "uuid", "pyarrow", "pyarrow.parquet", "pythonfmu",
            "orchestrator.master.runner", "orchestrator.studies.sweep", "orchestrator.analysis.metrics", "orchestrator.results.store",
            "orchestrator.master.failure"]


def _context(fork_server: bool):
    """``forkserver`` (where there is one, Linux) when asked, else ``spawn``.

    Both give a child without the parent's threads and loaded FMU libraries: a fork server is a
    clean process started once, that imports ``_PRELOAD`` and forks each child from itself.
    """
    if fork_server and "forkserver" in multiprocessing.get_all_start_methods():
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(_PRELOAD)
        return context
    return multiprocessing.get_context("spawn")


@dataclass
class _Running:
    process: Any
    reader: Any
    attempt: int


def run_tasks(function: Callable[[Any], Any], tasks: Sequence[Any], *, workers: int, retries: int = 1,
              on_result: Callable[[int, Any], None] | None = None,
              on_retry: Callable[[int, Crash], None] | None = None, fork_server: bool = False) -> list:
    """Run ``function(task)`` for every task in its own child process; return the answers in task order.

    On an interrupt of the parent, the queued tasks are dropped and the running children are
    stopped and collected as the module docstring says, then the interrupt is raised again.

    Parameters
    ----------
    function : callable
        A module-level function (pickled to the child) taking one task; its return value must be
        picklable.
    tasks : sequence
        The tasks (each pickled to its child).
    workers : int
        Children running at the same time (values below 1 count as 1).
    retries : int, optional
        How often a task whose process died is run again (default 1).
    on_result : callable, optional
        Called with ``(index, answer)`` as each task ends: the function's return value, a
        :class:`Crash` or a :class:`Raised`.
    on_retry : callable, optional
        Called with ``(index, crash)`` before a task is run again.
    fork_server : bool, optional
        Fork the children from a fork server (``forkserver`` start method, where the platform
        has one) instead of spawning each: far cheaper per task, for sweeps of many short runs.

    Returns
    -------
    list
        One answer per task, in task order: the function's return value, a :class:`Crash` or a
        :class:`Raised`.
    """
    context = _context(fork_server)
    queue = deque((index, 1) for index in range(len(tasks)))
    running: dict[int, _Running] = {}
    answers: list = [None] * len(tasks)

    def finish(index: int, answer) -> None:
        answers[index] = answer
        if on_result is not None:
            on_result(index, answer)

    def collect(index: int, job: _Running, final: bool, passed_on: int | None = None) -> bool:
        """Take the answer of a child that has one or has ended; False if it is still running."""
        message = None
        alive = job.process.exitcode is None or _orphaned(job)   # an ended child's answer is in the pipe by now
        if job.reader.poll():
            try:
                message = job.reader.recv()
            except (EOFError, OSError):
                message = None
        elif alive:
            return False
        job.process.join(timeout=STOP_GRACE_S)
        if job.process.exitcode is None:
            job.process.kill()
            job.process.join()
        _kill_orphan(job)
        job.reader.close()
        del running[index]
        if message is not None:
            finish(index, message[1])
            return True
        if passed_on is not None and job.process.exitcode == -passed_on:
            # ended by the signal the parent passed on, before its own handler was in place
            finish(index, Raised(PointStatus.INTERRUPTED, f"interrupted by {signal.Signals(passed_on).name}"))
            return True
        stopped = _stopped_by(job.process.exitcode)
        if stopped is not None:
            # its signal watchdog ended it (stuck in an FMU call), after writing the rows so far
            finish(index, Raised(PointStatus.INTERRUPTED, f"interrupted by {stopped} (an FMU call did not return)"))
            return True
        crash = Crash(describe_exit(job.process.exitcode), job.process.exitcode, job.attempt)
        if job.attempt <= retries and not final:
            if on_retry is not None:
                on_retry(index, crash)
            queue.appendleft((index, job.attempt + 1))
        else:
            finish(index, crash)
        return True

    try:
        while queue or running:
            with signals.deferred():           # a signal lands in wait(), never half-way through this
                while queue and len(running) < max(1, workers):
                    index, attempt = queue.popleft()
                    reader, writer = context.Pipe(duplex=False)
                    process = context.Process(target=_child_main, name=f"task-{index}",
                                              args=(function, tasks[index], writer, os.getpid()))
                    process.start()
                    writer.close()
                    running[index] = _Running(process, reader, attempt)
            handles = [job.reader for job in running.values()] + [job.process.sentinel for job in running.values()
                                                                  if not _orphaned(job)]
            wait(handles, timeout=1.0)
            with signals.deferred():
                for index, job in list(running.items()):
                    collect(index, job, final=False)
    except BaseException as exc:
        queue.clear()
        signum = getattr(exc, "signum", signal.SIGINT) if isinstance(exc, KeyboardInterrupt) else signal.SIGTERM
        _stop(running, signum, lambda index, job: collect(index, job, final=True, passed_on=signum))
        raise
    return answers


def _stop(running: dict, signum: int, collect: Callable) -> None:
    """Pass ``signum`` on to every running child and collect their answers (kill after STOP_GRACE_S)."""
    for job in running.values():
        if job.process.exitcode is None:
            try:
                os.kill(job.process.pid, signum)
            except OSError:
                pass
    deadline = time.monotonic() + STOP_GRACE_S
    while running and time.monotonic() < deadline:
        handles = [job.reader for job in running.values()] + [job.process.sentinel for job in running.values()
                                                              if not _orphaned(job)]
        try:
            wait(handles, timeout=0.5)
        except KeyboardInterrupt:         # a second signal: stop waiting
            break
        for index, job in list(running.items()):
            try:
                with signals.deferred():
                    collect(index, job)
            except KeyboardInterrupt:     # a second signal: stop waiting
                deadline = 0
                break
    for index, job in list(running.items()):
        job.process.kill()
        _kill_orphan(job)
        job.process.join()
        collect(index, job)
