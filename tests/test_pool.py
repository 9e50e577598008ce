"""orchestrator/studies/pool.py: tasks in child processes that may die."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from orchestrator.core.status import PointStatus
from orchestrator.studies.pool import Crash, Raised, describe_exit, run_tasks

ROOT = Path(__file__).resolve().parents[1]


def square_or_die(task):
    """Module-level (pickled to the child): dies by ``task["signal"]`` on the attempts listed."""
    marker = Path(task["marker"]) if task.get("marker") else None
    if task.get("signal"):
        attempts = int(marker.read_text()) + 1 if marker.exists() else 1
        marker.write_text(str(attempts))
        if attempts in task["die_on"]:
            os.kill(os.getpid(), task["signal"])
            time.sleep(10)
    if task.get("raise"):
        raise ValueError("bad task")
    return task["x"] ** 2


def test_a_dead_child_fails_only_its_task_and_is_retried_once(tmp_path):
    tasks = [{"x": x} for x in range(5)]
    tasks[1] = {"x": 1, "signal": signal.SIGKILL, "die_on": [1], "marker": str(tmp_path / "a")}     # once
    tasks[3] = {"x": 3, "signal": signal.SIGSEGV, "die_on": [1, 2], "marker": str(tmp_path / "b")}  # always
    retried = []
    answers = run_tasks(square_or_die, tasks, workers=2, on_retry=lambda i, crash: retried.append((i, crash)))
    assert answers[0] == 0 and answers[1] == 1 and answers[2] == 4 and answers[4] == 16
    assert isinstance(answers[3], Crash) and answers[3].exitcode == -signal.SIGSEGV and answers[3].attempts == 2
    assert "crashed (SIGSEGV)" in answers[3].description
    assert sorted(i for i, _ in retried) == [1, 3]
    assert "killed by SIGKILL" in dict(retried)[1].description


def test_an_exception_in_the_task_is_an_answer():
    answers = run_tasks(square_or_die, [{"x": 2, "raise": True}, {"x": 3}], workers=1)
    assert answers[0] == Raised(PointStatus.ERROR, "bad task", "ValueError") and answers[1] == 9


class _SignalledWhilePickled:
    """An answer whose pickling (the child sending it to the parent) brings the child a SIGTERM."""

    def __reduce__(self):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.5)                   # the handler raises here, inside connection.send
        return (int, (7,))


def answer_then_signal(task):
    """Module-level (pickled to the child): an answer that is interrupted while it is sent."""
    return _SignalledWhilePickled()


def test_a_signal_while_the_child_answers_is_an_interrupted_answer_not_a_traceback(capfd):
    answers = run_tasks(answer_then_signal, [0, 1], workers=2)
    assert [a.status for a in answers] == [PointStatus.INTERRUPTED] * 2
    assert all("interrupted by SIGTERM" in a.message for a in answers)
    assert "Traceback" not in capfd.readouterr().err


def test_describe_exit():
    assert describe_exit(-9) == "the worker process was killed by SIGKILL"
    assert describe_exit(3) == "the worker process exited with status 3 without an answer"


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.append(int(entry.name))
    return found


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_children_do_not_outlive_a_killed_parent(tmp_path):
    script = ("import sys, time; sys.path.insert(0, %r); sys.path.insert(0, %r)\n"
              "from orchestrator.studies.pool import run_tasks\nfrom test_pool import sleeper\n"
              "run_tasks(sleeper, [60, 60], workers=2)\n") % (str(ROOT), str(ROOT / "tests"))
    parent = subprocess.Popen([sys.executable, "-c", script])
    children = []
    while len(children) < 2 and parent.poll() is None:
        time.sleep(0.1)
        children = [c for c in _children(parent.pid) if Path(f"/proc/{c}/cmdline").read_bytes().count(b"spawn")]
    assert len(children) == 2
    parent.kill()
    parent.wait()
    deadline = time.monotonic() + 60          # the watchdog polls every 0.5 s
    while any(Path(f"/proc/{c}").exists() and "Z" not in _state(c) for c in children) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(Path(f"/proc/{c}").exists() and "Z" not in _state(c) for c in children)


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "Z"


def sleeper(seconds):
    time.sleep(seconds)
    return seconds
