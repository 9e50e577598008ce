"""Live view of a running flight: ``run ... --live``.

Called from the master's ``on_step`` hook with ``(t, master)``; reads the rows recorded so far
(``master.recorder``) and shows, at most a few times per wall-clock second, the position, the
rotor forces and ||p~||:

* :class:`WindowView`, a matplotlib window with the 3-D view of ``orchestrator.views.animate.Scene``
  (body frame, force bars, desired point, trail), where an interactive backend and a display
  exist, redrawn four times a second or, when redrawing is slow, so that it takes at most a
  fifth of the wall time;
* :class:`TerminalView` otherwise: one status line on stderr, rewritten in place on a terminal
  (a new line every second when stderr is not a terminal, e.g. a log file).

``open_live_view`` chooses. The time spent drawing counts against the real-time pacing: a slow
window shows up as overruns.
"""
from __future__ import annotations

import os
import sys
import time

import numpy as np

from .animate import Scene, track_from_results
from ..results.recorder import Results

NON_INTERACTIVE = {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"}


def display_available() -> bool:
    """True if matplotlib can open a window.

    That needs a display (on Linux, ``$DISPLAY`` or ``$WAYLAND_DISPLAY``) and an interactive
    backend (not Agg, e.g. not ``MPLBACKEND=Agg``).

    Returns
    -------
    bool
    """
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False
    requested = os.environ.get("MPLBACKEND", "").lower()
    if requested in NON_INTERACTIVE:
        return False
    try:
        import matplotlib.pyplot as plt

        backend = plt.get_backend().lower()
    except Exception:
        return False
    if backend.startswith("module://"):
        return "inline" not in backend
    try:
        from matplotlib.backends import BackendFilter, backend_registry

        return backend in backend_registry.list_builtin(BackendFilter.INTERACTIVE)
    except ImportError:
        return backend not in NON_INTERACTIVE


def _latest(master, rows: int | None = 1) -> Results | None:
    """The last ``rows`` recorded rows (all with None) of the master, as Results (views, no copy)."""
    rec = master.recorder
    if rec.n == 0:
        return None
    time, data = rec.tail(rows)
    return Results(time, rec.columns, data)


class TerminalView:
    """A status line: time, position, rotor forces, ||p~|| and the overruns so far.

    Parameters
    ----------
    system : System
        The running system (its parameters and stop time).
    pacer : Pacer or None
        For the overrun count.
    stream : file, optional
        Default ``sys.stderr``.
    interval : float, optional
        Wall-clock seconds between updates (default: 0.2 on a terminal, 1.0 otherwise).
    """

    terminal = True

    def __init__(self, system, pacer=None, *, stream=None, interval: float | None = None):
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval = interval if interval is not None else (0.2 if self.tty else 1.0)
        self.parameters = system.parameter_values
        self.stop_time = system.experiment.stop_time
        self.half_step = 0.5 * system.experiment.step
        self.pacer = pacer
        self.next_wall = 0.0
        self.lines = 0
        self.last = ""

    def line(self, t: float, master) -> str | None:
        """The status line for the last recorded row.

        Parameters
        ----------
        t : float
            The current simulated time [s].
        master : orchestrator.master.runner.Master
            The running master (its recorder).

        Returns
        -------
        str or None
            Time, position, rotor forces (when recorded), ||p~|| and the overruns so far; None before
            the first row is recorded.
        """
        results = _latest(master)
        if results is None:
            return None
        state = track_from_results(results, parameters=self.parameters).at(float(results.time[-1]))
        p = state["p"]
        text = f"t = {t:7.2f}/{self.stop_time:g} s  p = ({p[0]:+.3f}, {p[1]:+.3f}, {p[2]:+.3f}) m"
        if state["forces"] is not None:
            text += "  f = " + " ".join(f"{f:.3f}" for f in state["forces"]) + " N"
        text += "  ||p~|| = " + ("n/a" if state["error"] is None else f"{state['error']:.4f} m")
        if self.pacer is not None:
            text += f"  late {self.pacer.overruns}"
        return text

    def update(self, t: float, master) -> None:
        """Write the status line, at most every ``interval`` s of wall time and always at the stop time.

        On a terminal the line is rewritten in place, otherwise a new line is written.

        Parameters
        ----------
        t : float
            The current simulated time [s].
        master : orchestrator.master.runner.Master
            The running master.
        """
        now = time.monotonic()
        final = t >= self.stop_time - self.half_step
        if now < self.next_wall and not final:
            return
        self.next_wall = now + self.interval
        text = self.line(t, master)
        if text is None:
            return
        if self.tty:
            self.stream.write("\r" + text + "\x1b[K")
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
        self.lines += 1
        self.last = text

    def close(self) -> None:
        """End the rewritten status line with a newline (on a terminal, if anything was written)."""
        if self.tty and self.lines:
            self.stream.write("\n")
            self.stream.flush()


class WindowView:
    """A matplotlib window with the 3-D view of the flight so far.

    Redrawn every ``interval`` s of wall time, or less often when a redraw is slow: the next one
    comes at least ``DRAW_SHARE**-1`` times the last redraw's duration later, so that drawing takes at
    most about ``DRAW_SHARE`` of the wall time. The window opens (non-blocking) when the view is
    made.

    Parameters
    ----------
    system : orchestrator.system.System
        The running system (its name, parameters, step and stop time).
    pacer : orchestrator.views.realtime.Pacer, optional
        For the overrun count shown with the clock.
    interval : float, optional
        Wall-clock seconds between redraws when drawing is fast (default 0.25).
    """

    terminal = False
    DRAW_SHARE = 0.2

    def __init__(self, system, pacer=None, *, interval: float = 0.25):
        import matplotlib.pyplot as plt

        self.plt = plt
        self.system = system
        self.parameters = system.parameter_values
        self.pacer = pacer
        self.interval = interval
        self.stop_time = system.experiment.stop_time
        self.half_step = 0.5 * system.experiment.step
        self.fig = plt.figure(figsize=(6.4, 4.8))
        self.fig.canvas.manager.set_window_title(f"{system.name} (live)")
        self.scene: Scene | None = None
        self.closed = False
        self.next_wall = 0.0
        plt.show(block=False)

    def update(self, t: float, master) -> None:
        """Redraw if the next redraw is due (``interval``, ``DRAW_SHARE``) or the stop time is reached.

        Parameters
        ----------
        t : float
            The current simulated time [s].
        master : orchestrator.master.runner.Master
            The running master.
        """
        if self.closed:
            return
        now = time.monotonic()
        final = t >= self.stop_time - self.half_step
        if now < self.next_wall and not final:
            return
        self.draw(t, master)
        done = time.monotonic()
        spent = done - now
        self.next_wall = done + max(self.interval - spent, spent * (1.0 / self.DRAW_SHARE - 1.0))

    def draw(self, t: float, master) -> None:
        """Redraw the window with the rows recorded so far.

        If the user has closed the window, the view marks itself closed and the flight goes on
        without it.

        Parameters
        ----------
        t : float
            The current simulated time [s].
        master : orchestrator.master.runner.Master
            The running master (its recorder).
        """
        if not self.plt.fignum_exists(self.fig.number):
            self.closed = True          # the user closed the window: fly on without it
            return
        results = _latest(master, rows=None)
        if results is None:
            return
        track = track_from_results(results, parameters=self.parameters)
        start = float(track.time[0])
        if self.scene is None:
            hover = track.hover_force
            self.scene = Scene(self.fig, [track], t_from=start, t_to=max(t, start), title=f"{self.system.name} (live)",
                               force_range=(min(0.0, float(np.min(track.forces))) if track.forces is not None
                                            else 0.0, 3.0 * hover))
        self.scene.set_tracks([track], t_from=start, t_to=t)
        self.scene.update(t)
        if self.pacer is not None:
            self.scene.clock.set_text(f"t = {t:8.3f} s  late {self.pacer.overruns}")
        self.fig.canvas.draw()
        self.fig.canvas.flush_events()

    def close(self) -> None:
        """Leave the window up until the user closes it (stdin a terminal), else close it."""
        if self.closed or not self.plt.fignum_exists(self.fig.number):
            return
        if sys.stdin is not None and sys.stdin.isatty():
            print("live view: close the window to finish", file=sys.stderr)
            self.plt.show()
        else:
            self.plt.close(self.fig)


def open_live_view(system, pacer=None):
    """The live view for this machine.

    Parameters
    ----------
    system : orchestrator.system.System
        The running system.
    pacer : orchestrator.views.realtime.Pacer, optional
        For the overrun count.

    Returns
    -------
    WindowView or TerminalView
        A WindowView where a display and an interactive matplotlib backend exist (``display_available``)
        and the window opens, else a TerminalView (with a note on stderr when the window failed to open).
    """
    if display_available():
        try:
            return WindowView(system, pacer)
        except Exception as exc:      # a broken GUI toolkit: fall back, do not fail the run
            print(f"note: cannot open the live window ({exc}); showing the flight in the terminal",
                  file=sys.stderr)
    return TerminalView(system, pacer)
