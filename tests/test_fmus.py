"""The core FMUs (Quadrotor, Controller, Trajectory), each simulated through fmpy, against
independent calculations; and the three in a minimal closed loop against the reference values of an
independent simulation and against a loop built from tests/independent.py."""
import shutil

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2Discard
from scipy.integrate import solve_ivp

import independent as ind
from orchestrator.fmi import fmu_log as fmi_logging
from quadmodel.parameters import DESIRED_NAMES, STATE_NAMES

CORE = ("Quadrotor", "Controller", "Trajectory")


class Slave:
    """A small fmpy wrapper for tests: instantiate, set by name, step, read by name."""

    def __init__(self, path, instance="inst", **parameters):
        self.md = read_model_description(path)
        self.unzipdir = extract(path)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log = []           # (status, message) of every message the FMU logs
        self.instance = instance
        fmi_logging.add_handler(instance, self._on_log)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance)
        self.fmu.instantiate(loggingOn=True, callbacks=fmi_logging.callbacks())
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in parameters.items():
            self.set(**{name: value})
        self.fmu.exitInitializationMode()

    def set(self, **values):
        reals = {k: v for k, v in values.items() if k != "kind"}
        if reals:
            self.fmu.setReal([self.vr[k] for k in reals], [float(v) for v in reals.values()])
        if "kind" in values:
            self.fmu.setInteger([self.vr["kind"]], [int(values["kind"])])

    def get(self, names):
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def _on_log(self, instance, status, category, message):
        self.log.append((status, message))

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
        fmi_logging.remove_handler(self.instance, self._on_log)
        shutil.rmtree(self.unzipdir, ignore_errors=True)


def test_core_fmus_exist_and_validate(real_fmus):
    from fmpy.validation import validate_fmu
    for name in CORE:
        assert name in real_fmus, f"{name}.fmu was not built"
        assert validate_fmu(str(real_fmus[name])) == []


def test_model_structure_feedthrough(real_fmus):
    for name, feedthrough in (("Controller", True), ("Quadrotor", False), ("Trajectory", False)):
        md = read_model_description(real_fmus[name])
        inputs = {v.name for v in md.modelVariables if v.causality == "input"}
        for unknown in md.outputs:
            deps = {v.name for v in unknown.dependencies or []}
            assert deps == (inputs if feedthrough else set()), (name, unknown.variable.name)


# ---------------------------------------------------------------- Trajectory
def test_trajectory_rf_matches_independent_integration(real_fmus):
    result = simulate_fmu(str(real_fmus["Trajectory"]), stop_time=40.0, output_interval=0.5,
                          start_values={"kind": 1})
    sol = solve_ivp(ind.rf_rhs, (0, 40), [0.16, 0.1, 0.1], method="DOP853", rtol=1e-13, atol=1e-14,
                    dense_output=True)
    r = sol.sol(result["time"])
    np.testing.assert_allclose(result["x_d"], r[0], atol=1e-10)
    np.testing.assert_allclose(result["z_d"], r[2] + 1.0, atol=1e-10)
    v = np.array([ind.rf_rhs(0, r[:, k]) for k in range(r.shape[1])])
    np.testing.assert_allclose(np.column_stack([result["vx_d"], result["vy_d"], result["vz_d"]]), v, atol=1e-10)
    psi, psi_dot, psi_ddot = ind.yaw(result["time"])
    np.testing.assert_allclose(result["psi_d"], psi, atol=1e-13)
    np.testing.assert_allclose(result["psi_d_ddot"], psi_ddot, atol=1e-13)


def test_trajectory_rf_does_not_depend_on_the_master_step(real_fmus):
    fine = simulate_fmu(str(real_fmus["Trajectory"]), stop_time=30.0, output_interval=1e-3, output=["x_d", "sz_d"])
    coarse = simulate_fmu(str(real_fmus["Trajectory"]), stop_time=30.0, output_interval=0.25, output=["x_d", "sz_d"])
    np.testing.assert_allclose(fine["x_d"][::250], coarse["x_d"], atol=1e-12)
    np.testing.assert_allclose(fine["sz_d"][::250], coarse["sz_d"], atol=1e-12)


