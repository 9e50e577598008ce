"""The singular-perturbation motion controller, Section 3.3 Steps 1-8 (docs/model.md §4-§10).

Controller state (9): ``[xi_x, xi_y, xi_z, nu1_x, nu1_y, nu1_z, nu2_x, nu2_y, nu2_z]``:
the integral of the angular-rate error, eq. (17), and the two filter states of eqs. (35)-(36).
Inputs: the measured plant state (12, see ``plant``) and the 18 desired signals
``[p_d (3), p_d' (3), p_d'' (3), p_d''' (3), p_d'''' (3), psi_d, psi_d', psi_d'']``.
"""
from math import atan, cos, sin, sqrt

from .errors import ModelError
from .parameters import CONTROLLER, defaults

TILT_LIMIT_COS = cos(1.5)
"""cos of the largest measured |roll| or |pitch| (1.5 rad) at which B(eta) and W(eta) are still
evaluated; beyond it the controller reports a singularity (docs/model.md §13 divergence criterion)."""

DIAGNOSTIC_NAMES = (
    "phi_d", "theta_d", "mu1", "tau_x", "tau_y", "tau_z", "ex", "ey", "ez",
    "x_norm", "z_norm", "y_norm", "y1_norm", "y2_norm", "y3_norm",
)
DIAGNOSTIC_UNITS = ("rad", "rad", "N", "N.m", "N.m", "N.m", "m", "m", "m", "", "", "", "", "", "")
DIAGNOSTIC_DESCRIPTIONS = (
    "desired roll, eq. (32)", "desired pitch, eq. (32)", "thrust input mu1 = m xi13, eq. (33)",
    "commanded torque about x_b (mu2), eq. (16)", "commanded torque about y_b (mu3), eq. (16)",
    "commanded torque about z_b (mu4), eq. (16)",
    "position error x_d - x", "position error y_d - y", "position error z_d - z",
    "norm of the slow states x = [p~; p~'; xi] (mixed units), section 4",
    "norm of the medium states z = eta~ [rad], section 4",
    "norm of the fast states y = [y1; y2; y3] (mixed units), section 4",
    "norm of y1 = omega~ + Kpw^-1 Kiw xi [rad/s]", "norm of y2 = nu_p1 + Kpp p~ + Kdp p~' [m/s2]",
    "norm of y3 = nu_p2 + Kpp p~ + Kdp p~' [m/s2]",
)


def _arctan_derivatives(u: float, s: float, u1: float, s1: float, u2: float, s2: float) -> tuple:
    """alpha = arctan(u/s) and its first two time derivatives (the paper's Appendix)."""
    q = u * u + s * s
    num1 = s * u1 - u * s1
    return atan(u / s), num1 / q, (q * (s * u2 - u * s2) - 2.0 * num1 * (u * u1 + s * s1)) / (q * q)


def desired_attitude(xi1, xi1_dot, xi1_ddot, psi: float, psi_dot: float, psi_ddot: float) -> tuple:
    """Desired roll and pitch, eq. (32), and their first two derivatives (the paper's Appendix).

    Includes the ``-u psi'^2`` terms of the second derivatives that the printed appendix omits
    (docs/model.md §6). Requires xi13 > 0.

    Parameters
    ----------
    xi1, xi1_dot, xi1_ddot : sequence of float
        The 3-vector xi1 of eq. (31) and its first two time derivatives [m/s^2, m/s^3, m/s^4].
    psi, psi_dot, psi_ddot : float
        The desired yaw [rad] and its first two derivatives [rad/s, rad/s^2].

    Returns
    -------
    tuple of float
        ``(phi_d, phi_d', phi_d'', theta_d, theta_d', theta_d'')``.
    """
    x0, x1, s2 = xi1
    a0, a1, s2_d = xi1_dot
    b0, b1, s2_dd = xi1_ddot
    cp, sp = cos(psi), sin(psi)
    u1 = sp * x0 - cp * x1
    u2 = cp * x0 + sp * x1
    u1_d = sp * a0 - cp * a1 + u2 * psi_dot
    u2_d = cp * a0 + sp * a1 - u1 * psi_dot
    psi_dot_sq = psi_dot * psi_dot
    u1_dd = sp * b0 - cp * b1 + 2.0 * (cp * a0 + sp * a1) * psi_dot + u2 * psi_ddot - u1 * psi_dot_sq
    u2_dd = cp * b0 + sp * b1 - 2.0 * (sp * a0 - cp * a1) * psi_dot - u1 * psi_ddot - u2 * psi_dot_sq
    s1 = sqrt(s2 * s2 + u2 * u2)
    s1_d = (s2 * s2_d + u2 * u2_d) / s1
    s1_dd = (s2_d * s2_d + s2 * s2_dd + u2_d * u2_d + u2 * u2_dd - s1_d * s1_d) / s1
    return (_arctan_derivatives(u1, s1, u1_d, s1_d, u1_dd, s1_dd)
            + _arctan_derivatives(u2, s2, u2_d, s2_d, u2_dd, s2_dd))


