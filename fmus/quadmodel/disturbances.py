"""The Figure 8 disturbance blocks (docs/model.md §11): saturation, actuator lag, wind, sensor noise.

Plain Python, no FMI; the FMU scripts ``saturation.py``, ``actuator_lag.py``, ``wind.py`` and
``sensor.py`` are thin wrappers around these functions. Parameter defaults and units are in
``parameters.SATURATION``, ``ACTUATOR_LAG``, ``WIND`` and ``SENSOR``.

- Saturation: every rotor force clipped to [f_min, f_max] (a NaN stays NaN, so the FMU
  reports it instead of clipping it to a limit).
- Actuator lag a/(s+a) per rotor, f' = a (u - f). With the input u held over a step of any
  length h the solution is exact: f(t + h) = u + (f(t) - u) exp(-a h). No sub-steps, so the
  step response 1 - exp(-a t) is reproduced at any master step to rounding.
- Wind: w(t) = amplitude sin(2 pi t / period), added equally to all four rotor forces, i.e.
  along the thrust (it changes T only, not the torques).
- Sensor noise: bounded uniform n ~ U(-A, A), independent per component and per sample.

Sensor noise scheme (sequential): sample k = 0, 1, 2, ... consumes exactly 12 values of
``random.Random(seed).random()``, in the order of ``parameters.STATE_NAMES`` (x y z vx vy
vz phi theta psi wx wy wz); value r gives the unit draw u = 2 r - 1, exactly representable,
in [-1, 1), and the noise of the component is A u with the amplitude A of its group
(``parameters.SENSOR_NOISE_GROUPS``). So the noise of sample k depends only on the seed and
k: a master step that spans several samples draws (and discards) the skipped ones, and 12
values are drawn per sample whatever the amplitudes, so a zero amplitude on one group leaves
the noise of the other groups unchanged. :func:`noise_sequence` is the reference.

Sample instants: t_k = t_start + k / sample_rate (t_start = the start time, usually 0, so
t_k = k / sample_rate). :func:`sample_index` gives the index of the latest instant at or
before a time t; a time less than ``SAMPLE_TOLERANCE`` sample periods before t_k counts as
t_k, which absorbs the rounding of a master's time arithmetic (0.29 * 100 = 28.999...).
"""
from __future__ import annotations

import math
import random

from .parameters import SENSOR_NOISE_GROUPS, STATE_NAMES

NOISE_COMPONENTS = len(STATE_NAMES)   # 12 per sample
SAMPLE_TOLERANCE = 1e-6               # [sample periods]


# ---------------------------------------------------------------- saturation
def check_saturation(f_min: float, f_max: float) -> None:
    """Check the saturation limits (infinite limits are allowed).

    Parameters
    ----------
    f_min, f_max : float
        The lower and upper limits of every rotor force [N].

    Raises
    ------
    ValueError
        Naming the parameter: a limit is NaN, or ``f_min > f_max``.
    """
    if math.isnan(f_min):
        raise ValueError(f"parameter f_min = {f_min} must be a number")
    if math.isnan(f_max):
        raise ValueError(f"parameter f_max = {f_max} must be a number")
    if not f_min <= f_max:
        raise ValueError(f"parameters f_min = {f_min} N and f_max = {f_max} N: f_min must be <= f_max")


def saturate(forces: list[float], f_min: float, f_max: float) -> list[float]:
    """Each force clipped to [f_min, f_max]; NaN stays NaN.

    Parameters
    ----------
    forces : list of float
        The rotor forces [N].
    f_min, f_max : float
        The limits [N] (``check_saturation``).

    Returns
    -------
    list of float
        The clipped forces [N].
    """
    return [f if f != f else min(max(f, f_min), f_max) for f in forces]


# ---------------------------------------------------------------- actuator lag
def check_lag(a: float, f_start: float) -> None:
    """Check the actuator-lag parameters.

    Parameters
    ----------
    a : float
        The bandwidth [1/s]; must be finite and > 0.
    f_start : float
        The initial output of every rotor [N]; must be finite.

    Raises
    ------
    ValueError
        Naming the parameter that is out of range.
    """
    if not (a > 0.0 and math.isfinite(a)):
        raise ValueError(f"parameter a = {a} 1/s must be finite and > 0")
    if not math.isfinite(f_start):
        raise ValueError(f"parameter f_start = {f_start} N must be finite")


def lag_step(forces: list[float], inputs: list[float], a: float, h: float) -> list[float]:
    """Exact solution of f' = a (u - f) after a time ``h`` with each input u held.

    Parameters
    ----------
    forces : list of float
        The lag outputs f at the start of the step [N].
    inputs : list of float
        The held inputs u, one per output [N].
    a : float
        The bandwidth [1/s].
    h : float
        The step [s].

    Returns
    -------
    list of float
        ``u + (f - u) exp(-a h)`` per rotor [N].
    """
    decay = math.exp(-a * h)
    return [u + (f - u) * decay for f, u in zip(forces, inputs)]


# ---------------------------------------------------------------- wind
def check_wind(amplitude: float, period: float) -> None:
    """Check the wind parameters.

    Parameters
    ----------
    amplitude : float
        The wind force amplitude [N]; must be finite and >= 0.
    period : float
        Its period [s]; must be finite and > 0.

    Raises
    ------
    ValueError
        Naming the parameter that is out of range.
    """
    if not (amplitude >= 0.0 and math.isfinite(amplitude)):
        raise ValueError(f"parameter amplitude = {amplitude} N must be finite and >= 0")
    if not (period > 0.0 and math.isfinite(period)):
        raise ValueError(f"parameter period = {period} s must be finite and > 0")


