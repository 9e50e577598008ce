"""Default parameters of the paper (Table 1, eqs. (65)-(72), Section 6), with units and descriptions.

Each table maps a parameter name (the FMU parameter name of fmu-interfaces.md) to
``(default, unit, description)``. The unit string ``""`` means dimensionless.
"""

GRAVITY = 9.80665
MASS = 0.141

PLANT = {
    "m": (MASS, "kg", "mass (Table 1)"),
    "l": (0.175, "m", "distance from the centre of mass to a rotor axis (Table 1)"),
    "Ixx": (2.1e-3, "kg.m2", "moment of inertia about the body x axis (Table 1)"),
    "Iyy": (2.1e-3, "kg.m2", "moment of inertia about the body y axis (Table 1)"),
    "Izz": (4.2e-3, "kg.m2", "moment of inertia about the body z axis (Table 1)"),
    "kappa": (10.2e-3, "m", "reactive torque to thrust ratio of a propeller (Table 1)"),
    "g": (GRAVITY, "m/s2", "gravitational acceleration"),
}

STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "wx", "wy", "wz")
STATE_UNITS = ("m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad", "rad/s", "rad/s", "rad/s")
STATE_DESCRIPTIONS = (
    "position x (inertial frame, z up)", "position y", "position z (altitude)",
    "velocity x", "velocity y", "velocity z",
    "roll angle phi (Z-Y-X Euler)", "pitch angle theta", "yaw angle psi",
    "body angular velocity about x_b", "body angular velocity about y_b", "body angular velocity about z_b",
)
FORCE_NAMES = ("f1", "f2", "f3", "f4")

DESIRED_NAMES = (
    "x_d", "y_d", "z_d", "vx_d", "vy_d", "vz_d", "ax_d", "ay_d", "az_d",
    "jx_d", "jy_d", "jz_d", "sx_d", "sy_d", "sz_d", "psi_d", "psi_d_dot", "psi_d_ddot",
)
DESIRED_UNITS = (
    "m", "m", "m", "m/s", "m/s", "m/s", "m/s2", "m/s2", "m/s2",
    "m/s3", "m/s3", "m/s3", "m/s4", "m/s4", "m/s4", "rad", "rad/s", "rad/s2",
)
DESIRED_DESCRIPTIONS = tuple(
    [f"desired position {a}" for a in "xyz"]
    + [f"desired velocity {a}" for a in "xyz"]
    + [f"desired acceleration {a}" for a in "xyz"]
    + [f"desired jerk {a} (3rd derivative of position)" for a in "xyz"]
    + [f"desired snap {a} (4th derivative of position)" for a in "xyz"]
    + ["desired yaw, eq. (67)", "1st derivative of the desired yaw", "2nd derivative of the desired yaw"]
)

# Controller: epsilons (37)-(39) and base gains (68), (71), diagonal entries per axis.
_AXES = ("x", "y", "z")
CONTROLLER = {
    "eps1": (1.0, "", "singular-perturbation parameter of the fast loop, eqs. (37)-(38)"),
    "eps2": (0.5, "", "singular-perturbation parameter of the attitude loop, eq. (39)"),
}
for _name, _values, _unit, _text in (
    ("Kpw", (0.005, 0.005, 0.075), "N.m.s", "base angular-rate gain Kpw_bar (68); Kpw = Kpw_bar/eps1"),
    ("Kiw", (0.005, 0.005, 0.075), "N.m", "base rate-integral gain Kiw_bar (68); Kiw = Kiw_bar/eps1"),
    ("Kf1", (25.0, 25.0, 25.0), "1/s", "base filter gain Kf1_bar (68); Kf1 = Kf1_bar/eps1"),
    ("Kf2", (50.0, 50.0, 50.0), "1/s", "base filter gain Kf2_bar (68); Kf2 = Kf2_bar/eps1"),
    ("Kpo", (5.0, 5.0, 5.0), "1/s", "base attitude gain Kpo_bar (68); Kpo = Kpo_bar/eps2"),
    ("Kpp", (2.0, 0.75, 10.0), "1/s2", "position proportional gain Kpp (71)"),
    ("Kdp", (3.0, 1.0, 20.0), "1/s", "position derivative gain Kdp (71)"),
):
    for _axis, _value in zip(_AXES, _values):
        CONTROLLER[f"{_name}_{_axis}"] = (_value, _unit, f"{_text}, {_axis} entry")
