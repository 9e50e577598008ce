"""Wind FMU: the paper's per-propeller wind force along the thrust (docs/model.md §11, Fig. 8).

Inputs: rotor forces f1_in..f4_in [N]. Outputs: f_i = f_i_in + w(t), with
w(t) = amplitude sin(2 pi t / period) the same on all four rotors, t the current
communication time. Direct feedthrough, no states: the outputs are recomputed after every
step (at the new time) even when the inputs did not change.
"""
from fmu_support import QuadFmuSlave
from quadmodel.disturbances import check_wind, wind_forces
from quadmodel.parameters import FORCE_NAMES, WIND

_INPUT_NAMES = tuple(name + "_in" for name in FORCE_NAMES)


class Wind(QuadFmuSlave):
    """f_i = f_i_in + amplitude sin(2 pi t / period).

    Parameters
    ----------
    **kwargs
        Passed on to ``QuadFmuSlave`` (the FMU wrapper's ``instance_name``, ...).
    """

    author = "quadrotor-fmi"
    description = ("Wind disturbance of Gonzalez-Vazquez & Moreno-Valenzuela (2013), Section 6, Fig. 8: "
                   "a sinusoidal force added to every rotor force along the thrust")
    DIRECT_FEEDTHROUGH = True
    # each output on its own channel: <name> depends on <name>_in only
    OUTPUT_DEPENDENCIES = {name: (name + "_in",) for name in FORCE_NAMES}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, (default, unit, text) in WIND.items():
            self.real(name, "parameter", unit, text, default)
        for i, name in enumerate(_INPUT_NAMES, start=1):
            self.real(name, "input", "N", f"lift force of rotor {i} before the wind", 0.0)
        for i, name in enumerate(FORCE_NAMES, start=1):
            self.real(name, "output", "N", f"lift force of rotor {i} with the wind force added")

    def apply_parameters(self):
        """Check amplitude and period (quadmodel.disturbances.check_wind).

        Raises
        ------
        ParameterError
            Naming the parameter that is out of range.
        """
        try:
            check_wind(self.amplitude, self.period)
        except ValueError as error:
            raise self.parameter_error(str(error)) from None

    def compute_outputs(self):
        """Each output its input plus the wind force at the current time."""
        d = self.__dict__
        d.update(zip(FORCE_NAMES, wind_forces([d[source] for source in _INPUT_NAMES], self.time, self.amplitude,
                                              self.period)))

    def step(self, t, h):
        """Nothing to advance: the block has no states (the outputs follow the new time).

        Parameters
        ----------
        t : float
            The communication point [s].
        h : float
            The communication step [s].
        """
        pass
