"""Concurrent builds into one folder (two runs on a fresh checkout, two test workers): each build of
the FMUs (pythonfmu and native, FMI 2.0 and 3.0), the stepping kernel, the reference's C and the test
fixture FMUs, started in two processes at the same moment, succeeds in both, compiles once, and
leaves one intact artefact and no temporary file (orchestrator.core.atomic.build_lock).

Each child process imports what it needs, says it is ready and waits for a common start signal,
so both check for the artefact before either has built it; without the lock both would build.
"""
import hashlib
import json
import subprocess
import sys
import textwrap
import time
import zipfile
from pathlib import Path

import pytest

from orchestrator.core.atomic import BUILD_LOCK_NAME, build_lock, temporary_path
from orchestrator.fmubuild import NoCompilerError, find_compiler

ROOT = Path(__file__).resolve().parents[1]

try:
    find_compiler()
    HAVE_CC = True
except NoCompilerError:
    HAVE_CC = False
needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no C compiler")

# The child's frame: ``setup`` (imports, patching a counter ``builds`` into the build step), then
# the start signal, then ``action`` whose value is printed as JSON with the count.
CHILD = """
import json, pathlib, sys, time
folder, ready, go = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2]), pathlib.Path(sys.argv[3])
builds = []
def counted(function):
    def wrapper(*args, **kwargs):
        builds.append(1)
        return function(*args, **kwargs)
    return wrapper
{setup}
ready.touch()
while not go.exists():
    time.sleep(0.005)
value = {action}
print(json.dumps({{"builds": len(builds), "value": str(value)}}))
"""


def race(tmp_path: Path, folder: Path, setup: str, action: str, n: int = 2) -> list[dict]:
    """Run ``n`` children of ``CHILD`` released at one moment; their JSON answers."""
    code = CHILD.format(setup=textwrap.dedent(setup), action=action)
    go = tmp_path / "go"
    children = []
    for i in range(n):
        ready = tmp_path / f"ready{i}"
        children.append((ready, subprocess.Popen([sys.executable, "-c", code, str(folder), str(ready), str(go)],
                                                 cwd=ROOT / "tests", stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                                 text=True)))
    while not all(ready.exists() for ready, _ in children):
        assert all(child.poll() is None for _, child in children), \
            [child.communicate() for _, child in children if child.poll() is not None]
        time.sleep(0.01)
    go.touch()
    answers = []
    for _, child in children:
        out, err = child.communicate(timeout=600)
        assert child.returncode == 0, err
        answers.append(json.loads(out.strip().splitlines()[-1]))
    return answers


def leftovers(folder: Path) -> list[str]:
    """Hidden files other than the lock (temporary files of a build)."""
    return sorted(p.name for p in folder.rglob(".*") if p.name != BUILD_LOCK_NAME)


def test_build_lock_excludes_another_process(tmp_path):
    # while this process holds the lock, a child asking for it waits; it gets it once released
    code = ("import sys, time; from orchestrator.core.atomic import build_lock\n"
            "with build_lock(sys.argv[1]): print(time.time())")
    with build_lock(tmp_path):
        child = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], cwd=ROOT, stdout=subprocess.PIPE,
                                 text=True)
        time.sleep(1.0)
        assert child.poll() is None            # still waiting for the lock
        released = time.time()
    out, _ = child.communicate(timeout=60)
    assert child.returncode == 0 and float(out) >= released


def test_temporary_path_is_complete_or_absent(tmp_path):
    target = tmp_path / "lib.so"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with temporary_path(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("the compiler failed")
    assert target.read_bytes() == b"old" and leftovers(tmp_path) == []
    with temporary_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp != target
        tmp.write_bytes(b"new")
        assert target.read_bytes() == b"old"
    assert target.read_bytes() == b"new" and leftovers(tmp_path) == []


@pytest.mark.parametrize("fmi,native", [(2, False), (3, False), (2, True), (3, True)])
def test_two_ensure_built_at_once(tmp_path, fmi, native):
    if native and not HAVE_CC:
        pytest.skip("no C compiler for the native FMUs")
    folder = tmp_path / "fmus"
    step = "native_build.build_native_fmu" if native else "build_fmu"     # the one-FMU build step
    setup = f"""
    from orchestrator.fmubuild import cache
    cache.{step} = counted(cache.{step})
    """
    answers = race(tmp_path, folder, setup,
                   f"cache.ensure_built(folder, ['Saturation'], fmi={fmi}, native={native})['Saturation']")
    assert sum(a["builds"] for a in answers) == 1, answers
    assert answers[0]["value"] == answers[1]["value"] == str(folder / "Saturation.fmu")
    manifest = json.loads((folder / "manifest.json").read_text())["fmus"]
    data = (folder / "Saturation.fmu").read_bytes()
    assert manifest["Saturation"]["sha256"] == hashlib.sha256(data).hexdigest()
    assert zipfile.ZipFile(folder / "Saturation.fmu").testzip() is None
    assert leftovers(folder) == []


@needs_cc
def test_two_kernel_builds_at_once(tmp_path):
    folder = tmp_path / "kernel"
    setup = """
    from orchestrator.master.kernel import build
    build._build_dir = lambda: folder
    build.temporary_path = counted(build.temporary_path)
    """
    answers = race(tmp_path, folder, setup, "build.load().qk_version()")
    assert sum(a["builds"] for a in answers) == 1, answers
    assert answers[0]["value"] == answers[1]["value"] == "1"
    assert len(list(folder.glob("qkernel-*.so"))) == 1 and leftovers(folder) == []


@needs_cc
def test_two_reference_c_builds_at_once(tmp_path):
    pytest.importorskip("casadi")
    folder = tmp_path / "build"
    setup = """
    from orchestrator.fmubuild import locations
    locations.DEFAULT_OUT = folder / "fmus"
    from orchestrator.analysis import reference_c
    from orchestrator.analysis.reference import IdealLoop
    reference_c.temporary_path = counted(reference_c.temporary_path)
    """
    answers = race(tmp_path, folder, setup, "reference_c.load(IdealLoop())._name")
    assert sum(a["builds"] for a in answers) == 1, answers
    libraries = list((folder / "reference").glob("qref-*.so"))
    assert len(libraries) == 1 and answers[0]["value"] == answers[1]["value"] == str(libraries[0])
    assert leftovers(folder) == []


def test_two_fixture_builds_at_once(tmp_path):
    folder = tmp_path / "test-fmus"
    setup = """
    from fixtures import fmus
    fmus.FmuBuilder.build_FMU = counted(fmus.FmuBuilder.build_FMU)
    """
    answers = race(tmp_path, folder, setup, "fmus.build_fixture('FxGain', dest=folder)")
    assert sum(a["builds"] for a in answers) == 1, answers
    assert answers[0]["value"] == answers[1]["value"]
    fmu = Path(answers[0]["value"])
    assert zipfile.ZipFile(fmu).testzip() is None and leftovers(folder) == []
