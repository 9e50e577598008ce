"""The compiled fixed-step stepping kernel of the master (issue 20).

``kernel.c`` steps whole stretches of master steps in C, calling the FMUs' own FMI functions;
``build`` compiles it with the system compiler at first use and loads it with ctypes;
``structs`` mirrors its C structures; ``loop.KernelLoop`` says whether it covers a run, lays
the run out for it over the master's own buffers and drives it, returning to Python for
progress, on_step, FMI statuses that are not OK and a full recorder.
"""
from .build import KernelUnavailable, load
from .loop import KernelLoop

__all__ = ["KernelLoop", "KernelUnavailable", "load"]
