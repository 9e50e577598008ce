"""Per-instance breakdown of a co-simulation's stepping time: inside each instance's FMI calls, and the master's own share.

Preferred source: the master's own profile, ``orchestrator.master.runner.run(system, profile=True)``,
which puts into ``results.metrics["profile"]``::

    {"instances": {name: {"set_s": float, "do_step_s": float, "get_s": float, "calls": int}},
     "master_s": float, "total_s": float}

Where the installed master has no ``profile`` argument, two fallbacks, each printed with a note:

ctypes timers   after ``Master.__enter__``, each instance's ``fmi2SetReal``/``fmi2DoStep``/
                ``fmi2GetReal`` (the shared library's ctypes functions, which ``Master.run``
                fetches from ``unit.fmu.dll`` when it starts) are replaced by a wrapper that
                adds its wall time to the instance; ``master_s`` is the rest of ``Master.run``.
                This times the whole call (ctypes, pythonfmu's C wrapper, the FMU's Python code);
                the wrappers' own cost (a fraction of a µs per call) lands in the master's share.
                Used when the wrappers see the calls (the master still fetches the functions so).
cProfile        otherwise: cProfile over ``Master.run``. The FMUs' Python code runs in this
                interpreter (pythonfmu's wrapper calls into it), so cProfile sees the functions
                the C wrapper calls (``do_step``, ``get_real``, ``set_real`` of the block class), in
                files named ``qfmi_<FMU>_<hash>_*`` inside each extracted FMU. Their cumulative
                times, summed per FMU and by kind (names with "set", with "get", the rest as
                do_step), are the instances' times; ``master_s`` is the rest. The C side of each
                call then counts to the master, and cProfile's per-call overhead inflates the
                FMUs' Python code several times over, so these shares are indicative only.
"""
from __future__ import annotations

import cProfile
import inspect
import pstats
import re
import time as _time

FALLBACK_NOTE = ("orchestrator.master.runner.run has no profile=True yet: breakdown from timers wrapped around each "
                 "instance's ctypes FMI functions (their own cost, under 1 us per call, counts to the master)")
CPROFILE_NOTE = ("cProfile fallback (no profile=True, and the master's calls bypass unit.fmu.dll): instance "
                 "times are the FMUs' Python entry points only; the C side of each call counts to the master, "
                 "and profiling overhead inflates everything")


def master_has_profile() -> bool:
    """True when ``orchestrator.master.runner.run`` accepts ``profile=True``."""
    from orchestrator.master import runner as master

    try:
        return "profile" in inspect.signature(master.run).parameters
    except (TypeError, ValueError):
        return False


def measure(system) -> dict:
    """The breakdown of one run of ``system``; times in s.

    From the master's own profile where it has one, else from ctypes timers or cProfile (module
    docstring).

    Parameters
    ----------
    system : orchestrator.system.System
        The system to fly (Gauss-Seidel in the benchmark).

    Returns
    -------
    dict
        ``{"source", "instances", "master_s", "total_s", "master_steps"[, "note"]}``; per
        instance ``{"set_s", "do_step_s", "get_s", "calls"}``.

    Raises
    ------
    RuntimeError
        If the run did not complete.
    """
    from orchestrator.master import runner as master

    if master_has_profile():
        results = master.run(system, profile=True)
        _check_completed(results, system)
        profile = dict(results.metrics["profile"])
        profile["source"] = "orchestrator.master.runner profile"
        profile["master_steps"] = results.metrics["master_steps"]
        return profile
    return _ctypes_timers(system) or _cprofile(system)


def _check_completed(results, system) -> None:
    from orchestrator.core.status import RunStatus

    if results.metrics.get("status") != RunStatus.COMPLETED:
        raise RuntimeError(f"{system.name}: run {results.metrics.get('status')}: {results.metrics.get('error')}")


def _timed(function, entry: dict, key: str, count: bool):
    clock = _time.perf_counter

    def timed(*args):
        start = clock()
        status = function(*args)
        entry[key] += clock() - start
        if count:
            entry["calls"] += 1
        return status
    return timed


def _ctypes_timers(system) -> dict | None:
    """The breakdown from timers around the instances' ctypes functions; None if they saw no call."""
    from orchestrator.master.runner import Master

    instances = {name: {"set_s": 0.0, "do_step_s": 0.0, "get_s": 0.0, "calls": 0} for name in system.instances}
    with Master(system) as m:
        for name, unit in m.units.items():
            dll, api = unit.fmu.dll, unit.api
            for function, key in ((api.set_real, "set_s"), (api.do_step, "do_step_s"), (api.get_real, "get_s")):
                setattr(dll, function, _timed(getattr(dll, function), instances[name], key, key == "do_step_s"))
        wall0 = _time.perf_counter()
        results = m.run()
        total = _time.perf_counter() - wall0
    _check_completed(results, system)
    if any(e["calls"] == 0 for e in instances.values()):
        return None
    inside = sum(e["set_s"] + e["do_step_s"] + e["get_s"] for e in instances.values())
    return {"source": "ctypes timers", "note": FALLBACK_NOTE, "instances": instances,
            "master_s": max(0.0, total - inside), "total_s": total,
            "master_steps": results.metrics["master_steps"]}


def _cprofile(system) -> dict:
    from orchestrator.master.runner import Master

    profiler = cProfile.Profile()
    with Master(system) as m:
        prefixes = {name: f"qfmi_{inst.model_description.coSimulation.modelIdentifier}_"
                    for name, inst in system.instances.items()}
        profiler.enable()
        wall0 = _time.perf_counter()
        results = m.run()
        total = _time.perf_counter() - wall0
        profiler.disable()
    _check_completed(results, system)
    stats = pstats.Stats(profiler).stats     # (file, line, name) -> (cc, nc, tt, ct, callers)
    pattern = re.compile(r"(qfmi_[A-Za-z0-9]+_)[0-9a-f]{8}_")

    def fmu_of(filename: str) -> str | None:
        found = pattern.findall(filename.replace("\\", "/"))     # a module or a package of the FMU
        return found[-1] if found else None

    instances = {name: {"set_s": 0.0, "do_step_s": 0.0, "get_s": 0.0, "calls": 0} for name in system.instances}
    by_prefix = {prefix: name for name, prefix in prefixes.items()}
    for (filename, _, function), (_, _, _, _, callers) in stats.items():
        prefix = fmu_of(filename)
        if prefix not in by_prefix:
            continue
        # entry points: the calls coming from outside the FMU's files (from C, inside a ctypes call)
        for caller, (_, nc, _, ct) in callers.items():
            if fmu_of(caller[0]) == prefix:
                continue
            entry = instances[by_prefix[prefix]]
            kind = "set_s" if "set" in function else "get_s" if "get" in function else "do_step_s"
            entry[kind] += ct
            if kind == "do_step_s":
                entry["calls"] += nc
    inside = sum(e["set_s"] + e["do_step_s"] + e["get_s"] for e in instances.values())
    return {"source": "cProfile", "note": CPROFILE_NOTE, "instances": instances,
            "master_s": max(0.0, total - inside), "total_s": total,
            "master_steps": results.metrics["master_steps"]}
