"""Figures of merit of one run, computed from its recorded outputs.

``compute(results)`` takes anything with ``.time`` (1-D array [s]), ``.columns`` (the column
names, ``<instance>.<variable>`` as in results.csv) and ``results[column]`` (a 1-D array), e.g.
``orchestrator.results.recorder.Results`` (of a run, read back from a run folder, or of the
monolithic reference) or ``orchestrator.views.plots.read_results(path)``; a plain mapping ``{"time": ..., "plant.x": ...}`` also
works. It computes every metric whose columns are present and returns a JSON-serialisable dict
(floats, lists, strings, ``None``). A metric that cannot be computed is ``None`` and the reason
is appended to ``metrics["notes"]``; no NaN or inf is ever returned.

Keys (units in brackets):

* run: ``samples``, ``t_start``, ``t_end`` [s], ``stop_time`` [s] (the argument, or ``t_end``),
  ``completed`` (the samples reach ``stop_time``).
* position error ``||p~|| = ||p_d - p||`` [m] (the paper's tracking error p~ = p_d - p):
  ``position_error_source``; ``rms_position_error`` (whole run), ``max_position_error``,
  ``final_position_error`` (last sample), ``rms_window`` [a, b] [s] and
  ``rms_position_error_window`` (RMS over the samples with a <= t <= b). RMS is the root of the
  sample mean of ``||p~||^2`` (the recorder samples uniformly).
  Source: ``controller.ex/ey/ez`` when present; ``trajectory.x_d - plant.x`` (etc.) when the
  controller's errors are absent **or a ``sensor`` instance is in the run** (then the
  controller sees the measured position, and its error contains the sensor noise).
  Default window: ``[min(100, T/3), T]`` for ideal runs (the reference values of the ideal
  flight of the paper's Section 5 use [100, 300] s), ``[min(50, T/3), T]`` for practical runs
  (any ``saturation``, ``lag``, ``wind`` or ``sensor`` column; the practical reference values
  of Section 6 use [50, 300] s), with ``T = stop_time``.
* rotor forces [N]: ``max_force``/``min_force`` (commanded, ``controller.f1..f4``), and
  ``max_force_<instance>``/``min_force_<instance>`` for every instance with ``f1..f4`` columns
  (controller, saturation, lag, wind, plant). ``plant_force_source`` names the forces that act
  on the plant: the last present of controller -> saturation -> lag -> wind (the Fig. 8 chain),
  or ``plant.f1..f4`` if recorded.
* saturation: ``saturated_fraction_any`` (fraction of time with at least one commanded force
  outside [f_min, f_max]), ``saturated_fraction_rotor`` (list, per rotor f1..f4) and
  ``saturated_fraction_per_rotor`` (their mean; the "per rotor" figure of the Section 6
  reference values). Time-weighted with
  ``numpy.gradient(time)``.
* attitude and thrust: ``max_abs_phi``, ``max_abs_theta`` [rad] (plant); ``min_thrust``,
  ``max_thrust`` [N] (T = f1 + f2 + f3 + f4, eq. (5), of the forces acting on the plant);
  ``min_mu1`` [N] (controller).
* time scales of the Section 5 epsilon grid (Figs. 4-6, eqs. (69)-(70)), defined as follows:
  ``t5`` [s]: time after which ``||p~||`` stays < 0.05 m;
  ``lambda_y``, ``lambda_z``, ``lambda_x`` [1/s]: minus the slope of a least-squares fit of
  ``log ||.||`` against t, over the samples after the peak whose value lies between 1e-4 and 1e-1
  of the peak (``None`` if the norm never falls to 1e-4 of its peak);
  ``t1pct_y``, ``t1pct_z``, ``t1pct_x`` [s]: time after which the norm stays below 1 % of its
  peak. The norms are the controller's ``y_norm``, ``z_norm``, ``x_norm`` (the norms of the
  fast states y, the medium states z and the slow states x of the paper's Section 4). "Time after
  which it stays below" is the time of the first sample of the final run of samples below the
  threshold (resolution: the output interval; with 10 ms samples the monolithic reference
  reproduces the time-scale table of README/docs to its printed digits); ``None`` if the last
  sample is not below it.
* high-frequency content of the commanded forces (issue 4): ``force_hf_fraction`` = power of the
  linearly detrended ``controller.f1..f4`` above ``force_hf_cutoff`` (5 Hz) divided by their
  total power, from ``scipy.signal.welch`` PSDs summed over the rotors; ``force_hf_power`` [N^2]
  the power above the cutoff (per rotor, mean over rotors). Computed over the RMS window (the
  steady flight, not the initial transient), with segments of about 4 s (0.25 Hz resolution).

``decay_table(rows)`` renders the time scales as a Markdown table from ``(eps1, eps2, metrics)`` rows.
"""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from scipy.signal import welch

