"""Independent transcriptions of the paper's equations with numpy, for cross-checks.

Written from paper-model.md directly, sharing no code with fmus/quadmodel.
"""
import numpy as np

G, M, L, KAPPA = 9.80665, 0.141, 0.175, 10.2e-3
INERTIA = np.array([2.1e-3, 2.1e-3, 4.2e-3])


def rotation(phi, theta, psi):
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    rz = np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1]])
    ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
    rx = np.array([[1, 0, 0], [0, cf, -sf], [0, sf, cf]])
    return rz @ ry @ rx


def plant_rhs(t, s, f):
    """Eqs. (1)-(5) with numpy."""
    f = np.asarray(f, float)
    T = f.sum()
    tau = np.array([L * (f[1] - f[3]), L * (f[2] - f[0]), KAPPA * (f[0] - f[1] + f[2] - f[3])])
    phi, theta, psi = s[6:9]
    w = s[9:12]
    acc = np.array([0, 0, -G]) + T / M * rotation(phi, theta, psi)[:, 2]
    W = np.array([[1, np.sin(phi) * np.tan(theta), np.cos(phi) * np.tan(theta)],
                  [0, np.cos(phi), -np.sin(phi)],
                  [0, np.sin(phi) / np.cos(theta), np.cos(phi) / np.cos(theta)]])
    w_dot = (-np.cross(w, INERTIA * w) + tau) / INERTIA
    return np.concatenate([s[3:6], acc, W @ w, w_dot])


def rf_rhs(t, r, sigma=0.2, gamma=0.1, alpha=0.3):
    x, y, z = r
    return [sigma * (y * (z - 1 + x * x) + gamma * x), sigma * (x * (3 * z + 1 - x * x) + gamma * y),
            sigma * (-2 * z * (alpha + x * y))]


def helix(t):
    """Eq. (72) and its first two derivatives, written out."""
    w, t = 1 / 12, np.asarray(t, float)
    one, zero = np.ones_like(t), np.zeros_like(t)
    return (np.array([1.7 * np.cos(w * t), 1.7 * np.sin(w * t), t / 320 + 1]),
            np.array([-1.7 * w * np.sin(w * t), 1.7 * w * np.cos(w * t), one / 320]),
            np.array([-1.7 * w * w * np.cos(w * t), -1.7 * w * w * np.sin(w * t), zero]))


def yaw(t):
    """Eq. (67) and its first two derivatives, written out."""
    w1, w2 = 2 * np.pi / 30, 2 * np.pi / 4
    return (0.5 * np.sin(w1 * t) + 0.1 * np.sin(w2 * t),
            0.5 * w1 * np.cos(w1 * t) + 0.1 * w2 * np.cos(w2 * t),
            -0.5 * w1 ** 2 * np.sin(w1 * t) - 0.1 * w2 ** 2 * np.sin(w2 * t))
