"""The figures are drawn from the run's own wiring and parameters (issue 22, item 2): a variant of
practical-rf written here bypasses the wind block (lag -> plant) and sets saturation.f_max = 0.8;
its force figures must say so, and a stage whose signal is absent is left out."""
from __future__ import annotations

import json
import re

import pytest

from orchestrator import cli
from orchestrator.views.plots import figure_rotor_forces, figure_thrust_torques, plot_run
from orchestrator.views.plots.common import read_results
from orchestrator.views.plots.wiring import force_chain, force_options, read_metrics, saturation_limits
from orchestrator.system import resolve_scenario


def _bypass_wind(tmp_path):
    text = resolve_scenario("practical-rf").read_text()
    for k in range(1, 5):
        text = text.replace(f'"lag.f{k} -> wind.f{k}_in",\n', "")
        text = text.replace(f'"wind.f{k} -> plant.f{k}"', f'"lag.f{k} -> plant.f{k}"')
    text = re.sub(r"f_max = 1\.0 ", "f_max = 0.8 ", text)
    path = tmp_path / "no-wind.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def rewired(real_fmus, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rewired")
    scenario = _bypass_wind(tmp)
    fmu_dir = next(iter(real_fmus.values())).parent
    out = tmp / "run"
    assert cli.main(["run", str(scenario), "--no-build", "--fmu-dir", str(fmu_dir), "--stop-time", "0.3",
                     "--no-plot", "--out", str(out), "-q"]) == 0
    return out


def _labels(fig) -> set[str]:
    texts = {t.get_text() for legend in fig.legends for t in legend.get_texts()}
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is not None:
            texts |= {t.get_text() for t in legend.get_texts()}
    return texts


def test_the_chain_and_limits_come_from_the_run(rewired):
    metrics = read_metrics(rewired)
    assert "lag.f1 -> plant.f1" in metrics["connections"]
    chain = force_chain(metrics)
    assert chain == [("controller", "commanded (controller)"), ("saturation", "saturated"),
                     ("lag", "actuator (lag, plant input)")]          # the wind block is not in it
    assert saturation_limits(metrics, chain) == (0.0, 0.8)


def test_the_force_figures_of_the_rewired_run_say_what_it_flew(rewired):
    files = {p.stem for p in plot_run(rewired)}
    assert "fig11_rotor_forces" in files and "fig7_thrust_torques" in files
    res = read_results(rewired)
    options = force_options(read_metrics(rewired), res)          # what plot_run passes

    labels = _labels(figure_rotor_forces(res, "no-wind", **options["figure_rotor_forces"]))
    assert "limits [0, 0.8] N" in labels and "limits [0, 1] N" not in labels
    assert not any("wind" in label for label in labels)
    assert "actuator (lag, plant input)" in labels
    thrust = _labels(figure_thrust_torques(res, "no-wind", **options["figure_thrust_torques"]))
    assert "T, actuator (lag, plant input)" in thrust and not any("wind" in label for label in thrust)


def test_a_stage_that_was_not_recorded_is_left_out(rewired, tmp_path):
    metrics = read_metrics(rewired)
    res = read_results(rewired, columns=[c for c in read_results(rewired).columns if not c.startswith("lag.")])
    chain = [(i, label) for i, label in force_chain(metrics) if f"{i}.f1" in res]
    labels = _labels(figure_rotor_forces(res, "", stages=chain, f_min=None, f_max=None))
    assert labels == {"commanded (controller)", "saturated", "m g/4 = 0.3457 N"}      # no lag, no limits


def test_a_run_without_saturation_draws_no_limits():
    metrics = {"connections": ["controller.f1 -> plant.f1"], "instances": {"controller": "Controller",
                                                                           "plant": "Quadrotor"}}
    chain = force_chain(metrics)
    assert chain == [("controller", "commanded (controller, plant input)")]
    assert saturation_limits(metrics, chain) is None
    assert force_chain({}) is None                           # an old run folder: the shipped chain