from ..core.names import FORCE_CHAIN, FORCES, PRACTICAL_INSTANCES

F_MIN = 0.0          # N, the saturation limits of the paper's Section 6 (Fig. 8)
F_MAX = 1.0          # N
HF_CUTOFF = 5.0      # Hz
T5_THRESHOLD = 0.05  # m, the t5 threshold of the time scales
FIT_BAND = (1e-4, 1e-1)   # fraction of the peak, the decay-rate fit
SETTLE_FRACTION = 0.01    # "1 % of its peak", the t1% time scales



class _Columns:
    """Uniform read access to a results object; every lookup checks the column exists."""

    def __init__(self, results):
        if hasattr(results, "time"):
            self.time = np.asarray(results.time, float)
            names = getattr(results, "columns", None)
            if names is None:
                raise TypeError("results must provide .columns (the list of column names)")
            self.names = set(names)
            self._get = results.__getitem__
        elif isinstance(results, Mapping):
            self.time = np.asarray(results["time"], float)
            self.names = set(results) - {"time"}
            self._get = results.__getitem__
        else:
            raise TypeError("results must have .time, .columns and [column], or be a mapping")
        if self.time.ndim != 1:
            raise ValueError("results.time must be one-dimensional")

    def has(self, *columns: str) -> bool:
        return all(c in self.names for c in columns)

    def __getitem__(self, column: str) -> np.ndarray:
        if column not in self.names:
            raise KeyError(column)
        return np.asarray(self._get(column), float)

    def instances(self) -> set[str]:
        return {c.split(".", 1)[0] for c in self.names if "." in c}


class _Report:
    """Collects metric values, turning anything non-finite into None with a note."""

    def __init__(self):
        self.values: dict = {}
        self.notes: list[str] = []

    def note(self, text: str) -> None:
        if text not in self.notes:
            self.notes.append(text)

    def set(self, key: str, value, reason: str = "") -> None:
        if value is None:
            self.values[key] = None
            if reason:
                self.note(f"{key}: {reason}")
            return
        if isinstance(value, (list, tuple)):
            items = [float(v) for v in value]
            if not all(math.isfinite(v) for v in items):
                self.values[key] = None
                self.note(f"{key}: not finite ({reason or 'non-finite samples'})")
                return
            self.values[key] = items
            return
        value = float(value)
        if not math.isfinite(value):
            self.values[key] = None
            self.note(f"{key}: not finite ({reason or 'non-finite samples'})")
        else:
            self.values[key] = value


def _finite_rows(report: _Report, label: str, *arrays: np.ndarray) -> np.ndarray:
    """Boolean mask of the samples where every array is finite; notes how many were dropped."""
    mask = np.ones(len(arrays[0]), bool)
    for array in arrays:
        mask &= np.isfinite(array)
    dropped = int(mask.size - mask.sum())
    if dropped:
        report.note(f"{label}: {dropped} non-finite samples ignored")
    return mask


