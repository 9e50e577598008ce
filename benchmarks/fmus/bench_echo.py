"""Benchmark FMU on plain pythonfmu: 30 Real inputs, 30 Real outputs, a doStep that does nothing.

The cheapest FMU pythonfmu 0.7 can make: no base class of this project, pythonfmu's own
getters and setters. ``benchmarks/bridging.py`` builds it with ``pythonfmu build`` and times
fmi2DoStep, fmi2SetReal and fmi2GetReal on it through the master's ctypes call path.
"""
from pythonfmu import Fmi2Causality, Fmi2Slave, Real

N_VALUES = 30


class BenchEcho(Fmi2Slave):
    """u1..u30 in, y1..y30 out (never changed), do_step a no-op.

    Parameters
    ----------
    **kwargs
        Passed on to pythonfmu's ``Fmi2Slave`` (``instance_name``, ...).
    """

    author = "quadrotor-fmi benchmarks"
    description = "minimal pythonfmu FMU for the bridging floor"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for i in range(1, N_VALUES + 1):
            setattr(self, f"u{i}", 0.0)
            self.register_variable(Real(f"u{i}", causality=Fmi2Causality.input, start=0.0))
        for i in range(1, N_VALUES + 1):
            setattr(self, f"y{i}", float(i))
            self.register_variable(Real(f"y{i}", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        """Do nothing; the step succeeds.

        Parameters
        ----------
        current_time : float
            The communication point [s].
        step_size : float
            The step [s].

        Returns
        -------
        bool
            True (fmi2OK).
        """
        return True