def rotor_forces(mu1: float, mu2: float, mu3: float, mu4: float, cos_phi: float, cos_theta: float,
                 l: float, kappa: float) -> list:
    """Rotor forces f = B(eta) mu, eqs. (9)-(10): the exact inverse of diag(c_phi c_theta, 1, 1, 1) A.

    Parameters
    ----------
    mu1 : float
        Thrust input [N], eq. (33).
    mu2, mu3, mu4 : float
        Commanded torques about x_b, y_b, z_b [N m], eq. (16).
    cos_phi, cos_theta : float
        Cosines of the measured roll and pitch.
    l : float
        Distance from the centre of mass to a rotor axis [m].
    kappa : float
        Reactive torque to thrust ratio of a propeller [m].

    Returns
    -------
    list of float
        ``[f1, f2, f3, f4]`` [N].
    """
    thrust_share = 0.25 * mu1 / (cos_phi * cos_theta)
    roll_share = 0.5 * mu2 / l
    pitch_share = 0.5 * mu3 / l
    yaw_share = 0.25 * mu4 / kappa
    return [
        thrust_share - pitch_share + yaw_share,
        thrust_share + roll_share - yaw_share,
        thrust_share + pitch_share + yaw_share,
        thrust_share - roll_share - yaw_share,
    ]


# The singularity checks of the law, shared by Controller.evaluate and Controller.state_rates.
# Each is a predicate on values the arithmetic computes (so a traced copy of the arithmetic,
# orchestrator.fmubuild.native_trace, yields them as outputs) and the error it raises.
def thrust_is_singular(x12: float) -> bool:
    """True where eq. (32) is singular: xi13 = p_d''_z + g - nu_p1_z is not > 0 (mu1 <= 0).

    Parameters
    ----------
    x12 : float
        xi13, the third entry of xi1, eq. (31) [m/s^2] (NaN counts as singular).

    Returns
    -------
    bool
    """
    return not x12 > 0.0


def thrust_error(m: float, x12: float, time: float | None = None) -> ModelError:
    """The error for a singular thrust (``thrust_is_singular``).

    Parameters
    ----------
    m : float
        The mass [kg].
    x12 : float
        xi13 [m/s^2].
    time : float, optional
        Simulation time [s], for the message.

    Returns
    -------
    ModelError
        With the condition ``"mu1 <= 0"``.
    """
    return ModelError(
        f"mu1 = m*xi13 = {m * x12:.6g} N <= 0: the desired-attitude construction of "
        "eq. (32) is singular (commanded vertical acceleration <= -g)",
        condition="mu1 <= 0", time=time)


def tilt_is_singular(cos_phi: float, cos_theta: float) -> bool:
    """True where the measured attitude is beyond the tilt limit (B(eta), W(eta) near singular).

    Parameters
    ----------
    cos_phi, cos_theta : float
        Cosines of the measured roll and pitch.

    Returns
    -------
    bool
        ``cos_phi < TILT_LIMIT_COS or cos_theta < TILT_LIMIT_COS``.
    """
    return cos_phi < TILT_LIMIT_COS or cos_theta < TILT_LIMIT_COS


def tilt_error(phi: float, theta: float, time: float | None = None) -> ModelError:
    """The error for a measured attitude beyond the tilt limit (``tilt_is_singular``).

    Parameters
    ----------
    phi, theta : float
        The measured roll and pitch [rad].
    time : float, optional
        Simulation time [s], for the message.

    Returns
    -------
    ModelError
        With the condition ``"tilt beyond 1.5 rad"``.
    """
    return ModelError(
        f"measured attitude phi = {phi:.4g} rad, theta = {theta:.4g} rad is beyond 1.5 rad: "
        "B(eta) and W(eta) are singular at cos(phi) = 0 or cos(theta) = 0",
        condition="tilt beyond 1.5 rad", time=time)


