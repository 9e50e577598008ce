"""Independent transcriptions of the paper's equations with numpy, for cross-checks.

Written from the paper's equations (numbers as in the paper and docs/model.md) with numpy and
plain constants: it imports nothing from fmus/quadmodel or orchestrator (no shared rotation
matrices, parameter tables, gains or hand-derived derivatives), so an error in the package's
transcription does not reappear here. The derivatives of the desired attitude, eq. (32), are
obtained by propagating Taylor series (``Jet``) rather than by the Appendix's formulas.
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
    W = euler_rate_matrix(phi, theta)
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


def euler_rate_matrix(phi, theta):
    """W(eta) of eq. (4): eta' = W(eta) omega, written out."""
    return np.array([[1, np.sin(phi) * np.tan(theta), np.cos(phi) * np.tan(theta)],
                     [0, np.cos(phi), -np.sin(phi)],
                     [0, np.sin(phi) / np.cos(theta), np.cos(phi) / np.cos(theta)]])


# ---------------------------------------------------------------- the controller, Section 3.3
class Jet:
    """A truncated Taylor series c0 + c1 t + c2 t^2 in time: value, first and second derivative
    of an expression come out by propagating the series (automatic differentiation), so the
    derivatives of eq. (32) below are not written out by hand (as the Appendix and the code do)."""

    def __init__(self, c0, c1=0.0, c2=0.0):
        self.c = (float(c0), float(c1), float(c2))

    @classmethod
    def of(cls, value, d1=0.0, d2=0.0):
        """The jet of a signal with the given value and first two derivatives."""
        return cls(value, d1, d2 / 2.0)

    @property
    def derivatives(self):
        """(value, first derivative, second derivative)."""
        return self.c[0], self.c[1], 2.0 * self.c[2]

    @staticmethod
    def _lift(x):
        return x if isinstance(x, Jet) else Jet(x)

    def __add__(self, o):
        o = self._lift(o)
        return Jet(*(a + b for a, b in zip(self.c, o.c)))

    __radd__ = __add__

    def __neg__(self):
        return Jet(*(-a for a in self.c))

    def __sub__(self, o):
        return self + (-self._lift(o))

    def __rsub__(self, o):
        return self._lift(o) - self

    def __mul__(self, o):
        a, b = self.c, self._lift(o).c
        return Jet(a[0] * b[0], a[0] * b[1] + a[1] * b[0], a[0] * b[2] + a[1] * b[1] + a[2] * b[0])

    __rmul__ = __mul__

    def __truediv__(self, o):
        return self * self._lift(o)._apply(lambda x: 1 / x, lambda x: -1 / x ** 2, lambda x: 2 / x ** 3)

    def _apply(self, f, f1, f2):
        """f(self) by the chain rule to second order: f, f' and f'' given at the value."""
        g0, g1, g2 = self.c
        return Jet(f(g0), f1(g0) * g1, f1(g0) * g2 + 0.5 * f2(g0) * g1 * g1)

    def sin(self):
        return self._apply(np.sin, np.cos, lambda x: -np.sin(x))

    def cos(self):
        return self._apply(np.cos, lambda x: -np.sin(x), lambda x: -np.cos(x))

    def arctan(self):
        return self._apply(np.arctan, lambda x: 1 / (1 + x * x), lambda x: -2 * x / (1 + x * x) ** 2)

    def sqrt(self):
        return self._apply(np.sqrt, lambda x: 0.5 / np.sqrt(x), lambda x: -0.25 * x ** -1.5)


# base gains of eq. (68) and the position gains of eq. (71), per axis x, y, z
KPW, KIW, KF1, KF2, KPO = [0.005, 0.005, 0.075], [0.005, 0.005, 0.075], [25.0] * 3, [50.0] * 3, [5.0] * 3
KPP, KDP = [2.0, 0.75, 10.0], [3.0, 1.0, 20.0]


def desired_attitude(xi1, psi):
    """Eq. (32): desired roll and pitch from xi1 (a 3-vector of Jets) and the desired yaw (a Jet)."""
    u1 = psi.sin() * xi1[0] - psi.cos() * xi1[1]
    u2 = psi.cos() * xi1[0] + psi.sin() * xi1[1]
    phi_d = (u1 / (xi1[2] * xi1[2] + u2 * u2).sqrt()).arctan()
    theta_d = (u2 / xi1[2]).arctan()
    return phi_d, theta_d