def test_trajectory_helix_and_hover(real_fmus):
    result = simulate_fmu(str(real_fmus["Trajectory"]), stop_time=100.0, output_interval=0.7,
                          start_values={"kind": 2})
    p, v, a = ind.helix(result["time"])
    np.testing.assert_allclose(np.column_stack([result[n] for n in ("x_d", "y_d", "z_d")]), p.T, atol=1e-12)
    np.testing.assert_allclose(np.column_stack([result[n] for n in ("vx_d", "vy_d", "vz_d")]), v.T, atol=1e-12)
    np.testing.assert_allclose(np.column_stack([result[n] for n in ("ax_d", "ay_d", "az_d")]), a.T, atol=1e-12)
    hover = simulate_fmu(str(real_fmus["Trajectory"]), stop_time=5.0, output_interval=1.0,
                         start_values={"kind": 3, "x_hover": 0.5, "z_hover": 2.0})
    assert np.all(hover["x_d"] == 0.5) and np.all(hover["z_d"] == 2.0) and np.all(hover["vz_d"] == 0.0)


def test_trajectory_rejects_unknown_kind(real_fmus):
    """The step is refused with fmi2Discard and the log names the parameter, its value and the choices."""
    slave = Slave(real_fmus["Trajectory"], kind=7)
    with pytest.raises(FMICallException, match="fmi2DoStep failed with status 2") as refused:
        slave.fmu.doStep(0.0, 0.01)
    slave.close()
    assert refused.value.status == fmi2Discard
    assert any("parameter kind = 7 is not one of [1, 2, 3]" in text for _, text in slave.log)


# ---------------------------------------------------------------- Quadrotor
FORCES = {"f1": 0.40, "f2": 0.36, "f3": 0.37, "f4": 0.35}


@pytest.mark.parametrize("h", [1e-3, 0.05])
def test_quadrotor_under_constant_forces_matches_solve_ivp(real_fmus, h):
    start = {"vx0": 0.2, "phi0": 0.05, "wz0": 0.3, "z0": 1.0}
    result = simulate_fmu(str(real_fmus["Quadrotor"]), stop_time=4.0, output_interval=h,
                          start_values=FORCES | start)
    s0 = np.array([start.get(n + "0", 0.0) for n in STATE_NAMES])
    sol = solve_ivp(ind.plant_rhs, (0, 4), s0, args=(list(FORCES.values()),), method="DOP853",
                    rtol=1e-12, atol=1e-13, dense_output=True)
    expected = sol.sol(result["time"]).T
    got = np.column_stack([result[n] for n in STATE_NAMES])
    np.testing.assert_allclose(got, expected, atol=1e-8)


def test_quadrotor_hover_and_free_fall(real_fmus):
    hover = simulate_fmu(str(real_fmus["Quadrotor"]), stop_time=10.0, output_interval=0.1,
                         start_values={n: ind.M * ind.G / 4 for n in FORCES} | {"z0": 1.0})
    assert np.abs(hover["z"] - 1.0).max() < 1e-12 and np.abs(hover["vz"]).max() < 1e-12
    fall = simulate_fmu(str(real_fmus["Quadrotor"]), stop_time=2.0, output_interval=0.1, start_values={"z0": 30.0})
    np.testing.assert_allclose(fall["z"], 30.0 - 0.5 * ind.G * fall["time"] ** 2, atol=1e-12)


def test_quadrotor_parameters_are_tunable(real_fmus):
    heavy = simulate_fmu(str(real_fmus["Quadrotor"]), stop_time=1.0, output_interval=0.1,
                         start_values={n: 0.5 for n in FORCES} | {"m": 0.2})
    np.testing.assert_allclose(heavy["vz"], (2.0 / 0.2 - ind.G) * heavy["time"], atol=1e-12)


# ---------------------------------------------------------------- Controller
DIAGNOSTICS = ("phi_d", "theta_d", "mu1", "tau_x", "tau_y", "tau_z", "ex", "ez", "x_norm", "z_norm",
               "y_norm", "y1_norm", "y2_norm", "y3_norm")


