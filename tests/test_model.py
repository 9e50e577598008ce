"""Tests of the model mathematics (fmus/quadmodel) against independent calculations."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import independent as ind

from quadmodel import ModelError
from quadmodel import rotation, trajectory
from quadmodel.controller import Controller, desired_attitude, rotor_forces
from quadmodel.integrators import rk4
from quadmodel.parameters import CONTROLLER, PLANT, defaults
from quadmodel.plant import Plant

P = defaults(PLANT)
RF = (0.2, 0.1, 0.3)   # sigma_o, gamma, alpha
rng = np.random.default_rng(7)


def allocation_matrix(l=P["l"], kappa=P["kappa"]):
    """The allocation matrix A of eq. (5), [T; tau] = A f, written out independently of the code under test."""
    return np.array([[1, 1, 1, 1], [0, l, 0, -l], [-l, 0, l, 0], [kappa, -kappa, kappa, -kappa]], float)


def B_matrix(phi, theta):
    """B(eta) as the columns of rotor_forces (unit vectors in mu)."""
    return np.array([rotor_forces(*e, math.cos(phi), math.cos(theta), P["l"], P["kappa"])
                     for e in np.eye(4)]).T


# ---------------------------------------------------------------- input transformation (9)-(11)
@pytest.mark.parametrize("phi,theta", [(0.0, 0.0), (0.3, -0.2), (-1.0, 0.7)])
def test_B_is_inverse_of_scaled_allocation(phi, theta):
    scaled = np.diag([math.cos(phi) * math.cos(theta), 1, 1, 1]) @ allocation_matrix()
    np.testing.assert_allclose(B_matrix(phi, theta) @ scaled, np.eye(4), atol=1e-12)


@pytest.mark.parametrize("phi,theta", [(0.1, 0.2), (-0.6, 0.4)])
def test_property_11_total_thrust(phi, theta):
    mu = rng.normal(size=4)
    total = np.ones(4) @ B_matrix(phi, theta) @ mu
    assert total == pytest.approx(mu[0] / (math.cos(phi) * math.cos(theta)), rel=1e-13)
    # and the torques come out as mu_r through the plant's own allocation
    f = rotor_forces(*mu, math.cos(phi), math.cos(theta), P["l"], P["kappa"])
    _, tx, ty, tz = Plant().thrust_and_torques(*f)
    np.testing.assert_allclose([tx, ty, tz], mu[1:], atol=1e-13)


# ---------------------------------------------------------------- kinematics
@pytest.mark.parametrize("eta", [(0.1, -0.3, 0.5), (1.0, 1.2, -2.0), (-0.4, 0.05, 3.0)])
def test_W_and_inverse(eta):
    W = np.array(rotation.euler_rate_matrix(eta[0], eta[1]))
    Wi = np.array(rotation.euler_rate_matrix_inverse(eta[0], eta[1]))
    np.testing.assert_allclose(W @ Wi, np.eye(3), atol=1e-12)


def test_W_is_consistent_with_rotation_kinematics():
    """dR/dt = R S(omega) when eta' = W(eta) omega: W of eq. (3) takes the body rates omega (the
    convention the project follows, docs/model.md)."""
    eta, omega, h = np.array([0.3, -0.2, 0.7]), np.array([0.4, -1.1, 0.6]), 1e-6
    eta_dot = np.array(rotation.euler_rate_matrix(eta[0], eta[1])) @ omega
    R = lambda e: np.array(rotation.rotation_matrix(*e))
    dR = (R(eta + h * eta_dot) - R(eta - h * eta_dot)) / (2 * h)
    S = np.array([[0, -omega[2], omega[1]], [omega[2], 0, -omega[0]], [-omega[1], omega[0], 0]])
    np.testing.assert_allclose(dR, R(eta) @ S, atol=1e-8)
    np.testing.assert_allclose(R(eta) @ R(eta).T, np.eye(3), atol=1e-14)


def test_W_inverse_derivative_matches_finite_difference():
    eta, rate, h = np.array([0.3, -0.5, 0.2]), np.array([0.7, -0.4, 0.3]), 1e-6
    Wi = lambda e: np.array(rotation.euler_rate_matrix_inverse(e[0], e[1]))
    numeric = (Wi(eta + h * rate) - Wi(eta - h * rate)) / (2 * h)
    analytic = np.array(rotation.euler_rate_matrix_inverse_dot(eta[0], eta[1], rate[0], rate[1]))
    np.testing.assert_allclose(analytic, numeric, atol=1e-8)


# ---------------------------------------------------------------- plant (1)-(5)
def test_free_fall_with_zero_thrust():
    plant = Plant()
    s0 = [0.5, -1.0, 2.0, 0.3, 0.2, 1.0, 0.2, -0.1, 0.4, 0.0, 0.0, 0.0]
    s = s0
    for _ in range(2000):
        s = rk4(lambda y: plant.derivatives(y, 0, 0, 0, 0), s, 1e-3)
    t, g = 2.0, P["g"]
    expected = [s0[0] + s0[3] * t, s0[1] + s0[4] * t, s0[2] + s0[5] * t - 0.5 * g * t * t,
                s0[3], s0[4], s0[5] - g * t] + s0[6:]
    np.testing.assert_allclose(s, expected, atol=1e-12)


def test_hover_stays_put():
    plant = Plant()
    f = P["m"] * P["g"] / 4
    s0 = [0.1, 0.2, 1.0, 0, 0, 0, 0, 0, 0.3, 0, 0, 0]
    s = s0
    for _ in range(5000):
        s = rk4(lambda y: plant.derivatives(y, f, f, f, f), s, 1e-3)
    np.testing.assert_allclose(s, s0, atol=1e-12)


def test_plant_against_independent_numpy_model():
    """Compare the plain-float right-hand side with a numpy transcription of eqs. (1)-(4), using
    the rotation matrix and W(eta) of tests/independent.py, not the package's."""
    plant = Plant()
    I = np.diag([P["Ixx"], P["Iyy"], P["Izz"]])
    for _ in range(5):
        s = rng.normal(size=12) * 0.5
        f = rng.uniform(0, 1, size=4)
        T, *tau = allocation_matrix() @ f
        R = ind.rotation(*s[6:9])
        acc = -P["g"] * np.array([0, 0, 1]) + T / P["m"] * R @ np.array([0, 0, 1])
        eta_dot = ind.euler_rate_matrix(s[6], s[7]) @ s[9:]
        w = s[9:]
        w_dot = np.linalg.solve(I, -np.cross(w, I @ w) + np.array(tau))
        np.testing.assert_allclose(plant.derivatives(list(s), *f),
                                   np.concatenate([s[3:6], acc, eta_dot, w_dot]), atol=1e-12)


