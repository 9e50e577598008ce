"""Real-time pacing (orchestrator/views/realtime.py), the master's on_step hook, 'run --realtime/--live' and
the live terminal view (orchestrator/views/live.py)."""
import io
import json
import math
import time

import pytest

from fixtures.fmus import build_fixture, write_scenario
from orchestrator import cli
from orchestrator.views import live
from orchestrator.master.runner import run
from orchestrator.views.realtime import Pacer, add_to_metrics
from orchestrator.system import load_system


def main(*argv):
    return cli.main([str(a) for a in argv])


class FakeClock:
    """A wall clock that moves only when slept on or told to (work)."""

    def __init__(self):
        self.now = 100.0
        self.sleeps = []

    def __call__(self):
        return self.now

    def sleep(self, seconds):
        self.sleeps.append(seconds)
        self.now += seconds

    def work(self, seconds):
        self.now += seconds


def test_pacer_sleeps_to_the_absolute_schedule_and_counts_overruns():
    clock = FakeClock()
    pacer = Pacer(2.0, clock=clock, sleep=clock.sleep)
    # at speed 2 the point t is due at wall 100 + t / 2
    assert pacer(0.0) == 0.0                  # the origin
    clock.work(0.01)
    assert pacer(0.1) == 0.0                  # due at 100.05, reached at 100.01: sleeps 0.04
    clock.work(0.10)
    assert pacer(0.2) == pytest.approx(0.05)  # due at 100.10, reached at 100.15: late
    clock.work(0.01)
    assert pacer(0.3) == pytest.approx(0.01)  # due at 100.15, reached at 100.16: still late (no forgiveness)
    assert pacer(0.4) == 0.0                  # due at 100.20, reached at 100.16: sleeps 0.04
    assert clock.sleeps == pytest.approx([0.04, 0.04])
    r = pacer.report()
    assert r["paced_points"] == 5 and r["overruns"] == 2 and r["overrun_fraction"] == pytest.approx(0.4)
    assert r["max_lateness_s"] == pytest.approx(0.05) and r["final_lateness_s"] == 0.0
    assert r["simulated_time_s"] == pytest.approx(0.4) and r["paced_wall_time_s"] == pytest.approx(0.2)
    assert r["achieved_speed"] == pytest.approx(2.0) and r["slept_s"] == pytest.approx(0.08)
    assert "2 of 5 communication points late" in pacer.summary()
    json.dumps(r, allow_nan=False)


def test_pacer_tolerance():
    clock = FakeClock()
    pacer = Pacer(1.0, tolerance=0.005, clock=clock, sleep=clock.sleep)
    pacer(0.0)
    clock.work(0.004)
    pacer(0.0)                                # 4 ms late: within the tolerance
    clock.work(0.002)
    pacer(0.0)                                # 6 ms late: an overrun
    assert pacer.overruns == 1 and pacer.max_lateness == pytest.approx(0.006)


@pytest.mark.parametrize("speed", [0.0, -1.0, math.inf, math.nan])
def test_pacer_rejects_bad_speeds(speed):
    with pytest.raises(ValueError, match="positive finite"):
        Pacer(speed)


def test_add_to_metrics_keeps_the_other_keys(tmp_path):
    (tmp_path / "metrics.json").write_text(json.dumps({"status": "completed", "x": 1}))
    add_to_metrics(tmp_path, "realtime", {"overruns": 3})
    assert json.loads((tmp_path / "metrics.json").read_text()) == {"status": "completed", "x": 1,
                                                                    "realtime": {"overruns": 3}}
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]


