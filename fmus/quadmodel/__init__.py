"""Model mathematics of the quadrotor-fmi project (no FMI in here).

Gonzalez-Vazquez & Moreno-Valenzuela, "Motion Control of a Quadrotor Aircraft via Singular
Perturbations", Int. J. Adv. Robot. Syst. 10:368 (2013); equations as implemented in
docs/model.md. Modules: ``plant`` (eqs. (1)-(5)), ``controller`` (Section 3.3, Steps 1-8),
``trajectory`` (eqs. (65)-(67), (72)), ``disturbances`` (the Fig. 8 blocks of Section 6),
``rotation`` (R, W, W^-1), ``integrators`` (RK4 used inside do_step), ``parameters``
(defaults with units), ``errors``.
"""
from .errors import ModelError

__all__ = ["ModelError"]
