"""The ctypes mirrors of the kernel's C structures (``kernel.c``: ``qk_op``, ``qk_entry``, ``qk_run``).

The field order and types are those of the C declarations; ``check_layout`` compares the
sizes with what the compiled library reports, so a drift between the two is an error at load
time, not a wrong result.
"""
from __future__ import annotations

from ctypes import Structure, c_double, c_int32, c_int64, c_void_p, sizeof

__all__ = ["QkOp", "QkEntry", "QkRun", "check_layout", "QK_HOOK", "QK_STATUS", "QK_FULL", "QK_NONFINITE", "QK_READ",
           "ALGORITHM_CODES", "CALL_SET", "CALL_DO_STEP", "CALL_GET", "CALL_GET_RECORDED", "CALL_GET_STATE",
           "CALL_SET_STATE", "ROLE_CODES"]

QK_HOOK, QK_STATUS, QK_FULL, QK_NONFINITE, QK_READ = 1, 2, 3, 4, 5
ALGORITHM_CODES = {"gauss-seidel": 0, "jacobi": 1, "predictor-corrector": 2}
CALL_SET, CALL_DO_STEP, CALL_GET, CALL_GET_RECORDED, CALL_GET_STATE, CALL_SET_STATE = range(6)
#: The roles of a predictor-corrector sweep entry (``PredictorCorrector`` plans) -> the C codes.
ROLE_CODES = {"plain": 0, "held": 1, "restored": 2, "refresh": 3}

_P = c_void_p


class QkOp(Structure):
    """One instance as the kernel steps it (``qk_op``): its FMI functions and buffers."""

    _fields_ = [("fmi", c_int32), ("multiplier", c_int32), ("component", _P),
                ("set_real", _P), ("get_real", _P), ("do_step", _P),
                ("get_state", _P), ("set_state", _P), ("free_state", _P),
                ("n_in", c_int64), ("in_vr", _P), ("in_values", _P), ("in_src", _P),
                ("n_out", c_int64), ("out_vr", _P), ("out_values", _P),
                ("n_recorded", c_int64), ("rec_vr", _P), ("rec_values", _P),
                ("event_needed", _P), ("terminate", _P), ("early_return", _P), ("last_successful_time", _P),
                ("fmu_state", _P)]


class QkEntry(Structure):
    """One entry of a predictor-corrector sweep (``qk_entry``)."""

    _fields_ = [("op", c_int64), ("role", c_int32), ("feedthrough", c_int32),
                ("seg_start", c_int64), ("seg_stop", c_int64)]


class QkRun(Structure):
    """A run as the kernel drives it (``qk_run``): the plan, the buffers and where it stands."""

    _fields_ = [("version", c_int32), ("algorithm", c_int32), ("propagate_each", c_int32),
                ("check_finite", c_int32), ("python_reads", c_int32), ("t0", c_double), ("h", c_double),
                ("n_steps", c_int64), ("record_every", c_int64), ("hook_every", c_int64),
                ("y", _P), ("n_y", c_int64), ("ops", _P),
                ("propagation", _P), ("n_propagation", c_int64), ("step", _P), ("n_step", c_int64),
                ("set_before", _P), ("n_set_before", c_int64), ("read_after", _P), ("n_read_after", c_int64),
                ("readers", _P), ("n_readers", c_int64),
                ("rec_time", _P), ("rec_data", _P), ("rec_index", _P), ("n_columns", c_int64),
                ("rec_capacity", c_int64), ("rec_n", c_int64),
                ("extrapolated", c_int32), ("iterations", c_int32),
                ("predictor", _P), ("n_predictor", c_int64), ("corrector", _P), ("n_corrector", c_int64),
                ("corrected", _P), ("n_corrected", c_int64),
                ("y0", _P), ("yp", _P), ("mean", _P), ("y_previous", _P), ("h_previous", c_double),
                ("connected", _P), ("n_connected", c_int64), ("starts", _P), ("n_groups", c_int64),
                ("errors", _P), ("error_max", _P), ("error_sq", _P), ("last_error", c_double),
                ("error_steps", c_int64),
                ("k", c_int64), ("phase", c_int32), ("sub", c_int32), ("i", c_int64), ("iteration", c_int64),
                ("stop_op", c_int64), ("stop_call", c_int32), ("stop_status", c_int32), ("stop_slot", c_int64)]


def check_layout(lib) -> None:
    """Compare the structure sizes with the compiled library's.

    Parameters
    ----------
    lib : ctypes.CDLL
        The kernel library (``build.load``).

    Raises
    ------
    RuntimeError
        If a size differs (the C and the Python declarations drifted apart).
    """
    for struct, size in ((QkRun, lib.qk_sizeof_run()), (QkOp, lib.qk_sizeof_op()),
                         (QkEntry, lib.qk_sizeof_entry())):
        if sizeof(struct) != size:
            raise RuntimeError(f"the kernel's {struct.__name__} is {size} bytes in C, {sizeof(struct)} in Python")