#: the attributes of Controller that controller_gains derives, in this order
GAIN_NAMES = ("Kpw", "Kiw", "Kf1", "Kf2", "Kpo", "Kpp", "Kdp", "m", "g", "I", "l", "kappa")


def check_controller_parameters(p: dict) -> None:
    """Check the controller parameters before the gains are derived from them.

    Parameters
    ----------
    p : dict
        A value for every ``CONTROLLER`` parameter.

    Raises
    ------
    ValueError
        If eps1 or eps2 is not > 0, the mass or an inertia is not positive, or ``l`` or
        ``kappa`` is zero.
    """
    eps1, eps2 = p["eps1"], p["eps2"]
    if not eps1 > 0 or not eps2 > 0:
        raise ValueError(f"eps1 and eps2 must be > 0 (got eps1={eps1}, eps2={eps2})")
    if p["m"] <= 0 or p["Ixx"] <= 0 or p["Iyy"] <= 0 or p["Izz"] <= 0:
        raise ValueError("mass and inertias must be positive")
    if p["l"] == 0 or p["kappa"] == 0:
        raise ValueError("l and kappa must be non-zero (B(eta) needs them)")


def controller_gains(p: dict) -> dict:
    """The gains of eqs. (37)-(39) and the plant constants the law uses (the arithmetic only).

    Parameters
    ----------
    p : dict
        A value for every ``CONTROLLER`` parameter (``check_controller_parameters``).

    Returns
    -------
    dict
        ``{name: value}`` for the ``GAIN_NAMES``; the per-axis gains and ``I`` as 3-tuples.
    """
    eps1, eps2 = p["eps1"], p["eps2"]
    axes = ("x", "y", "z")
    return {
        "Kpw": tuple(p[f"Kpw_{a}"] / eps1 for a in axes),
        "Kiw": tuple(p[f"Kiw_{a}"] / eps1 for a in axes),
        "Kf1": tuple(p[f"Kf1_{a}"] / eps1 for a in axes),
        "Kf2": tuple(p[f"Kf2_{a}"] / eps1 for a in axes),
        "Kpo": tuple(p[f"Kpo_{a}"] / eps2 for a in axes),
        "Kpp": tuple(p[f"Kpp_{a}"] for a in axes),
        "Kdp": tuple(p[f"Kdp_{a}"] for a in axes),
        "m": p["m"], "g": p["g"], "I": (p["Ixx"], p["Iyy"], p["Izz"]), "l": p["l"], "kappa": p["kappa"],
    }


def check_controller_gains(gains: dict) -> None:
    """Check the derived gains (``controller_gains``).

    Parameters
    ----------
    gains : dict
        The derived gains.

    Raises
    ------
    ValueError
        If an entry of Kpw is zero (y1 uses Kpw^-1 Kiw).
    """
    if any(k == 0 for k in gains["Kpw"]):
        raise ValueError("Kpw entries must be non-zero (y1 uses Kpw^-1 Kiw)")


