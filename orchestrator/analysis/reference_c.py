"""The monolithic reference's right-hand side as generated C: traced from ``IdealLoop``, compiled at first use.

The Python right-hand side of the ideal loop (``reference.IdealLoop.derivatives``, which
calls quadmodel's controller law, plant and trajectory) is traced with CasADi SX symbols for
the time, the state and the parameters, and written out as C by the generator of the native
FMUs (``orchestrator.fmubuild.native_trace``: one C statement per Python operation, compiled
without floating-point contraction, so the C computes the very floats the Python computes; a
test compares them bit for bit on random states). No equation is written in C by hand, and
nothing of the co-simulation master is involved: the reference stays independent of the
master, but not of the model.

The same library integrates: ``dop853.c`` (beside this module, appended to the generated C) is
scipy's DOP853 (the class ``solve_ivp(method="DOP853")`` steps, with scipy's own Butcher
tableau passed in at run time) stepped in C the way ``reference.integrate_segment`` steps it,
calling the generated right-hand side directly: :meth:`CompiledLoop.integrate_segment`. Its
steps are scipy's up to the rounding of the sums (the C sums in index order, numpy's dot
products in its own), so a whole integration agrees with the Python one to about 1e-12, not
bit for bit (tests/test_reference_c.py).

The singularity predicates of the law (``thrust_is_singular``, ``tilt_is_singular``) cannot be
traced; their arguments are further outputs of the C function, and :class:`CompiledLoop`
applies quadmodel's own predicates to them and raises quadmodel's own errors, in the Python
order.

The library (``qref_rhs`` and ``qref_outputs``, one per trajectory kind) is compiled with the
system C compiler (``$CC``, cc, gcc or clang, as the native FMUs) into
``<build>/reference/qref-<hash>.so`` (the hash over the generated source, the compiler and its
flags; compiled once under the folder's build lock, to a temporary name renamed into place, so
concurrent sweep workers compile it once and never load a half-written file). Without a compiler (or without CasADi) :func:`available` says why,
and the reference keeps the Python right-hand side.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
import warnings
from pathlib import Path

import numpy as np

from quadmodel import controller as qcontroller
from quadmodel import plant as qplant
from quadmodel import rotation as qrotation
from quadmodel import trajectory as qtrajectory
from quadmodel.controller import GAIN_NAMES, Controller, thrust_error, thrust_is_singular, tilt_error, tilt_is_singular
from quadmodel.plant import Plant

from ..core.atomic import build_lock, temporary_path

__all__ = ["RHS_PYTHON", "RHS_C", "FLAGS", "ReferenceCUnavailable", "parameter_layout", "generate_source",
           "library_path", "load", "available", "dop853_tableau", "CompiledLoop"]

#: The names of the two right-hand sides (``metrics["rhs"]`` of a reference run).
RHS_PYTHON, RHS_C = "python", "c"
#: Compiler flags: every multiply and add rounded on its own, as in Python (as for the native FMUs).
FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")
#: The plant attributes the traced ``Plant.derivatives`` reads.
PLANT_ATTRIBUTES = ("m", "l", "Ixx", "Iyy", "Izz", "kappa", "g")
_N_STATE = 24
_PREDICATES = ("thrust_is_singular", "tilt_is_singular")
_TILT = qcontroller.TILT_LIMIT_COS

#: The hand-written integrator appended to the generated C (scipy's DOP853 stepped in C).
INTEGRATOR = Path(__file__).resolve().with_name("dop853.c")
# qref_dop853's return values (dop853.c)
_FINISHED, _TOO_SMALL_STEP, _SINGULAR = 0, 1, 2

_loaded: dict[Path, ctypes.CDLL] = {}
_sources: dict[tuple, str] = {}


class ReferenceCUnavailable(RuntimeError):
    """The generated C right-hand side cannot be used here (the message says why)."""


def parameter_layout(loop) -> list[tuple[str, str, int]]:
    """The parameter vector of the C functions: ``(group, name, size)`` in order.

    Groups: ``plant`` (``PLANT_ATTRIBUTES``), ``gain`` (the controller's derived gains, in
    ``GAIN_NAMES`` order, a tuple gain with its size) and ``trajectory`` (the loop's trajectory
    parameters but ``kind``, sorted by name).

    Parameters
    ----------
    loop : orchestrator.analysis.reference.IdealLoop
        A loop (its values fix the sizes and the trajectory parameter names).

    Returns
    -------
    list of (str, str, int)
    """
    layout = [("plant", name, 1) for name in PLANT_ATTRIBUTES]
    for name in GAIN_NAMES:
        value = getattr(loop.law, name)
        layout.append(("gain", name, len(value) if isinstance(value, tuple) else 1))
    layout += [("trajectory", name, 1) for name in sorted(loop.trajectory_params) if name != "kind"]
    return layout


def _parameter_values(loop, layout) -> np.ndarray:
    """The loop's parameter vector in ``layout`` order: the very floats its Python RHS uses."""
    values = []
    for group, name, size in layout:
        if group == "plant":
            value = getattr(loop.plant, name)
        elif group == "gain":
            value = getattr(loop.law, name)
        else:
            value = loop.trajectory_params[name]
        values += list(value) if size > 1 else [value]
    return np.array([float(v) for v in values], dtype=np.float64)


