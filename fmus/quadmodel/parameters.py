"""Default parameters of the paper (Table 1, eqs. (65)-(72), Section 6), with units and descriptions.

Each table maps a parameter name (the FMU parameter name, docs/blocks.md) to
``(default, unit, description)``. The unit string ``""`` means dimensionless.
"""

import math as _math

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


# The Figure 8 disturbance blocks (docs/model.md §11, §12.9-§12.11; docs/blocks.md).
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
    """The defaults of a parameter table.

    Parameters
    ----------
    table : dict
        ``{name: (default, unit, description)}``, e.g. ``PLANT``.

    Returns
    -------
    dict
        ``{name: default}``.
    """
    return {name: entry[0] for name, entry in table.items()}


# --------------------------------------------------------------------------- parameter domains
# Where each parameter is valid, as data: build_fmus.py writes min/max into every FMU's
# modelDescription.xml (the FMI way of saying where a model is designed to operate), the
# orchestrator checks every value against them before any FMU is instantiated, and
# docs/reliability.md lists them. Every Real parameter must be finite (FMI min/max cannot say
# that; the orchestrator refuses NaN and infinities for every Real). A strict bound (> 0) is
# written to the XML as the next double after it (min="5e-324" for > 0), which is exact.

class Domain:
    """Valid values of one parameter: ``low`` / ``high`` (None: unbounded), strict or not.

    Parameters
    ----------
    low, high : float or int, optional
        The bounds (default None: unbounded).
    low_strict : bool, optional
        The value must be > ``low`` (else >= ``low``; default False).
    high_strict : bool, optional
        The value must be < ``high`` (else <= ``high``; default False).
    """

    __slots__ = ("low", "high", "low_strict", "high_strict")

    def __init__(self, low=None, high=None, low_strict=False, high_strict=False):
        self.low, self.high, self.low_strict, self.high_strict = low, high, low_strict, high_strict

    def __repr__(self):
        return f"Domain({self.text()})"

    def contains(self, value) -> bool:
        """True if ``value`` lies in the domain (NaN never does).

        Parameters
        ----------
        value : float or int
            The value to check.

        Returns
        -------
        bool
        """
        if value != value:
            return False
        if self.low is not None and not (value > self.low if self.low_strict else value >= self.low):
            return False
        if self.high is not None and not (value < self.high if self.high_strict else value <= self.high):
            return False
        return True

    def text(self) -> str:
        """The domain in words: ``"> 0"``, ``">= 0"``, ``"[1, 3]"``, ``"any finite value"``.

        Returns
        -------
        str
        """
        def show(v):
            return str(v) if isinstance(v, int) else f"{v:g}"

        if self.low is None and self.high is None:
            return "any finite value"
        if self.high is None:
            return f"{'>' if self.low_strict else '>='} {show(self.low)}"
        if self.low is None:
            return f"{'<' if self.high_strict else '<='} {show(self.high)}"
        return (f"{'(' if self.low_strict else '['}{show(self.low)}, {show(self.high)}"
                f"{')' if self.high_strict else ']'}")


POSITIVE = Domain(0.0, low_strict=True)
NON_NEGATIVE = Domain(0.0)
FINITE = Domain()
#: FMI 2.0 Integer / FMI 3.0 Int32: a C int
INT32_MIN, INT32_MAX = -2**31, 2**31 - 1
#: random.Random(seed) treats -n as n, so seeds are non-negative; Int32 bounds them above
SEED_DOMAIN = Domain(0, INT32_MAX)

PLANT_DOMAINS = {"m": POSITIVE, "l": POSITIVE, "Ixx": POSITIVE, "Iyy": POSITIVE, "Izz": POSITIVE,
                 "kappa": POSITIVE, "g": NON_NEGATIVE}
#: the Quadrotor's initial state x0 .. wz0: any finite value, but roll and pitch (radians) inside
#: (-pi/2, pi/2): the plant's Euler-angle rates divide by cos(theta), the control law's B(eta)
#: and W(eta) are singular at cos(phi) = 0 or cos(theta) = 0
TILT = Domain(-_math.pi / 2, _math.pi / 2, low_strict=True, high_strict=True)
PLANT_INITIAL_DOMAINS = {name + "0": TILT if name in ("phi", "theta") else FINITE for name in STATE_NAMES}
CONTROLLER_DOMAINS = {"eps1": POSITIVE, "eps2": POSITIVE}
for _name in CONTROLLER:
    if _name.startswith("Kpw_"):
        CONTROLLER_DOMAINS[_name] = POSITIVE     # y1 uses Kpw^-1 Kiw
    elif _name[:1] == "K":
        CONTROLLER_DOMAINS[_name] = NON_NEGATIVE
CONTROLLER_DOMAINS.update(PLANT_DOMAINS)
TRAJECTORY_DOMAINS = {name: FINITE for name in TRAJECTORY}
TRAJECTORY_DOMAINS.update(kind=Domain(min(TRAJECTORY_KINDS), max(TRAJECTORY_KINDS)), sigma_o=POSITIVE,
                          zr0=POSITIVE, helix_radius=NON_NEGATIVE, yaw_tau1=POSITIVE, yaw_tau2=POSITIVE)
SATURATION_DOMAINS = {"f_min": FINITE, "f_max": FINITE}
ACTUATOR_LAG_DOMAINS = {"a": POSITIVE, "f_start": FINITE}
WIND_DOMAINS = {"amplitude": NON_NEGATIVE, "period": POSITIVE}
SENSOR_DOMAINS = {"noise_p": NON_NEGATIVE, "noise_v": NON_NEGATIVE, "noise_eta": NON_NEGATIVE,
                  "noise_w": NON_NEGATIVE, "sample_rate": POSITIVE, "seed": SEED_DOMAIN}

#: FMU name (modelIdentifier) -> {parameter: Domain}; every parameter of every FMU is listed
DOMAINS = {
    "Quadrotor": {**PLANT_DOMAINS, **PLANT_INITIAL_DOMAINS},
    "Controller": CONTROLLER_DOMAINS,
    "Trajectory": TRAJECTORY_DOMAINS,
    "Saturation": SATURATION_DOMAINS,
    "ActuatorLag": ACTUATOR_LAG_DOMAINS,
    "Wind": WIND_DOMAINS,
    "Sensor": SENSOR_DOMAINS,
}

#: FMU name -> relations between its parameters, ``(left, operator, right)`` with operator
#: "<" or "<="; checked by the orchestrator (and by the FMU itself)
RELATIONS = {
    "Saturation": (("f_min", "<=", "f_max"),),
}


def relation_holds(left: float, operator: str, right: float) -> bool:
    """``left operator right`` for the operators of RELATIONS.

    Parameters
    ----------
    left, right : float
        The two values.
    operator : str
        ``"<"`` or ``"<="``.

    Returns
    -------
    bool

    Raises
    ------
    ValueError
        For another operator.
    """
    if operator == "<":
        return left < right
    if operator == "<=":
        return left <= right
    raise ValueError(f"unknown relation operator {operator!r}")


def fmi_bounds(domain: Domain) -> tuple[float | None, float | None]:
    """The FMI ``min`` and ``max`` of a domain (a strict bound: the next double inside).

    Parameters
    ----------
    domain : Domain
        The domain.

    Returns
    -------
    min, max : float or None
        The bounds (None: unbounded), e.g. ``(5e-324, None)`` for ``> 0``.
    """
    import math

    low = domain.low
    if low is not None and domain.low_strict:
        low = math.nextafter(float(low), math.inf)
    high = domain.high
    if high is not None and domain.high_strict:
        high = math.nextafter(float(high), -math.inf)
    return low, high
