"""Tracing quadmodel's functions with CasADi SX and writing them as C functions.

The native FMUs' equations are not written in C by hand: the Python functions of
``quadmodel`` are called with CasADi SX symbols in place of floats, which records every
arithmetic operation in the order Python performs it, and the recorded graph (with
common-subexpression elimination: a value used twice is computed once) is written out as a
C function, one statement per operation, through :func:`c_function`.

Python evaluates ``a * b + c`` as ``(a * b) + c`` with every operation rounded to double;
so does the C, compiled without floating-point contraction (``-ffp-contract=off``), and the
elementary functions are the C library's, which CPython's ``math`` calls too. So the C
computes the very floats the Python computes.

quadmodel's modules import ``sin``, ``cos``, ... from :mod:`math` (or ``math`` itself); for
the time of a trace :func:`symbolic_math` replaces those module globals by CasADi's and puts
the originals back afterwards (no module stays patched), and it turns off CasADi's
simplification on the fly (which rewrites ``(x / y) * y`` as ``x``). A data-dependent branch cannot be
traced (an SX has no truth value): quadmodel keeps those in small predicate functions
(``thrust_is_singular``, ``tilt_is_singular``), which :func:`recorded_predicates` replaces by
recorders for the time of a trace: each records its arguments, which become further outputs
of the traced function, and returns False; the C then applies the same predicate to them.
"""
from __future__ import annotations

import contextlib
import math
import types
from collections.abc import Callable, Iterator, Sequence

__all__ = ["require_casadi", "symbolic_math", "recorded_predicates", "Kernel", "trace", "c_function", "BlockCode",
           "c_string", "c_double"]

#: the math names quadmodel imports, replaced by CasADi's during a trace
_MATH_NAMES = ("sin", "cos", "tan", "atan", "sqrt", "exp")


def require_casadi():
    """Import CasADi, or explain how to get it.

    Returns
    -------
    module
        The ``casadi`` module.

    Raises
    ------
    ImportError
        With the install command, if CasADi is not installed.
    """
    try:
        import casadi
    except ImportError as error:
        raise ImportError("generating the native FMUs' C code needs CasADi: "
                          "pip install -e '.[native]' (or pip install casadi)") from error
    return casadi


@contextlib.contextmanager
def symbolic_math(modules: Sequence[types.ModuleType]) -> Iterator[None]:
    """Replace the math functions the ``modules`` use by CasADi's, for the time of a ``with``.

    Parameters
    ----------
    modules : sequence of module
        quadmodel modules; each global named like a math function (``sin``, ...) and a global
        ``math`` module are replaced, and restored on exit.

    Yields
    ------
    None
    """
    casadi = require_casadi()
    namespace = types.SimpleNamespace(**{name: getattr(casadi, name) for name in _MATH_NAMES},
                                      pi=math.pi, inf=math.inf)
    saved = []
    simplifying = casadi.GlobalOptions.getSimplificationOnTheFly()
    # CasADi simplifies as it builds, e.g. (x / y) * y to x and sqrt(x) * sqrt(x) to x, which
    # Python's floats do not: the trace must keep every operation as Python performs it.
    casadi.GlobalOptions.setSimplificationOnTheFly(False)
    try:
        for module in modules:
            for name in _MATH_NAMES:
                if name in vars(module):
                    saved.append((module, name, vars(module)[name]))
                    setattr(module, name, getattr(casadi, name))
            if vars(module).get("math") is math:
                saved.append((module, "math", math))
                module.math = namespace
        yield
    finally:
        casadi.GlobalOptions.setSimplificationOnTheFly(simplifying)
        for module, name, value in reversed(saved):
            setattr(module, name, value)


