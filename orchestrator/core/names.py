"""The paper's system in names: the instances of Figure 8 and the signals the analyses read.

One place for the names the metrics, figures, animation, sweeps and the paper's studies
share, so that a renamed instance is renamed once. They are the instance names of the
shipped scenarios (``orchestrator/scenarios/*.toml``); a system of other names still runs,
only the paper-specific analyses do not find their signals in it.
"""
from __future__ import annotations

__all__ = ["PLANT", "CONTROLLER", "TRAJECTORY", "FORCE_CHAIN", "PRACTICAL_INSTANCES", "FORCES",
           "EPSILONS"]

PLANT = "plant"                  # the Quadrotor instance
CONTROLLER = "controller"        # the Controller instance
TRAJECTORY = "trajectory"        # the Trajectory instance
# The force path of Figure 8, in order from the controller to the plant.
FORCE_CHAIN = ("controller", "saturation", "lag", "wind")
# The instances of the practical conditions (Section 6); their presence marks a practical run.
PRACTICAL_INSTANCES = ("saturation", "lag", "wind", "sensor")
FORCES = ("f1", "f2", "f3", "f4")
# The singular-perturbation parameters eps1, eps2 of the Controller, as sweep / --set keys.
EPSILONS = ("controller.eps1", "controller.eps2")
