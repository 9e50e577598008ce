"""``sweep --resume`` takes a point as it is only when its results read back whole and its whole
experiment matches (orchestrator.master.run_identity, docs/reliability.md)."""
import json

import c_test_fmus
import pytest

from fixtures.fmus import build_fixture, write_scenario
from orchestrator import cli
from orchestrator.results.recorder import Results


def main(*argv):
    return cli.main([str(a) for a in argv])


@pytest.fixture
def decay(tmp_path):
    integ, gain = build_fixture("FxIntegrator"), build_fixture("FxGain")
    return write_scenario(tmp_path, [("integ", integ, {"x0": 1.0}), ("gain", gain, {"k": -2.0})],
                          ["integ.x -> gain.u", "gain.y -> integ.u"], name="decay",
                          experiment={"stop_time": 0.5, "step": 0.01})


def _stamps(out):
    return {p.parent.name: p.stat().st_mtime_ns for p in sorted(out.glob("*/metrics.json"))}


def _sweep(decay, out, *extra):
    return main("sweep", decay, "--grid", "gain.k=-1,-2", "--workers", "1", "--out", out, "-q", *extra)


def test_resume_keeps_what_matches_and_runs_again_what_does_not(decay, tmp_path):
    out = tmp_path / "sweep"
    assert _sweep(decay, out, "--results-format", "csv") == 0
    first = _stamps(out)
    assert _sweep(decay, out, "--results-format", "csv", "--resume") == 0
    assert _stamps(out) == first                                 # nothing run again
    # another algorithm is another experiment: every point runs again, with it
    assert _sweep(decay, out, "--results-format", "csv", "--resume", "--algorithm", "jacobi") == 0
    again = _stamps(out)
    assert all(again[k] != first[k] for k in first)
    assert {json.loads((out / k / "metrics.json").read_text())["algorithm"] for k in again} == {"jacobi"}
    # a results file cut short at a line end still parses: its row count gives it away
    victim = sorted(out.glob("*/results.csv"))[0]
    lines = victim.read_text().splitlines(keepends=True)
    victim.write_text("".join(lines[:-5]))
    assert _sweep(decay, out, "--results-format", "csv", "--resume", "--algorithm", "jacobi") == 0
    after = _stamps(out)
    assert after[victim.parent.name] != again[victim.parent.name]
    assert [k for k in after if after[k] == again[k]] == [k for k in again if k != victim.parent.name]
    assert len(Results.read(victim.parent)) == len(lines) - 1


def test_resume_runs_again_a_point_whose_fmu_changed(decay, tmp_path):
    out = tmp_path / "sweep"
    assert _sweep(decay, out) == 0
    first = _stamps(out)
    gain = build_fixture("FxGain")
    copy = tmp_path / "fmus" / "FxGain.fmu"
    copy.parent.mkdir()
    data = bytearray(gain.read_bytes())
    copy.write_bytes(bytes(data) + b"\0")            # the same archive, one byte longer: another file
    text = decay.read_text().replace(str(gain), str(copy))
    assert text != decay.read_text()
    decay.write_text(text)
    assert _sweep(decay, out, "--resume") == 0
    assert all(_stamps(out)[k] != first[k] for k in first)


def test_a_point_that_an_fmu_ended_counts_as_finished(tmp_path):
    fmu = c_test_fmus.build("Terminator", 2, tmp_path / "fmus")
    scenario = tmp_path / "stop.toml"
    scenario.write_text(f'connections = []\n[experiment]\nstop_time = 1.0\nstep = 0.1\n[[instance]]\nname = "stop"\n'
                        f'fmu = "{fmu}"\n')
    out = tmp_path / "sweep"
    command = ("sweep", scenario, "--grid", "stop.terminate_at=0.35,100", "--workers", "1", "--out", out, "-q")
    assert main(*command) == 0
    statuses = [json.loads((out / k / "metrics.json").read_text())["status"] for k in _stamps(out)]
    assert sorted(statuses) == ["completed", "terminated"]
    first = _stamps(out)
    assert main(*command, "--resume") == 0
    assert _stamps(out) == first