CONTROLLER.update(PLANT)

TRAJECTORY_KINDS = {1: "rabinovich-fabrikant", 2: "helix", 3: "hover"}
TRAJECTORY = {
    "a_o": (1.0, "m", "Rabinovich-Fabrikant amplitude a_o, eq. (65)"),
    "sigma_o": (0.2, "1/s", "Rabinovich-Fabrikant time scale sigma_o, eq. (66)"),
    "gamma": (0.1, "", "Rabinovich-Fabrikant parameter gamma, eq. (66)"),
    "alpha": (0.3, "", "Rabinovich-Fabrikant parameter alpha, eq. (66)"),
    "xr0": (0.16, "", "Rabinovich-Fabrikant initial state xr(0)"),
    "yr0": (0.1, "", "Rabinovich-Fabrikant initial state yr(0)"),
    "zr0": (0.1, "", "Rabinovich-Fabrikant initial state zr(0) (must be > 0)"),
    "helix_radius": (1.7, "m", "helix radius, eq. (72)"),
    "helix_rate": (1.0 / 12.0, "rad/s", "helix angular rate, eq. (72)"),
    "helix_climb": (1.0 / 320.0, "m/s", "helix climb rate, eq. (72)"),
    "helix_z0": (1.0, "m", "helix initial altitude, eq. (72)"),
    "x_hover": (0.0, "m", "hover position x (kind 3)"),
    "y_hover": (0.0, "m", "hover position y (kind 3)"),
    "z_hover": (1.0, "m", "hover position z (kind 3)"),
    "yaw_a1": (0.5, "rad", "yaw amplitude a1, eq. (67)"),
    "yaw_a2": (0.1, "rad", "yaw amplitude a2, eq. (67)"),
    "yaw_tau1": (30.0, "s", "yaw period tau1, eq. (67)"),
    "yaw_tau2": (4.0, "s", "yaw period tau2, eq. (67)"),
}


# The Figure 8 disturbance blocks (paper-model.md §11, §12.9-§12.11; fmu-interfaces.md).
SATURATION = {
    "f_min": (0.0, "N", "lower limit of every rotor force"),
    "f_max": (1.0, "N", "upper limit of every rotor force (must be >= f_min)"),
}
ACTUATOR_LAG = {
    "a": (20.0, "1/s", "bandwidth of the first-order actuator a/(s+a), per rotor (must be > 0)"),
    "f_start": (MASS * GRAVITY / 4.0, "N", "initial output of every rotor (default m g / 4, hover)"),
}
WIND = {
    "amplitude": (MASS * GRAVITY / 80.0, "N",
                  "amplitude of the wind force added to every rotor force along the thrust (default m g / 80)"),
    "period": (5.0, "s", "period of the sinusoidal wind force (must be > 0)"),
}
# seed is an FMI Integer (its default is an int); the other entries are Reals.
SENSOR = {
    "noise_p": (0.01, "m", "amplitude A of the uniform noise U(-A, A) on the position x, y, z"),
    "noise_v": (1.0, "m/s", "amplitude A of the uniform noise U(-A, A) on the velocity vx, vy, vz"),
    "noise_eta": (0.05, "rad", "amplitude A of the uniform noise U(-A, A) on the angles phi, theta, psi"),
    "noise_w": (5.0, "rad/s", "amplitude A of the uniform noise U(-A, A) on the body rates wx, wy, wz"),
    "sample_rate": (100.0, "Hz", "sampling rate 1/Ts of the sensor; the sample is held for 1/sample_rate"),
    "seed": (12345, "", "seed of the noise generator (applied at initialization)"),
}
# Which noise amplitude of SENSOR applies to which state component (STATE_NAMES order).
SENSOR_NOISE_GROUPS = {
    "noise_p": ("x", "y", "z"),
    "noise_v": ("vx", "vy", "vz"),
    "noise_eta": ("phi", "theta", "psi"),
    "noise_w": ("wx", "wy", "wz"),
}

def defaults(table: dict) -> dict:
    """Return ``{name: default}`` of a parameter table."""
    return {name: entry[0] for name, entry in table.items()}
