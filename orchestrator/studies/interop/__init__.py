"""Cross-tool runs: the same system, exported as SSP, in co-simulation masters nobody here wrote.

``cross_check(system, "libcosim")`` exports ``system`` to an SSP archive, runs it in the tool
and in this orchestrator (both Jacobi, the same step) and compares the trajectories::

    python -m orchestrator cross-check paper-ideal --tool libcosim --stop-time 20

Tools (each is optional; ``ToolUnavailable`` says what to install):

``libcosim``  the Open Simulation Platform's libcosim (``pip install libcosimpy``), from the
              ``.ssp`` (``CosimExecution.from_ssp_file``). Its times are integer
              nanoseconds: the step is passed as ``round(step * 1e9)`` (a float step such as
              0.001 silently becomes 0 and crashes). It applies the SSD's component
              ParameterBindings; the values are read back and checked.
``ecos``      ecos (``pip install ecospy``; needs Debian's ``libtbb12``), from the ``.ssp``.
              It ignores inline ParameterBindings, so every parameter and input start value
              is set explicitly (``set_real``/``set_integer`` before ``init``) and read back.
``fmpy-ssp``  fmpy's ``fmpy.ssp.simulation.simulate_ssp`` (fixed-step Jacobi). It ignores
              ParameterBindings: the values go in as its ``parameter_set`` argument.

What the tools do differently (measured; see the README's Interoperability section): all
three are Jacobi masters that set each FMU's inputs from the outputs read right after the
previous ``doStep``. None resolves direct feedthrough at the communication point, which the
orchestrator's Jacobi does (module ``master``): there a feedthrough block's output at t_k is
recomputed from its inputs at t_k before the blocks it feeds step, while in the tools it is
the value read after the block's own step, computed from its inputs at t_(k-1). Every
feedthrough block in a chain therefore adds one step of delay, a difference of first order
in the step (it halves when the step halves). fmpy.ssp also starts every input at 0.0
instead of the connected output's initial value, and ecos and fmpy.ssp accumulate the time
(``t += h``) where libcosim counts integer nanoseconds and the orchestrator computes
``t0 + k h``; both only move the communication points by rounding.

``plain_jacobi`` is that calling order written out on fmpy (no feedthrough resolution,
initial inputs consistent or zero, the tool's time arithmetic); it reproduces each tool's
trajectories, which shows the calling order is the whole difference.

Modules: ``common`` (the tool names, install hints and calling orders, ``tool_results``, the
checks on the system), ``runners`` (``run_libcosim``, ``run_ecos``, ``run_fmpy_ssp``),
``replica`` (``plain_jacobi``) and ``check`` (``cross_check``, ``CrossCheck``,
``run_orchestrator``, ``max_difference``); every public name is importable from here.
"""
from ...core.errors import ToolError
from .check import CrossCheck, cross_check, max_difference, run_orchestrator
from .common import (INSTALL_HINTS, TOOL_CALLING_ORDER, TOOLS, ToolUnavailable, all_outputs, check_steps,
                     position_columns, tool_results)
from .replica import plain_jacobi
from .runners import TOOL_RUNNERS, run_ecos, run_fmpy_ssp, run_libcosim

__all__ = ["CrossCheck", "INSTALL_HINTS", "TOOL_CALLING_ORDER", "TOOL_RUNNERS", "TOOLS", "ToolError",
           "ToolUnavailable", "all_outputs", "check_steps", "cross_check", "max_difference", "plain_jacobi",
           "position_columns", "run_ecos", "run_fmpy_ssp", "run_libcosim", "run_orchestrator", "tool_results"]
