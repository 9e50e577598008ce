"""Drive a native block's C hooks (qfmi_block.h) and the Python block's hooks side by side.

No FMI layer is involved: the generated C of a block (native_codegen.block_sources) is
compiled with gcc into a shared object, its ``QFMI_BLOCK`` is read through ctypes, and its
hooks are called on a ``qfmi_block_data`` held here, exactly as the Python block's hooks
(apply_parameters, initialize, compute_outputs, step) are called on an instance of its class.
"""
from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path

from orchestrator.fmubuild.native_codegen import NATIVE_DIR, block_sources

CFLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror"]


class Error(ctypes.Structure):
    _fields_ = [("kind", ctypes.c_int), ("message", ctypes.c_char * 1024), ("condition", ctypes.c_char * 64)]


class Data(ctypes.Structure):
    _fields_ = [("real", ctypes.POINTER(ctypes.c_double)), ("integer", ctypes.POINTER(ctypes.c_int32)),
                ("time", ctypes.c_double), ("start_time", ctypes.c_double), ("state", ctypes.c_void_p),
                ("derived", ctypes.c_void_p), ("error", ctypes.POINTER(Error))]


HOOK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(Data))
STEP = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(Data), ctypes.c_double, ctypes.c_double)


class BlockClass(ctypes.Structure):
    _fields_ = [("model_identifier", ctypes.c_char_p), ("direct_feedthrough", ctypes.c_int),
                ("n_variables", ctypes.c_int32), ("names", ctypes.POINTER(ctypes.c_char_p)),
                ("types", ctypes.POINTER(ctypes.c_ubyte)), ("causalities", ctypes.POINTER(ctypes.c_ubyte)),
                ("real_start", ctypes.POINTER(ctypes.c_double)), ("integer_start", ctypes.POINTER(ctypes.c_int32)),
                ("state_size", ctypes.c_size_t), ("derived_size", ctypes.c_size_t),
                ("apply_parameters", HOOK), ("initialize", HOOK), ("compute_outputs", HOOK), ("step", STEP)]


def compile_block(name: str, folder: Path, extra: tuple = ()) -> ctypes.CDLL:
    """Write the block's sources into ``folder`` and compile them (plus ``extra`` C files) into a shared object."""
    folder.mkdir(parents=True, exist_ok=True)
    for file_name, data in block_sources(name).items():
        (folder / file_name).write_bytes(data)
    shutil.copy(NATIVE_DIR / "qfmi_block.h", folder / "qfmi_block.h")
    sources = sorted(str(p) for p in folder.glob("*.c")) + [str(p) for p in extra]
    library = folder / f"lib{name}.so"
    subprocess.run(["gcc", *CFLAGS, "-o", str(library), *sources, "-lm"], check=True, capture_output=True)
    return ctypes.CDLL(str(library))


class NativeBlock:
    """One instance of a compiled block: its variables and the calls of its hooks."""

    def __init__(self, library: ctypes.CDLL):
        self.cls = BlockClass.in_dll(library, "QFMI_BLOCK")
        n = self.cls.n_variables
        self.names = [self.cls.names[i].decode() for i in range(n)]
        self.vr = {name: i for i, name in enumerate(self.names)}
        self.is_integer = [self.cls.types[i] == 1 for i in range(n)]
        self.real = (ctypes.c_double * n)(*[self.cls.real_start[i] for i in range(n)])
        self.integer = (ctypes.c_int32 * n)(*[self.cls.integer_start[i] for i in range(n)])
        self.state = ctypes.create_string_buffer(max(1, self.cls.state_size))
        self.derived = ctypes.create_string_buffer(max(1, self.cls.derived_size))
        self.error = Error()
        self.data = Data(self.real, self.integer, 0.0, 0.0, ctypes.cast(self.state, ctypes.c_void_p),
                         ctypes.cast(self.derived, ctypes.c_void_p), ctypes.pointer(self.error))

    def __setitem__(self, name, value):
        vr = self.vr[name]
        if self.is_integer[vr]:
            self.integer[vr] = value
        else:
            self.real[vr] = value

    def __getitem__(self, name):
        vr = self.vr[name]
        return self.integer[vr] if self.is_integer[vr] else self.real[vr]

    def call(self, hook: str, *args):
        """Call a hook; None on success (or when the block has no such hook), else (message, condition, kind)."""
        function = getattr(self.cls, hook)
        if not function:
            return None
        if function(ctypes.byref(self.data), *args) == 0:
            return None
        return (self.error.message.decode(), self.error.condition.decode(), self.error.kind)


def python_call(block, hook: str, *args):
    """Call a Python block's hook; None on success, else (detail, condition) as FmuBlock._report reads them."""
    try:
        getattr(block, hook)(*args)
    except ArithmeticError as error:
        return (getattr(error, "message", None) or str(error), getattr(error, "condition", "") or "", 0)
    except ValueError as error:        # ParameterError
        return (str(error), "", 1)
    return None
