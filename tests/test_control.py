"""The controllers (docs/model.md, docs/DESIGN.md) against independent derivations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from exolog.dynamics.controllers import (
    JoystickParams, controller_params, controller_step, controller_vector,
    joystick_reference, solve_bounded_step, suboptimal_paper_matrix,
)
from exolog.errors import UsageError
from exolog.dynamics.params import ModelParams
from exolog.dynamics.plant import f0


def eq26_closed_form(theta, omega, ref_omega, p, q22, r):
    """Eq. (26) for diagonal Q, R, derived by hand (Sherman–Morrison on eq. 24).

    With G = q22 J (f0_2 - omega_ref) and C, D the gates, multiplying through by
    2 J^2 r1 r2 r3 gives E = 2 J^2 r1 r2 r3 + 2 q22 ts^2 (C^2 L1^2 s^2 r2 r3 +
    D^2 L2^2 s^2 r1 r3 + r1 r2); the paper's printed E (eq. 27) is garbled.
    """
    ts, J = p.sample_time_s, p.J_kgm2
    r1, r2, r3 = r
    s = math.sin(theta)
    C = 1.0 if theta >= p.theta0_rad else 0.0
    D = 1.0 if theta <= p.theta0_rad else 0.0
    f02 = omega * (1 - ts * p.viscous_friction_Nms / J) + ts * p.gravity_sign * p.gravity_torque_max_Nm * s / J
    G = q22 * J * (f02 - ref_omega)
    E = 2 * J**2 * r1 * r2 * r3 + 2 * q22 * ts**2 * (
        C**2 * p.muscle1_arm_m**2 * s**2 * r2 * r3 + D**2 * p.muscle2_arm_m**2 * s**2 * r1 * r3 + r1 * r2)
    return np.array([
        -2 * C * p.muscle1_arm_m * r2 * r3 * ts * s * G / E,
        2 * D * p.muscle2_arm_m * r1 * r3 * ts * s * G / E,
        -2 * r1 * r2 * ts * G / E,
    ])


@pytest.mark.parametrize("theta_deg, omega, ref_omega", [
    (35.0, 0.4, 0.0), (15.0, -0.3, 0.2), (20.0, 0.0, 0.5), (70.0, 1.2, -0.4),
])
@pytest.mark.parametrize("r", [(1.0, 1.0, 1.0), (0.01, 0.02, 3.0)])
def test_closed_form_equals_matrix_form_and_kernel(theta_deg, omega, ref_omega, r):
    p = ModelParams.paper(theta0_rad=math.radians(20.0))
    q11, q22 = 10.0, 15.0
    theta = math.radians(theta_deg)
    x = np.array([theta, omega])
    x_ref_next = np.array([f0(x, p)[0], ref_omega])  # no position error: diagonal Q ignores it
    matrix = suboptimal_paper_matrix(x, x_ref_next, p, np.diag([q11, q22]), np.diag(r))
    closed = eq26_closed_form(theta, omega, ref_omega, p, q22, r)
    np.testing.assert_allclose(matrix, closed, rtol=1e-10, atol=1e-12)
    cp = controller_params("suboptimal-paper", {"q_angle": q11, "q_velocity": q22,
                                                "r_muscle1": r[0], "r_muscle2": r[1], "r_motor": r[2]})
    u = np.zeros(3)
    controller_step(1, controller_vector("suboptimal-paper", cp, p), p.as_vector(), theta, omega,
                    0.0, 0.0, x_ref_next[0], ref_omega, False, u)
    np.testing.assert_allclose(u, matrix, rtol=1e-10, atol=1e-12)


def test_paper_law_ignores_position_error():
    # The first row of f1 is zero: a pure position error produces no command at all.
    p = ModelParams.paper(gravity_m_s2=1e-9)
    x = np.array([0.5, 0.0])
    u = suboptimal_paper_matrix(x, np.array([0.9, 0.0]), p, np.diag([10.0, 15.0]), np.eye(3))
    np.testing.assert_allclose(u, 0.0, atol=1e-6)


def _random_problem(rng):
    a = rng.normal(0, 1, 3) * rng.choice([0.0, 1.0], 3, p=[0.2, 0.8])
    r = rng.uniform(0.05, 3.0, 3)
    lo = np.array([0.0, 0.0, -rng.uniform(0.1, 2)])
    hi = np.array([rng.uniform(0.1, 2), rng.uniform(0.1, 2), -lo[2]])
    return rng.normal(0, 3), rng.uniform(0.1, 20), a, r, lo, hi


def test_bounded_step_is_the_exact_box_qp_minimiser():
    rng = np.random.default_rng(7)
    for _ in range(300):
        c, q22, a, r, lo, hi = _random_problem(rng)
        u = np.zeros(3)
        solve_bounded_step(c, q22, a, r, lo, hi, u)
        # Independent solver: the cost is 1/2||A u - b||^2 + const with A = [sqrt(q) a'; sqrt(R)].
        A = np.vstack([math.sqrt(q22) * a, np.diag(np.sqrt(r))])
        b = np.concatenate([[-c / math.sqrt(q22)], np.zeros(3)])
        ref = lsq_linear(A, b, bounds=(lo, hi), tol=1e-14, method="bvls").x
        def cost(v, a=a, c=c, q22=q22, r=r):
            return 0.5 * q22 * (a @ v) ** 2 + c * (a @ v) + 0.5 * np.sum(r * v**2)

        assert np.all(u >= lo - 1e-12) and np.all(u <= hi + 1e-12)
        assert cost(u) <= cost(ref) + 1e-9
        np.testing.assert_allclose(u, ref, atol=1e-6)


def test_bounded_step_without_bounds_is_eq24():
    rng = np.random.default_rng(1)
    inf = np.full(3, np.inf)
    for _ in range(50):
        c, q22, a, r, _, _ = _random_problem(rng)
        u = np.zeros(3)
        solve_bounded_step(c, q22, a, r, -inf, inf, u)
        expected = -np.linalg.solve(q22 * np.outer(a, a) + np.diag(r), a * c)
        np.testing.assert_allclose(u, expected, rtol=1e-9, atol=1e-12)


def _step(name, p, theta, omega, th_ref, om_ref, settings=None):
    cp = controller_params(name, settings)
    cid = {"suboptimal-paper": 1, "suboptimal": 2, "pdg": 3}[name]
    u = np.zeros(3)
    controller_step(cid, controller_vector(name, cp, p), p.as_vector(), theta, omega,
                    th_ref, om_ref, th_ref, om_ref, False, u)
    return u


def test_suboptimal_respects_the_actuator_bounds():
    p = ModelParams()
    # A huge demand: the muscles saturate at k_nom * p_supply, the motor at tau_max.
    u = _step("suboptimal", p, math.radians(60), -50.0, math.radians(80), 50.0)
    assert u[0] == pytest.approx(p.muscle_force_max_N)
    assert u[1] == 0.0
    assert u[2] == pytest.approx(p.motor_torque_max_Nm)
    u = _step("suboptimal", p, math.radians(60), 50.0, math.radians(30), -50.0)
    assert u[0] == 0.0 and u[2] == pytest.approx(-p.motor_torque_max_Nm)


def test_suboptimal_corrects_a_position_error():
    p = ModelParams(gravity_m_s2=1e-9)
    u = _step("suboptimal", p, 0.5, 0.0, 0.6, 0.0)
    torque = u[0] * p.muscle1_arm_m * math.sin(0.5) + u[2]
    assert torque > 0


@pytest.mark.parametrize("theta_deg", [15.0, 40.0, 75.0])
def test_pdg_split_delivers_the_pd_plus_g_torque(theta_deg):
    p = ModelParams(theta0_rad=math.radians(30.0))
    theta = math.radians(theta_deg)
    cp = controller_params("pdg")
    u = _step("pdg", p, theta, 0.1, theta + 0.05, 0.0)
    tau = cp.kp_Nm_per_rad * 0.05 + cp.kd_Nms_per_rad * (-0.1) + p.gravity_torque_max_Nm * math.sin(theta)
    s = math.sin(theta)
    delivered = (u[0] * p.muscle1_arm_m * (theta >= p.theta0_rad) - u[1] * p.muscle2_arm_m * (theta <= p.theta0_rad)) * s + u[2]
    assert delivered == pytest.approx(tau, rel=1e-9)
    assert u[0] >= 0 and u[1] >= 0


def test_pdg_paper_allocation_sends_one_signal_to_all():
    p = ModelParams()
    u = _step("pdg", p, 0.6, 0.0, 0.7, 0.0, {"allocation": "paper"})
    assert u[0] == u[1] == u[2]


@pytest.mark.parametrize("name, settings, needle", [
    ("lqr", {}, "unknown controller 'lqr'"),
    ("pdg", {"kp": 3}, "no setting kp"),
    ("pdg", {"allocation": "half"}, "allocation"),
])
def test_controller_settings_errors(name, settings, needle):
    with pytest.raises(UsageError, match=needle):
        controller_params(name, settings)


def test_joystick_reference_integrates_speed_and_clips_to_the_range():
    jp = JoystickParams()
    ts = 0.01
    push = np.full(300, 0.5)
    theta, omega = joystick_reference(push, math.radians(20), ts, jp)
    speed = 0.5 * jp.stiffness_Nm_per_rad * jp.speed_per_torque_rad_s_per_Nm
    assert theta[50] == pytest.approx(math.radians(20) + 50 * ts * speed)
    assert theta.max() == pytest.approx(jp.angle_max_rad)
    assert omega[-5] == 0.0 and omega[10] == pytest.approx(speed)