def test_plant_rejects_bad_parameters():
    with pytest.raises(ValueError, match="positive"):
        Plant(m=0.0)
    with pytest.raises(KeyError, match="mass"):
        Plant(mass=1.0)


# ---------------------------------------------------------------- controller
def _random_inputs():
    state = list(rng.normal(size=12) * 0.2)
    c = list(rng.normal(size=9) * 0.1)
    d = trajectory.rf_desired(0.3, -0.2, 0.4, *RF) + trajectory.yaw_desired(1.3)
    return c, state, d


def test_desired_attitude_solves_eq_31():
    """(32)-(33) solve (31): (mu1/(m R33d)) R(eta_d) e3 = xi1."""
    law = Controller()
    for _ in range(5):
        c, s, d = _random_inputs()
        forces, _, diag = law.evaluate(c, s, d)
        phi_d, theta_d, mu1 = diag[0], diag[1], diag[2]
        xi1 = np.array(d[6:9]) + np.array([0, 0, P["g"]]) - np.array(c[3:6])   # independent of the code
        R = ind.rotation(phi_d, theta_d, d[15])
        np.testing.assert_allclose(mu1 / (P["m"] * R[2, 2]) * R[:, 2], xi1, rtol=1e-13, atol=1e-14)
        assert mu1 == pytest.approx(P["m"] * xi1[2], rel=1e-14)


def _smooth_xi(t):
    """A smooth, arbitrary xi1(t) with xi13 > 0, and a yaw path, with analytic derivatives."""
    xi = np.array([0.8 * math.sin(1.3 * t), -0.5 * math.cos(0.7 * t) + 0.2, 9.0 + math.sin(2.1 * t)])
    xi_d = np.array([0.8 * 1.3 * math.cos(1.3 * t), 0.5 * 0.7 * math.sin(0.7 * t), 2.1 * math.cos(2.1 * t)])
    xi_dd = np.array([-0.8 * 1.69 * math.sin(1.3 * t), 0.5 * 0.49 * math.cos(0.7 * t), -4.41 * math.sin(2.1 * t)])
    psi = trajectory.yaw_desired(t)
    return xi, xi_d, xi_dd, psi


