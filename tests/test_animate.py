"""Animation of run folders (orchestrator/views/animate.py, 'animate' command): frame count and size of the
GIF against --fps/--speed/--from/--to, the drawn geometry against an independent rotation, the
saturation colours, the fleet view, MP4 with and without ffmpeg, Parquet results, bad input."""
import json
import re
import shutil
import subprocess

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image
from scipy.spatial.transform import Rotation

from orchestrator.views import animate as anim
from orchestrator import cli
from orchestrator.results.recorder import Results


def main(*argv):
    return cli.main([str(a) for a in argv])


@pytest.fixture(scope="module")
def runs(real_fmus, tmp_path_factory):
    """Two real 1 s flights of paper-ideal: eps1 = 1 (the scenario's) and eps1 = 0.5."""
    fmu_dir = next(iter(real_fmus.values())).parent
    base = tmp_path_factory.mktemp("flights")
    folders = {}
    for name, extra in (("eps1-1", []), ("eps1-0.5", ["--set", "controller.eps1=0.5"])):
        out = base / name
        assert main("-q", "run", "paper-ideal", "--no-build", "--fmu-dir", fmu_dir, "--stop-time", 1, "--no-plot",
                    "--out", out, *extra) == 0
        folders[name] = out
    return folders


def _csv(folder):
    """results.csv read independently of the package: (header, table)."""
    path = folder / "results.csv"
    header = path.read_text().splitlines()[0].split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1)


def _gif(path):
    im = Image.open(path)
    durations = []
    for k in range(im.n_frames):
        im.seek(k)
        durations.append(im.info.get("duration"))
    return im.n_frames, im.size, durations


def test_gif_frame_count_and_size_follow_fps_speed_and_window(runs, tmp_path, capsys):
    out = tmp_path / "window.gif"
    assert main("animate", runs["eps1-1"], "--out", out, "--fps", 10, "--speed", 0.5, "--from", 0.2, "--to", 0.8,
                "--size", "320x240") == 0
    # 0.6 s of flight at half speed play in 1.2 s: 12 frame intervals at 10 fps, 13 frames
    frames, size, durations = _gif(out)
    assert frames == 13 and size == (320, 240)
    assert set(durations) == {100}                        # 1000 ms / 10 fps
    assert "13 frames" in capsys.readouterr().out
    assert not list(tmp_path.glob(".*partial*"))          # no temporary file left behind


def test_gif_default_window_is_the_whole_run(runs, tmp_path):
    out = tmp_path / "whole.gif"
    assert main("-q", "animate", runs["eps1-1"], "--out", out, "--fps", 4, "--speed", 2, "--size", "200x160") == 0
    # 1 s at twice the speed: 0.5 s of animation, 2 intervals at 4 fps -> 3 frames (t = 0, 0.5, 1)
    frames, size, durations = _gif(out)
    assert (frames, size, set(durations)) == (3, (200, 160), {250})


def test_default_output_is_flight_gif_in_the_run_folder(runs, tmp_path):
    folder = tmp_path / "copy"
    shutil.copytree(runs["eps1-1"], folder)
    assert main("-q", "animate", folder, "--fps", 2, "--size", "160x120") == 0
    assert _gif(folder / "flight.gif")[:2] == (3, (160, 120))


def test_frame_times():
    assert np.allclose(anim.frame_times(0.2, 0.8, 10, 0.5), 0.2 + 0.05 * np.arange(13))
    assert np.allclose(anim.frame_times(0.0, 1.0, 3, 1.0), [0, 1 / 3, 2 / 3, 1.0])
    assert len(anim.frame_times(0.0, 0.99, 1, 1.0)) == 1


def _line(artist):
    return np.array(artist.get_data_3d(), dtype=float).T       # (points, 3)