def _symbolic_loop(loop, p: list):
    """A copy of ``loop`` whose parameters are the SX scalars ``p`` (in ``parameter_layout`` order)."""
    layout = parameter_layout(loop)
    values, i = {}, 0
    for group, name, size in layout:
        values[group, name] = tuple(p[i:i + size]) if size > 1 else p[i]
        i += size
    symbolic = type(loop).__new__(type(loop))
    symbolic.plant = Plant.__new__(Plant)
    for name in PLANT_ATTRIBUTES:
        setattr(symbolic.plant, name, values["plant", name])
    symbolic.law = Controller.__new__(Controller)
    symbolic.law.set_gains({name: values["gain", name] for name in GAIN_NAMES})
    symbolic.trajectory_params = {name: values["trajectory", name] for _, name, _ in layout
                                  if ("trajectory", name) in values} | {"kind": loop.trajectory_kind}
    symbolic.trajectory_kind = loop.trajectory_kind
    tp = symbolic.trajectory_params
    symbolic.rf = (tp["sigma_o"], tp["gamma"], tp["alpha"])
    symbolic.names = loop.names
    return symbolic


def generate_source(loop) -> str:
    """The C source of the loop's right-hand side and recorded outputs (for its trajectory kind).

    Exported: ``qref_rhs(t, y, p, dy, thrust, tilt)`` (``y`` and ``dy`` 24 values; ``thrust`` 1
    and ``tilt`` 2: the arguments of the singularity predicates) and
    ``qref_outputs(n, t, y, p, out, thrust, tilt)`` (``n`` samples at once, ``out`` the values
    of ``IdealLoop.columns()``), and ``qref_sizes(sizes)`` (state, parameters, outputs).

    Parameters
    ----------
    loop : orchestrator.analysis.reference.IdealLoop
        The loop (its kind and parameter layout; the parameter values are not in the source).

    Returns
    -------
    str
        The C text.
    """
    layout = parameter_layout(loop)
    key = (loop.trajectory_kind, tuple(layout), len(loop.columns()))
    if key not in _sources:
        _sources[key] = _generate(loop, layout)
    return _sources[key]


def _generate(loop, layout) -> str:
    from ..fmubuild.native_trace import c_function, recorded_predicates, symbolic_math, trace

    n_p = sum(size for _, _, size in layout)
    n_out = len(loop.columns())

    def body(method):
        def traced(t, y, p):
            record = {}
            with recorded_predicates(qcontroller, _PREDICATES, record):
                values = method(_symbolic_loop(loop, p), t[0], list(y))
            return {"out": values, "thrust": [record["thrust_is_singular"][0][0]],
                    "tilt": list(record["tilt_is_singular"][0])}
        return traced

    inputs = [("t", 1), ("y", _N_STATE), ("p", n_p)]
    with symbolic_math([qcontroller, qplant, qtrajectory, qrotation]):
        rhs = trace("ideal_rhs", inputs, body(lambda sym, t, y: sym.derivatives(t, y)))
        outputs = trace("ideal_outputs", inputs, body(lambda sym, t, y: sym.outputs(t, y)))
    layout_text = ", ".join(f"{group}.{name}[{size}]" for group, name, size in layout)
    return f"""/* Generated by orchestrator.analysis.reference_c from reference.IdealLoop (trajectory kind
 * {loop.trajectory_kind}); do not edit. Parameters: {layout_text} */
#include <math.h>
#include <stdint.h>

{c_function(rhs)}
{c_function(outputs)}
void qref_rhs(const double *t, const double *y, const double *p, double *dy, double *thrust, double *tilt)
{{
    ideal_rhs(t, y, p, dy, thrust, tilt);
}}

void qref_outputs(int64_t n, const double *t, const double *y, const double *p, double *out, double *thrust,
                  double *tilt)
{{
    for (int64_t k = 0; k < n; k++)
        ideal_outputs(t + k, y + k * {_N_STATE}, p, out + k * {n_out}, thrust + k, tilt + 2 * k);
}}

void qref_sizes(int64_t *sizes)
{{
    sizes[0] = {_N_STATE};
    sizes[1] = {n_p};
    sizes[2] = {n_out};
}}
"""


