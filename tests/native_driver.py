"""Drive a co-simulation FMU (FMI 2.0 or 3.0) call by call through fmpy, recording everything.

Used by tests/test_native_layer.py to run one call sequence on the pythonfmu FMU and on the
native FMU of the same block and compare: each call's result or failing status, and the log
messages (status, category, text) it produced, in order.
"""
from __future__ import annotations

import math
import shutil
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from orchestrator.fmi import fmu_log as fmi_logging

class Driver:
    """One instance of an FMU; ``call(name, *args)`` runs one FMI call by a neutral name.

    Parameters
    ----------
    path : pathlib.Path
        The .fmu file.
    instance : str
        The instance name (the same for both FMUs compared, so that messages compare).
    """

    def __init__(self, path: Path, instance: str):
        self.description = read_model_description(str(path))
        self.fmi = 3 if self.description.fmiVersion.startswith("3") else 2
        self.folder = extract(str(path))
        self.vr = {v.name: v.valueReference for v in self.description.modelVariables}
        self.instance = instance
        self.events: list = []
        self._log: list = []
        self._handler = lambda name, status, category, text: self._log.append(
            (status, category, text.replace("%%", "%") if self.fmi == 2 else text))
        fmi_logging.add_handler(instance, self._handler)
        identifier = self.description.coSimulation.modelIdentifier
        cls = FMU3Slave if self.fmi == 3 else FMU2Slave
        self.fmu = cls(guid=self.description.guid, unzipDirectory=self.folder, modelIdentifier=identifier,
                       instanceName=instance)
        self.call("instantiate")

    def _instantiate(self):
        if self.fmi == 2:
            self.fmu.instantiate(callbacks=fmi_logging.callbacks(), loggingOn=True)
            return None
        self.fmu.instantiate(loggingOn=True, logMessage=self._log3)
        return None

    def _log3(self, environment, status, category, message):
        self._log.append((status, category.decode() if category else "", message.decode() if message else ""))

    def call(self, name: str, *args, **kwargs):
        """Run one call; record (name, args, result or 'status N', log messages). Return the result."""
        self._log = []
        try:
            result = getattr(self, "_" + name)(*args, **kwargs)
        except FMICallException as error:
            result = f"failed: {error}"
        self.events.append((name, _clean(list(args)) + sorted(kwargs.items()), _clean(result), self._log))
        return result

    # neutral calls -> fmpy
    def _setup(self, start=0.0):
        if self.fmi == 2:
            self.fmu.setupExperiment(startTime=start)
        self._start = start

    def _enter(self):
        if self.fmi == 2:
            return self.fmu.enterInitializationMode()
        return self.fmu.enterInitializationMode(startTime=getattr(self, "_start", 0.0))

    def _exit(self):
        return self.fmu.exitInitializationMode()

    def _set(self, **values):
        for name, value in values.items():
            self._set_raw([self.vr[name]], [value], isinstance(value, int))

    def _set_raw(self, vrs, values, integer=False):
        f = self.fmu
        if self.fmi == 2:
            return (f.setInteger if integer else f.setReal)(vrs, values)
        return (f.setInt32 if integer else f.setFloat64)(vrs, values)

    def _get(self, *names, integer=False):
        return self._get_raw([self.vr[n] for n in names], integer)

    def _get_raw(self, vrs, integer=False):
        f = self.fmu
        if self.fmi == 2:
            return list((f.getInteger if integer else f.getReal)(vrs))
        return list((f.getInt32 if integer else f.getFloat64)(vrs))

    def _get_boolean(self, vrs):
        return list(self.fmu.getBoolean(vrs))

    def _get_string(self, vrs):
        return list(self.fmu.getString(vrs))

    def _step(self, t, h):
        if self.fmi == 2:
            return self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        result = self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        return result[3]  # lastSuccessfulTime

    def _get_state(self):
        return self.fmu.getFMUState() if self.fmi == 3 else self.fmu.getFMUstate()

    def _set_state(self, state):
        return self.fmu.setFMUState(state) if self.fmi == 3 else self.fmu.setFMUstate(state)

    def _serialize(self, state):
        return self.fmu.serializeFMUState(state) if self.fmi == 3 else self.fmu.serializeFMUstate(state)

    def _deserialize(self, data):
        return self.fmu.deserializeFMUState(data) if self.fmi == 3 else self.fmu.deSerializeFMUstate(data)

    def _reset(self):
        return self.fmu.reset()

    def _terminate(self):
        return self.fmu.terminate()

    def close(self):
        """Free the instance and its folder."""
        try:
            self.fmu.freeInstance()
        finally:
            fmi_logging.remove_handler(self.instance, self._handler)
            shutil.rmtree(self.folder, ignore_errors=True)


def _clean(result):
    """What of a call's result compares across FMUs (not opaque state handles or bytes)."""
    if isinstance(result, (list, tuple)):
        return [_clean(v) for v in result]
    if isinstance(result, float) and math.isnan(result):
        return "nan"
    if isinstance(result, (int, float, str)) or result is None:
        return result
    return type(result).__name__
