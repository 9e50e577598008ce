"""benchmarks/revisions.py, the side-by-side per-step cost of two revisions: its mechanics only
(no timing is asserted): a flight in a child process started in a checkout reports a per-step
cost, and a child that would import the orchestrator of another folder refuses to measure."""
import math
import shutil
import subprocess

import pytest

from benchmarks import revisions, trivial

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                reason="no C compiler for the Van der Pol FMU")


@pytest.fixture(scope="module")
def ring(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ring")
    return trivial.scenario(folder, trivial.build(folder / "fmu"), coupled=True, stop_time=0.05)


@pytest.mark.parametrize("algorithm", revisions.ALGORITHMS)
def test_a_flight_reports_its_stepping_cost_per_step(ring, algorithm):
    per_step = revisions.fly(revisions.REPO_ROOT, str(ring), algorithm, "python", 0.05, [])
    assert math.isfinite(per_step) and per_step > 0


def test_the_child_measures_only_the_checkout_it_is_started_in(ring, tmp_path):
    """A folder without its own orchestrator: the child imports the installed one and refuses."""
    with pytest.raises(RuntimeError, match="imported orchestrator from"):
        revisions.fly(tmp_path, str(ring), "gauss-seidel", "python", 0.05, [])


def test_the_default_old_revision_is_the_parent_of_the_first_layout_commit():
    log = subprocess.run(["git", "log", "--format=%H %P %s"], cwd=revisions.REPO_ROOT, capture_output=True,
                         text=True)
    layout = [line.split() for line in log.stdout.splitlines() if line.split(" ", 2)[-1].startswith("layout:")]
    if log.returncode != 0 or not layout:
        pytest.skip("no git history with the layout commits (a shallow or exported checkout)")
    assert revisions.layout_parent() == layout[-1][1]


def test_revision_roots_checks_out_the_old_one_and_removes_it(tmp_path):
    """The side-by-side benchmarks' checkouts (revisions.py, paper_time.py): the old revision in a
    worktree that holds its files, the new one this checkout, and nothing left afterwards."""
    with revisions.revision_roots("HEAD", None, tmp_path) as roots:
        assert roots["new"] == revisions.REPO_ROOT
        assert (roots["old"] / "benchmarks" / "revisions.py").is_file()
        old = roots["old"]
    assert not old.exists()
    listed = subprocess.run(["git", "worktree", "list"], cwd=revisions.REPO_ROOT, capture_output=True, text=True,
                            check=True).stdout
    assert str(old) not in listed
