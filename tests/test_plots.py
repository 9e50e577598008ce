"""orchestrator.views.plots: every figure is written, non-empty, and shows what it claims."""
import json

import numpy as np
import pytest

from orchestrator.analysis import metrics

from orchestrator.views import plots
from orchestrator.results.recorder import Results
from orchestrator.analysis.reference import IdealLoop, simulate


def write_run(folder, time, columns, data, **extra_json):
    """A run folder as the recorder writes it: results.csv (+ metrics.json)."""
    folder.mkdir(parents=True, exist_ok=True)
    np.savetxt(folder / "results.csv", np.column_stack([time, data]), delimiter=",",
               header=",".join(["time"] + list(columns)), comments="", fmt="%.12g")
    if extra_json is not None:
        (folder / "metrics.json").write_text(json.dumps(extra_json))
    return folder


@pytest.fixture(scope="module")
def ideal():
    return simulate(IdealLoop(), 4.0, 0.01)


def practical_like(r):
    """Fig. 8 chain columns added to an ideal run (clip, exact first-order lag, wind, noisy sensor)."""
    rng = np.random.default_rng(1)
    columns, blocks = list(r.columns), [r.data]
    sat = np.clip(np.column_stack([r[f"controller.f{k}"] for k in range(1, 5)]), 0.0, 1.0)
    lag = np.empty_like(sat)
    lag[0] = 0.345684
    decay = np.exp(-20.0 * np.diff(r.time))
    for i in range(1, len(r.time)):
        lag[i] = sat[i - 1] + (lag[i - 1] - sat[i - 1]) * decay[i - 1]
    wind = lag + 0.0172842 * np.sin(2 * np.pi * r.time / 5.0)[:, None]
    for name, block in (("saturation", sat), ("lag", lag), ("wind", wind)):
        columns += [f"{name}.f{k}" for k in range(1, 5)]
        blocks.append(block)
    state = ["x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "wx", "wy", "wz"]
    columns += [f"sensor.{s}" for s in state]
    blocks.append(np.column_stack([r[f"plant.{s}"] + rng.uniform(-0.01, 0.01, r.time.size) for s in state]))
    return columns, np.column_stack(blocks)


def _assert_files(paths, fmt):
    assert paths
    for path in paths:
        assert path.suffix == f".{fmt}" and path.is_file() and path.stat().st_size > 1000


def test_plot_run_ideal_writes_figs_3_to_7(tmp_path, ideal):
    folder = write_run(tmp_path / "run", ideal.time, ideal.columns, ideal.data, scenario="paper-ideal")
    paths = plots.plot_run(folder)
    assert [p.name for p in paths] == ["fig3_path.png", "fig4_errors.png", "fig5_fast_states.png",
                                       "fig6_time_scales.png", "fig7_thrust_torques.png"]
    assert all(p.parent == folder / "figures" for p in paths)
    _assert_files(paths, "png")
    _assert_files(plots.plot_run(folder, "svg"), "svg")


def test_plot_run_practical_adds_figs_9_and_11(tmp_path, ideal):
    columns, data = practical_like(ideal)
    folder = write_run(tmp_path / "practical", ideal.time, columns, data)
    paths = plots.plot_run(folder, "pdf")
    names = [p.name for p in paths]
    assert "fig9_path_speed.pdf" in names and "fig11_rotor_forces.pdf" in names and len(names) == 7
    _assert_files(paths, "pdf")


def test_time_scale_figure_contents(ideal):
    res = Results(ideal.time, ideal.columns, ideal.data)
    fig = plots.figure_time_scales(res, "paper-ideal")
    (ax,) = fig.axes
    assert len(ax.get_lines()) == 3
    assert ax.get_yscale() == "log"
    assert ax.get_xlabel() == "time [s]" and "[" in ax.get_ylabel()
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["slow ||x||", "medium ||z|| = ||η~||", "fast ||y||"]
    assert "paper-ideal" in ax.get_title()


def test_rotor_force_figure_has_limits_and_hover_line(ideal):
    columns, data = practical_like(ideal)
    res = Results(ideal.time, columns, data)
    fig = plots.figure_rotor_forces(res, "practical-rf")
    assert len(fig.axes) == 4
    for k, ax in enumerate(fig.axes, start=1):
        assert ax.get_ylabel() == f"f{k} [N]"
        levels = sorted(line.get_ydata()[0] for line in ax.get_lines() if len(set(line.get_ydata())) == 1)
        assert levels == pytest.approx([0.0, 0.141 * 9.80665 / 4, 1.0])
        assert len(ax.get_lines()) == 4 + 3      # controller, saturation, lag, wind + three levels


def test_decimation_keeps_extremes_and_limits_points():
    t = np.linspace(0.0, 300.0, 300_001)
    y = np.sin(t)
    y[123_457] = 50.0
    y[200_001] = -7.0
    td, yd = plots.decimate(t, y)
    assert len(td) <= plots.MAX_POINTS + 100 and np.all(np.diff(td) > 0)
    assert yd.max() == 50.0 and yd.min() == -7.0
    assert plots.decimate(t[:100], y[:100])[0].size == 100


def test_a_decimated_noisy_line_draws_as_the_whole_one():
    """On the widest figure (16 in at 150 dpi) the decimated line changes almost no pixel."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 300.0, 30_001)
    y = np.cumsum(rng.normal(size=t.size)) * 0.01 + 0.2 * rng.normal(size=t.size)

    def render(tt, yy):
        fig = Figure(figsize=(16, 4), dpi=150)
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        ax.plot(tt, yy, lw=0.8)
        ax.set_xlim(0, 300)
        ax.set_ylim(y.min(), y.max())
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(int)

    whole = render(t, y)
    td, yd = plots.decimate(t, y)
    assert len(td) < t.size / 4                      # it does thin the line
    changed = (np.abs(whole - render(td, yd)).max(axis=2) > 64).mean()
    inked = (whole < 128).any(axis=2).mean()
    assert inked > 0.05 and changed < 0.02 * inked   # under 2 % of the line's pixels
    assert (np.abs(whole - render(*plots.decimate(t, y, 1000))).max(axis=2) > 64).mean() > 0.02 * inked


def test_read_results_and_errors(tmp_path, ideal):
    folder = write_run(tmp_path / "run", ideal.time, ideal.columns, ideal.data)
    res = plots.read_results(folder, columns=["plant.x", "plant.phi", "nope"])
    assert res.columns == ["plant.x", "plant.phi"]
    np.testing.assert_allclose(res["plant.x"], ideal["plant.x"], rtol=1e-11, atol=1e-14)
    with pytest.raises(KeyError):
        res["plant.y"]
    assert metrics.compute(res)["max_abs_phi"] == pytest.approx(np.abs(ideal["plant.phi"]).max(), rel=1e-11)
    with pytest.raises(ValueError, match="format"):
        plots.plot_run(folder, "jpg")


def test_plot_sweep_discovers_points_and_draws_overlays_and_heatmaps(tmp_path):
    sweep = tmp_path / "sweep"
    grid = [(e1, e2) for e1 in (0.4, 1.0) for e2 in (0.5, 2.5)]
    for k, (e1, e2) in enumerate(grid):
        r = simulate(IdealLoop(controller={"eps1": e1, "eps2": e2}), 3.0, 0.01)
        m = metrics.compute(r)
        parameters = {"controller.eps1": e1, "controller.eps2": e2}
        if k == 0:       # parameters.json
            folder = write_run(sweep / "p0", r.time, r.columns, r.data, **m)
            (folder / "parameters.json").write_text(json.dumps(parameters))
        elif k == 1:     # "parameters" key of metrics.json
            write_run(sweep / "p1", r.time, r.columns, r.data, **m, parameters=parameters)
        elif k == 2:     # summary.json
            write_run(sweep / "p2", r.time, r.columns, r.data, **m)
        else:            # folder name
            write_run(sweep / f"controller.eps1={e1}_controller.eps2={e2}", r.time, r.columns, r.data, **m)
    (sweep / "summary.json").write_text(json.dumps({"scenario": "paper-ideal-sweep", "points": [
        {"dir": "p2", "parameters": {"controller.eps1": 1.0, "controller.eps2": 0.5}}]}))
    points = plots.discover_points(sweep)
    assert sorted((p["parameters"]["controller.eps1"], p["parameters"]["controller.eps2"]) for p in points) == grid
    assert plots.varied_parameters(points) == ["controller.eps1", "controller.eps2"]
    paths = plots.plot_sweep(sweep)
    names = [p.name for p in paths]
    assert names[:2] == ["sweep_errors.png", "sweep_time_scales.png"]
    assert "heatmap_t1pct_z.png" in names and "heatmap_rms_position_error_window.png" in names
    _assert_files(paths, "png")

    runs = [(p["parameters"], plots.read_results(p["dir"])) for p in points]
    fig = plots.figure_sweep_overlay(runs, ["x", "z", "y"], ["controller.eps1", "controller.eps2"], "t")
    assert len(fig.axes) == 6 and all(len(ax.get_lines()) == 4 for ax in fig.axes)
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend == ["eps1 = 0.4", "eps1 = 1"]


def test_nested_sweep_and_heatmap_with_missing_cell(tmp_path, ideal):
    for traj in ("rf", "helix"):
        for e1 in (0.4, 1.0):
            write_run(tmp_path / "practical-sweep" / traj / f"eps1_{e1}", ideal.time, ideal.columns, ideal.data,
                      parameters={"controller.eps1": e1})
    paths = plots.plot_sweep(tmp_path / "practical-sweep", "svg")
    assert {p.parent.parent.name for p in paths} == {"rf", "helix"}
    _assert_files(paths, "svg")

    fig = plots.figure_heatmap([[0.9, None], [0.5, 0.1]], ["0.1", "0.4"], ["0", "0.5"], "survival",
                               row_name="eps1", col_name="noise scale", value_label="fraction")
    ax = fig.axes[0]
    assert sorted(t.get_text() for t in ax.texts) == ["0.1", "0.5", "0.9", "–"]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("noise scale", "eps1")
    path = plots.plot_heatmap([[0.9, None], [0.5, 0.1]], ["0.1", "0.4"], ["0", "0.5"], "survival",
                              tmp_path / "map.pdf")
    assert path.is_file() and path.stat().st_size > 1000
