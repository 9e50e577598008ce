"""Animation of recorded flights: ``python -m orchestrator animate RUN_DIR [RUN_DIR ...]``.

Reads the results of any run folder (``results.parquet`` when pyarrow or pandas can read it,
else ``results.csv`` through ``orchestrator.results.recorder.Results.read``; ``metrics.json`` for the
parameters) and draws, frame by frame, a 3-D view kept to scale (equal length units on the three
axes):

* the quadrotor as its body frame: the four rotor arms of length ``l`` (the run's ``plant.l``,
  else the default of ``quadmodel.parameters.PLANT``), rotor 1 on +x_b, 2 on +y_b, 3 on -x_b,
  4 on -y_b, rotated by R = Rz(psi) Ry(theta) Rx(phi) (``quadmodel.rotation``); rotor 1 is
  marked with a dot (the nose);
* each rotor force acting on the plant (``plant.f1..f4`` if recorded, else the last of controller ->
  saturation -> lag -> wind present) as a bar along the thrust axis z_b from its rotor, one arm
  length ``l`` per hover force ``m g / 4`` (downwards for a negative force). Colour: with a
  ``saturation`` instance in the run, grey within the limits, orange within 5 % of the range
  [f_min, f_max] from a limit, red at or beyond a limit (the saturation instance's output, else the
  commanded force, judged against the run's ``saturation.f_min``/``f_max``, default 0 and 1 N);
  without one, the force on a colour scale (viridis, over the forces of the animated window);
* the desired point p_d (cross), the desired path (dashed, grey) and the trail of the path;
* the time and ||p~|| = ||p_d - p|| on screen.

Frames are taken at simulated times ``t_k = from + k * speed / fps`` (k = 0, 1, ... while
``t_k <= to``; the recorded samples are linearly interpolated), so the animation plays
``speed`` simulated seconds per second (an ``.png`` output is one still: the frame at ``to``).
GIF is written with matplotlib's Pillow writer, MP4
with its FFmpeg writer when an ffmpeg is found (on PATH, ``animation.ffmpeg_path``, or the
binary of the ``imageio-ffmpeg`` package). Several run folders draw together (fleet view), one
colour each, labelled by the parameters in which their ``metrics.json`` differ.

Modules: ``orchestrator.views.tracks`` reads the run folders and holds the geometry (its names are
importable from here too); this module draws the frames (``Scene``) and writes the file
(``animate``).
"""
from __future__ import annotations

import math
import os
import shutil
import sys
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from .tracks import (AT_LIMIT, NEAR_LIMIT, RESULT_FILES, ROTOR_DIRECTIONS, AnimationError, Track, fleet_labels,
                     force_bars, frame_times, load_track, read_metrics, read_results, rotation_matrix, rotor_points,
                     saturation_level, track_from_results)

__all__ = ["FORMATS", "SATURATION_COLOURS", "TRACK_COLOURS", "MAX_TRAIL_POINTS", "BOX_ZOOM", "GIF_FRAMES_WARNING",
           "MAX_ERROR_LINES", "FFMPEG_HELP", "Scene", "find_ffmpeg", "parse_size", "animate",
           # from orchestrator.views.tracks
           "AT_LIMIT", "NEAR_LIMIT", "RESULT_FILES", "ROTOR_DIRECTIONS", "AnimationError", "Track", "fleet_labels",
           "force_bars", "frame_times", "load_track", "read_metrics", "read_results", "rotation_matrix",
           "rotor_points", "saturation_level", "track_from_results"]

FORMATS = (".gif", ".mp4", ".png")        # .png: one still, the frame at --to


SATURATION_COLOURS = ("tab:gray", "tab:orange", "tab:red")    # within, near, at a limit


