"""The paper's Section 5 claims over the eps grid, measured by sweeps.

The expected numbers are the time scales (t1% of the fast, medium and slow states) over the eps
grid from an independent monolithic simulation of the paper's model.
"""
import pytest

from orchestrator.studies.sweep import run_sweep

# the independent simulation's time scales: (eps1, eps2) -> (t1%_y, t1%_z, t1%_x) [s]
SPEC = {(0.4, 0.5): (0.16, 2.88, 9.08), (0.4, 4.5): (0.16, 6.08, 9.08),
        (1.0, 0.5): (0.68, 3.24, 9.00), (1.0, 4.5): (0.68, 6.17, 9.00)}
GRID = {"controller.eps1": [0.4, 1.0], "controller.eps2": [0.5, 4.5]}


def _sweep(real_fmus, tmp_path, reference, step=None):
    rows = run_sweep("paper-ideal-sweep", GRID, out_dir=tmp_path, workers=1, stop_time=20.0, step=step,
                     fmu_dirs=[next(iter(real_fmus.values())).parent], reference=reference)
    assert [r["status"] for r in rows] == ["completed"] * 4, [r["error"] for r in rows]
    assert (tmp_path / "decay_table.md").is_file()
    return {(float(r["parameters"]["controller.eps1"]), float(r["parameters"]["controller.eps2"])): r["metrics"]
            for r in rows}


def _check_claims(measured, tolerance):
    for point, (ty, tz, tx) in SPEC.items():
        m = measured[point]
        assert m["t1pct_y"] == pytest.approx(ty, abs=tolerance[0]), point
        assert m["t1pct_z"] == pytest.approx(tz, abs=tolerance[1]), point
        assert m["t1pct_x"] == pytest.approx(tx, abs=tolerance[2]), point
        assert m["t5"] == pytest.approx(6.10, abs=0.05), point
    for eps1 in (0.4, 1.0):
        # eps2 barely affects the fast states y ...
        assert measured[(eps1, 0.5)]["t1pct_y"] == pytest.approx(measured[(eps1, 4.5)]["t1pct_y"], abs=0.011)
        # ... while the orientation error z converges faster for smaller eps2
        assert measured[(eps1, 0.5)]["t1pct_z"] < measured[(eps1, 4.5)]["t1pct_z"] - 2.0
    for eps2 in (0.5, 4.5):
        # y converges faster for smaller eps1
        assert measured[(0.4, eps2)]["t1pct_y"] < measured[(1.0, eps2)]["t1pct_y"] - 0.3


def test_reference_sweep_shows_the_papers_claims(real_fmus, tmp_path):
    _check_claims(_sweep(real_fmus, tmp_path, reference=True), tolerance=(0.011, 0.011, 0.011))


@pytest.mark.slow
def test_cosimulated_sweep_shows_the_papers_claims(real_fmus, tmp_path):
    """At the sweep's 0.5 ms master step. The orientation error is the most sensitive to the input
    hold: its t1% comes up to 1.5 s late at eps1 = 0.4 (README, "The eps grid")."""
    _check_claims(_sweep(real_fmus, tmp_path, reference=False), tolerance=(0.011, 1.6, 0.03))
