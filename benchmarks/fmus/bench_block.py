"""Benchmark FMU on this project's base class (fmu_support.QuadFmuSlave): 30 inputs, 30 outputs,
a ``step`` hook that does nothing.

Built with ``build_fmus.build_fmu`` like the project's FMUs; compared with ``bench_echo.py``
(plain pythonfmu) it shows what the base class adds to each FMI call (``do_step``'s saved
outputs and finiteness check, the getters' and setters' bookkeeping).
"""
from fmu_support import QuadFmuSlave

N_VALUES = 30


class BenchBlock(QuadFmuSlave):
    """u1..u30 in, y1..y30 out (never changed), no direct feedthrough, step a no-op.

    Parameters
    ----------
    **kwargs
        Passed on to ``QuadFmuSlave`` (the FMU wrapper's ``instance_name``, ...).
    """

    author = "quadrotor-fmi benchmarks"
    description = "minimal QuadFmuSlave block for the bridging floor"
    DIRECT_FEEDTHROUGH = False

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for i in range(1, N_VALUES + 1):
            self.real(f"u{i}", "input", "", f"input {i}", 0.0)
        for i in range(1, N_VALUES + 1):
            self.real(f"y{i}", "output", "", f"output {i}", float(i))

    def step(self, t, h):
        """Do nothing: the benchmark times the base class's work around the hook.

        Parameters
        ----------
        t : float
            The communication point [s].
        h : float
            The step [s].
        """
        pass
