"""Attitude kinematics, docs/model.md §2 (Z-Y-X Euler angles, decision §12.1).

Plain-Python 3x3 matrices (tuples of rows). The hot paths (plant and controller) inline
the few entries they need; these functions are the readable reference used by tests,
the monolithic reference and documentation.
"""
from math import cos, sin, tan


def rotation_matrix(phi: float, theta: float, psi: float) -> tuple:
    """Body-to-inertial rotation R = Rz(psi) Ry(theta) Rx(phi), eq. (2).

    Parameters
    ----------
    phi, theta, psi : float
        Roll, pitch and yaw [rad].

    Returns
    -------
    tuple of tuple of float
        R, as three rows.
    """
    cf, sf, ct, st, cp, sp = cos(phi), sin(phi), cos(theta), sin(theta), cos(psi), sin(psi)
    return (
        (cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf),
        (sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf),
        (-st, ct * sf, ct * cf),
    )


def euler_rate_matrix(phi: float, theta: float) -> tuple:
    """W(eta) with eta' = W(eta) omega, eq. (3).

    Parameters
    ----------
    phi, theta : float
        Roll and pitch [rad] (W does not depend on yaw; singular at cos(theta) = 0).

    Returns
    -------
    tuple of tuple of float
        W, as three rows.
    """
    cf, sf, ct, tt = cos(phi), sin(phi), cos(theta), tan(theta)
    return (
        (1.0, sf * tt, cf * tt),
        (0.0, cf, -sf),
        (0.0, sf / ct, cf / ct),
    )


def euler_rate_matrix_inverse(phi: float, theta: float) -> tuple:
    """W(eta)^-1, so that omega = W^-1 eta' (eq. (3) inverted).

    Parameters
    ----------
    phi, theta : float
        Roll and pitch [rad].

    Returns
    -------
    tuple of tuple of float
        W^-1, as three rows.
    """
    cf, sf, ct, st = cos(phi), sin(phi), cos(theta), sin(theta)
    return (
        (1.0, 0.0, -st),
        (0.0, cf, sf * ct),
        (0.0, -sf, cf * ct),
    )


def euler_rate_matrix_inverse_dot(phi: float, theta: float, phi_dot: float, theta_dot: float) -> tuple:
    """d/dt W(eta)^-1 for the Euler-angle rates (phi', theta') (used in eq. (34)).

    Parameters
    ----------
    phi, theta : float
        Roll and pitch [rad].
    phi_dot, theta_dot : float
        Their rates [rad/s].

    Returns
    -------
    tuple of tuple of float
        The time derivative of W^-1, as three rows.
    """
    cf, sf, ct, st = cos(phi), sin(phi), cos(theta), sin(theta)
    return (
        (0.0, 0.0, -ct * theta_dot),
        (0.0, -sf * phi_dot, cf * ct * phi_dot - sf * st * theta_dot),
        (0.0, -cf * phi_dot, -sf * ct * phi_dot - cf * st * theta_dot),
    )


def mat_vec(a: tuple, v) -> tuple:
    """3x3 matrix times 3-vector.

    Parameters
    ----------
    a : tuple of tuple of float
        The matrix, as three rows.
    v : sequence of float
        The vector (three entries).

    Returns
    -------
    tuple of float
        ``a v``.
    """
    return (
        a[0][0] * v[0] + a[0][1] * v[1] + a[0][2] * v[2],
        a[1][0] * v[0] + a[1][1] * v[1] + a[1][2] * v[2],
        a[2][0] * v[0] + a[2][1] * v[1] + a[2][2] * v[2],
    )
