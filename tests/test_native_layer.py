"""The native FMI 2.0 / 3.0 layers (fmus/native/) behave call for call as the Python layer.

The test block tests/native/probe.c and its Python twin tests/native/probe.py (and the
direct-feedthrough variant, probe_feedthrough.py / -DPROBE_FEEDTHROUGH) are built as a
pythonfmu FMU and as a native FMU; one call sequence runs on both, and every call's result
and every log message (status, category, text) must be the same: lazy outputs in
initialization mode, parameter errors at exit and in a getter, a model error with its
condition as the log category, non-finite outputs, refused steps, invalid value references,
re-derivation after a parameter change and after setting an FMU state with other
parameters, FMU state get/set/serialize/deserialize, reset.
"""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from orchestrator.fmubuild import build_fmu
from orchestrator.fmubuild.native import build_native_fmu, find_compiler, NoCompilerError

from native_driver import Driver

HERE = Path(__file__).resolve().parent / "native"
VARIANTS = {"Probe": ("probe.py", {}), "ProbeFeedthrough": ("probe_feedthrough.py", {"PROBE_FEEDTHROUGH": "1"})}


def _compiler():
    try:
        return find_compiler()
    except NoCompilerError as error:
        pytest.skip(str(error))


@pytest.fixture(scope="module")
def probe_fmus(tmp_path_factory):
    """{(name, fmi): (pythonfmu FMU, native FMU)}."""
    _compiler()
    out = tmp_path_factory.mktemp("probe")
    block = {"probe.c": (HERE / "probe.c").read_bytes()}
    fmus = {}
    for name, (script, defines) in VARIANTS.items():
        for fmi in (2, 3):
            python = build_fmu(HERE / script, out / f"python{fmi}", fmi=fmi)
            native = build_native_fmu(HERE / script, out / f"native{fmi}", block=block, fmi=fmi, defines=defines)
            fmus[name, fmi] = python, native
    return fmus


def _scenario(d: Driver, name: str) -> None:
    """The calls both FMUs get (``name`` selects one of the scenarios below)."""
    c = d.call
    c("setup", 0.0)
    if name == "refused before initialization":
        c("step", 0.0, 0.1)
        return
    c("enter")
    if name == "parameter error at exit":
        c("set", k=-1.0)
        c("get", "y")                       # initialization mode: a warning only
        c("exit")                           # final: logged as error, instance failed
        c("step", 0.0, 0.1)                 # refused
        c("get", "y")
        c("get", "count", integer=True)
        return
    c("set", k=0.5, u=1.0)
    c("get", "y")
    c("set", n_sub=4)
    c("get", "y")
    c("get", "count", integer=True)
    c("exit")
    t, h = 0.0, 0.25
    for u in (1.0, -2.0, 3.5):
        c("set", u=u)
        c("get", "y")
        c("step", t, h)
        t += h
        c("get", "y")
        c("get", "count", integer=True)
    if name == "stepping":
        c("set", k=2.0, x_max=1e3)          # re-derived before the next step
        c("step", t, h)
        t += h
        c("get", "y")
        c("set", n_sub=0)                   # parameter error in the step
        c("step", t, h)
        c("get", "y")
        c("step", t, h)                     # refused: failed earlier
    elif name == "model error and rollback":
        state = c("get_state")
        c("set", u=100.0)
        c("step", t, h)                     # |x| > x_max: Discard, condition as category
        c("get", "y")
        c("get", "count", integer=True)
        c("step", t, h)                     # refused
        c("set_state", state)
        c("set", u=1.0)
        c("step", t, h)
        c("get", "y")
        data = c("serialize", state)
        c("set", u=2.0, k=3.0)
        c("step", t + h, h)
        c("get", "y")
        restored = c("deserialize", data)
        c("set_state", restored)            # parameters differ: re-derived
        c("step", t, h)
        c("get", "y")
        c("get", "count", integer=True)
        bad = c("deserialize", b"not a state")
        c("set_state", bad)                 # refused: says what the bytes are not
    elif name == "non-finite":
        c("set", x_max=math.inf, u=math.inf)
        c("get", "y")
        c("step", t, h)
        c("get", "y")
        c("step", t, h)
    elif name == "invalid calls":
        c("get_raw", [d.vr["y"], 99])
        c("set_raw", [d.vr["y"], d.vr["u"]], [1.0, 2.0])
        c("get_raw", [d.vr["k"]], True)
        c("step", t, h)
    elif name == "reset":
        c("reset")
        c("setup", 0.0)
        c("enter")
        c("get", "y")
        c("exit")
        c("step", 0.0, h)
        c("get", "y")
    c("terminate")


SCENARIOS = ("refused before initialization", "parameter error at exit", "stepping", "model error and rollback",
             "non-finite", "invalid calls", "reset")


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("name", list(VARIANTS))
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_the_native_layer_answers_every_call_as_the_python_layer(probe_fmus, name, fmi, scenario):
    python_fmu, native_fmu = probe_fmus[name, fmi]
    runs = []
    for path in (python_fmu, native_fmu):
        driver = Driver(path, f"{name}")
        try:
            _scenario(driver, scenario)
        finally:
            driver.close()
        runs.append(driver.events)
    python, native = runs
    assert len(python) == len(native)
    for expected, got in zip(python, native):
        assert got == expected, f"call {expected[0]}{expected[1]}"
    # the scenario exercises what it names (not two silent runs)
    logs = [entry for event in python for entry in event[3]]
    if scenario == "model error and rollback":
        assert any(category == "logModelError:|x| > x_max" for _, category, _ in logs)
        assert any("cannot set FMU state" in text for _, _, text in logs)
    if scenario == "non-finite":
        assert any(category == "logModelError:non-finite output" for _, category, _ in logs)
    if scenario in ("parameter error at exit", "stepping"):
        assert any("must be >= " in text for _, _, text in logs)


@pytest.mark.parametrize("fmi", [2, 3])
def test_other_types_fail_cleanly_in_the_native_layer(probe_fmus, fmi):
    """Boolean / String calls: an error message, the instance failed, no crash (pythonfmu 0.7
    raises inside its wrapper here, which is fmi2Fatal)."""
    _, native = probe_fmus["Probe", fmi]
    d = Driver(native, "Probe")
    try:
        d.call("setup", 0.0)
        d.call("enter")
        d.call("exit")
        assert d.call("get_boolean", [d.vr["y"]]) == [False]
        assert d.call("get_string", [d.vr["y"]]) in ([""], [b""])
        status = d.call("step", 0.0, 0.1)
    finally:
        d.close()
    texts = [text for event in d.events for _, _, text in event[3]]
    assert any("are not readable Boolean variables of Probe (it has" in text for text in texts)
    assert any("are not readable String variables" in text for text in texts)
    assert isinstance(status, str) and "status 2" in status     # the failed instance refuses the step
