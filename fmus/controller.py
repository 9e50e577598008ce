"""Controller FMU: the singular-perturbation motion controller, Section 3.3 Steps 1-8.

Inputs: the measured state (12) and the 18 desired signals. Outputs: rotor forces f1..f4
and the diagnostics of docs/blocks.md. Direct feedthrough: the outputs at a time
instant depend on the inputs set at that instant. The 9 controller states (xi, nu_p1,
nu_p2) are integrated with RK4 sub-steps of at most 1 ms over each communication step,
with the inputs held. Where the law is singular (mu1 <= 0, tilt beyond 1.5 rad) the FMU
reports an error naming the condition and the time; it never outputs a clamped or
non-finite force.
"""
from operator import itemgetter

from fmu_support import QuadFmuSlave
from quadmodel.controller import DIAGNOSTIC_DESCRIPTIONS, DIAGNOSTIC_NAMES, DIAGNOSTIC_UNITS, Controller as Law
from quadmodel.integrators import rk4
from quadmodel.parameters import (CONTROLLER, DESIRED_DESCRIPTIONS, DESIRED_NAMES, DESIRED_UNITS, FORCE_NAMES,
                                  STATE_DESCRIPTIONS, STATE_NAMES, STATE_UNITS)

_OUTPUT_NAMES = FORCE_NAMES + DIAGNOSTIC_NAMES
_MEASURED = itemgetter(*STATE_NAMES)
_DESIRED = itemgetter(*DESIRED_NAMES)


class Controller(QuadFmuSlave):
    """Motion controller via singular perturbations, eqs. (16)-(40).

    Parameters
    ----------
    **kwargs
        Passed on to ``QuadFmuSlave`` (the FMU wrapper's ``instance_name``, ...).
    """

    author = "quadrotor-fmi"
    description = ("Singular-perturbation motion controller of Gonzalez-Vazquez & Moreno-Valenzuela (2013), "
                   "Section 3.3: measured state and desired signals in, rotor forces out")
    DIRECT_FEEDTHROUGH = True
    STATE_ATTRIBUTES = ("_states",)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, (default, unit, text) in CONTROLLER.items():
            self.real(name, "parameter", unit, text, default)
        for name, unit, text in zip(STATE_NAMES, STATE_UNITS, STATE_DESCRIPTIONS):
            self.real(name, "input", unit, f"measured {text}", 0.0)
        for name, unit, text in zip(DESIRED_NAMES, DESIRED_UNITS, DESIRED_DESCRIPTIONS):
            self.real(name, "input", unit, text, 0.0)
        for i, name in enumerate(FORCE_NAMES, start=1):
            self.real(name, "output", "N", f"commanded lift force of rotor {i}, f = B(eta) mu, eq. (9)")
        for name, unit, text in zip(DIAGNOSTIC_NAMES, DIAGNOSTIC_UNITS, DIAGNOSTIC_DESCRIPTIONS):
            self.real(name, "output", unit, text)
        self._law = Law()
        self._states = [0.0] * 9

    def apply_parameters(self):
        """Derive the gains from the parameters (quadmodel.controller.Controller.set_parameters).

        Raises
        ------
        ParameterError
            Naming the parameter that is out of range.
        """
        try:
            self._law.set_parameters({name: getattr(self, name) for name in CONTROLLER})
        except ValueError as error:
            raise self.parameter_error(str(error)) from None

    def initialize(self):
        """Start the 9 controller states at zero."""
        self._states = [0.0] * 9

    def _inputs(self):
        d = self.__dict__
        return _MEASURED(d), _DESIRED(d)

    def compute_outputs(self):
        """Rotor forces and diagnostics from the current states and inputs (one evaluation of the law)."""
        measured, desired = self._inputs()
        forces, _, diagnostics = self._law.evaluate(self._states, measured, desired, True, self.time)
        self.__dict__.update(zip(_OUTPUT_NAMES, forces + diagnostics))

    def step(self, t, h):
        """Integrate the 9 controller states over the step with the inputs held (RK4 sub-steps of at most 1 ms).

        Parameters
        ----------
        t : float
            The communication point [s].
        h : float
            The communication step [s].
        """
        measured, desired = self._inputs()
        # the rates with the held inputs' share computed once per step (equal to evaluate(full=False))
        self._states = rk4(self._law.state_rates(measured, desired, t), self._states, h)