def test_appendix_derivatives_match_finite_differences():
    h = 1e-4
    for t in np.linspace(0.3, 20.0, 9):
        xi, xi_d, xi_dd, psi = _smooth_xi(t)
        phi, phi_d, phi_dd, th, th_d, th_dd = desired_attitude(xi, xi_d, xi_dd, *psi)
        plus = desired_attitude(*_smooth_xi(t + h)[:3], *_smooth_xi(t + h)[3])
        minus = desired_attitude(*_smooth_xi(t - h)[:3], *_smooth_xi(t - h)[3])
        assert phi_d == pytest.approx((plus[0] - minus[0]) / (2 * h), abs=1e-7)
        assert th_d == pytest.approx((plus[3] - minus[3]) / (2 * h), abs=1e-7)
        assert phi_dd == pytest.approx((plus[1] - minus[1]) / (2 * h), abs=1e-6)
        assert th_dd == pytest.approx((plus[4] - minus[4]) / (2 * h), abs=1e-6)
        # and (32) directly
        c, s = math.cos(psi[0]), math.sin(psi[0])
        assert th == pytest.approx(math.atan((c * xi[0] + s * xi[1]) / xi[2]), abs=1e-15)
        assert phi == pytest.approx(math.atan(math.cos(th) * (s * xi[0] - c * xi[1]) / xi[2]), abs=1e-15)


def test_appendix_derivatives_along_a_closed_loop_flight():
    """phi_d, theta_d recorded along the RF flight differentiate to the appendix derivatives."""
    law, plant = Controller(eps1=1.0, eps2=0.5), Plant()

    def rhs(t, y):
        s, c, r = list(y[:12]), list(y[12:21]), list(y[21:])
        d = trajectory.rf_desired(*r, *RF) + trajectory.yaw_desired(t)
        f, dc, _ = law.evaluate(c, s, d)
        return plant.derivatives(s, *f) + dc + trajectory.rf_rhs(r, *RF)

    sol = solve_ivp(rhs, (0, 6), [0.0] * 21 + [0.16, 0.1, 0.1], method="DOP853", rtol=1e-11, atol=1e-12,
                    dense_output=True)

    def attitude(t):
        """phi_d, theta_d and their appendix derivatives at t, from the controller's own state."""
        y = sol.sol(t)
        s, c, r = list(y[:12]), list(y[12:21]), list(y[21:])
        d = trajectory.rf_desired(*r, *RF) + trajectory.yaw_desired(t)
        dc = law.evaluate(c, s, d, full=False)
        nu1_dot = np.array(dc[3:6])
        nu2_dot = np.array(dc[6:9])
        nu1_ddot = -np.array(law.Kf1) * (nu1_dot - nu2_dot)
        xi = np.array(d[6:9]) + [0, 0, P["g"]] - np.array(c[3:6])
        xi_dot = np.array(d[9:12]) - nu1_dot
        xi_ddot = np.array(d[12:15]) - nu1_ddot
        return np.array(desired_attitude(xi, xi_dot, xi_ddot, *d[15:18])), xi, xi_dot

    h = 1e-4
    for t in (0.5, 2.0, 4.5):
        (now, xi, xi_dot), (plus, xi_p, _), (minus, xi_m, _) = attitude(t), attitude(t + h), attitude(t - h)
        np.testing.assert_allclose(xi_dot, (xi_p - xi_m) / (2 * h), rtol=1e-5, atol=1e-7)
        for k in (0, 3):   # phi_d, theta_d
            assert now[k + 1] == pytest.approx((plus[k] - minus[k]) / (2 * h), rel=1e-4, abs=1e-7)
            assert now[k + 2] == pytest.approx((plus[k + 1] - minus[k + 1]) / (2 * h), rel=1e-4, abs=1e-6)


def test_controller_flags_mu1_nonpositive():
    law = Controller()
    c, s, d = _random_inputs()
    d[8] = -2 * P["g"]       # commanded vertical acceleration below -g
    with pytest.raises(ModelError, match="mu1") as info:
        law.evaluate(c, s, d, time=3.5)
    assert info.value.condition == "mu1 <= 0"
    assert "t = 3.5" in str(info.value)


def test_controller_flags_tilt_singularity():
    law = Controller()
    c, s, d = _random_inputs()
    s[7] = 1.55
    with pytest.raises(ModelError, match="theta"):
        law.evaluate(c, s, d)


def test_controller_gains_follow_epsilons():
    law = Controller(eps1=0.1, eps2=2.5)
    assert law.Kpw == pytest.approx((0.05, 0.05, 0.75))
    assert law.Kf2 == pytest.approx((500, 500, 500))
    assert law.Kpo == pytest.approx((2, 2, 2))
    with pytest.raises(ValueError, match="eps1"):
        Controller(eps1=0.0)
    assert set(CONTROLLER) >= {"eps1", "eps2", "Kpw_z", "Kdp_x", "m", "kappa"}


