"""Fixed-step integration used inside the FMUs' ``do_step``.

Every FMU advances its continuous states over the communication step it is given with
classical Runge-Kutta 4 on sub-steps of at most ``max_substep``. Over a step the FMU's
inputs are held (zero-order hold, the co-simulation assumption), so the only error that
depends on the master step is the co-simulation (input hold) error itself: RK4 at a
1 ms sub-step has a local error ~h^5 * |y^(5)|, many orders below it.
"""
from math import ceil

DEFAULT_MAX_SUBSTEP = 1e-3  # [s]


def substeps(h: float, max_substep: float = DEFAULT_MAX_SUBSTEP) -> tuple[int, float]:
    """Number of equal sub-steps of at most ``max_substep`` covering ``h``, and their length.

    Parameters
    ----------
    h : float
        The step to cover [s].
    max_substep : float, optional
        The longest sub-step [s] (default ``DEFAULT_MAX_SUBSTEP``, 1 ms); a step up to
        ``max_substep * (1 + 1e-9)`` is one sub-step.

    Returns
    -------
    n : int
        Number of sub-steps (>= 1).
    dt : float
        Their length, ``h / n`` [s].
    """
    if h <= max_substep * (1.0 + 1e-9):      # the common case: one sub-step
        return 1, h
    n = max(1, ceil(h / max_substep - 1e-9))
    return n, h / n


def rk4(derivatives, y: list, h: float, max_substep: float = DEFAULT_MAX_SUBSTEP, args: tuple = ()) -> list:
    """Integrate the autonomous ODE ``y' = derivatives(y, *args)`` over ``h`` with RK4 sub-steps.

    Parameters
    ----------
    derivatives : callable
        ``derivatives(y, *args)`` -> the rates, a sequence as long as ``y``.
    y : list of float
        The state at the start of the step.
    h : float
        The step [s].
    max_substep : float, optional
        The longest RK4 sub-step [s] (``substeps``; default 1 ms).
    args : tuple, optional
        Further arguments of ``derivatives``, held over the step.

    Returns
    -------
    list of float
        The state at the end of the step.
    """
    n, dt = substeps(h, max_substep)
    for _ in range(n):
        y = rk4_substep(derivatives, y, dt, args)
    return y


def rk4_substep(derivatives, y: list, dt: float, args: tuple = ()) -> list:
    """One classical Runge-Kutta 4 step of length ``dt`` (the arithmetic of :func:`rk4`).

    Parameters
    ----------
    derivatives : callable
        ``derivatives(y, *args)`` -> the rates, a sequence as long as ``y``.
    y : list of float
        The state at the start of the sub-step.
    dt : float
        The sub-step [s].
    args : tuple, optional
        Further arguments of ``derivatives``.

    Returns
    -------
    list of float
        The state after ``dt``.
    """
    half = 0.5 * dt
    sixth = dt / 6.0
    k1 = derivatives(y, *args)
    k2 = derivatives([a + half * b for a, b in zip(y, k1)], *args)
    k3 = derivatives([a + half * b for a, b in zip(y, k2)], *args)
    k4 = derivatives([a + dt * b for a, b in zip(y, k3)], *args)
    return [a + sixth * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4)]
