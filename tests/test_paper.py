"""``python -m orchestrator paper --quick``: one report folder whose report.md names every figure."""
import re

import pytest

from orchestrator.cli import main as cli_main
from orchestrator.studies.paper import QUICK, planned_runs


@pytest.fixture(scope="module")
def fmu_dirs(real_fmus):
    return [next(iter(real_fmus.values())).parent]


def _row(report: str, label: str) -> list[str]:
    line = next(l for l in report.splitlines() if l.startswith(f"| {label} |"))
    return [c.strip() for c in line.strip("|").split("|")][1:]


def test_paper_quick_writes_a_report_naming_every_figure_it_draws(fmu_dirs, tmp_path, capsys):
    out = tmp_path / "paper"
    assert cli_main(["-q", "paper", "--quick", "--no-build", "--fmu-dir", str(fmu_dirs[0]), "--workers", "2",
                     "--out", str(out)]) == 0
    report = (out / "report.md").read_text()
    linked = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
    assert linked, "the report shows no figure"
    for rel in linked:                                       # every figure it names exists
        assert (out / rel).is_file(), rel
    drawn = {p.relative_to(out).as_posix() for p in out.rglob("figures/*.png")}
    assert drawn == set(linked)                              # and it names every figure drawn
    # the paper's figures are among them (Figs. 3-7 ideal, 9 and 11 practical, the sweeps, the map)
    for stem in ("fig3_path", "fig4_errors", "fig5_fast_states", "fig6_time_scales", "fig7_thrust_torques",
                 "fig9_path_speed", "fig11_rotor_forces", "sweep_errors", "sweep_time_scales", "sweep_grid_rms",
                 "robustness_survival", "robustness_rms"):
        assert any(rel.endswith(f"/{stem}.png") for rel in linked), stem
    # every table it claims, with measured numbers: the reference values of the ideal flight
    # (an independent monolithic simulation: ||p~|| = 1.116 m at 0 s, 0.6884 m at 1 s)
    printed, reference, cosim = _row(report, "‖p~‖ at 0 s [m]")
    assert float(reference) == pytest.approx(1.116, abs=5e-4) and float(cosim) == pytest.approx(1.116, abs=5e-4)
    assert printed.startswith("1.116 (Fig. 4")                # the paper printed column beside them
    printed, reference, cosim = _row(report, "‖p~‖ at 1 s [m]")
    assert float(reference) == pytest.approx(0.6884, abs=5e-4) and printed.startswith("0.6884")
    # the reference's and the co-simulation's decay tables, and the printed one
    assert report.count("| ε1, ε2 | t5 [s] |") == 3
    # the noise as printed in Section 6 breaks every seed down, by mu1 <= 0
    for case in ("rf", "helix"):
        seeds, broken, _, conditions, printed = _row(report, f"paper-practical-{case}")
        assert "bounded (Figs. 9-11)" in printed
        assert broken == f"{QUICK.breakdown_seeds} of {QUICK.breakdown_seeds}"
        assert conditions == f"mu1 <= 0: {QUICK.breakdown_seeds}"
    # timings of every stage and the total, over all the runs planned
    total = _row(report, "**total**")
    assert int(total[0]) == sum(planned_runs(QUICK).values())
    for stage in ("s5-ideal", "s5-grid", "s6-grid", "s6-robustness"):
        assert (out / stage / "summary.parquet").is_file()
    # a quick report says first that its numbers are not the paper's, and what is missing
    assert report.splitlines()[0].startswith("> **Not the paper's numbers") and "decay rates" in report.splitlines()[0]
    # every figure has a caption saying what it shows; one name for the printed noise
    assert "*paper-ideal (co-simulation): Fig. 3: the flown 3-D path p, the desired path p_d drawn on top" in report
    assert "literal noise" not in report and "Section 6: printed noise, rf" in report
    # report.html: the same report, every figure inline
    page = (out / "report.html").read_text()
    assert page.count('src="data:image/png;base64,') == len(linked) and ".png\"" not in page
    assert "<table>" in page and "paper printed" in page