def _compiler() -> list[str]:
    from ..fmubuild.native import NoCompilerError, find_compiler

    try:
        return find_compiler()
    except NoCompilerError as error:
        raise ReferenceCUnavailable(str(error)) from None


def library_path(source: str, compiler: list[str]) -> Path:
    """Where the library of ``source`` compiled by ``compiler`` lives.

    Parameters
    ----------
    source : str
        The generated C (:func:`generate_source`).
    compiler : list of str
        The compiler command.

    Returns
    -------
    pathlib.Path
        ``<build>/reference/qref-<hash>.so``.
    """
    from ..fmubuild.locations import DEFAULT_OUT

    digest = hashlib.sha256(source.encode())
    digest.update("\0".join([*compiler, *FLAGS]).encode())
    return DEFAULT_OUT.parent / "reference" / f"qref-{digest.hexdigest()[:16]}.so"


def _compile(source: str, compiler: list[str], out: Path) -> None:
    try:
        with build_lock(out.parent):
            if out.is_file():         # another process compiled it while this one waited
                return
            fd, c_file = tempfile.mkstemp(prefix=".qref-", suffix=".c", dir=out.parent)
            try:
                with os.fdopen(fd, "w") as handle:
                    handle.write(source)
                with temporary_path(out) as tmp:
                    done = subprocess.run([*compiler, *FLAGS, "-o", str(tmp), c_file, "-lm"], capture_output=True,
                                          text=True)
                    if done.returncode != 0:
                        raise ReferenceCUnavailable(f"{Path(compiler[0]).name} failed on the reference's generated "
                                                    f"C: {(done.stderr or done.stdout).strip()[-400:]}")
            finally:
                os.unlink(c_file)
    except OSError as exc:
        raise ReferenceCUnavailable(f"cannot build the reference's C into {out.parent}: {exc}") from None


def load(loop) -> ctypes.CDLL:
    """The compiled right-hand side of the loop's kind and layout, compiled first if needed.

    Parameters
    ----------
    loop : orchestrator.analysis.reference.IdealLoop
        The loop.

    Returns
    -------
    ctypes.CDLL
        With ``qref_rhs``, ``qref_outputs``, ``qref_sizes`` and ``qref_dop853``.

    Raises
    ------
    ReferenceCUnavailable
        No C compiler or no CasADi, or the compilation or loading failed.
    """
    try:
        source = generate_source(loop) + "\n" + INTEGRATOR.read_text()
    except ImportError as error:
        raise ReferenceCUnavailable(str(error)) from None
    compiler = _compiler()
    path = library_path(source, compiler)
    if path in _loaded:
        return _loaded[path]
    if not path.is_file():
        _compile(source, compiler, path)
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        raise ReferenceCUnavailable(f"cannot load {path}: {exc}") from None
    pointer = ctypes.c_void_p
    lib.qref_rhs.argtypes = [pointer] * 6
    lib.qref_rhs.restype = None
    lib.qref_outputs.argtypes = [ctypes.c_int64] + [pointer] * 6
    lib.qref_outputs.restype = None
    lib.qref_sizes.argtypes = [pointer]
    lib.qref_sizes.restype = None
    lib.qref_dop853.argtypes = [ctypes.c_double, ctypes.c_double, pointer, ctypes.c_int64, pointer, ctypes.c_double,
                                ctypes.c_double, pointer, pointer, ctypes.c_double, pointer, pointer, pointer, pointer]
    lib.qref_dop853.restype = ctypes.c_int64
    _loaded[path] = lib
    return lib