@contextlib.contextmanager
def recorded_predicates(module: types.ModuleType, names: Sequence[str],
                        record: dict[str, list]) -> Iterator[None]:
    """Replace the predicate functions ``names`` of ``module`` by recorders.

    Parameters
    ----------
    module : module
        The module whose functions are replaced (and restored on exit).
    names : sequence of str
        The predicates (functions returning a bool).
    record : dict
        Filled with ``{name: [arguments of call 1, arguments of call 2, ...]}``.

    Yields
    ------
    None
    """
    saved = {name: getattr(module, name) for name in names}

    def recorder(name):
        def predicate(*args):
            record.setdefault(name, []).append(args)
            return False
        return predicate

    try:
        for name in names:
            setattr(module, name, recorder(name))
        yield
    finally:
        for name, function in saved.items():
            setattr(module, name, function)


class Kernel:
    """A traced function: named vector inputs and outputs, and the CasADi function.

    Parameters
    ----------
    name : str
        The C function name.
    inputs : list of (str, int)
        Input names and sizes, in argument order.
    outputs : list of (str, int)
        Output names and sizes, in argument order (after the inputs).
    function : casadi.Function
        The traced SX function.
    """

    def __init__(self, name: str, inputs: list, outputs: list, function):
        self.name, self.inputs, self.outputs, self.function = name, inputs, outputs, function

    def operations(self) -> int:
        """The number of arithmetic operations and function calls of the traced function.

        Returns
        -------
        int
        """
        casadi = require_casadi()
        skip = {casadi.OP_INPUT, casadi.OP_OUTPUT, casadi.OP_CONST}
        f = self.function
        return sum(1 for k in range(f.n_instructions()) if f.instruction_id(k) not in skip)


def trace(name: str, inputs: Sequence[tuple[str, int]], body: Callable[..., dict]) -> Kernel:
    """Trace ``body`` with SX symbol vectors for ``inputs``.

    Parameters
    ----------
    name : str
        The C function name.
    inputs : sequence of (str, int)
        Input names and sizes; ``body`` gets one list of SX scalars per input.
    body : callable
        ``body(*inputs) -> {output name: sequence of SX (or float)}``, in output order.

    Returns
    -------
    Kernel
    """
    casadi = require_casadi()
    symbols = [casadi.SX.sym(arg, size) for arg, size in inputs]
    scalars = [[s[i] for i in range(s.shape[0])] for s in symbols]
    results = body(*scalars)
    outputs, expressions = [], []
    for out_name, values in results.items():
        values = list(values)
        outputs.append((out_name, len(values)))
        expressions.append(casadi.densify(casadi.vertcat(*[casadi.SX(v) for v in values])))
    function = casadi.Function(name, symbols, expressions, [arg for arg, _ in inputs],
                               [out for out, _ in outputs], {"cse": True})
    return Kernel(name, list(inputs), outputs, function)