def wind_force(t: float, amplitude: float, period: float) -> float:
    """Wind force on each rotor at time ``t``: amplitude sin(2 pi t / period).

    Parameters
    ----------
    t : float
        Time [s].
    amplitude : float
        The amplitude [N].
    period : float
        The period [s].

    Returns
    -------
    float
        The force [N].
    """
    return amplitude * math.sin(2.0 * math.pi * t / period)


def wind_forces(forces: list[float], t: float, amplitude: float, period: float) -> list[float]:
    """The rotor forces with the wind force at time ``t`` added to each (``wind_force``).

    Parameters
    ----------
    forces : list of float
        The rotor forces before the wind [N].
    t : float
        Time [s].
    amplitude : float
        The amplitude [N].
    period : float
        The period [s].

    Returns
    -------
    list of float
        ``f + wind_force(t, amplitude, period)`` per rotor [N].
    """
    w = wind_force(t, amplitude, period)
    return [f + w for f in forces]


# ---------------------------------------------------------------- sensor
def check_sensor(amplitudes: dict[str, float], sample_rate: float) -> None:
    """Check the sensor parameters.

    Parameters
    ----------
    amplitudes : dict of str to float
        ``{"noise_p", "noise_v", "noise_eta", "noise_w": amplitude}``; each must be finite and >= 0.
    sample_rate : float
        The sampling rate [Hz]; must be finite and > 0.

    Raises
    ------
    ValueError
        Naming the parameter that is out of range.
    """
    for name, value in amplitudes.items():
        if not (value >= 0.0 and math.isfinite(value)):
            raise ValueError(f"parameter {name} = {value} must be finite and >= 0 (a noise amplitude)")
    if not (sample_rate > 0.0 and math.isfinite(sample_rate)):
        raise ValueError(f"parameter sample_rate = {sample_rate} Hz must be finite and > 0")


def noise_amplitudes(amplitudes: dict[str, float]) -> list[float]:
    """The 12 per-component noise amplitudes, in ``STATE_NAMES`` order.

    Parameters
    ----------
    amplitudes : dict of str to float
        ``{"noise_p", "noise_v", "noise_eta", "noise_w": amplitude}`` (``SENSOR_NOISE_GROUPS``).

    Returns
    -------
    list of float
    """
    by_component = {name: amplitudes[group] for group, names in SENSOR_NOISE_GROUPS.items() for name in names}
    return [by_component[name] for name in STATE_NAMES]


def sample_index(t: float, start_time: float, sample_rate: float) -> int:
    """Index k of the latest sample instant t_k = start_time + k / sample_rate at or before ``t``.

    A time less than ``SAMPLE_TOLERANCE`` sample periods before t_k counts as t_k.

    Parameters
    ----------
    t : float
        Time [s].
    start_time : float
        The time of sample 0 [s].
    sample_rate : float
        Samples per second [Hz].

    Returns
    -------
    int
        k (negative before ``start_time``).
    """
    return math.floor((t - start_time) * sample_rate + SAMPLE_TOLERANCE)


def measurement(true_state: list[float], amplitudes: list[float], unit: list[float]) -> list[float]:
    """The measured state of a sample: each component plus its amplitude times its unit draw.

    Parameters
    ----------
    true_state : list of float
        The 12 true state components at the sample.
    amplitudes : list of float
        The 12 noise amplitudes (``noise_amplitudes``).
    unit : list of float
        The 12 unit draws of the sample (``unit_noise``).

    Returns
    -------
    list of float
        ``x + A u`` per component.
    """
    return [x + a * u for x, a, u in zip(true_state, amplitudes, unit)]


def make_generator(seed: int) -> random.Random:
    """The noise generator of ``seed``, positioned before sample 0.

    Parameters
    ----------
    seed : int
        The seed (``random.Random(seed)``).

    Returns
    -------
    random.Random
    """
    return random.Random(seed)


def unit_noise(rng: random.Random) -> list[float]:
    """The 12 unit draws of the next sample, each uniform on [-1, 1).

    Parameters
    ----------
    rng : random.Random
        The generator (advanced by 12 values).

    Returns
    -------
    list of float
    """
    r = rng.random
    return [2.0 * r() - 1.0 for _ in range(NOISE_COMPONENTS)]


def advance_noise(rng: random.Random, samples: int) -> list[float]:
    """Draw ``samples`` samples from ``rng`` and return the unit draws of the last one.

    Parameters
    ----------
    rng : random.Random
        The generator (advanced by ``12 * samples`` values).
    samples : int
        How many samples to draw (>= 1).

    Returns
    -------
    list of float
        The 12 unit draws of the last sample drawn.

    Raises
    ------
    ValueError
        If ``samples < 1``.
    """
    if samples < 1:
        raise ValueError(f"advance_noise needs samples >= 1, got {samples}")
    for _ in range(samples - 1):
        unit_noise(rng)
    return unit_noise(rng)


def noise_sequence(seed: int, count: int) -> list[list[float]]:
    """Reference: the unit draws of samples 0 .. count-1 for ``seed``.

    Parameters
    ----------
    seed : int
        The seed.
    count : int
        Number of samples.

    Returns
    -------
    list of list of float
        ``count`` lists of 12 unit draws.
    """
    rng = make_generator(seed)
    return [unit_noise(rng) for _ in range(count)]
