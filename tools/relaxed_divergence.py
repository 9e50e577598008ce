"""Cross-check of docs/model.md §13(c)/§14.1: breakdown times by the reference's divergence criterion.

The Controller FMU stops at the first mu1 <= 0 (eq. (32) is singular there; docs/blocks.md).
The independent reference of docs/model.md §13 instead evaluated the law *through* that point and
called a run diverged when |phi| or |theta| > 1.5 rad or a value became non-finite. To compare like
with like, this script re-implements the practical loop monolithically as docs/model.md §13
describes that reference (RK4, h = 1 ms, every block at every RK stage, sensor ZOH at 100 Hz with
U(-A, A) noise from numpy's default_rng), with the model package's controller copied into a
temporary folder and its two singularity checks removed, and prints per variant of §13(c) the
first time mu1 <= 0 and the divergence time, over seeds.

    python3 tools/relaxed_divergence.py [N_SEEDS] [T_MAX]       # default 20 seeds, 20 s

A development tool: the shipped FMUs never evaluate the law past mu1 <= 0.
"""
import importlib
import math
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def relaxed_quadmodel():
    """Import a copy of fmus/quadmodel whose Controller does not stop at mu1 <= 0 or at the tilt limit.

    Returns
    -------
    tuple
        ``(Controller, Plant, trajectory module)`` of the copy.
    """
    folder = Path(tempfile.mkdtemp(prefix="relaxed-quadmodel-"))
    shutil.copytree(ROOT / "fmus" / "quadmodel", folder / "quadmodel_relaxed")
    path = folder / "quadmodel_relaxed" / "controller.py"
    text = path.read_text()
    for check in ("if not x12 > 0.0:", "if cf < TILT_LIMIT_COS or ct < TILT_LIMIT_COS:"):
        if text.count(check) != 1:
            raise SystemExit(f"cannot find the check {check!r} in {path}")
        text = text.replace(check, "if False:")
    path.write_text(text)
    sys.path.insert(0, str(folder))
    return (importlib.import_module("quadmodel_relaxed.controller").Controller,
            importlib.import_module("quadmodel_relaxed.plant").Plant,
            importlib.import_module("quadmodel_relaxed.trajectory"))


Controller, Plant, traj = relaxed_quadmodel()

MG4 = 0.141 * 9.80665 / 4
def run(kind, seed, f_start, on_traj, noise=(0.01, 1.0, 0.05, 5.0), T=20.0, h=1e-3):
    """One monolithic flight of the practical loop with the relaxed controller.

    Parameters
    ----------
    kind : int
        The trajectory: 1 Rabinovich-Fabrikant, 2 helix.
    seed : int
        Seed of the sensor noise (numpy ``default_rng``).
    f_start : float
        The actuator's initial output [N].
    on_traj : bool
        Start on the trajectory (p_d(0), p_d'(0)) instead of at rest at the origin.
    noise : tuple of float, optional
        Noise amplitudes of position [m], velocity [m/s], angles [rad] and body rates [rad/s]
        (default: the values printed in the paper).
    T : float, optional
        The flight [s] (default 20).
    h : float, optional
        The RK4 step [s] (default 1 ms).

    Returns
    -------
    t_mu : float or None
        The first time mu1 <= 0 [s], or None.
    t_diverged : float or None
        The divergence time [s] (tilt beyond 1.5 rad, a non-finite value or a failed evaluation), or None.
    """
    law, plant = Controller(), Plant()
    rng = np.random.default_rng(seed)
    amp = np.repeat(noise, 3)
    r = [0.16, 0.1, 0.1]
    if on_traj:
        p0, v0 = ((0.16, 0.1, 1.1), (-0.014288, 0.0427808, -0.01264)) if kind == 1 else ((1.7, 0, 1), (0, 1.7/12, 1/320))
    else:
        p0, v0 = (0, 0, 0), (0, 0, 0)
    s = list(p0) + list(v0) + [0.0] * 6
    y = np.array(s + [0.0] * 9 + [f_start] * 4 + r)
    def desired(t, rr):
        pos = traj.rf_desired(rr[0], rr[1], rr[2], 0.2, 0.1, 0.3, 1.0) if kind == 1 else traj.helix_desired(t)
        return pos + traj.yaw_desired(t)
    meas = None
    t_mu = None
    def rhs(t, y):
        nonlocal t_mu
        yl = y.tolist()
        st, c, fa, rr = yl[:12], yl[12:21], yl[21:25], yl[25:28]
        f, dc, diag = law.evaluate(c, meas, desired(t, rr), True, t)
        if diag[2] <= 0 and t_mu is None:
            t_mu = t
        fs = [min(max(v, 0.0), 1.0) for v in f]
        w = 0.141 * 9.80665 / 80 * math.sin(2 * math.pi * t / 5)
        dfa = [20.0 * (a - b) for a, b in zip(fs, fa)]
        dp = plant.derivatives(st, *[v + w for v in fa])
        dr = traj.rf_rhs(rr, 0.2, 0.1, 0.3) if kind == 1 else [0, 0, 0]
        return np.array(dp + dc + dfa + dr)
    n = int(round(T / h))
    for k in range(n):
        t = k * h
        if k % 10 == 0:
            meas = (y[:12] + amp * rng.uniform(-1, 1, 12)).tolist()
        try:
            k1 = rhs(t, y); k2 = rhs(t + h/2, y + h/2*k1); k3 = rhs(t + h/2, y + h/2*k2); k4 = rhs(t + h, y + h*k3)
        except (ZeroDivisionError, ValueError, OverflowError):
            return t_mu, t
        y = y + h/6*(k1 + 2*k2 + 2*k3 + k4)
        if not np.all(np.isfinite(y)) or abs(y[6]) > 1.5 or abs(y[7]) > 1.5:
            return t_mu, t + h
    return t_mu, None

if __name__ == "__main__":
    variants = {"null-act0": (0.0, False), "null-hover": (MG4, False), "ontraj-hover": (MG4, True)}
    seeds = range(1, int(sys.argv[1]) + 1) if len(sys.argv) > 1 else range(1, 21)
    t_max = float(sys.argv[2]) if len(sys.argv) > 2 else 20.0
    for name, (fs, ot) in variants.items():
        for kind in (1, 2):
            res = [run(kind, s, fs, ot, T=t_max) for s in seeds]
            tm = np.array([a for a, b in res if a is not None]); td = np.array([b if b is not None else np.inf for a, b in res])
            survived = int(np.sum(~np.isfinite(td)))
            print(f"{name:13s} {'rf' if kind == 1 else 'helix':5s} first mu1 <= 0: median {np.median(tm):.3f} s "
                  f"[{tm.min():.3f}, {tm.max():.3f}]; diverged (tilt > 1.5 rad or non-finite): median "
                  f"{np.median(td):.3f} s [{td.min():.3f}, {td[np.isfinite(td)].max() if survived < len(td) else math.inf:.3f}],"
                  f" {survived} of {len(res)} not diverged by {t_max:g} s", flush=True)