def test_rate_error_dynamics_eq_20():
    """With the plant closed around (16), I w~' = -w x I w~ - Kpw w~ - Kiw xi (eq. (20))."""
    law, plant = Controller(eps1=0.4, eps2=1.5), Plant()
    c, s, d = _random_inputs()
    h = 1e-6
    f, dc, _ = law.evaluate(c, s, d)
    ds = plant.derivatives(s, *f)
    # propagate plant + controller by +-h with the desired signals moving along their derivatives
    def d_at(tau):
        out = list(d)
        for k in range(4):
            for a in range(3):
                out[3 * k + a] = d[3 * k + a] + tau * d[3 * k + 3 + a]
        out[15], out[16] = d[15] + tau * d[16], d[16] + tau * d[17]
        return out
    def w_err(tau):
        s2 = [a + tau * b for a, b in zip(s, ds)]
        c2 = [a + tau * b for a, b in zip(c, dc)]
        return np.array(law.evaluate(c2, s2, d_at(tau), full=False)[:3])
    w_tilde = np.array(dc[:3])
    w_tilde_dot = (w_err(h) - w_err(-h)) / (2 * h)
    I = np.array([P["Ixx"], P["Iyy"], P["Izz"]])
    w = np.array(s[9:])
    rhs = -np.cross(w, I * w_tilde) - np.array(law.Kpw) * w_tilde - np.array(law.Kiw) * np.array(c[:3])
    # the snap of p_d is not propagated (d_at is first order), which enters omega_d' only at O(h)
    np.testing.assert_allclose(I * w_tilde_dot, rhs, atol=2e-6)


# ---------------------------------------------------------------- trajectories
def test_rf_check_values_at_t0():
    """p_d and its four derivatives at t = 0 from the RF state (0.16, 0.1, 0.1), eqs. (65)-(66),
    computed independently (by hand from the RF equations) to 10 digits."""
    expected = [
        [0.16, 0.1, 1.1],
        [-1.4288e-02, 4.27808e-02, -1.264e-02],
        [-8.1115095040e-03, -3.8532403200e-03, 1.3810508800e-03],
        [2.0095772180e-04, -1.7513594362e-03, -1.3790003200e-05],
        [3.4431096724e-04, 9.8589320428e-05, -1.9904322191e-06],
    ]
    got = np.array(trajectory.rf_desired(0.16, 0.1, 0.1, *RF)).reshape(5, 3)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-15)


def test_rf_derivatives_match_numerical_differentiation():
    sol = solve_ivp(lambda t, r: trajectory.rf_rhs(r, *RF), (0, 60), [0.16, 0.1, 0.1], method="DOP853",
                    rtol=1e-13, atol=1e-14, dense_output=True)
    h = 1e-3
    for t in (5.0, 23.0, 41.0):
        out = lambda tau: np.array(trajectory.rf_desired(*sol.sol(tau), *RF)).reshape(5, 3)
        now, plus, minus = out(t), out(t + h), out(t - h)
        np.testing.assert_allclose(now[0] - [0, 0, 1], sol.sol(t), atol=1e-15)
        np.testing.assert_allclose(now[1], trajectory.rf_rhs(sol.sol(t), *RF), atol=1e-15)
        for k in range(1, 5):
            numeric = (plus[k - 1] - minus[k - 1]) / (2 * h)
            scale = max(np.abs(now[k]).max(), 1e-6)
            np.testing.assert_allclose(now[k], numeric, atol=1e-5 * scale)


def test_rf_advance_matches_tight_solve_ivp():
    sol = solve_ivp(lambda t, r: trajectory.rf_rhs(r, *RF), (0, 60), [0.16, 0.1, 0.1], method="DOP853",
                    rtol=1e-13, atol=1e-14, dense_output=True)
    for h in (1e-3, 0.037):
        r, coefficients, t = [0.16, 0.1, 0.1], None, 0.0
        n = int(round(60 / h))
        for _ in range(n):
            r, coefficients = trajectory.rf_advance(r, h, *RF, coefficients)
        np.testing.assert_allclose(r, sol.sol(n * h), atol=1e-11)


def test_rf_stays_on_bounded_attractor():
    r, c = [0.16, 0.1, 0.1], None
    xs = []
    for _ in range(3000):
        r, c = trajectory.rf_advance(r, 0.1, *RF, c)
        xs.append(r)
    xs = np.array(xs)
    assert xs[:, 0].min() == pytest.approx(-1.92, abs=0.02) and xs[:, 0].max() == pytest.approx(1.87, abs=0.02)
    assert xs[:, 2].min() + 1 >= 1.0 and xs[:, 2].max() + 1 == pytest.approx(1.94, abs=0.02)


