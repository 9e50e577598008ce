"""Drive one co-simulation FMU, FMI 2.0 or FMI 3.0, through fmpy by variable name.

Used by the tests that compare runs across FMI versions and hosts (test_fmi3.py,
test_c_host.py). :class:`FmuRunner` hides the API differences that matter here:

==========================  ===============================  ===================================
                            FMI 2.0 (``fmpy.fmi2.FMU2Slave``)  FMI 3.0 (``fmpy.fmi3.FMU3Slave``)
==========================  ===============================  ===================================
instantiate                 ``instantiate(loggingOn, ...)``   ``instantiate(loggingOn, logMessage)``
start time                  ``setupExperiment(startTime)``    ``enterInitializationMode(startTime)``
Real / Integer              ``setReal`` / ``setInteger``      ``setFloat64`` / ``setInt32``
do step                     returns None (raises on error)    returns (event, terminate, early, t)
logger message              printf format + arguments         plain string
==========================  ===============================  ===================================

Every FMI call that returns Discard, Error or Fatal raises ``fmpy.fmi1.FMICallException``
(fmpy's behaviour). FMI 3.0: the FMU's log messages are collected in :attr:`FmuRunner.log`
as ``(status, message)``, status 0 OK .. 4 Fatal; FMI 2.0: fmpy's default logger prints
them (its varargs logger needs fmpy's C proxy, so they are not collected).
"""
from __future__ import annotations

import shutil
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from fmpy import extract, read_model_description

_INTEGER_TYPES = {"Integer", "Int32"}


class FmuRunner:
    """One instance of a co-simulation FMU, initialized and ready to step.

    Args:
        path: the .fmu file (FMI 2.0 or 3.0, detected from modelDescription.xml).
        instance: the instance name.
        start: values set in initialization mode, by variable name (parameters, start
            values, initial inputs); Integer/Int32 variables get ints, the others floats.
        start_time: the start time [s].
    """

    def __init__(self, path: str | Path, instance: str = "inst", start: Mapping[str, float] | None = None,
                 start_time: float = 0.0):
        self.path = Path(path)
        self.md = read_model_description(str(self.path))
        self.fmi = int(self.md.fmiVersion.split(".")[0])
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.vr = {name: v.valueReference for name, v in self.variables.items()}
        self.log: list[tuple[int, str]] = []
        self.unzipdir = extract(str(self.path))
        self._closed = False
        kwargs = dict(guid=self.md.guid, unzipDirectory=self.unzipdir,
                      modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance)
        try:
            if self.fmi == 3:
                from fmpy.fmi3 import FMU3Slave
                self.fmu = FMU3Slave(**kwargs)
                self.fmu.instantiate(loggingOn=True, logMessage=self._log3)
                self.fmu.enterInitializationMode(startTime=start_time)
                self._set_float, self._get_float = self.fmu.setFloat64, self.fmu.getFloat64
                self._set_int = self.fmu.setInt32
            else:
                from fmpy.fmi2 import FMU2Slave
                self.fmu = FMU2Slave(**kwargs)
                self.fmu.instantiate(loggingOn=True, callbacks=None)
                self.fmu.setupExperiment(startTime=start_time)
                self.fmu.enterInitializationMode()
                self._set_float, self._get_float = self.fmu.setReal, self.fmu.getReal
                self._set_int = self.fmu.setInteger
            if start:
                self.set(**start)
            self.fmu.exitInitializationMode()
        except BaseException:
            shutil.rmtree(self.unzipdir, ignore_errors=True)
            raise

    def _log3(self, environment, status, category, message) -> None:
        self.log.append((int(status), message.decode("utf-8", "replace")))

    # ------------------------------------------------------------------ by name
    def vrs(self, names: Iterable[str]) -> list[int]:
        """The value references of ``names``."""
        return [self.vr[name] for name in names]

    def set(self, **values: float) -> None:
        """Set variables by name (Integer/Int32 ones as ints)."""
        floats = {k: v for k, v in values.items() if self.variables[k].type not in _INTEGER_TYPES}
        ints = {k: v for k, v in values.items() if k not in floats}
        if floats:
            self._set_float(self.vrs(floats), [float(v) for v in floats.values()])
        if ints:
            self._set_int(self.vrs(ints), [int(v) for v in ints.values()])

    def get(self, names: Sequence[str]) -> list[float]:
        """Real/Float64 values by name."""
        return list(self._get_float(self.vrs(names)))

    # ------------------------------------------------------------------ by value reference
    def set_real(self, vrs: Sequence[int], values: Sequence[float]) -> None:
        self._set_float(vrs, values)

    def get_real(self, vrs: Sequence[int]) -> list[float]:
        return list(self._get_float(vrs))

    def do_step(self, t: float, h: float) -> None:
        """Advance from ``t`` by ``h``; a Discard (any FMI version) raises FMICallException."""
        self.fmu.doStep(t, h)

    def close(self) -> None:
        """Terminate, free the instance and remove the extracted FMU (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
            shutil.rmtree(self.unzipdir, ignore_errors=True)

    def __enter__(self) -> FmuRunner:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def run(path: str | Path, h: float, n_steps: int, outputs: Sequence[str], start: Mapping[str, float] | None = None,
        sets: Mapping[int, Mapping[str, float]] | None = None, instance: str = "inst") -> list[list[float]]:
    """Run one FMU alone with fixed steps and return its rows ``[t_k, *outputs]``, k = 0..n_steps.

    At each communication point k = 0..n_steps the values ``sets[k]`` are set first, then
    the outputs read (so a direct-feedthrough output sees them), then the FMU steps from
    t_k = k * h. The same sequence as ``tests/c_host/fmi2_host.c``.
    """
    sets = sets or {}
    rows = []
    with FmuRunner(path, instance, start) as fmu:
        out_vr = fmu.vrs(outputs)
        for k in range(n_steps + 1):
            t = k * h
            if k in sets:
                fmu.set(**sets[k])
            rows.append([t] + fmu.get_real(out_vr))
            if k < n_steps:
                fmu.do_step(t, h)
    return rows