def test_on_step_is_called_at_every_communication_point_after_recording(tmp_path):
    fx = {name: build_fixture(name) for name in ("FxIntegrator", "FxGain")}
    path = write_scenario(tmp_path, [("integ", fx["FxIntegrator"], {"x0": 1.0}), ("gain", fx["FxGain"], {"k": -2.0})],
                          ["integ.x -> gain.u", "gain.y -> integ.u"], name="decay",
                          experiment={"stop_time": 0.1, "step": 0.01, "output_interval": 0.02})
    system = load_system(path)
    calls = []

    def on_step(t, master):
        calls.append((t, master.recorder.n, float(master.recorder.time[master.recorder.n - 1])))

    run(system, on_step=on_step)
    assert [c[0] for c in calls] == pytest.approx([0.01 * k for k in range(11)])
    # recorded every 0.02 s: by t_k the rows of 0, 0.02, ..., <= t_k are there, the last one of them at or before t_k
    assert [c[1] for c in calls] == [k // 2 + 1 for k in range(11)]
    assert all(last <= t + 1e-12 for t, _, last in calls)


def test_on_step_under_step_size_control_sees_every_accepted_step(tmp_path):
    fx = {name: build_fixture(name) for name in ("FxIntegrator", "FxGain")}
    path = write_scenario(tmp_path, [("integ", fx["FxIntegrator"], {"x0": 1.0}), ("gain", fx["FxGain"], {"k": -2.0})],
                          ["integ.x -> gain.u", "gain.y -> integ.u"], name="decay",
                          experiment={"stop_time": 0.5, "step": 0.01, "output_interval": 0.1,
                                      "algorithm": "predictor-corrector", "tolerance": 1e-6})
    system = load_system(path)
    calls = []
    run(system, on_step=lambda t, master: calls.append(t))
    assert calls[0] == 0.0 and calls[-1] == pytest.approx(0.5)
    assert all(b > a for a, b in zip(calls, calls[1:]))            # accepted steps only, in time order
    assert {round(t, 9) for t in calls} >= {0.1, 0.2, 0.3, 0.4, 0.5}   # the recording instants included
    pacer = Pacer(1e6)                      # and a Pacer accepts the uneven steps
    for t in calls:
        pacer(t)
    assert pacer.points == len(calls)


@pytest.fixture(scope="module")
def fmu_dir(real_fmus):
    return next(iter(real_fmus.values())).parent


def test_paced_two_second_run_takes_at_least_two_seconds(fmu_dir, tmp_path, capsys):
    out = tmp_path / "paced"
    start = time.monotonic()
    assert main("run", "paper-ideal", "--no-build", "--fmu-dir", fmu_dir, "--stop-time", 2, "--realtime",
                "--no-plot", "--out", out) == 0
    elapsed = time.monotonic() - start
    assert elapsed >= 2.0                                  # no upper limit: the machine is shared
    metrics = json.loads((out / "metrics.json").read_text())
    realtime = metrics["realtime"]
    assert realtime["speed"] == 1.0 and realtime["paced_points"] == 2001      # 2000 steps of 1 ms, both ends
    assert isinstance(realtime["overruns"], int) and 0 <= realtime["overruns"] <= 2001
    assert realtime["max_lateness_s"] >= 0 and realtime["paced_wall_time_s"] >= 2.0
    assert metrics["stepping_wall_time_s"] >= 2.0          # the master's own clock agrees
    assert metrics["status"] == "completed" and metrics["master_steps"] == 2000
    said = capsys.readouterr().out
    assert f"{realtime['overruns']} of 2001 communication points late" in said


def test_live_without_a_display_falls_back_to_the_terminal(fmu_dir, tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    assert live.display_available() is False
    out = tmp_path / "live"
    assert main("run", "paper-ideal", "--no-build", "--fmu-dir", fmu_dir, "--stop-time", 1, "--live",
                "--speed", 4, "--no-plot", "--out", out) == 0
    captured = capsys.readouterr()
    assert "error" not in captured.err.lower() and "Traceback" not in captured.err
    lines = [line for line in captured.err.splitlines() if line.startswith("t = ")]
    assert lines and lines[-1].startswith("t =    1.00/1 s")
    final = json.loads((out / "metrics.json").read_text())
    last = lines[-1]
    assert "||p~|| = " in last and " f = " in last and "p = (" in last
    assert f"{final['final_position_error']:.4f} m" in last     # the error shown is the run's
    assert final["realtime"]["speed"] == 4.0


def test_terminal_view_rewrites_one_line_on_a_terminal(fmu_dir, tmp_path):
    class Tty(io.StringIO):
        def isatty(self):
            return True

    system = load_system("paper-ideal", fmu_dirs=[fmu_dir], stop_time=0.05)
    stream = Tty()
    view = live.TerminalView(system, Pacer(50.0), stream=stream, interval=0.0)
    run(system, on_step=lambda t, master: view.update(t, master))
    view.close()
    text = stream.getvalue()
    assert text.count("\n") == 1 and text.endswith("\n") and text.count("\r") == 51
    assert "t =    0.05/0.05 s" in text.split("\r")[-1]


def test_speed_without_realtime_is_a_usage_error(fmu_dir, capsys):
    assert main("run", "paper-ideal", "--no-build", "--fmu-dir", fmu_dir, "--speed", 2) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "--speed needs --realtime" in err


def test_bad_speed_is_a_usage_error(fmu_dir, capsys):
    assert main("run", "paper-ideal", "--no-build", "--fmu-dir", fmu_dir, "--realtime", "--speed", -1) == 2
    assert "--speed" in capsys.readouterr().err


def test_window_view_draws_the_flight_so_far(fmu_dir, monkeypatch):
    """The window view's drawing path, on the Agg backend (no display needed)."""
    import matplotlib.pyplot as plt

    monkeypatch.setattr("sys.stdin", io.StringIO())           # not a terminal: close() does not wait
    plt.switch_backend("Agg")
    system = load_system("paper-ideal", fmu_dirs=[fmu_dir], stop_time=0.05)
    view = live.WindowView(system, Pacer(50.0), interval=0.0)
    results = run(system, on_step=lambda t, master: view.update(t, master))
    scene = view.scene
    assert scene.tracks[0].t_end == pytest.approx(0.05)
    final = [results[f"plant.{a}"][-1] for a in "xyz"]
    trail = scene.trails[0].get_data_3d()
    assert [float(v[-1]) for v in trail] == pytest.approx(final, abs=1e-12)
    assert "0.050 s" in scene.clock.get_text() and "late" in scene.clock.get_text()
    view.close()
    assert not plt.fignum_exists(view.fig.number)


def test_live_falls_back_to_the_terminal_when_the_window_fails(monkeypatch, fmu_dir, capsys):
    monkeypatch.setattr(live, "display_available", lambda: True)

    def broken(*args, **kwargs):
        raise RuntimeError("no GUI toolkit")

    monkeypatch.setattr(live, "WindowView", broken)
    system = load_system("paper-ideal", fmu_dirs=[fmu_dir], stop_time=0.05)
    view = live.open_live_view(system)
    assert isinstance(view, live.TerminalView)
    assert "cannot open the live window (no GUI toolkit)" in capsys.readouterr().err