def controller(c, s, d, eps1=1.0, eps2=0.5):
    """Steps 1-8 of Section 3.3 with numpy and Jets: returns (forces (4), state derivatives (9),
    {diagnostic name: value}) for the controller state c (9: xi, nu_p1, nu_p2), the measured
    plant state s (12) and the desired signals d (18: p_d and its four derivatives, psi_d, psi_d',
    psi_d'')."""
    c, s, d = (np.asarray(v, float) for v in (c, s, d))
    Kpw, Kiw = np.array(KPW) / eps1, np.array(KIW) / eps1
    Kf1, Kf2, Kpo = np.array(KF1) / eps1, np.array(KF2) / eps1, np.array(KPO) / eps2
    Kpp, Kdp = np.array(KPP), np.array(KDP)
    xi, nu1, nu2 = c[:3], c[3:6], c[6:9]
    p, v, eta, w = s[:3], s[3:6], s[6:9], s[9:12]
    p_tilde, v_tilde = d[:3] - p, d[3:6] - v                             # step 2
    nu2_dot = -Kf2 * (nu2 + Kpp * p_tilde + Kdp * v_tilde)             # eqs. (35)-(36)
    nu1_dot = -Kf1 * (nu1 - nu2)
    nu1_ddot = -Kf1 * (nu1_dot - nu2_dot)
    # eq. (31): xi1 = p_d'' + g e3 - nu_p1 with its first two derivatives
    xi1 = [Jet.of(d[6 + a] + (G if a == 2 else 0.0) - nu1[a], d[9 + a] - nu1_dot[a], d[12 + a] - nu1_ddot[a])
           for a in range(3)]
    mu1 = M * xi1[2].c[0]                                               # eq. (33)
    phi_d, theta_d = desired_attitude(xi1, Jet.of(*d[15:18]))
    (pd, pd1, pd2), (td, td1, td2) = phi_d.derivatives, theta_d.derivatives
    # eq. (18): omega_d = W(eta)^-1 (eta_d' + Kpo (eta_d - eta)), as a Jet in time along
    # eta' = W(eta) omega (first order suffices for omega_d')
    eta_dot = euler_rate_matrix(*eta[:2]) @ w
    eta_j = [Jet(eta[a], eta_dot[a]) for a in range(3)]
    eta_d = [Jet.of(pd, pd1, pd2), Jet.of(td, td1, td2), Jet.of(*d[15:18])]
    r = [Jet(e.c[1], 2 * e.c[2]) + Kpo[a] * (e - eta_j[a]) for a, e in enumerate(eta_d)]
    phi, theta = eta_j[0], eta_j[1]
    # W^-1 = [[1, 0, -s_theta], [0, c_phi, s_phi c_theta], [0, -s_phi, c_phi c_theta]]
    w_d = [r[0] - theta.sin() * r[2],
           phi.cos() * r[1] + phi.sin() * theta.cos() * r[2],
           -phi.sin() * r[1] + phi.cos() * theta.cos() * r[2]]
    omega_d = np.array([x.c[0] for x in w_d])
    omega_d_dot = np.array([x.c[1] for x in w_d])
    w_tilde = omega_d - w
    inertia = INERTIA
    mu_r = inertia * omega_d_dot + np.cross(w, inertia * omega_d) + Kpw * w_tilde + Kiw * xi   # eq. (16)
    mu = np.concatenate([[mu1], mu_r])
    A = np.array([[1, 1, 1, 1], [0, L, 0, -L], [-L, 0, L, 0], [KAPPA, -KAPPA, KAPPA, -KAPPA]])
    forces = np.linalg.solve(np.diag([np.cos(eta[0]) * np.cos(eta[1]), 1, 1, 1]) @ A, mu)   # eqs. (9)-(10)
    y1 = w_tilde + Kiw / Kpw * xi
    y2 = nu1 + Kpp * p_tilde + Kdp * v_tilde
    y3 = nu2 + Kpp * p_tilde + Kdp * v_tilde
    diagnostics = {"phi_d": pd, "theta_d": td, "mu1": mu1, "tau_x": mu_r[0], "tau_y": mu_r[1],
                   "tau_z": mu_r[2], "ex": p_tilde[0], "ey": p_tilde[1], "ez": p_tilde[2],
                   "x_norm": np.linalg.norm(np.concatenate([p_tilde, v_tilde, xi])),
                   "z_norm": np.linalg.norm(np.array([pd, td, d[15]]) - eta),
                   "y_norm": np.linalg.norm(np.concatenate([y1, y2, y3])), "y1_norm": np.linalg.norm(y1),
                   "y2_norm": np.linalg.norm(y2), "y3_norm": np.linalg.norm(y3)}
    return forces, np.concatenate([w_tilde, nu1_dot, nu2_dot]), diagnostics