def time_stays_below(time: np.ndarray, values: np.ndarray, threshold: float) -> float | None:
    """Time of the first sample from which ``values`` stays ``< threshold`` to the end [s].

    Parameters
    ----------
    time : numpy.ndarray
        The sample times [s].
    values : numpy.ndarray
        The samples, same length.
    threshold : float
        The bound (strict: a sample equal to it is not below).

    Returns
    -------
    float or None
        None if the last sample is not below the threshold; ``time[0]`` if every sample is.
    """
    above = np.flatnonzero(~(values < threshold))
    if above.size == 0:
        return float(time[0])
    last = above[-1]
    if last == values.size - 1:
        return None
    return float(time[last + 1])


def decay_rate(time: np.ndarray, values: np.ndarray, band=FIT_BAND) -> tuple[float | None, str]:
    """Exponential decay rate [1/s] of a norm: minus the slope of a log-linear least-squares fit.

    Uses the samples at or after the peak with ``band[0]*peak <= v <= band[1]*peak``; the norm
    must fall to ``band[0]*peak`` after the peak, and at least three samples must lie in the band.

    Parameters
    ----------
    time : numpy.ndarray
        The sample times [s].
    values : numpy.ndarray
        The norm's samples (finite), same length.
    band : tuple of float, optional
        The fit band as fractions of the peak (default ``FIT_BAND``, 1e-4 to 1e-1).

    Returns
    -------
    rate : float or None
        The decay rate [1/s], or None if it cannot be fitted.
    reason : str
        Why not (empty when ``rate`` is a number).
    """
    if values.size == 0:
        return None, "no samples"
    i_peak = int(np.argmax(values))
    peak = float(values[i_peak])
    if not peak > 0.0:
        return None, "the norm is zero throughout"
    tail_t, tail_v = time[i_peak:], values[i_peak:]
    if not np.any(tail_v <= band[0] * peak):
        return None, (f"the norm never falls to {band[0]:g} of its peak {peak:.3g} "
                      f"(min after the peak {tail_v.min() / peak:.2g} of it)")
    in_band = (tail_v >= band[0] * peak) & (tail_v <= band[1] * peak)
    if np.count_nonzero(in_band) < 3:
        return None, f"fewer than 3 samples between {band[0]:g} and {band[1]:g} of the peak"
    slope = np.polyfit(tail_t[in_band], np.log(tail_v[in_band]), 1)[0]
    return float(-slope), ""


def default_window(stop_time: float, practical: bool) -> tuple[float, float]:
    """The default RMS window [s]: ``[min(50, T/3), T]`` for practical runs, ``[min(100, T/3), T]`` otherwise.

    Parameters
    ----------
    stop_time : float
        The run's stop time T [s].
    practical : bool
        True for a run with any Figure 8 disturbance block (saturation, lag, wind, sensor).

    Returns
    -------
    tuple of float
        ``(a, b)`` [s].
    """
    start = 50.0 if practical else 100.0
    return (min(start, stop_time / 3.0), stop_time)


def _position_error(cols: _Columns, report: _Report) -> np.ndarray | None:
    true_error = all(cols.has(f"plant.{a}", f"trajectory.{a}_d") for a in "xyz")
    controller_error = cols.has("controller.ex", "controller.ey", "controller.ez")
    if controller_error and not ("sensor" in cols.instances() and true_error):
        report.values["position_error_source"] = "controller.ex/ey/ez"
        parts = [cols[f"controller.e{a}"] for a in "xyz"]
    elif true_error:
        report.values["position_error_source"] = "trajectory.{x,y,z}_d - plant.{x,y,z}"
        parts = [cols[f"trajectory.{a}_d"] - cols[f"plant.{a}"] for a in "xyz"]
    else:
        report.values["position_error_source"] = None
        return None
    return np.sqrt(parts[0] ** 2 + parts[1] ** 2 + parts[2] ** 2)


