"""The fixed-step loop run by the compiled kernel: ``KernelLoop``.

``KernelLoop.prepare(master, algorithm)`` says whether the kernel covers a run (and why not)
and lays the run out as the kernel's C structures, over the master's own buffers and the FMI
functions fmpy loaded; ``KernelLoop.run`` then drives it: the kernel steps whole stretches and
returns to Python at the communication points where Python has work (``on_step``, progress,
the last point; the recording instants when outputs of the other FMI types are recorded, which
Python reads), on any FMI status that is not OK, when the recorder is full, and when the output
buffer holds a NaN or an infinity at a communication point (if asked), and Python does there what its own loop does (the same
``StatusCheck`` calls, so the same messages, exit codes and partial results).

The kernel covers fixed-step runs of Gauss-Seidel, Jacobi and the predictor-corrector (both
predictors, any number of corrector sweeps, from saved FMU states), multi-rate instances
included, with Real connections. Not covered, so run by the Python loop: step-size control
(``experiment.tolerance``), profiling, connections of the other FMI types, and algorithms it
does not know.
"""
from __future__ import annotations

import ctypes
from ctypes import addressof, byref, c_void_p

import numpy as np

from .build import KernelUnavailable, load
from .structs import (ALGORITHM_CODES, CALL_DO_STEP, CALL_GET_STATE, CALL_SET, CALL_SET_STATE, ROLE_CODES,
                      QK_FULL, QK_HOOK, QK_NONFINITE, QK_READ, QK_STATUS, QkEntry, QkOp, QkRun, check_layout)

__all__ = ["KernelLoop", "HOOK_EVERY"]

#: Master steps between two returns to Python when neither progress nor on_step asks for more
#: (so that signals such as Ctrl-C are seen within a few milliseconds).
HOOK_EVERY = 1000


def _address(function) -> int:
    """The C address of a ctypes function (raises ctypes.ArgumentError for a Python callable)."""
    return ctypes.cast(function, c_void_p).value


def _int64(values) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(values, dtype=np.int64).reshape(-1))


def _pointer(array: np.ndarray) -> int:
    return array.ctypes.data if array.size else 0