def _controller_inputs(rng, psi_d_dot=None):
    """Random measured states and desired signals; psi_d_dot, if given, makes the desired yaw
    rotate fast, so that the -u psi_d'^2 terms of the desired-attitude derivatives matter."""
    s = dict(zip(STATE_NAMES, rng.normal(size=12) * 0.1))
    d = dict(zip(DESIRED_NAMES, rng.normal(size=18) * 0.2))
    if psi_d_dot is not None:
        d["psi_d_dot"] = psi_d_dot
    return s, d


def test_controller_is_direct_feedthrough_and_matches_the_law(real_fmus):
    """The FMU's outputs against the independent transcription (tests/independent.py), with the
    filter states at zero after initialisation, including a fast-rotating desired yaw."""
    rng = np.random.default_rng(3)
    slave = Slave(real_fmus["Controller"], eps1=0.4, eps2=1.5)
    for psi_d_dot in (None, 2.0, -3.0):
        s, d = _controller_inputs(rng, psi_d_dot)
        slave.set(**s, **d)
        forces, _, diag = ind.controller(np.zeros(9), list(s.values()), list(d.values()), 0.4, 1.5)
        np.testing.assert_allclose(slave.get(["f1", "f2", "f3", "f4"]), forces, rtol=1e-12)
        np.testing.assert_allclose(slave.get(DIAGNOSTICS), [diag[n] for n in DIAGNOSTICS], rtol=1e-12,
                                   atol=1e-15)
    slave.close()


@pytest.mark.parametrize("h", [1e-3, 0.02])
def test_controller_states_integrate_with_held_inputs(real_fmus, h):
    rng = np.random.default_rng(5)
    s, d = _controller_inputs(rng, psi_d_dot=1.5)
    slave = Slave(real_fmus["Controller"], eps1=0.7, eps2=2.5)
    slave.set(**s, **d)
    n = int(round(0.4 / h))
    for k in range(n):
        slave.fmu.doStep(k * h, h)
    sv, dv = list(s.values()), list(d.values())
    sol = solve_ivp(lambda t, c: ind.controller(c, sv, dv, 0.7, 2.5)[1], (0, 0.4), np.zeros(9),
                    method="DOP853", rtol=1e-12, atol=1e-14)
    forces, _, _ = ind.controller(sol.y[:, -1], sv, dv, 0.7, 2.5)
    np.testing.assert_allclose(slave.get(["f1", "f2", "f3", "f4"]), forces, rtol=1e-7, atol=1e-9)
    slave.close()


def test_controller_reports_singular_thrust_instead_of_a_force(real_fmus):
    slave = Slave(real_fmus["Controller"])
    s, d = _controller_inputs(np.random.default_rng(1))
    slave.set(**s, **d)
    slave.fmu.doStep(0.0, 1e-3)
    slave.set(az_d=-25.0)           # commanded vertical acceleration below -g
    forces = slave.get(["f1", "f2", "f3", "f4"])
    assert np.all(np.isfinite(forces))
    with pytest.raises(FMICallException, match="fmi2DoStep failed with status 2") as refused:
        slave.fmu.doStep(1e-3, 1e-3)      # the next step is refused (fmi2Discard), the log names mu1
    slave.close()
    assert refused.value.status == fmi2Discard
    log = " | ".join(text for _, text in slave.log)
    assert "at t = 0.001 s: mu1 = m*xi13 = " in log and "N <= 0: the desired-attitude construction" in log


