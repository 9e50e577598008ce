"""Trajectory FMU: the desired signals of paper-model.md §9 (18 outputs, no inputs).

kind = 1: Rabinovich-Fabrikant (65)-(66), its state advanced with exact Taylor steps;
kind = 2: helix (72); kind = 3: hover at a fixed point. The yaw reference (67) is used
with every kind. All derivatives are analytic.
"""
from fmu_support import QuadFmuSlave
from quadmodel.errors import ModelError
from quadmodel.parameters import DESIRED_DESCRIPTIONS, DESIRED_NAMES, DESIRED_UNITS, TRAJECTORY, TRAJECTORY_KINDS
from quadmodel.trajectory import (helix_desired, hover_desired, rf_advance, rf_desired_from_coefficients,
                                  rf_taylor_coefficients, yaw_desired)


class Trajectory(QuadFmuSlave):
    """Desired position (and 4 derivatives) and desired yaw (and 2 derivatives)."""

    author = "quadrotor-fmi"
    description = ("Desired trajectories of Gonzalez-Vazquez & Moreno-Valenzuela (2013): "
                   "Rabinovich-Fabrikant (65)-(66), helix (72), hover; yaw (67)")
    DIRECT_FEEDTHROUGH = False
    STATE_ATTRIBUTES = ("_r", "_coefficients", "_time")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        kinds = ", ".join(f"{k} = {v}" for k, v in TRAJECTORY_KINDS.items())
        self.integer("kind", "parameter", f"trajectory kind: {kinds}", 1)
        for name, (default, unit, text) in TRAJECTORY.items():
            self.real(name, "parameter", unit, text, default)
        for name, unit, text in zip(DESIRED_NAMES, DESIRED_UNITS, DESIRED_DESCRIPTIONS):
            self.real(name, "output", unit, text)
        self._r = [0.0, 0.0, 0.0]
        self._coefficients = None     # Taylor coefficients of the RF solution at self._r
        self._time = 0.0

    def apply_parameters(self):
        if self.kind not in TRAJECTORY_KINDS:
            raise ModelError(f"parameter kind = {self.kind} is not one of {sorted(TRAJECTORY_KINDS)} "
                             f"({', '.join(TRAJECTORY_KINDS.values())})", condition="bad kind")
        if self.kind == 1 and not self.zr0 > 0.0:
            raise ModelError(f"parameter zr0 = {self.zr0} must be > 0 (zr = 0 is invariant and "
                             "zr < 0 escapes, paper-model.md §12.5)", condition="bad zr0")

    def initialize(self):
        self._r = [self.xr0, self.yr0, self.zr0]
        self._coefficients = rf_taylor_coefficients(*self._r, self.sigma_o, self.gamma, self.alpha)
        self._time = self.start_time
        self._publish()

    def step(self, t, h):
        if self.kind == 1:
            self._r, self._coefficients = rf_advance(self._r, h, self.sigma_o, self.gamma, self.alpha,
                                                     self._coefficients)
        self._time = t + h
        self._publish()

    def _publish(self):
        t = self._time
        if self.kind == 1:
            position = rf_desired_from_coefficients(*self._coefficients, self.a_o)
        elif self.kind == 2:
            position = helix_desired(t, self.helix_radius, self.helix_rate, self.helix_climb, self.helix_z0)
        else:
            position = hover_desired(self.x_hover, self.y_hover, self.z_hover)
        values = position + yaw_desired(t, self.yaw_a1, self.yaw_a2, self.yaw_tau1, self.yaw_tau2)
        for name, value in zip(DESIRED_NAMES, values):
            setattr(self, name, value)