def available(loop) -> str | None:
    """Why the generated C right-hand side cannot be used for ``loop``, or None if it can.

    Parameters
    ----------
    loop : orchestrator.analysis.reference.IdealLoop
        The loop.

    Returns
    -------
    str or None
        The reason (no compiler, no CasADi, a failed compilation), or None.
    """
    try:
        load(loop)
    except ReferenceCUnavailable as error:
        return str(error)
    return None


def dop853_tableau() -> np.ndarray:
    """The Butcher tableau of scipy's ``DOP853`` class, packed as ``dop853.c`` reads it.

    A (16 x 16: the class's ``A``, ``B`` as row 12 and ``A_EXTRA`` as rows 13-15), C (16: ``C``,
    1 for the stage at t + h, ``C_EXTRA``), ``E3`` and ``E5`` (13 each), ``D`` (4 x 16).

    Returns
    -------
    numpy.ndarray
        362 float64 values.

    Raises
    ------
    ReferenceCUnavailable
        This scipy's tableau has other sizes than the C is written for.
    """
    from scipy.integrate import DOP853 as method

    sizes = [(method.A, (12, 12)), (method.B, (12,)), (method.A_EXTRA, (3, 16)), (method.C, (12,)),
             (method.C_EXTRA, (3,)), (method.E3, (13,)), (method.E5, (13,)), (method.D, (4, 16))]
    if any(np.shape(values) != shape for values, shape in sizes):
        raise ReferenceCUnavailable("this scipy's DOP853 tableau has other sizes than orchestrator/analysis/dop853.c "
                                    "is written for")
    a = np.zeros((16, 16))
    a[:12, :12], a[12, :12], a[13:] = method.A, method.B, method.A_EXTRA
    c = np.concatenate([method.C, [1.0], method.C_EXTRA])
    return np.concatenate([a.ravel(), c, method.E3, method.E5, np.ravel(method.D)]).astype(np.float64)