@pytest.mark.parametrize("t", [0.5, 0.505, 1.0])
def test_drawn_body_frame_and_forces_match_an_independent_rotation(runs, t):
    folder = runs["eps1-1"]
    header, table = _csv(folder)
    col = {name: table[:, j] for j, name in enumerate(header)}

    def at(name):            # linear interpolation of the recorded samples, done here by hand
        time = col["time"]
        k = int(np.searchsorted(time, t, side="right")) - 1
        k = min(k, len(time) - 2)
        w = (t - time[k]) / (time[k + 1] - time[k])
        return (1 - w) * col[name][k] + w * col[name][k + 1]

    p = np.array([at(f"plant.{a}") for a in "xyz"])
    phi, theta, psi = (at(f"plant.{a}") for a in ("phi", "theta", "psi"))
    R = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()    # intrinsic z-y'-x'': Rz(psi) Ry(theta) Rx(phi)
    l, m, g = 0.175, 0.141, 9.80665                                  # Table 1 (no plant parameters in the scenario)
    rotors = p + (l * np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])) @ R.T
    forces = np.array([at(f"controller.f{i}") for i in range(1, 5)])  # ideal case: the commanded forces act

    fig = Figure(figsize=(4, 3))
    scene = anim.Scene(fig, [anim.load_track(folder)], t_from=0.0, t_to=1.0)
    state = scene.update(t)[0]
    arm13, arm24 = (_line(a) for a in scene.arms[0])
    assert np.allclose(arm13, rotors[[0, 2]], atol=1e-12) and np.allclose(arm24, rotors[[1, 3]], atol=1e-12)
    assert np.allclose(_line(scene.nose[0]), rotors[:1], atol=1e-12)
    for i, bar in enumerate(scene.bars[0]):
        segment = _line(bar)
        assert np.allclose(segment[0], rotors[i], atol=1e-12)
        assert np.allclose(segment[1] - segment[0], forces[i] * l / (m * g / 4) * R[:, 2], atol=1e-12)
    # the arms are l long and at right angles, through the centre of mass
    assert np.allclose(np.linalg.norm(rotors - p, axis=1), l)
    assert abs(np.dot(rotors[0] - p, rotors[1] - p)) < 1e-12
    desired = np.array([at(f"trajectory.{a}_d") for a in "xyz"])
    assert np.allclose(_line(scene.targets[0])[0], desired, atol=1e-12)
    assert np.allclose(_line(scene.trails[0])[-1], p, atol=1e-12)
    assert state["error"] == pytest.approx(np.linalg.norm(desired - p), abs=1e-12)
    assert f"{np.linalg.norm(desired - p):.3f} m" in scene.errors[0].get_text()
    assert f"{t:8.3f}" in scene.clock.get_text()


def test_view_is_kept_to_scale(runs):
    fig = Figure(figsize=(4, 3))
    scene = anim.Scene(fig, [anim.load_track(runs["eps1-1"])], t_from=0.0, t_to=1.0)
    ax = scene.ax
    ranges = np.array([np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim()), np.ptp(ax.get_zlim())])
    aspect = np.asarray(ax.get_box_aspect())
    assert np.allclose(aspect / aspect[0], ranges / ranges[0])   # same length per box unit on x, y and z
    header, table = _csv(runs["eps1-1"])
    for axis, (lo, hi) in zip("xyz", (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())):
        path = table[:, header.index(f"plant.{axis}")]
        assert lo < path.min() and path.max() < hi


def test_saturation_levels():
    f = [0.5, 0.97, 1.0, 1.3, 0.0, -0.2, 0.03, 0.06, 0.94]
    assert anim.saturation_level(f, (0.0, 1.0)).tolist() == [0, 1, 2, 2, 2, 2, 1, 0, 0]


def test_force_colours_use_the_runs_saturation_limits():
    time = np.array([0.0, 1.0])
    columns = ([f"plant.{v}" for v in ("x", "y", "z", "phi", "theta", "psi")]
               + [f"saturation.f{i}" for i in range(1, 5)] + [f"lag.f{i}" for i in range(1, 5)])
    row = [0, 0, 1, 0, 0, 0] + [0.8, 0.79, 0.4, 0.0] + [0.7, 0.7, 0.4, 0.1]
    results = Results(time, columns, np.array([row, row], dtype=float),
                      {"parameters": {"saturation.f_max": 0.8, "saturation.f_min": 0.0}})
    track = anim.track_from_results(results)
    assert track.limits == (0.0, 0.8) and track.force_source == "lag"
    scene = anim.Scene(Figure(), [track], t_from=0.0, t_to=1.0)
    scene.update(0.5)
    colours = [bar.get_color() for bar in scene.bars[0]]
    assert colours == ["tab:red", "tab:orange", "tab:gray", "tab:red"]
    assert np.allclose(_line(scene.bars[0][0])[1] - _line(scene.bars[0][0])[0],
                       [0, 0, 0.7 * track.l / track.hover_force])   # the bar shows the force acting (lag's)


def test_a_broken_down_run_is_cut_at_its_first_non_finite_sample():
    columns = [f"plant.{v}" for v in ("x", "y", "z", "phi", "theta", "psi")]
    data = np.zeros((4, 6))
    data[2, 3] = np.nan
    track = anim.track_from_results(Results(np.arange(4.0), columns, data, {"status": "failed"}))
    assert len(track.time) == 2 and track.status == "ended early" and track.forces is None
    forces = np.ones((4, 4))
    forces[1, 2] = np.inf                                  # a non-finite force is never drawn as a number
    track = anim.track_from_results(Results(np.arange(4.0), columns + [f"controller.f{i}" for i in range(1, 5)],
                                            np.hstack([np.zeros((4, 6)), forces])))
    assert len(track.time) == 1 and np.isfinite(track.forces).all()