def _forces(cols: _Columns, instance: str) -> np.ndarray | None:
    names = [f"{instance}.{f}" for f in FORCES]
    if not cols.has(*names):
        return None
    return np.column_stack([cols[n] for n in names])


def _hf_power(time, forces, cutoff, report) -> tuple[float | None, float | None, str]:
    """Fraction of the power of the detrended forces above ``cutoff`` Hz, and that power [N^2]."""
    if time.size < 16:
        return None, None, "fewer than 16 samples in the window"
    dt = np.diff(time)
    step = float(np.median(dt))
    if not step > 0:
        return None, None, "time does not increase"
    if np.max(np.abs(dt - step)) > 1e-6 * step + 1e-12:
        uniform = np.arange(time[0], time[-1] + 0.5 * step, step)
        forces = np.column_stack([np.interp(uniform, time, forces[:, k]) for k in range(forces.shape[1])])
        report.note("force_hf_fraction: non-uniform samples interpolated onto a uniform grid")
    fs = 1.0 / step
    if fs / 2.0 <= cutoff:
        return None, None, f"Nyquist frequency {fs / 2:g} Hz is not above the cutoff {cutoff:g} Hz"
    nperseg = min(forces.shape[0], 1 << int(math.ceil(math.log2(4.0 * fs))))
    freq, psd = welch(forces, fs=fs, nperseg=nperseg, detrend="linear", axis=0)
    df = freq[1] - freq[0]
    total = float(psd.sum()) * df
    high = float(psd[freq > cutoff].sum()) * df
    if not total > 0:
        return None, None, "the detrended forces have zero power"
    return high / total, high / forces.shape[1], ""


def register_domain_metrics() -> None:
    """Add ``domain_metrics`` to the metrics.json of every run of this process from now on.

    The master knows nothing of the quadrotor: the callers that fly it register these metrics
    (the public API ``orchestrator.run``, the command line, a sweep's point in its worker, an
    isolated flight in its child, the cross-tool check, the monolithic reference). Registering
    twice is registering once.
    """
    from ..results.recorder import register_metrics_hook

    register_metrics_hook(domain_metrics)


def domain_metrics(results, system) -> dict:
    """The quadrotor's metrics hook (``recorder.register_metrics_hook``): ``compute``.

    Parameters
    ----------
    results : Results
        The run's recorded outputs.
    system : System
        The system run; its intended stop time tells a run that stopped early.

    Returns
    -------
    dict
        ``compute(results, stop_time=system.experiment.stop_time)``.
    """
    return compute(results, stop_time=system.experiment.stop_time)