class CompiledLoop:
    """``rhs`` and ``outputs`` of an ``IdealLoop`` evaluated by its generated C.

    Equal to the loop's own methods bit for bit (tests/test_reference_c.py), with the same
    ModelError (message and time) where the law is singular.

    Parameters
    ----------
    loop : orchestrator.analysis.reference.IdealLoop
        The loop; its parameters are read once (the very floats its Python methods use).

    Raises
    ------
    ReferenceCUnavailable
        As :func:`load`.
    """

    def __init__(self, loop):
        self.loop = loop
        self.lib = load(loop)
        self.parameters = _parameter_values(loop, parameter_layout(loop))
        sizes = np.zeros(3, dtype=np.int64)
        self.lib.qref_sizes(sizes.ctypes.data)
        if tuple(sizes) != (_N_STATE, len(self.parameters), len(loop.columns())):
            raise ReferenceCUnavailable(f"the compiled reference has sizes {tuple(sizes)}, the loop needs "
                                        f"{(_N_STATE, len(self.parameters), len(loop.columns()))}")
        self._t, self._y, self._dy, self._checks = np.zeros(1), np.zeros(_N_STATE), np.zeros(_N_STATE), np.zeros(3)
        self._p = self.parameters.ctypes.data
        self._tableau = dop853_tableau()
        # the call's arguments built once (ctypes converts nothing per call; the arrays are reused)
        self._call = self.lib.qref_rhs
        self._args = tuple(ctypes.c_void_p(a) for a in (self._t.ctypes.data, self._y.ctypes.data, self._p,
                                                          self._dy.ctypes.data, self._checks.ctypes.data,
                                                          self._checks[1:].ctypes.data))

    def _check(self, t: float, y, thrust: float, cos_phi: float, cos_theta: float) -> None:
        """Raise the error the Python law raises (thrust first, then tilt), if any."""
        if thrust_is_singular(thrust):
            raise thrust_error(self.loop.law.m, thrust, t)
        if tilt_is_singular(cos_phi, cos_theta):
            raise tilt_error(float(y[6]), float(y[7]), t)

    def rhs(self, t: float, y) -> np.ndarray:
        """The time derivative of the loop's state (as ``IdealLoop.rhs``).

        Parameters
        ----------
        t : float
            Time, s.
        y : numpy.ndarray
            The 24 states.

        Returns
        -------
        numpy.ndarray
            dy/dt.

        Raises
        ------
        quadmodel.ModelError
            The control law is singular at this state.
        """
        self._t[0] = t
        self._y[:] = y
        self._call(*self._args)
        thrust, cos_phi, cos_theta = self._checks.tolist()
        if not (thrust > 0.0 and cos_phi >= _TILT and cos_theta >= _TILT):
            self._check(t, y, thrust, cos_phi, cos_theta)
        return self._dy.copy()

    def integrate_segment(self, t0: float, t1: float, y0, sample_times: np.ndarray, rtol: float, atol: float):
        """``reference.integrate_segment`` of this loop, stepped in C (``dop853.c``).

        The same steps as scipy's DOP853 stepped from Python up to the rounding of the sums,
        the same dense output at the samples, the same right-hand-side evaluations, and the
        same errors: quadmodel's ModelError (message and time) at the first singular
        evaluation, scipy's message when the step gets too small; an ``rtol`` below 100
        machine epsilons is raised to it, as scipy does.

        Parameters
        ----------
        t0, t1 : float
            The interval, s (``t1 > t0``).
        y0 : array_like
            The 24 states at ``t0``.
        sample_times : numpy.ndarray
            Increasing times in [t0, t1] (or just after ``t1``), s.
        rtol, atol : float
            DOP853's tolerances.

        Returns
        -------
        tuple
            As ``reference.integrate_segment``: ``(y1, states, nfev, failed)``.

        Raises
        ------
        quadmodel.ModelError
            The control law is singular at a state the integration evaluates.
        """
        from scipy.integrate import OdeSolver

        if rtol < 100 * np.finfo(float).eps:     # scipy's validate_tol, with its warning
            warnings.warn("At least one element of `rtol` is too small. "
                          f"Setting `rtol = np.maximum(rtol, {100 * np.finfo(float).eps})`.", stacklevel=2)
            rtol = 100 * np.finfo(float).eps
        if atol < 0:
            raise ValueError("`atol` must be positive.")
        y = np.ascontiguousarray(y0, dtype=np.float64)
        samples = np.ascontiguousarray(sample_times, dtype=np.float64)
        states = np.empty((len(samples), _N_STATE))
        y1, counts, stop = np.empty(_N_STATE), np.zeros(2, dtype=np.int64), np.zeros(_N_STATE + 4)
        status = self.lib.qref_dop853(float(t0), float(t1), y.ctypes.data, len(samples), samples.ctypes.data,
                                      float(rtol), float(atol), self._p, self._tableau.ctypes.data, float(_TILT),
                                      y1.ctypes.data, states.ctypes.data, counts.ctypes.data, stop.ctypes.data)
        done, nfev = int(counts[0]), int(counts[1])
        if status == _SINGULAR:
            t, thrust, cos_phi, cos_theta = float(stop[0]), *stop[1 + _N_STATE:].tolist()
            self._check(t, stop[1:1 + _N_STATE], thrust, cos_phi, cos_theta)
            raise RuntimeError(f"dop853.c stopped at t = {t!r} s on a state quadmodel does not find singular")
        if status == _TOO_SMALL_STEP:
            return y1, states[:done], nfev, (float(stop[0]), OdeSolver.TOO_SMALL_STEP)
        if status != _FINISHED:
            raise RuntimeError(f"dop853.c returned {status}")
        return y1, states, nfev, None

    def outputs_many(self, times, states) -> np.ndarray:
        """The recorded outputs at many times and states (as ``IdealLoop.outputs`` row by row).

        Parameters
        ----------
        times : numpy.ndarray
            n times, s.
        states : numpy.ndarray
            n x 24 states.

        Returns
        -------
        numpy.ndarray
            n x ``len(columns())``.

        Raises
        ------
        quadmodel.ModelError
            The law is singular at one of the samples (the first one's error).
        """
        times = np.ascontiguousarray(times, dtype=np.float64)
        states = np.ascontiguousarray(states, dtype=np.float64).reshape(len(times), _N_STATE)
        n = len(times)
        out = np.empty((n, len(self.loop.columns())))
        thrust, tilt = np.empty(n), np.empty((n, 2))
        self.lib.qref_outputs(n, times.ctypes.data, states.ctypes.data, self._p, out.ctypes.data,
                              thrust.ctypes.data, tilt.ctypes.data)
        suspect = ~((thrust > 0.0) & (tilt[:, 0] >= _TILT) & (tilt[:, 1] >= _TILT))
        for k in np.flatnonzero(suspect):
            self._check(float(times[k]), states[k], float(thrust[k]), float(tilt[k, 0]), float(tilt[k, 1]))
        return out
