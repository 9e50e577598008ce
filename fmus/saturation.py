"""Saturation FMU: each rotor force clipped to [f_min, f_max] (docs/model.md §11, Fig. 8).

Inputs: commanded rotor forces f1_in..f4_in [N]. Outputs: f1..f4 = clip(f_in, f_min, f_max).
Direct feedthrough, no states. A NaN input is not clipped: it gives a non-finite output,
which the FMU reports as an error.
"""
from fmu_support import QuadFmuSlave
from quadmodel.disturbances import check_saturation, saturate
from quadmodel.parameters import FORCE_NAMES, SATURATION

_INPUT_NAMES = tuple(name + "_in" for name in FORCE_NAMES)


class Saturation(QuadFmuSlave):
    """Rotor force limits f_min <= f_i <= f_max.

    Parameters
    ----------
    **kwargs
        Passed on to ``QuadFmuSlave`` (the FMU wrapper's ``instance_name``, ...).
    """

    author = "quadrotor-fmi"
    description = ("Rotor force saturation of Gonzalez-Vazquez & Moreno-Valenzuela (2013), Section 6, Fig. 8: "
                   "each force clipped to [f_min, f_max]")
    DIRECT_FEEDTHROUGH = True
    # each output on its own channel: <name> depends on <name>_in only
    OUTPUT_DEPENDENCIES = {name: (name + "_in",) for name in FORCE_NAMES}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, (default, unit, text) in SATURATION.items():
            self.real(name, "parameter", unit, text, default)
        for i, name in enumerate(_INPUT_NAMES, start=1):
            self.real(name, "input", "N", f"commanded lift force of rotor {i}", 0.0)
        for i, name in enumerate(FORCE_NAMES, start=1):
            self.real(name, "output", "N", f"lift force of rotor {i} clipped to [f_min, f_max]")

    def apply_parameters(self):
        """Check f_min <= f_max (quadmodel.disturbances.check_saturation).

        Raises
        ------
        ParameterError
            Naming the parameter that is out of range.
        """
        try:
            check_saturation(self.f_min, self.f_max)
        except ValueError as error:
            raise self.parameter_error(str(error)) from None

    def compute_outputs(self):
        """Each output the clipped input of its rotor (NaN stays NaN)."""
        d = self.__dict__
        clipped = saturate([d[name] for name in _INPUT_NAMES], self.f_min, self.f_max)
        for name, value in zip(FORCE_NAMES, clipped):
            d[name] = value

    def step(self, t, h):
        """Nothing to advance: the block has no states.

        Parameters
        ----------
        t : float
            The communication point [s].
        h : float
            The communication step [s].
        """
        pass