TRACK_COLOURS = ("tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "black")


MAX_TRAIL_POINTS = 4000


BOX_ZOOM = 1.1                  # the 3-D box a little larger than matplotlib's default


GIF_FRAMES_WARNING = 1000


MAX_ERROR_LINES = 8             # ||p~|| lines on screen in a fleet view


FFMPEG_HELP = ("writing MP4 needs an ffmpeg program, and none was found (not on PATH, not in matplotlib's "
               "animation.ffmpeg_path, no imageio-ffmpeg package): install one (e.g. 'apt-get install "
               "ffmpeg', or 'pip install imageio-ffmpeg', which ships a binary) or write a GIF (--out flight.gif)")


# --------------------------------------------------------------------------- drawing

class Scene:
    """The 3-D view of one or more Tracks, redrawn for a simulated time with :meth:`update`.

    Attributes per track (lists indexed like ``tracks``): ``arms`` (two Line3D: rotors 1-3 and
    2-4), ``nose`` (rotor 1 marker), ``bars`` (four Line3D), ``trails``, ``targets`` (desired point).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure to draw into (one 3-D axes is added).
    tracks : list of Track
        The flights.
    t_from, t_to : float
        The simulated time window shown, s (the axes are fitted to it).
    title : str, optional
        Title above the view.
    colours : list, optional
        One matplotlib colour per track (default ``TRACK_COLOURS`` in turn).
    force_range : tuple of float, optional
        ``(low, high)`` of the force colour scale, N, for tracks without a saturation instance
        (default: the range of their forces in the window).
    """

    def __init__(self, fig: Figure, tracks: list[Track], *, t_from: float, t_to: float, title: str = "",
                 colours: list | None = None, force_range: tuple[float, float] | None = None):
        self.fig = fig
        self.tracks = tracks
        self.t_from, self.t_to = t_from, t_to
        self.ax = ax = fig.add_axes((0.0, 0.05, 1.0, 0.88), projection="3d")
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_pane_color((1.0, 1.0, 1.0, 0.0))
        for name, label in (("x", "x [m]"), ("y", "y [m]"), ("z", "z [m]")):
            getattr(ax, f"set_{name}label")(label, fontsize="x-small", labelpad=-2)
        ax.tick_params(labelsize="xx-small", pad=0)
        self.colours = colours or [TRACK_COLOURS[i % len(TRACK_COLOURS)] for i in range(len(tracks))]
        magnitude = [t for t in tracks if t.forces is not None and t.limits is None]
        self.norm = None
        if magnitude:
            if force_range is None:
                values = np.concatenate([t.forces[t.window(t_from, t_to)].ravel() for t in magnitude])
                values = values if values.size else np.zeros(1)
                force_range = (float(values.min()), float(values.max()))
            lo, hi = force_range
            self.norm = Normalize(lo, hi if hi > lo else lo + 1.0)
            self.cmap = matplotlib.colormaps["viridis"]
        self.arms, self.nose, self.bars, self.trails, self.targets = [], [], [], [], []
        self.paths: list[tuple[int, object]] = []          # (track index, Line3D) of the distinct desired paths
        drawn_paths: list[np.ndarray] = []
        for j, (track, colour) in enumerate(zip(tracks, self.colours)):
            if track.p_d is not None:
                desired = track.p_d[track.window(t_from, t_to)]
                if not any(d.shape == desired.shape and np.allclose(d, desired) for d in drawn_paths):
                    drawn_paths.append(desired)
                    self.paths.append((j, ax.plot([], [], [], "--", color="0.45", lw=1.0)[0]))
            self.trails.append(ax.plot([], [], [], color=colour, lw=1.0, alpha=0.8)[0])
            self.arms.append([ax.plot([], [], [], color=colour, lw=2.0, solid_capstyle="round")[0] for _ in range(2)])
            self.nose.append(ax.plot([], [], [], "o", color=colour, ms=3)[0])
            self.bars.append([ax.plot([], [], [], lw=2.5)[0] for _ in range(4)] if track.forces is not None else [])
            self.targets.append(ax.plot([], [], [], "x", color=colour, ms=6, mew=1.5)[0]
                                if track.p_d is not None else None)
        self.set_tracks(tracks, t_from=t_from, t_to=t_to)
        handles = []
        if len(tracks) > 1 or tracks[0].label:
            handles += [Line2D([], [], color=c, lw=2, label=t.label) for t, c in zip(tracks, self.colours)]
        if any(t.p_d is not None for t in tracks):
            handles.append(Line2D([], [], color="0.4", ls="none", marker="x", label="desired p_d"))
        if any(t.limits is not None for t in tracks):
            handles += [Line2D([], [], color=SATURATION_COLOURS[0], lw=2.5, label="saturation: within limits"),
                        Line2D([], [], color=SATURATION_COLOURS[1], lw=2.5, label="saturation: near a limit"),
                        Line2D([], [], color=SATURATION_COLOURS[2], lw=2.5, label="saturation: at a limit")]
        if any(t.forces is not None for t in tracks):
            handles.append(Line2D([], [], color="black", lw=1.0, label=f"force bar length {tracks[0].l:g} m = "
                                  f"m g/4 = {tracks[0].hover_force:.3g} N"))
        if handles:
            fig.legend(handles=handles, loc="upper right", fontsize="x-small", framealpha=0.8)
        if self.norm is not None:
            from matplotlib.cm import ScalarMappable

            cax = fig.add_axes((0.03, 0.12, 0.015, 0.35))
            bar = fig.colorbar(ScalarMappable(self.norm, self.cmap), cax=cax)
            bar.set_label("rotor force [N]", fontsize="x-small")
            bar.ax.tick_params(labelsize="x-small")
        fig.text(0.02, 0.975, title, ha="left", va="center", fontsize="small", weight="bold")
        self.clock = fig.text(0.02, 0.93, "", ha="left", va="center", fontsize="small", family="monospace")
        self.errors = [fig.text(0.02, 0.895 - 0.035 * j, "", ha="left", va="top", fontsize="x-small",
                                family="monospace", color=colour if len(tracks) > 1 else "black")
                       for j, colour in enumerate(self.colours[:MAX_ERROR_LINES])]

    def set_tracks(self, tracks: list[Track], *, t_from: float, t_to: float) -> None:
        """Replace the tracks by new ones with the same columns (the live view's growing flight).

        The desired paths are redrawn over [t_from, t_to] and the axes fitted to them.

        Parameters
        ----------
        tracks : list of Track
            The new tracks, as many as before.
        t_from, t_to : float
            The new time window, s.
        """
        self.tracks = tracks
        self.t_from, self.t_to = t_from, t_to
        for j, line in self.paths:
            desired = tracks[j].p_d[tracks[j].window(t_from, t_to)]
            desired = desired[_stride(len(desired))]
            line.set_data_3d(desired[:, 0], desired[:, 1], desired[:, 2])
        self.fit(t_from, t_to)

    def fit(self, t_from: float, t_to: float) -> None:
        """Set axis limits that hold every path, desired path and drawn quadrotor over [t_from, t_to].

        The three axes get the same length scale (box aspect proportional to the ranges).

        Parameters
        ----------
        t_from, t_to : float
            The time window, s.
        """
        points, margin = [], 0.0
        for track in self.tracks:
            w = track.window(t_from, t_to)
            if w.stop <= w.start:
                w = slice(max(0, len(track.time) - 1), len(track.time))
            points.append(track.p[w])
            if track.p_d is not None:
                points.append(track.p_d[w])
            reach = 1.0
            if track.forces is not None and track.forces[w].size:     # the bars of all but brief force peaks
                reach += float(np.percentile(np.abs(track.forces[w]), 99.0)) / track.hover_force
            margin = max(margin, track.l * reach)
        cloud = np.concatenate(points)
        lo, hi = cloud.min(axis=0) - margin, cloud.max(axis=0) + margin
        minimum = 4.0 * max(t.l for t in self.tracks)
        centre, span = (lo + hi) / 2.0, np.maximum(hi - lo, minimum)
        lo, hi = centre - span / 2.0, centre + span / 2.0
        self.ax.set_xlim(lo[0], hi[0])
        self.ax.set_ylim(lo[1], hi[1])
        self.ax.set_zlim(lo[2], hi[2])
        self.ax.set_box_aspect(tuple(span), zoom=BOX_ZOOM)
        self.limits = (lo, hi)

    def force_colours(self, track: Track, state: dict) -> list:
        """The colours of a track's four force bars in a state.

        Parameters
        ----------
        track : Track
            The flight.
        state : dict
            Its state at a time (``Track.at``).

        Returns
        -------
        list
            Four colours: by saturation level when the track has limits, else on the force scale.
        """
        if track.limits is not None:
            judged = state["judged"] if state["judged"] is not None else state["forces"]
            return [SATURATION_COLOURS[k] for k in saturation_level(judged, track.limits)]
        return [self.cmap(self.norm(f)) for f in state["forces"]]

    def update(self, t: float) -> list[dict]:
        """Draw every track at simulated time ``t``.

        Parameters
        ----------
        t : float
            Simulated time, s.

        Returns
        -------
        list of dict
            The state of every track (``Track.at``).
        """
        states = []
        lines = []
        for j, track in enumerate(self.tracks):
            state = track.at(t)
            states.append(state)
            p, eta = state["p"], state["eta"]
            rotors = rotor_points(p, eta, track.l)
            for arm, (a, b) in zip(self.arms[j], ((0, 2), (1, 3))):
                arm.set_data_3d(rotors[[a, b], 0], rotors[[a, b], 1], rotors[[a, b], 2])
            self.nose[j].set_data_3d(rotors[:1, 0], rotors[:1, 1], rotors[:1, 2])
            if self.bars[j]:
                bars = force_bars(p, eta, track.l, state["forces"], track.l / track.hover_force)
                for bar, segment, colour in zip(self.bars[j], bars, self.force_colours(track, state)):
                    bar.set_data_3d(segment[:, 0], segment[:, 1], segment[:, 2])
                    bar.set_color(colour)
            w = track.window(self.t_from, min(t, track.t_end))
            trail = np.vstack([track.p[w][_stride(w.stop - w.start)], p[None, :]])
            self.trails[j].set_data_3d(trail[:, 0], trail[:, 1], trail[:, 2])
            if self.targets[j] is not None:
                d = state["p_d"]
                self.targets[j].set_data_3d([d[0]], [d[1]], [d[2]])
            error = "n/a" if state["error"] is None else f"{state['error']:.3f} m"
            ended = f" ({track.status} at {track.t_end:g} s)" if t > track.t_end + 1e-12 else ""
            lines.append(f"||p~|| = {error}{ended}")
        self.clock.set_text(f"t = {t:8.3f} s")
        for text, line in zip(self.errors, lines):
            text.set_text(line)
        return states


def _stride(n: int, max_points: int = MAX_TRAIL_POINTS) -> slice:
    return slice(None, None, max(1, int(math.ceil(n / max_points))))


# --------------------------------------------------------------------------- writing

def find_ffmpeg() -> str | None:
    """An ffmpeg executable: matplotlib's ``animation.ffmpeg_path`` (default 'ffmpeg' on PATH), else the
    binary of the imageio-ffmpeg package; None if there is none."""
    configured = matplotlib.rcParams["animation.ffmpeg_path"]
    found = shutil.which(configured)
    if found:
        return found
    try:
        import imageio_ffmpeg
        exe = imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:
        return None
    return exe if exe and os.path.isfile(exe) else None


def _writer(suffix: str, fps: int):
    from matplotlib import animation

    if suffix == ".gif":
        return animation.PillowWriter(fps=fps), None
    exe = find_ffmpeg()
    if exe is None:
        raise AnimationError(FFMPEG_HELP)
    return animation.FFMpegWriter(fps=fps, codec="h264", metadata={"title": "quadrotor flight"}), exe


def parse_size(text: str) -> tuple[int, int]:
    """A frame size from its text, ``'640x480'`` -> ``(640, 480)`` pixels.

    Parameters
    ----------
    text : str
        ``WIDTHxHEIGHT``.

    Returns
    -------
    tuple of int
        ``(width, height)``.

    Raises
    ------
    AnimationError
        Not of that form, or a side outside 64 .. 4096 pixels.
    """
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise AnimationError(f"--size must be WIDTHxHEIGHT in pixels, e.g. 640x480, got '{text}'") from None
    if not (64 <= w <= 4096 and 64 <= h <= 4096):
        raise AnimationError(f"--size {text}: width and height must be between 64 and 4096 pixels")
    return w, h


def animate(run_dirs: list[str | Path], out: str | Path, *, speed: float = 1.0, fps: int = 10,
            t_from: float | None = None, t_to: float | None = None, size: tuple[int, int] = (640, 480),
            progress: bool = True, tracks: list[Track] | None = None) -> dict:
    """Render recorded flights into an animation file (or a still).

    The file appears only when complete (it is written under a temporary name first).

    Parameters
    ----------
    run_dirs : list of str or os.PathLike
        Run folders, drawn together (one colour each) when several.
    out : str or os.PathLike
        ``.gif`` or ``.mp4``; ``.png`` writes the one frame at ``t_to`` with the trail from ``t_from``.
    speed : float, optional
        Simulated seconds per second of animation (default 1).
    fps : int, optional
        Frames per second (default 10).
    t_from, t_to : float, optional
        The simulated time window, s (default: the whole flight).
    size : tuple of int, optional
        ``(width, height)`` in pixels (default 640 x 480; even for MP4).
    progress : bool, optional
        Show a progress bar while rendering (default True).
    tracks : list of Track, optional
        The flights already loaded (then ``run_dirs`` only names them).

    Returns
    -------
    dict
        ``path``, ``frames``, ``fps``, ``speed``, ``t_from``, ``t_to``, ``size``, ``tracks``.

    Raises
    ------
    AnimationError
        A user mistake: folder, columns, time window, format, or no ffmpeg for MP4.
    """
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise AnimationError(f"--out {out}: the animation format is chosen by the extension, one of "
                             f"{', '.join(FORMATS)}")
    speed, fps = float(speed), int(fps)
    if not (math.isfinite(speed) and speed > 0):
        raise AnimationError(f"--speed must be a positive number, got {speed:g}")
    if fps < 1:
        raise AnimationError(f"--fps must be a positive integer, got {fps}")
    w, h = size
    if suffix == ".mp4" and (w % 2 or h % 2):
        raise AnimationError(f"--size {w}x{h}: MP4 (h264) needs an even width and height")
    if tracks is None:
        if not run_dirs:
            raise AnimationError("give at least one run folder")
        tracks = [load_track(d) for d in run_dirs]
        metrics = [read_metrics(Path(d)) for d in run_dirs]
        labels = fleet_labels([m.get("parameters") or {} for m in metrics], [str(d) for d in run_dirs],
                              [m.get("scenario") for m in metrics])
        for track, label in zip(tracks, labels):
            track.label = label
    start = min(t.t_start for t in tracks)
    end = max(t.t_end for t in tracks)
    a = start if t_from is None else float(t_from)
    b = end if t_to is None else float(t_to)
    if not (math.isfinite(a) and math.isfinite(b)):
        raise AnimationError("--from and --to must be finite times in seconds")
    if a < start - 1e-9 or a > end:
        raise AnimationError(f"--from {a:g} s is outside the recorded time [{start:g}, {end:g}] s")
    if b > end + 1e-9 or b < start:
        raise AnimationError(f"--to {b:g} s is outside the recorded time [{start:g}, {end:g}] s")
    if b <= a:
        raise AnimationError(f"--from {a:g} s must come before --to {b:g} s")
    still = suffix == ".png"
    times = np.array([b]) if still else frame_times(a, b, fps, speed)
    writer, exe = (None, None) if still else _writer(suffix, fps)
    if suffix == ".gif" and len(times) > GIF_FRAMES_WARNING:
        print(f"note: a GIF of {len(times)} frames is large and slow to write; --speed, --fps, --from/--to "
              "or an .mp4 make it smaller", file=sys.stderr)

    fig = Figure(figsize=((w + 1e-6) / 100.0, (h + 1e-6) / 100.0), dpi=100)
    FigureCanvasAgg(fig)
    single = len(tracks) == 1
    title = _title(tracks, run_dirs) if single else f"{len(tracks)} flights"
    if single:
        tracks[0].label = ""
    scene = Scene(fig, tracks, t_from=a, t_to=b, title=title)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(f".{out.stem}.partial{suffix}")
    from tqdm import tqdm

    rc = {"animation.ffmpeg_path": exe} if exe else {}
    try:
        if still:
            scene.update(b)
            fig.savefig(partial, dpi=100)
            os.replace(partial, out)
            return {"path": out, "frames": 1, "fps": fps, "speed": speed, "t_from": a, "t_to": b,
                    "size": (w, h), "tracks": len(tracks)}
        with matplotlib.rc_context(rc), writer.saving(fig, str(partial), dpi=100):
            for t in tqdm(times, desc=f"rendering {out.name}", unit="frame", disable=True if not progress else None,
                          dynamic_ncols=True):
                scene.update(float(t))
                writer.grab_frame()
        os.replace(partial, out)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    return {"path": out, "frames": len(times), "fps": fps, "speed": speed, "t_from": a, "t_to": b,
            "size": (w, h), "tracks": len(tracks)}


def _title(tracks: list[Track], run_dirs) -> str:
    folder = Path(run_dirs[0]) if run_dirs else None
    scenario = None
    if folder is not None:
        scenario = read_metrics(folder).get("scenario")
    return str(scenario or (folder.name if folder is not None else ""))