# ---------------------------------------------------------------- closed loop
def fly(real_fmus, stop_time, h, eps1=1.0, eps2=0.5):
    """Minimal fixed-step loop: Trajectory -> Controller <-> Quadrotor; returns {t: ||p~||}."""
    traj = Slave(real_fmus["Trajectory"], "trajectory")
    ctrl = Slave(real_fmus["Controller"], "controller", eps1=eps1, eps2=eps2)
    plant = Slave(real_fmus["Quadrotor"], "plant")
    d_vr = [traj.vr[n] for n in DESIRED_NAMES]
    s_vr = [plant.vr[n] for n in STATE_NAMES]
    cd_vr = [ctrl.vr[n] for n in DESIRED_NAMES]
    cs_vr = [ctrl.vr[n] for n in STATE_NAMES]
    out_vr = [ctrl.vr[n] for n in ("f1", "f2", "f3", "f4", "ex", "ey", "ez")]
    f_vr = [plant.vr[n] for n in ("f1", "f2", "f3", "f4")]
    errors = {}
    n = int(round(stop_time / h))
    per_second = int(round(1 / h))
    for k in range(n + 1):
        t = k * h
        ctrl.fmu.setReal(cd_vr, traj.fmu.getReal(d_vr))
        ctrl.fmu.setReal(cs_vr, plant.fmu.getReal(s_vr))
        out = ctrl.fmu.getReal(out_vr)
        if k % per_second == 0:
            errors[k // per_second] = float(np.linalg.norm(out[4:]))
        if k == n:
            break
        plant.fmu.setReal(f_vr, out[:4])
        for slave in (traj, ctrl, plant):
            slave.fmu.doStep(t, h)
    for slave in (traj, ctrl, plant):
        slave.close()
    return errors


def test_closed_loop_reproduces_the_ideal_reference(real_fmus):
    """The reference values of the ideal RF flight (eps1 = 1, eps2 = 0.5), from an independent
    monolithic simulation: ||p~|| = 1.116, 0.6884, 0.08772, 0.00677 m at t = 0, 1, 5, 10 s. Quoted
    to 3-4 digits, they cannot see a term as small as -u psi_d'^2 (see the next test)."""
    errors = fly(real_fmus, 10.0, 1e-3)
    assert errors[0] == pytest.approx(1.116, abs=5e-4)
    assert errors[1] == pytest.approx(0.6884, rel=2e-3)
    assert errors[5] == pytest.approx(0.08772, rel=5e-3)
    assert errors[10] == pytest.approx(0.00677, rel=1e-2)


@pytest.mark.slow
def test_closed_loop_converges_to_the_trajectory(real_fmus):
    errors = fly(real_fmus, 60.0, 1e-3)
    assert errors[30] < 1e-5 and errors[60] < 1e-5


def test_closed_loop_against_the_independent_loop(real_fmus):
    """Controller <-> Quadrotor over 2 s of the RF flight (whose desired yaw, eq. (67), rotates)
    against the same loop built from tests/independent.py: the same zero-order hold of the inputs
    over each 2 ms step and RK4 on 1 ms sub-steps, the desired signals taken from the Trajectory
    FMU (tested on its own above). The two agree to rounding, so a term missing from the law
    (such as the -u psi_d'^2 terms of the desired-attitude derivatives) shows."""
    h, n, sub = 2e-3, 1000, 2
    traj = Slave(real_fmus["Trajectory"], "trajectory")
    ctrl = Slave(real_fmus["Controller"], "controller")
    plant = Slave(real_fmus["Quadrotor"], "plant")
    s_vr = [plant.vr[n] for n in STATE_NAMES]
    s = np.array(plant.fmu.getReal(s_vr))
    c = np.zeros(9)

    def rk4(f, y, dt):
        k1 = f(y)
        k2 = f(y + dt / 2 * k1)
        k3 = f(y + dt / 2 * k2)
        k4 = f(y + dt * k3)
        return y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    worst = 0.0
    for k in range(n):
        d = traj.get(DESIRED_NAMES)
        ctrl.set(**dict(zip(DESIRED_NAMES, d)), **dict(zip(STATE_NAMES, plant.get(STATE_NAMES))))
        fmu_forces = ctrl.get(["f1", "f2", "f3", "f4"])
        forces, _, _ = ind.controller(c, s, d)
        worst = max(worst, np.abs(fmu_forces - forces).max())
        plant.set(**dict(zip(("f1", "f2", "f3", "f4"), fmu_forces)))
        for slave in (traj, ctrl, plant):
            slave.fmu.doStep(k * h, h)
        s_held = s
        for _ in range(sub):
            c = rk4(lambda y: ind.controller(y, s_held, d)[1], c, h / sub)
            s = rk4(lambda y: np.asarray(ind.plant_rhs(0.0, y, forces)), s, h / sub)
    for slave in (traj, ctrl):
        slave.close()
    np.testing.assert_allclose(plant.get(STATE_NAMES), s, rtol=1e-9, atol=1e-11)
    plant.close()
    assert worst < 1e-10