def test_fleet_view_of_two_runs(runs, tmp_path):
    out = tmp_path / "fleet.gif"
    folders = [runs["eps1-1"], runs["eps1-0.5"]]
    assert main("-q", "animate", *folders, "--out", out, "--fps", 5, "--size", "320x240") == 0
    assert _gif(out)[:2] == (6, (320, 240))
    metrics = [json.loads((f / "metrics.json").read_text()) for f in folders]
    labels = anim.fleet_labels([m["parameters"] for m in metrics], [str(f) for f in folders],
                               [m["scenario"] for m in metrics])
    assert labels == ["eps1=1", "eps1=0.5"]
    tracks = [anim.load_track(f, label) for f, label in zip(folders, labels)]
    scene = anim.Scene(Figure(), tracks, t_from=0.0, t_to=1.0)
    states = scene.update(1.0)
    assert len(scene.arms) == 2 and scene.colours[0] != scene.colours[1]
    assert scene.arms[0][0].get_color() == scene.colours[0] and scene.arms[1][0].get_color() == scene.colours[1]
    legend = [t.get_text() for t in scene.fig.legends[0].get_texts()]
    assert legend[:2] == ["eps1=1", "eps1=0.5"]
    assert states[0]["p"][2] != states[1]["p"][2]        # two different flights drawn


def test_fleet_labels_fall_back_to_folder_names():
    assert anim.fleet_labels([{"a.k": 1}, {"a.k": 1}], ["x/run1", "x/run2"]) == ["run1", "run2"]
    assert anim.fleet_labels([{"a.k": 1, "b.k": 2}, {"a.k": 1, "b.k": 3}], ["p", "q"]) == ["k=2", "k=3"]
    assert anim.fleet_labels([{"a.k": 1, "b.k": 2}, {"a.k": 2, "b.k": 3}], ["p", "q"]) == ["a.k=1, b.k=2",
                                                                                          "a.k=2, b.k=3"]
    assert anim.fleet_labels([{}, {}], ["p", "q"], ["s1", "s2"]) == ["s1", "s2"]


def test_mp4_without_ffmpeg_says_how_to_get_it(runs, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(anim, "find_ffmpeg", lambda: None)
    out = tmp_path / "flight.mp4"
    assert main("animate", runs["eps1-1"], "--out", out) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1
    assert "ffmpeg" in err and "pip install imageio-ffmpeg" in err and "Traceback" not in err
    assert not out.exists()


def test_mp4_with_ffmpeg(runs, tmp_path):
    exe = anim.find_ffmpeg()
    if exe is None:
        pytest.skip("no ffmpeg (neither on PATH nor from imageio-ffmpeg)")
    out = tmp_path / "flight.mp4"
    assert main("-q", "animate", runs["eps1-1"], "--out", out, "--fps", 10, "--to", 0.5, "--size", "320x240") == 0
    # count the frames with ffmpeg itself: 0.5 s at 10 fps -> 6 frames
    probe = subprocess.run([exe, "-i", str(out), "-map", "0:v:0", "-c", "copy", "-f", "null", "-"],
                           capture_output=True, text=True)
    frames = [int(n) for n in re.findall(r"frame=\s*(\d+)", probe.stderr)]
    assert frames and frames[-1] == 6
    assert "320x240" in probe.stderr


def test_parquet_results_are_read(runs, tmp_path):
    pa = pytest.importorskip("pyarrow")
    pq = pytest.importorskip("pyarrow.parquet")
    header, table = _csv(runs["eps1-1"])
    folder = tmp_path / "parquet-run"
    folder.mkdir()
    pq.write_table(pa.table({name: table[:, j] for j, name in enumerate(header)}), folder / "results.parquet")
    shutil.copy(runs["eps1-1"] / "metrics.json", folder / "metrics.json")
    results = anim.read_results(folder)
    assert results.columns == header[1:] and np.array_equal(results.data, table[:, 1:])
    assert results.metrics["scenario"] == "paper-ideal"
    assert main("-q", "animate", folder, "--fps", 2, "--size", "160x120") == 0
    assert _gif(folder / "flight.gif")[0] == 3


@pytest.mark.parametrize("argv, words", [
    (["animate", "{tmp}/nowhere"], ["nowhere", "no such run folder"]),
    (["animate", "{run}", "--from", "0.8", "--to", "0.2"], ["--from 0.8", "before --to 0.2"]),
    (["animate", "{run}", "--to", "5"], ["--to 5", "outside the recorded time [0, 1]"]),
    (["animate", "{run}", "--out", "{tmp}/a.avi"], ["a.avi", ".gif, .mp4, .png"]),
    (["animate", "{run}", "--speed", "0"], ["--speed"]),
    (["animate", "{run}", "--size", "big"], ["--size", "WIDTHxHEIGHT"]),
    (["animate", "{tmp}"], ["holds no results.csv"]),
])
def test_bad_input_gives_one_line_and_exit_2(runs, tmp_path, capsys, argv, words):
    argv = [a.format(tmp=tmp_path, run=runs["eps1-1"]) for a in argv]
    assert main(*argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    for word in words:
        assert word in err
    assert not list(tmp_path.glob("*.gif")) and not list(runs["eps1-1"].glob("*.gif"))


def test_png_is_the_still_at_to(runs, tmp_path):
    out = tmp_path / "frame.png"
    assert main("-q", "animate", runs["eps1-1"], "--out", out, "--to", 0.7, "--size", "300x200") == 0
    assert Image.open(out).size == (300, 200)
