"""ActuatorLag FMU: first-order rotor dynamics a/(s+a) per rotor (docs/model.md §11, Fig. 8).

Inputs: rotor force commands f1_in..f4_in [N], held over each communication step. Outputs:
the actuator forces f1..f4 [N], f_i' = a (f_i_in - f_i), f_i(start) = f_start. No direct
feedthrough. The step is the exact solution with the input held,
f(t + h) = u + (f(t) - u) exp(-a h), for any h (quadmodel.disturbances.lag_step).
"""
from fmu_support import QuadFmuSlave
from quadmodel.disturbances import check_lag, lag_step
from quadmodel.parameters import ACTUATOR_LAG, FORCE_NAMES

_INPUT_NAMES = tuple(name + "_in" for name in FORCE_NAMES)


class ActuatorLag(QuadFmuSlave):
    """Four independent first-order lags a/(s+a).

    Parameters
    ----------
    **kwargs
        Passed on to ``QuadFmuSlave`` (the FMU wrapper's ``instance_name``, ...).
    """

    author = "quadrotor-fmi"
    description = ("Actuator dynamics of Gonzalez-Vazquez & Moreno-Valenzuela (2013), Section 6, Fig. 8: "
                   "first-order lag a/(s+a) per rotor, integrated exactly")
    DIRECT_FEEDTHROUGH = False
    STATE_ATTRIBUTES = ("_forces",)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, (default, unit, text) in ACTUATOR_LAG.items():
            self.real(name, "parameter", unit, text, default)
        for i, name in enumerate(_INPUT_NAMES, start=1):
            self.real(name, "input", "N", f"lift force command of rotor {i}", 0.0)
        for i, name in enumerate(FORCE_NAMES, start=1):
            self.real(name, "output", "N", f"actuator lift force of rotor {i}, a/(s+a) of its command")
        self._forces = [0.0] * 4

    def apply_parameters(self):
        """Check a and f_start (quadmodel.disturbances.check_lag).

        Raises
        ------
        ParameterError
            Naming the parameter that is out of range.
        """
        try:
            check_lag(self.a, self.f_start)
        except ValueError as error:
            raise self.parameter_error(str(error)) from None

    def initialize(self):
        """Start every rotor's output at f_start."""
        self._forces = [self.f_start] * 4
        self._publish()

    def step(self, t, h):
        """Advance the four lags over the step with the inputs held (exact solution).

        Parameters
        ----------
        t : float
            The communication point [s].
        h : float
            The communication step [s].
        """
        d = self.__dict__
        self._forces = lag_step(self._forces, [d[name] for name in _INPUT_NAMES], self.a, h)
        self._publish()

    def _publish(self):
        self.f1, self.f2, self.f3, self.f4 = self._forces
