"""Quadrotor FMU: the plant of eqs. (1)-(5) (docs/model.md §2).

Inputs: rotor lift forces f1..f4 [N], held over each communication step. Outputs: the
12-state at the end of the step. No direct feedthrough. The state is integrated with RK4
sub-steps of at most 1 ms (quadmodel.integrators).
"""
from fmu_support import QuadFmuSlave
from quadmodel.integrators import rk4
from quadmodel.parameters import FORCE_NAMES, PLANT, STATE_DESCRIPTIONS, STATE_NAMES, STATE_UNITS
from quadmodel.plant import Plant


class Quadrotor(QuadFmuSlave):
    """Rigid-body quadrotor, Z-Y-X Euler angles, rotor layout of eq. (5).

    Parameters
    ----------
    **kwargs
        Passed on to ``QuadFmuSlave`` (the FMU wrapper's ``instance_name``, ...).
    """

    author = "quadrotor-fmi"
    description = ("Quadrotor plant of Gonzalez-Vazquez & Moreno-Valenzuela (2013), eqs. (1)-(5): "
                   "rotor forces in, 12-state out")
    DIRECT_FEEDTHROUGH = False
    STATE_ATTRIBUTES = ("_state",)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, (default, unit, text) in PLANT.items():
            self.real(name, "parameter", unit, text, default)
        for name, unit, text in zip(STATE_NAMES, STATE_UNITS, STATE_DESCRIPTIONS):
            self.real(name + "0", "parameter", unit, f"initial value of {name}: {text}", 0.0)
        for i, name in enumerate(FORCE_NAMES, start=1):
            self.real(name, "input", "N", f"lift force of rotor {i}", 0.0)
        for name, unit, text in zip(STATE_NAMES, STATE_UNITS, STATE_DESCRIPTIONS):
            self.real(name, "output", unit, text)
        self._plant = Plant()
        self._state = [0.0] * 12

    def apply_parameters(self):
        """Give the plant the Table 1 parameters (quadmodel.plant.Plant.set_parameters).

        Raises
        ------
        ParameterError
            Naming a parameter that is out of range.
        """
        try:
            self._plant.set_parameters(self.m, self.l, self.Ixx, self.Iyy, self.Izz, self.kappa, self.g)
        except ValueError as error:
            raise self.parameter_error(str(error)) from None

    def initialize(self):
        """Start the state at the initial values x0 .. wz0."""
        self._state = [getattr(self, name + "0") for name in STATE_NAMES]
        self._publish()

    def step(self, t, h):
        """Integrate the 12-state over the step with the rotor forces held (RK4 sub-steps of at most 1 ms).

        Parameters
        ----------
        t : float
            The communication point [s].
        h : float
            The communication step [s].
        """
        self._state = rk4(self._plant.derivatives, self._state, h, args=(self.f1, self.f2, self.f3, self.f4))
        self._publish()

    def _publish(self):
        (self.x, self.y, self.z, self.vx, self.vy, self.vz,
         self.phi, self.theta, self.psi, self.wx, self.wy, self.wz) = self._state