def c_function(kernel: Kernel) -> str:
    """The C text of a traced function: ``static void <name>(const double *in..., double *out...)``.

    One local per work-vector entry of the CasADi function; every output element is written
    after all inputs were read only if the caller passes distinct arrays (do not alias).

    Parameters
    ----------
    kernel : Kernel
        The traced function.

    Returns
    -------
    str
        The C definition.

    Raises
    ------
    ValueError
        For an operation this writer does not know (the message names it).
    """
    casadi = require_casadi()
    f = kernel.function
    binary = {casadi.OP_ADD: "+", casadi.OP_SUB: "-", casadi.OP_MUL: "*", casadi.OP_DIV: "/"}
    calls = {casadi.OP_SIN: "sin", casadi.OP_COS: "cos", casadi.OP_TAN: "tan", casadi.OP_ATAN: "atan",
             casadi.OP_SQRT: "sqrt", casadi.OP_EXP: "exp", casadi.OP_FLOOR: "floor"}
    lines = []
    used = set()
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        out = f.instruction_output(k)
        arg = f.instruction_input(k)
        if op == casadi.OP_INPUT:
            lines.append(f"    w{out[0]} = {kernel.inputs[arg[0]][0]}[{arg[1]}];")
            used.add(out[0])
        elif op == casadi.OP_OUTPUT:
            lines.append(f"    {kernel.outputs[out[0]][0]}[{out[1]}] = w{arg[0]};")
        elif op == casadi.OP_CONST:
            lines.append(f"    w{out[0]} = {c_double(f.instruction_constant(k))};")
            used.add(out[0])
        elif op in binary:
            lines.append(f"    w{out[0]} = w{arg[0]} {binary[op]} w{arg[1]};")
            used.add(out[0])
        elif op in calls:
            lines.append(f"    w{out[0]} = {calls[op]}(w{arg[0]});")
            used.add(out[0])
        elif op == casadi.OP_NEG:
            lines.append(f"    w{out[0]} = -w{arg[0]};")
            used.add(out[0])
        elif op == casadi.OP_SQ:
            lines.append(f"    w{out[0]} = w{arg[0]} * w{arg[0]};")
            used.add(out[0])
        elif op == casadi.OP_TWICE:
            lines.append(f"    w{out[0]} = w{arg[0]} + w{arg[0]};")
            used.add(out[0])
        elif op == casadi.OP_INV:
            lines.append(f"    w{out[0]} = 1.0 / w{arg[0]};")
            used.add(out[0])
        elif op == casadi.OP_ASSIGN:
            lines.append(f"    w{out[0]} = w{arg[0]};")
            used.add(out[0])
        else:
            raise ValueError(f"{kernel.name}: CasADi operation {op} has no C translation here")
    params = [f"const double *{arg}" for arg, _ in kernel.inputs] + [f"double *{out}" for out, _ in kernel.outputs]
    head = f"static void {kernel.name}({', '.join(params)})\n{{\n"
    locals_ = ""
    if used:
        names = [f"w{i}" for i in sorted(used)]
        locals_ = "".join(f"    double {', '.join(names[i:i + 10])};\n" for i in range(0, len(names), 10))
    unused = "".join(f"    (void){arg};\n" for arg, size in kernel.inputs if size == 0)
    return head + locals_ + unused + "\n".join(lines) + "\n}\n"


def c_string(text: str) -> str:
    """A C string literal of ``text`` (UTF-8; non-ASCII bytes, quotes and backslashes escaped).

    Parameters
    ----------
    text : str
        The text.

    Returns
    -------
    str
        The literal, with its quotes.
    """
    out = []
    for byte in text.encode():
        char = chr(byte)
        if char in '"\\':
            out.append("\\" + char)
        elif 32 <= byte < 127:
            out.append(char)
        else:
            out.append(f'\\{byte:03o}')
    return '"' + "".join(out) + '"'


def c_double(value: float) -> str:
    """A C literal that reads back as exactly ``value`` (repr is the shortest such text).

    Parameters
    ----------
    value : float
        The value.

    Returns
    -------
    str
    """
    value = float(value)
    if math.isnan(value):
        return "NAN"
    if math.isinf(value):
        return "INFINITY" if value > 0 else "(-INFINITY)"
    text = repr(value)
    return f"({text})" if text.startswith("-") else text


class BlockCode:
    """What a block description gives the generator: its traced functions and hand-mirrored C.

    Parameters
    ----------
    kernels : list of native_trace.Kernel
        The traced functions, written as ``static`` C functions.
    state : str
        The members of ``block_state`` (the Python block's STATE_ATTRIBUTES), C declarations.
    derived : str
        The members of ``block_derived`` (what apply_parameters derives), C declarations.
    hooks : str
        The C of the hooks ``apply_parameters``, ``initialize``, ``compute_outputs``, ``step``
        (static functions of those names; a missing one is NULL in QFMI_BLOCK).
    arrays : dict of str to list of str
        Value-reference arrays the hooks use: ``{"INPUTS": ["f1_in", ...]}`` becomes
        ``static const int32_t VRS_INPUTS[4]``.
    constants : dict of str to float
        Constants of the Python code, written as ``#define NAME value`` (exact).
    helpers : tuple of str
        Keys of ``native_codegen.HELPERS`` the block needs besides ``"format"``.
    """

    def __init__(self, kernels, state: str, derived: str, hooks: str, arrays=None, constants=None,
                 helpers=()):
        self.kernels, self.state, self.derived, self.hooks = kernels, state, derived, hooks
        self.arrays = dict(arrays or {})
        self.constants = dict(constants or {})
        self.helpers = tuple(helpers)
