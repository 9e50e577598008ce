"""Master algorithms: how one communication step t_k -> t_k+1 advances the instances.

Each algorithm is one class over the same FMI layer (``orchestrator.fmi.slaves``), driven by
``orchestrator.master.runner.Master``, which owns the life cycle, the status handling, the
recording and the loop over the steps. An algorithm sees the instances as *ops*: tuples,
resolved once, of the dll's own FMI functions and their argument packs
(``orchestrator.master.coupling.Coupling``), and
the system-wide output buffer ``y`` (one slot per Real output; every output that feeds an
input is read into it after each step that changes it). Connections of the other FMI types go
through the same ops, in their own C types (``with_typed_inputs``, ``with_typed_outputs``,
``orchestrator.fmi.typed_values.TypedValues``): set where the Real inputs are set, read where the Real
outputs are read; the predictor-corrector holds them at their latest values (no mean).

Gauss-Seidel (``GaussSeidel``, the default), one master step:
    the instances one after another in the stepping order (``orchestrator.system.graph``), each:
    set its inputs from the latest outputs, doStep, read its connected outputs; so an
    instance stepped later receives the outputs at t_k+1 of the instances stepped before
    it. For Controller -> Quadrotor -> Controller the plant integrates with the forces at
    t_k, and the controller then steps with the plant state at t_k+1, which leaves its
    forces consistent at t_k+1.

Jacobi (``Jacobi``), one master step:
    (after the propagation at t_k) set the inputs of the instances without feedthrough from
    the outputs at t_k; doStep every instance over [t_k, t_k+1] (all inputs held at their
    t_k values); read the outputs of every instance that has an output independent of its
    inputs.

Both hold every input constant over the step (zero-order hold), so both are first order in
the step for smooth systems.

Predictor-corrector (``PredictorCorrector``), one master step:
    1. save the outputs y(t_k) and the FMU state of every *corrected* instance (one that has
       inputs, can get and set its FMU state, and is stepped every master step);
    2. predictor: a Gauss-Seidel sweep, which gives predicted outputs y^p(t_k+1);
    3. corrector, the same order: each corrected instance is set back to its state at t_k and
       stepped again with its inputs held at the mean of their values at t_k and t_k+1 (the
       latter from the instances corrected before it in this sweep, otherwise predicted), then
       gets its inputs at t_k+1 and has its outputs read; a feedthrough instance that is not
       corrected just gets its inputs at t_k+1 and has its outputs read.
    Holding the mean of the end values is the trapezoidal rule on the coupling: the hold
    error of each step becomes O(h^3) and the method second order. ``iterations`` > 1 repeats
    the corrector sweep (a fixed-point iteration of the implicit trapezoidal coupling).
    The difference y^c(t_k+1) - y^p(t_k+1) is the local error of the first-order predictor,
    the error estimate of the step (``error_norm``).

An instance with a step multiplier m > 1 (multi-rate, ``Slave.multiplier``) is stepped only at
the master steps that end on its own grid, from t_k+1 - m h over m h; between them its
outputs keep their values at its last grid point, and its inputs are not set. Its time is
thus never ahead of the master. A sampling block whose sample instants lie on that grid
(the Sensor at 100 Hz with m h = 10 ms) gives exactly the results of stepping it every
master step.
"""
from __future__ import annotations

from .contract import MasterAlgorithm
from .gauss_seidel import GaussSeidel
from .jacobi import Jacobi
from .predictor_corrector import PredictorCorrector, error_norm

#: The algorithms by their scenario name (``[experiment] algorithm``).
ALGORITHMS = {"gauss-seidel": GaussSeidel, "jacobi": Jacobi, "predictor-corrector": PredictorCorrector}

__all__ = ["ALGORITHMS", "GaussSeidel", "Jacobi", "MasterAlgorithm", "PredictorCorrector", "error_norm"]