class Controller:
    """Steps 1-8 of Section 3.3 with the gains (37)-(39).

    ``evaluate`` computes the whole law (forces, state derivatives, diagnostics) and is used by
    the FMU's outputs, the monolithic reference and the tests; ``state_rates`` computes the state
    derivatives only, for an integrator step with held inputs, in the same operations as
    ``evaluate``'s (a test compares them). Both apply the same singularity checks
    (``thrust_is_singular``, ``tilt_is_singular``). The native FMUs' C code is traced from both.

    Parameters
    ----------
    **params : float
        Values of the ``CONTROLLER`` parameters (eps1, eps2, the base gains and the plant
        parameters) replacing their defaults.

    Raises
    ------
    KeyError
        For a name that is not a controller parameter.
    ValueError
        As ``set_parameters``.
    """

    def __init__(self, **params: float):
        p = defaults(CONTROLLER)
        unknown = set(params) - set(p)
        if unknown:
            raise KeyError(f"unknown controller parameter(s): {sorted(unknown)}")
        p.update(params)
        self.set_parameters(p)

    def set_parameters(self, p: dict) -> None:
        """Derive the gains of eqs. (37)-(39) from eps1, eps2 and the base gains.

        Parameters
        ----------
        p : dict
            A value for every ``CONTROLLER`` parameter.

        Raises
        ------
        ValueError
            If eps1 or eps2 is not > 0, the mass or an inertia is not positive, ``l`` or ``kappa``
            is zero, or an entry of Kpw is zero.
        """
        check_controller_parameters(p)
        gains = controller_gains(p)
        check_controller_gains(gains)
        self.params = dict(p)
        self.set_gains(gains)

    def set_gains(self, gains: dict) -> None:
        """Use derived gains (``controller_gains``) as they are, without checks.

        Parameters
        ----------
        gains : dict
            A value for every name of ``GAIN_NAMES``.
        """
        for name in GAIN_NAMES:
            setattr(self, name, gains[name])

    def evaluate(self, c, s, d, full: bool = True, time: float | None = None):
        """One evaluation of the control law.

        Parameters
        ----------
        c : sequence of float
            Controller state (9) ``[xi (3), nu_p1 (3), nu_p2 (3)]``.
        s : sequence of float
            Measured plant state (12) ``[p, pdot, eta, omega]``.
        d : sequence of float
            Desired signals (18) ``[p_d, p_d', p_d'', p_d''', p_d'''', psi_d, psi_d', psi_d'']``.
        full : bool, optional
            If False, return only the state derivatives (what the integrator needs); if True (the
            default), also the rotor forces and the diagnostics.
        time : float, optional
            Simulation time [s], only used in error messages.

        Returns
        -------
        list or tuple
            ``derivatives`` (9) if not ``full``, else ``(forces (4), derivatives (9), diagnostics
            (15))`` with the diagnostics ordered as ``DIAGNOSTIC_NAMES``.

        Raises
        ------
        ModelError
            Where the law is singular: mu1 <= 0 (eq. (32), xi13 <= 0) or a measured |roll| or
            |pitch| beyond 1.5 rad (B(eta), W(eta)).
        """
        Kpp, Kdp, Kf1, Kf2 = self.Kpp, self.Kdp, self.Kf1, self.Kf2
        # Step 2: position and velocity errors, desired minus actual.
        ep0, ep1, ep2 = d[0] - s[0], d[1] - s[1], d[2] - s[2]
        ev0, ev1, ev2 = d[3] - s[3], d[4] - s[4], d[5] - s[5]
        # Step 3: PD target (30), filter (35)-(36) and its second derivative.
        n10, n11, n12 = c[3], c[4], c[5]
        n20, n21, n22 = c[6], c[7], c[8]
        n2d0 = -Kf2[0] * (n20 + Kpp[0] * ep0 + Kdp[0] * ev0)
        n2d1 = -Kf2[1] * (n21 + Kpp[1] * ep1 + Kdp[1] * ev1)
        n2d2 = -Kf2[2] * (n22 + Kpp[2] * ep2 + Kdp[2] * ev2)
        n1d0 = -Kf1[0] * (n10 - n20)
        n1d1 = -Kf1[1] * (n11 - n21)
        n1d2 = -Kf1[2] * (n12 - n22)
        n1dd0 = -Kf1[0] * (n1d0 - n2d0)
        n1dd1 = -Kf1[1] * (n1d1 - n2d1)
        n1dd2 = -Kf1[2] * (n1d2 - n2d2)
        # Step 4: xi1 (31) and its derivatives (Appendix); mu1 (33).
        x10, x11, x12 = d[6] - n10, d[7] - n11, d[8] + self.g - n12
        if thrust_is_singular(x12):
            raise thrust_error(self.m, x12, time)
        a0, a1, a2 = d[9] - n1d0, d[10] - n1d1, d[11] - n1d2
        b0, b1, b2 = d[12] - n1dd0, d[13] - n1dd1, d[14] - n1dd2
        mu1 = self.m * x12
        # Step 5: desired roll and pitch (32) and their derivatives (Appendix).
        psi_d, wd, wdd = d[15], d[16], d[17]
        phi_d, phi_d_d, phi_d_dd, theta_d, theta_d_d, theta_d_dd = desired_attitude(
            (x10, x11, x12), (a0, a1, a2), (b0, b1, b2), psi_d, wd, wdd)
        # Step 6: attitude errors, desired angular velocity (18) and its derivative (34).
        phi, theta, psi = s[6], s[7], s[8]
        wx, wy, wz = s[9], s[10], s[11]
        cf, sf, ct, st = cos(phi), sin(phi), cos(theta), sin(theta)
        if tilt_is_singular(cf, ct):
            raise tilt_error(phi, theta, time)
        sfwy_cfwz = sf * wy + cf * wz
        phi_dot = wx + st / ct * sfwy_cfwz
        theta_dot = cf * wy - sf * wz
        psi_dot = sfwy_cfwz / ct
        Kpo = self.Kpo
        e_phi, e_theta, e_psi = phi_d - phi, theta_d - theta, psi_d - psi
        r0 = phi_d_d + Kpo[0] * e_phi
        r1 = theta_d_d + Kpo[1] * e_theta
        r2 = wd + Kpo[2] * e_psi
        # omega_d = W^-1 r
        wd0 = r0 - st * r2
        wd1 = cf * r1 + sf * ct * r2
        wd2 = -sf * r1 + cf * ct * r2
        ew0, ew1, ew2 = wd0 - wx, wd1 - wy, wd2 - wz
        derivatives = [ew0, ew1, ew2, n1d0, n1d1, n1d2, n2d0, n2d1, n2d2]
        if not full:
            return derivatives
        q0 = phi_d_dd + Kpo[0] * (phi_d_d - phi_dot)
        q1 = theta_d_dd + Kpo[1] * (theta_d_d - theta_dot)
        q2 = wdd + Kpo[2] * (wd - psi_dot)
        # omega_d' = W^-1 q + (d/dt W^-1) r, eq. (34)
        wdd0 = q0 - st * q2 - ct * theta_dot * r2
        wdd1 = cf * q1 + sf * ct * q2 - sf * phi_dot * r1 + (cf * ct * phi_dot - sf * st * theta_dot) * r2
        wdd2 = (-sf * q1 + cf * ct * q2 - cf * phi_dot * r1
                + (-sf * ct * phi_dot - cf * st * theta_dot) * r2)
        # Step 7: torque input mu_r, eq. (16).
        Ix, Iy, Iz = self.I
        Kpw, Kiw = self.Kpw, self.Kiw
        xi0, xi1, xi2 = c[0], c[1], c[2]
        mu2 = Ix * wdd0 + (wy * Iz * wd2 - wz * Iy * wd1) + Kpw[0] * ew0 + Kiw[0] * xi0
        mu3 = Iy * wdd1 + (wz * Ix * wd0 - wx * Iz * wd2) + Kpw[1] * ew1 + Kiw[1] * xi1
        mu4 = Iz * wdd2 + (wx * Iy * wd1 - wy * Ix * wd0) + Kpw[2] * ew2 + Kiw[2] * xi2
        # Step 8: f = B(eta) mu, eq. (10), with the measured attitude.
        forces = rotor_forces(mu1, mu2, mu3, mu4, cf, ct, self.l, self.kappa)
        # Time-scale states: y1, y2, y3 and the norms of x, z, y (Section 4).
        y10 = ew0 + Kiw[0] / Kpw[0] * xi0
        y11 = ew1 + Kiw[1] / Kpw[1] * xi1
        y12 = ew2 + Kiw[2] / Kpw[2] * xi2
        pd0 = Kpp[0] * ep0 + Kdp[0] * ev0
        pd1 = Kpp[1] * ep1 + Kdp[1] * ev1
        pd2 = Kpp[2] * ep2 + Kdp[2] * ev2
        y20, y21, y22 = n10 + pd0, n11 + pd1, n12 + pd2
        y30, y31, y32 = n20 + pd0, n21 + pd1, n22 + pd2
        y1_sq = y10 * y10 + y11 * y11 + y12 * y12
        y2_sq = y20 * y20 + y21 * y21 + y22 * y22
        y3_sq = y30 * y30 + y31 * y31 + y32 * y32
        x_norm = sqrt(ep0 * ep0 + ep1 * ep1 + ep2 * ep2 + ev0 * ev0 + ev1 * ev1 + ev2 * ev2
                      + xi0 * xi0 + xi1 * xi1 + xi2 * xi2)
        z_norm = sqrt(e_phi * e_phi + e_theta * e_theta + e_psi * e_psi)
        diagnostics = [
            phi_d, theta_d, mu1, mu2, mu3, mu4, ep0, ep1, ep2,
            x_norm, z_norm, sqrt(y1_sq + y2_sq + y3_sq), sqrt(y1_sq), sqrt(y2_sq), sqrt(y3_sq),
        ]
        return forces, derivatives, diagnostics

    def state_rates(self, s, d, time: float | None = None):
        """The controller-state derivatives for inputs held over a step, as a function of the state.

        The function returned, ``rates(c)``, equals ``evaluate(c, s, d, full=False, time=time)`` bit
        for bit (the same operations in the same order) but does once per step what does not depend
        on the state ``c``: the errors p~ and p~', the products of gains and errors, sin and cos of
        the measured attitude and of the desired yaw, the yaw terms of omega_d, and the tilt check.
        It computes only what the rates need (the first derivatives of phi_d and theta_d, not the
        second, which only the torques use). An RK4 step evaluates it four times with the same held
        inputs.

        Parameters
        ----------
        s : sequence of float
            Measured plant state (12), held over the step.
        d : sequence of float
            Desired signals (18), held over the step.
        time : float, optional
            Simulation time [s], only used in error messages.

        Returns
        -------
        callable
            ``rates(c)`` -> the 9 state derivatives; it raises ModelError as ``evaluate`` does
            (mu1 <= 0 first, then the tilt).
        """
        Kpp, Kdp, Kf1, Kf2, Kpo = self.Kpp, self.Kdp, self.Kf1, self.Kf2, self.Kpo
        ep0, ep1, ep2 = d[0] - s[0], d[1] - s[1], d[2] - s[2]
        ev0, ev1, ev2 = d[3] - s[3], d[4] - s[4], d[5] - s[5]
        pp0, pp1, pp2 = Kpp[0] * ep0, Kpp[1] * ep1, Kpp[2] * ep2
        pv0, pv1, pv2 = Kdp[0] * ev0, Kdp[1] * ev1, Kdp[2] * ev2
        kf10, kf11, kf12 = -Kf1[0], -Kf1[1], -Kf1[2]
        kf20, kf21, kf22 = -Kf2[0], -Kf2[1], -Kf2[2]
        d6, d7, d8g, d9, d10, d11 = d[6], d[7], d[8] + self.g, d[9], d[10], d[11]
        m = self.m
        psi_d, psi_dot = d[15], d[16]
        cp, sp = cos(psi_d), sin(psi_d)
        phi, theta, psi = s[6], s[7], s[8]
        wx, wy, wz = s[9], s[10], s[11]
        cf, sf, ct, st = cos(phi), sin(phi), cos(theta), sin(theta)
        tilted = tilt_is_singular(cf, ct)
        kpo0, kpo1 = Kpo[0], Kpo[1]
        r2 = psi_dot + Kpo[2] * (psi_d - psi)
        st_r2, sfct_r2, cfct_r2 = st * r2, sf * ct * r2, cf * ct * r2
        msf = -sf

        def rates(c):
            n10, n11, n12 = c[3], c[4], c[5]
            n20, n21, n22 = c[6], c[7], c[8]
            n2d0 = kf20 * (n20 + pp0 + pv0)
            n2d1 = kf21 * (n21 + pp1 + pv1)
            n2d2 = kf22 * (n22 + pp2 + pv2)
            n1d0 = kf10 * (n10 - n20)
            n1d1 = kf11 * (n11 - n21)
            n1d2 = kf12 * (n12 - n22)
            x0, x1, s2 = d6 - n10, d7 - n11, d8g - n12
            if thrust_is_singular(s2):
                raise thrust_error(m, s2, time)
            a0, a1, s2_d = d9 - n1d0, d10 - n1d1, d11 - n1d2
            # desired_attitude, first derivatives only
            u1 = sp * x0 - cp * x1
            u2 = cp * x0 + sp * x1
            u1_d = sp * a0 - cp * a1 + u2 * psi_dot
            u2_d = cp * a0 + sp * a1 - u1 * psi_dot
            s1 = sqrt(s2 * s2 + u2 * u2)
            s1_d = (s2 * s2_d + u2 * u2_d) / s1
            phi_d_d = (s1 * u1_d - u1 * s1_d) / (u1 * u1 + s1 * s1)
            theta_d_d = (s2 * u2_d - u2 * s2_d) / (u2 * u2 + s2 * s2)
            if tilted:
                raise tilt_error(phi, theta, time)
            r0 = phi_d_d + kpo0 * (atan(u1 / s1) - phi)
            r1 = theta_d_d + kpo1 * (atan(u2 / s2) - theta)
            return [r0 - st_r2 - wx, cf * r1 + sfct_r2 - wy, msf * r1 + cfct_r2 - wz,
                    n1d0, n1d1, n1d2, n2d0, n2d1, n2d2]

        return rates
