"""Desired trajectories, docs/model.md §9: Rabinovich-Fabrikant (65)-(66), helix (72), yaw (67).

All derivatives are analytic. The Rabinovich-Fabrikant (RF) system is handled through its
Taylor coefficients (an exact recursion, ``rf_taylor_coefficients``), which give the derivatives up to the 4th
and, summed to a higher order, an integrator whose truncation error is far below
round-off for steps of a few milliseconds.
"""
from math import cos, pi, sin

RF_OUTPUT_ORDER = 4           # p_d and its derivatives up to the 4th
RF_PROPAGATION_ORDER = 7      # Taylor order used to advance the RF state
RF_MAX_SUBSTEP = 0.01         # [s]; the first neglected term |X_8| h^8 is < 1e-20 m here
_FACTORIALS = (1.0, 1.0, 2.0, 6.0, 24.0)


def rf_taylor_coefficients(xr: float, yr: float, zr: float, sigma: float, gamma: float,
                           alpha: float, order: int = RF_PROPAGATION_ORDER) -> tuple[list, list, list]:
    """Taylor coefficients X_k, Y_k, Z_k (k = 0..order) of the RF solution through (xr, yr, zr).

    The recursion follows from eq. (66): with Cauchy products (a*b)_k,
    (k+1) X_{k+1} = sigma [(Y*A)_k + gamma X_k],  A = Z + X*X - 1,
    (k+1) Y_{k+1} = sigma [(X*B)_k + gamma Y_k],  B = 3 Z - X*X + 1,
    (k+1) Z_{k+1} = sigma [-2 alpha Z_k - 2 (X*Y*Z)_k]
    (the constants -1 and +1 enter the k = 0 coefficients only). The k-th derivative of r at
    the expansion point is k! [X_k, Y_k, Z_k].

    Parameters
    ----------
    xr, yr, zr : float
        The RF state at the expansion point (dimensionless).
    sigma : float
        The time scale sigma_o [1/s] of eq. (66).
    gamma, alpha : float
        The RF parameters of eq. (66).
    order : int, optional
        The highest k (default ``RF_PROPAGATION_ORDER``).

    Returns
    -------
    X, Y, Z : list of float
        ``order + 1`` coefficients each.
    """
    X, Y, Z = [xr], [yr], [zr]
    xx = xr * xr
    A, B, XY = [zr + xx - 1.0], [3.0 * zr - xx + 1.0], [xr * yr]
    for k in range(order):
        ya = xb = xyz = 0.0
        for j in range(k + 1):
            i = k - j
            ya += Y[j] * A[i]
            xb += X[j] * B[i]
            xyz += XY[j] * Z[i]
        scale = sigma / (k + 1)
        X.append(scale * (ya + gamma * X[k]))
        Y.append(scale * (xb + gamma * Y[k]))
        Z.append(scale * (-2.0 * alpha * Z[k] - 2.0 * xyz))
        n = k + 1
        xx = xy = 0.0
        for j in range(n + 1):
            xx += X[j] * X[n - j]
            xy += X[j] * Y[n - j]
        A.append(Z[n] + xx)
        B.append(3.0 * Z[n] - xx)
        XY.append(xy)
    return X, Y, Z


def rf_rhs(r, sigma: float, gamma: float, alpha: float) -> list:
    """Right-hand side of the RF system, eq. (66).

    Parameters
    ----------
    r : sequence of float
        The RF state ``[xr, yr, zr]``.
    sigma : float
        The time scale sigma_o [1/s].
    gamma, alpha : float
        The RF parameters.

    Returns
    -------
    list of float
        ``[xr', yr', zr']`` [1/s].
    """
    x, y, z = r
    return [
        sigma * (y * (z - 1.0 + x * x) + gamma * x),
        sigma * (x * (3.0 * z + 1.0 - x * x) + gamma * y),
        sigma * (-2.0 * z * (alpha + x * y)),
    ]


