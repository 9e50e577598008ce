"""The "paper printed" numbers of paper's report are the ones docs/model.md §13 prints, and the
report's HTML version embeds its figures."""
from __future__ import annotations

import base64
import re
from pathlib import Path

from orchestrator.studies.paper_printed import BREAKDOWN, GRID, IDEAL, IDEAL_TIMES, PRACTICAL, caption, printed_grid_table
from orchestrator.studies.report_html import markdown_to_html

MODEL = (Path(__file__).resolve().parents[1] / "docs" / "model.md").read_text()


def _row(label: str) -> list[str]:
    line = next(l for l in MODEL.splitlines() if l.startswith(f"| {label} |"))
    return [c.strip() for c in line.strip("|").split("|")][1:]


def test_the_ideal_flight_values_are_those_of_model_md():
    early = _row("‖p~‖ at t = 0, 1, 5, 10 s")[0].removesuffix(" m").split(", ")
    late = _row("‖p~‖ at t = 30, 60, 100, 300 s")[0].removesuffix(" m").split(", ")
    assert [IDEAL_TIMES[t] for t in (0.0, 1.0, 5.0, 10.0)] == early
    assert [IDEAL_TIMES[t] for t in (30.0, 60.0)] == late[:2]
    high, low = _row("max f_i / min f_i (at t ≈ 0)")[0].removesuffix(" N").replace("−", "-").split(" / ")
    assert IDEAL["max_force"].startswith(high + " ") and IDEAL["min_force"].startswith(low + " ")
    t_min, t_max = _row("min / max T")[0].removesuffix(" N").split(" / ")
    assert IDEAL["min_thrust"].startswith(t_min + " ") and IDEAL["max_thrust"].startswith(t_max + " ")
    phi, theta = _row("max abs(φ) / max abs(θ)")[0].removesuffix(" rad").split(" / ")
    assert IDEAL["max_abs_phi"].startswith(phi + " ") and IDEAL["max_abs_theta"].startswith(theta + " ")
    assert IDEAL["rms_position_error_window"].startswith(_row("RMS ‖p~‖ over [100, 300] s")[0].split(" m")[0])


def test_the_grid_is_the_table_of_model_md():
    rows = re.findall(r"^\| (\d\.\d),(\d\.\d) \| (.+) \|$", MODEL, flags=re.M)
    table = {(float(a), float(b)): tuple(float(v) for v in rest.split(" | ")) for a, b, rest in rows}
    assert table == GRID and len(GRID) == 20
    text = printed_grid_table([(0.4, 2.5), (0.3, 1.0)])
    assert "| 0.4,2.5 | 6.10 | 1.73 | 0.92 | 0.513 | 0.16 | 4.74 | 9.08 |" in text
    assert "| 0.3,1 | – | – |" in text                         # not a point of the paper's grid


def test_the_practical_values_are_those_of_model_md():
    rf = _row("noise on p (0.01 m) and η (0.05 rad) only, on the trajectory, m g/4")
    helix = _row("the same")
    for case, row in (("rf", rf), ("helix", helix)):
        _, result, rms, f_cmd, f_act, saturated, mu1 = row
        assert result == "bounded"
        assert PRACTICAL[case]["rms_position_error_window"].startswith(rms.removesuffix(" m") + " ")
        assert PRACTICAL[case]["max_force"].startswith(f_cmd.removesuffix(" N") + " ")
        assert PRACTICAL[case]["max_force_lag"].startswith(f_act.removesuffix(" N") + " ")
        any_rotor, per_rotor = saturated.split(" / ")
        assert PRACTICAL[case]["saturated_fraction_any"].startswith(any_rotor + " ")
        assert PRACTICAL[case]["saturated_fraction_per_rotor"].startswith(per_rotor + " ")
        assert PRACTICAL[case]["min_mu1"].startswith(mu1.removesuffix(" N") + " ")
    for case, trajectory in (("rf", "RF"), ("helix", "helix")):
        (result,) = [r for r in re.findall(rf"^\| printed noise, null ICs, actuator 0 N \| {trajectory} \| ([^|]+) \|",
                                            MODEL, flags=re.M)]
        assert result.strip().removeprefix("diverged at ") in BREAKDOWN[case]


def test_captions_say_what_a_figure_shows():
    assert caption("fig4_errors", "run").startswith("run: Fig. 4: the tracking errors")
    assert caption("heatmap_t5", "grid") == "grid: heat map of t5 over the (ε1, ε2) grid (mean over the points of a cell)"


def test_the_html_report_embeds_its_png_figures(tmp_path):
    png = base64.b64decode("iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mNk+M9QDwADhgGAWjR9awAAAABJRU5ErkJggg==")
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "a.png").write_bytes(png)
    (tmp_path / "report.md").write_text("# Title\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\n![cap](figures/a.png)\n\n"
                                        "![missing](figures/b.pdf)\n")
    page = markdown_to_html(tmp_path / "report.md")
    assert "<title>Title</title>" in page and "<td>1</td>" in page
    assert f'src="data:image/png;base64,{base64.b64encode(png).decode()}"' in page
    assert 'src="figures/b.pdf"' in page                        # another format stays a link
