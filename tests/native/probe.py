"""Probe: the Python twin of tests/native/probe.c, a tiny block for testing the native FMI layers.

One integrator x' = k u, taken in ``n_sub`` sub-steps per communication step; output y = x
and the Integer output ``count`` (successful steps). ``k < 0`` or ``n_sub < 1`` is a
ParameterError; ``|x| > x_max`` after a step is a ModelError with condition ``"|x| > x_max"``;
``x_max = inf`` and an infinite input give a non-finite output. The messages are those of
probe.c, character for character (tests/test_native_layer.py compares them).
"""
from fmu_support import QuadFmuSlave
from quadmodel.errors import ModelError


class Probe(QuadFmuSlave):
    """Integrator test block (see the module docstring).

    Parameters
    ----------
    **kwargs
        Passed on to ``QuadFmuSlave``.
    """

    author = "quadrotor-fmi tests"
    description = "test block of the native FMI layers"
    STATE_ATTRIBUTES = ("x", "steps")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = 0.0
        self.steps = 0
        self.gain = 0.0
        self.real("k", "parameter", "1/s", "gain", 1.0)
        self.integer("n_sub", "parameter", "sub-steps per step", 2)
        self.real("x_max", "parameter", "m", "largest |x|", 10.0)
        self.real("u", "input", "m", "input")
        self.real("y", "output", "m", "the integral")
        self.integer("count", "output", "steps taken")

    def apply_parameters(self):
        """Check the parameters and derive the sub-step gain."""
        if self.k < 0:
            raise self.parameter_error(f"k = {self.k:.6g} must be >= 0")
        if self.n_sub < 1:
            raise self.parameter_error(f"n_sub = {self.n_sub} must be >= 1")
        self.gain = self.k / self.n_sub

    def initialize(self):
        """x = 0, no steps."""
        self.x = 0.0
        self.steps = 0
        self.y = self.x
        self.count = 0

    def step(self, t, h):
        """``n_sub`` explicit Euler sub-steps of x' = k u.

        Parameters
        ----------
        t : float
            The communication point [s].
        h : float
            The communication step [s].
        """
        for _ in range(self.n_sub):
            self.x += self.gain * self.u * h
        if abs(self.x) > self.x_max:
            raise ModelError(f"|x| = {abs(self.x):.6g} exceeds x_max = {self.x_max:.6g}", condition="|x| > x_max")
        self.steps += 1
        self.y = self.x
        self.count = self.steps