def rf_desired_from_coefficients(X: list, Y: list, Z: list, a_o: float = 1.0) -> list:
    """Desired position and its derivatives up to the 4th, eq. (65), from Taylor coefficients.

    Parameters
    ----------
    X, Y, Z : list of float
        Taylor coefficients of the RF state (``rf_taylor_coefficients``, order >= 4).
    a_o : float, optional
        The amplitude a_o [m] of eq. (65) (default 1).

    Returns
    -------
    list of float
        15 values ``[p_d (3), p_d' (3), p_d'' (3), p_d''' (3), p_d'''' (3)]``; z_d = a_o (zr + 1).
    """
    out = [a_o * X[0], a_o * Y[0], a_o * (Z[0] + 1.0)]
    for k in range(1, RF_OUTPUT_ORDER + 1):
        scale = a_o * _FACTORIALS[k]
        out += [scale * X[k], scale * Y[k], scale * Z[k]]
    return out


def rf_desired(xr: float, yr: float, zr: float, sigma: float, gamma: float, alpha: float,
               a_o: float = 1.0) -> list:
    """Desired position and its derivatives up to the 4th at the RF state (xr, yr, zr), eq. (65).

    Parameters
    ----------
    xr, yr, zr : float
        The RF state.
    sigma : float
        The time scale sigma_o [1/s].
    gamma, alpha : float
        The RF parameters.
    a_o : float, optional
        The amplitude a_o [m] (default 1).

    Returns
    -------
    list of float
        15 values, as ``rf_desired_from_coefficients``.
    """
    return rf_desired_from_coefficients(
        *rf_taylor_coefficients(xr, yr, zr, sigma, gamma, alpha, RF_OUTPUT_ORDER), a_o)


def rf_taylor_sum(X: list, Y: list, Z: list, dt: float) -> list:
    """Evaluate the Taylor polynomials at dt (Horner): the RF state dt after the expansion point.

    Parameters
    ----------
    X, Y, Z : list of float
        Taylor coefficients of the RF state.
    dt : float
        Time since the expansion point [s].

    Returns
    -------
    list of float
        ``[xr, yr, zr]`` at dt.
    """
    x, y, z = X[-1], Y[-1], Z[-1]
    for k in range(len(X) - 2, -1, -1):
        x = x * dt + X[k]
        y = y * dt + Y[k]
        z = z * dt + Z[k]
    return [x, y, z]