def compute(results, stop_time: float | None = None, *, window: tuple[float, float] | None = None,
            f_min: float = F_MIN, f_max: float = F_MAX, hf_cutoff: float = HF_CUTOFF) -> dict:
    """Metrics of one run (see the module docstring for every key, definition and unit).

    Parameters
    ----------
    results : object or mapping
        Recorded outputs: anything with ``.time``, ``.columns`` and ``[column]``, or a mapping
        ``{"time": ..., "<instance>.<variable>": ...}``.
    stop_time : float, optional
        The run's intended stop time [s]; a run that ended early (``t_end < stop_time``) has
        ``completed = False`` and its default window refers to this T. Default: the last sample time.
    window : tuple of float, optional
        RMS window ``(a, b)`` [s]; default ``default_window(T, practical)``.
    f_min, f_max : float, optional
        Saturation limits of the commanded forces [N] for the saturated fractions (default 0 and
        1 N, the paper's).
    hf_cutoff : float, optional
        Cutoff frequency of the force spectral metric [Hz] (default 5 Hz).

    Returns
    -------
    dict
        JSON-serialisable metrics: floats, lists, strings, booleans and None (never NaN or
        infinity), with ``notes`` (list of str) saying why any metric is None.

    Raises
    ------
    TypeError
        If ``results`` is neither a results object (with ``.columns``) nor a mapping.
    ValueError
        If its time is not one-dimensional.
    """
    cols = _Columns(results)
    report = _Report()
    time = cols.time
    n = int(time.size)
    report.values["samples"] = n
    if n == 0:
        report.note("no samples recorded")
        report.values["notes"] = report.notes
        return report.values
    report.set("t_start", time[0])
    report.set("t_end", time[-1])
    T = float(time[-1]) if stop_time is None else float(stop_time)
    report.set("stop_time", T)
    spacing = float(np.median(np.diff(time))) if n > 1 else 0.0
    report.values["completed"] = bool(time[-1] >= T - 0.5 * spacing - 1e-9)
    if not report.values["completed"]:
        report.note(f"the run ended at t = {time[-1]:.6g} s, before the stop time {T:g} s")
    practical = bool(cols.instances() & set(PRACTICAL_INSTANCES))
    report.values["practical"] = practical
    a, b = window if window is not None else default_window(T, practical)
    report.set("rms_window", [a, b])
    in_window = (time >= a - 1e-9) & (time <= b + 1e-9)

    # position error
    error = _position_error(cols, report)
    keys = ("rms_position_error", "max_position_error", "final_position_error",
            "rms_position_error_window", "t5")
    if error is None:
        for key in keys:
            report.set(key, None, "no controller.ex/ey/ez nor plant.x..z with trajectory.x_d..z_d columns")
    else:
        ok = _finite_rows(report, "position error", error)
        e = error[ok]
        if e.size == 0:
            for key in keys:
                report.set(key, None, "no finite position error samples")
        else:
            report.set("rms_position_error", np.sqrt(np.mean(e ** 2)))
            report.set("max_position_error", e.max())
            report.set("final_position_error", error[-1], "last sample not finite")
            w = error[ok & in_window]
            if w.size:
                report.set("rms_position_error_window", np.sqrt(np.mean(w ** 2)))
            else:
                report.set("rms_position_error_window", None,
                           f"no samples in the window [{a:g}, {b:g}] s (run ended at {time[-1]:.6g} s)")
            report.set("t5", time_stays_below(time[ok], e, T5_THRESHOLD),
                       f"||p~|| is not below {T5_THRESHOLD} m at the end of the run")

    # rotor forces along the chain
    stages = {}
    for instance in FORCE_CHAIN + ("plant",):
        f = _forces(cols, instance)
        if f is None:
            continue
        stages[instance] = f
        ok = _finite_rows(report, f"{instance} forces", *f.T)
        if not ok.any():
            report.set(f"max_force_{instance}", None, "no finite samples")
            report.set(f"min_force_{instance}", None, "no finite samples")
            continue
        report.set(f"max_force_{instance}", f[ok].max())
        report.set(f"min_force_{instance}", f[ok].min())
    command = stages.get("controller")
    if command is None:
        for key in ("max_force", "min_force", "saturated_fraction_any", "saturated_fraction_per_rotor",
                    "saturated_fraction_rotor", "force_hf_fraction", "force_hf_power"):
            report.set(key, None, "no controller.f1..f4 columns")
    else:
        report.set("max_force", report.values.get("max_force_controller"))
        report.set("min_force", report.values.get("min_force_controller"))
        ok = _finite_rows(report, "commanded forces", *command.T)
        weight = np.gradient(time) if n > 1 else np.ones(1)
        weight = np.where(ok, weight, 0.0)
        total = weight.sum()
        outside = ~((command >= f_min) & (command <= f_max))
        if total > 0:
            per_rotor = [(weight * outside[:, k]).sum() / total for k in range(4)]
            report.set("saturated_fraction_any", (weight * outside.any(axis=1)).sum() / total)
            report.set("saturated_fraction_rotor", per_rotor)
            report.set("saturated_fraction_per_rotor", float(np.mean(per_rotor)))
        else:
            for key in ("saturated_fraction_any", "saturated_fraction_rotor", "saturated_fraction_per_rotor"):
                report.set(key, None, "fewer than two finite samples")
        sel = ok & in_window
        fraction, power, reason = _hf_power(time[sel], command[sel], hf_cutoff, report)
        report.set("force_hf_fraction", fraction, reason)
        report.set("force_hf_power", power, reason)
    report.set("force_hf_cutoff", hf_cutoff)
    report.set("f_min", f_min)
    report.set("f_max", f_max)

    # thrust of the forces acting on the plant
    source = next((s for s in ("plant",) + FORCE_CHAIN[::-1] if s in stages), None)
    report.values["plant_force_source"] = None if source is None else f"{source}.f1..f4"
    if source is None:
        report.set("min_thrust", None, "no rotor force columns")
        report.set("max_thrust", None, "no rotor force columns")
    else:
        thrust = stages[source].sum(axis=1)
        ok = _finite_rows(report, "thrust", thrust)
        report.set("min_thrust", thrust[ok].min() if ok.any() else None, "no finite samples")
        report.set("max_thrust", thrust[ok].max() if ok.any() else None, "no finite samples")

    for key, column in (("max_abs_phi", "plant.phi"), ("max_abs_theta", "plant.theta")):
        if cols.has(column):
            v = cols[column]
            ok = _finite_rows(report, column, v)
            report.set(key, np.abs(v[ok]).max() if ok.any() else None, "no finite samples")
        else:
            report.set(key, None, f"no {column} column")
    if cols.has("controller.mu1"):
        v = cols["controller.mu1"]
        ok = _finite_rows(report, "controller.mu1", v)
        report.set("min_mu1", v[ok].min() if ok.any() else None, "no finite samples")
    else:
        report.set("min_mu1", None, "no controller.mu1 column")

    # time scales (t1%, decay rates)
    for name in ("y", "z", "x"):
        column = f"controller.{name}_norm"
        if not cols.has(column):
            report.set(f"lambda_{name}", None, f"no {column} column")
            report.set(f"t1pct_{name}", None, f"no {column} column")
            continue
        v = cols[column]
        ok = _finite_rows(report, column, v)
        t, v = time[ok], v[ok]
        rate, reason = decay_rate(t, v)
        report.set(f"lambda_{name}", rate, reason)
        peak = v.max() if v.size else float("nan")
        report.set(f"t1pct_{name}", time_stays_below(t, v, SETTLE_FRACTION * peak) if v.size else None,
                   f"||{name}|| is not below 1 % of its peak at the end of the run")

    report.values["notes"] = report.notes
    return report.values


