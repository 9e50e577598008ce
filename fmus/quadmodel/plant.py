"""The quadrotor plant, eqs. (1)-(5), docs/model.md §2.

State (12): ``[x, y, z, vx, vy, vz, phi, theta, psi, wx, wy, wz]``; input: the four
rotor lift forces ``f1..f4`` [N]. Inertial frame z up, gravity ``-g e3``.
"""
from math import cos, isfinite, sin, tan

from .parameters import PLANT, defaults


class Plant:
    """Right-hand side of the rigid-body model, eqs. (1)-(4), with the rotor layout of eq. (5).

    Rotor 1 on +x_b, 2 on +y_b, 3 on -x_b, 4 on -y_b; rotors 1,3 and 2,4 counter-rotate.

    Parameters
    ----------
    **params : float
        Values of the ``PLANT`` parameters (``m``, ``l``, ``Ixx``, ``Iyy``, ``Izz``, ``kappa``,
        ``g``; SI units) replacing their defaults.

    Raises
    ------
    KeyError
        For a name that is not a plant parameter.
    ValueError
        As ``set_parameters``.
    """

    def __init__(self, **params: float):
        p = defaults(PLANT)
        unknown = set(params) - set(p)
        if unknown:
            raise KeyError(f"unknown plant parameter(s): {sorted(unknown)}")
        p.update(params)
        self.set_parameters(**p)

    def set_parameters(self, m, l, Ixx, Iyy, Izz, kappa, g):
        """Set the Table 1 parameters.

        Parameters
        ----------
        m : float
            Mass [kg], > 0.
        l : float
            Distance from the centre of mass to a rotor axis [m].
        Ixx, Iyy, Izz : float
            Principal moments of inertia [kg m^2], > 0.
        kappa : float
            Reactive torque to thrust ratio of a propeller [m] (yaw torque per unit of lift).
        g : float
            Gravitational acceleration [m/s^2].

        Raises
        ------
        ValueError
            Naming a parameter that is not finite, or when the mass or an inertia is not positive.
        """
        for name, value in (("m", m), ("l", l), ("Ixx", Ixx), ("Iyy", Iyy), ("Izz", Izz), ("kappa", kappa), ("g", g)):
            if not isfinite(value):
                raise ValueError(f"parameter {name} = {value} must be finite")
        if m <= 0 or Ixx <= 0 or Iyy <= 0 or Izz <= 0:
            raise ValueError(f"mass and inertias must be positive (m = {m}, Ixx = {Ixx}, Iyy = {Iyy}, Izz = {Izz})")
        self.m, self.l, self.Ixx, self.Iyy, self.Izz, self.kappa, self.g = m, l, Ixx, Iyy, Izz, kappa, g

    def thrust_and_torques(self, f1: float, f2: float, f3: float, f4: float) -> tuple:
        """Total thrust and body torques of the rotor forces, [T; tau_a] = A f, eq. (5).

        Parameters
        ----------
        f1, f2, f3, f4 : float
            The rotor lift forces [N].

        Returns
        -------
        tuple of float
            ``(T, tau_x, tau_y, tau_z)`` [N, N m, N m, N m].
        """
        return (
            f1 + f2 + f3 + f4,
            self.l * (f2 - f4),
            self.l * (f3 - f1),
            self.kappa * (f1 - f2 + f3 - f4),
        )

    def derivatives(self, s, f1: float, f2: float, f3: float, f4: float) -> list:
        """d/dt of the 12-state, eqs. (1)-(4), for constant rotor forces.

        Parameters
        ----------
        s : sequence of float
            The state ``[x, y, z, vx, vy, vz, phi, theta, psi, wx, wy, wz]``.
        f1, f2, f3, f4 : float
            The rotor lift forces [N].

        Returns
        -------
        list of float
            The 12 rates.
        """
        _, _, _, vx, vy, vz, phi, theta, psi, wx, wy, wz = s
        l, kappa, Ixx, Iyy, Izz = self.l, self.kappa, self.Ixx, self.Iyy, self.Izz
        thrust_per_mass = (f1 + f2 + f3 + f4) / self.m
        tau_x = l * (f2 - f4)
        tau_y = l * (f3 - f1)
        tau_z = kappa * (f1 - f2 + f3 - f4)
        cf, sf = cos(phi), sin(phi)
        ct, st = cos(theta), sin(theta)
        cp, sp = cos(psi), sin(psi)
        tt = st / ct
        # [2]: R e3 = [R13, R23, R33]
        ax = thrust_per_mass * (cp * st * cf + sp * sf)
        ay = thrust_per_mass * (sp * st * cf - cp * sf)
        az = thrust_per_mass * ct * cf - self.g
        # [3]: eta' = W(eta) omega
        sfwy_cfwz = sf * wy + cf * wz
        phi_dot = wx + tt * sfwy_cfwz
        theta_dot = cf * wy - sf * wz
        psi_dot = sfwy_cfwz / ct
        # [4]: I omega' = -omega x (I omega) + tau_a
        wx_dot = (tau_x - (Izz - Iyy) * wy * wz) / Ixx
        wy_dot = (tau_y - (Ixx - Izz) * wz * wx) / Iyy
        wz_dot = (tau_z - (Iyy - Ixx) * wx * wy) / Izz
        return [vx, vy, vz, ax, ay, az, phi_dot, theta_dot, psi_dot, wx_dot, wy_dot, wz_dot]
