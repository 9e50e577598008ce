"""Sensor FMU: sampled, noisy measurement of the 12-state (docs/model.md §11, §12.9, §12.11).

Inputs: the true state x_in .. wz_in. Outputs: the measured state x .. wz (the names of
docs/blocks.md). Sample instants t_k = t_start + k / sample_rate (t_start = the start
time, normally 0). On [t_k, t_(k+1)) the output is input(t_k) + n_k, held (zero-order hold),
with n_k bounded uniform noise U(-A, A) per component: A = noise_p on x y z, noise_v on
vx vy vz, noise_eta on phi theta psi, noise_w on wx wy wz.

Noise: sample k consumes 12 values of random.Random(seed), in order k = 0, 1, 2, ...,
skipped samples included (quadmodel.disturbances, module docstring), so n_k depends on
the seed and k only, never on the master step. The generator is created from ``seed`` at
initialization (so a change of seed takes effect at the next initialization or reset, not
in the middle of a run); its state, the held sample's index, time and unit draws are in
STATE_ATTRIBUTES, so FMU-state rollback repeats the same noise exactly.

Timing rule. A sample is taken at a communication point t that is at or first past t_k
(t >= t_k, within 1e-6 sample periods), from the inputs current at t:
- when the master step divides 1/sample_rate, sample k is taken at exactly t_k;
- when it does not, sample k is taken at the first communication point t >= t_k, with the
  input at that point and the same noise n_k; it is then held until the communication
  point at or past t_(k+1);
- when one master step spans several sample instants, the skipped samples' noise is drawn
  and discarded, and the sample taken is the latest one: at t with t_K <= t < t_(K+1) the
  output is input(t) + n_K.
The output is computed when read (compute_outputs) and, if it has not been read at that
communication point, at the latest when the step from it starts. While the master is still
at the communication point where the sample was taken, a new input value re-takes it (same
n_k): the last input set at t is the input at t. Between samples the output does not change
when the inputs (or the noise amplitudes) change; new amplitudes apply from the next sample.

Direct feedthrough (declared deliberately; docs/blocks.md). The output really depends on the
input at the same instant at every sample instant: y(t_k) = u(t_k) + n_k. Declared without feedthrough, a
master would have to step the sensor before giving it u(t_k), so the output on
[t_k, t_(k+1)) could only be the sample of an input one master step old; the measured
state would lag by a master step and differ between master steps, which the issue forbids
("the held value does not depend on the master step"). Declaring it makes a master set the
true state at t_k before reading the measurement at t_k, as for the Controller. It creates
no algebraic loop: the loop Sensor -> Controller -> Saturation -> ActuatorLag -> Wind ->
Quadrotor -> Sensor is cut by the Quadrotor and the ActuatorLag, which have no feedthrough.
"""
from fmu_support import QuadFmuSlave
from quadmodel.disturbances import (advance_noise, check_sensor, make_generator, measurement, noise_amplitudes,
                                    sample_index)
from quadmodel.parameters import SENSOR, SENSOR_NOISE_GROUPS, STATE_DESCRIPTIONS, STATE_NAMES, STATE_UNITS

_INPUT_NAMES = tuple(name + "_in" for name in STATE_NAMES)


class Sensor(QuadFmuSlave):
    """Zero-order-hold sampler with bounded uniform noise per signal group.

    Parameters
    ----------
    **kwargs
        Passed on to ``QuadFmuSlave`` (the FMU wrapper's ``instance_name``, ...).
    """

    author = "quadrotor-fmi"
    description = ("Sensor of Gonzalez-Vazquez & Moreno-Valenzuela (2013), Section 6, Fig. 8: the true state "
                   "sampled at sample_rate, plus bounded uniform noise, held between samples")
    DIRECT_FEEDTHROUGH = True
    # each output on its own channel: <name> depends on <name>_in only
    OUTPUT_DEPENDENCIES = {name: (name + "_in",) for name in STATE_NAMES}
    STATE_ATTRIBUTES = ("_rng", "_index", "_taken_at", "_unit")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, (default, unit, text) in SENSOR.items():
            if isinstance(default, int):
                self.integer(name, "parameter", text, default)
            else:
                self.real(name, "parameter", unit, text, default)
        for name, unit, text in zip(_INPUT_NAMES, STATE_UNITS, STATE_DESCRIPTIONS):
            self.real(name, "input", unit, f"true {text}", 0.0)
        for name, unit, text in zip(STATE_NAMES, STATE_UNITS, STATE_DESCRIPTIONS):
            self.real(name, "output", unit, f"measured {text}: sampled, plus noise, held")
        self._rng = make_generator(0)
        self._index = -1              # index k of the held sample (-1: none yet)
        self._taken_at = None         # communication time at which it was taken [s]
        self._unit = [0.0] * 12       # its unit draws in [-1, 1)
        self._amplitudes = [0.0] * 12

    def apply_parameters(self):
        """Check the noise amplitudes and the sampling rate, and set the per-component amplitudes.

        Raises
        ------
        ParameterError
            Naming the parameter that is out of range.
        """
        amplitudes = {name: getattr(self, name) for name in SENSOR_NOISE_GROUPS}
        try:
            check_sensor(amplitudes, self.sample_rate)
        except ValueError as error:
            raise self.parameter_error(str(error)) from None
        self._amplitudes = noise_amplitudes(amplitudes)

    def initialize(self):
        """Create the noise generator from seed; no sample held yet."""
        self._rng = make_generator(self.seed)
        self._index = -1
        self._taken_at = None
        self._unit = [0.0] * 12

    def compute_outputs(self):
        """Take the sample due at the current communication point, or take it again from the new inputs."""
        self._sample(retake=True)

    def step(self, t, h):
        """Take the sample due at the step's start if it has not been taken (see the module docstring).

        Parameters
        ----------
        t : float
            The communication point [s].
        h : float
            The communication step [s].
        """
        self._sample(retake=False)

    def _sample(self, retake):
        """Take the sample due at the current communication point (see the module docstring)."""
        k = sample_index(self.time, self.start_time, self.sample_rate)
        if k > self._index:
            self._unit = advance_noise(self._rng, k - self._index)
            self._index = k
        elif not (retake and self.time == self._taken_at):
            return
        self._taken_at = self.time
        d = self.__dict__
        d.update(zip(STATE_NAMES, measurement([d[source] for source in _INPUT_NAMES], self._amplitudes, self._unit)))