def _cell(value, digits: int) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _eps(value: float) -> str:
    return f"{value:.1f}" if round(value, 1) == value else f"{value:g}"


DECAY_COLUMNS = (("t5", "t5 [s]", 2), ("lambda_y", "λ_y", 2), ("lambda_z", "λ_z", 2), ("lambda_x", "λ_x", 3),
                 ("t1pct_y", "t1%_y", 2), ("t1pct_z", "t1%_z", 2), ("t1pct_x", "t1%_x", 2))


def decay_table(rows) -> str:
    """Markdown table of the time scales (t5, decay rates, t1%) from ``[(eps1, eps2, metrics), ...]``.

    Rows are printed in the given order; a missing or None metric prints as "–".

    Parameters
    ----------
    rows : iterable of tuple
        ``(eps1, eps2, metrics)`` per point, ``metrics`` a dict of ``compute``.

    Returns
    -------
    str
        The table, λ in 1/s, times in s.
    """
    header = "| ε1, ε2 | " + " | ".join(title for _, title, _ in DECAY_COLUMNS) + " |"
    lines = [header, "|" + "---|" * (len(DECAY_COLUMNS) + 1)]
    for eps1, eps2, metrics in rows:
        cells = [_cell(metrics.get(key), digits) for key, _, digits in DECAY_COLUMNS]
        lines.append(f"| {_eps(eps1)},{_eps(eps2)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
