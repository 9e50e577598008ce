"""The recorded flights an animation draws: reading run folders into ``Track`` objects, and the
rigid-body geometry of a frame (rotor points, force bars, saturation levels, frame times).

``orchestrator.views.animate`` draws and writes them; its module docstring describes what is drawn.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadmodel.parameters import GRAVITY, PLANT, SATURATION
from quadmodel.rotation import rotation_matrix as _rotation_rows

from ..core.names import CONTROLLER, FORCE_CHAIN, FORCES, PLANT as PLANT_INSTANCE
from ..results.recorder import Results
from ..core.status import RunStatus
from ..results.store import read_results as read_store, results_file

__all__ = ["RESULT_FILES", "ROTOR_DIRECTIONS", "NEAR_LIMIT", "AT_LIMIT", "AnimationError", "read_results",
           "read_metrics", "Track", "track_from_results", "load_track", "fleet_labels", "rotation_matrix",
           "rotor_points", "force_bars", "saturation_level", "frame_times"]

RESULT_FILES = ("results.parquet", "results.csv")


ROTOR_DIRECTIONS = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


NEAR_LIMIT = 0.05               # "near a limit": within this fraction of f_max - f_min


AT_LIMIT = 1e-9                 # "at a limit": within this fraction of the range (or beyond)



class AnimationError(Exception):
    """A user mistake (missing folder or column, bad time window, no ffmpeg): one line, no traceback."""


# --------------------------------------------------------------------------- reading

def read_results(run_dir: str | Path) -> Results:
    """The recorded results of a run folder, with its metrics.json.

    ``results.parquet`` is read when present, else ``results.csv`` (``store.read_results``,
    the reader every other command uses). Both hold a ``time`` column and
    ``<instance>.<variable>`` columns.

    Parameters
    ----------
    run_dir : str or os.PathLike
        The run folder.

    Returns
    -------
    Results
        The columns, and the metrics of metrics.json (empty when it is absent).

    Raises
    ------
    AnimationError
        Naming the folder or file, when there is no results file or it cannot be read.
    """
    run = Path(run_dir)
    if not run.is_dir():
        raise AnimationError(f"{run}: no such run folder")
    found = results_file(run)
    if found is None:
        raise AnimationError(f"{run} holds no results.csv (nor results.parquet); give a folder written by 'run'")
    try:
        time, columns, data = read_store(found)
    except (ValueError, OSError) as exc:          # pyarrow's ArrowInvalid is a ValueError
        raise AnimationError(f"{found}: cannot read the results: {exc}") from None
    return Results(time, columns, data, read_metrics(run))


def read_metrics(run: Path) -> dict:
    """The metrics.json of a run folder.

    Parameters
    ----------
    run : pathlib.Path
        The run folder.

    Returns
    -------
    dict
        Its content, empty when the file is absent.

    Raises
    ------
    AnimationError
        The file is not valid JSON.
    """
    path = run / "metrics.json"
    if not path.is_file():
        return {}
    try:
        return json.loads(path.read_text())
    except (ValueError, OSError) as exc:
        raise AnimationError(f"{path}: not valid JSON ({exc})") from None


# --------------------------------------------------------------------------- one flight

@dataclass
class Track:
    """What the animation needs of one flight, as arrays over the recorded samples.

    Attributes
    ----------
    label : str
        Legend label.
    time : numpy.ndarray
        (n,) sample times, s.
    p : numpy.ndarray
        (n, 3) plant position, m.
    eta : numpy.ndarray
        (n, 3) phi, theta, psi, rad.
    forces : numpy.ndarray or None
        (n, 4) the rotor forces acting on the plant, N.
    force_source : str or None
        The instance ``forces`` come from.
    judged : numpy.ndarray or None
        (n, 4) the forces compared with ``limits`` (the saturation instance's output, else the
        commanded ones).
    limits : tuple of float or None
        ``(f_min, f_max)``, N, when the run has a saturation instance.
    p_d : numpy.ndarray or None
        (n, 3) desired position, m.
    l : float
        Arm length, m.
    hover_force : float
        m g / 4, N.
    status : str
        How the run ended (a ``RunStatus`` value, or ``"ended early"`` when non-finite values cut it).
    source : str
        The folder it was read from.
    """

    label: str
    time: np.ndarray
    p: np.ndarray
    eta: np.ndarray
    forces: np.ndarray | None
    force_source: str | None
    judged: np.ndarray | None
    limits: tuple[float, float] | None
    p_d: np.ndarray | None
    l: float
    hover_force: float
    status: str = RunStatus.COMPLETED
    source: str = ""

    @property
    def t_start(self) -> float:
        """First recorded time, s."""
        return float(self.time[0])

    @property
    def t_end(self) -> float:
        """Last recorded time, s."""
        return float(self.time[-1])

    def at(self, t: float) -> dict:
        """The state at a simulated time (linear interpolation; held at the ends).

        Parameters
        ----------
        t : float
            Simulated time, s.

        Returns
        -------
        dict
            ``t``, ``p``, ``eta``, ``forces``, ``judged``, ``p_d`` and ``error`` (||p_d - p||, or None).
        """
        time = self.time
        t = min(max(t, time[0]), time[-1])
        k = int(np.searchsorted(time, t, side="right")) - 1
        k = min(max(k, 0), len(time) - 1)
        if k < len(time) - 1 and time[k + 1] > time[k]:
            w = (t - time[k]) / (time[k + 1] - time[k])
        else:
            w = 0.0

        def blend(a):
            if a is None:
                return None
            return a[k] if w == 0.0 else (1.0 - w) * a[k] + w * a[k + 1]

        state = {"t": t, "p": blend(self.p), "eta": blend(self.eta), "forces": blend(self.forces),
                 "judged": blend(self.judged), "p_d": blend(self.p_d)}
        state["error"] = float(np.linalg.norm(state["p_d"] - state["p"])) if state["p_d"] is not None else None
        return state

    def window(self, t_from: float, t_to: float) -> slice:
        """The sample indices with t_from <= t <= t_to.

        Parameters
        ----------
        t_from, t_to : float
            The time window, s.

        Returns
        -------
        slice
            Into the track's arrays.
        """
        return slice(int(np.searchsorted(self.time, t_from, side="left")),
                     int(np.searchsorted(self.time, t_to, side="right")))


def _parameter(parameters: dict, key: str, default: float) -> float:
    value = parameters.get(key, default)
    try:
        return float(value)
    except (TypeError, ValueError):
        return float(default)


def _forces(results, instance: str) -> np.ndarray | None:
    names = [f"{instance}.{force}" for force in FORCES]
    if all(n in results for n in names):
        return np.column_stack([results[n] for n in names])
    return None


def track_from_results(results, label: str = "", parameters: dict | None = None, source: str = "") -> Track:
    """A Track from recorded results.

    Rows from the first non-finite value on (position, angle, force or desired position: a run
    that broke down) are left out.

    Parameters
    ----------
    results : Results
        Anything with ``.time``, ``.columns``, ``[column]``, ``in`` and optionally ``.metrics``.
    label : str, optional
        Legend label.
    parameters : dict, optional
        ``plant.l``, ``plant.m``, ``plant.g`` and the saturation limits (default:
        ``results.metrics["parameters"]``; the model's defaults for what is absent).
    source : str, optional
        Where the results come from, named in the errors.

    Returns
    -------
    Track
        The flight.

    Raises
    ------
    AnimationError
        A plant position or angle column is missing, or there is no finite sample.
    """
    metrics = getattr(results, "metrics", {}) or {}
    parameters = dict(metrics.get("parameters") or {}) if parameters is None else dict(parameters)
    needed = [f"plant.{v}" for v in ("x", "y", "z", "phi", "theta", "psi")]
    missing = [c for c in needed if c not in results]
    where = f"{source}: " if source else ""
    if missing:
        raise AnimationError(f"{where}the results have no {', '.join(missing)} column(s); the animation needs the "
                             "plant position and Euler angles")
    time = np.asarray(results.time, dtype=float)
    if time.size == 0:
        raise AnimationError(f"{where}the results hold no samples")
    p = np.column_stack([results[f"plant.{a}"] for a in "xyz"])
    eta = np.column_stack([results[f"plant.{a}"] for a in ("phi", "theta", "psi")])

    instances = {c.split(".", 1)[0] for c in results.columns}
    forces, force_source = _forces(results, PLANT_INSTANCE), PLANT_INSTANCE
    if forces is None:
        force_source = None
        for stage in FORCE_CHAIN:
            f = _forces(results, stage)
            if f is not None:
                forces, force_source = f, stage
    has_saturation = "saturation" in instances or any(k.startswith("saturation.") for k in parameters)
    limits = judged = None
    if has_saturation:
        default = SATURATION
        limits = (_parameter(parameters, "saturation.f_min", default["f_min"][0]),
                  _parameter(parameters, "saturation.f_max", default["f_max"][0]))
        judged = _forces(results, "saturation")
        if judged is None:
            judged = _forces(results, CONTROLLER)
        if judged is None:
            judged = forces
    if all(f"trajectory.{a}_d" in results for a in "xyz"):
        p_d = np.column_stack([results[f"trajectory.{a}_d"] for a in "xyz"])
    elif all(f"controller.e{a}" in results for a in "xyz") and "sensor" not in instances:
        p_d = p + np.column_stack([results[f"controller.e{a}"] for a in "xyz"])
    else:
        p_d = None

    finite = np.isfinite(time) & np.isfinite(p).all(axis=1) & np.isfinite(eta).all(axis=1)
    for a in (forces, judged, p_d):
        if a is not None:
            finite &= np.isfinite(a).all(axis=1)
    n = int(np.argmin(finite)) if not finite.all() else len(time)
    if n == 0:
        raise AnimationError(f"{where}the first sample already holds a non-finite value (position, angle, "
                             "force or desired position)")
    cut = slice(0, n)
    l = _parameter(parameters, "plant.l", PLANT["l"][0])
    m = _parameter(parameters, "plant.m", PLANT["m"][0])
    g = _parameter(parameters, "plant.g", GRAVITY)

    def upto(a):
        return None if a is None else a[cut]

    return Track(label=label, time=time[cut], p=p[cut], eta=eta[cut], forces=upto(forces), force_source=force_source,
                 judged=upto(judged), limits=limits, p_d=upto(p_d), l=l, hover_force=m * g / 4.0,
                 status=str(metrics.get("status", RunStatus.COMPLETED)) if n == len(time) else "ended early",
                 source=source)


def load_track(run_dir: str | Path, label: str = "") -> Track:
    """Read a run folder into a Track.

    Parameters
    ----------
    run_dir : str or os.PathLike
        The run folder.
    label : str, optional
        Legend label (default: the folder's name).

    Returns
    -------
    Track
        The flight.

    Raises
    ------
    AnimationError
        The folder cannot be read or lacks the plant columns.
    """
    results = read_results(run_dir)
    return track_from_results(results, label=label or Path(run_dir).name, source=str(run_dir))


def fleet_labels(parameter_sets: list[dict], folders: list[str], scenarios: list | None = None,
                 max_length: int = 48) -> list[str]:
    """Legend labels of several runs.

    The parameters that every run sets and in which they differ (``eps1=0.5, eps2=0.5``), after
    the scenario name when the scenarios differ; the folder names where nothing differs.

    Parameters
    ----------
    parameter_sets : list of dict
        The parameters of every run.
    folders : list of str
        The run folders, in the same order.
    scenarios : list, optional
        The scenario names, in the same order.
    max_length : int, optional
        Longer labels are cut with '...' (default 48 characters).

    Returns
    -------
    list of str
        One label per run.
    """
    scenarios = scenarios or [None] * len(parameter_sets)
    common = set.intersection(*(set(ps) for ps in parameter_sets)) if parameter_sets else set()
    varied = sorted(k for k in common if len({json.dumps(ps[k], sort_keys=True) for ps in parameter_sets}) > 1)
    short = {k: k.split(".", 1)[-1] for k in varied}
    if len(set(short.values())) < len(varied):
        short = {k: k for k in varied}

    def text(value):
        return f"{value:g}" if isinstance(value, (int, float)) and not isinstance(value, bool) else str(value)

    differ = len({str(s) for s in scenarios}) > 1
    labels = []
    for ps, scenario in zip(parameter_sets, scenarios):
        parts = ([str(scenario)] if differ and scenario else []) + [f"{short[k]}={text(ps[k])}" for k in varied]
        labels.append(", ".join(parts))
    if not all(labels) or len(set(labels)) < len(labels):
        names = [Path(f).name for f in folders]
        names = names if len(set(names)) == len(names) else [str(f) for f in folders]
        labels = [f"{label} ({name})" if label else name for label, name in zip(labels, names)]
    return [label if len(label) <= max_length else label[:max_length - 3] + "..." for label in labels]


# --------------------------------------------------------------------------- geometry

def rotation_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body-to-inertial R = Rz(psi) Ry(theta) Rx(phi) (``quadmodel.rotation``), as a 3x3 array.

    Parameters
    ----------
    phi, theta, psi : float
        Roll, pitch and yaw, rad.

    Returns
    -------
    numpy.ndarray
        (3, 3).
    """
    return np.array(_rotation_rows(float(phi), float(theta), float(psi)))


def rotor_points(p, eta, l: float) -> np.ndarray:
    """Inertial positions of rotors 1..4: p + R (l d_i), d_i = +x_b, +y_b, -x_b, -y_b.

    Parameters
    ----------
    p : array_like
        (3,) position, m.
    eta : array_like
        (3,) phi, theta, psi, rad.
    l : float
        Arm length, m.

    Returns
    -------
    numpy.ndarray
        (4, 3), m.
    """
    R = rotation_matrix(*eta)
    return np.asarray(p, dtype=float) + (l * ROTOR_DIRECTIONS) @ R.T


def force_bars(p, eta, l: float, forces, metres_per_newton: float) -> np.ndarray:
    """The force bars: from each rotor along the thrust axis z_b = R e3, of length f_i * scale.

    Parameters
    ----------
    p : array_like
        (3,) position, m.
    eta : array_like
        (3,) phi, theta, psi, rad.
    l : float
        Arm length, m.
    forces : array_like
        (4,) rotor forces, N.
    metres_per_newton : float
        Bar length per newton, m/N.

    Returns
    -------
    numpy.ndarray
        (4, 2, 3): start and end point of each bar, m.
    """
    R = rotation_matrix(*eta)
    start = np.asarray(p, dtype=float) + (l * ROTOR_DIRECTIONS) @ R.T
    end = start + np.outer(np.asarray(forces, dtype=float) * metres_per_newton, R[:, 2])
    return np.stack([start, end], axis=1)


def saturation_level(forces, limits: tuple[float, float]) -> np.ndarray:
    """Per force: 0 within the limits, 1 within ``NEAR_LIMIT`` of the range from a limit, 2 at or beyond one.

    Parameters
    ----------
    forces : array_like
        The forces, N.
    limits : tuple of float
        ``(f_min, f_max)``, N.

    Returns
    -------
    numpy.ndarray
        Integer levels, one per force.
    """
    f = np.asarray(forces, dtype=float)
    lo, hi = limits
    span = max(hi - lo, 0.0)
    at = (f <= lo + AT_LIMIT * max(span, 1.0)) | (f >= hi - AT_LIMIT * max(span, 1.0))
    near = (f <= lo + NEAR_LIMIT * span) | (f >= hi - NEAR_LIMIT * span)
    return np.where(at, 2, np.where(near, 1, 0))


def frame_times(t_from: float, t_to: float, fps: float, speed: float) -> np.ndarray:
    """Simulated times of the frames: t_from + k * speed / fps, k = 0 .. floor((t_to - t_from) fps / speed).

    Parameters
    ----------
    t_from, t_to : float
        The time window, s.
    fps : float
        Frames per second.
    speed : float
        Simulated seconds per second of animation.

    Returns
    -------
    numpy.ndarray
        The times, s.
    """
    n = int(math.floor((t_to - t_from) * fps / speed + 1e-9)) + 1
    return t_from + np.arange(n) * (speed / fps)