def rf_advance(r, h: float, sigma: float, gamma: float, alpha: float, coefficients=None,
               order: int = RF_PROPAGATION_ORDER):
    """Advance the RF state r = [xr, yr, zr] by ``h`` with Taylor steps of at most ``RF_MAX_SUBSTEP``.

    Parameters
    ----------
    r : sequence of float
        The RF state ``[xr, yr, zr]``.
    h : float
        The step [s].
    sigma : float
        The time scale sigma_o [1/s].
    gamma, alpha : float
        The RF parameters.
    coefficients : tuple of list, optional
        The Taylor coefficients (of ``order``) already known at ``r``; computed if not given.
    order : int, optional
        The Taylor order (default ``RF_PROPAGATION_ORDER``).

    Returns
    -------
    state : list of float
        The RF state after ``h``.
    coefficients : tuple of list
        The Taylor coefficients at that state, so that a caller stepping repeatedly computes one
        set of coefficients per step.
    """
    n = max(1, int(-(-h // RF_MAX_SUBSTEP)))
    dt = h / n
    if coefficients is None:
        coefficients = rf_taylor_coefficients(*r, sigma, gamma, alpha, order)
    for _ in range(n):
        r = rf_taylor_sum(*coefficients, dt)
        coefficients = rf_taylor_coefficients(*r, sigma, gamma, alpha, order)
    return r, coefficients


RF_DENSE_ORDER = 10          # Taylor order of the dense output (relative error ~3e-14 at 10 ms)
RF_DENSE_INTERVAL = RF_MAX_SUBSTEP   # [s]; the dense output is used at most this far from its expansion point
#: [s] the Trajectory FMU expands the dense output again once it would be used beyond this
#: (``RF_DENSE_INTERVAL`` plus round-off)
RF_DENSE_LIMIT = RF_DENSE_INTERVAL * (1.0 + 1e-9)


def rf_dense_polynomials(X: list, Y: list, Z: list, a_o: float = 1.0) -> list:
    """Dense output of eq. (65): the 15 desired signals as polynomials in the time since the expansion point.

    From the Taylor coefficients X, Y, Z of order N at the expansion point, the k-th derivative of
    a_o X(dt) is the polynomial sum_j a_o (j+k)!/j! X_{j+k} dt^j (degree N - k); likewise for Y and
    Z (the +1 of z_d is added by ``rf_dense_desired``).

    Parameters
    ----------
    X, Y, Z : list of float
        Taylor coefficients of the RF state at the expansion point.
    a_o : float, optional
        The amplitude a_o [m] (default 1).

    Returns
    -------
    list of list of float
        The 15 coefficient lists, highest power first (the order Horner's rule uses them in),
        ordered as ``rf_desired``'s values.
    """
    n = len(X) - 1
    polynomials = []
    for k in range(RF_OUTPUT_ORDER + 1):
        for C in (X, Y, Z):
            coefficients = []
            for j in range(n - k, -1, -1):
                falling = 1.0
                for i in range(j + 1, j + k + 1):
                    falling *= i
                coefficients.append(a_o * falling * C[j + k])
            polynomials.append(coefficients)
    return polynomials


def rf_dense_desired(polynomials: list, dt: float, a_o: float = 1.0) -> list:
    """The 15 desired signals of eq. (65) ``dt`` after the expansion point of ``rf_dense_polynomials``.

    Parameters
    ----------
    polynomials : list of list of float
        The result of ``rf_dense_polynomials``.
    dt : float
        Time since the expansion point [s] (at most ``RF_DENSE_INTERVAL`` for full accuracy).
    a_o : float, optional
        The amplitude a_o [m], added to z_d (default 1; the one the polynomials were made with).

    Returns
    -------
    list of float
        15 values, as ``rf_desired``.
    """
    out = []
    for coefficients in polynomials:
        terms = iter(coefficients)
        value = next(terms)
        for c in terms:
            value = value * dt + c
        out.append(value)
    out[2] += a_o
    return out


def helix_desired(t: float, radius: float = 1.7, rate: float = 1.0 / 12.0, climb: float = 1.0 / 320.0,
                  z0: float = 1.0) -> list:
    """Helix of eq. (72) and its derivatives up to the 4th.

    Parameters
    ----------
    t : float
        Time [s].
    radius : float, optional
        Helix radius [m] (default 1.7).
    rate : float, optional
        Angular rate [rad/s] (default 1/12).
    climb : float, optional
        Climb rate [m/s] (default 1/320).
    z0 : float, optional
        Initial altitude [m] (default 1).

    Returns
    -------
    list of float
        15 values, ordered as ``rf_desired``'s.
    """
    c, s = cos(rate * t), sin(rate * t)
    out = [radius * c, radius * s, climb * t + z0]
    w = 1.0
    for k in range(1, 5):
        w *= rate
        # d^k/dt^k of (cos, sin)(rate t) cycles with period 4
        dc, ds = ((-s, c), (-c, -s), (s, -c), (c, s))[(k - 1) % 4]
        out += [radius * w * dc, radius * w * ds, climb if k == 1 else 0.0]
    return out


def hover_desired(x: float, y: float, z: float) -> list:
    """A constant desired position, with zero derivatives.

    Parameters
    ----------
    x, y, z : float
        The position [m].

    Returns
    -------
    list of float
        15 values, ordered as ``rf_desired``'s.
    """
    return [x, y, z] + [0.0] * 12


def yaw_desired(t: float, a1: float = 0.5, a2: float = 0.1, tau1: float = 30.0, tau2: float = 4.0) -> list:
    """Desired yaw of eq. (67), psi_d = a1 sin(2 pi t / tau1) + a2 sin(2 pi t / tau2), and its first two derivatives.

    Parameters
    ----------
    t : float
        Time [s].
    a1, a2 : float, optional
        The amplitudes [rad] (default 0.5 and 0.1).
    tau1, tau2 : float, optional
        The periods [s] (default 30 and 4).

    Returns
    -------
    list of float
        ``[psi_d, psi_d', psi_d'']`` [rad, rad/s, rad/s^2].
    """
    w1, w2 = 2.0 * pi / tau1, 2.0 * pi / tau2
    s1, c1, s2, c2 = sin(w1 * t), cos(w1 * t), sin(w2 * t), cos(w2 * t)
    return [
        a1 * s1 + a2 * s2,
        a1 * w1 * c1 + a2 * w2 * c2,
        -a1 * w1 * w1 * s1 - a2 * w2 * w2 * s2,
    ]