def _finite_difference_check(fun, t, h=1e-4):
    now, plus, minus = (np.array(fun(t)).reshape(-1, 3) for t in (t, t + h, t - h))
    for k in range(1, now.shape[0]):
        np.testing.assert_allclose(now[k], (plus[k - 1] - minus[k - 1]) / (2 * h), atol=1e-7)


def test_helix_derivatives():
    for t in (0.0, 7.3, 150.0):
        _finite_difference_check(trajectory.helix_desired, t)
    p = trajectory.helix_desired(0.0)
    assert p[:3] == pytest.approx([1.7, 0.0, 1.0])
    assert trajectory.helix_desired(320.0)[2] == pytest.approx(2.0)


def test_yaw_reference():
    y0 = trajectory.yaw_desired(0.0)
    assert y0[0] == 0.0 and y0[1] == pytest.approx(0.2617993878, abs=1e-10)
    for t in (1.0, 12.5):
        h = 1e-5
        plus, minus, now = trajectory.yaw_desired(t + h), trajectory.yaw_desired(t - h), trajectory.yaw_desired(t)
        assert now[1] == pytest.approx((plus[0] - minus[0]) / (2 * h), abs=1e-8)
        assert now[2] == pytest.approx((plus[1] - minus[1]) / (2 * h), abs=1e-7)


# ---------------------------------------------------------------------------- optimised paths

def test_state_rates_equal_the_law_bit_for_bit():
    """Controller.state_rates (the RK4 stages inside the Controller FMU) does once per step what
    does not depend on the controller state; its rates equal evaluate(full=False) exactly, and it
    raises the same errors, over random states, inputs and eps."""
    import random

    from quadmodel.errors import ModelError
    rng = random.Random(7)
    for eps in ((1.0, 0.5), (0.1, 4.5), (0.7, 1.5)):
        law = Controller(eps1=eps[0], eps2=eps[1])
        for _ in range(3000):
            c = [rng.uniform(-1, 1) for _ in range(9)]
            s = ([rng.uniform(-2, 2) for _ in range(6)] + [rng.uniform(-1.6, 1.6) for _ in range(3)]
                 + [rng.uniform(-3, 3) for _ in range(3)])
            d = [rng.uniform(-3, 3) for _ in range(18)]
            outcome = []
            for f in (lambda: law.evaluate(c, s, d, False, 2.0), lambda: law.state_rates(s, d, 2.0)(c)):
                try:
                    outcome.append(("ok", f()))
                except ModelError as error:
                    outcome.append(("error", str(error), error.condition))
            assert outcome[0] == outcome[1]


def test_dense_trajectory_output_equals_the_exact_desired_signals():
    """The Trajectory's dense output (Taylor order 10, expanded every 10 ms) against rf_desired
    at the RF state advanced step by step with the order-7 Taylor integrator: 1e-12 relative
    over 20 s of 1 ms steps, every 37th step compared."""
    from quadmodel.parameters import TRAJECTORY
    p = {k: v[0] for k, v in TRAJECTORY.items()}
    rf = (p["sigma_o"], p["gamma"], p["alpha"])
    r, coefficients = [p["xr0"], p["yr0"], p["zr0"]], None
    coefficients10 = trajectory.rf_taylor_coefficients(*r, *rf, trajectory.RF_DENSE_ORDER)
    polynomials, t_expansion, r_expansion = trajectory.rf_dense_polynomials(*coefficients10, p["a_o"]), 0.0, r
    h = 1e-3
    for k in range(1, 20001):
        r, coefficients = trajectory.rf_advance(r, h, *rf, coefficients)
        t = k * h
        if t - t_expansion > trajectory.RF_DENSE_INTERVAL * (1 + 1e-9):
            r_expansion = trajectory.rf_taylor_sum(*coefficients10, (k - 1) * h - t_expansion)
            coefficients10 = trajectory.rf_taylor_coefficients(*r_expansion, *rf, trajectory.RF_DENSE_ORDER)
            polynomials, t_expansion = trajectory.rf_dense_polynomials(*coefficients10, p["a_o"]), (k - 1) * h
        if k % 37 == 0:
            dense = trajectory.rf_dense_desired(polynomials, t - t_expansion, p["a_o"])
            exact = trajectory.rf_desired(*r, *rf, p["a_o"])
            for j in range(0, 15, 3):
                scale = max(abs(v) for v in exact[j:j + 3])
                assert max(abs(a - b) for a, b in zip(dense[j:j + 3], exact[j:j + 3])) <= 1e-12 * scale
