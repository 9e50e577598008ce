"""Trajectory FMU: the desired signals of docs/model.md §9 (18 outputs, no inputs).

kind = 1: Rabinovich-Fabrikant (65)-(66), its state advanced with exact Taylor steps and the
desired signals between expansion points from the Taylor polynomials (dense output: the
coefficients, the costly part, are computed every RF_DENSE_INTERVAL = 10 ms, not every step);
kind = 2: helix (72); kind = 3: hover at a fixed point. The yaw reference (67) is used
with every kind. All derivatives are analytic.
"""
from fmu_support import QuadFmuSlave
from quadmodel.errors import ModelError
from quadmodel.parameters import DESIRED_DESCRIPTIONS, DESIRED_NAMES, DESIRED_UNITS, TRAJECTORY, TRAJECTORY_KINDS
from quadmodel.trajectory import (RF_DENSE_LIMIT, RF_DENSE_ORDER, helix_desired, hover_desired, rf_advance,
                                  rf_dense_desired, rf_dense_polynomials, rf_taylor_coefficients,
                                  rf_taylor_sum, yaw_desired)

# the dense output is re-expanded once it would be used beyond RF_DENSE_INTERVAL (plus round-off)
_INTERVAL = RF_DENSE_LIMIT


class Trajectory(QuadFmuSlave):
    """Desired position (and 4 derivatives) and desired yaw (and 2 derivatives).

    Parameters
    ----------
    **kwargs
        Passed on to ``QuadFmuSlave`` (the FMU wrapper's ``instance_name``, ...).
    """

    author = "quadrotor-fmi"
    description = ("Desired trajectories of Gonzalez-Vazquez & Moreno-Valenzuela (2013): "
                   "Rabinovich-Fabrikant (65)-(66), helix (72), hover; yaw (67)")
    DIRECT_FEEDTHROUGH = False
    STATE_ATTRIBUTES = ("_r", "_coefficients", "_polynomials", "_expansion_time", "_expanded_with",
                        "_time")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        kinds = ", ".join(f"{k} = {v}" for k, v in TRAJECTORY_KINDS.items())
        self.integer("kind", "parameter", f"trajectory kind: {kinds}", 1)
        for name, (default, unit, text) in TRAJECTORY.items():
            self.real(name, "parameter", unit, text, default)
        for name, unit, text in zip(DESIRED_NAMES, DESIRED_UNITS, DESIRED_DESCRIPTIONS):
            self.real(name, "output", unit, text)
        self._r = [0.0, 0.0, 0.0]     # RF state at the expansion point
        self._coefficients = None     # Taylor coefficients (order RF_DENSE_ORDER) of the RF solution at self._r
        self._polynomials = None      # the 15 desired signals as polynomials in t - _expansion_time
        self._expansion_time = 0.0    # [s]
        self._expanded_with = None    # (sigma_o, gamma, alpha, a_o) of the expansion
        self._time = 0.0

    def apply_parameters(self):
        """Check ``kind`` and ``zr0``; after a tuned RF parameter, expand the dense output again at the current time.

        Raises
        ------
        ModelError
            For a ``kind`` that is not one of ``TRAJECTORY_KINDS``, or ``zr0 <= 0`` with kind 1.
        """
        if self.kind not in TRAJECTORY_KINDS:
            raise ModelError(f"parameter kind = {self.kind} is not one of {sorted(TRAJECTORY_KINDS)} "
                             f"({', '.join(TRAJECTORY_KINDS.values())})", condition="bad kind")
        if self.kind == 1 and not self.zr0 > 0.0:
            raise ModelError(f"parameter zr0 = {self.zr0} must be > 0 (zr = 0 is invariant and "
                             "zr < 0 escapes, docs/model.md §12.5)", condition="bad zr0")
        if self._coefficients is not None and self._expanded_with != self._rf_parameters():
            # a tuned sigma_o, gamma, alpha or a_o: expand again at the current time with the new values
            r = rf_taylor_sum(*self._coefficients, self._time - self._expansion_time)
            self._expand(r, self._time)

    def _rf_parameters(self):
        return (self.sigma_o, self.gamma, self.alpha, self.a_o)

    def initialize(self):
        """Expand the RF solution at the initial state ``(xr0, yr0, zr0)`` and the start time; publish the outputs."""
        self._expand([self.xr0, self.yr0, self.zr0], self.start_time)
        self._time = self.start_time
        self._publish()

    def _expand(self, r, time, coefficients=None):
        """Make (r, time) the expansion point of the dense output."""
        self._r = r
        self._coefficients = coefficients or rf_taylor_coefficients(*r, self.sigma_o, self.gamma, self.alpha,
                                                                    RF_DENSE_ORDER)
        self._polynomials = rf_dense_polynomials(*self._coefficients, self.a_o)
        self._expansion_time = time
        self._expanded_with = self._rf_parameters()

    def step(self, t, h):
        """Advance to the end of the step: re-expand the RF dense output when it would be used beyond ``RF_DENSE_INTERVAL``.

        Parameters
        ----------
        t : float
            The communication point [s].
        h : float
            The communication step [s].
        """
        t_end = t + h
        if self.kind == 1 and t_end - self._expansion_time > _INTERVAL:
            # expand again at the step start (at most the interval from the last expansion point) ...
            dt = t - self._expansion_time
            if dt != 0.0:
                self._expand(rf_taylor_sum(*self._coefficients, dt), t)
            if h > _INTERVAL:
                # ... and for a step longer than the interval, at its end, with Taylor sub-steps
                r, coefficients = rf_advance(self._r, h, self.sigma_o, self.gamma, self.alpha,
                                             self._coefficients, RF_DENSE_ORDER)
                self._expand(r, t_end, coefficients)
        self._time = t_end
        self._publish()

    def _publish(self):
        t = self._time
        if self.kind == 1:
            position = rf_dense_desired(self._polynomials, t - self._expansion_time, self.a_o)
        elif self.kind == 2:
            position = helix_desired(t, self.helix_radius, self.helix_rate, self.helix_climb, self.helix_z0)
        else:
            position = hover_desired(self.x_hover, self.y_hover, self.z_hover)
        values = position + yaw_desired(t, self.yaw_a1, self.yaw_a2, self.yaw_tau1, self.yaw_tau2)
        for name, value in zip(DESIRED_NAMES, values):
            setattr(self, name, value)
