"""Real-time pacing of a co-simulation: ``run ... --realtime [--speed X]``.

A :class:`Pacer` is called at every communication point ``t_k`` of the master (through
``Master``'s ``on_step`` hook, right after the recording). The first call fixes the origin
``(t_0, wall_0)``; every call then sleeps until the monotonic clock reads

    wall_k = wall_0 + (t_k - t_0) / speed

so the simulation advances ``speed`` simulated seconds per wall-clock second. The schedule is
absolute: a step that was slow is not forgiven, the following steps run without sleeping
until the schedule is caught up. A communication point reached after its ``wall_k`` (by more
than ``tolerance`` seconds) is an *overrun*; :meth:`Pacer.report` counts them and gives the
largest lateness, for ``metrics.json["realtime"]``.
"""
from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Callable


class Pacer:
    """Sleeps so that simulated time advances ``speed`` times as fast as the wall clock.

    Parameters
    ----------
    speed : float
        Simulated seconds per wall-clock second (1 = real time, 2 = twice as fast); > 0, finite.
    tolerance : float, optional
        Lateness [s] up to which a communication point does not count as an overrun (default 0).
    clock, sleep : callable, optional
        The monotonic clock [s] and the sleep function (``time.monotonic``, ``time.sleep``);
        replaceable for tests.

    Attributes
    ----------
    points : int
        Communication points paced so far (``n_steps + 1`` for a whole run).
    overruns : int
        Points reached later than their scheduled wall time (plus ``tolerance``).
    max_lateness : float
        Largest lateness [s] of any point (0 if none was late).
    slept : float
        Total time [s] asked of ``sleep``.
    """

    def __init__(self, speed: float = 1.0, *, tolerance: float = 0.0,
                 clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep):
        speed = float(speed)
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"the real-time speed must be a positive finite number, got {speed:g}")
        if not (math.isfinite(tolerance) and tolerance >= 0):
            raise ValueError(f"the overrun tolerance must be >= 0 s, got {tolerance:g}")
        self.speed = speed
        self.tolerance = float(tolerance)
        self.clock, self.sleep = clock, sleep
        self.t0: float | None = None
        self.wall0 = 0.0
        self.points = 0
        self.overruns = 0
        self.max_lateness = 0.0
        self.slept = 0.0
        self.last_lateness = 0.0
        self.t_last: float | None = None
        self.wall_last = 0.0

    def target(self, t: float) -> float:
        """Scheduled wall-clock time of simulated time ``t``.

        Parameters
        ----------
        t : float
            Simulated time [s]; the origin must have been fixed by a first call of the pacer.

        Returns
        -------
        float
            ``wall_0 + (t - t_0) / speed`` [s, on ``clock``].
        """
        return self.wall0 + (t - self.t0) / self.speed

    def __call__(self, t: float, master=None) -> float:
        """Pace simulated time ``t`` [s]: sleep until its scheduled wall time. Returns the lateness [s]
        (0 when the point was on time). ``master`` is ignored (the signature of Master's ``on_step``)."""
        now = self.clock()
        self.points += 1
        if self.t0 is None:
            self.t0, self.wall0 = float(t), now
        self.t_last = float(t)
        wait = self.target(t) - now
        if wait > 0:
            self.sleep(wait)
            self.slept += wait
            lateness = 0.0
        else:
            lateness = -wait
            if lateness > self.tolerance:
                self.overruns += 1
            self.max_lateness = max(self.max_lateness, lateness)
        self.last_lateness = lateness
        self.wall_last = self.clock()
        return lateness

    def report(self) -> dict:
        """The pacing figures, as ``metrics.json["realtime"]`` holds them.

        Returns
        -------
        dict
            ``speed``, ``paced_points``, ``overruns``, ``overrun_fraction``, ``max_lateness_s``,
            ``final_lateness_s``, ``simulated_time_s``, ``paced_wall_time_s``, ``achieved_speed``
            (None before any wall time passed), ``slept_s`` and the tolerance and clock used.
        """
        simulated = (self.t_last - self.t0) if self.t0 is not None else 0.0
        wall = (self.wall_last - self.wall0) if self.t0 is not None else 0.0
        return {
            "speed": self.speed,
            "clock": "time.monotonic",
            "paced_points": self.points,
            "overruns": self.overruns,
            "overrun_fraction": self.overruns / self.points if self.points else 0.0,
            "overrun_tolerance_s": self.tolerance,
            "max_lateness_s": self.max_lateness,
            "final_lateness_s": self.last_lateness,
            "simulated_time_s": simulated,
            "paced_wall_time_s": wall,
            "achieved_speed": simulated / wall if wall > 0 else None,
            "slept_s": self.slept,
        }

    def summary(self) -> str:
        """One line for the screen: late points, the largest lateness and the achieved speed.

        Returns
        -------
        str
        """
        r = self.report()
        achieved = f", achieved x{r['achieved_speed']:.3g}" if r["achieved_speed"] else ""
        return (f"real time x{self.speed:g}: {self.overruns} of {self.points} communication points late"
                f" (max {1e3 * self.max_lateness:.3g} ms){achieved}")


def add_to_metrics(run_dir: str | Path, key: str, value) -> Path:
    """Set ``metrics[key] = value`` in the run's metrics.json, replacing the file atomically.

    The file is read (an absent one counts as ``{}``), updated, written to a temporary file and
    renamed into place with ``os.replace``.

    Parameters
    ----------
    run_dir : str or pathlib.Path
        The run folder holding metrics.json.
    key : str
        The top-level key to set.
    value : object
        Its JSON-serialisable value (NaN and infinities are refused).

    Returns
    -------
    pathlib.Path
        The path of metrics.json.
    """
    path = Path(run_dir) / "metrics.json"
    metrics = json.loads(path.read_text()) if path.is_file() else {}
    metrics[key] = value
    partial = path.with_name(f".{path.name}.partial")
    with open(partial, "w") as f:
        json.dump(metrics, f, indent=2, allow_nan=False)
        f.write("\n")
    os.replace(partial, path)
    return path