class KernelLoop:
    """The compiled fixed-step loop of one run (see the module docstring).

    Attributes
    ----------
    reason : str or None
        Why the kernel does not run this run (None: it does), after ``prepare``.
    run_state : QkRun or None
        The kernel's view of the run (``k`` is the master step it stands at).
    """

    def __init__(self):
        self.reason: str | None = None
        self.run_state: QkRun | None = None
        self._keep: list = []

    # ------------------------------------------------------------------ coverage and layout

    def prepare(self, master, algorithm) -> bool:
        """Lay the run out for the kernel, if it covers it.

        Parameters
        ----------
        master : Master
            The entered master (instances initialized).
        algorithm : GaussSeidel, Jacobi or PredictorCorrector
            Its algorithm, over the master's coupling.

        Returns
        -------
        bool
            True if the kernel will run it; otherwise ``reason`` says why not.
        """
        self.reason = self._uncovered(master, algorithm)
        if self.reason is not None:
            return False
        try:
            self.lib = load()
            check_layout(self.lib)
        except (KernelUnavailable, RuntimeError, AttributeError) as exc:
            self.reason = str(exc)
            return False
        try:
            self._layout(master, algorithm)
        except ctypes.ArgumentError:
            self.reason = "an FMI function is not a C function (wrapped)"
            return False
        return True

    @staticmethod
    def _uncovered(master, algorithm) -> str | None:
        exp = master.experiment
        if getattr(exp, "tolerance", None) is not None:
            return "step-size control (tolerance) runs in the Python loop"
        if master.profile:
            return "profiling times every FMI call in Python"
        if getattr(algorithm, "name", None) not in ALGORITHM_CODES:
            return f"the kernel does not know the algorithm {getattr(algorithm, 'name', algorithm)!r}"
        for name, s in master.units.items():
            if s.typed_inputs or s.typed_connected:
                return f"{name} has connections of a type other than Real"
        return None

    def _op(self, s, get_args) -> QkOp:
        dll, api = s.fmu.dll, s.api
        op = QkOp()
        op.fmi, op.multiplier = api.fmi, s.multiplier
        op.component = s.fmu.component
        op.set_real, op.get_real = _address(getattr(dll, api.set_real)), _address(getattr(dll, api.get_real))
        op.do_step = _address(getattr(dll, api.do_step))
        if s.can_get_and_set_state:
            get, set_, free = s.state_functions()
            op.get_state, op.set_state, op.free_state = _address(get), _address(set_), _address(free)
        src = _int64(s.in_src)
        self._keep.append(src)
        op.n_in, op.in_vr, op.in_values, op.in_src = s.n_in, addressof(s.in_vr), addressof(s.in_values), _pointer(src)
        op.n_out, op.out_vr, op.out_values = get_args[2], addressof(get_args[1]), addressof(get_args[3])
        rec = s.get_recorded_args
        op.n_recorded, op.rec_vr, op.rec_values = rec[2], addressof(rec[1]), addressof(rec[3])
        op.event_needed, op.terminate = addressof(s.event_needed), addressof(s.terminate_requested)
        op.early_return, op.last_successful_time = addressof(s.early_return), addressof(s.last_successful_time)
        op.fmu_state = addressof(s.fmu_state)
        return op

    def _layout(self, master, algorithm) -> None:
        exp = master.experiment
        coupling = algorithm.coupling
        names = list(master.units)
        self.units = [master.units[n] for n in names]
        position = {n: j for j, n in enumerate(names)}
        get_args = {op.unit.name: op.get_args for op in coupling.ops(names)}
        ops = (QkOp * len(names))(*[self._op(master.units[n], get_args[n]) for n in names])
        self._keep.append(ops)

        def indices(op_list) -> np.ndarray:
            array = _int64([position[op.unit.name] for op in op_list])
            self._keep.append(array)
            return array

        r = QkRun()
        r.version = 1
        r.algorithm = ALGORITHM_CODES[algorithm.name]
        r.propagate_each = int(master.schedule.propagate_each_step)
        r.python_reads = int(bool(master._typed_records))     # recorded outputs of the other FMI types
        r.t0, r.h, r.n_steps, r.record_every = exp.start_time, exp.step, exp.n_steps, exp.steps_per_output
        self.progress_every = max(1, exp.n_steps // 500)
        r.hook_every = 1 if master.on_step is not None else (self.progress_every if master.progress is not None
                                                            else HOOK_EVERY)
        r.y, r.n_y, r.ops = master.y_np.ctypes.data, len(master.y_np), addressof(ops)
        for field, op_list in (("propagation", master._propagation), ("step", algorithm.step_ops),
                               ("set_before", getattr(algorithm, "set_before", ())),
                               ("read_after", getattr(algorithm, "read_after", ()))):
            array = indices(op_list)
            setattr(r, field, _pointer(array))
            setattr(r, "n_" + field, len(array))
        readers = _int64([position[s.name] for s in self.units if s.n_recorded])
        self._keep.append(readers)
        r.readers, r.n_readers = _pointer(readers), len(readers)
        rec = master.recorder
        self.recorder = rec
        index = _int64(rec.indices)
        self._keep.append(index)
        r.rec_index, r.n_columns = _pointer(index), len(index)
        self._point_recorder(r)
        if r.algorithm == ALGORITHM_CODES["predictor-corrector"]:
            self._layout_corrector(r, algorithm, position)
        self.run_state = r
        self.ops = ops
        self.algorithm = algorithm

    def _point_recorder(self, r: QkRun) -> None:
        rec = self.recorder
        if not (rec.time.flags.c_contiguous and rec.data.flags.c_contiguous):
            raise ValueError("the recorder's arrays are not contiguous")
        r.rec_time, r.rec_data = rec.time.ctypes.data, rec.data.ctypes.data
        r.rec_capacity, r.rec_n = len(rec.time), rec.n - rec.base

    def _layout_corrector(self, r: QkRun, algorithm, position: dict) -> None:
        r.extrapolated = int(algorithm.predictor == "extrapolated")
        r.iterations = algorithm.iterations

        def entries(plan):
            rows = []
            for op, role, feedthrough, segment in plan:
                start, stop = (segment.start, segment.stop) if segment is not None else (-1, -1)
                rows.append(QkEntry(position[op.unit.name], ROLE_CODES[role], int(bool(feedthrough)), start, stop))
            array = (QkEntry * max(1, len(rows)))(*rows)
            self._keep.append(array)
            return addressof(array), len(rows)

        r.predictor, r.n_predictor = entries(algorithm.predictor_plan)
        r.corrector, r.n_corrector = entries(algorithm.corrector_plan)
        corrected = _int64([position[op.unit.name] for op in algorithm.corrected])
        self._keep.append(corrected)
        r.corrected, r.n_corrected = _pointer(corrected), len(corrected)
        for field in ("y0", "yp", "mean", "y_previous"):
            setattr(r, field, getattr(algorithm, field).ctypes.data)
        r.h_previous = algorithm.h_previous or 0.0
        connected, starts = _int64(algorithm.connected), _int64(algorithm.starts)
        algorithm.last_errors = np.zeros(len(algorithm.names))
        self._keep += [connected, starts]
        r.connected, r.n_connected = _pointer(connected), len(connected)
        r.starts, r.n_groups = _pointer(starts), len(starts)
        r.errors, r.error_max = _pointer(algorithm.last_errors), _pointer(algorithm.error_max)
        r.error_sq = _pointer(algorithm.error_sq)
        r.last_error, r.error_steps = algorithm.last_error, algorithm.error_steps

    # ------------------------------------------------------------------ running

    def _sync(self, master) -> None:
        """The master's and the algorithm's fields from where the kernel stands."""
        r = self.run_state
        k = r.k
        master.k = k
        master.steps_done = k
        master.simulated_time = k * master.experiment.step
        self.recorder.n = self.recorder.base + r.rec_n
        if r.algorithm == ALGORITHM_CODES["predictor-corrector"]:
            a = self.algorithm
            a.h_previous = r.h_previous if r.h_previous else None
            a.last_error, a.error_steps = r.last_error, r.error_steps

    def run(self, master, on_full=None, on_nonfinite=None) -> None:
        """Step the prepared run from its start to its stop time (the fixed-step loop's contract).

        Parameters
        ----------
        master : Master
            The master ``prepare`` was given.
        on_full : callable, optional
            Called with the master when the recorder is full; it must make room (the recorder's
            arrays may be replaced). Default: a streaming recorder streams its window and
            starts it over (``Recorder.spill``), any other grows.
        on_nonfinite : callable, optional
            Checks the output buffer at every communication point, in C, and is called with the
            time t when a slot of it is NaN or infinite (after the propagation and the reading of
            the recorded outputs, before the row is recorded); it raises, or returns to go on.
            None: no check.

        Raises
        ------
        SimulationError, Termination
            As the status checks of the Python loop raise them.
        """
        r = self.run_state
        step_fn = self.lib.qk_run_steps
        state = byref(r)
        h, t0, n_steps = r.h, r.t0, r.n_steps
        progress, on_step, progress_every = master.progress, master.on_step, self.progress_every
        coupling = self.algorithm.coupling
        r.check_finite = int(on_nonfinite is not None)
        while True:
            code = step_fn(state)
            self._sync(master)
            if code == QK_HOOK:
                k = r.k
                t = t0 + k * h
                stream = self.recorder.stream      # the rows streamed to disk (results.rowstream)
                if stream is not None and stream.due():
                    self.recorder.flush()
                if on_step is not None:
                    on_step(t, master)
                if progress is not None and k % progress_every == 0:
                    progress(t)
                if k == n_steps:
                    return
            elif code == QK_STATUS:
                s = self.units[r.stop_op]
                call, status = r.stop_call, r.stop_status
                if call == CALL_DO_STEP:
                    coupling.check_step(status, s)
                elif call in (CALL_GET_STATE, CALL_SET_STATE):
                    which = "Get" if call == CALL_GET_STATE else "Set"
                    coupling.check(status, s, f"fmi2{which}FMUstate" if s.api.fmi == 2 else f"fmi3{which}FMUState")
                else:
                    coupling.check(status, s, s.api.set_real if call == CALL_SET else s.api.get_real)
            elif code == QK_READ:
                master._read_typed_recorded()
            elif code == QK_FULL:
                (on_full or _make_room)(master)
                self._point_recorder(r)
            elif code == QK_NONFINITE:
                on_nonfinite(t0 + r.k * h)
            else:
                raise RuntimeError(f"the stepping kernel stopped with code {code}")


def _make_room(master) -> None:
    """Stream a streaming recorder's window and start it over; double any other's capacity."""
    rec = master.recorder
    if rec.stream is not None:
        rec.spill()
        return
    n = len(rec.time)
    time, data = np.empty(2 * n), np.empty((2 * n, rec.data.shape[1]))
    time[:n], data[:n] = rec.time, rec.data
    rec.time, rec.data = time, data
